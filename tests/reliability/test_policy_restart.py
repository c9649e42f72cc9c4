"""The policy node killed and restarted, with the jacobian controller and with the shipped
default policy: with the loop running towards a goal, SIGKILL the policy node. The sim lives
on, keeps its state and keeps publishing, and with no controller the robot does not move. A
new policy node, given the goal again, resumes the loop and reaches it."""

from __future__ import annotations

import signal
import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.time import Time
from reliability_util import CONTROLLERS, RELIABLE, position, reachable_goal, running_loop
from ctr_ros_util.harness import NodeProcess, TopicProbe

import ctr_core


def _after(nanoseconds: int):
    """Messages stamped after ``nanoseconds`` (ROS time of this machine's clock)."""
    return lambda message: Time.from_msg(message.header.stamp).nanoseconds > nanoseconds


def _now(probe: TopicProbe) -> int:
    return probe.node.get_clock().now().nanoseconds


# Goals some 50 (jacobian) and 21 (the default policy) steps from full extension.
GOAL_SEED = {"jacobian": 12, "policy": 17}


@pytest.mark.parametrize("controller", ["jacobian", "policy"])
def test_policy_node_killed_and_restarted(controller: str) -> None:
    goal = reachable_goal(GOAL_SEED[controller])
    home = ctr_core.load_robot().forward(np.zeros(6)).position
    with running_loop(policy_name="policy 1", controller=controller) as (sim, policy, probe):
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        probe.give_goal(publisher, goal)
        probe.wait_for_messages("/ctr/status", timeout=60,
                                condition=lambda m: m.has_goal and m.steps >= 2)
        assert policy.stop(signal.SIGKILL) == -signal.SIGKILL
        killed = _now(probe)

        # No controller: the robot holds where the loop left it, the sim still publishes.
        # (A command sent just before the kill may still be applied: settle for 0.3 s.)
        settle = killed + 300_000_000
        held = probe.wait_for_messages("/ctr/tip_pose_true", 100, timeout=30,
                                       condition=_after(settle))
        tips = np.array([position(m) for m in held])
        np.testing.assert_array_equal(tips, np.broadcast_to(tips[0], tips.shape))
        assert np.linalg.norm(tips[0] - home) > 1e-3, "the loop had not moved the robot"
        assert np.linalg.norm(tips[0] - goal) > 1e-3, "the goal was reached before the kill"
        assert sim.process.poll() is None, sim.output
        assert not probe.wait_for_messages("/ctr/joint_delta", 0, condition=_after(settle))

        with NodeProcess(CONTROLLERS[controller], name="policy 2") as restarted:
            restarted.wait_for("waiting for a goal", timeout=60)
            started = _now(probe)
            taken = probe.give_goal(publisher, goal)  # a status of the new node: it had none
            assert _after(started)(taken)
            done = probe.wait_for_messages(
                "/ctr/status", timeout=60, condition=lambda m: (
                    _after(started)(m) and m.has_goal and m.success and m.steps > 0))[0]
            np.testing.assert_array_equal([done.goal.x, done.goal.y, done.goal.z], goal)
            resumed = probe.wait_for_messages("/ctr/joint_delta", condition=_after(started))
            assert len(resumed) >= 1
            # The new loop started from where the sim held the robot, not from full extension
            # (the status of its first step carries the tip that step was computed from).
            first = probe.wait_for_messages("/ctr/status", condition=lambda m: (
                _after(started)(m) and m.has_goal and m.steps == 1))[0]
            assert np.linalg.norm([first.tip.x - tips[0][0], first.tip.y - tips[0][1],
                                   first.tip.z - tips[0][2]]) < 1e-9
            assert restarted.stop() == 0, restarted.output
        assert sim.stop() == 0, sim.output
    assert "Traceback" not in sim.output
