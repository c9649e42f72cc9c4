"""What running through ``ctr-experiment`` on Ray costs: the same config trained by a plain
``ctr-train`` and as a one-trial experiment, then two trials at once, in the same run.

    .venv/bin/python benchmarks/bench_experiments.py [--steps 20000]
        [--config training/configs/paper/ego_decay.yaml]

Prints, for a plain ``ctr-train`` run, a one-trial experiment and a two-trial experiment
(seeds 0 and 1 at once, one CPU each): the wall time, the env steps/s in all (the trials'
``steps_per_s`` summed), Ray's start-up (from the driver's own line) and the experiment's
overhead over the plain run (wall time beyond its training stage's: Ray, the trial task, the
selection of the one snapshot on one episode, the rows). Run it on an otherwise idle machine.
"""

from __future__ import annotations

import argparse
import csv
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def timed(command: list[str]) -> tuple[float, str]:
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stdout}\n{done.stderr}")
    return time.perf_counter() - started, done.stdout


def spec_for(config: Path, steps: int, folder: Path) -> Path:
    """A spec of one trial of ``config`` for ``steps`` steps: train, one snapshot, a
    one-episode selection, export; no evaluations."""
    spec = {"name": "bench", "seeds": [0, 1], "cpus_per_trial": 1, "snapshot_every": steps,
            "selection": {"seed": 1000, "episodes": 1}, "evaluations": [],
            "trials": [{"name": "bench", "config": str(config), "steps": steps}]}
    path = folder / "bench.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def experiment(spec: Path, seeds: int, folder: Path) -> dict:
    results = folder / f"results{seeds}"
    wall, output = timed([str(BIN / "ctr-experiment"), "run", str(spec), "--seeds", str(seeds),
                          "--results", str(results), "--out", str(folder / f"runs{seeds}")])
    start = re.search(r"([\d.]+) s to start", output)
    with open(results / "runs.csv", newline="") as stream:
        trains = [row for row in csv.DictReader(stream) if row["stage"] == "train"]
    return {"wall_s": wall, "ray_start_s": float(start.group(1)) if start else None,
            "train_wall_s": max(float(row["wall_s"]) for row in trains),
            "steps_per_s": sum(float(row["steps_per_s"]) for row in trains)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path,
                        default=ROOT / "training/configs/paper/ego_decay.yaml")
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args(argv)
    if args.steps <= 0:
        parser.error("--steps must be positive")
    config = args.config.resolve()
    with tempfile.TemporaryDirectory(prefix="bench-experiments-") as scratch:
        scratch = Path(scratch)
        plain_wall, _ = timed([str(BIN / "ctr-train"), "--config", str(config), "--steps",
                               str(args.steps), "--out", str(scratch / "plain"),
                               "--no-progress"])
        summary = yaml.safe_load((scratch / "plain" / "summary.json").read_text())
        print(f"plain ctr-train: {plain_wall:6.1f} s wall, {summary['steps_per_s']:.1f} env "
              f"steps/s ({args.steps} steps)")
        spec = spec_for(config, args.steps, scratch)  # the config by its absolute path
        for seeds in (1, 2):
            figures = experiment(spec, seeds, scratch)
            overhead = figures["wall_s"] - figures["train_wall_s"]
            print(f"ctr-experiment, {seeds} trial(s): {figures['wall_s']:6.1f} s wall, "
                  f"{figures['steps_per_s']:.1f} env steps/s in all; Ray start-up "
                  f"{figures['ray_start_s']:.1f} s; {overhead:.1f} s beyond the training "
                  f"stage (plain ctr-train: {plain_wall - summary['wall_s']:.1f} s beyond "
                  f"its training)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
