"""Runtime of an exported policy: loads a DDPG actor without pickle and without
stable-baselines3 (safetensors weights + JSON metadata) and computes actions with numpy.

An exported policy directory holds ``actor.safetensors`` and ``policy.json``; see
``ctr-export``. The shipped policies are package data (``ctr_core/policies/<name>/``,
installed to ``share/ctr_core/policies/<name>/`` by colcon), and every tool takes one by name:
ctr-evaluate, ctr-follow-path and the ROS policy node all load through :class:`PolicyRuntime`.
"""

from __future__ import annotations

import argparse
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ctr_core.joints import Representation
from ctr_core.observation import (POLICY_INPUT_SIZE, InputScaling, check_goal_distance_limit,
                                  policy_input)
from ctr_core.parameters import real_option
from ctr_core.settings import POLICY_RUNTIME
from ctr_core.simulation import StepLimits

FORMAT = "ctr-ddpg-actor"
FORMAT_VERSION = 1
WEIGHTS_FILE = "actor.safetensors"
METADATA_FILE = "policy.json"


# The shipped policy a controller runs unless told otherwise: made for the noisy sim.
DEFAULT_POLICY = "ego_decay_robust"
SHIPPED_POLICIES = "policies"  # the folder of ctr_core (and of share/ctr_core) that holds them


def mlp_actions(layers: list[tuple[np.ndarray, np.ndarray]], scaling: InputScaling,
                observation: dict[str, np.ndarray],
                goal_distance_limit: float | None = None) -> np.ndarray:
    """The DDPG actor in numpy: ReLU hidden layers, tanh output, on the scaled eq. 5 state.

    :param layers: [(W, b), ...], input first
    :param scaling: the input scaling the actor was trained with
    :param observation: goal-env observation dict (leading batch axes allowed)
    :param goal_distance_limit: farthest goal the actor is shown (m); see
        :func:`ctr_core.observation.policy_input`
    :return: normalised action(s) in [-1, 1]
    """
    hidden = policy_input(observation, scaling, goal_distance_limit).astype(np.float64)
    last = len(layers) - 1
    for index, (weight, bias) in enumerate(layers):
        hidden = hidden @ weight.T + bias
        hidden = np.tanh(hidden) if index == last else np.maximum(hidden, 0.0)
    return hidden


def shipped_policies_root() -> Path:
    """The folder of the shipped policies: ``share/ctr_core/policies`` of the ament index on a
    ROS install (colcon), else this ``ctr_core``'s package data (the venv, a pip install)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory("ctr_core")) / SHIPPED_POLICIES
        if installed.is_dir():
            return installed
    except (ImportError, LookupError, OSError, ValueError):
        pass  # no ament index here (the venv), or ctr_core is not in it
    return Path(str(resources.files("ctr_core").joinpath(SHIPPED_POLICIES)))


# A folder replaced in place is written as NAME.tmp and the old one set aside as NAME.old
# (ctr_training.train.replace_folder); a cut-off can leave either beside the policies.
REPLACEMENT_SUFFIXES = (".tmp", ".old")


def shipped_policy_names() -> list[str]:
    """The names of the shipped policies, sorted (hidden folders and the leftovers of a cut-off
    replacement left out)."""
    root = shipped_policies_root()
    return sorted(path.parent.name for path in root.glob(f"*/{METADATA_FILE}")
                  if not path.parent.name.startswith(".")
                  and not path.parent.name.endswith(REPLACEMENT_SUFFIXES))


def resolve_policy(policy: str | Path) -> Path:
    """The directory of a policy given by name (a shipped one, e.g. ``ego_decay``) or by path.

    A value with a path separator (or ``.``, ``..``, ``~``) is a path. A bare name is a shipped
    policy if there is one of that name, else a folder of that name in the working directory.

    :raises PolicyLoadError: empty, or a bare name that is neither
    """
    text = str(policy)
    if not text.strip():
        raise PolicyLoadError("policy: empty (give a shipped policy's name, one of "
                              f"{', '.join(shipped_policy_names())}, or a directory)")
    candidate = Path(text).expanduser()
    if len(candidate.parts) > 1 or text in (".", "..") or text.startswith("~"):
        return candidate
    shipped = shipped_policies_root() / text
    if shipped.is_dir():
        return shipped
    if candidate.is_dir():
        return candidate
    raise PolicyLoadError(f"policy '{text}': not a shipped policy (one of "
                          f"{', '.join(shipped_policy_names())}) and no such directory")


def add_goal_distance_limit_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--goal-distance-limit M`` to a script that runs a policy: the override that
    :meth:`PolicyRuntime.load` takes (absent: the policy's own; 0: no limit); a negative or
    non-finite value is a usage error."""
    parser.add_argument("--goal-distance-limit", type=real_option("M", 0.0), metavar="M",
                        help="farthest goal the actor is shown (m; 0: no limit); default: "
                             "the policy's own (policy.json)")


