"""Shared pieces of the reliability tests: the running sim + policy loop, random-weight
policies written by the exporter's own writer, message helpers, process memory."""

from __future__ import annotations

import contextlib
import math
import os
import time
from pathlib import Path
from typing import Iterator

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable

import ctr_core
from ctr_core.observation import POLICY_INPUT_SIZE, InputScaling
from ctr_interfaces.msg import ControllerStatus, JointDelta

NOISE_FREE = ["-p", "rotation_noise_std:=0.0", "-p", "extension_noise_std:=0.0",
              "-p", "tracking_noise_std:=0.0"]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
JACOBIAN_POLICY = [executable("ctr_policy_node"), "--ros-args", "-p", "controller:=jacobian"]
# The policy node as a user starts it: the shipped default policy.
DEFAULT_POLICY = [executable("ctr_policy_node")]
CONTROLLERS = {"jacobian": JACOBIAN_POLICY, "policy": DEFAULT_POLICY}


@contextlib.contextmanager
def running_loop(policy_name: str = "policy", controller: str = "jacobian"
                 ) -> Iterator[tuple[NodeProcess, NodeProcess, TopicProbe]]:
    """The noise-free sim and the policy node, both started, and a probe subscribed
    (reliable) to /ctr/status and /ctr/joint_delta; everything stops on exit.

    :param policy_name: the policy process's label in error messages
    :param controller: ``jacobian``, or ``policy`` (the shipped default policy)
    """
    with NodeProcess([executable("ctr_sim_node"), "--ros-args", *NOISE_FREE]) as sim, \
            NodeProcess(CONTROLLERS[controller], name=policy_name) as policy, \
            TopicProbe() as probe:
        sim.wait_for("simulating", timeout=60)
        policy.wait_for("waiting for a goal", timeout=60)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        probe.subscribe("/ctr/joint_delta", JointDelta, RELIABLE)
        yield sim, policy, probe


def write_random_policy(folder: Path, *, representation: str = "egocentric",
                        robot: ctr_core.Robot | None = None, seed: int = 0,
                        hidden: tuple[int, ...] = (16, 16)) -> Path:
    """An exported policy folder with random weights, written by ``ctr-export``'s
    :func:`write_policy` with :func:`policy_metadata` (the format a trained one has).

    :param folder: the policy folder to create
    :param representation: joint representation recorded in ``policy.json``
    :param robot: the robot it is "exported for" (default: Table I)
    :param seed: seed of the weights
    :param hidden: hidden layer widths
    :return: ``folder``
    """
    from ctr_training.export import policy_metadata, write_policy

    rng = np.random.default_rng(seed)
    widths = [POLICY_INPUT_SIZE, *hidden, 6]
    weights = [(rng.normal(0.0, 1.0 / math.sqrt(n_in), (n_out, n_in)),
                rng.normal(0.0, 0.1, n_out)) for n_in, n_out in zip(widths, widths[1:])]
    metadata = policy_metadata(
        representation=representation, scaling=InputScaling().to_dict(),
        max_extension_step=1e-3, max_rotation_step=math.radians(5.0), substeps=10,
        widths=widths, goal_tolerance=1e-3, robot=robot or ctr_core.load_robot(),
        source={"note": f"random weights (seed {seed}) for the reliability tests"})
    write_policy(folder, weights, metadata)
    return folder


def position(message: PoseStamped) -> np.ndarray:
    point = message.pose.position
    return np.array([point.x, point.y, point.z])


def delta_message(delta) -> JointDelta:
    message = JointDelta()
    message.header.frame_id = "ctr_base"
    message.delta_translation = [float(v) for v in delta[:3]]
    message.delta_rotation = [float(v) for v in delta[3:]]
    return message


def counters(message) -> dict[str, int]:
    """The counters of a sim node ``/diagnostics`` message by key."""
    return {item.key: int(item.value) for item in message.status[0].values}


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (s), from /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def reachable_goal(seed: int) -> np.ndarray:
    """The tip of random valid joints with z > 0.1 m: a goal the Table I robot reaches (from
    full extension the jacobian controller needs some 20-60 steps for the seeds used here;
    goals a few mm from the home tip, near the singular full extension, take far longer)."""
    return ctr_core.load_robot().sample_tip(np.random.default_rng(seed), min_z=0.1).position


def wait_for_publisher(probe, topic: str, timeout: float = 30.0) -> None:
    """Wait until the probe's subscription to ``topic`` has a matched publisher, so that no
    message sent from then on can be missed."""
    subscription = next(s for s in probe.node.subscriptions if s.topic_name == topic)
    deadline = time.monotonic() + timeout
    while subscription.get_publisher_count() < 1:
        if time.monotonic() > deadline:
            raise TimeoutError(f"no publisher matched {topic} within {timeout} s")
        time.sleep(0.02)
