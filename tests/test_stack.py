"""The whole stack as separate processes (ctr_launch), in lockstep: goals reached with the
jacobian baseline and with the shipped policies, a circle tracked and recorded by `ctr_demo`
twice with the same figures, the bag read back."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable

import ctr_core
from ctr_core.joints import joints_from_named
from ctr_core.simulation import SensorNoise
from ctr_interfaces.msg import ControllerStatus

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
NOISE_FREE = ["sim.rotation_noise_std:=0.0", "sim.extension_noise_std:=0.0",
              "sim.tracking_noise_std:=0.0"]


def _reachable_goal(seed: int) -> np.ndarray:
    return ctr_core.load_robot().sample_tip(np.random.default_rng(seed), min_z=0.1).position


def _reach(controller_arguments: list[str], goal: np.ndarray, timeout: float,
           tolerance: float = 1e-3) -> None:
    with NodeProcess([executable("ctr_launch"), "lockstep:=true", "--without", "trajectory",
                      *NOISE_FREE, *controller_arguments]) as stack, TopicProbe() as probe:
        stack.wait_for(r"\[ctr_launch\] stack up in", timeout=60)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        # The policy subscribes volatile, and in lockstep says nothing before its first step:
        # give it the goal until its first status shows that it has it.
        try:
            probe.give_goal(publisher, goal, timeout=60)
        except TimeoutError as error:
            raise AssertionError(f"{error}; stack output:\n{stack.output}") from None
        try:
            done = probe.wait_for_messages(
                "/ctr/status", timeout=timeout,
                condition=lambda m: m.has_goal and m.success and m.steps > 0)[0]
        except TimeoutError as error:
            raise AssertionError(f"{error}; last status: {probe.messages['/ctr/status'][-1:]}; "
                                 f"{len(probe.messages['/ctr/tip_pose_true'])} true tips; "
                                 f"stack output:\n{stack.output}") from None
        assert done.error <= tolerance and done.goal_tolerance == pytest.approx(tolerance)
        # The true tip, published after that status, is within the tolerance too.
        since = Time.from_msg(done.header.stamp)

        def within(message: PoseStamped) -> bool:
            tip = message.pose.position
            return Time.from_msg(message.header.stamp) > since and \
                np.linalg.norm(np.array([tip.x, tip.y, tip.z]) - goal) <= tolerance

        probe.wait_for_messages("/ctr/tip_pose_true", condition=within, timeout=10)
        assert stack.stop() == 0, stack.output


def test_jacobian_baseline_reaches_a_goal() -> None:
    _reach(["policy.controller:=jacobian"], _reachable_goal(11), timeout=60)


def test_shipped_policies_reach_a_goal_within_1_mm() -> None:
    # In lockstep the ROS loop is the env's: each command answers the state before it, so the
    # node reaches what the env run by hand from full extension reaches (the default policy on
    # goal 17: 0.17 mm after 21 steps; ego_decay on goal 13: 0.44 mm after 12 steps).
    _reach([], _reachable_goal(17), timeout=60)
    _reach(["policy:=ego_decay"], _reachable_goal(13), timeout=60)


# The demo's sim noise: encoder noise off, so every published joint sample can be checked
# against eqs. 3-4 exactly; the tip tracking noise (0.8 mm) on, from the sim's seed 0.
DEMO_NOISE = {"rotation": 0.0, "extension": 0.0, "tracking": SensorNoise.paper().tracking}
DEMO_SEED = 0


def _demo(out) -> tuple[list[str], dict]:
    """One lockstep ``make demo`` run (the default policy), 15 s of sim time, with
    :data:`DEMO_NOISE`: its output lines and summary."""
    with NodeProcess([sys.executable, "-m", "ctr_bringup.demo", "--out", str(out),
                      "--duration", "15", "--settle", "5", f"sim.seed:={DEMO_SEED}",
                      *[f"sim.{kind}_noise_std:={std!r}" for kind, std in DEMO_NOISE.items()]
                      ]) as demo:
        assert demo.process.wait(timeout=180) == 0, demo.output
        demo.stop()
    return demo.lines, json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def demo_runs(tmp_path_factory) -> list[tuple[list[str], dict, Path]]:
    """Two lockstep demo runs: (output lines, summary, output folder) each."""
    runs = []
    for name in ("demo", "again"):
        out = tmp_path_factory.mktemp("stack") / name
        runs.append((*_demo(out), out))
    return runs


def test_demo_runs_are_identical_in_lockstep_and_the_bag_reads_back(demo_runs) -> None:
    (lines, summary, out), (again, summary_again, _) = demo_runs
    match = re.fullmatch(r"mean tracking error: (\d+\.\d+) mm", lines[-1])
    assert match, "\n".join(lines)
    assert float(match.group(1)) == pytest.approx(summary["mean_tracking_error_mm"], abs=0.01)
    # Both bags hold every message published from the recording's start (else the figures,
    # read from the bags, could differ by the recorder's losses alone).
    assert summary["bag_complete"] and summary_again["bag_complete"], "\n".join(
        line for line in lines + again if "incomplete" in line)
    # Every tick answered, and every goal in time (what determinism rests on).
    for run, run_summary in ((lines, summary), (again, summary_again)):
        assert run_summary["missed_ticks"] == 0 and not run_summary["late_goals"], "\n".join(
            line for line in run if "lockstep" in line or "late" in line)
    # Deterministic: the same figures, to the last digit, however loaded the machine.
    assert again[-1] == lines[-1]
    for key in ("mean_tracking_error_mm", "max_tracking_error_mm", "goals_counted", "commands"):
        assert summary_again[key] == summary[key], key
    # One command a tick (100 Hz of sim time); about 10 s counted.
    assert summary["mode"] == "lockstep"
    assert summary["command_rate_hz"] == pytest.approx(100.0, rel=1e-3)
    assert summary["goals_counted"] >= 45
    assert any(re.fullmatch(r"lockstep: real-time factor \d+\.\d+, 0 missed ticks", line)
               for line in lines)
    # What the default policy does on this circle with the tracking noise: the offline
    # noisy-circle figure of the policy (all three noises) is 1.11 mm.
    assert summary["mean_tracking_error_mm"] < 1.5
    assert (out / "tracking.png").stat().st_size > 10_000
    demo_output = "\n".join(lines)

    robot = ctr_core.load_robot()
    counts: dict[str, int] = {}
    with AnyReader([out / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        # Every topic was recordable, and hidden ones (the reach action's) were left out.
        assert "not recording" not in demo_output
        assert not [topic for topic in types if "/_" in topic], types
        assert types["/ctr/joint_delta"] == "ctr_interfaces/msg/JointDelta"
        assert types["/ctr/status"] == "ctr_interfaces/msg/ControllerStatus"
        assert types["/ctr/joint_states"] == "sensor_msgs/msg/JointState"
        assert types["/ctr/goal"] == "geometry_msgs/msg/PointStamped"
        assert types["/ctr/desired_path"] == "nav_msgs/msg/Path"
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == "/ctr/joint_states":
                message = reader.deserialize(raw, connection.msgtype)
                joints = joints_from_named(message.name, message.position)
                assert robot.is_valid(joints, tolerance=1e-9), joints
    assert counts["/ctr/joint_delta"] == summary["commands"]
    # One state a tick, each answered by one command; the recorder, best effort on that topic
    # as the sim offers it, may miss a few.
    assert counts["/ctr/joint_states"] >= 0.95 * counts["/ctr/joint_delta"]
    assert counts["/ctr/desired_path"] == 1


def test_the_ros_loop_in_lockstep_is_the_loop_evaluated_offline(demo_runs) -> None:
    """The demo's per-goal errors, from its bag, equal those of
    :func:`ctr_core.evaluation.follow_path` (what ``ctr-follow-path`` runs) for the same policy,
    goals, start (full extension), sensor noise and noise seed, each goal held 20 steps (the
    trajectory node's 0.2 s at 100 Hz): the deployed loop is the evaluated one, bit for bit."""
    import gymnasium as gym

    from ctr_bringup.demo import read_stream
    from ctr_core.evaluation import follow_path
    from ctr_core.runtime import DEFAULT_POLICY, PolicyRuntime
    from ctr_core.trajectories import segment_tracking_errors

    _, summary, out = demo_runs[0]
    streams = read_stream(out / "bag")
    goal_times, goals, _ = streams["/ctr/goal"]
    tip_times, tips, _ = streams["/ctr/tip_pose_true"]
    online, desired, _ = segment_tracking_errors(goal_times, goals, tip_times, tips)
    assert len(online) >= 70
    # Every goal from the first (of goals sent again with the same stamp, the last).
    last_of_its_time = np.r_[goal_times[1:] != goal_times[:-1], True]
    np.testing.assert_array_equal(desired, goals[last_of_its_time][:len(online)])

    robot = ctr_core.load_robot()
    runtime = PolicyRuntime.load(DEFAULT_POLICY, robot_digest=robot.description.digest())
    env = gym.make(ctr_core.ENV_ID, noise=DEMO_NOISE, robot=robot, **runtime.env_kwargs())
    offline = follow_path(env, runtime.act, desired, steps_per_goal=20, approach_steps=20,
                          seed=DEMO_SEED)
    offline_errors = np.linalg.norm(offline["achieved"] - offline["desired"], axis=1)
    np.testing.assert_array_equal(online, offline_errors)
    # And so the demo's figure is follow_path's over the goals the demo counts.
    counted = offline_errors[-summary["goals_counted"]:]
    assert summary["mean_tracking_error_mm"] == pytest.approx(counted.mean() * 1e3, abs=1e-12)
