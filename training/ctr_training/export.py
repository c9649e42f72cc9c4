"""Export the actor of a trained DDPG model for the pickle-free runtime of ctr_core.

    .venv/bin/ctr-export RUN/model.zip --out outputs/policies/NAME \
        [--config RUN/config.yaml] [--goal-distance-limit M]

Writes ``actor.safetensors`` (the MLP weights) and ``policy.json`` (observation layout,
representation, input scaling, action scaling, robot description digest, goal tolerance, and
where the policy came from), and the goal distance limit the runtime applies by default
(``--goal-distance-limit``, m; see ``ctr_core.runtime.PolicyRuntime``).
``ctr_core.runtime.PolicyRuntime`` loads the result.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np


from ctr_training.config import load_config
from ctr_core.observation import check_goal_distance_limit


# In a fine-tuned run's folder: the run and checkpoint its networks started from.
INIT_SOURCE = "init_from.json"


def read_init_source(run_folder: Path) -> dict[str, Any] | None:
    """What the run in ``run_folder`` was fine-tuned from (``ctr-train --init-from``), or None."""
    path = run_folder / INIT_SOURCE
    return json.loads(path.read_text()) if path.is_file() else None


def find_config(model_path: Path) -> Path:
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / "config.yaml").exists():
            return folder / "config.yaml"
    raise FileNotFoundError(f"no config.yaml next to {model_path}; pass --config")


def load_model(model_path: Path, config):
    """Load a trained DDPG + HER model for inference (HER needs an env; a small buffer)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    import ctr_core  # noqa: F401  (registers CTRReach-v0)
    from ctr_core.learning import HerDDPG

    env = DummyVecEnv([lambda: gym.make("CTRReach-v0", **config.env_kwargs())])
    return HerDDPG.load(model_path, env=env, device="cpu", custom_objects={"buffer_size": 1000})


def policy_metadata(*, representation: str, scaling: dict[str, float],
                    max_extension_step: float, max_rotation_step: float, substeps: int,
                    widths: list[int], goal_tolerance: float, robot,
                    trained_noise=None, source: dict[str, Any] | None = None,
                    goal_distance_limit: float | None = None) -> dict[str, Any]:
    """The ``policy.json`` content of an exported actor.

    :param representation: joint representation of the observation (``egocentric`` ...)
    :param scaling: input scaling (``extension``, ``error``, ``tolerance``; m per unit)
    :param max_extension_step: translation per substep at action +1 (m)
    :param max_rotation_step: rotation per substep at action +1 (rad)
    :param substeps: increments the env applied per step
    :param widths: layer widths, input first (the input is the eq. 5 state)
    :param goal_tolerance: the tolerance the policy was trained to (m)
    :param robot: the :class:`ctr_core.robot.Robot` the policy was trained on
    :param trained_noise: the env's noise option during training
    :param source: where the policy came from (model, config, steps, commit)
    :param goal_distance_limit: the farthest goal the runtime shows the actor (m; None: no
        limit); a deployment setting, not part of training
    :return: the metadata mapping
    """
    from ctr_core.observation import POLICY_INPUT_SIZE
    from ctr_core.runtime import FORMAT, FORMAT_VERSION

    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "algorithm": "DDPG + HER (stable-baselines3)",
        "observation": {
            "size": POLICY_INPUT_SIZE,
            "layout": ["cos alpha_1", "sin alpha_1", "beta_1", "cos alpha_2", "sin alpha_2",
                       "beta_2", "cos alpha_3", "sin alpha_3", "beta_3",
                       "achieved_x - desired_x", "achieved_y - desired_y",
                       "achieved_z - desired_z", "goal tolerance"],
            "note": "eq. 5; joints in the given representation; built by "
                    "ctr_core.observation.policy_input from the goal-env dict",
        },
        "representation": representation,
        "scaling": dict(scaling),
        "action": {
            "order": ["delta beta_1", "delta beta_2", "delta beta_3", "delta alpha_1",
                      "delta alpha_2", "delta alpha_3"],
            "low": -1.0,
            "high": 1.0,
            "scale": [max_extension_step] * 3 + [max_rotation_step] * 3,
            "units": "m, rad per substep at action +1",
            "substeps": int(substeps),
        },
        "network": {"n_layers": len(widths) - 1, "activation": "relu",
                    "output_activation": "tanh", "widths": list(widths)},
        "goal_tolerance": goal_tolerance,
        "goal_distance_limit": check_goal_distance_limit(goal_distance_limit),
        "trained_noise": trained_noise,
        "robot": {"name": robot.description.name, "digest": robot.description.digest()},
        "source": source,
    }


