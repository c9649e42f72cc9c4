"""Closed-loop benchmark of the ROS stack: loop rate, joint_states -> joint_delta latency,
controller step time, and tracking error on the default circle, for the shipped policy and
the jacobian baseline side by side (same machine, same run).

    .venv/bin/python benchmarks/bench_loop.py [--seconds 40] [--settle 8]
                                              [--policy DIR] [--controllers policy jacobian]

Each controller gets a fresh stack (ctr_launch: sim with the paper's noise, trajectory on
the circle, policy node at 100 Hz). A probe node in this process records the topics:

* loop rate: joint_delta messages per second over the run;
* latency: ``/ctr/status`` ``measurement_age``: from the stamp of the joint_states and
  tip_pose a command was computed from to the command's stamp (one clock: same machine);
* step time: ``/ctr/status`` ``step_time``, the controller's compute time per step;
* tracking error: the true tip at the end of each goal's period against the goal
  (``ctr_core.trajectories.segment_tracking_errors``), after ``--settle`` seconds of approach.

Targets (issue 6): >= 100 Hz loop, policy step p99 <= 5 ms.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ctr_ros_util.harness import NodeProcess, TopicProbe, executable


def run(controller: str, seconds: float, settle: float, policy: str | None) -> dict:
    from geometry_msgs.msg import PointStamped, PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from ctr_core.trajectories import segment_tracking_errors
    from ctr_interfaces.msg import ControllerStatus, JointDelta

    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    overrides = [f"policy.controller:={controller}"]
    if policy:
        overrides.append(f"policy.policy:={policy}")
    with NodeProcess([executable("ctr_launch"), *overrides]) as stack, \
            TopicProbe("bench_probe") as probe:
        for topic, kind, qos in (("/ctr/joint_delta", JointDelta, reliable),
                                 ("/ctr/status", ControllerStatus, reliable),
                                 ("/ctr/goal", PointStamped, reliable),
                                 ("/ctr/tip_pose_true", PoseStamped, reliable)):
            probe.subscribe(topic, kind, qos)
        stack.wait_for(r"\[policy\].*waiting for a goal", timeout=120)
        probe.wait_for_messages("/ctr/joint_delta", timeout=120)
        time.sleep(seconds)  # the measurement window itself
        messages, times = probe.snapshot()
        stack.stop()

    delta_times = times["/ctr/joint_delta"]
    stepped = [m for m in messages["/ctr/status"] if m.steps > 0]
    latency = np.array([m.measurement_age for m in stepped])
    step_times = np.array([m.step_time for m in stepped])

    def stamp(message) -> float:
        return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9

    goal_messages = messages["/ctr/goal"]
    tip_messages = messages["/ctr/tip_pose_true"]
    first_command = stamp(messages["/ctr/joint_delta"][0])
    errors, _, _ = segment_tracking_errors(
        [stamp(m) for m in goal_messages],
        [[m.point.x, m.point.y, m.point.z] for m in goal_messages],
        [stamp(m) for m in tip_messages],
        [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in tip_messages],
        start_time=first_command + settle)
    span = delta_times[-1] - delta_times[0]
    return {
        "controller": controller,
        "seconds": float(span),
        "loop_rate_hz": float((len(delta_times) - 1) / span),
        "latency_ms_p50": float(np.percentile(latency, 50) * 1e3),
        "latency_ms_p99": float(np.percentile(latency, 99) * 1e3),
        "step_ms_p50": float(np.percentile(step_times, 50) * 1e3),
        "step_ms_p99": float(np.percentile(step_times, 99) * 1e3),
        "goals_counted": int(len(errors)),
        "mean_tracking_error_mm": float(errors.mean() * 1e3) if len(errors) else float("nan"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=40.0)
    parser.add_argument("--settle", type=float, default=8.0)
    parser.add_argument("--policy", default=None, help="a shipped policy's name or a policy "
                        "directory (default: the node's own)")
    parser.add_argument("--controllers", nargs="+", default=["policy", "jacobian"],
                        choices=["policy", "jacobian"])
    parser.add_argument("--json", type=Path, default=None, help="write the rows here")
    arguments = parser.parse_args()
    rows = [run(controller, arguments.seconds, arguments.settle, arguments.policy)
            for controller in arguments.controllers]
    header = ("controller", "loop Hz", "latency p50/p99 ms", "step p50/p99 ms",
              "tracking mm (goals)")
    print(" | ".join(header))
    for row in rows:
        print(f"{row['controller']} | {row['loop_rate_hz']:.1f} | "
              f"{row['latency_ms_p50']:.2f} / {row['latency_ms_p99']:.2f} | "
              f"{row['step_ms_p50']:.2f} / {row['step_ms_p99']:.2f} | "
              f"{row['mean_tracking_error_mm']:.2f} ({row['goals_counted']})")
    if arguments.json:
        arguments.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