class PolicyLoadError(RuntimeError):
    """An exported policy is missing, corrupt, or made for another robot or representation."""


def _read_metadata(folder: Path) -> dict[str, Any]:
    """``policy.json`` of an exported policy, of this format and version.

    :raises PolicyLoadError: unreadable, not JSON, another format or version, or a bad goal
        distance limit
    """
    try:
        metadata = json.loads((folder / METADATA_FILE).read_text())
    except OSError as error:
        raise PolicyLoadError(f"policy '{folder}': cannot read {METADATA_FILE}: {error}") \
            from None
    except (json.JSONDecodeError, UnicodeDecodeError) as error:  # not text, or not JSON
        raise PolicyLoadError(f"policy '{folder}': {METADATA_FILE} is not JSON: {error}") \
            from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT:
        raise PolicyLoadError(f"policy '{folder}': {METADATA_FILE} is not a {FORMAT} file")
    if metadata.get("format_version") != FORMAT_VERSION:
        raise PolicyLoadError(
            f"policy '{folder}': format version {metadata.get('format_version')} is not"
            f" supported (expected {FORMAT_VERSION})"
        )
    try:
        check_goal_distance_limit(metadata.get("goal_distance_limit"))
    except ValueError as error:
        raise PolicyLoadError(f"policy '{folder}': {METADATA_FILE}: {error}") from None
    return metadata


