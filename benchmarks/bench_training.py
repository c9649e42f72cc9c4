"""Training speed (issue 3's target: >= 185 env steps/s on 2 cores): the same config trained
in three modes, one after the other in the same run:

* ``inline``: envs and evaluations in the training process (``eval.background: false``);
* ``sync``: envs in the training process, evaluations in a worker process (the default);
* ``overlapped``: also the envs in subprocesses, the gradient steps running while they step
  (``algo.subprocess_envs: true``).

    .venv/bin/python benchmarks/bench_training.py [--config training/configs/ego_decay.yaml]
                                                  [--steps 30000] [--modes inline sync overlapped]

Each mode is a fresh ``training/train.py`` run of ``--steps`` steps into a temporary folder,
evaluations included at the config's cadence (every 20,000 steps: 30,000 steps hold one, in
the middle); the figure is its ``summary.json`` ``steps_per_s``. A 500k-step run at that rate
takes 500,000 / steps_per_s seconds. Run it on an otherwise idle machine: all but ``inline``
use the second core.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "training"))

import train  # noqa: E402

# mode: (algo.subprocess_envs, eval.background)
MODES = {"inline": (False, False), "sync": (False, True), "overlapped": (True, True)}


def run(config: Path, steps: int, mode: str, folder: Path) -> dict:
    data = yaml.safe_load(config.read_text())
    data.setdefault("algo", {})["subprocess_envs"], data.setdefault("eval", {})["background"] = \
        MODES[mode]
    data["checkpoint_every"] = 10 * steps  # no checkpoint: it is not what is measured
    config_path = folder / f"{mode}.yaml"
    config_path.write_text(yaml.safe_dump(data))
    out = folder / mode
    code = train.main(["--config", str(config_path), "--out", str(out), "--steps", str(steps),
                       "--no-progress"])
    if code != 0:
        raise SystemExit(f"training in mode {mode} failed with exit code {code}")
    return json.loads((out / "summary.json").read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=Path, default=ROOT / "training/configs/ego_decay.yaml")
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--modes", nargs="+", choices=list(MODES), default=list(MODES))
    args = parser.parse_args(argv)
    if args.steps <= 0:
        parser.error("--steps must be positive")
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench-training-") as folder:
        for mode in args.modes:
            results[mode] = run(args.config, args.steps, mode, Path(folder))
            rate = results[mode]["steps_per_s"]
            print(f"{mode:>10}: {rate:6.1f} env steps/s over {args.steps} steps "
                  f"({results[mode]['wall_s']:.0f} s; 500k steps in "
                  f"{500_000 / rate / 60:.0f} min)")
    if "inline" in results:
        for mode in results:
            if mode != "inline":
                ratio = results[mode]["steps_per_s"] / results["inline"]["steps_per_s"]
                print(f"{mode} / inline: x{ratio:.2f}")
    print("target: 185 steps/s (a 500k-step run in 45 min)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
