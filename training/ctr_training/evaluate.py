"""Evaluate an exported policy on CTRReach-v0 (Table II row): final error and success rate.

    .venv/bin/ctr-evaluate --policy ego_decay \
        --episodes 1000 --seed 0 [--noise paper] [--json FILE]

Table II's protocol, as the paper: each episode starts from uniformly sampled valid joints
(``--continuing-starts``: where the previous one ended, labelled so), with a goal from
uniformly sampled valid joints, and runs the deterministic actor for up to 150 steps or until
the measured tip is within the policy's goal tolerance (1 mm). Goals and starts come from one
random stream of ``--seed`` and the sensor noise from another, so every policy and noise
setting gets the same goals. Error and ``success_rate`` are on the true tip;
``measured_success_rate`` is on the measured one (the same without noise). The JSON's
``provenance`` gives the commit of the code (and whether it had uncommitted changes), the
evaluation seed, and for a policy its actor's SHA-256 and its training config's hash, seed and
commit. ``--record`` appends the figures and provenance as a row to
``training/results/runs.csv`` (``ctr_training.runs``), labelled ``--experiment``, ``--trial`` and
``--stage``.

``--controller jacobian`` runs the model-based baseline (``ctr_core.baseline``, damped least
squares on the model's Jacobian, as the policy node's ``controller:=jacobian``) on the same
episodes instead, with the step bounds of the policy given (or the paper's, 10 substeps) and
a 1 mm tolerance.

``--action-scale F`` multiplies every action of the actor (as ``ctr-follow-path``'s): a
diagnostic of whether a lower gain would settle more episodes, not a deployment setting.

``--goal-tolerance M`` judges success at M metres instead of the policy's own tolerance (the
env also shows M in the observation, as in training): Table II's 1 mm for a policy trained to
a tighter one.

The figures also split the failed episodes by final error (``failures``): near misses, stalls
and far-off episodes (``ctr-diagnose``'s 15 mm), with each band's share of the mean error.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import ctr_core
from ctr_core.evaluation import run_episodes, true_success
from ctr_core.parameters import real_option
from ctr_core.provenance import code_state
from ctr_core.runtime import (PolicyLoadError, PolicyRuntime,
                              add_goal_distance_limit_option)
from ctr_core.settings import POLICY_RUNTIME
from ctr_training.runs import RUNS_FILE, RunsFileError, append_row, check_file, evaluation_row

# An episode that ends this far off (mm) is far off, here and in ctr_training.diagnose.
FAR_OFF_MM = 15.0
# Final errors (mm) that split the failed episodes into bands.
FAILURE_BAND_EDGES_MM = (2.0, 5.0, FAR_OFF_MM)


def failure_bands(errors_mm: np.ndarray, successes: np.ndarray) -> dict:
    """How the failed episodes' final errors split into bands, and how much of the mean error
    each band makes (the sum of its errors over all episodes).

    :param errors_mm: final true error of every episode (mm)
    :param successes: whether each episode succeeded
    :return: ``bands_mm`` (labels), ``counts`` and ``mean_error_share_mm`` per band, and
        ``succeeded_mean_error_share_mm``
    """
    errors_mm = np.asarray(errors_mm, dtype=float)
    successes = np.asarray(successes, dtype=bool)
    if errors_mm.shape != successes.shape or errors_mm.ndim != 1 or errors_mm.size == 0:
        raise ValueError("need one final error and one success flag per episode")
    edges = (0.0, *FAILURE_BAND_EDGES_MM, np.inf)
    labels = [f"< {edges[1]:g}"] + [f"{low:g}-{high:g}" for low, high in
                                    zip(edges[1:-2], edges[2:-1])] + [f">= {edges[-2]:g}"]
    failed = errors_mm[~successes]
    band = np.digitize(failed, edges[1:-1])  # 0 .. len(labels) - 1
    return {
        "bands_mm": labels,
        "counts": [int(np.sum(band == index)) for index in range(len(labels))],
        "mean_error_share_mm": [float(failed[band == index].sum() / errors_mm.size)
                                for index in range(len(labels))],
        "succeeded_mean_error_share_mm": float(errors_mm[successes].sum() / errors_mm.size),
    }


def add_policy_option(parser: argparse.ArgumentParser, required: bool = True,
                      note: str = "") -> None:
    """Add ``--policy``: a shipped policy's name or an exported policy folder, as the policy
    node takes it."""
    parser.add_argument("--policy", required=required,
                        help="a shipped policy's name (ego_decay, ego_decay_robust) or an "
                             f"exported policy folder{note}")


def add_action_scale_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--action-scale F`` (default 1): every action of the actor times F, a diagnostic of
    its gain (here and in ``ctr-follow-path``); F outside (0, 1], or nan, is a usage error."""

    def factor(text: str) -> float:
        value = float(text)
        if not 0.0 < value <= 1.0:  # also rejects nan
            raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text}")
        return value

    parser.add_argument("--action-scale", type=factor, default=1.0, metavar="F",
                        help="multiply every action of the actor by F, 0 < F <= 1 "
                             "(a diagnostic of its gain)")