def _read_weights(folder: Path) -> dict[str, np.ndarray]:
    """The actor's tensors (``actor.safetensors``).

    :raises PolicyLoadError: missing or corrupt
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    try:
        return load_file(str(folder / WEIGHTS_FILE))
    except FileNotFoundError:
        raise PolicyLoadError(f"policy '{folder}': {WEIGHTS_FILE} is missing") from None
    except (SafetensorError, OSError, ValueError) as error:
        raise PolicyLoadError(f"policy '{folder}': {WEIGHTS_FILE} is corrupt: {error}") \
            from None


class PolicyRuntime:
    """A loaded actor: observation dict -> normalised action in [-1, 1]^6.

    ``goal_distance_limit`` (m, or None) is how far a goal the actor is shown at most; a goal
    farther from the measured tip is shown at that distance, in its direction, so the robot
    heads for it through goals the actor learnt. It is the policy's ``goal_distance_limit`` in
    ``policy.json`` (absent: none) unless set; it does not change what the policy was trained
    on.

    :param weights: [(W, b), ...] of the MLP, input first
    :param metadata: the exported ``policy.json`` content
    """

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]],
                 metadata: dict[str, Any]) -> None:
        self.layers = [(np.asarray(w, dtype=np.float64), np.asarray(b, dtype=np.float64))
                       for w, b in weights]
        self.metadata = metadata
        self.representation = Representation(metadata["representation"])
        self.scaling = InputScaling(**metadata["scaling"])
        self.action_scale = np.asarray(metadata["action"]["scale"], dtype=np.float64)
        # How often the env applied each increment per step (the policy expects the same).
        self.substeps = int(metadata["action"].get("substeps", 1))
        self.goal_tolerance = float(metadata["goal_tolerance"])
        self.robot_digest = str(metadata["robot"]["digest"])
        self.goal_distance_limit = metadata.get("goal_distance_limit")
        self.name = str(metadata.get("name") or "policy")  # load() names it by its folder
        self.folder: Path | None = None  # where load() found it

    @property
    def goal_distance_limit(self) -> float | None:
        """The farthest goal the actor is shown (m); None: goals as they are."""
        return self._goal_distance_limit

    @goal_distance_limit.setter
    def goal_distance_limit(self, value: float | None) -> None:
        self._goal_distance_limit = check_goal_distance_limit(value)

    @classmethod
    def load(cls, policy: str | Path, robot_digest: str | None = None,
             representation: Representation | str | None = None,
             goal_distance_limit: float | None = None) -> "PolicyRuntime":
        """Load an exported policy.

        :param policy: a shipped policy's name, or a directory with ``actor.safetensors`` and
            ``policy.json`` (see :func:`resolve_policy`)
        :param robot_digest: if given, the robot description digest the policy must match
        :param representation: if given, the joint representation the policy must use
        :param goal_distance_limit: None: the policy's own; 0: no limit; > 0: this limit (m)
            (:data:`ctr_core.settings.POLICY_RUNTIME`)
        :raises PolicyLoadError: missing or corrupt files, or a mismatch
        :raises ValueError: a negative or non-finite ``goal_distance_limit``
        """
        # Checked before any file is read.
        goal_distance_limit = POLICY_RUNTIME["goal_distance_limit"].check(goal_distance_limit)
        folder = resolve_policy(policy)
        if not folder.is_dir():
            raise PolicyLoadError(f"policy '{folder}': no such directory")
        metadata = _read_metadata(folder)
        tensors = _read_weights(folder)
        try:
            n_layers = int(metadata["network"]["n_layers"])
            weights = [(tensors[f"mu.{k}.weight"], tensors[f"mu.{k}.bias"])
                       for k in range(n_layers)]
            runtime = cls(weights, metadata)
        except (KeyError, TypeError, ValueError) as error:
            raise PolicyLoadError(f"policy '{folder}': incomplete policy: {error!r}") from None
        runtime._check_shapes(folder)
        if robot_digest is not None and runtime.robot_digest != robot_digest:
            raise PolicyLoadError(
                f"policy '{folder}' was exported for robot "
                f"'{metadata['robot'].get('name')}' (digest {runtime.robot_digest[:12]}), not"
                f" for this robot (digest {robot_digest[:12]})"
            )
        if representation is not None and Representation(representation) != \
                runtime.representation:
            raise PolicyLoadError(
                f"policy '{folder}' uses the {runtime.representation.value} joint"
                f" representation, not {Representation(representation).value}"
            )
        if goal_distance_limit is not None:
            runtime.goal_distance_limit = goal_distance_limit or None
        runtime.folder = folder.resolve()
        runtime.name = runtime.folder.name
        return runtime

    def _check_shapes(self, folder: Path) -> None:
        width = POLICY_INPUT_SIZE
        for index, (weight, bias) in enumerate(self.layers):
            if weight.ndim != 2 or weight.shape[1] != width or bias.shape != (weight.shape[0],):
                raise PolicyLoadError(
                    f"policy '{folder}': layer {index} has shape {weight.shape}/{bias.shape},"
                    f" expected input width {width}"
                )
            width = weight.shape[0]
        if width != 6:
            raise PolicyLoadError(f"policy '{folder}': output width {width}, expected 6")
        if self.action_scale.shape != (6,):
            raise PolicyLoadError(f"policy '{folder}': action scale must have 6 values")

    def env_kwargs(self) -> dict[str, Any]:
        """CTRReach-v0 keyword arguments that match what the policy was trained for: its
        representation, action scaling and substeps, at its final tolerance (no curriculum)."""
        limits = self.limits
        return {
            "representation": self.representation,
            "curriculum": "constant",
            "final_tolerance": self.goal_tolerance,
            "max_extension_step": limits.max_extension_step,
            "max_rotation_step": limits.max_rotation_step,
            "substeps": limits.substeps,
        }

    def provenance(self) -> dict[str, Any]:
        """The actor's hash and its training config's hash, seed and commit
        (:func:`ctr_core.provenance.policy_provenance`); a runtime not loaded from a folder
        has no actor file to hash.

        :raises RuntimeError: not loaded from a folder
        """
        from ctr_core.provenance import policy_provenance

        if self.folder is None:
            raise RuntimeError("a runtime built in memory has no actor file to hash")
        return policy_provenance(self.folder, self.metadata)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """Deterministic normalised action(s) in [-1, 1] (leading batch axes allowed)."""
        return mlp_actions(self.layers, self.scaling, observation, self.goal_distance_limit)

    @property
    def limits(self) -> StepLimits:
        """The step bounds and substeps the policy was trained with."""
        return StepLimits(float(self.action_scale[0]), float(self.action_scale[3]),
                          self.substeps)

    def joint_delta(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The action as the joint delta of one control step (delta beta_1..3 m, delta
        alpha_1..3 rad), as :class:`ctr_core.simulation.SimulatedRobot` applies it."""
        return self.limits.delta_from_action(self.act(observation))
