"""Training configuration: one YAML per Table II combination, validated on load.

A config may name a ``base:`` config (beside it) and state only what differs, as sections or
dotted keys (``env.noise: paper``); :func:`resolve` applies the chain, :func:`load_config`
validates the result, and :meth:`TrainingConfig.sha256` hashes it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ctr_core.goal_sampling import NEAR_GOALS
from ctr_core.observation import InputScaling
from ctr_core.parameters import ParameterError
from ctr_core.provenance import canonical_sha256
from ctr_core.settings import ENV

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
    :param env: CTRReach-v0 keyword arguments (:data:`ctr_core.settings.ENV`)
    :param goal_sampling: training-only goal sampling (:data:`ctr_core.goal_sampling.NEAR_GOALS`)
    :param algo: DDPG + HER settings
    :param scaling: input scaling of the networks
    :param eval: periodic evaluation settings
    :param fine_tunes: the config whose runs this one goes on from (``ctr-train --init-from``),
        or None for a run from scratch
    """

    name: str
    total_steps: int = 500_000
    seed: int = 0
    max_episode_steps: int = 150
    checkpoint_every: int = 25_000
    env: dict[str, Any] = field(default_factory=ENV.defaults)
    goal_sampling: dict[str, Any] = field(default_factory=NEAR_GOALS.defaults)
    algo: dict[str, Any] = field(default_factory=lambda: copy.deepcopy(DEFAULT_ALGO))
    scaling: InputScaling = field(default_factory=InputScaling)
    eval: dict[str, Any] = field(default_factory=lambda: dict(DEFAULT_EVAL))
    fine_tunes: str | None = None

    def env_kwargs(self) -> dict[str, Any]:
        return dict(self.env)

    def eval_env_kwargs(self) -> dict[str, Any]:
        """Evaluation at the final tolerance from the start, same noise, fresh start states,
        the paper's goals, success judged on the measured tip (as ``ctr-evaluate`` and a robot
        judge it)."""
        return dict(self.env, curriculum="constant", resample_start=True,
                    reward_on_true_tip=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name, "total_steps": self.total_steps, "seed": self.seed,
            "max_episode_steps": self.max_episode_steps,
            "checkpoint_every": self.checkpoint_every, "env": self.env,
            "goal_sampling": self.goal_sampling, "algo": self.algo,
            "scaling": self.scaling.to_dict(), "eval": self.eval, "fine_tunes": self.fine_tunes,
        }

    def save(self, path: Path) -> None:
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    def sha256(self) -> str:
        """SHA-256 of the resolved settings in canonical form, the name left out: two configs
        that train the same way have the same hash, however they were written."""
        settings = self.to_dict()
        del settings["name"]
        return canonical_sha256(settings)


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


def _is_integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


TOP_LEVEL = {"name", "total_steps", "seed", "max_episode_steps", "checkpoint_every", "env",
             "goal_sampling", "algo", "scaling", "eval", "fine_tunes"}


SECTIONS = ("env", "goal_sampling", "algo", "scaling", "eval")


def _read_mapping(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"{path}: cannot read config: {error}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping")
    return data


def _base_path(base: Any, path: Path) -> Path:
    """The file a ``base:`` names: a config name or path, beside the config that names it."""
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: base must be a config name, got {base!r}")
    candidate = path.parent / base
    return candidate if candidate.suffix == ".yaml" else candidate.with_suffix(".yaml")


