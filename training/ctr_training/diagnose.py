"""Where a reaching policy fails: the Table II episodes of ``ctr-evaluate``, one by one.

    .venv/bin/ctr-diagnose --policy ego_decay \
        [--episodes 150] [--seed 0] [--noise paper] [--far-mm 15] [--low-z-mm 80] \
        [--model MODEL.zip --config RUN/config.yaml] [--restart-far] [--one-step N]
        [--json FILE]

For each episode (same goals and starts as ``ctr-evaluate --seed S``): the final and the
smallest error, the snaps, the goal and the final joints. The summary counts

* **far** episodes (final error > ``--far-mm``), and how many of them have a goal within
  ``--low-z-mm`` of the base (the tubes retracted against eqs. 3-4);
* **stalled** episodes (not far, not successful): the policy ends short of the goal, and
  whether it is at rest there or still moving: the tip's path over the last
  ``MOTION_WINDOW`` steps against its net displacement (an oscillation has a long path and a
  short displacement), and the largest joint change of the last step;
* for both, the mean cosine between consecutive actions over those steps (``-1``: the actor
  alternates between two opposite actions, a swing across the goal), and the bounds of
  eqs. 3-4 the final joints lie on (``Robot.extension_limits_at``; a stall at rest on one
  pushes into it);
* by the goal's distance from the robot's axis (``GOAL_RADIUS_EDGES_MM``; the last band is
  the rim of the workspace): episodes, success rate, far episodes and each band's share of
  the mean error;
* how the **successes** end: an episode ends at the first step within the tolerance, so its
  error is where that step lands. Their mean and median, their share of the mean error, and
  the mean landing by the error one step before (``ENTRY_EDGES_MM``). A landing spread
  uniformly over the tolerance ball would average 0.75 of the tolerance.

With ``--model`` (the SB3 ``model.zip`` the policy was exported from) it also probes the
critic at each stalled episode's last state: Q of the actor's action against the one-step
outcome of 300 perturbed actions (std 0.02-0.4), i.e. whether the critic knows that the
robot is not about to succeed and which actions would reach the goal.

With ``--restart-far`` it goes on from each far episode's last state (a copy of the env: the
same equilibrium, the same goal) for up to ``RESTART_STEPS`` more steps, once with the
model-based jacobian baseline (``ctr-evaluate --controller jacobian``) and once with the
policy: whether the goal can be reached from there at all, and whether the policy would
reach it with more time. It also records the policy's mean action and mean |action| per
joint over its last ``MOTION_WINDOW`` steps there (a large |action| with a mean near zero is a
back-and-forth swing).

With ``--one-step N`` it also takes N uniformly sampled joint states, puts a goal 0, 1, 2
and 5 mm from each tip and runs one step of the actor: how far it moves the tip and how
often it lands within the tolerance (at 0 mm: whether it can stand still at a goal).
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import ctr_core
from ctr_core.evaluation import run_episodes
from ctr_core.runtime import PolicyRuntime, add_goal_distance_limit_option


from ctr_training.evaluate import FAR_OFF_MM, add_policy_option

PERTURBATION_STDS = (0.02, 0.05, 0.1, 0.2, 0.4)
PERTURBATIONS_PER_STD = 60
MOTION_WINDOW = 10  # last steps of an episode over which "still moving" is judged
MOVING_PATH_MM = 1.0  # tip path over MOTION_WINDOW steps above which a stall is not at rest
RESTART_STEPS = 150  # more steps from a far episode's last state (one episode's worth)
ONE_STEP_OFFSETS_MM = (0.0, 1.0, 2.0, 5.0)  # goal distances of --one-step
# Band edges of a goal's distance from the robot's axis (mm). The Table I robot reaches at
# most about 123.5 mm sideways, and one goal in seven lies within 5.5 mm of that (118 mm on).
GOAL_RADIUS_EDGES_MM = (60.0, 90.0, 110.0, 118.0)
# Band edges of a success's error one step before it entered the tolerance (mm).
ENTRY_EDGES_MM = (2.0, 4.0, 8.0)


def critic_probe(model, env, observation: dict, action: np.ndarray,
                 rng: np.random.Generator) -> dict:
    """Q of the actor's action and of perturbed ones, against their one-step errors."""
    import torch as th

    def q_value(candidate: np.ndarray) -> float:
        batch = {key: th.as_tensor(np.asarray(value, dtype=np.float32)[None])
                 for key, value in observation.items()}
        with th.no_grad():
            return float(model.critic.q1_forward(
                batch, th.as_tensor(np.asarray(candidate, dtype=np.float32)[None])))

    candidates = [action] + [np.clip(action + rng.normal(0.0, std, 6), -1.0, 1.0)
                             for std in PERTURBATION_STDS for _ in range(PERTURBATIONS_PER_STD)]
    values, errors = [], []
    for candidate in candidates:
        trial = copy.deepcopy(env)
        _, _, _, _, info = trial.step(candidate)
        values.append(q_value(candidate))
        errors.append(info["error"] * 1e3)
    values, errors = np.array(values), np.array(errors)
    reaching = errors[1:] <= env.goal_tolerance * 1e3
    return {"q_actor": float(values[0]), "next_error_actor_mm": float(errors[0]),
            "perturbed_reaching": int(reaching.sum()), "perturbed": int(len(reaching)),
            "q_of_best_q_action": float(values.max()),
            "next_error_of_best_q_action_mm": float(errors[np.argmax(values)])}


