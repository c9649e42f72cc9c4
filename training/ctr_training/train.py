"""Train DDPG + HER on CTRReach-v0 from a YAML config, with checkpoints that resume.

    .venv/bin/ctr-train --config training/configs/paper/ego_decay.yaml \
        [--steps N] [--out DIR] [--resume DIR] [--seed S]

Writes into ``--out`` (default ``training/runs/<config>-seed<S>``): TensorBoard and CSV logs,
``eval.csv`` (mean error and success rate vs step), ``best_policy/`` (the exported actor of
the periodic evaluation with the lowest mean error so far, ready for ``ctr-evaluate`` and the
policy node), ``checkpoints/`` (model and replay buffer, the latest only), and at the end
``model.zip`` and ``summary.json`` (steps, wall_s, steps_per_s). ``--resume DIR`` continues the
run in DIR from its latest checkpoint.

``--snapshot-every K`` also exports the actor every K steps and at the end into
``snapshots/<step>/`` (policy folders, as ``ctr-export`` writes), for a later pick among them
(``ctr-experiment``'s select stage). ``--threads N`` sets torch's threads (default 1, one per
CPU a scheduler gave the run). Each checkpoint prints ``checkpoint at step N``.

``--init-from RUN`` fine-tunes: a new run with ``--config``'s settings whose networks (and
optimiser states) start as those of RUN's latest checkpoint, ``--init-buffer`` also its
replay buffer. Steps count from 0, so its curriculum starts again (give it a constant one);
``init_from.json`` in the run folder says where it started.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import signal
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ctr_core.runtime import REPLACEMENT_SUFFIXES
from ctr_training.config import TrainingConfig, load_config
from ctr_training.export import INIT_SOURCE, read_init_source

CHECKPOINT_MODEL = "model.zip"
CHECKPOINT_BUFFER = "replay_buffer.pkl"
CHECKPOINT_META = "meta.json"
BEST_POLICY = "best_policy"
SNAPSHOTS = "snapshots"
# What a fine-tune must share with its source run: the networks' shapes and inputs, and, to
# reuse its replay buffer, everything that made and relabels the stored transitions.
SAME_FOR_NETWORKS = (("env", "representation"), ("algo", "net_arch"), ("scaling", None))
SAME_FOR_BUFFER = (("env", "noise"), ("env", "reward_on_true_tip"), ("env", "substeps"),
                   ("env", "max_extension_step"), ("env", "max_rotation_step"),
                   ("env", "robot_file"), ("algo", "buffer_size"),
                   ("algo", "her_n_sampled_goal"), ("algo", "her_goal_selection_strategy"),
                   ("algo", "her_terminal_on_success"), ("max_episode_steps", None))
# (section, None): a top-level setting, compared whole.


def build_model(config: TrainingConfig, env, out: Path):
    from stable_baselines3.common.noise import NormalActionNoise

    from ctr_core.learning import (CurriculumHerReplayBuffer, GoalErrorExtractor, GoalPolicy,
                                   HerDDPG)

    algo = config.algo
    return HerDDPG(
        GoalPolicy,
        env,
        learning_rate=algo["learning_rate"],
        buffer_size=algo["buffer_size"],
        learning_starts=algo["learning_starts"],
        batch_size=algo["batch_size"],
        tau=algo["tau"],
        gamma=algo["gamma"],
        train_freq=algo["train_freq"],
        gradient_steps=algo["gradient_steps"],
        action_l2=algo["action_l2"],
        clip_target=algo["clip_target"],
        action_noise=NormalActionNoise(np.zeros(6), np.asarray(algo["action_noise_std"])),
        replay_buffer_class=CurriculumHerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": algo["her_n_sampled_goal"],
                              "goal_selection_strategy": algo["her_goal_selection_strategy"],
                              "terminal_on_success": algo["her_terminal_on_success"]},
        policy_kwargs={
            "net_arch": list(algo["net_arch"]),
            "features_extractor_class": GoalErrorExtractor,
            "features_extractor_kwargs": GoalErrorExtractor.kwargs_for(config.scaling),
            # The fused CPU Adam step is about a third cheaper than the default loop.
            "optimizer_kwargs": {"fused": True},
        },
        tensorboard_log=None,
        seed=config.seed,
        device="cpu",
        verbose=0,
    )


class Checkpointer:
    """Saves model, replay buffer and run metadata every ``every_steps``, atomically (write to
    a temporary folder, then rename), keeping only the latest checkpoint."""

    def __init__(self, folder: Path, every_steps: int) -> None:
        self.folder = folder
        self.every_steps = int(every_steps)

    def save(self, model, meta: dict[str, Any]) -> None:
        def write(staging: Path) -> None:
            model.save(staging / CHECKPOINT_MODEL)
            model.save_replay_buffer(staging / CHECKPOINT_BUFFER)
            (staging / CHECKPOINT_META).write_text(json.dumps(meta, indent=2))

        replace_folder(self.folder, write)


def replace_folder(folder: Path, write: Callable[[Path], None]) -> None:
    """Fill ``folder`` anew: ``write(staging)`` fills a sibling staging folder, which then
    takes the old folder's place (renamed aside first, removed last), so that a cut-off
    leaves the old folder or the new one, never a half-written one.
    """
    staging_suffix, aside_suffix = REPLACEMENT_SUFFIXES
    staging = folder.with_name(folder.name + staging_suffix)
    if staging.exists():
        for path in staging.iterdir():
            path.unlink()
    staging.mkdir(parents=True, exist_ok=True)
    write(staging)
    old = folder.with_name(folder.name + aside_suffix)
    if folder.exists():
        folder.rename(old)
    staging.rename(folder)
    if old.exists():
        for path in old.iterdir():
            path.unlink()
        old.rmdir()


class BestPolicyKeeper:
    """Exports the actor of each periodic evaluation whose mean error is the lowest so far
    into ``folder`` (a policy folder, as ``ctr-export`` writes), so that a run whose later
    evaluations get worse still ships its best. The choice is made on the run's own
    evaluation episodes (``eval`` seed), not on the Table II ones.

    :param folder: the policy folder; a policy already there (a resumed run) is the one to beat
    :param config: the run's config
    """

    def __init__(self, folder: Path, config: TrainingConfig) -> None:
        self.folder = folder
        self.config = config
        # A fine-tune's run folder says where it started before any evaluation runs.
        self.init_source = read_init_source(folder.parent)
        self.best_mean_error_mm = float("inf")
        from ctr_core.runtime import METADATA_FILE

        metadata = folder / METADATA_FILE
        if metadata.is_file():
            selection = json.loads(metadata.read_text())["source"]["evaluation"]
            self.best_mean_error_mm = float(selection["mean_error_mm"])

    def __call__(self, step: int, summary: dict[str, float], layers, scaling) -> None:
        if not summary["mean_error_mm"] < self.best_mean_error_mm:
            return
        source = {"run": str(self.folder.parent), "steps": int(step),
                  "selected_by": (f"lowest mean error of the periodic evaluations "
                                  f"({self.config.eval['episodes']} episodes, seed "
                                  f"{self.config.eval['seed']})"),
                  "evaluation": dict(summary)}
        write_run_policy(self.folder, self.config, layers, scaling, source, self.init_source)
        self.best_mean_error_mm = float(summary["mean_error_mm"])


def init_source_mismatches(source: TrainingConfig, config: TrainingConfig,
                           with_buffer: bool) -> list[str]:
    """The settings a fine-tune of ``source`` with ``config`` would change but must keep.

    :param with_buffer: the source's replay buffer is reused too
    """
    keys = SAME_FOR_NETWORKS + (SAME_FOR_BUFFER if with_buffer else ())
    mismatches = []
    for section, key in keys:
        if key is None:
            ours, theirs, name = getattr(config, section), getattr(source, section), section
        else:
            ours = getattr(config, section).get(key)
            theirs = getattr(source, section).get(key)
            name = f"{section}.{key}"
        if ours != theirs:
            mismatches.append(f"{name}: {theirs!r} in the source run, {ours!r} here")
    return mismatches


def init_from_run(model, source_run: Path, with_buffer: bool) -> dict[str, Any]:
    """Load the networks (and optimiser states; with ``with_buffer`` the replay buffer) of
    ``source_run``'s latest checkpoint into ``model``; returns the provenance to record.
    """
    checkpoint = source_run / "checkpoints"
    meta = json.loads((checkpoint / CHECKPOINT_META).read_text())
    model_path = checkpoint / CHECKPOINT_MODEL
    model.set_parameters(str(model_path), exact_match=True, device="cpu")
    if with_buffer:
        model.load_replay_buffer(checkpoint / CHECKPOINT_BUFFER)
    return {"run": str(source_run.resolve()), "config": meta["config"], "seed": meta["seed"],
            "steps": int(meta["steps"]),
            "model_sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
            "replay_buffer": bool(with_buffer)}


def write_run_policy(folder: Path, config: TrainingConfig, layers, scaling,
                     source: dict[str, Any], init_source: dict[str, Any] | None) -> None:
    """Write a run's actor into the policy folder ``folder`` (atomically), its ``source``
    with where a fine-tune started (``init_source``, if any)."""
    from ctr_training.export import run_policy_metadata, write_policy

    if init_source is not None:
        source = dict(source, init_from=init_source)
    metadata = run_policy_metadata(config, layers, scaling, source)
    replace_folder(folder, lambda staging: write_policy(staging, layers, metadata))


def write_snapshot(model, config: TrainingConfig, out: Path) -> Path:
    """Export the actor as it is now into ``out/snapshots/<step>/``; returns the folder."""
    from ctr_core.learning import actor_layers

    step = int(model.num_timesteps)
    layers, scaling = actor_layers(model)
    folder = out / SNAPSHOTS / f"{step:09d}"
    write_run_policy(folder, config, layers, scaling,
                     {"run": str(out), "steps": step, "snapshot": True}, read_init_source(out))
    return folder


def make_callbacks(config: TrainingConfig, out: Path, checkpointer: Checkpointer,
                   run_meta: dict[str, Any], started: float, snapshot_every: int | None = None):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from ctr_core.learning import CurriculumCallback, ReachEvalCallback

    evaluation = ReachEvalCallback(config.eval_env_kwargs(), config.max_episode_steps,
                                   config.eval["every_steps"], config.eval["episodes"],
                                   out / "eval.csv", seed=config.eval["seed"],
                                   background=config.eval["background"],
                                   on_evaluated=BestPolicyKeeper(out / BEST_POLICY, config),
                                   verbose=1)

    class CheckpointCallback(BaseCallback):
        """A checkpoint every ``checkpoint_every`` steps and at the end of training (what a
        fine-tune starts from)."""

        def __init__(self) -> None:
            super().__init__()
            self._next = 0
            self._saved_at = -1

        def _on_training_start(self) -> None:
            every = checkpointer.every_steps
            self._next = (self.num_timesteps // every + 1) * every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next += checkpointer.every_steps
                self.save()
            return True

        def _on_training_end(self) -> None:
            if self.num_timesteps != self._saved_at:
                self.save()

        def save(self) -> None:
            meta = dict(run_meta, steps=int(self.num_timesteps),
                        wall_s=run_meta["wall_s"] + time.perf_counter() - started)
            checkpointer.save(self.model, meta)
            self._saved_at = self.num_timesteps
            print(f"checkpoint at step {self.num_timesteps}", flush=True)

    algo = config.algo
    if algo["action_noise_schedule"] not in ("constant", "tolerance"):
        raise ValueError(f"algo.action_noise_schedule must be constant or tolerance, got "
                         f"{algo['action_noise_schedule']!r}")
    curriculum = CurriculumCallback(
        noise_std=(np.asarray(algo["action_noise_std"])
                   if algo["action_noise_schedule"] == "tolerance" else None),
        noise_min_scale=float(algo["action_noise_min_scale"]),
        noise_free_envs=algo["noise_free_envs"])

    class SnapshotCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._next = 0

        def _on_training_start(self) -> None:
            self._next = (self.num_timesteps // snapshot_every + 1) * snapshot_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next += snapshot_every
                write_snapshot(self.model, config, out)
            return True

    callbacks = [curriculum, evaluation, CheckpointCallback()]
    if snapshot_every is not None:
        callbacks.append(SnapshotCallback())
    return CallbackList(callbacks)


def _exit_on_signal(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, help="training/configs/NAME.yaml")
    parser.add_argument("--steps", type=int, help="total env steps (default: the config's)")
    parser.add_argument("--out", type=Path, help="run folder")
    parser.add_argument("--resume", type=Path, help="continue the run in this folder")
    parser.add_argument("--seed", type=int, help="seed (default: the config's)")
    parser.add_argument("--init-from", type=Path, metavar="RUN",
                        help="fine-tune: start from the networks of RUN's latest checkpoint")
    parser.add_argument("--init-buffer", action="store_true",
                        help="with --init-from: also start from RUN's replay buffer")
    parser.add_argument("--snapshot-every", type=int, metavar="K",
                        help="export the actor every K steps and at the end into snapshots/")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (default 1: one per CPU given to the run)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def resolve_run(args: argparse.Namespace, parser: argparse.ArgumentParser
                ) -> tuple[TrainingConfig, Path, dict[str, Any] | None]:
    """The run the arguments ask for: its config, its folder (created, with the config, for
    a new run) and, for ``--resume``, its checkpoint's meta; a usage error otherwise."""
    if args.init_from is not None and args.resume is not None:
        parser.error("--init-from starts a new run; --resume continues one: give one of them")
    if args.init_buffer and args.init_from is None:
        parser.error("--init-buffer needs --init-from")
    if args.resume is not None:
        checkpoint = args.resume / "checkpoints"
        if not (checkpoint / CHECKPOINT_META).exists():
            parser.error(f"no checkpoint to resume in {checkpoint}")
        config = load_config(args.resume / "config.yaml")
        if args.steps is not None:
            config.total_steps = args.steps
        return config, args.resume, json.loads((checkpoint / CHECKPOINT_META).read_text())
    source_config = None
    if args.init_from is not None:
        if not (args.init_from / "checkpoints" / CHECKPOINT_META).exists():
            parser.error(f"--init-from: no checkpoint in {args.init_from / 'checkpoints'}")
        source_config = load_config(args.init_from / "config.yaml")
    if args.config is None:
        parser.error("--config is required unless --resume is given")
    config = load_config(args.config)
    if args.seed is not None:
        config.seed = args.seed
    if args.steps is not None:
        config.total_steps = args.steps
    if source_config is None and config.fine_tunes is not None:
        parser.error(f"{args.config} fine-tunes runs of {config.fine_tunes}: give "
                     "--init-from RUN")
    if source_config is not None:
        if config.fine_tunes != source_config.name:
            parser.error(f"--init-from {args.init_from}: a run of {source_config.name}, "
                         f"but {args.config} fine-tunes "
                         f"{config.fine_tunes or 'nothing (no fine_tunes key)'}")
        mismatches = init_source_mismatches(source_config, config, args.init_buffer)
        if mismatches:
            reused = "networks and buffer" if args.init_buffer else "networks"
            parser.error(f"--init-from {args.init_from}: the config changes what the "
                         f"source's {reused} depend on: {'; '.join(mismatches)}")
    out = args.out or Path("training/runs") / f"{config.name}-seed{config.seed}"
    if (out / "checkpoints").exists():
        parser.error(f"{out} holds a run already: use --resume {out} or another --out")
    out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.yaml")
    return config, out, None


