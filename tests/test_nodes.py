"""The ROS nodes as separate processes: sim node state and commands, trajectory goals, the policy
node's status before any measurement and its /clicked_point goals (startup errors:
tests/reliability/test_startup_errors.py; the reach action: tests/test_reach_action.py). Each
test waits for log lines or messages, never on sleeps alone."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.time import Time
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable, goal_message
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

import ctr_core
from ctr_core.joints import JOINT_NAMES, joints_from_named
from ctr_core.simulation import SimulatedRobot, StepLimits
from ctr_interfaces.msg import ControllerStatus, JointDelta
from ctr_interfaces.srv import Reset

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
NOISE_FREE = ["-p", "rotation_noise_std:=0.0", "-p", "extension_noise_std:=0.0",
              "-p", "tracking_noise_std:=0", "-p", "rate_hz:=50"]


def _position(message: PoseStamped) -> np.ndarray:
    point = message.pose.position
    return np.array([point.x, point.y, point.z])


def _delta_message(delta: np.ndarray) -> JointDelta:
    message = JointDelta()
    message.header.frame_id = "ctr_base"
    message.delta_translation = [float(v) for v in delta[:3]]
    message.delta_rotation = [float(v) for v in delta[3:]]
    return message


def _newer(probe: TopicProbe, topic: str, time: Time):
    """The first message on ``topic`` stamped after ``time`` (so it reflects what the node
    had done by then)."""
    return probe.wait_for_messages(
        topic, condition=lambda m: Time.from_msg(m.header.stamp) > time)[0]


def _counters(message: DiagnosticArray) -> dict[str, int]:
    return {item.key: int(item.value) for item in message.status[0].values}


def test_sim_node_state_commands_and_shape() -> None:
    robot = ctr_core.load_robot()
    with NodeProcess([executable("ctr_sim_node"), "--ros-args", *NOISE_FREE]) as sim, \
            TopicProbe() as probe:
        sim.wait_for("simulating")
        probe.subscribe("/ctr/joint_states", JointState, qos_profile_sensor_data)
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        probe.subscribe("/ctr/tip_pose", PoseStamped, qos_profile_sensor_data)
        probe.subscribe("/ctr/markers", MarkerArray, LATCHED)
        probe.subscribe("/ctr/backbone", Path, LATCHED)
        probe.subscribe("/diagnostics", DiagnosticArray, 10)

        # At start: full extension, the minimum-energy tip, frames and names as documented.
        state = probe.wait_for_messages("/ctr/joint_states")[0]
        assert tuple(state.name) == JOINT_NAMES and state.header.frame_id == "ctr_base"
        np.testing.assert_array_equal(state.position, robot.home_joints)
        home = robot.forward(robot.home_joints)
        tip = probe.wait_for_messages("/ctr/tip_pose_true")[0]
        np.testing.assert_allclose(_position(tip), home.position, atol=1e-12)
        quaternion = tip.pose.orientation
        np.testing.assert_allclose(
            Rotation.from_quat([quaternion.x, quaternion.y, quaternion.z,
                                quaternion.w]).as_matrix(), home.rotation, atol=1e-9)
        markers = probe.wait_for_messages("/ctr/markers")[0].markers
        assert len(markers) == 3
        last = markers[0].points[-1]
        np.testing.assert_allclose([last.x, last.y, last.z], home.position, atol=1e-6)
        backbone = probe.wait_for_messages("/ctr/backbone")[0]
        assert np.allclose(_position(backbone.poses[-1]), home.position, atol=1e-6)

        # Commands: in bounds, far beyond them (limited, and past eqs. 3-4), and NaN.
        rng = np.random.default_rng(7)
        limits = StepLimits(1e-3, math.radians(5.0), 10)
        deltas = [rng.uniform(-1, 1, 6) * limits.delta_bound for _ in range(25)]
        deltas += [np.array([-1.0, 0.5, 0.2, 10.0, -10.0, 3.0])]  # huge, invalid extensions
        deltas += [np.array([np.nan, 0, 0, 0, 0, 0]), np.array([0, 0, 0, np.inf, 0, 0])]
        deltas += [rng.uniform(-1, 1, 6) * limits.delta_bound for _ in range(5)]
        publisher = probe.publisher("/ctr/joint_delta", JointDelta, RELIABLE)
        for delta in deltas:
            publisher.publish(_delta_message(delta))
            time.sleep(0.02)  # pace only (the sim keeps 10 commands); the check below waits
        counters = _counters(probe.wait_for_messages(
            "/diagnostics", condition=lambda m: _counters(m)["commands"]
            + _counters(m)["rejected_commands"] == len(deltas))[-1])
        assert counters["rejected_commands"] == 2 and counters["limited_commands"] >= 1

        # The same commands applied by ctr_core give the same equilibrium (the state published
        # after the last command is the newest one; wait for one published after that).
        replay = SimulatedRobot(robot, limits)
        for delta in deltas:
            if np.all(np.isfinite(delta)):
                replay.apply_delta(delta)
        now = probe.node.get_clock().now()
        final = _newer(probe, "/ctr/tip_pose_true", now)
        np.testing.assert_allclose(_position(final), replay.state.position, atol=1e-9)
        final_joints = _newer(probe, "/ctr/joint_states", now)
        np.testing.assert_allclose(final_joints.position, replay.state.joints, atol=1e-12)

        # Every joint sample published was finite and valid (eqs. 3-4).
        for message in probe.messages["/ctr/joint_states"]:
            joints = joints_from_named(message.name, message.position)
            assert robot.is_valid(joints, tolerance=1e-9), joints

        # Reset service: invalid joints are refused and change nothing; valid ones apply.
        client = probe.node.create_client(Reset, "/ctr/reset")
        assert client.wait_for_service(timeout_sec=30)
        bad = Reset.Request(use_joints=True, joints=[0.1, 0, 0, 0, 0, 0])
        result = client.call(bad, timeout_sec=30)
        assert not result.success and "not valid" in result.message
        good = Reset.Request(use_joints=False)
        result = client.call(good, timeout_sec=30)
        assert result.success
        after_reset = _newer(probe, "/ctr/tip_pose_true", probe.node.get_clock().now())
        np.testing.assert_allclose(_position(after_reset), home.position, atol=1e-9)
        assert sim.stop() == 0


def test_sim_node_noise_matches_its_parameters() -> None:
    with NodeProcess([executable("ctr_sim_node"), "--ros-args", "-p", "rate_hz:=200",
                      "-p", "tracking_noise_std:=0.002", "-p", "seed:=3"]) as sim, \
            TopicProbe() as probe:
        sim.wait_for("simulating")
        probe.subscribe("/ctr/tip_pose", PoseStamped, qos_profile_sensor_data)
        noisy = probe.wait_for_messages("/ctr/tip_pose", 300, timeout=60)
        home = ctr_core.load_robot().forward(np.zeros(6)).position
        errors = np.array([_position(message) - home for message in noisy])
        assert np.all(np.abs(errors.mean(axis=0)) < 0.0006)
        np.testing.assert_allclose(errors.std(axis=0), 0.002, rtol=0.2)
        sim.stop()


@pytest.mark.parametrize("path", ["circle", "line"])
def test_trajectory_goals_lie_on_the_path(path: str) -> None:
    if path == "circle":
        arguments = ["-p", "center:=[0.1, 0.01, 0.24]", "-p", "radius:=0.015",
                     "-p", "normal:=[0.0, 1.0, 1.0]"]
    else:
        arguments = ["-p", "start:=[0.09, -0.02, 0.22]", "-p", "end:=[0.11, 0.02, 0.3]"]
    with NodeProcess([executable("ctr_trajectory_node"), "--ros-args", "-p", f"path:={path}",
                      "-p", "n_points:=8", "-p", "period_s:=0.02", *arguments]) as node, \
            TopicProbe() as probe:
        node.wait_for("goals")
        probe.subscribe("/ctr/goal", PointStamped, RELIABLE)
        probe.subscribe("/ctr/desired_path", Path, LATCHED)
        messages = probe.wait_for_messages("/ctr/goal", 12)
        goals = np.array([[m.point.x, m.point.y, m.point.z] for m in messages])
        # Each goal is stamped with the time it is due: one period after the one before.
        stamps = [Time.from_msg(m.header.stamp).nanoseconds for m in messages]
        assert set(np.diff(stamps)) == {20_000_000}
        desired = probe.wait_for_messages("/ctr/desired_path")[0]
        assert len(desired.poses) == 8 and desired.header.frame_id == "ctr_base"
        if path == "circle":
            normal = np.array([0.0, 1.0, 1.0]) / math.sqrt(2.0)
            offsets = goals - np.array([0.1, 0.01, 0.24])
            np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 0.015, atol=1e-12)
            np.testing.assert_allclose(offsets @ normal, 0.0, atol=1e-12)
        else:
            start, end = np.array([0.09, -0.02, 0.22]), np.array([0.11, 0.02, 0.3])
            direction = (end - start) / np.linalg.norm(end - start)
            along = (goals - start) @ direction
            np.testing.assert_allclose(
                goals, start + along[:, None] * direction, atol=1e-12)
            assert np.all((along >= -1e-12) & (along <= np.linalg.norm(end - start) + 1e-12))
        # Consecutive goals are consecutive path points (the stream advances one at a time).
        points = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                           for p in desired.poses])
        indices = [int(np.argmin(np.linalg.norm(points - goal, axis=1))) for goal in goals]
        steps = np.diff(indices) % 8
        assert np.all(steps <= 1) and np.any(steps == 1)
        node.stop()


def _clock(seconds: float) -> Clock:
    message = Clock()
    message.clock = Time(nanoseconds=int(round(seconds * 1e9))).to_msg()
    return message


def test_trajectory_goals_stay_a_lead_ahead_of_a_clock_that_jumps() -> None:
    # On sim time, a clock that jumps ten periods at once (a sim running ahead of a node the
    # machine held up): every goal due within the lead goes out, not one a timer call.
    with NodeProcess([executable("ctr_trajectory_node"), "--ros-args", "-p", "use_sim_time:=true",
                      "-p", "period_s:=0.2", "-p", "lead_s:=1.0"]) as node, \
            TopicProbe() as probe:
        probe.subscribe("/ctr/goal", PointStamped, RELIABLE)
        clock = probe.publisher("/clock", Clock, qos_profile_sensor_data)

        def stamps_after(seconds: float, last_ns: int) -> list[int]:
            """Publish the clock at ``seconds`` until the goal due at ``last_ns`` has come."""
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                clock.publish(_clock(seconds))
                try:
                    probe.wait_for_messages(
                        "/ctr/goal", timeout=0.1,
                        condition=lambda m: Time.from_msg(m.header.stamp).nanoseconds == last_ns)
                    return [Time.from_msg(m.header.stamp).nanoseconds
                            for m in probe.messages["/ctr/goal"]]
                except TimeoutError:
                    pass
            received = len(probe.messages["/ctr/goal"])
            raise AssertionError(f"no goal due at {last_ns} ns of {received} goals at "
                                 f"t = {seconds} s; output:\n{node.output}")

        def due(index: int) -> int:
            """The stamp of goal ``index`` (ns): started at 0.5 s, one every 0.2 s."""
            return 500_000_000 + index * 200_000_000

        first_goals = [due(i) for i in range(6)]
        # Started at 0.5 s: goals due at 0.5 s to 1.5 s (the lead) go out at once, in order.
        assert stamps_after(0.5, due(5))[:6] == first_goals
        # At 2.5 s the goals due up to 3.5 s are out, in order, each once. Until the node saw
        # the clock move, it sent the first goals again, whole and in order (the resend for a
        # lockstep clock that stands at the start).
        stamps = stamps_after(2.5, due(15))
        first_new = stamps.index(due(6))
        resent, new = stamps[:first_new], stamps[first_new:]
        assert resent == first_goals * (len(resent) // 6)
        assert new == [due(i) for i in range(6, 16)]
        node.stop()


def test_a_stamped_goal_sent_again_late_is_taken_once() -> None:
    # A stream that sends its goals again (the trajectory node, while a lockstep clock stands
    # at its start) may have the copies arrive after later goals: they must not take over.
    robot = ctr_core.load_robot()
    with NodeProcess([executable("ctr_policy_node"), "--ros-args", "-p",
                      "controller:=jacobian"]) as policy, TopicProbe() as probe:
        policy.wait_for("waiting for a goal", timeout=60.0)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        joints = probe.publisher("/ctr/joint_states", JointState, qos_profile_sensor_data)
        tip = probe.publisher("/ctr/tip_pose", PoseStamped, qos_profile_sensor_data)
        goals = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        measured = Time(seconds=100).to_msg()
        joint_state = JointState(name=list(JOINT_NAMES),
                                 position=[float(v) for v in robot.home_joints])
        joint_state.header.stamp = measured
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = measured, "ctr_base"
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = 0.0, 0.0, 0.2
        first, second, last = (np.array([0.05, 0.0, 0.2]), np.array([0.06, 0.0, 0.2]),
                               np.array([0.07, 0.0, 0.2]))

        def stamped(point: np.ndarray, seconds: int) -> PointStamped:
            message = goal_message(point)
            message.header.stamp = Time(seconds=seconds).to_msg()
            return message

        def shows(point: np.ndarray):
            return lambda m: m.has_goal and (m.goal.x, m.goal.y, m.goal.z) == tuple(point)

        deadline = time.monotonic() + 30.0
        while not any(m.has_measurement for m in probe.messages["/ctr/status"]):
            assert time.monotonic() < deadline, policy.output
            joints.publish(joint_state)
            tip.publish(pose)
            time.sleep(0.05)
        goals.publish(stamped(first, 50))  # both due: measured at 100 s
        goals.publish(stamped(second, 60))
        probe.wait_for_messages("/ctr/status", condition=shows(second))
        since = len(probe.messages["/ctr/status"])
        goals.publish(stamped(first, 50))  # the copy
        probe.wait_for_messages("/ctr/status", since + 30)
        goals.publish(goal_message(last))  # after the copy, on the same reliable publisher
        probe.wait_for_messages("/ctr/status", condition=shows(last))
        statuses = probe.messages["/ctr/status"][since:]
        assert not any(shows(first)(m) for m in statuses), "the copy took over"
        assert policy.stop() == 0, policy.output


def test_status_before_any_measurement_and_clicked_point_goals() -> None:
    # A policy node alone: no sim, so no measurement ever arrives.
    with NodeProcess([executable("ctr_policy_node"), "--ros-args", "-r",
                      "__node:=lonely_policy_node"]) as policy, TopicProbe() as probe:
        policy.wait_for("waiting for a goal", timeout=60.0)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        first = probe.wait_for_messages("/ctr/status", timeout=60.0)[0]
        assert not first.has_measurement and not first.has_goal and not first.success
        assert all(math.isnan(v) for v in (first.tip.x, first.tip.y, first.tip.z, first.error,
                                           first.goal.x))
        # RViz's Publish Point tool: a goal on /clicked_point is taken like one on /ctr/goal.
        clicked = probe.publisher("/clicked_point", PointStamped, RELIABLE)
        clicked.publish(goal_message(np.array([0.05, 0.0, 0.2])))
        status = probe.wait_for_messages("/ctr/status", timeout=60.0,
                                         condition=lambda m: m.has_goal)[0]
        assert (status.goal.x, status.goal.y, status.goal.z) == (0.05, 0.0, 0.2)
        assert not status.has_measurement and math.isnan(status.error) and not status.success
        assert policy.stop() == 0, policy.output
    with NodeProcess([executable("ctr_policy_node"), "--ros-args", "-p",
                      "clicked_point_goals:=false"]) as policy, TopicProbe() as probe:
        policy.wait_for("waiting for a goal", timeout=60.0)
        deadline = time.monotonic() + 60.0
        while probe.node.count_subscribers("/ctr/goal") < 1:  # discovered
            assert time.monotonic() < deadline, "the policy node's /ctr/goal never appeared"
            time.sleep(0.05)
        assert probe.node.count_subscribers("/clicked_point") == 0
        assert policy.stop() == 0, policy.output
