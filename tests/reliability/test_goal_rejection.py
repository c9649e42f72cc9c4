"""/ctr/goal faults (issue item 2), with the jacobian controller and with the shipped default
policy, noise-free sim: a NaN goal, goals out
of reach (1 m away, behind the base) and a goal in another frame are each rejected with a
warning naming the reason and counted in /ctr/status; with no goal ever accepted no command
goes out and the robot does not move. A valid goal is then reached, and a bad goal after it
leaves the valid goal in force."""

from __future__ import annotations

import time

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PoseStamped
from reliability_util import (RELIABLE, position, reachable_goal, running_loop,
                              wait_for_publisher)
from ctr_ros_util.harness import NodeProcess, TopicProbe, goal_message

from ctr_interfaces.msg import ControllerStatus

THROTTLE_S = 1.0  # the policy node's warnings are throttled to one a second

BAD_GOALS = [
    (goal_message([np.nan, 0.0, 0.2]), r"goal rejected: not finite"),
    (goal_message([0.0, 0.0, 1.0]), r"goal rejected: .* out of reach"),  # 1 m from the base
    (goal_message([0.05, 0.0, -0.01]), r"goal rejected: .* out of reach"),  # z < 0
    (goal_message([0.1, 0.0, 0.25], frame_id="world"),
     r"goal rejected: frame 'world' is not 'ctr_base'"),
]


def _goal(status: ControllerStatus) -> np.ndarray:
    return np.array([status.goal.x, status.goal.y, status.goal.z])


def _reject(probe: TopicProbe, policy: NodeProcess, publisher, message: PointStamped,
            warning: str, count: int) -> None:
    """Publish a bad goal; wait for its warning line and for the count in /ctr/status."""
    start = len(policy.lines)
    time.sleep(THROTTLE_S + 0.1)  # past the throttle of the previous warning
    publisher.publish(message)
    policy.wait_for(warning, timeout=30, start=start)
    probe.wait_for_messages("/ctr/status", timeout=30,
                            condition=lambda m: m.rejected_commands == count)


# A valid goal each controller reaches from full extension (the default policy on goal 17:
# 0.17 mm after 21 steps in the env).
VALID_GOAL_SEED = {"jacobian": 10, "policy": 17}


@pytest.mark.parametrize("controller", ["jacobian", "policy"])
def test_bad_goals_are_rejected_and_the_robot_stays(controller: str) -> None:
    with running_loop(controller=controller) as (sim, policy, probe):
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        wait_for_publisher(probe, "/ctr/joint_delta")  # so that no command could be missed
        home = position(probe.wait_for_messages("/ctr/tip_pose_true", timeout=30)[0])
        idle = probe.wait_for_messages("/ctr/status", timeout=30)[0]
        assert not idle.has_goal and idle.rejected_commands == 0

        for count, (message, warning) in enumerate(BAD_GOALS, start=1):
            _reject(probe, policy, publisher, message, warning, count)
        # Status still going out (rate_hz when idle), still without a goal, after them all.
        since = len(probe.messages["/ctr/status"])
        later = probe.wait_for_messages("/ctr/status", since + 20, timeout=30)[since:]
        assert all(not m.has_goal and m.steps == 0 and m.rejected_commands == len(BAD_GOALS)
                   for m in later)
        assert probe.messages["/ctr/joint_delta"] == []
        tips = np.array([position(m) for m in probe.messages["/ctr/tip_pose_true"]])
        assert len(tips) > 50
        np.testing.assert_array_equal(tips, np.broadcast_to(home, tips.shape))

        # A valid goal is reached.
        goal = reachable_goal(VALID_GOAL_SEED[controller])
        publisher.publish(goal_message(goal))
        done = probe.wait_for_messages(
            "/ctr/status", timeout=90,
            condition=lambda m: m.has_goal and m.success and m.steps > 0)[0]
        np.testing.assert_array_equal(_goal(done), goal)
        assert len(probe.messages["/ctr/joint_delta"]) > 0

        # Bad goals after it are rejected; the valid goal stays, the robot stays on it.
        for count, (message, warning) in enumerate(BAD_GOALS[:2], start=len(BAD_GOALS) + 1):
            _reject(probe, policy, publisher, message, warning, count)
        since = len(probe.messages["/ctr/status"])
        later = probe.wait_for_messages("/ctr/status", since + 20, timeout=30)[since:]
        for status in later:
            assert status.has_goal and status.rejected_commands == len(BAD_GOALS) + 2
            np.testing.assert_array_equal(_goal(status), goal)
        assert later[-1].error <= 1e-3, later[-1].error
        assert policy.stop() == 0, policy.output
        assert sim.stop() == 0, sim.output
    assert "Traceback" not in policy.output + sim.output
