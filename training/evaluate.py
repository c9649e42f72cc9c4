"""Evaluate an exported policy on CTRReach-v0 (Table II row): final error and success rate.

    .venv/bin/python training/evaluate.py --policy training/policies/ego_decay \
        --episodes 1000 --seed 0 [--noise paper] [--json FILE]

Each episode: start where the previous one ended (uniformly sampled valid joints with
``--resample-start``), a goal from uniformly sampled valid joints, the deterministic actor for
up to 150 steps or until the tip is within the policy's goal tolerance (1 mm).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym

import ctr_core
from ctr_core.evaluation import run_episodes
from ctr_core.runtime import PolicyLoadError, PolicyRuntime


def evaluate(policy: Path, episodes: int, seed: int, noise: str | None,
             resample_start: bool = False, max_episode_steps: int = 150) -> dict:
    robot = ctr_core.load_robot()
    runtime = PolicyRuntime.load(policy, robot_digest=robot.description.digest())
    env = gym.make(ctr_core.ENV_ID, max_episode_steps=max_episode_steps, noise=noise,
                   resample_start=resample_start, robot=robot, **runtime.env_kwargs())
    summary = run_episodes(env, runtime.act, episodes, seed)
    summary.update({"policy": str(policy), "seed": seed, "noise": noise,
                    "goal_tolerance_mm": runtime.goal_tolerance * 1e3})
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", type=Path, required=True, help="exported policy folder")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", choices=["none", "paper"], default="none")
    parser.add_argument("--resample-start", action="store_true",
                        help="start each episode from uniformly sampled joints")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    try:
        summary = evaluate(args.policy, args.episodes, args.seed,
                           None if args.noise == "none" else args.noise, args.resample_start)
    except PolicyLoadError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"mean_error_mm {summary['mean_error_mm']:.3f}  error_var_mm2 "
          f"{summary['error_var_mm2']:.3f}  success_rate {summary['success_rate']:.3f}  "
          f"episodes {summary['episodes']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