class EpisodeRows:
    """``run_episodes`` step observer that keeps one row per episode (and probes the critic
    at a stalled episode's last state, while the env still holds it)."""

    def __init__(self, env, runtime: PolicyRuntime, far_mm: float, model=None,
                 rng: np.random.Generator | None = None, restart_robot=None) -> None:
        self.env, self.runtime, self.far_mm, self.model = env, runtime, far_mm, model
        self.rng = rng
        self.restart_robot = restart_robot  # with a robot: restart_probe at far episodes
        self.rows: list[dict] = []
        self._errors: list[float] = []
        self._tips: list[np.ndarray] = []
        self._joints: list[np.ndarray] = []
        self._actions: list[np.ndarray] = []
        self._snaps = 0

    def act(self, observation: dict) -> np.ndarray:
        """The policy's action, kept for the episode's row (pass this to ``run_episodes``)."""
        action = self.runtime.act(observation)
        self._actions = (self._actions + [action])[-MOTION_WINDOW:]
        return action

    def __call__(self, episode: int, observation: dict, info: dict, done: bool) -> None:
        self._errors.append(info["error"] * 1e3)
        self._snaps += bool(info["snapped"])
        # the last MOTION_WINDOW + 1 tips and the last two joint vectors are all that is used
        self._tips = (self._tips + [self.env.tip * 1e3])[-(MOTION_WINDOW + 1):]  # true tip
        self._joints = (self._joints + [self.env.joints])[-2:]  # the property is a copy
        if not done:
            return
        errors = self._errors
        row = {"episode": episode, "final_error_mm": errors[-1], "min_error_mm": min(errors),
               "snaps": self._snaps, "success": bool(info["is_success"]),
               # where the last step began, for a success not at its first step
               "entered_from_mm": errors[-2] if info["is_success"] and len(errors) > 1
               else None,
               "goal_mm": (self.env.goal * 1e3).round(1).tolist(),
               "final_joints": self.env.joints.round(4).tolist(),
               **end_motion(self._tips, self._joints),
               "end_action_cosine": action_cosine(self._actions),
               "end_limits": self.env.robot.extension_limits_at(self.env.joints)}
        if self.model is not None and not row["success"] and errors[-1] <= self.far_mm:
            row["critic"] = critic_probe(self.model, self.env, observation,
                                         self.runtime.act(observation), self.rng)
        if self.restart_robot is not None and errors[-1] > self.far_mm:
            row["restart"] = restart_probe(self.env, self.runtime, self.restart_robot,
                                           observation)
        self.rows.append(row)
        self._errors, self._tips, self._joints, self._actions = [], [], [], []
        self._snaps = 0


def restart_probe(env, runtime: PolicyRuntime, robot, observation: dict) -> dict:
    """From the env's current state (copied; the env is left as it is): the jacobian baseline's
    and the policy's final error (mm), steps and success within ``RESTART_STEPS`` more steps
    (ending at success, as an episode does), and the policy's mean action and mean |action|
    per joint over its last ``MOTION_WINDOW`` steps."""
    from ctr_training.evaluate import jacobian_policy

    result: dict = {}
    for name in ("jacobian", "policy"):
        trial = copy.deepcopy(env)
        act = jacobian_policy(trial, robot) if name == "jacobian" else runtime.act
        current, actions = observation, []
        for step in range(1, RESTART_STEPS + 1):
            actions.append(act(current))
            current, _, terminated, _, info = trial.step(actions[-1])
            if terminated:
                break
        result.update({f"{name}_error_mm": float(info["error"] * 1e3), f"{name}_steps": step,
                       f"{name}_success": bool(info["is_success"])})
    window = np.asarray(actions[-MOTION_WINDOW:])
    result["policy_mean_action"] = window.mean(axis=0).round(3).tolist()
    result["policy_mean_abs_action"] = np.abs(window).mean(axis=0).round(3).tolist()
    return result


