"""Training speed: env steps/s of whole training runs, this tree's code against a baseline
commit's, with one trial and with several trials at once, all in the same run.

    .venv/bin/python benchmarks/bench_training.py [--config training/configs/paper/ego_decay.yaml]
        [--steps 500000] [--trials 1 2] [--baseline REV | --no-baseline] [--bound-only]
        [--update-threads 1 2] [--full-buffer] [--checkpoint RUN] [--repeats N]

It first times what bounds the speed on this machine: one 256 x 128 x 128 matrix product (the
gradient step's largest, some twenty per step) and one whole DDPG + HER update of the config
(``HerDDPG``'s gradient step, batch sampling included, on a buffer its envs filled, one torch
thread). ``--update-threads`` times it on other thread counts too; ``--full-buffer`` again on
the buffer filled to its capacity with copies of what it holds; ``--checkpoint RUN`` on a
training run's last checkpoint (its trained networks, optimizer state and replay buffer). A
trial's process runs ``gradient_steps`` updates every ``train_freq`` steps of its ``n_envs``
envs, one after another however the envs overlap them, so ``n_envs * train_freq /
(gradient_steps * update time)`` env steps/s is the most one trial can reach;
``--bound-only`` stops there.
Each (code, trials) case starts
``trials`` runs of the config together (seeds 0, 1, ...), each one process with one torch
thread, into a temporary folder, evaluations and checkpoints at the config's cadence, as
``ctr-train`` runs them. The figures are each run's ``summary.json``
``steps_per_s`` and their sum. ``--repeats N`` runs every case N times, the codes taking
turns, so that a drift in the machine's speed falls on both; the ratio is of the sums over
the repeats. The baseline is ``--baseline``'s commit checked out into a
temporary git worktree (its kernels compiled first, not timed), run with its own code. A full
run (the default 500,000 steps) is what the target is stated for: later phases reset more
often and the evaluations add up. Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
# The last commit before the fused gradient step and the numpy HER sampler.
BASELINE_COMMIT = "cbf529c"
TARGET_STEPS_PER_S = 400.0


def matmul_ms(rows: int = 256, width: int = 128, repeats: int = 2000) -> float:
    """One float32 ``rows x width`` by ``width x width`` product on one torch thread (the
    gradient step's largest, about twenty per step), the best of three rounds, in ms."""
    import torch

    torch.set_num_threads(1)
    left, right = torch.randn(rows, width), torch.randn(width, width)
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        for _ in range(repeats):
            left @ right
        best = min(best, (time.perf_counter() - started) / repeats * 1e3)
    return best


def fill_to_capacity(buffer) -> int:
    """Fill the rest of a HER replay buffer with copies of what its envs stored (each copy's
    episode starts shifted with it), so that batches are drawn from a buffer as large as a
    whole run's; the number of transitions it then holds."""
    held = buffer.pos
    if buffer.full or held == 0:
        raise ValueError("fill_to_capacity needs a partly filled buffer")
    copies = buffer.buffer_size // held
    arrays = [*buffer.observations.values(), *buffer.next_observations.values(),
              buffer.actions, buffer.rewards, buffer.dones, buffer.timeouts, buffer.ep_length]
    for copy in range(1, copies):
        rows = slice(copy * held, (copy + 1) * held)
        for array in arrays:
            array[rows] = array[:held]
        buffer.ep_start[rows] = buffer.ep_start[:held] + copy * held
    # The rows past the last copy keep ep_length 0: never sampled, like a running episode's.
    buffer.full = True
    return copies * held * buffer.n_envs


def checkpoint_update_ms(run: Path, updates: int = 300) -> tuple[float, dict]:
    """One update of a training run's last checkpoint (``RUN/checkpoints``: its networks,
    optimizer state and replay buffer, as a resumed run starts), on one torch thread, the
    best of three rounds of ``updates``, in ms; and the run's algo settings."""
    import torch
    from stable_baselines3.common.logger import configure

    from ctr_core.learning import HerDDPG, training_envs
    from ctr_training.config import load_config
    from ctr_training.train import CHECKPOINT_BUFFER, CHECKPOINT_MODEL

    torch.set_num_threads(1)
    config = load_config(run / "config.yaml")
    algo = config.algo
    envs = training_envs(config.env_kwargs(), algo["n_envs"], config.seed,
                         config.max_episode_steps, goal_sampling=config.goal_sampling)
    try:
        model = HerDDPG.load(run / "checkpoints" / CHECKPOINT_MODEL, env=envs, device="cpu")
        model.load_replay_buffer(run / "checkpoints" / CHECKPOINT_BUFFER)
        model.set_logger(configure(None, []))
        buffer = model.replay_buffer
        held = (buffer.buffer_size if buffer.full else buffer.pos) * buffer.n_envs
        return best_update_ms(model, updates), dict(algo, filled_transitions=held)
    finally:
        envs.close()


def best_update_ms(model, updates: int) -> float:
    """The best of three rounds of ``updates`` gradient steps of ``model``, ms per step."""
    best = float("inf")
    for _ in range(3):
        started = time.perf_counter()
        model._gradient_steps_now(updates, model.batch_size)
        best = min(best, (time.perf_counter() - started) / updates * 1e3)
    return best


def update_ms(config_path: Path, threads: list[int], fill_steps: int = 3000,
              updates: int = 300, full_buffer: bool = False) -> tuple[dict[Any, float], dict]:
    """One DDPG + HER update of the config's model (``HerDDPG``'s gradient step on a replay
    buffer that ``fill_steps`` env steps of training filled, in-process envs) on each number
    of torch threads, the best of three rounds of ``updates``, in ms; and the config's algo
    settings. With ``full_buffer`` it is timed again on one thread once the buffer is filled
    to its capacity (:func:`fill_to_capacity`), under the key ``"full buffer"``."""
    import torch

    from ctr_core.learning import training_envs
    from ctr_training.config import load_config
    from ctr_training.train import build_model

    torch.set_num_threads(1)
    config = load_config(config_path)
    algo = config.algo
    envs = training_envs(config.env_kwargs(), algo["n_envs"], config.seed,
                         config.max_episode_steps, goal_sampling=config.goal_sampling)
    try:
        with tempfile.TemporaryDirectory(prefix="bench-update-") as scratch:
            model = build_model(config, envs, Path(scratch))
            model.learn(total_timesteps=max(fill_steps, algo["learning_starts"] + 1000))
        times: dict[Any, float] = {}
        for count in threads:
            torch.set_num_threads(count)
            times[count] = best_update_ms(model, updates)
        if full_buffer:
            torch.set_num_threads(1)
            algo = dict(algo, filled_transitions=fill_to_capacity(model.replay_buffer))
            times["full buffer"] = best_update_ms(model, updates)
    finally:
        torch.set_num_threads(1)
        envs.close()
    return times, algo


def train_command(tree: Path) -> list[str]:
    """The training command of the code in ``tree`` (a script before ``ctr_training``)."""
    script = tree / "training" / "train.py"
    if script.is_file():
        return [sys.executable, str(script)]
    return [sys.executable, "-m", "ctr_training.train"]


def code_environment(tree: Path) -> dict[str, str]:
    """The environment that makes Python import ``tree``'s ctr_core and ctr_training."""
    environment = dict(os.environ)
    paths = [str(tree / "src" / "ctr_core"), str(tree / "training")]
    environment["PYTHONPATH"] = os.pathsep.join(paths + [environment.get("PYTHONPATH", "")])
    return environment


def baseline_tree(revision: str, folder: Path) -> Path:
    """``revision`` checked out into a worktree under ``folder``, its kernels compiled."""
    tree = folder / "baseline"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet",
                    str(tree), revision], check=True)
    subprocess.run([sys.executable, "-m", "ctr_core.kernels"], env=code_environment(tree),
                   check=True, stdout=subprocess.DEVNULL)
    return tree


