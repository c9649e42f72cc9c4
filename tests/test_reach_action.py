"""The policy node's ``/ctr/reach`` action with the shipped default policy on the noise-free
sim, in lockstep (one stack for the module; each test starts from the sim's reset). Timeouts
run on the sim clock.

Goals are chosen where the default policy reaches 1 mm from full extension in the env with
margin (goal 17: 0.17 mm after 21 steps), and ``UNREACHABLE`` is a valid goal (in front of
the base, nearer than the innermost tube is long) far outside the workspace, so a reach to it
runs until it is cancelled, preempted or timed out.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PointStamped, PoseStamped
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable, goal_message, wait_future

import ctr_core
from ctr_interfaces.action import Reach
from ctr_interfaces.msg import ControllerStatus, JointDelta
from ctr_interfaces.srv import Reset

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
NOISE_FREE = ["-p", "rotation_noise_std:=0.0", "-p", "extension_noise_std:=0.0",
              "-p", "tracking_noise_std:=0.0"]
LOCKSTEP = ["-p", "lockstep:=true", "-p", "use_sim_time:=true"]
UNREACHABLE = np.array([0.3, 0.0, 0.02])
TIMEOUT = 60.0


def _reachable_goal(seed: int) -> np.ndarray:
    return ctr_core.load_robot().sample_tip(np.random.default_rng(seed), min_z=0.1).position


def _motionless(commands: list[JointDelta]) -> bool:
    return all(not any(m.delta_translation) and not any(m.delta_rotation) for m in commands)


def _reach_goal(target: np.ndarray, tolerance: float = 0.0, timeout_s: float = 0.0,
                frame: str = "ctr_base") -> Reach.Goal:
    goal = Reach.Goal(target=goal_message(target, frame), tolerance=tolerance)
    goal.timeout.sec = int(timeout_s)
    goal.timeout.nanosec = int(round((timeout_s - int(timeout_s)) * 1e9))
    return goal


class Stack:
    """The running sim and policy nodes, and a probe with an action client."""

    def __init__(self, probe: TopicProbe, policy: NodeProcess) -> None:
        self.probe = probe
        self.policy = policy
        self.client = ActionClient(probe.node, Reach, "/ctr/reach")
        assert self.client.wait_for_server(timeout_sec=TIMEOUT)
        self.reset_client = probe.node.create_client(Reset, "/ctr/reset")
        assert self.reset_client.wait_for_service(timeout_sec=TIMEOUT)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        probe.subscribe("/ctr/joint_delta", JointDelta, RELIABLE)
        probe.subscribe("/ctr/tip_pose_true", PoseStamped, RELIABLE)
        self.goal_publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)

    def reset(self) -> None:
        """Back to full extension, with no goal in the controller."""
        mark = self.mark()
        assert wait_future(self.reset_client.call_async(Reset.Request(use_joints=False))).success
        self.after(mark, "/ctr/status", condition=lambda m: not m.has_goal)

    def send(self, goal: Reach.Goal, feedback: list | None = None):
        """The goal's handle, once the server has answered (accepted or not)."""
        callback = None if feedback is None else (lambda m: feedback.append(m.feedback))
        return wait_future(self.probe.in_spin_thread(self.client.send_goal_async, goal,
                                                     callback))

    def result(self, handle):
        """The goal's final status and result."""
        return wait_future(self.probe.in_spin_thread(handle.get_result_async))

    def cancel(self, handle):
        """The server's answer to cancelling the goal."""
        return wait_future(self.probe.in_spin_thread(handle.cancel_goal_async))

    def mark(self) -> dict[str, int]:
        """How many messages each topic has had so far: a point to wait from."""
        messages, _ = self.probe.snapshot()
        return {topic: len(values) for topic, values in messages.items()}

    def after(self, mark: dict[str, int], topic: str, condition=lambda m: True,
              count: int = 1) -> list:
        """``count`` messages on ``topic`` received after ``mark`` that meet ``condition``."""
        def meeting(new: list) -> list | None:
            found = [m for m in new if condition(m)]
            return found if len(found) >= count else None
        return self._poll(topic, mark[topic], meeting, f"{count} on {topic} after the mark")

    def from_first(self, topic: str, condition, count: int) -> list:
        """``count`` messages on ``topic`` from now on, starting at the first that meets
        ``condition``. A status the node sent just before the change a test waits for (an
        action result, another endpoint) can still arrive after it; one node's messages on a
        topic arrive in order, so what follows the first that shows the change comes after it.
        """
        def from_the_change(new: list) -> list | None:
            first = next((index for index, message in enumerate(new) if condition(message)),
                         None)
            if first is None or len(new) - first < count:
                return None
            return new[first:first + count]
        return self._poll(topic, self.mark()[topic], from_the_change,
                          f"{count} on {topic} from the change on")

    def _poll(self, topic: str, start: int, pick, wanted: str) -> list:
        """What ``pick`` returns from the messages on ``topic`` after the first ``start``,
        once it returns anything but None."""
        deadline = time.monotonic() + TIMEOUT
        while True:
            messages, _ = self.probe.snapshot()
            picked = pick(messages[topic][start:])
            if picked is not None:
                return picked
            assert time.monotonic() < deadline, f"no {wanted}"
            time.sleep(0.01)