def end_motion(tips: list[np.ndarray], joints: list[np.ndarray]) -> dict:
    """How much the robot still moves at the end of an episode: the tip's path and net
    displacement over its last steps (mm) and the last step's largest extension (mm) and
    rotation (deg) change. One step gives zeros (nothing to compare with)."""
    tips_mm = np.asarray(tips)
    path = float(np.linalg.norm(np.diff(tips_mm, axis=0), axis=1).sum())
    last = joints[-1] - joints[0]
    rotation = (last[3:] + np.pi) % (2.0 * np.pi) - np.pi  # a wrap is not a turn
    return {"end_path_mm": path,
            "end_displacement_mm": float(np.linalg.norm(tips_mm[-1] - tips_mm[0])),
            "end_steps": len(tips_mm) - 1,
            "last_step_max_extension_mm": float(np.abs(last[:3]).max() * 1e3),
            "last_step_max_rotation_deg": float(np.degrees(np.abs(rotation).max()))}


def action_cosine(actions: list[np.ndarray]) -> float | None:
    """The mean cosine between consecutive actions (-1: a swing back and forth between two
    opposite actions; +1: a steady push), or None with fewer than two non-zero actions."""
    norms = [float(np.linalg.norm(action)) for action in actions]
    cosines = [np.dot(a, b) / (norm_a * norm_b)
               for a, b, norm_a, norm_b in zip(actions, actions[1:], norms, norms[1:])
               if norm_a > 0.0 and norm_b > 0.0]
    return float(np.mean(cosines)) if cosines else None


def one_step_precision(runtime: PolicyRuntime, robot, env, offsets_mm: list[float],
                       states: int, seed: int) -> dict:
    """One step of the actor from goals ``offsets_mm`` away from the tip (random direction)
    of ``states`` uniformly sampled joints: how far it moves the tip, how far from the goal it
    ends, and how often within the tolerance. 0 mm asks whether the actor can stand still.

    :return: per offset (mm, as text): the median and 90th percentile of the tip move and of
        the error after the step (mm), and the share that ends within the goal tolerance
    """
    rng = np.random.default_rng(seed)
    rows: dict[float, list[tuple[float, float, bool]]] = {offset: [] for offset in offsets_mm}
    for _ in range(states):
        joints = robot.sample_joints(rng)
        tip = robot.forward(joints).position
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        for offset in offsets_mm:
            observation, _ = env.reset(options={"joints": joints,
                                                "goal": tip + direction * offset * 1e-3})
            start = env.unwrapped.tip
            _, _, _, _, info = env.step(runtime.act(observation))
            moved = float(np.linalg.norm(env.unwrapped.tip - start) * 1e3)
            rows[offset].append((moved, info["error"] * 1e3, bool(info["is_success"])))
    result = {}
    for offset, values in rows.items():
        moved, after, success = (np.array(column) for column in zip(*values))
        result[f"{offset:g}"] = {
            "tip_move_median_mm": float(np.median(moved)),
            "tip_move_p90_mm": float(np.percentile(moved, 90)),
            "error_after_median_mm": float(np.median(after)),
            "error_after_p90_mm": float(np.percentile(after, 90)),
            "within_tolerance": float(np.mean(success))}
    return {"states": states, "seed": seed, "by_offset_mm": result}


def median_of(rows: list[dict], key: str) -> float | None:
    """The median of one field over some rows (episodes or critic probes), leaving out rows
    where it is None; None for no values."""
    values = [row[key] for row in rows if row[key] is not None]
    return float(np.median(values)) if values else None


def bands(values: np.ndarray, edges: tuple[float, ...],
          low: float) -> tuple[list[str], list[np.ndarray]]:
    """Labels and member masks of ``values`` split at increasing ``edges`` (an edge opens the
    next band): ``low-e1``, ..., ``>= e_last``."""
    index = np.digitize(values, edges)  # 0 .. len(edges)
    bounds = (low, *edges)
    labels = [f"{lower:g}-{upper:g}" for lower, upper in zip(bounds[:-1], bounds[1:])]
    labels.append(f">= {edges[-1]:g}")
    return labels, [index == band for band in range(len(labels))]