def run_case(tree: Path, config: Path, steps: int, trials: int, folder: Path) -> list[dict]:
    """``trials`` runs of ``config`` started together with ``tree``'s code; their summaries."""
    processes, outs = [], []
    for seed in range(trials):
        out = folder / f"seed{seed}"
        outs.append(out)
        command = [*train_command(tree), "--config", str(config), "--steps", str(steps),
                   "--seed", str(seed), "--out", str(out), "--no-progress"]
        processes.append(subprocess.Popen(command, env=code_environment(tree), cwd=tree,
                                          stdout=subprocess.DEVNULL))
    failed = [process.wait() for process in processes]
    if any(failed):
        raise SystemExit(f"a training run failed (exit codes {failed}); command: {command}")
    return [json.loads((out / "summary.json").read_text()) for out in outs]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path,
                        default=ROOT / "training/configs/paper/ego_decay.yaml")
    parser.add_argument("--steps", type=int, default=500_000)
    parser.add_argument("--trials", type=int, nargs="+", default=[1, 2],
                        help="numbers of concurrent trials to measure")
    parser.add_argument("--baseline", default=BASELINE_COMMIT, metavar="REV",
                        help=f"baseline commit (default {BASELINE_COMMIT})")
    parser.add_argument("--no-baseline", action="store_true", help="measure this tree only")
    parser.add_argument("--bound-only", action="store_true",
                        help="time the matrix product and the update only, no training runs")
    parser.add_argument("--update-threads", type=int, nargs="+", default=[1], metavar="N",
                        help="torch threads to time the update on (trials run on one)")
    parser.add_argument("--checkpoint", type=Path, metavar="RUN",
                        help="time the update of a training run's last checkpoint too (its "
                             "trained networks, optimizer state and replay buffer)")
    parser.add_argument("--repeats", type=int, default=1, metavar="N",
                        help="run every case N times, the codes taking turns (default 1)")
    parser.add_argument("--full-buffer", action="store_true",
                        help="time the update again on a replay buffer filled to its "
                             "capacity, as late in a whole run")
    args = parser.parse_args(argv)
    if (args.steps <= 0 or min(args.trials) <= 0 or min(args.update_threads) <= 0
            or args.repeats <= 0):
        parser.error("--steps, --trials, --update-threads and --repeats must be positive")
    config = args.config.resolve()
    product = matmul_ms()
    print(f"one 256 x 128 x 128 float32 product, one thread: {product:.3f} ms "
          f"({2 * 256 * 128 * 128 / product / 1e6:.1f} GFLOP/s)", flush=True)
    updates, algo = update_ms(config, args.update_threads, full_buffer=args.full_buffer)
    labels = {threads: f"{threads} torch thread(s)" for threads in args.update_threads}
    if args.full_buffer:
        labels["full buffer"] = (f"1 torch thread, a buffer of {algo['filled_transitions']:,} "
                                 "transitions")
    if args.checkpoint is not None:
        updates["checkpoint"], trained = checkpoint_update_ms(args.checkpoint.resolve())
        labels["checkpoint"] = (f"1 torch thread, {args.checkpoint}'s checkpoint (trained "
                                f"networks, {trained['filled_transitions']:,} transitions)")
    for threads, update in updates.items():
        ceiling = algo["n_envs"] * algo["train_freq"] / (algo["gradient_steps"] * update * 1e-3)
        where = labels[threads]
        print(f"one DDPG + HER update (batch {algo['batch_size']}, net {algo['net_arch']}), "
              f"{where}: {update:.2f} ms; {algo['gradient_steps']} update(s) "
              f"every {algo['n_envs'] * algo['train_freq']} env steps ({algo['n_envs']} envs): "
              f"at most {ceiling:.0f} env steps/s for one trial", flush=True)
    if args.bound_only:
        print(f"target: {TARGET_STEPS_PER_S:.0f} env steps/s with one trial over a full run")
        return 0
    with tempfile.TemporaryDirectory(prefix="bench-training-") as scratch:
        scratch = Path(scratch)
        trees = {"this tree": ROOT}
        if not args.no_baseline:
            trees = {f"baseline {args.baseline}": baseline_tree(args.baseline, scratch),
                     **trees}
        try:
            rates: dict[tuple[str, int], float] = {}
            for repeat in range(args.repeats):
                for trials in args.trials:
                    for label, tree in trees.items():
                        started = time.perf_counter()
                        summaries = run_case(tree, config, args.steps, trials,
                                             scratch / f"{label.split()[0]}-{trials}-{repeat}")
                        each = [summary["steps_per_s"] for summary in summaries]
                        rates[label, trials] = rates.get((label, trials), 0.0) + sum(each)
                        print(f"{label:>18}, {trials} trial(s), run {repeat + 1}: "
                              f"{sum(each):6.1f} env steps/s in all"
                              f" (each: {', '.join(f'{rate:.1f}' for rate in each)}); "
                              f"{args.steps} steps per trial in "
                              f"{time.perf_counter() - started:.0f} s", flush=True)
        finally:
            if not args.no_baseline:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(trees[f"baseline {args.baseline}"])], check=False)
    if not args.no_baseline:
        for trials in args.trials:
            ratio = rates["this tree", trials] / rates[f"baseline {args.baseline}", trials]
            print(f"this tree / baseline, {trials} trial(s): x{ratio:.2f}")
    print(f"target: {TARGET_STEPS_PER_S:.0f} env steps/s with one trial over a full run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
