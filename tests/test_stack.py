"""The whole stack as separate processes (ctr_launch): goals reached with the jacobian baseline
and with the shipped policy, a circle tracked and recorded by `ctr_demo`, the bag read back."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from rosutil import NodeProcess, TopicProbe, executable

import ctr_core
from ctr_core.joints import joints_from_named
from ctr_interfaces.msg import ControllerStatus

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
NOISE_FREE = ["sim.rotation_noise_std:=0.0", "sim.extension_noise_std:=0.0",
              "sim.tracking_noise_std:=0.0"]


def _reachable_goal(seed: int) -> np.ndarray:
    return ctr_core.load_robot().sample_tip(np.random.default_rng(seed), min_z=0.1).position


def _reach(controller_arguments: list[str], goal: np.ndarray, timeout: float,
           tolerance: float = 1e-3) -> None:
    with NodeProcess([executable("ctr_launch"), "--without", "trajectory", *NOISE_FREE,
                      *controller_arguments]) as stack, TopicProbe() as probe:
        stack.wait_for(r"\[ctr_launch\] stack up in", timeout=60)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        message = PointStamped()
        message.header.frame_id = "ctr_base"
        message.point.x, message.point.y, message.point.z = (float(v) for v in goal)
        publisher.publish(message)
        done = probe.wait_for_messages(
            "/ctr/status", timeout=timeout,
            condition=lambda m: m.has_goal and m.success and m.steps > 0)[0]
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


def test_shipped_policy_reaches_a_goal() -> None:
    # The plumbing, not the figures (those are evaluate.py's): the shipped policy, loaded by
    # the node, drives the robot to a goal it reaches in the env from full extension (goal 15:
    # 0.19 mm after 23 steps at 3 mm; it misses some goals, success 0.842 at 1 mm, goal 12
    # among them). 3 mm (also the policy's tolerance input) leaves margin for the ROS loop,
    # whose measurements are not in lockstep with its commands as the env's are.
    _reach(["policy.policy:=ego_decay", "policy.goal_tolerance:=0.003"],
           _reachable_goal(15), timeout=60, tolerance=3e-3)


def test_demo_tracks_a_circle_and_the_bag_reads_back(tmp_path) -> None:
    out = tmp_path / "demo"
    # Encoder noise off, so every published joint sample can be checked against eqs. 3-4
    # exactly; the tip tracking noise (0.8 mm) stays on. A goal every 0.5 s rather than the
    # default 0.2 s: the loop runs in real time, and on a loaded machine (a CI run beside a
    # training run: 14.5 mm) too few steps fitted in 0.2 s.
    with NodeProcess([sys.executable, "-m", "ctr_bringup.demo", "--out", str(out),
                      "--duration", "30", "--settle", "6", "controller:=jacobian",
                      "sim.extension_noise_std:=0.0", "sim.rotation_noise_std:=0.0",
                      "trajectory.period_s:=0.5"]) as demo:
        assert demo.process.wait(timeout=180) == 0, demo.output
        demo.stop()
    last = demo.lines[-1]
    match = re.fullmatch(r"mean tracking error: (\d+\.\d+) mm", last)
    assert match, demo.output
    summary = json.loads((out / "summary.json").read_text())
    assert float(match.group(1)) == pytest.approx(summary["mean_tracking_error_mm"], abs=0.01)
    # Loose: under load the loop slows and fewer steps fit in each goal period.
    assert summary["mean_tracking_error_mm"] < 8.0 and summary["goals_counted"] >= 20
    assert (out / "tracking.png").stat().st_size > 10_000

    robot = ctr_core.load_robot()
    counts: dict[str, int] = {}
    with AnyReader([out / "bag"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        # Every topic was recordable, and hidden ones (the reach action's) were left out.
        assert "not recording" not in demo.output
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
    # The controller acts only on a joint state newer than its last command, so the sim sent
    # at least as many joint states as there are commands; the recorder, best effort on that
    # topic as the sim offers it, may miss a few. Not a rate: under load the sim publishes
    # fewer than its 100 Hz (865 joint states in 30 s once, beside two training runs).
    assert counts["/ctr/joint_states"] >= 0.9 * counts["/ctr/joint_delta"]
    assert counts["/ctr/desired_path"] == 1
    # The loop ran near its rate (100 Hz) on this shared machine: a loose floor only, the
    # benchmark script measures it.
    assert summary["command_rate_hz"] > 20