def by_goal_radius(rows: list[dict], far_mm: float,
                   edges_mm: tuple[float, ...] = GOAL_RADIUS_EDGES_MM) -> dict:
    """The episodes split by their goal's distance from the robot's axis (sqrt(x^2 + y^2)).

    :param rows: episode rows (``goal_mm``, ``final_error_mm``, ``success``)
    :param far_mm: final error above which an episode is far
    :param edges_mm: increasing band edges (mm)
    :return: ``bands_mm`` (labels), and per band ``episodes``, ``success_rate`` (None for an
        empty band), ``far`` and ``mean_error_share_mm`` (its errors' sum over all episodes)
    """
    if not rows:
        raise ValueError("no episodes to split")
    radii = np.array([np.hypot(row["goal_mm"][0], row["goal_mm"][1]) for row in rows])
    errors = np.array([row["final_error_mm"] for row in rows])
    successes = np.array([row["success"] for row in rows], dtype=bool)
    labels, members = bands(radii, edges_mm, low=0.0)
    return {
        "bands_mm": labels,
        "episodes": [int(member.sum()) for member in members],
        "success_rate": [float(successes[member].mean()) if member.any() else None
                         for member in members],
        "far": [int((errors[member] > far_mm).sum()) for member in members],
        "mean_error_share_mm": [float(errors[member].sum() / len(rows)) for member in members],
    }


def success_landings(rows: list[dict], tolerance_mm: float,
                     edges_mm: tuple[float, ...] = ENTRY_EDGES_MM) -> dict:
    """Where the successful episodes end: the landing of the step that entered the tolerance.

    :param rows: episode rows (``final_error_mm``, ``success``, ``entered_from_mm``)
    :param tolerance_mm: the goal tolerance, the lower bound of the first entry band
    :param edges_mm: increasing band edges of the error one step before (mm)
    :return: ``successes``, their ``mean_final_error_mm`` and ``median_final_error_mm`` (None
        without successes), ``mean_error_share_mm`` (their errors' sum over all episodes),
        ``uniform_mean_mm`` (0.75 of the tolerance), and by the error one step before
        (successes at their first step left out): ``entered_from_bands_mm``, ``entered``
        and ``mean_final_error_mm_by_band`` (None for an empty band)
    """
    if not rows:
        raise ValueError("no episodes to split")
    landings = np.array([row["final_error_mm"] for row in rows if row["success"]])
    entered = [row for row in rows if row["success"] and row["entered_from_mm"] is not None]
    starts = np.array([row["entered_from_mm"] for row in entered])
    ends = np.array([row["final_error_mm"] for row in entered])
    labels, members = bands(starts, edges_mm, low=tolerance_mm)
    return {
        "successes": int(landings.size),
        "mean_final_error_mm": float(landings.mean()) if landings.size else None,
        "median_final_error_mm": float(np.median(landings)) if landings.size else None,
        "mean_error_share_mm": float(landings.sum() / len(rows)),
        "uniform_mean_mm": 0.75 * tolerance_mm,
        "entered_from_bands_mm": labels,
        "entered": [int(member.sum()) for member in members],
        "mean_final_error_mm_by_band": [float(ends[member].mean()) if member.any() else None
                                        for member in members],
    }


def probe_summaries(stalled: list[dict], far: list[dict], model) -> dict:
    """The critic probes of the stalled episodes and the restarts of the far ones, where the
    rows have them."""
    summaries = {}
    probed = [row["critic"] for row in stalled if "critic" in row]
    if probed:
        summaries["critic"] = {
            "stalled_probed": len(probed),
            "median_q_actor": median_of(probed, "q_actor"),
            "q_floor": -1.0 / (1.0 - float(model.gamma)),
            "with_any_reaching_perturbation": sum(p["perturbed_reaching"] > 0 for p in probed),
            "median_reaching_perturbations": median_of(probed, "perturbed_reaching"),
        }
    restarted = [row["restart"] for row in far if "restart" in row]
    if restarted:
        summaries["restart"] = {
            "far_restarted": len(restarted), "steps": RESTART_STEPS,
            "jacobian_reached": sum(r["jacobian_success"] for r in restarted),
            "jacobian_median_steps": median_of(restarted, "jacobian_steps"),
            "policy_reached": sum(r["policy_success"] for r in restarted),
            "policy_median_final_error_mm": median_of(restarted, "policy_error_mm"),
            "policy_median_mean_abs_action": np.median(
                [r["policy_mean_abs_action"] for r in restarted], axis=0).round(3).tolist(),
            "policy_median_abs_mean_action": np.median(
                np.abs([r["policy_mean_action"] for r in restarted]), axis=0).round(3).tolist(),
        }
    return summaries


