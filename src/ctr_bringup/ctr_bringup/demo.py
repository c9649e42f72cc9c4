"""``make demo``: the closed loop on a circle, recorded, then measured from the bag.

Runs the stack with ``ctr_launch`` in lockstep (``--realtime``: on wall-clock time) for
``--duration`` seconds of sim time: the sim with the paper's noise,
the policy node with the shipped robust ego-decay policy (or ``policy:=NAME_OR_DIR``, or
``controller:=jacobian``: every ``ctr_launch`` argument and override is passed on), the
trajectory node on the default circle, and the recorder. Then it reads the bag back and
computes the tracking error from ``/ctr/tip_pose_true`` against ``/ctr/goal``, as
``ctr-follow-path`` does: for every goal, the true tip at the end of its period.
Goals issued during the first ``--settle`` seconds after the first command (the approach
from full extension) are not counted. The last line printed is
``mean tracking error: X mm``; the bag, a desired-vs-achieved plot and ``summary.json`` are
left in the output folder, whose path is printed. In lockstep the run is deterministic (two
runs print the same figure) and the summary also gives the real-time factor and the missed
ticks. A bag that misses messages the nodes published (:func:`ctr_bringup.record.bag_problems`)
is warned about, and the summary's ``bag_complete`` is then false; so is, in lockstep, a goal
that reached the controller after its time (``late_goals``: the run then depends on the load).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
from datetime import datetime
from pathlib import Path

import numpy as np

from ctr_bringup import launcher
from ctr_bringup.record import bag_problems, recorded_counts
from ctr_core.trajectories import segment_tracking_errors

# What the policy node says of a goal that came after the state of its time was answered.
LATE_GOAL = "taken late"


def read_stream(bag: Path) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Header times (s), points (m) and receive times (s, the recorder's clock) of goals, true
    tips and commands in a bag, in header-time order."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    wanted = {"/ctr/goal": "point", "/ctr/tip_pose_true": "pose", "/ctr/joint_delta": None}
    streams: dict[str, tuple[list, list, list]] = {topic: ([], [], []) for topic in wanted}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, received, raw in reader.messages(connections=connections):
            message = reader.deserialize(raw, connection.msgtype)
            stamp = message.header.stamp
            times, points, receive_times = streams[connection.topic]
            times.append(stamp.sec + stamp.nanosec * 1e-9)
            receive_times.append(received * 1e-9)
            kind = wanted[connection.topic]
            if kind == "point":
                point = message.point
            elif kind == "pose":
                point = message.pose.position
            else:
                points.append(np.zeros(3))
                continue
            points.append(np.array([point.x, point.y, point.z]))
    result = {}
    for topic, (times, points, receive_times) in streams.items():
        order = np.argsort(times, kind="stable")
        result[topic] = (np.asarray(times)[order], np.asarray(points).reshape(-1, 3)[order],
                         np.asarray(receive_times)[order])
    return result


def lockstep_figures(streams: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
                     ) -> tuple[float, int]:
    """Of a lockstep run's bag: the real-time factor (sim time per wall time of the recorded
    states from the first command on) and the missed ticks (states from the first command on,
    but the last, that no command answered)."""
    state_times, _, state_received = streams["/ctr/tip_pose_true"]
    command_times = streams["/ctr/joint_delta"][0]
    running = state_times >= command_times[0]
    times, received = state_times[running], state_received[running]
    wall = received.max() - received.min()
    factor = (times[-1] - times[0]) / wall if wall > 0 else float("nan")
    answered = set(np.round(command_times * 1e9).astype(np.int64).tolist())
    missed = sum(1 for stamp in np.round(times[:-1] * 1e9).astype(np.int64).tolist()
                 if stamp not in answered)
    return float(factor), int(missed)


def plot(desired: np.ndarray, achieved: np.ndarray, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for axis, (a, b) in zip(axes, ((0, 1), (0, 2))):
        axis.plot(desired[:, a] * 1e3, desired[:, b] * 1e3, "o", ms=4, mfc="none",
                  label="desired")
        axis.plot(achieved[:, a] * 1e3, achieved[:, b] * 1e3, ".-", ms=4, label="achieved")
        axis.set_xlabel(f"{'xyz'[a]} (mm)")
        axis.set_ylabel(f"{'xyz'[b]} (mm)")
        axis.set_aspect("equal", adjustable="datalim")
        axis.grid(alpha=0.3)
    axes[0].legend()
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ctr_demo", description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default: outputs/demo/run_<time>)")
    parser.add_argument("--duration", type=float, default=45.0,
                        help="run time (s; sim seconds in lockstep)")
    parser.add_argument("--realtime", action="store_true",
                        help="run on wall-clock time, as hardware does, instead of in lockstep")
    parser.add_argument("--settle", type=float, default=8.0,
                        help="approach time after the first command, not counted (s)")
    parser.add_argument("arguments", nargs="*", metavar="ARGUMENT:=VALUE|NODE.PARAM:=VALUE",
                        help="ctr_launch arguments and overrides, e.g. controller:=jacobian, "
                             "policy:=ego_decay")
    return parser


def output_folder(requested: Path | None) -> Path:
    """The output folder, made: ``requested`` or ``outputs/demo/run_<time>``.

    :raises ValueError: a folder that is not empty
    """
    out = requested or Path("outputs") / "demo" / f"run_{datetime.now():%Y%m%d_%H%M%S}"
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"output folder '{out}' is not empty")
    out.mkdir(parents=True, exist_ok=True)
    return out


def recording_problems(transcript: list[str], lockstep: bool) -> tuple[list[str], bool]:
    """What the run's output says of the bag (messages it misses) and, in lockstep, whether a
    goal reached the controller after its time: (problems, late goals)."""
    output = "\n".join(transcript)
    # The figures are read from the bag's reliable topics (best-effort sensor topics may lose
    # some by their QoS).
    problems = bag_problems(output, best_effort=False)
    if lockstep:
        # The recording starts before the goals: a command published before it would move
        # the start of the figures.
        before = recorded_counts(output).get("/ctr/joint_delta", (0, 0))[1]
        if before:
            problems.append(f"/ctr/joint_delta: {before} commands published before the "
                            "recording")
    # A late goal makes a lockstep run depend on the machine's load.
    return problems, lockstep and any(LATE_GOAL in line for line in transcript)


def figures(bag: Path, settle: float, lockstep: bool) -> tuple[dict, np.ndarray, np.ndarray]:
    """The summary's figures from the bag, and the desired and achieved points.

    :raises ValueError: no command, or no goal after the approach
    """
    streams = read_stream(bag)
    goal_times, goals, _ = streams["/ctr/goal"]
    tip_times, tips, _ = streams["/ctr/tip_pose_true"]
    command_times, _, _ = streams["/ctr/joint_delta"]
    if len(command_times) == 0:
        raise ValueError("the controller sent no command")
    errors, desired, achieved = segment_tracking_errors(
        goal_times, goals, tip_times, tips, start_time=command_times[0] + settle)
    if len(errors) == 0:
        raise ValueError("no goal after the approach: run longer")
    duration = command_times[-1] - command_times[0]
    summary = {
        "goals_counted": int(len(errors)),
        "mean_tracking_error_mm": float(errors.mean() * 1e3),
        "max_tracking_error_mm": float(errors.max() * 1e3),
        "commands": int(len(command_times)),
        "command_rate_hz": float((len(command_times) - 1) / duration) if duration > 0 else 0.0,
    }
    if lockstep:
        summary["real_time_factor"], summary["missed_ticks"] = lockstep_figures(streams)
    return summary, desired, achieved


def main(argv: list[str] | None = None) -> int:
    arguments = build_parser().parse_intermixed_args(argv)
    try:
        launch, _ = launcher.parse_arguments(arguments.arguments)
        out = output_folder(arguments.out)
    except (launcher.LaunchError, ValueError) as error:
        print(f"ctr_demo: error: {error}", file=sys.stderr)
        return 2
    controller = launch["controller"] if launch["controller"] == "jacobian" \
        else f"policy {launch['policy']}"
    bag = out / "bag"
    domain = os.environ.get("ROS_DOMAIN_ID") or str(random.randint(1, 100))
    lockstep = not arguments.realtime
    transcript: list[str] = []
    status = launcher.main(["--bag", str(bag), "--duration", str(arguments.duration),
                            "--domain-id", domain, "record:=true",
                            *(["lockstep:=true"] if lockstep else []), *arguments.arguments],
                           transcript)
    if status != 0:
        print(f"ctr_demo: error: the stack failed (status {status})", file=sys.stderr)
        return 1
    problems, late_goals = recording_problems(transcript, lockstep)
    for problem in problems:
        print(f"ctr_demo: warning: the bag is incomplete: {problem}", file=sys.stderr)
    if late_goals:
        print("ctr_demo: warning: goals reached the controller after their time (the "
              "trajectory node was held up): another run may differ", file=sys.stderr)
    try:
        measured, desired, achieved = figures(bag, arguments.settle, lockstep)
    except ValueError as error:
        print(f"ctr_demo: error: {error}", file=sys.stderr)
        return 1
    summary = {"controller": controller, **measured, "bag": str(bag),
               "mode": "lockstep" if lockstep else "real time", "bag_complete": not problems,
               "late_goals": late_goals}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    plot(desired, achieved, out / "tracking.png",
         f"{controller}: mean tracking error {summary['mean_tracking_error_mm']:.2f} mm"
         f" ({summary['goals_counted']} goals)")
    print(f"output folder: {out} (bag, tracking.png, summary.json)")
    print(f"{summary['commands']} commands at {summary['command_rate_hz']:.1f} Hz, "
          f"{summary['goals_counted']} goals counted, max error "
          f"{summary['max_tracking_error_mm']:.2f} mm")
    if lockstep:
        print(f"lockstep: real-time factor {summary['real_time_factor']:.2f}, "
              f"{summary['missed_ticks']} missed ticks")
    print(f"mean tracking error: {summary['mean_tracking_error_mm']:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
