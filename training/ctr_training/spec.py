"""Experiment specs: a YAML grid of trials (a config, optionally a fine-tune of it) x training
seeds, and the stages each trial goes through, validated on load.

A spec (``training/experiments/NAME.yaml``)::

    name: shipped                       # default: the file's stem
    results: training/results           # its rows and artifacts (the default); --results wins
    seeds: [0, 1, 2]                    # training seeds; each trial runs once per seed
    cpus_per_trial: 1                   # what each trial declares to Ray (its torch threads)
    snapshot_every: 25000               # snapshots of the last training stage, for select
    selection: {seed: 1000, episodes: 200}   # the snapshot picked: lowest mean error there
    evaluations:                        # of the exported (selected) policy
      - {stage: table2, episodes: 1000, seeds: [0]}
      - {stage: table2_noisy, episodes: 1000, seeds: [0], noise: paper}
      - {stage: circle_noisy, path: circle, noise: paper}
    trials:
      - config: training/configs/shipped/ego_decay_source.yaml
        steps: 500000                   # default: the config's total_steps
        set: {eval.episodes: 50}        # config keys over the file's (default: none)
        fine_tune: {config: training/configs/shipped/ego_decay.yaml, steps: 250000}

Stages per trial: train (snapshots if no fine-tune), fine-tune (from train's last checkpoint
and, with ``init_buffer`` (default true), its replay buffer; snapshots), select, export,
evaluations. Selection and Table II evaluations use Table II's protocol (random starts);
``continuing_starts: true`` on an evaluation labels and runs the other one.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from ctr_training.config import TrainingConfig, load_config

PATHS = ("line", "circle")
NOISES = ("none", "paper")


class SpecError(ValueError):
    """A malformed experiment spec; the message names the file and key."""


@dataclass(frozen=True)
class Evaluation:
    """One evaluation of a trial's exported policy: Table II episodes or a path."""

    stage: str
    seeds: tuple[int, ...] = (0,)
    noise: str = "none"
    episodes: int = 1000  # Table II only
    path: str | None = None  # line or circle: path following
    n_points: int | None = None  # path only; None: the path's default
    approach_steps: int = 150  # path only
    continuing_starts: bool = False  # Table II only


@dataclass(frozen=True)
class TrainingStage:
    config: Path
    steps: int | None = None  # None: the config's total_steps
    init_buffer: bool = True  # fine-tune only
    overrides: tuple[tuple[str, Any], ...] = ()  # the spec's set: over the config

    def resolved(self, seed: int, steps: int | None = None) -> TrainingConfig:
        """The stage's config as it trains for ``seed`` (and ``steps``, else its own)."""
        config = load_config(self.config, dict(self.overrides))
        config.seed = seed
        config.total_steps = steps or self.steps or config.total_steps
        return config


@dataclass(frozen=True)
class Trial:
    name: str
    train: TrainingStage
    fine_tune: TrainingStage | None = None

    @property
    def last(self) -> TrainingStage:
        return self.fine_tune or self.train


@dataclass(frozen=True)
class Spec:
    name: str
    path: Path
    seeds: tuple[int, ...]
    trials: tuple[Trial, ...]
    evaluations: tuple[Evaluation, ...]
    selection_seed: int = 1000
    selection_episodes: int = 200
    snapshot_every: int = 25_000
    cpus_per_trial: int = 1
    description: str = ""
    results: Path | None = None  # None: the runner's default (training/results)


def trial_id(trial: Trial, seed: int) -> str:
    return f"{trial.name}-seed{seed}"