def start_model(config: TrainingConfig, env, out: Path, args: argparse.Namespace,
                resume_meta: dict[str, Any] | None):
    """The model to train: new (from ``--init-from``'s networks, if given), or the resumed
    checkpoint's; with the steps and wall seconds already done."""
    from ctr_core.learning import HerDDPG

    if resume_meta is None:
        model = build_model(config, env, out)
        if args.init_from is not None:
            init_source = init_from_run(model, args.init_from, args.init_buffer)
            (out / INIT_SOURCE).write_text(json.dumps(init_source, indent=2) + "\n")
            print(f"starting from {args.init_from} at its step {init_source['steps']}")
        return model, 0, 0.0
    model = HerDDPG.load(out / "checkpoints" / CHECKPOINT_MODEL, env=env, device="cpu")
    model.load_replay_buffer(out / "checkpoints" / CHECKPOINT_BUFFER)
    # The exploration noise of the run's config (a schedule may rescale it later).
    from stable_baselines3.common.noise import NormalActionNoise

    model.action_noise = NormalActionNoise(np.zeros(6),
                                           np.asarray(config.algo["action_noise_std"]))
    done_steps, wall_before = int(resume_meta["steps"]), float(resume_meta["wall_s"])
    print(f"resuming {out} at step {done_steps} ({wall_before:.0f} s so far)")
    return model, done_steps, wall_before


