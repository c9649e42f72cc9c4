"""One trial of an experiment, stage by stage, in its own folder: what a Ray task of
``ctr-experiment run`` executes (on whichever node Ray gives it).

Each stage leaves a file that says it is done, so a trial run again goes on from where it
was cut: a finished stage is skipped, a training stage resumes from its last checkpoint
(``ctr-train --resume``). Everything the driver keeps (result rows, the training curves, the
selection, the exported policy) goes back through ``report(message)``, so a trial on another
machine needs no shared disk for its results; only its checkpoints stay on its node.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

from ctr_training.config import TrainingConfig, load_config
from ctr_training.spec import Evaluation, Spec, Trial, TrainingStage, trial_id

Report = Callable[[dict[str, Any]], None]
TRAIN, FINE_TUNE, SELECT, POLICY, EVALS = "train", "fine_tune", "selection.json", "policy", \
    "evals"
TRIAL_FILE = "trial.json"  # which experiment's trial the folder holds


class TrialFolderError(RuntimeError):
    """A trial folder holds another trial's work (another experiment's, or a run of another
    config): going on from it would record that work under this trial's name."""


def claim_folder(folder: Path, experiment: str, trial: str, seed: int) -> None:
    """Mark ``folder`` as this trial's, or refuse it if it is another experiment's: two specs
    with a trial of the same name and seed, given the same ``--out``, would share it."""
    mine = {"experiment": experiment, "trial": trial, "train_seed": seed}
    path = folder / TRIAL_FILE
    if path.is_file():
        found = json.loads(path.read_text())
        if found != mine:
            raise TrialFolderError(
                f"{folder} holds trial {found['trial']} of experiment {found['experiment']}, "
                f"not {trial} of {experiment}: give this spec another --out")
        return
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(mine, indent=2) + "\n")


def check_selection(folder: Path, spec: Spec) -> None:
    """A selection already made in ``folder`` must be on the spec's selection episodes."""
    path = folder / SELECT
    if not path.is_file():
        return
    selection = json.loads(path.read_text())
    made = (selection["seed"], selection["episodes"])
    if made != (spec.selection_seed, spec.selection_episodes):
        raise TrialFolderError(
            f"{path} was selected on {made[1]} episodes of seed {made[0]}, the spec selects on "
            f"{spec.selection_episodes} of seed {spec.selection_seed}: remove it (with the "
            f"{POLICY}/ and {EVALS}/ beside it) to select again")


def check_run_config(folder: Path, config: TrainingConfig) -> None:
    """A run already in ``folder`` must train as ``config`` does (same SHA-256), or skipping
    or resuming it would pass another run off as this stage's."""
    saved = folder / "config.yaml"
    if not saved.is_file():
        return
    found = load_config(saved)
    if found.sha256() != config.sha256():
        raise TrialFolderError(
            f"{folder} holds a run of {found.name} (config sha256 {found.sha256()[:12]}), "
            f"not of {config.name} as this trial trains it ({config.sha256()[:12]}): give "
            "this spec another --out, or remove that run")


def _die_with_parent() -> None:
    """In the training subprocess: get SIGTERM when the trial's worker dies (a cancelled or
    killed task), so that no training outlives its trial."""
    libc = ctypes.CDLL("libc.so.6", use_errno=True)
    libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def train_stage(stage: TrainingStage, seed: int, steps: int | None, folder: Path,
                snapshot_every: int | None, init_from: Path | None, threads: int,
                report: Report) -> dict[str, Any]:
    """Run (or resume, or skip, if done) one ``ctr-train`` run into ``folder``; returns its
    ``summary.json``."""
    config = stage.resolved(seed, steps)
    check_run_config(folder, config)
    summary_path = folder / "summary.json"
    if summary_path.is_file():
        return json.loads(summary_path.read_text())
    command = [sys.executable, "-m", "ctr_training.train", "--no-progress",
               "--threads", str(threads)]
    if (folder / "checkpoints" / "meta.json").is_file():
        command += ["--resume", str(folder)]
        report({"event": "resumed", "stage": folder.name})
    else:
        if folder.exists():  # cut before its first checkpoint: start again
            shutil.rmtree(folder)
        # The config as this trial trains it (seed, steps and the spec's set: applied).
        config_path = folder.parent / f"{folder.name}_config.yaml"
        config.save(config_path)
        command += ["--config", str(config_path), "--out", str(folder)]
        if init_from is not None:
            command += ["--init-from", str(init_from)]
            if stage.init_buffer:
                command.append("--init-buffer")
        report({"event": "started", "stage": folder.name, "steps": config.total_steps})
    if snapshot_every is not None:
        command += ["--snapshot-every", str(min(snapshot_every, config.total_steps))]
    folder.mkdir(parents=True, exist_ok=True)
    environment = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
    with open(folder / "train.log", "a") as log:
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=log, text=True,
                                   env=environment, preexec_fn=_die_with_parent)
        for line in process.stdout:
            log.write(line)
            log.flush()
            if line.startswith("checkpoint at step"):
                report({"event": "checkpoint", "stage": folder.name,
                        "step": int(line.split()[-1]), "of": config.total_steps})
        code = process.wait()
    if code != 0:
        tail = (folder / "train.log").read_text().splitlines()[-15:]
        raise RuntimeError(f"ctr-train failed with exit code {code} in {folder}:\n"
                           + "\n".join(tail))
    return json.loads(summary_path.read_text())