def evaluate(policy: Path | None, episodes: int, seed: int, noise: str | None,
             resample_start: bool = True, max_episode_steps: int = 150,
             controller: str = "policy", goal_distance_limit: float | None = None,
             action_scale: float = 1.0, goal_tolerance: float | None = None) -> dict:
    """Table II figures of ``policy`` (or of the jacobian baseline) on ``episodes`` episodes.

    :param policy: exported policy folder; with ``controller="jacobian"`` optional (its step
        bounds and tolerance are used if given)
    :param controller: ``policy`` or ``jacobian``
    :param goal_distance_limit: the policy's goal distance limit (m; 0: none; None: its own)
    :param action_scale: factor on every action of the policy (a diagnostic; 1: none)
    :param goal_tolerance: success tolerance (m); None: the policy's own (the baseline: 1 mm)
    """
    if goal_tolerance is not None:  # checked before anything is loaded
        goal_tolerance = POLICY_RUNTIME["goal_tolerance"].check(goal_tolerance)
    robot = ctr_core.load_robot()
    if policy is not None:
        runtime = PolicyRuntime.load(policy, robot_digest=robot.description.digest(),
                                     goal_distance_limit=goal_distance_limit)
        env_kwargs = runtime.env_kwargs()
    elif controller == "policy":
        raise ValueError("the policy controller needs a policy folder")
    else:
        env_kwargs = {"curriculum": "constant",
                      "final_tolerance": POLICY_RUNTIME["goal_tolerance"].default}
    if goal_tolerance is not None:
        env_kwargs["final_tolerance"] = goal_tolerance
    env = gym.make(ctr_core.ENV_ID, max_episode_steps=max_episode_steps, noise=noise,
                   resample_start=resample_start, robot=robot, **env_kwargs)
    if controller == "jacobian":
        act = jacobian_policy(env.unwrapped, robot)
    else:
        def act(observation):
            return action_scale * runtime.act(observation)
    ends = []  # (final true error (mm), success) of each episode, in order

    def record_end(episode: int, observation, info: dict, done: bool) -> None:
        if done:
            ends.append((info["error"] * 1e3, true_success(info)))

    summary = run_episodes(env, act, episodes, seed, on_step=record_end)
    errors_mm, successes = (np.array(column) for column in zip(*ends))
    summary["failures"] = failure_bands(errors_mm, successes)
    summary["provenance"] = {**code_state(), "eval_seed": seed,
                             **({} if policy is None else runtime.provenance())}
    summary.update({"controller": controller,
                    "policy": None if policy is None else str(policy), "seed": seed,
                    "noise": noise, "action_scale": action_scale,
                    "goal_tolerance_mm": env_kwargs["final_tolerance"] * 1e3,
                    "goal_distance_limit_m": None if controller == "jacobian"
                    else runtime.goal_distance_limit})
    return summary


