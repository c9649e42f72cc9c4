"""How far the exploration noise of a training config moves the tip in one step.

    .venv/bin/python -m ctr_training.exploration_noise \
        --config training/configs/ablations/ego_decay_annealed.yaml [--scales 0.1 0.05] \
        [--samples 150] [--seed 0] [--json FILE]

For each scale of the config's ``action_noise_std`` (the ``tolerance`` schedule multiplies it
by the tolerance in force over the initial one, floored at ``action_noise_min_scale``), it
draws ``--samples`` start equilibria (uniformly sampled valid joints), one Gaussian action
with that std (clipped to the action bound, as SB3's noise is), and moves the model one
env step (the config's substeps), for the extension joints alone, the rotations alone, and
all six. It reports the median and RMS of the tip's displacement (mm), leaving out moves
that snapped or that the model could not solve: whether exploration at the end of the
curriculum is finer than the tolerance the actor has to hit.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import ctr_core
from ctr_core.simulation import StepLimits


JOINT_GROUPS = {"extension": np.r_[1, 1, 1, 0, 0, 0], "rotation": np.r_[0, 0, 0, 1, 1, 1],
                "all": np.ones(6)}


def tip_moves(robot, limits: StepLimits, std: np.ndarray, scale: float, samples: int,
              rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Median and RMS tip displacement (mm) of one noisy step, per joint group.

    :param std: the action noise std per joint (in units of the action bound)
    :param scale: the schedule's factor on ``std``
    """
    figures = {}
    for group, mask in JOINT_GROUPS.items():
        moves = []
        for _ in range(samples):
            start = robot.sample_tip(rng)
            action = np.clip(rng.normal(size=6) * std * scale * mask, -1.0, 1.0)
            end, solved = robot.move(start, limits.delta_from_action(action) / limits.substeps,
                                     limits.substeps)
            if solved and not end.snapped:
                moves.append(np.linalg.norm(end.position - start.position) * 1e3)
        moves = np.array(moves)
        figures[group] = {"median_mm": float(np.median(moves)),
                          "rms_mm": float(np.sqrt(np.mean(moves ** 2))),
                          "moves": int(len(moves))}
    return figures


def main(argv: list[str] | None = None) -> int:
    from ctr_training.config import ConfigError, load_config

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, required=True)
    parser.add_argument("--scales", type=float, nargs="+", default=None,
                        help="factors on the config's noise std (default: the config's "
                             "floor, and the final tolerance over the initial one)")
    parser.add_argument("--samples", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    try:
        config = load_config(args.config)
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    env, algo = config.env, config.algo
    scales = args.scales or [float(algo["action_noise_min_scale"]),
                             env["final_tolerance"] / env["initial_tolerance"]]
    if args.samples < 1 or not all(0.0 < scale <= 1.0 for scale in scales):
        parser.error("--samples must be positive and every scale in (0, 1]")
    robot = ctr_core.load_robot()
    limits = StepLimits(env["max_extension_step"], env["max_rotation_step"], env["substeps"])
    std = np.asarray(algo["action_noise_std"], dtype=float)
    rng = np.random.default_rng(args.seed)
    results = []
    for scale in scales:
        figures = tip_moves(robot, limits, std, scale, args.samples, rng)
        results.append({"scale": scale, **figures})
        print(f"scale {scale:g}: " + ", ".join(
            f"{group} median {value['median_mm']:.2f} mm (rms {value['rms_mm']:.2f})"
            for group, value in figures.items()))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"config": str(args.config), "seed": args.seed,
                                         "samples": args.samples, "results": results},
                                        indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