def select_snapshot(folder: Path, spec: Spec, report: Report) -> dict[str, Any]:
    """Evaluate every snapshot of the run in ``folder`` on the selection episodes (Table II's
    protocol, under the sensor noise the run trained with) and pick the lowest mean error
    (the earliest of a tie); cached in ``selection.json`` beside the run, with each snapshot
    folder relative to the trial folder (so that the file reads the same wherever the trial
    ran, or was copied to)."""
    from ctr_training.evaluate import evaluate

    path = folder.parent / SELECT
    if path.is_file():
        return json.loads(path.read_text())
    # Snapshot folders are named by their step; a cut-off may leave a staging folder beside.
    snapshots = sorted(path for path in (folder / "snapshots").iterdir()
                       if path.name.isdigit())
    if not snapshots:
        raise RuntimeError(f"{folder}: no snapshots to select from")
    # Selected under the sensor noise it was trained with: a robust policy for a noisy robot.
    from ctr_core.runtime import METADATA_FILE

    noise = json.loads((snapshots[0] / METADATA_FILE).read_text()).get("trained_noise")
    candidates = []
    started = time.perf_counter()
    for snapshot in snapshots:
        summary = evaluate(snapshot, spec.selection_episodes, spec.selection_seed, noise)
        relative = snapshot.relative_to(folder.parent).as_posix()
        candidates.append({"step": int(snapshot.name), "folder": relative,
                           "mean_error_mm": summary["mean_error_mm"],
                           "success_rate": summary["success_rate"],
                           "summary": {key: value for key, value in summary.items()
                                       if key != "failures"} | {"policy": relative}})
    chosen = min(candidates, key=lambda candidate: (candidate["mean_error_mm"],
                                                    candidate["step"]))
    selection = {"rule": "lowest mean error on the selection episodes (earliest on a tie)",
                 "seed": spec.selection_seed, "episodes": spec.selection_episodes,
                 "noise": noise or "none",
                 "protocol": chosen["summary"]["protocol"], "run": folder.name,
                 "chosen_step": chosen["step"], "chosen_folder": chosen["folder"],
                 "candidates": [{key: value for key, value in candidate.items()
                                 if key != "summary"} for candidate in candidates],
                 "chosen_summary": chosen["summary"],
                 "wall_s": time.perf_counter() - started}
    path.write_text(json.dumps(selection, indent=2) + "\n")
    report({"event": "selected", "step": chosen["step"],
            "mean_error_mm": chosen["mean_error_mm"]})
    return selection


def export_policy(trial_folder: Path, selection: dict[str, Any], experiment: str,
                  trial: str) -> Path:
    """Copy the chosen snapshot into ``policy/`` with a ``provenance`` object in its
    ``policy.json``: commit, config hash, experiment, trial, snapshot step, selection."""
    from ctr_core.runtime import METADATA_FILE
    from ctr_training.train import replace_folder

    target = trial_folder / POLICY
    if (target / METADATA_FILE).is_file():
        return target
    source = trial_folder / selection["chosen_folder"]  # (an absolute one stays as it is)
    metadata = json.loads((source / METADATA_FILE).read_text())
    metadata["provenance"] = {
        "commit": metadata["source"]["git_commit"],
        "dirty": metadata["source"]["git_dirty"],
        "config_sha256": metadata["source"]["config_sha256"],
        "experiment": experiment, "trial": trial,
        "snapshot_step": selection["chosen_step"],
        "selection": {key: selection[key] for key in ("rule", "seed", "episodes", "protocol",
                                                      "noise") if key in selection}
        | {"mean_error_mm": selection["chosen_summary"]["mean_error_mm"],
           "success_rate": selection["chosen_summary"]["success_rate"]},
    }

    def write(staging: Path) -> None:
        for path in source.iterdir():
            shutil.copy2(path, staging / path.name)
        (staging / METADATA_FILE).write_text(json.dumps(metadata, indent=2) + "\n")

    replace_folder(target, write)
    return target