def resolve(path: str | Path, _seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A config's mapping with its ``base:`` chain applied: the base's settings, then this
    file's, where a dotted key (``env.noise: paper``) or a section sets single keys. The name
    is not inherited (it defaults to the file's stem).

    :raises ConfigError: unreadable files, a missing or circular base, or an unknown key
    """
    path = Path(path)
    if path.resolve() in _seen:
        chain = " -> ".join(str(item) for item in (*_seen, path.resolve()))
        raise ConfigError(f"{path}: circular base: {chain}")
    data = _read_mapping(path)
    resolved: dict[str, Any] = {}
    if "base" in data:
        resolved = resolve(_base_path(data.pop("base"), path), (*_seen, path.resolve()))
        resolved.pop("name", None)
    return apply_settings(resolved, data, str(path))


def apply_settings(resolved: dict[str, Any], data: dict[str, Any], where: str
                   ) -> dict[str, Any]:
    """``resolved`` with ``data``'s settings over it: dotted keys (``env.noise``) and sections
    set single keys, other keys replace.

    :raises ConfigError: a malformed dotted key or an unknown key
    """
    resolved = copy.deepcopy(resolved)
    for key, value in data.items():
        section, dot, field_name = key.partition(".")
        if dot:
            if section not in SECTIONS or not field_name or "." in field_name:
                raise ConfigError(f"{where}: {key}: a dotted key is SECTION.KEY, with SECTION "
                                  f"one of {list(SECTIONS)}")
            resolved.setdefault(section, {})
            if not isinstance(resolved[section], dict):
                raise ConfigError(f"{where}: {section}: expected a mapping")
            resolved[section][field_name] = value
        elif key in SECTIONS and isinstance(value, dict) and isinstance(resolved.get(key), dict):
            resolved[key] = {**resolved[key], **value}
        else:
            resolved[key] = value
    unknown = sorted(set(resolved) - TOP_LEVEL)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}")
    return resolved


def _checked_section(schema, given: Any, where: str) -> dict[str, Any]:
    """A section of settings of ``schema`` (``ctr_core.settings``), checked over its
    defaults."""
    if given is None:
        return schema.defaults()
    if not isinstance(given, dict):
        raise ConfigError(f"{where}: expected a mapping, got {given!r}")
    try:
        return schema.check(given)
    except ParameterError as error:
        raise ConfigError(f"{where}: {error}") from None


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> TrainingConfig:
    """Read and validate a training YAML (safe loader), with ``overrides`` (keys as a
    config's, dotted or not) over it.

    :raises ConfigError: unreadable file, unknown key or bad value
    """
    path = Path(path)
    data = resolve(path)
    if overrides:
        data = apply_settings(data, overrides, f"{path} (overrides)")
    scaling = _merge(InputScaling().to_dict(), data.get("scaling"), f"{path}: scaling")
    config = TrainingConfig(
        name=str(data.get("name", path.stem)),
        total_steps=int(data.get("total_steps", 500_000)),
        seed=int(data.get("seed", 0)),
        max_episode_steps=int(data.get("max_episode_steps", 150)),
        checkpoint_every=int(data.get("checkpoint_every", 25_000)),
        env=_checked_section(ENV, data.get("env"), f"{path}: env"),
        goal_sampling=_checked_section(NEAR_GOALS, data.get("goal_sampling"),
                                       f"{path}: goal_sampling"),
        algo=_merge(DEFAULT_ALGO, data.get("algo"), f"{path}: algo"),
        scaling=InputScaling(**{key: float(value) for key, value in scaling.items()}),
        eval=_merge(DEFAULT_EVAL, data.get("eval"), f"{path}: eval"),
        fine_tunes=data.get("fine_tunes"),
    )
    _check_run(config, path)
    _check_algo(config.algo, f"{path}: algo")
    return config


def _check_run(config: TrainingConfig, path: Path) -> None:
    if config.fine_tunes is not None and (not isinstance(config.fine_tunes, str)
                                          or not config.fine_tunes):
        raise ConfigError(f"{path}: fine_tunes must be a config name")
    for key in ("total_steps", "max_episode_steps", "checkpoint_every"):
        if getattr(config, key) <= 0:
            raise ConfigError(f"{path}: {key} must be positive")
    if not isinstance(config.eval["background"], bool):
        raise ConfigError(f"{path}: eval: background must be true or false")


def _check_algo(algo: dict[str, Any], where: str) -> None:
    for key in ("subprocess_envs", "her_terminal_on_success"):
        if not isinstance(algo[key], bool):
            raise ConfigError(f"{where}: {key} must be true or false")
    free, n_envs = algo["noise_free_envs"], algo["n_envs"]
    if not _is_integer(free) or not 0 <= free < n_envs:
        raise ConfigError(f"{where}: noise_free_envs must be an integer in [0, n_envs), "
                          f"leaving one env exploring")
    if free and algo["action_noise_schedule"] != "tolerance":
        raise ConfigError(f"{where}: noise_free_envs needs action_noise_schedule: tolerance")
    if len(algo["action_noise_std"]) != 6:
        raise ConfigError(f"{where}: action_noise_std needs 6 values")
