"""Path following with an exported policy (Figs. 7-8): the goal moves along a line or circle
every 20 steps with no success feedback; prints the mean tracking error and plots desired vs
achieved.

    .venv/bin/ctr-follow-path --policy ego_decay --path circle \
        [--center 0.10,0,0.25 --radius 0.02 | --start X,Y,Z --end X,Y,Z] [--noise paper] \
        [--json FILE] [--plot FILE.png] [--action-scale 0.5]

``--action-scale`` multiplies every action of the actor: a diagnostic of how much its gain
near the goal, rather than its reach, sets the tracking error (1: the actor as trained).

Coordinates in metres in the robot base frame; the defaults are reachable by the default robot.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import gymnasium as gym

import ctr_core
from ctr_core import trajectories
from ctr_core.evaluation import follow_path
from ctr_core.runtime import (PolicyLoadError, PolicyRuntime,
                              add_goal_distance_limit_option)
from ctr_training.evaluate import add_action_scale_option, add_policy_option


def point(text: str) -> tuple[float, float, float]:
    values = [float(value) for value in text.split(",")]
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z, got {text!r}")
    return tuple(values)


def plot(result: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    desired = result["desired"] * 1e3
    achieved = result["achieved"] * 1e3
    figure = plt.figure(figsize=(10, 4.5))
    axes = figure.add_subplot(1, 2, 1, projection="3d")
    axes.plot(*desired.T, "k--", label="desired")
    axes.plot(*achieved.T, "g-", label="achieved")
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    axes.set_zlabel("z (mm)")
    axes.legend()
    axes = figure.add_subplot(1, 2, 2)
    axes.plot(desired[:, 0], desired[:, 1], "k--", label="desired")
    axes.plot(achieved[:, 0], achieved[:, 1], "g.-", label="achieved")
    axes.set_aspect("equal")
    axes.set_xlabel("x (mm)")
    axes.set_ylabel("y (mm)")
    axes.set_title("top view")
    figure.suptitle(f"{title}: mean tracking error {result['mean_tracking_error_mm']:.2f} mm")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    plt.close(figure)


def track(policy: str | Path, path: str, noise: str = "none", seed: int = 0,
          steps_per_goal: int = 20, approach_steps: int = 150,
          goal_distance_limit: float | None = None, action_scale: float = 1.0,
          **geometry) -> tuple[dict, PolicyRuntime]:
    """Follow ``path`` (``line`` or ``circle``, ``geometry`` as
    :func:`ctr_core.trajectories.make_path` takes it) with ``policy``; returns
    :func:`ctr_core.evaluation.follow_path`'s result and the loaded runtime.

    :raises ValueError: a bad path
    :raises PolicyLoadError: a policy that does not load
    """
    points = trajectories.make_path(path, **geometry)
    robot = ctr_core.load_robot()
    runtime = PolicyRuntime.load(policy, robot_digest=robot.description.digest(),
                                 goal_distance_limit=goal_distance_limit)
    env = gym.make(ctr_core.ENV_ID, noise=None if noise == "none" else noise, robot=robot,
                   **runtime.env_kwargs())

    def act(observation):
        return action_scale * runtime.act(observation)

    return follow_path(env, act, points, steps_per_goal, seed=seed,
                       approach_steps=approach_steps), runtime


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_policy_option(parser)
    parser.add_argument("--path", choices=["line", "circle"], default="circle")
    parser.add_argument("--center", type=point, default=trajectories.DEFAULT_CIRCLE_CENTER)
    parser.add_argument("--radius", type=float, default=trajectories.DEFAULT_CIRCLE_RADIUS)
    parser.add_argument("--normal", type=point, default=trajectories.DEFAULT_CIRCLE_NORMAL)
    parser.add_argument("--start", type=point, default=trajectories.DEFAULT_LINE_START)
    parser.add_argument("--end", type=point, default=trajectories.DEFAULT_LINE_END)
    parser.add_argument("--n-points", type=int, default=trajectories.DEFAULT_POINTS)
    parser.add_argument("--steps-per-goal", type=int, default=20)
    parser.add_argument("--approach-steps", type=int, default=150,
                        help="steps on the first point before tracking starts (20: the first "
                             "goal held as long as the others, as the lockstep ROS stack does)")
    parser.add_argument("--noise", choices=["none", "paper"], default="none")
    parser.add_argument("--seed", type=int, default=0)
    add_goal_distance_limit_option(parser)
    add_action_scale_option(parser)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--plot", type=Path, help="PNG (default: outputs/follow_<path>.png)")
    args = parser.parse_args(argv)
    if args.approach_steps < 1 or args.steps_per_goal < 1:
        parser.error("--approach-steps and --steps-per-goal must be >= 1")
    try:
        result, runtime = track(args.policy, args.path, args.noise, args.seed,
                                args.steps_per_goal, args.approach_steps,
                                args.goal_distance_limit, args.action_scale,
                                center=args.center, radius=args.radius, normal=args.normal,
                                start=args.start, end=args.end, n_points=args.n_points)
    except (ValueError, PolicyLoadError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    points = result["desired"]
    # Files first: a reader that closes the pipe early (`| head`) must not cost the results.
    plot_path = args.plot or Path("outputs") / f"follow_{args.path}.png"
    plot(result, plot_path, f"{args.path} ({args.noise} noise)")
    if args.json:
        record = {key: value for key, value in result.items()
                  if key not in ("desired", "achieved")}
        record.update({"policy": str(args.policy), "path": args.path, "noise": args.noise,
                       "seed": args.seed, "action_scale": args.action_scale,
                       "goal_distance_limit_m": runtime.goal_distance_limit})
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    print(f"mean_tracking_error_mm {result['mean_tracking_error_mm']:.3f} "
          f"(max {result['max_tracking_error_mm']:.3f}, {len(points)} points, "
          f"{args.path}, noise {args.noise})")
    print(f"plot: {plot_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
