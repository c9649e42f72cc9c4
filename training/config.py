"""Training configuration: one YAML per Table II combination, validated on load."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ctr_core.curriculum import CurriculumKind
from ctr_core.joints import Representation
from ctr_core.observation import InputScaling

# The authors' values (their public code and the paper) unless a config overrides them.
DEFAULT_ALGO: dict[str, Any] = {
    "n_envs": 2,
    "learning_rate": 5.0e-4,
    "buffer_size": 500_000,
    "learning_starts": 1_000,
    "batch_size": 256,
    "tau": 0.05,
    "gamma": 0.95,
    "train_freq": 1,
    "gradient_steps": 1,
    "net_arch": [128, 128, 128],
    # 0.65 mm and 0.025 rad in units of the 1 mm / 5 deg action bound.
    "action_noise_std": [0.65, 0.65, 0.65, 0.2865, 0.2865, 0.2865],
    # constant: the std above throughout (the authors'); tolerance: the std times the goal
    # tolerance in force over the initial one, floored at action_noise_min_scale.
    "action_noise_schedule": "constant",
    "action_noise_min_scale": 0.1,
    # N > 0 (tolerance schedule only): the last N training envs act with the deterministic
    # actor, so the buffer holds the stalls that exploration noise shakes loose in training
    # but that the noise-free evaluation gets stuck in.
    "noise_free_envs": 0,
    # The HER paper's DDPG regularisers (baselines defaults): actor action L2, target clipping.
    "action_l2": 1.0,
    "clip_target": True,
    "her_n_sampled_goal": 4,
    "her_goal_selection_strategy": "future",
    # Relabelled transitions that reach their new goal end there (as the env's episodes do);
    # off in the paper-settings runs (the authors' and SB3's HER keep the stored done).
    "her_terminal_on_success": False,
    # One process per env; the gradient steps run while the envs step (both cores busy).
    "subprocess_envs": True,
}
DEFAULT_ENV: dict[str, Any] = {
    "representation": "egocentric",
    "curriculum": "decay",
    "initial_tolerance": 0.020,
    "final_tolerance": 0.001,
    "curriculum_steps": 200_000,
    "noise": None,
    "max_extension_step": 1.0e-3,
    "max_rotation_step": 0.0872664626,
    "substeps": 1,
    "resample_start": False,
    # Noisy env only: reward (and HER's achieved goal) on the true tip, the policy still seeing
    # the measured one. Off in the paper's robust run.
    "reward_on_true_tip": False,
    # False: training episodes run to their time limit, so the policy also learns to stay at
    # the goal (under noise: not to chase it). The paper's episodes end at success.
    "terminate_on_success": True,
    # N > 1: an episode ends only after N successful steps in a row (training only).
    "success_steps": 1,
    # p > 0: that share of training episodes gets a goal within near_goal_radius tolerances of
    # the tip, where sensor noise is as large as the error (training only).
    "near_goal_fraction": 0.0,
    "near_goal_radius": 2.0,
    # p in [0, 1): after a failed episode, that share of resets keeps its goal, so the next
    # episode starts again where the failure (a swing across the goal) ended (training only).
    "retry_failed_fraction": 0.0,
    # p > 0: that share of goals is the one farthest from the robot's axis of rim_goal_draws
    # sampled goals: more on the workspace's rim, where most far-off failures are (training only).
    "rim_goal_fraction": 0.0,
    "rim_goal_draws": 4,
}
# background: the evaluation episodes run in a worker process (the second core) while
# training goes on.
DEFAULT_EVAL: dict[str, Any] = {"every_steps": 20_000, "episodes": 100, "seed": 12345,
                                "background": True}


class ConfigError(ValueError):
    """A training config is malformed; the message names the file and key."""


@dataclass
class TrainingConfig:
    """A training run's settings.

    :param name: run name (default: the file stem)
    :param total_steps: env steps over all envs
    :param seed: seed of envs and networks
    :param max_episode_steps: time limit per episode
    :param checkpoint_every: steps between checkpoints (model and replay buffer)
    :param env: CTRReach-v0 keyword arguments
    :param algo: DDPG + HER settings
    :param scaling: input scaling of the networks
    :param eval: periodic evaluation settings
    :param fine_tunes: the config whose runs this one goes on from (``train.py --init-from``),
        or None for a run from scratch
    """

    name: str
    total_steps: int = 500_000
    seed: int = 0
    max_episode_steps: int = 150
    checkpoint_every: int = 25_000
    env: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_ENV))
    algo: dict[str, Any] = field(default_factory=lambda: copy.deepcopy(DEFAULT_ALGO))
    scaling: InputScaling = field(default_factory=InputScaling)
    eval: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_EVAL))
    fine_tunes: str | None = None

    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.env)

    def eval_env_kwargs(self) -> dict[str, Any]:
        """Evaluation at the final tolerance from the start, same noise, fresh start states,
        success judged on the measured tip and ending the episode (as ``evaluate.py`` and a
        robot judge it)."""
        return dict(self.env, curriculum="constant", resample_start=True,
                    reward_on_true_tip=False, terminate_on_success=True, success_steps=1,
                    near_goal_fraction=0.0, retry_failed_fraction=0.0, rim_goal_fraction=0.0)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "total_steps": self.total_steps, "seed": self.seed,
            "max_episode_steps": self.max_episode_steps,
            "checkpoint_every": self.checkpoint_every, "env": self.env, "algo": self.algo,
            "scaling": self.scaling.to_dict(), "eval": self.eval, "fine_tunes": self.fine_tunes,
        }

    def save(self, path: Path) -> None:
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))


def _merge(defaults: dict[str, Any], given: Any, where: str) -> dict[str, Any]:
    if given is None:
        return copy.deepcopy(defaults)
    if not isinstance(given, dict):
        raise ConfigError(f"{where}: expected a mapping, got {given!r}")
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(defaults)}")
    merged = copy.deepcopy(defaults)
    merged.update(given)
    return merged


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def load_config(path: str | Path) -> TrainingConfig:
    """Read and validate a training YAML (safe loader).

    :raises ConfigError: unreadable file, unknown key or bad value
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"{path}: cannot read config: {error}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping")
    top = {"name", "total_steps", "seed", "max_episode_steps", "checkpoint_every", "env",
           "algo", "scaling", "eval", "fine_tunes"}
    unknown = sorted(set(data) - top)
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {unknown}")
    scaling = _merge(InputScaling().to_dict(), data.get("scaling"), f"{path}: scaling")
    config = TrainingConfig(
        name=str(data.get("name", path.stem)),
        total_steps=int(data.get("total_steps", 500_000)),
        seed=int(data.get("seed", 0)),
        max_episode_steps=int(data.get("max_episode_steps", 150)),
        checkpoint_every=int(data.get("checkpoint_every", 25_000)),
        env=_merge(DEFAULT_ENV, data.get("env"), f"{path}: env"),
        algo=_merge(DEFAULT_ALGO, data.get("algo"), f"{path}: algo"),
        scaling=InputScaling(**{key: float(value) for key, value in scaling.items()}),
        eval=_merge(DEFAULT_EVAL, data.get("eval"), f"{path}: eval"),
        fine_tunes=data.get("fine_tunes"),
    )
    if config.fine_tunes is not None and (not isinstance(config.fine_tunes, str)
                                          or not config.fine_tunes):
        raise ConfigError(f"{path}: fine_tunes must be a config name")
    try:
        Representation(config.env["representation"])
        CurriculumKind(config.env["curriculum"])
    except ValueError as error:
        raise ConfigError(f"{path}: env: {error}") from None
    for key in ("total_steps", "max_episode_steps", "checkpoint_every"):
        if getattr(config, key) <= 0:
            raise ConfigError(f"{path}: {key} must be positive")
    for section, key in (("algo", "subprocess_envs"), ("algo", "her_terminal_on_success"),
                         ("env", "reward_on_true_tip"), ("env", "terminate_on_success"),
                         ("eval", "background")):
        if not isinstance(getattr(config, section)[key], bool):
            raise ConfigError(f"{path}: {section}: {key} must be true or false")
    steps = config.env["success_steps"]
    if not _is_integer(steps) or steps < 1:
        raise ConfigError(f"{path}: env: success_steps must be a positive integer")
    fraction, radius = config.env["near_goal_fraction"], config.env["near_goal_radius"]
    if not _is_number(fraction) or not 0.0 <= fraction <= 1.0:
        raise ConfigError(f"{path}: env: near_goal_fraction must be a number in [0, 1]")
    if not _is_number(radius) or not 0.0 < radius < float("inf"):
        raise ConfigError(f"{path}: env: near_goal_radius must be a positive number"
                          " (of tolerances)")
    retry = config.env["retry_failed_fraction"]
    if not _is_number(retry) or not 0.0 <= retry < 1.0:
        raise ConfigError(f"{path}: env: retry_failed_fraction must be a number in [0, 1)")
    rim, draws = config.env["rim_goal_fraction"], config.env["rim_goal_draws"]
    if not _is_number(rim) or not 0.0 <= rim <= 1.0:
        raise ConfigError(f"{path}: env: rim_goal_fraction must be a number in [0, 1]")
    if not _is_integer(draws) or draws < 2:
        raise ConfigError(f"{path}: env: rim_goal_draws must be an integer >= 2")
    free, n_envs = config.algo["noise_free_envs"], config.algo["n_envs"]
    if not _is_integer(free) or not 0 <= free < n_envs:
        raise ConfigError(f"{path}: algo: noise_free_envs must be an integer in [0, n_envs), "
                          f"leaving one env exploring")
    if free and config.algo["action_noise_schedule"] != "tolerance":
        raise ConfigError(f"{path}: algo: noise_free_envs needs action_noise_schedule: "
                          f"tolerance")
    if len(config.algo["action_noise_std"]) != 6:
        raise ConfigError(f"{path}: algo: action_noise_std needs 6 values")
    return config