def write_policy(out: Path, weights: list[tuple[np.ndarray, np.ndarray]],
                 metadata: dict[str, Any]) -> Path:
    """Write an exported policy folder: ``actor.safetensors`` (``mu.{k}.weight``/``bias``,
    float32, input layer first) and ``policy.json``.

    :param out: the policy folder (created)
    :param weights: [(W, b), ...] of the actor MLP, input layer first
    :param metadata: the ``policy.json`` content (see :func:`policy_metadata`)
    :return: the metadata path
    """
    from safetensors.numpy import save_file

    from ctr_core.runtime import METADATA_FILE, WEIGHTS_FILE

    tensors = {}
    for index, (weight, bias) in enumerate(weights):
        tensors[f"mu.{index}.weight"] = np.ascontiguousarray(weight, dtype=np.float32)
        tensors[f"mu.{index}.bias"] = np.ascontiguousarray(bias, dtype=np.float32)
    out.mkdir(parents=True, exist_ok=True)
    save_file(tensors, str(out / WEIGHTS_FILE))
    path = out / METADATA_FILE
    path.write_text(json.dumps(metadata, indent=2) + "\n")
    return path


def run_policy_metadata(config, weights: list[tuple[np.ndarray, np.ndarray]], scaling,
                        source: dict[str, Any],
                        goal_distance_limit: float | None = None) -> dict[str, Any]:
    """``policy.json`` of an actor trained by the run ``config``.

    :param config: the run's :class:`config.TrainingConfig`
    :param weights: [(W, b), ...] of the actor, input layer first
    :param scaling: its :class:`ctr_core.observation.InputScaling`
    :param source: provenance (the config and the git commit are added)
    :param goal_distance_limit: the runtime's default goal distance limit (m) or None
    """
    from ctr_core import load_robot
    from ctr_core.observation import POLICY_INPUT_SIZE

    from ctr_core.provenance import code_state

    env = config.env
    code = code_state()
    return policy_metadata(
        representation=env["representation"],
        scaling=scaling.to_dict(),
        max_extension_step=env["max_extension_step"],
        max_rotation_step=env["max_rotation_step"],
        substeps=env["substeps"],
        widths=[POLICY_INPUT_SIZE] + [weight.shape[0] for weight, _ in weights],
        goal_tolerance=env["final_tolerance"],
        robot=load_robot(env.get("robot_file")),
        trained_noise=env.get("noise"),
        source={**source, "config": config.to_dict(), "config_sha256": config.sha256(),
                "git_commit": code["commit"], "git_dirty": code["dirty"]},
        goal_distance_limit=goal_distance_limit,
    )


def export(model_path: Path, out: Path, config_path: Path | None = None,
           goal_distance_limit: float | None = None) -> Path:
    """Export ``model_path`` into the folder ``out``; returns the metadata path."""
    from ctr_core.learning import actor_layers

    config_path = config_path or find_config(model_path)
    config = load_config(config_path)
    model = load_model(model_path, config)
    weights, scaling = actor_layers(model)
    source = {"model": str(model_path),
              "model_sha256": hashlib.sha256(model_path.read_bytes()).hexdigest(),
              "steps": int(model.num_timesteps)}
    init_source = read_init_source(config_path.parent)
    if init_source is not None:
        source["init_from"] = init_source
    metadata = run_policy_metadata(config, weights, scaling, source, goal_distance_limit)
    return write_policy(out, weights, metadata)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", type=Path, help="a trained model.zip")
    parser.add_argument("--out", type=Path, required=True, help="output policy folder")
    parser.add_argument("--config", type=Path, help="the run's config.yaml")
    parser.add_argument("--goal-distance-limit", type=float, metavar="M",
                        help="farthest goal the runtime shows the actor by default (m); "
                             "default: no limit")
    args = parser.parse_args(argv)
    if not args.model.is_file():
        parser.error(f"{args.model}: no such file")
    try:
        check_goal_distance_limit(args.goal_distance_limit)
    except ValueError as error:
        parser.error(f"--goal-distance-limit: {error}")
    path = export(args.model, args.out, args.config, args.goal_distance_limit)
    print(f"exported {args.model} -> {path.parent}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
