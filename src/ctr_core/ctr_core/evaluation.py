"""Roll-outs of a deterministic policy on CTRReach-v0: reaching episodes (Table II) and path
following with the goal advanced on a clock (Figs. 7-8). No torch or SB3 needed."""

from __future__ import annotations

import csv
import multiprocessing
import os
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from ctr_core.observation import InputScaling

Policy = Callable[[dict[str, np.ndarray]], np.ndarray]
# on_step(episode, observation, info, done): called after every step, before the next reset.
StepObserver = Callable[[int, dict[str, np.ndarray], dict[str, Any], bool], None]


# The start protocols of the reaching evaluation, named in every summary.
RANDOM_STARTS = "random starts"  # Table II as the paper: each episode from sampled joints
CONTINUING_STARTS = "continuing starts"  # each episode where the previous one ended


# Fields of a summary that are not figures.
TEXT_FIELDS = ("protocol",)


def read_eval_log(path: Path) -> dict[int, dict[str, float]]:
    """The rows of a training run's eval log (``eval.csv``: a summary of
    :func:`run_episodes` per training step), as step -> its figures, in step order; the text
    fields and empty cells are left out.

    A run resumed from a checkpoint evaluates again the steps after it; the later row wins,
    being the one the run went on from.

    :raises ValueError: missing or empty file, or not an eval log
    """
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as error:
        raise ValueError(f"{path}: {error}") from None
    if not rows:
        raise ValueError(f"{path}: no evaluation rows")
    try:
        curve = {int(row["step"]): {key: float(value) for key, value in row.items()
                                    if key not in ("step", *TEXT_FIELDS) and value}
                 for row in rows}
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{path}: not an eval log: {error!r}") from None
    return dict(sorted(curve.items()))


def true_success(info: dict[str, Any]) -> bool:
    """Whether the true tip is within the tolerance (under noise an episode ends on the
    measured tip, which the robot sees)."""
    return bool(info["error"] <= info["goal_tolerance"])


def run_episodes(env: gym.Env, act: Policy, episodes: int, seed: int,
                 on_step: StepObserver | None = None,
                 tolerance_in_force: float | None = None) -> dict[str, float]:
    """Roll out ``act(observation) -> action`` for whole episodes (until success on the
    measured tip, or the time limit) and summarise the final true errors (m), the success
    rate on the true tip (``success_rate``) and on the measured one (``measured_success_rate``:
    the same without noise), and the start protocol (the env's ``resample_start``).

    :param env: a ``CTRReach-v0`` env with its TimeLimit wrapper
    :param act: deterministic policy on the observation dict
    :param episodes: number of episodes
    :param seed: seed of the first reset: goals and starts from one stream, noise from another
        (the env's), so every policy and noise setting gets the same goals
    :param on_step: called after every step with the episode index, the new observation, the
        step's info and whether the episode ended; the env still holds that state
    :param tolerance_in_force: a training curriculum's tolerance delta(t) (m): the summary
        also gives ``success_rate_at_tolerance``, the share of final true errors within it
    """
    errors, successes, measured_successes, steps = [], [], [], []
    observation, info = env.reset(seed=seed)
    for episode in range(episodes):
        if episode > 0:
            observation, info = env.reset()
        for step in range(1, 100_000):
            observation, _, terminated, truncated, info = env.step(act(observation))
            done = terminated or truncated
            if on_step is not None:
                on_step(episode, observation, info, done)
            if done:
                break
        errors.append(info["error"])
        successes.append(true_success(info))
        measured_successes.append(info["measured_error"] <= info["goal_tolerance"])
        steps.append(step)
    errors_mm = np.array(errors) * 1e3
    at_tolerance = {} if tolerance_in_force is None else {
        "tolerance_in_force_mm": float(tolerance_in_force * 1e3),
        "success_rate_at_tolerance": float(np.mean(np.array(errors) <= tolerance_in_force))}
    return {
        "protocol": RANDOM_STARTS if env.unwrapped.resample_start else CONTINUING_STARTS,
        "episodes": int(episodes),
        "mean_error_mm": float(errors_mm.mean()),
        "error_var_mm2": float(errors_mm.var()),
        "median_error_mm": float(np.median(errors_mm)),
        "success_rate": float(np.mean(successes)),
        "measured_success_rate": float(np.mean(measured_successes)),
        "mean_episode_steps": float(np.mean(steps)),
        **at_tolerance,
    }