def diagnose(policy: Path, episodes: int, seed: int, far_mm: float, low_z_mm: float,
             model=None, noise: str | None = None,
             goal_distance_limit: float | None = None, restart_far: bool = False,
             one_step_states: int = 0,
             one_step_offsets_mm: tuple[float, ...] = ONE_STEP_OFFSETS_MM) -> dict:
    robot = ctr_core.load_robot()
    runtime = PolicyRuntime.load(policy, robot_digest=robot.description.digest(),
                                 goal_distance_limit=goal_distance_limit)
    env = gym.make(ctr_core.ENV_ID, max_episode_steps=150, robot=robot, noise=noise,
                   resample_start=True,
                   **runtime.env_kwargs())
    recorder = EpisodeRows(env.unwrapped, runtime, far_mm, model, np.random.default_rng(seed),
                           restart_robot=robot if restart_far else None)
    run_episodes(env, recorder.act, episodes, seed, on_step=recorder)
    rows = recorder.rows
    far = [row for row in rows if row["final_error_mm"] > far_mm]
    stalled = [row for row in rows if not row["success"] and row["final_error_mm"] <= far_mm]
    at_rest = [row for row in stalled if row["end_path_mm"] <= MOVING_PATH_MM]
    summary = {
        "policy": str(policy), "episodes": episodes, "seed": seed, "noise": noise,
        "goal_distance_limit_m": runtime.goal_distance_limit,
        "success_rate": float(np.mean([row["success"] for row in rows])),
        "far": len(far), "far_mm": far_mm,
        "far_with_low_goal": sum(row["goal_mm"][2] < low_z_mm for row in far),
        "low_z_mm": low_z_mm,
        "goals_low": sum(row["goal_mm"][2] < low_z_mm for row in rows),
        "far_with_snaps": sum(row["snaps"] > 0 for row in far),
        "stalled": len(stalled),
        "stalled_median_final_error_mm": median_of(stalled, "final_error_mm"),
        "motion_window_steps": MOTION_WINDOW,
        "stalled_moving": sum(row["end_path_mm"] > MOVING_PATH_MM for row in stalled),
        "moving_path_mm": MOVING_PATH_MM,
        "stalled_median_end_path_mm": median_of(stalled, "end_path_mm"),
        "stalled_median_end_displacement_mm": median_of(stalled, "end_displacement_mm"),
        "far_median_end_path_mm": median_of(far, "end_path_mm"),
        "stalled_at_rest": len(at_rest),
        "stalled_at_rest_at_a_limit": sum(bool(row["end_limits"]) for row in at_rest),
        "far_at_a_limit": sum(bool(row["end_limits"]) for row in far),
        "succeeded_at_a_limit": sum(bool(row["end_limits"]) for row in rows if row["success"]),
        "stalled_median_end_action_cosine": median_of(stalled, "end_action_cosine"),
        "far_median_end_action_cosine": median_of(far, "end_action_cosine"),
        "by_goal_radius": by_goal_radius(rows, far_mm),
        "success_landings": success_landings(rows, runtime.goal_tolerance * 1e3),
    }
    summary.update(probe_summaries(stalled, far, model))
    if one_step_states:
        summary["one_step"] = one_step_precision(runtime, robot, env, list(one_step_offsets_mm),
                                                 one_step_states, seed)
    return {"summary": summary, "episodes": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_policy_option(parser)
    parser.add_argument("--episodes", type=int, default=150)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", choices=["none", "paper"], default="none",
                        help="the noise-induced env, as ctr-evaluate --noise")
    parser.add_argument("--far-mm", type=float, default=FAR_OFF_MM)
    parser.add_argument("--low-z-mm", type=float, default=80.0)
    parser.add_argument("--model", type=Path, help="the SB3 model.zip, to probe the critic")
    parser.add_argument("--config", type=Path, help="its run's config.yaml (with --model)")
    add_goal_distance_limit_option(parser)
    parser.add_argument("--restart-far", action="store_true",
                        help="go on from each far episode's last state with the jacobian "
                             "baseline and with the policy")
    parser.add_argument("--one-step", type=int, default=0, metavar="N",
                        help="also one step of the actor from goals 0, 1, 2 and 5 mm off the "
                             "tip of N sampled joint states")
    parser.add_argument("--json", type=Path, help="write summary and episodes here")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if args.one_step < 0:
        parser.error("--one-step must be >= 0")
    model = None
    if args.model is not None:
        from ctr_training.config import load_config
        from ctr_training.export import find_config, load_model

        model = load_model(args.model, load_config(args.config or find_config(args.model)))
    result = diagnose(args.policy, args.episodes, args.seed, args.far_mm, args.low_z_mm, model,
                      None if args.noise == "none" else args.noise, args.goal_distance_limit,
                      args.restart_far, args.one_step)
    print(json.dumps(result["summary"], indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