def _integer(value: Any, where: str, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SpecError(f"{where}: expected an integer >= {low}, got {value!r}")
    return value


def _mapping(value: Any, where: str, known: set[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SpecError(f"{where}: expected a mapping, got {value!r}")
    unknown = sorted(set(value) - known)
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    return value


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    if not isinstance(value, list) or not value:
        raise SpecError(f"{where}: expected a non-empty list of seeds, got {value!r}")
    seeds = tuple(_integer(seed, where) for seed in value)
    if len(set(seeds)) != len(seeds):
        raise SpecError(f"{where}: a seed is given twice: {list(seeds)}")
    return seeds


def _stage(value: Any, where: str, root: Path, fine_tune: bool) -> TrainingStage:
    known = {"config", "steps", "set"} | ({"init_buffer"} if fine_tune else set())
    data = _mapping(value, where, known)
    if "config" not in data or not isinstance(data["config"], str):
        raise SpecError(f"{where}: config (a path from the repository root) is required")
    path = root / data["config"]
    overrides = data.get("set") or {}
    if not isinstance(overrides, dict):
        raise SpecError(f"{where}: set: expected a mapping of config keys")
    try:
        load_config(path, overrides)
    except ValueError as error:
        raise SpecError(f"{where}: {error}") from None
    init_buffer = data.get("init_buffer", True)
    if not isinstance(init_buffer, bool):
        raise SpecError(f"{where}: init_buffer must be true or false")
    steps = data.get("steps")
    return TrainingStage(path, None if steps is None else _integer(steps, f"{where}: steps", 1),
                         init_buffer, tuple(overrides.items()))


def _evaluation(value: Any, where: str) -> Evaluation:
    data = _mapping(value, where, {"stage", "seeds", "noise", "episodes", "path", "n_points",
                                   "approach_steps", "continuing_starts"})
    stage = data.get("stage")
    if not isinstance(stage, str) or not stage.isidentifier():
        raise SpecError(f"{where}: stage must be a name (letters, digits, _), got {stage!r}")
    noise = data.get("noise", "none")
    if noise not in NOISES:
        raise SpecError(f"{where}: noise must be one of {list(NOISES)}, got {noise!r}")
    path = data.get("path")
    if path is not None and path not in PATHS:
        raise SpecError(f"{where}: path must be one of {list(PATHS)}, got {path!r}")
    only = ({"episodes", "continuing_starts"} if path is not None
            else {"n_points", "approach_steps"}) & set(data)
    if only:
        raise SpecError(f"{where}: {sorted(only)} do not apply to "
                        f"{'a path' if path else 'Table II episodes'}")
    continuing = data.get("continuing_starts", False)
    if not isinstance(continuing, bool):
        raise SpecError(f"{where}: continuing_starts must be true or false")
    n_points = data.get("n_points")
    return Evaluation(
        stage=stage, seeds=_seeds(data.get("seeds", [0]), f"{where}: seeds"), noise=noise,
        episodes=_integer(data.get("episodes", 1000), f"{where}: episodes", 1), path=path,
        n_points=None if n_points is None else _integer(n_points, f"{where}: n_points", 2),
        approach_steps=_integer(data.get("approach_steps", 150), f"{where}: approach_steps", 1),
        continuing_starts=continuing)


def load_spec(path: str | Path, root: Path | None = None) -> Spec:
    """Read and check a spec; config paths are relative to ``root`` (the repository root).
    By default that is the grandparent of a spec in a ``training/experiments/`` folder, and the
    working directory for a spec elsewhere (a copy of a spec with other seeds, say)."""
    path = Path(path).resolve()
    if root is None:
        in_repository = path.parent.name == "experiments" and path.parent.parent.name == "training"
        root = path.parents[2] if in_repository else Path.cwd()
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise SpecError(f"{path}: cannot read spec: {error}") from None
    data = _mapping(data, str(path), {"name", "description", "seeds", "cpus_per_trial",
                                      "snapshot_every", "selection", "evaluations", "trials",
                                      "results"})
    selection = _mapping(data.get("selection", {}), f"{path}: selection", {"seed", "episodes"})
    trials = data.get("trials")
    if not isinstance(trials, list) or not trials:
        raise SpecError(f"{path}: trials: expected a non-empty list")
    parsed = []
    for index, entry in enumerate(trials):
        where = f"{path}: trials[{index}]"
        entry = _mapping(entry, where, {"name", "config", "steps", "set", "fine_tune"})
        train = _stage({key: entry[key] for key in ("config", "steps", "set") if key in entry},
                       where, root, fine_tune=False)
        fine_tune = (None if entry.get("fine_tune") is None else
                     _stage(entry["fine_tune"], f"{where}: fine_tune", root, fine_tune=True))
        name = entry.get("name", (fine_tune or train).config.stem)
        if not isinstance(name, str) or not name.replace("-", "_").isidentifier():
            raise SpecError(f"{where}: name must be a plain name, got {name!r}")
        parsed.append(Trial(name, train, fine_tune))
    names = [trial.name for trial in parsed]
    if len(set(names)) != len(names):
        raise SpecError(f"{path}: two trials are named alike: {names} (give name:)")
    evaluations = data.get("evaluations", [])
    if not isinstance(evaluations, list):
        raise SpecError(f"{path}: evaluations: expected a list")
    evaluations = tuple(_evaluation(entry, f"{path}: evaluations[{index}]")
                        for index, entry in enumerate(evaluations))
    stages = [evaluation.stage for evaluation in evaluations]
    if len(set(stages)) != len(stages) or {"train", "fine_tune", "select"} & set(stages):
        raise SpecError(f"{path}: evaluation stages must be distinct and not train, "
                        f"fine_tune or select: {stages}")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name.replace("-", "_").isidentifier():
        raise SpecError(f"{path}: name must be a plain name, got {name!r}")
    seeds = _seeds(data.get("seeds", [0]), f"{path}: seeds")
    results = data.get("results")
    if results is not None and (not isinstance(results, str) or not results.strip()):
        raise SpecError(f"{path}: results: expected a folder path, got {results!r}")
    return Spec(
        name=name, path=path, seeds=seeds, trials=tuple(parsed), evaluations=evaluations,
        selection_seed=_integer(selection.get("seed", 1000), f"{path}: selection: seed"),
        selection_episodes=_integer(selection.get("episodes", 200),
                                    f"{path}: selection: episodes", 1),
        snapshot_every=_integer(data.get("snapshot_every", 25_000), f"{path}: snapshot_every",
                                1),
        cpus_per_trial=_integer(data.get("cpus_per_trial", 1), f"{path}: cpus_per_trial", 1),
        description=str(data.get("description", "")),
        results=None if results is None else root / results)
