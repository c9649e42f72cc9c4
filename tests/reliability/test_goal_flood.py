"""Goals at 1 kHz for 10 s (the part in ``make test``; the long soak is
``benchmarks/soak.py``), with the jacobian controller and with the shipped default policy: the
policy node keeps commanding near its rate, its memory stays flat, and when the flood stops
the goal in force is the last one published."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.time import Time
from reliability_util import (RELIABLE, counters, cpu_seconds, reachable_goal, rss_kib,
                              running_loop)
from rosutil import goal_message

from ctr_interfaces.msg import ControllerStatus

GOAL_RATE_HZ = 1000.0
FLOOD_S = 10.0
BASELINE_S = 5.0
# The controller runs at up to 100 Hz, but on a shared 2-core machine the loop alone may run
# far slower (21 Hz measured here with two training runs beside it). So the command rate
# under the flood is compared with the rate just before it, on the same machine, plus a loose
# absolute floor; the soak script (benchmarks/soak.py) reports the figures. The command rate
# is the sim's own count of applied commands (/diagnostics, 1 Hz), which a test process busy
# publishing cannot undercount.
MIN_RATE_RATIO = 0.25
MIN_COMMAND_RATE_HZ = 10.0
MIN_GOAL_RATE_HZ = 500.0
MAX_RSS_GROWTH = 0.10


@pytest.mark.parametrize("controller", ["jacobian", "policy"])
def test_goal_flood_keeps_rate_memory_and_latest_goal(controller: str) -> None:
    centre = reachable_goal(10)
    with running_loop(controller=controller) as (sim, policy, probe):
        probe.subscribe("/diagnostics", DiagnosticArray, 10)
        publisher = probe.publisher("/ctr/goal", PointStamped, RELIABLE)
        probe.give_goal(publisher, centre)
        probe.wait_for_messages("/ctr/joint_delta", timeout=60)
        baseline_started = time.monotonic()
        baseline_cpu = cpu_seconds(policy.process.pid)
        time.sleep(BASELINE_S)  # the loop's own rate, measured from the receive times below
        flood_cpu = cpu_seconds(policy.process.pid)

        # Goals on a 5 mm circle around a reachable point, on a 1 ms schedule, each one new:
        # one turn over the whole flood, so no goal repeats (a repeat would let a status that
        # lags a turn behind pass for the last goal).
        goals_in_flood = int(GOAL_RATE_HZ * FLOOD_S) + 1
        rss: dict[int, int] = {}
        sent = 0
        started = time.monotonic()
        while (elapsed := time.monotonic() - started) < FLOOD_S:
            second = int(elapsed)
            if second not in rss:
                rss[second] = rss_kib(policy.process.pid)
            angle = 2.0 * math.pi * sent / goals_in_flood
            last = centre + 5e-3 * np.array([math.cos(angle), math.sin(angle), 0.0])
            publisher.publish(goal_message(last))
            sent += 1
            delay = started + sent / GOAL_RATE_HZ - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        ended = time.monotonic()
        rss["end"] = rss_kib(policy.process.pid)
        end_cpu = cpu_seconds(policy.process.pid)
        goal_rate = sent / (ended - started)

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

    def command_rate_between(start: float, end: float) -> float:
        """Commands the sim applied per second, from its /diagnostics received in the window."""
        inside = [message for message, at in zip(messages["/diagnostics"], times["/diagnostics"])
                  if start <= at <= end]
        assert len(inside) >= 3, f"{len(inside)} diagnostics between {start} and {end}"
        first, last = inside[0], inside[-1]
        seconds = (Time.from_msg(last.header.stamp).nanoseconds
                   - Time.from_msg(first.header.stamp).nanoseconds) * 1e-9
        return (counters(last)["commands"] - counters(first)["commands"]) / seconds

    baseline_rate = command_rate_between(baseline_started, started)
    command_rate = command_rate_between(started, ended)
    growth = (rss["end"] - rss[2]) / rss[2]
    report = (f"goals {goal_rate:.0f} Hz ({sent} sent), commands {command_rate:.1f} Hz "
              f"(before the flood {baseline_rate:.1f} Hz), policy CPU "
              f"{100 * (end_cpu - flood_cpu) / (ended - started):.0f} % (before "
              f"{100 * (flood_cpu - baseline_cpu) / (started - baseline_started):.0f} %), "
              f"policy RSS {rss[2]} -> {rss['end']} KiB ({100 * growth:+.1f} %)")
    print(report)
    assert goal_rate >= MIN_GOAL_RATE_HZ, report
    assert command_rate >= max(MIN_COMMAND_RATE_HZ, MIN_RATE_RATIO * baseline_rate), report
    assert growth < MAX_RSS_GROWTH, report
    assert "Traceback" not in policy.output + sim.output
