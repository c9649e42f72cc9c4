"""/ctr/joint_delta flood (issue item 1): valid, NaN, inf and huge commands mixed, at 100 Hz,
into a noise-free sim. Every published joint sample stays finite and valid (eqs. 3-4), the
non-finite commands are rejected and counted exactly on /diagnostics, the huge ones limited
and counted, the warnings throttled, and the final state is that of the finite commands
alone."""

from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from reliability_util import NOISE_FREE, counters, delta_message, position
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable
from sensor_msgs.msg import JointState

import ctr_core
from ctr_core.joints import joints_from_named
from ctr_core.simulation import SimulatedRobot, StepLimits
from ctr_interfaces.msg import JointDelta

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
PACE_S = 0.01  # 100 Hz, the controller's rate
# The sim keeps 10 commands (reliable, depth 10): a batch of 10 never overflows it, and the
# next batch goes out once /diagnostics has counted the previous one.
BATCH = 10
BATCHES = 8


def _commands(rng: np.random.Generator, bound: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """One batch: 5 non-finite, 2 huge finite, 3 valid commands, shuffled."""
    kinds = []
    for _ in range(5):
        delta = rng.uniform(-1, 1, 6) * bound
        delta[rng.integers(6)] = rng.choice([np.nan, np.inf, -np.inf])
        kinds.append(("non-finite", delta))
    for _ in range(2):
        delta = rng.uniform(-1, 1, 6) * bound
        delta[rng.integers(6)] = rng.choice([1e6, -1e300, 1.7e308])
        kinds.append(("huge", delta))
    kinds += [("valid", rng.uniform(-1, 1, 6) * bound) for _ in range(3)]
    return [kinds[i] for i in rng.permutation(len(kinds))]


def test_mixed_command_flood_keeps_the_joints_valid() -> None:
    robot = ctr_core.load_robot()
    limits = StepLimits(1e-3, math.radians(5.0), 10)
    with NodeProcess([executable("ctr_sim_node"), "--ros-args", *NOISE_FREE,
                      "-p", "rate_hz:=100"]) as sim, TopicProbe() as probe:
        sim.wait_for("simulating", timeout=60)
        probe.subscribe("/ctr/joint_states", JointState, qos_profile_sensor_data)
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        probe.subscribe("/diagnostics", DiagnosticArray, 10)
        publisher = probe.publisher("/ctr/joint_delta", JointDelta, RELIABLE)
        probe.wait_for_messages("/ctr/joint_states", timeout=30)

        rng = np.random.default_rng(2024)
        sent: list[tuple[str, np.ndarray]] = []
        started = time.monotonic()
        for _ in range(BATCHES):
            for kind, delta in _commands(rng, limits.delta_bound):
                publisher.publish(delta_message(delta))
                sent.append((kind, delta))
                time.sleep(PACE_S)  # pace only; the condition below waits for the sim
            probe.wait_for_messages("/diagnostics", timeout=30, condition=lambda m, n=len(sent):
                                    counters(m)["commands"] + counters(m)["rejected_commands"]
                                    == n)
        flood_s = time.monotonic() - started

        non_finite = sum(kind == "non-finite" for kind, _ in sent)
        huge = sum(kind == "huge" for kind, _ in sent)
        final = counters(probe.messages["/diagnostics"][-1])
        assert final["rejected_commands"] == non_finite
        assert final["commands"] == len(sent) - non_finite
        assert final["limited_commands"] == huge  # the valid ones are within the bounds
        assert final["failed_solves"] == 0

        # The state after the flood is the finite commands' state (ctr_core replay).
        replay = SimulatedRobot(robot, limits)
        for kind, delta in sent:
            if kind != "non-finite":
                replay.apply_delta(delta)
        now = probe.node.get_clock().now()
        after = probe.wait_for_messages(
            "/ctr/tip_pose_true", condition=lambda m: Time.from_msg(m.header.stamp) > now)[0]
        np.testing.assert_allclose(position(after), replay.state.position, atol=1e-9)
        assert sim.stop() == 0, sim.output

    # Every joint sample received (100 Hz for the whole flood) was finite and valid.
    samples = probe.messages["/ctr/joint_states"]
    assert len(samples) > 50 * flood_s, (len(samples), flood_s)
    for message in samples:
        joints = joints_from_named(list(message.name), list(message.position))
        assert np.all(np.isfinite(joints)) and robot.is_valid(joints, tolerance=1e-9), joints
    for message in probe.messages["/ctr/tip_pose_true"]:
        assert np.all(np.isfinite(position(message)))

    # Warnings: present, but throttled to about one a second, far fewer than the commands.
    rejected_lines = [line for line in sim.lines if "rejected joint_delta" in line]
    limited_lines = [line for line in sim.lines if "beyond the step bounds" in line]
    assert 1 <= len(rejected_lines) <= flood_s + 2, (len(rejected_lines), flood_s)
    assert 1 <= len(limited_lines) <= flood_s + 2, (len(limited_lines), flood_s)
    assert len(rejected_lines) < non_finite / 2
    assert all("WARN" in line for line in rejected_lines + limited_lines)
