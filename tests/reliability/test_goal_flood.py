"""A goal flood (the part in ``make test``; rates under load are the soak's,
``benchmarks/soak.py``), with the jacobian controller and with the shipped default policy:
10,000 goals at up to 1 kHz. The policy node keeps commanding through it, its memory stays
flat, and when the flood stops the goal in force is the last one published. The rates are
printed, not judged: they follow the machine's load."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.time import Time
from reliability_util import RELIABLE, counters, cpu_seconds, reachable_goal, running_loop
from ctr_ros_util.harness import goal_message, rss_kib

from ctr_interfaces.msg import ControllerStatus

GOAL_RATE_HZ = 1000.0  # at most; a loaded test process sends them slower
GOALS = 10_000
RSS_EVERY = 1_000  # goals between memory samples
MAX_RSS_GROWTH = 0.10


@pytest.mark.parametrize("controller", ["jacobian", "policy"])
def test_goal_flood_keeps_the_loop_memory_and_latest_goal(controller: str) -> None:
    centre = reachable_goal(10)
    with running_loop(controller=controller) as (sim, policy, probe):
        probe.subscribe("/diagnostics", DiagnosticArray, 10)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        probe.give_goal(publisher, centre)
        probe.wait_for_messages("/ctr/joint_delta", timeout=60)
        flood_cpu = cpu_seconds(policy.process.pid)

        # Goals on a 5 mm circle around a reachable point, each one new: one turn over the
        # whole flood, so no goal repeats (a repeat would let a status that lags a turn behind
        # pass for the last goal).
        rss: list[int] = []
        started = time.monotonic()
        for sent in range(GOALS):
            if sent % RSS_EVERY == 0:
                rss.append(rss_kib(policy.process.pid))
            angle = 2.0 * math.pi * sent / GOALS
            last = centre + 5e-3 * np.array([math.cos(angle), math.sin(angle), 0.0])
            publisher.publish(goal_message(last))
            delay = started + (sent + 1) / GOAL_RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        ended = time.monotonic()
        rss.append(rss_kib(policy.process.pid))
        end_cpu = cpu_seconds(policy.process.pid)
        goal_rate = GOALS / (ended - started)

        # Latest-goal semantics: the goal in force is the last one published.
        def latest(status: ControllerStatus) -> bool:
            return status.has_goal and [status.goal.x, status.goal.y, status.goal.z] == \
                [float(v) for v in last]

        probe.wait_for_messages("/ctr/status", timeout=30, condition=latest)
        statuses = probe.messages["/ctr/status"]
        first = next(index for index, status in enumerate(list(statuses)) if latest(status))
        after = probe.wait_for_messages("/ctr/status", first + 11, timeout=30)[first:]
        assert all(latest(status) for status in after), \
            [[status.goal.x, status.goal.y, status.goal.z] for status in after]
        assert policy.process.poll() is None and sim.process.poll() is None
        messages, times = probe.snapshot()
        assert policy.stop() == 0, policy.output
        assert sim.stop() == 0, sim.output

    # The loop went on: the sim applied commands all through the flood (its /diagnostics,
    # once a second: within every 2 s of them the count grew).
    flood_diagnostics = [message for message, at in zip(
        messages["/diagnostics"], times["/diagnostics"]) if started <= at <= ended]
    during = [counters(message)["commands"] for message in flood_diagnostics]
    seconds = [Time.from_msg(message.header.stamp).nanoseconds * 1e-9
               for message in flood_diagnostics]
    growth = (rss[-1] - rss[2]) / rss[2]  # after the first 2,000 goals
    report = (f"goals {goal_rate:.0f} Hz ({GOALS} sent), commands "
              f"{(during[-1] - during[0]) / max(seconds[-1] - seconds[0], 1e-9):.1f} Hz, "
              f"policy CPU {100 * (end_cpu - flood_cpu) / (ended - started):.0f} %, policy RSS "
              f"{rss[2]} -> {rss[-1]} KiB ({100 * growth:+.1f} %)")
    print(report)
    later = [next((j for j in range(i, len(seconds)) if seconds[j] - seconds[i] >= 2.0), None)
             for i in range(len(seconds))]
    assert len(during) >= 3 and all(during[j] > during[i] for i, j in enumerate(later)
                                    if j is not None), (report, during)
    assert growth < MAX_RSS_GROWTH, report
    assert "Traceback" not in policy.output + sim.output
