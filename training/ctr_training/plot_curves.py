"""Evaluation curves of training runs (as the paper's Figs. 4 and 5): mean error and success
rate of the deterministic actor against the training step, from each run's ``eval.csv``.

    .venv/bin/ctr-plot-curves --runs RUN_DIR [RUN_DIR ...] \
        [--labels NAME ...] --title TITLE --out training/results/curves.png
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)

from ctr_core.evaluation import read_eval_log  # noqa: E402


def read_eval(run: Path) -> dict[str, list[float]]:
    """The columns of ``run/eval.csv`` (:func:`ctr_core.evaluation.read_eval_log`: a step
    evaluated again keeps its last row) that every row has, the step first.

    :raises ValueError: missing or empty file, or not an eval log
    """
    curve = read_eval_log(run / "eval.csv")
    rows = list(curve.values())
    shared = [key for key in rows[0] if all(key in row for row in rows)]
    return {"step": [float(step) for step in curve],
            **{key: [row[key] for row in rows] for key in shared}}


LEGEND_COLUMNS = 3
LEGEND_ROW_INCHES = 0.3


def plot(runs: list[Path], labels: list[str], title: str, out: Path) -> None:
    legend_rows = math.ceil(len(runs) / LEGEND_COLUMNS)
    figure, (error_axis, success_axis) = plt.subplots(
        1, 2, figsize=(11, 4.2 + LEGEND_ROW_INCHES * legend_rows))
    for run, label in zip(runs, labels):
        columns = read_eval(run)
        steps = [step / 1e3 for step in columns["step"]]
        error_axis.plot(steps, columns["mean_error_mm"], ".-", label=label)
        success_axis.plot(steps, columns["success_rate"], ".-", label=label)
    error_axis.set_yscale("log")
    error_axis.set_ylabel("mean final error (mm)")
    success_axis.set_ylabel("success rate (1 mm)")
    success_axis.set_ylim(-0.02, 1.02)
    for axis in (error_axis, success_axis):
        axis.set_xlabel("training step (thousands)")
        axis.grid(alpha=0.3, which="both")
    error_axis.axhline(1.0, color="grey", lw=0.8, ls="--")
    # Below both plots: inside one it hides curves once there are more than a few runs.
    handles, names = success_axis.get_legend_handles_labels()
    figure.legend(handles, names, loc="lower center", ncol=min(len(names), LEGEND_COLUMNS),
                  fontsize="small", frameon=False)
    figure.suptitle(title)
    figure.tight_layout(rect=(0.0, LEGEND_ROW_INCHES * legend_rows / figure.get_figheight(),
                              1.0, 1.0))
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=120)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=Path, nargs="+", required=True)
    parser.add_argument("--labels", nargs="+", help="legend entries (default: folder names)")
    parser.add_argument("--title", default="evaluation during training")
    parser.add_argument("--out", type=Path, required=True, help="PNG file")
    args = parser.parse_args(argv)
    labels = args.labels or [run.name for run in args.runs]
    if len(labels) != len(args.runs):
        parser.error("give one label per run")
    try:
        plot(args.runs, labels, args.title, args.out)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