def jacobian_policy(env, robot):
    """The baseline as an ``act(observation)``: it reads the measured joints and tip from the
    observation (eq. 5 is egocentric or proprioceptive; the env's representation decodes
    it) and the goal from ``desired_goal``, and returns the normalised action."""
    from ctr_core.baseline import JacobianController
    from ctr_core.joints import joints_from_features

    controller = JacobianController(robot, env.limits)
    bound = env.limits.delta_bound
    last_goal = None

    def act(observation):
        nonlocal last_goal
        goal = np.asarray(observation["desired_goal"], dtype=float)
        if last_goal is None or not np.array_equal(goal, last_goal):
            controller.reset()  # a new episode: the robot may be on another branch
            last_goal = goal
        # joint_delta clips the joints: it wraps the decoded rotations to [-pi, pi) and undoes
        # the float32 rounding of eqs. 3-4.
        joints = joints_from_features(observation["observation"][:9], env.representation)
        delta = controller.joint_delta(joints, observation["achieved_goal"], goal)
        return delta / bound

    return act


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_policy_option(parser, required=False, note=" (required for the policy controller)")
    parser.add_argument("--controller", choices=["policy", "jacobian"], default="policy")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", choices=["none", "paper"], default="none")
    parser.add_argument("--continuing-starts", action="store_true",
                        help="start each episode where the previous one ended (not Table "
                             "II's protocol: its episodes start from sampled joints)")
    add_goal_distance_limit_option(parser)
    add_action_scale_option(parser)
    parser.add_argument("--goal-tolerance", type=real_option("M", 0.0, strict=True),
                        metavar="M",
                        help="judge success at M metres (default: the policy's tolerance)")
    parser.add_argument("--json", type=Path, help="write the figures here too")
    parser.add_argument("--record", type=Path, nargs="?", const=RUNS_FILE, metavar="CSV",
                        help="append the figures as a row with provenance to CSV (default: "
                             "training/results/runs.csv)")
    parser.add_argument("--experiment", default="manual", help="the row's experiment")
    parser.add_argument("--trial", help="the row's trial (default: the policy)")
    parser.add_argument("--stage", default="evaluate", help="the row's stage")
    args = parser.parse_args(argv)
    if args.record and (args.action_scale != 1.0 or args.goal_distance_limit is not None
                        or args.goal_tolerance is not None):
        parser.error("--record: a row has no column for --action-scale, "
                     "--goal-distance-limit or --goal-tolerance")
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if args.controller == "policy" and args.policy is None:
        parser.error("--policy is required with --controller policy")
    if args.action_scale != 1.0 and args.controller != "policy":
        parser.error("--action-scale scales the policy's actions, not the baseline's")
    if args.record:
        try:  # before the episodes run
            check_file(args.record)
        except RunsFileError as error:
            print(f"error: {error}", file=sys.stderr)
            return 2
    started = time.monotonic()
    try:
        summary = evaluate(args.policy, args.episodes, args.seed,
                           None if args.noise == "none" else args.noise,
                           resample_start=not args.continuing_starts,
                           controller=args.controller,
                           goal_distance_limit=args.goal_distance_limit,
                           action_scale=args.action_scale,
                           goal_tolerance=args.goal_tolerance)
    except PolicyLoadError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"mean_error_mm {summary['mean_error_mm']:.3f}  error_var_mm2 "
          f"{summary['error_var_mm2']:.3f}  success_rate {summary['success_rate']:.3f}  "
          f"measured_success_rate {summary['measured_success_rate']:.3f}  "
          f"episodes {summary['episodes']}  ({summary['protocol']})")
    failures = summary["failures"]
    print("failed, by final error (mm): " + ", ".join(
        f"{label}: {count}" for label, count in zip(failures["bands_mm"], failures["counts"])))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.record:
        trial = args.trial or (args.policy if args.controller == "policy" else "jacobian")
        append_row(evaluation_row(summary, args.experiment, trial, args.stage,
                                  time.monotonic() - started), args.record)
        print(f"row appended to {args.record}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