def follow_path(env: gym.Env, act: Policy, points: np.ndarray, steps_per_goal: int = 20,
                approach_steps: int = 150, seed: int | None = None,
                start_joints: np.ndarray | None = None) -> dict:
    """Track ``points`` by moving the goal every ``steps_per_goal`` steps, with no success
    feedback (the paper's open-loop goal stream).

    The robot first gets ``approach_steps`` to reach the first point; tracking errors are the
    true tip errors at the end of each later goal's steps.

    :param env: a ``CTRReach-v0`` env (its time limit and termination are ignored)
    :param act: deterministic policy on the observation dict
    :param points: (N, 3) goals (m)
    :return: ``mean_tracking_error_mm``, ``max_tracking_error_mm``,
        ``median_tracking_error_mm``, ``mean_step_error_mm`` (every step), and the
        desired/achieved arrays (m)
    """
    base = env.unwrapped
    points = np.asarray(points, dtype=float)
    options = {"goal": points[0]}
    if start_joints is not None:
        options["joints"] = start_joints
    observation, _ = base.reset(seed=seed, options=options)
    achieved = []
    step_errors = []
    segment_errors = []
    for index, point in enumerate(points):
        base.set_goal(point)
        observation["desired_goal"] = np.asarray(point, dtype=np.float32)
        for _ in range(approach_steps if index == 0 else steps_per_goal):
            observation, _, _, _, info = base.step(act(observation))
            step_errors.append(info["error"])
        achieved.append(base.tip)
        if index > 0:
            segment_errors.append(info["error"])
    segment_mm = np.array(segment_errors) * 1e3
    return {
        "points": int(len(points)),
        "steps_per_goal": int(steps_per_goal),
        "mean_tracking_error_mm": float(segment_mm.mean()),
        "max_tracking_error_mm": float(segment_mm.max()),
        "median_tracking_error_mm": float(np.median(segment_mm)),
        "mean_step_error_mm": float(np.mean(step_errors[approach_steps:]) * 1e3),
        "desired": points,
        "achieved": np.array(achieved),
    }


_EVAL_ENVS: dict[str, gym.Env] = {}


def evaluate_actor(layers: list[tuple[np.ndarray, np.ndarray]], scaling: InputScaling,
                   env_kwargs: dict[str, Any], max_episode_steps: int, episodes: int,
                   seed: int, tolerance_in_force: float | None = None) -> dict[str, float]:
    """:func:`run_episodes` of a numpy actor (:func:`ctr_core.runtime.mlp_actions`) on a
    ``CTRReach-v0`` made from ``env_kwargs`` (kept for the next call in this process).

    :param layers: the actor's [(W, b), ...], input first
    :param scaling: its input scaling
    :param tolerance_in_force: see :func:`run_episodes`
    """
    import ctr_core  # noqa: F401  (registers the env id in a worker process)
    from ctr_core.runtime import mlp_actions

    key = repr((sorted(env_kwargs.items()), max_episode_steps))
    if key not in _EVAL_ENVS:
        _EVAL_ENVS[key] = gym.make("CTRReach-v0", max_episode_steps=max_episode_steps,
                                   **env_kwargs)
    return run_episodes(_EVAL_ENVS[key],
                        lambda observation: mlp_actions(layers, scaling, observation),
                        episodes, seed, tolerance_in_force=tolerance_in_force)


def _evaluation_worker(connection, parent: int, arguments: tuple) -> None:
    from ctr_core.processes import die_with_parent

    die_with_parent()
    if os.getppid() != parent:  # the parent died before the line above
        return
    try:
        connection.send(("ok", evaluate_actor(*arguments)))
    except Exception as error:  # reported to, and raised in, the training process
        connection.send(("error", f"{type(error).__name__}: {error}"))
    finally:
        connection.close()


class BackgroundEvaluation:
    """:func:`evaluate_actor` in a fresh worker process (spawned: no torch state is copied),
    which the kernel stops if this process dies.

    :param arguments: those of :func:`evaluate_actor`
    """

    def __init__(self, *arguments: Any) -> None:
        context = multiprocessing.get_context("spawn")
        self._connection, child = context.Pipe(duplex=False)
        self._process = context.Process(target=_evaluation_worker,
                                        args=(child, os.getpid(), arguments), daemon=True)
        self._process.start()
        child.close()

    def done(self) -> bool:
        """Whether the result is ready (or the worker ended without one)."""
        return self._connection.poll() or not self._process.is_alive()

    def result(self) -> dict[str, float]:
        """The summary, waiting for it if need be.

        :raises RuntimeError: the evaluation failed or its worker died
        """
        try:
            status, value = self._connection.recv()
        except EOFError:
            self._process.join()
            raise RuntimeError(f"evaluation worker died (exit code {self._process.exitcode})") \
                from None
        self._process.join()
        if status != "ok":
            raise RuntimeError(f"evaluation failed: {value}")
        return value

    def cancel(self) -> None:
        """Stop the worker now."""
        if self._process.is_alive():
            self._process.kill()
        self._process.join()
        self._connection.close()