@pytest.fixture(scope="module")
def stack():
    with NodeProcess([executable("ctr_policy_node"), "--ros-args", *LOCKSTEP]) as policy, \
            NodeProcess([executable("ctr_sim_node"), "--ros-args", *NOISE_FREE,
                         "-p", "lockstep:=true"]) as sim, \
            TopicProbe("reach_probe") as probe:
        policy.wait_for("waiting for a goal", timeout=TIMEOUT)
        sim.wait_for("simulating", timeout=TIMEOUT)
        stack = Stack(probe, policy)
        # A lockstep stack holds its first tick until the first goal, and publishes no status
        # while it holds: one reach starts its clock, so that each test, run alone or after
        # others, finds it running (with no goal once the reach is over).
        stack.reset()
        started = stack.result(stack.send(_reach_goal(_reachable_goal(17), timeout_s=30.0)))
        assert started.status == GoalStatus.STATUS_SUCCEEDED, started.result.error_msg
        yield stack
        assert policy.stop() == 0, policy.output
        assert sim.stop() == 0, sim.output


def test_a_reach_succeeds_within_its_tolerance_with_feedback(stack: Stack) -> None:
    stack.reset()
    target = _reachable_goal(17)
    feedback: list = []
    handle = stack.send(_reach_goal(target, timeout_s=30.0), feedback)
    assert handle.accepted
    answer = stack.result(handle)
    result = answer.result
    assert answer.status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    assert result.success and result.error_code == Reach.Result.NONE
    assert 0.0 <= result.error <= 1e-3 and result.steps > 0
    assert feedback and all(f.error > 1e-3 for f in feedback)
    assert [f.steps for f in feedback] == sorted(f.steps for f in feedback)
    # The robot stops there: no goal, no motion, and the true tip stays within the tolerance.
    done = stack.mark()
    idle = stack.from_first("/ctr/status", lambda m: not m.has_goal, count=10)
    assert all(not m.has_goal and math.isnan(m.error) for m in idle)
    assert _motionless(stack.after(done, "/ctr/joint_delta", count=10))
    tip = stack.after(done, "/ctr/tip_pose_true", count=10)[-1].pose.position
    assert np.linalg.norm(np.array([tip.x, tip.y, tip.z]) - target) <= 1e-3


@pytest.mark.parametrize("goal, why", [
    (_reach_goal(np.array([0.0, 0.0, -0.05])), "out of reach"),
    (_reach_goal(np.array([0.0, 0.0, 0.6])), "out of reach"),
    (_reach_goal(np.array([math.nan, 0.0, 0.2])), "not finite"),
    (_reach_goal(np.array([0.05, 0.0, 0.2]), frame="world"), "frame 'world'"),
    (_reach_goal(np.array([0.05, 0.0, 0.2]), tolerance=-1e-3), "tolerance"),
    (_reach_goal(np.array([0.05, 0.0, 0.2]), tolerance=math.inf), "tolerance"),
    (_reach_goal(np.array([0.05, 0.0, 0.2]), timeout_s=-1.0), "timeout"),
])
def test_bad_reach_goals_are_rejected_as_topic_goals_are(stack: Stack, goal, why) -> None:
    start = len(stack.policy.lines)
    before = stack.probe.wait_for_messages("/ctr/status")[-1].rejected_commands
    assert not stack.send(goal).accepted
    stack.policy.wait_for(f"reach goal rejected: .*{why}", start=start)
    stack.probe.wait_for_messages("/ctr/status",
                                  condition=lambda m: m.rejected_commands == before + 1)


def test_cancelling_a_reach_stops_all_motion(stack: Stack) -> None:
    stack.reset()
    feedback: list = []
    handle = stack.send(_reach_goal(UNREACHABLE), feedback)
    assert handle.accepted
    started = stack.mark()
    assert not _motionless(stack.after(started, "/ctr/joint_delta", count=5))
    answer = stack.cancel(handle)
    assert answer.goals_canceling, "the cancel request was refused"
    final = stack.result(handle)
    assert final.status == GoalStatus.STATUS_CANCELED
    assert not final.result.success and final.result.error_code == Reach.Result.CANCELED
    assert feedback
    # Every tick after the end is answered with no motion.
    assert _motionless(stack.after(stack.mark(), "/ctr/joint_delta", count=20))


def test_a_reach_times_out(stack: Stack) -> None:
    stack.reset()
    handle = stack.send(_reach_goal(UNREACHABLE, timeout_s=0.5))
    answer = stack.result(handle)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == Reach.Result.TIMEOUT
    assert "timed out" in answer.result.error_msg and answer.result.error > 0.05


def test_a_topic_goal_or_a_new_reach_preempts_a_running_reach(stack: Stack) -> None:
    stack.reset()
    first = stack.send(_reach_goal(UNREACHABLE))
    stack.after(stack.mark(), "/ctr/joint_delta", count=2)
    stack.goal_publisher.publish(goal_message(UNREACHABLE * 0.5))
    answer = stack.result(first)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == Reach.Result.PREEMPTED
    assert "/ctr/goal" in answer.result.error_msg
    # The topic goal took over, and stays.
    topic_goal = pytest.approx(UNREACHABLE[0] * 0.5)
    statuses = stack.from_first("/ctr/status", lambda m: m.goal.x == topic_goal, count=5)
    assert all(m.has_goal and m.goal.x == topic_goal for m in statuses)

    second = stack.send(_reach_goal(UNREACHABLE))
    stack.after(stack.mark(), "/ctr/joint_delta", count=2)
    third = stack.send(_reach_goal(UNREACHABLE * 0.9))
    answer = stack.result(second)
    assert answer.status == GoalStatus.STATUS_ABORTED
    assert answer.result.error_code == Reach.Result.PREEMPTED
    assert "new reach goal" in answer.result.error_msg
    stack.cancel(third)
    assert stack.result(third).status == GoalStatus.STATUS_CANCELED
