"""The sim node killed and restarted under the shipped default policy, in real time and in
lockstep: with the loop running towards a goal, SIGKILL the sim. The policy node sends no
command on the stale measurements, and its /ctr/status says why (state
MEASUREMENT_STALE, also in lockstep, where its ROS clock stands still without the sim). A new
sim starts at full extension (in lockstep, its clock from zero); the policy node resumes on
its measurements, with the goal it had, and reaches it."""

from __future__ import annotations

import signal

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from reliability_util import DEFAULT_POLICY, NOISE_FREE, RELIABLE, reachable_goal
from ctr_ros_util.harness import NodeProcess, TopicProbe, executable

import ctr_core
from ctr_interfaces.msg import ControllerStatus, JointDelta

MEASUREMENT_TIMEOUT_S = 0.5  # the policy node's default
LOCKSTEP = {"realtime": ([], []),
            "lockstep": (["-p", "lockstep:=true"],
                         ["--ros-args", "-p", "lockstep:=true", "-p", "use_sim_time:=true"])}
GOAL_SEED = 17  # some 21 steps from full extension for the default policy


def _sim(arguments: list[str], name: str) -> NodeProcess:
    sim = NodeProcess([executable("ctr_sim_node"), "--ros-args", *NOISE_FREE, *arguments],
                      name=name)
    sim.wait_for("simulating", timeout=60)
    return sim


@pytest.mark.parametrize("mode", LOCKSTEP)
def test_sim_killed_and_restarted(mode: str) -> None:
    sim_arguments, policy_arguments = LOCKSTEP[mode]
    goal = reachable_goal(GOAL_SEED)
    home = ctr_core.load_robot().forward(np.zeros(6)).position
    with _sim(sim_arguments, "sim 1") as sim, \
            NodeProcess([*DEFAULT_POLICY, *policy_arguments], name="policy") as policy, \
            TopicProbe() as probe:
        policy.wait_for("waiting for a goal", timeout=60)
        probe.subscribe("/ctr/status", ControllerStatus, RELIABLE)
        probe.subscribe("/ctr/joint_delta", JointDelta, RELIABLE)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        probe.give_goal(publisher, goal)
        probe.wait_for_messages("/ctr/status", timeout=60, condition=lambda m: m.steps >= 3)
        assert sim.stop(signal.SIGKILL) == -signal.SIGKILL

        # Stale: said in the log once and in every status; no command goes out.
        stale = probe.wait_for_messages(
            "/ctr/status", timeout=10,
            condition=lambda m: m.state == ControllerStatus.STATE_MEASUREMENT_STALE)[0]
        assert "sending no commands" in stale.reason and stale.has_goal, stale
        policy.wait_for(rf"no measurement for {MEASUREMENT_TIMEOUT_S:g} s: sending no commands",
                        timeout=10)
        messages, _ = probe.snapshot()
        commands_when_stale = len(messages["/ctr/joint_delta"])
        assert not any(m.success for m in messages["/ctr/status"])  # not reached before
        since = len(messages["/ctr/status"])
        later = probe.wait_for_messages("/ctr/status", since + 5, timeout=10)[since:]
        assert all(m.state == ControllerStatus.STATE_MEASUREMENT_STALE for m in later), later
        assert len(probe.messages["/ctr/joint_delta"]) == commands_when_stale
        assert policy.process.poll() is None, policy.output

        # A new sim: the loop resumes from full extension with the goal in force.
        with _sim(sim_arguments, "sim 2") as restarted:
            policy.wait_for(r"measurements back after \d+\.\d\d s without: controlling again",
                            timeout=30)
            first = probe.wait_for_messages(
                "/ctr/status", timeout=30, condition=lambda m: (
                    m.state == ControllerStatus.STATE_CONTROLLING
                    and np.allclose([m.tip.x, m.tip.y, m.tip.z], home, atol=1e-9)))[0]
            np.testing.assert_array_equal([first.goal.x, first.goal.y, first.goal.z], goal)
            done = probe.wait_for_messages(
                "/ctr/status", timeout=60, condition=lambda m: (
                    m.success and m.state == ControllerStatus.STATE_CONTROLLING))[0]
            assert done.error <= 1e-3
            assert len(probe.messages["/ctr/joint_delta"]) > commands_when_stale
            if mode == "lockstep":  # the new timeline is seen and said
                assert "the sim restarted; starting over from its state" in policy.output
            assert restarted.stop() == 0, restarted.output
        assert policy.stop() == 0, policy.output
    assert "Traceback" not in policy.output
