"""Shipping an experiment's policy: ``ctr-experiment ship SPEC TRIAL``.

The seed that ships is the one the declared rule picks, :func:`chosen_selection`: the lowest
mean error on the selection episodes, among the seeds the spec declares, each trained with the
recipe as the spec and its configs now resolve it; the report seeds do not choose. Its exported
policy goes to ctr_core's shipped policies under the trial's name, and the policy's
``release`` rows are recorded: Table II (1000 episodes of seed 0) and the regression rows that
``make test`` replays (100 episodes of seed 0), noise-free and, for a policy trained under
noise, under that noise too. The release rows of the policy it replaces leave ``runs.csv`` (git
history keeps them). The evaluations run first, from the experiment's copy of the policy, so
that a failure leaves the shipped policies and the rows as they were.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any, Callable

from ctr_training import runs
from ctr_training.spec import Spec, load_spec, trial_id
from ctr_training.train import replace_folder

RELEASE = "release"
TABLE2_STAGE, REGRESSION_STAGE = "table2", "regression"
POLICY_FOLDER = "policy"


class ShipError(ValueError):
    """Nothing to ship as asked; the message says why."""


def chosen_selection(select_rows: list[dict[str, str]]) -> dict[str, str]:
    """The declared rule: of a trial's selection rows (one per training seed), the one with the
    lowest mean error on the selection episodes; the first trial name on a tie."""
    if not select_rows:
        raise ShipError("no selection rows to choose from")
    return min(select_rows, key=lambda row: (float(row["mean_error_mm"]), row["trial"]))


def selection_rows(spec: Spec, trial_name: str, rows: list[dict[str, str]]
                   ) -> list[dict[str, str]]:
    """The selection row of each seed the spec declares for ``trial_name``, trained with the
    recipe as it resolves now (its config hash).

    :raises ShipError: an unknown trial, or a seed without such a row
    """
    trials = {trial.name: trial for trial in spec.trials}
    if trial_name not in trials:
        raise ShipError(f"{spec.path}: no trial {trial_name!r} (its trials: "
                        f"{', '.join(sorted(trials))})")
    trial = trials[trial_name]
    found, missing = [], []
    for seed in spec.seeds:
        name = trial_id(trial, seed)
        config_sha256 = trial.last.resolved(seed).sha256()
        matching = [row for row in rows if (row["experiment"], row["trial"], row["stage"],
                                            row["eval_seed"], row["config_sha256"])
                    == (spec.name, name, "select", str(spec.selection_seed), config_sha256)]
        if matching:
            found.append(matching[-1])
        else:
            missing.append(name)
    if missing:
        raise ShipError(f"{spec.name}: no selection row of the current recipe for "
                        f"{', '.join(missing)}; run `ctr-experiment run {spec.path}` first "
                        f"(the rule chooses among every seed the spec declares)")
    return found


def release_evaluations(policy: Path, episodes: int, regression_episodes: int
                        ) -> list[tuple[str, int, str]]:
    """(stage, episodes, noise) of each release row of ``policy``: Table II and regression,
    noise-free, and under the noise it was trained with, if any."""
    trained_noise = json.loads((policy / "policy.json").read_text()).get("trained_noise")
    noises = ["none"] + ([trained_noise] if trained_noise else [])
    counts = ((TABLE2_STAGE, episodes), (REGRESSION_STAGE, regression_episodes))
    return [(stage, count, noise) for noise in noises for stage, count in counts]


def replace_release_rows(runs_file: Path, name: str, new_rows: list[dict[str, Any]]) -> None:
    """Rewrite ``runs_file`` with ``name``'s release rows replaced by ``new_rows``, every other
    row kept as it was and in its order."""
    kept = [row for row in runs.read_rows(runs_file)
            if not (row["experiment"] == RELEASE and row["trial"] == name)]
    runs.write_rows(kept + new_rows, runs_file)


def install_policy(source: Path, target: Path) -> None:
    """Copy the policy folder ``source`` to ``target``, replacing what is there."""

    def write(staging: Path) -> None:
        for path in sorted(source.iterdir()):
            if path.is_file():
                shutil.copy2(path, staging / path.name)

    replace_folder(target, write)


def ship(spec_path: Path, trial_name: str, results: Path, policies: Path,
         name: str | None = None, episodes: int = 1000, regression_episodes: int = 100,
         eval_seed: int = 0, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Ship the seed of ``trial_name`` the rule picks as shipped policy ``name`` (default: the
    trial's name) under ``policies``, and record its release rows in ``results/runs.csv``.

    :raises ShipError: nothing to ship (see :func:`selection_rows`), a bad name, or an
        exported policy that is missing or is not the one its selection row names
    """
    from ctr_core.provenance import file_sha256
    from ctr_training.evaluate import evaluate

    spec = load_spec(spec_path)
    name = name or trial_name
    if not name or Path(name).name != name or name.startswith("."):
        raise ShipError(f"{name!r} is not a policy name (a plain folder name)")
    runs_file = results / "runs.csv"
    if not runs_file.is_file():
        raise ShipError(f"{runs_file}: no such file")
    runs.check_file(runs_file)
    candidates = selection_rows(spec, trial_name, runs.read_rows(runs_file))
    chosen = chosen_selection(candidates)
    source = results / "experiments" / spec.name / chosen["trial"] / POLICY_FOLDER
    actor = source / "actor.safetensors"
    if not actor.is_file() or not (source / "policy.json").is_file():
        raise ShipError(f"{source}: no exported policy (actor.safetensors and policy.json)")
    if file_sha256(actor) != chosen["actor_sha256"]:
        raise ShipError(f"{actor} is not the actor its selection row names "
                        f"({chosen['actor_sha256'][:12]})")
    log(f"{trial_name}: the rule picks {chosen['trial']} ("
        + ", ".join(f"{row['trial']} {float(row['mean_error_mm']):.3f} mm"
                    for row in candidates) + " on the selection episodes)")
    new_rows = []
    for stage, count, noise in release_evaluations(source, episodes, regression_episodes):
        started = time.monotonic()
        summary = evaluate(source, count, eval_seed, None if noise == "none" else noise)
        row = runs.evaluation_row(summary, RELEASE, name, stage, time.monotonic() - started)
        new_rows.append(dict(row, policy=name))
        log(f"{name} {stage}, noise {noise}, {count} episodes: "
            f"{summary['mean_error_mm']:.3f} mm, success {summary['success_rate']:.3f}")
    install_policy(source, policies / name)
    replace_release_rows(runs_file, name, new_rows)
    log(f"shipped {chosen['trial']} as {policies / name}; {len(new_rows)} release rows in "
        f"{runs_file}")
    return {"chosen": chosen["trial"], "policy": policies / name, "rows": new_rows}