def run_evaluation(policy: Path, evaluation: Evaluation, seed: int) -> dict[str, Any]:
    """One evaluation of the exported policy: Table II's summary, or a path's result."""
    if evaluation.path is None:
        from ctr_training.evaluate import evaluate

        return evaluate(policy, evaluation.episodes, seed,
                        None if evaluation.noise == "none" else evaluation.noise,
                        resample_start=not evaluation.continuing_starts)
    from ctr_core.provenance import code_state
    from ctr_training.follow_path import track

    geometry = {} if evaluation.n_points is None else {"n_points": evaluation.n_points}
    result, runtime = track(policy, evaluation.path, evaluation.noise, seed,
                            approach_steps=evaluation.approach_steps, **geometry)
    record = {key: value for key, value in result.items() if key not in ("desired", "achieved")}
    record.update({"path": evaluation.path, "noise": evaluation.noise, "seed": seed,
                   "approach_steps": evaluation.approach_steps,
                   "provenance": {**code_state(), "eval_seed": seed, **runtime.provenance()}})
    return record


def run_trial(spec: Spec, trial: Trial, seed: int, folder: Path, steps: int | None,
              threads: int, report: Report) -> dict[str, Any]:
    """Every stage of ``trial`` for training ``seed`` in ``folder``; each result row, curve,
    selection and the policy go to ``report`` as they are ready. Returns a short summary."""
    from ctr_core.runtime import METADATA_FILE
    from ctr_training import runs

    name = trial_id(trial, seed)
    claim_folder(folder, spec.name, name, seed)
    check_selection(folder, spec)
    started = time.monotonic()

    def trained(stage: TrainingStage, stage_name: str, snapshot_every: int | None,
                init_from: Path | None) -> Path:
        """Run one training stage; send back its row and its curve."""
        run = folder / stage_name
        summary = train_stage(stage, seed, steps, run, snapshot_every, init_from, threads,
                              report)
        report({"event": "row", "row": runs.training_row(summary, run, spec.name, name,
                                                         stage_name)})
        report({"event": "file", "name": f"{stage_name}_eval.csv",
                "text": _text(run / "eval.csv")})
        return run

    last = trained(trial.train, TRAIN, None if trial.fine_tune else spec.snapshot_every, None)
    if trial.fine_tune is not None:
        last = trained(trial.fine_tune, FINE_TUNE, spec.snapshot_every, last)
    selection = select_snapshot(last, spec, report)
    policy = export_policy(folder, selection, spec.name, name)
    # The chosen snapshot's actor is the exported one: its row is the policy's selection row,
    # with the time that evaluating every snapshot took (unknown in an older selection.json).
    report({"event": "row", "row": runs.evaluation_row(selection["chosen_summary"], spec.name,
                                                       name, "select",
                                                       selection.get("wall_s"))})
    report({"event": "file", "name": SELECT, "text": _text(folder / SELECT)})
    report({"event": "policy", "files": {path.name: path.read_bytes()
                                         for path in sorted(policy.iterdir())}})
    (folder / EVALS).mkdir(exist_ok=True)
    for evaluation in spec.evaluations:
        for eval_seed in evaluation.seeds:
            path = folder / EVALS / f"{evaluation.stage}-seed{eval_seed}.json"
            if not path.is_file():
                began = time.monotonic()
                record = run_evaluation(policy, evaluation, eval_seed)
                record["wall_s"] = round(time.monotonic() - began, 1)
                path.write_text(json.dumps(record, indent=2) + "\n")
            record = json.loads(path.read_text())
            if evaluation.path is None:
                row = runs.evaluation_row(record, spec.name, name, evaluation.stage,
                                          record["wall_s"])
            else:
                row = runs.path_row(record, spec.name, name, evaluation.stage)
            report({"event": "row", "row": row})
    metadata = json.loads((policy / METADATA_FILE).read_text())
    return {"trial": name, "snapshot_step": metadata["provenance"]["snapshot_step"],
            "wall_s": round(time.monotonic() - started, 1)}


def _text(path: Path) -> str | None:
    return path.read_text() if path.is_file() else None