def write_summary(model, config: TrainingConfig, out: Path, done_steps: int,
                  wall_s: float, session_s: float) -> None:
    """``model.zip`` and ``summary.json`` (steps, wall time, speed; the fine-tune source)."""
    model.save(out / "model.zip")
    steps = int(model.num_timesteps)
    from ctr_core.provenance import code_state

    code = code_state()
    summary = {
        "config": config.name,
        "config_sha256": config.sha256(),
        "git_commit": code["commit"],
        "git_dirty": code["dirty"],
        "seed": config.seed,
        "steps": steps,
        "wall_s": round(wall_s, 1),
        "steps_per_s": round(steps / wall_s, 1) if wall_s > 0 else None,
        "session_steps_per_s": round((steps - done_steps) / session_s, 1),
    }
    init_source = read_init_source(out)
    if init_source is not None:
        summary["init_from"] = init_source
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.snapshot_every is not None and args.snapshot_every <= 0:
        parser.error("--snapshot-every must be positive")
    if args.threads <= 0:
        parser.error("--threads must be positive")

    import torch

    torch.set_num_threads(args.threads)
    from stable_baselines3.common.logger import configure

    from ctr_core.learning import training_envs

    config, out, resume_meta = resolve_run(args, parser)
    env = training_envs(config.env_kwargs(), config.algo["n_envs"], config.seed,
                        config.max_episode_steps, subprocess=config.algo["subprocess_envs"],
                        goal_sampling=config.goal_sampling)
    try:
        model, done_steps, wall_before = start_model(config, env, out, args, resume_meta)
    except BaseException:
        env.close()
        raise
    model.set_logger(configure(str(out / "logs"), ["csv", "tensorboard"]))
    run_meta = {"config": config.name, "seed": config.seed, "wall_s": wall_before}
    started = time.perf_counter()
    callbacks = make_callbacks(config, out, Checkpointer(out / "checkpoints",
                                                         config.checkpoint_every), run_meta,
                               started, args.snapshot_every)
    remaining = config.total_steps - done_steps
    # SIGTERM (a scheduler, kill) unwinds like Ctrl-C, so the env and evaluation workers stop
    # with the run; the last checkpoint is what --resume continues from.
    signal.signal(signal.SIGTERM, _exit_on_signal)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callbacks,
                        reset_num_timesteps=resume_meta is None,
                        progress_bar=not args.no_progress)
    except BaseException:
        env.close()
        raise
    finally:
        for callback in callbacks.callbacks:
            if hasattr(callback, "close"):
                callback.close()
    session_s = time.perf_counter() - started
    if args.snapshot_every is not None:
        write_snapshot(model, config, out)  # the end, whatever the cadence
    write_summary(model, config, out, done_steps, wall_before + session_s, session_s)
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
