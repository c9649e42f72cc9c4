"""Result rows with provenance: ``training/results/runs.csv``, one row per (experiment, trial,
stage, evaluation), appended as each evaluation finishes. A training stage's row gives its
speed; a path's row its tracking error in the error columns.

A row says what was measured (``episodes``, ``noise``, ``protocol``, the figures), on what
(``actor_sha256``, ``config_sha256``, ``train_seed``), by which code (``commit``, ``dirty``),
and on which episodes (``eval_seed``). Pages and plots are generated from the rows.
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path
from typing import Any

RUNS_FILE = Path(__file__).resolve().parents[1] / "results" / "runs.csv"
COLUMNS = ("experiment", "trial", "stage", "policy", "commit", "dirty", "config_sha256",
           "actor_sha256", "train_seed", "eval_seed", "episodes", "noise", "protocol",
           "mean_error_mm", "variance_mm2", "median_error_mm", "success_rate",
           "measured_success_rate", "wall_s", "steps_per_s")


class RunsFileError(ValueError):
    """A runs file whose header is not :data:`COLUMNS`."""


def evaluation_row(summary: dict[str, Any], experiment: str, trial: str, stage: str,
                   wall_s: float | None) -> dict[str, Any]:
    """The row of an ``ctr-evaluate`` summary (its figures and ``provenance``); ``wall_s``
    None is an empty cell (not measured)."""
    provenance = summary["provenance"]
    return {
        "experiment": experiment, "trial": trial, "stage": stage,
        "policy": summary["policy"] if summary["controller"] == "policy" else "jacobian",
        "commit": provenance["commit"], "dirty": provenance["dirty"],
        "config_sha256": provenance.get("train_config_sha256"),
        "actor_sha256": provenance.get("actor_sha256"),
        "train_seed": provenance.get("train_seed"), "eval_seed": provenance["eval_seed"],
        "episodes": summary["episodes"], "noise": summary["noise"] or "none",
        "protocol": summary["protocol"],
        "mean_error_mm": summary["mean_error_mm"], "variance_mm2": summary["error_var_mm2"],
        "median_error_mm": summary["median_error_mm"], "success_rate": summary["success_rate"],
        "measured_success_rate": summary["measured_success_rate"],
        "wall_s": None if wall_s is None else round(wall_s, 1), "steps_per_s": None,
    }


def training_row(summary: dict[str, Any], folder: Path, experiment: str, trial: str,
                 stage: str) -> dict[str, Any]:
    """The row of a training run (``ctr-train``'s ``summary.json`` in ``folder``): its speed
    and wall time, and the hash of its last snapshot's actor, if it wrote snapshots."""
    from ctr_core.provenance import file_sha256

    snapshots = sorted((folder / "snapshots").glob("*/actor.safetensors"))
    return {
        "experiment": experiment, "trial": trial, "stage": stage, "policy": None,
        "commit": summary.get("git_commit"), "dirty": summary.get("git_dirty"),
        "config_sha256": summary["config_sha256"],
        "actor_sha256": file_sha256(snapshots[-1]) if snapshots else None,
        "train_seed": summary["seed"], "eval_seed": None, "episodes": None, "noise": None,
        "protocol": f"training, {summary['steps']} steps",
        "wall_s": summary["wall_s"], "steps_per_s": summary["steps_per_s"],
    }


def path_row(record: dict[str, Any], experiment: str, trial: str,
             stage: str) -> dict[str, Any]:
    """The row of a path-following evaluation (``ctr_training.trial.run_evaluation``): its
    tracking error in the error columns, the number of points in ``episodes``."""
    provenance = record["provenance"]
    return {
        "experiment": experiment, "trial": trial, "stage": stage, "policy": None,
        "commit": provenance["commit"], "dirty": provenance["dirty"],
        "config_sha256": provenance.get("train_config_sha256"),
        "actor_sha256": provenance.get("actor_sha256"),
        "train_seed": provenance.get("train_seed"), "eval_seed": provenance["eval_seed"],
        "episodes": record["points"], "noise": record["noise"],
        "protocol": (f"path {record['path']}: {record['points']} points, "
                     f"{record['steps_per_goal']} steps per goal after "
                     f"{record['approach_steps']} on the first"),
        "mean_error_mm": record["mean_tracking_error_mm"],
        "median_error_mm": record["median_tracking_error_mm"],
        "wall_s": record.get("wall_s"),
    }


def check_file(path: Path) -> bool:
    """Whether ``path`` is new (or empty); an existing one must have the header of
    :data:`COLUMNS`.

    :raises RunsFileError: another header
    """
    if not path.exists() or path.stat().st_size == 0:
        return True
    with open(path, newline="") as stream:
        header = next(csv.reader(stream), [])
    if tuple(header) != COLUMNS:
        raise RunsFileError(f"{path}: its header is not {','.join(COLUMNS)}")
    return False


def append_row(row: dict[str, Any], path: Path = RUNS_FILE) -> None:
    """Append ``row`` (the keys of :data:`COLUMNS`; None is an empty cell), writing the
    header first into a new file.

    :raises RunsFileError: an existing file with another header
    """
    cells = _cells(row)
    path.parent.mkdir(parents=True, exist_ok=True)
    new = check_file(path)
    with open(path, "a", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=COLUMNS)
        if new:
            writer.writeheader()
        writer.writerow(cells)


def _cells(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` as a CSV row of :data:`COLUMNS` (None and a missing key are empty cells)."""
    unknown = sorted(set(row) - set(COLUMNS))
    if unknown:
        raise ValueError(f"unknown run column(s) {unknown}")
    return {column: "" if row.get(column) is None else row[column] for column in COLUMNS}


def write_rows(rows: list[dict[str, Any]], path: Path = RUNS_FILE) -> None:
    """Write ``rows`` (as :func:`append_row` takes them) as the whole of ``path``, through a
    temporary file renamed over it: a cut-off leaves the old file or the new one."""
    cells = [_cells(row) for row in rows]
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, prefix=f".{path.stem}-",
                                     suffix=path.suffix, delete=False) as stream:
        staging = Path(stream.name)
    try:
        with open(staging, "w", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=COLUMNS)
            writer.writeheader()
            writer.writerows(cells)
        staging.replace(path)
    finally:
        staging.unlink(missing_ok=True)


def read_rows(path: Path = RUNS_FILE) -> list[dict[str, str]]:
    """Every row of a runs file, as text."""
    with open(path, newline="") as stream:
        return list(csv.DictReader(stream))
