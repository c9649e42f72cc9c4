"""Where a whole training run's time went, phase by phase, from the logs it wrote.

    .venv/bin/python benchmarks/profile_run.py RUN [RUN ...] [--phase 50000]

RUN is a ``ctr-train`` output folder (an experiment's trial keeps its stages' runs as
``<trial>/train`` and ``<trial>/fine_tune``). For each phase of ``--phase`` env steps it prints
the training speed (env steps per wall-clock second, from SB3's ``logs/progress.csv``), the
mean training-episode length (so how often the envs reset), the goal tolerance in force, and
the env steps the training-time evaluations ran in that phase (``eval.csv``: episodes times
mean episode length; they run beside the training, in a worker process, and take CPU from
it). A last line gives the whole run; given several runs (trials that ran at once), their
whole-run speeds are also summed.

The speeds are wall-clock: a run that shared the cores, or was paused, shows it as a slow phase.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from ctr_core.evaluation import read_eval_log


def _float(value: str | None) -> float:
    return float(value) if value not in (None, "") else math.nan


def progress(run: Path) -> list[dict[str, float]]:
    """SB3's log rows as (steps, elapsed_s, episode length, tolerance). A resumed session
    restarts SB3's clock and goes on from its checkpoint: the rows it redoes are dropped
    (the later ones win, as in the curves) and its clock continues the kept ones'."""
    path = run / "logs" / "progress.csv"
    if not path.is_file():
        raise SystemExit(f"{run}: no logs/progress.csv (is it a ctr-train output folder?)")
    rows, offset, clock = [], 0.0, 0.0
    with open(path, newline="") as stream:
        for row in csv.DictReader(stream):
            steps, elapsed = _float(row.get("time/total_timesteps")), _float(
                row.get("time/time_elapsed"))
            if math.isnan(steps) or math.isnan(elapsed):
                continue
            if elapsed < clock:  # a resumed session
                while rows and rows[-1]["steps"] >= steps:
                    rows.pop()
                offset = rows[-1]["elapsed_s"] if rows else 0.0
            clock = elapsed
            rows.append({"steps": steps, "elapsed_s": elapsed + offset,
                         "episode_steps": _float(row.get("rollout/ep_len_mean")),
                         "tolerance_mm": _float(row.get("curriculum/goal_tolerance_mm"))})
    if len(rows) < 2:
        raise SystemExit(f"{run}: logs/progress.csv has fewer than two timed rows")
    return rows


def evaluation_steps(run: Path) -> list[tuple[float, float]]:
    """(training step, env steps the evaluation ran) for each training-time evaluation that
    logged its episode length, a step evaluated again after a resume counted once
    (:func:`ctr_core.evaluation.read_eval_log`)."""
    if not (run / "eval.csv").is_file():
        return []
    return [(float(step), row["episodes"] * row["mean_episode_steps"])
            for step, row in read_eval_log(run / "eval.csv").items()
            if "mean_episode_steps" in row]


def phases(rows: list[dict[str, float]], evaluations: list[tuple[float, float]],
           phase: int) -> list[dict[str, float]]:
    """Per phase of ``phase`` env steps: its speed, mean episode length, last tolerance and
    evaluation env steps, from the log rows nearest its ends."""
    found = []
    start, inside = rows[0], []
    for row in rows[1:]:
        inside.append(row)
        if row["steps"] < (start["steps"] // phase + 1) * phase and row is not rows[-1]:
            continue
        lengths = [r["episode_steps"] for r in inside if not math.isnan(r["episode_steps"])]
        tolerances = [r["tolerance_mm"] for r in inside if not math.isnan(r["tolerance_mm"])]
        found.append({
            "from": start["steps"], "to": row["steps"],
            "started_s": start["elapsed_s"], "ended_s": row["elapsed_s"],
            "steps_per_s": (row["steps"] - start["steps"]) / max(row["elapsed_s"]
                                                                 - start["elapsed_s"], 1e-9),
            "episode_steps": sum(lengths) / len(lengths) if lengths else math.nan,
            "tolerance_mm": tolerances[-1] if tolerances else math.nan,
            "evaluation_steps": sum(steps for at, steps in evaluations
                                    if start["steps"] < at <= row["steps"]),
        })
        start, inside = row, []
    return found


def whole_run(found: list[dict[str, float]]) -> tuple[float, float]:
    """(steps, wall seconds) from the first phase's start to the last one's end."""
    return found[-1]["to"] - found[0]["from"], found[-1]["ended_s"] - found[0]["started_s"]


def show(run: Path, found: list[dict[str, float]]) -> None:
    print(f"\n{run}")
    print(f"{'steps':>17} {'env steps/s':>11} {'episode len':>11} {'tolerance mm':>12} "
          f"{'eval steps':>10}")
    for phase in found:
        print(f"{phase['from']:>8.0f}-{phase['to']:<8.0f} {phase['steps_per_s']:>11.1f} "
              f"{phase['episode_steps']:>11.1f} {phase['tolerance_mm']:>12.2f} "
              f"{phase['evaluation_steps']:>10.0f}")
    steps, wall = whole_run(found)
    evaluated = sum(phase["evaluation_steps"] for phase in found)
    print(f"{'whole run':>17} {steps / wall:>11.1f}   {wall:.0f} s for {steps:.0f} steps; "
          f"evaluations ran {evaluated:.0f} env steps ({evaluated / steps:.0%} of training's)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="ctr-train output folders")
    parser.add_argument("--phase", type=int, default=50000, help="env steps per phase")
    args = parser.parse_args()
    if args.phase <= 0:
        parser.error("--phase must be positive")
    every = {run: phases(progress(run), evaluation_steps(run), args.phase) for run in args.runs}
    for run, found in every.items():
        show(run, found)
    if len(every) > 1:  # trials run at once: what the machine did in all
        total = sum(steps / wall for steps, wall in map(whole_run, every.values()))
        print(f"\nthe runs' whole-run speeds summed: {total:.1f} env steps/s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
