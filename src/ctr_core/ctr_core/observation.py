"""Observations of the reaching task, shared by the gym env, the policy runtime and the ROS
policy node: one place builds the goal-env dict, one place turns it into the state of eq. 5.

The dict keeps only what hindsight relabelling must not make stale apart: the goal error is
*not* stored in ``observation`` but formed from ``achieved_goal`` and ``desired_goal`` whenever
the policy input is built, so a relabelled goal changes the error the policy sees, too. The
tolerance in ``observation`` is the one in force when the transition was collected.

A training env that rewards the *true* tip (``CTRReach-v0(reward_on_true_tip=True)``, noise on)
stores the true tip as ``achieved_goal`` and appends the measurement offset (measured - true
tip) to ``observation``: the error the policy sees is still that of the measured tip, for the
stored goal and for every relabelled one alike, as in deployment, where the offset is absent.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ctr_core.joints import Representation, joint_features

OBSERVATION_SIZE = 10  # gamma_1..3 (9) and the goal tolerance
# Optional trailing entries: measured - true tip (m), only with a true-tip reward in training.
MEASUREMENT_OFFSET = slice(OBSERVATION_SIZE, OBSERVATION_SIZE + 3)
POLICY_INPUT_SIZE = 13  # eq. 5: gamma_1..3 (9), achieved - desired (3), tolerance (1)


@dataclass(frozen=True)
class InputScaling:
    """Fixed scales that bring the state of eq. 5 to order one for the networks.

    :param extension: metres per unit of the beta features
    :param error: metres per unit of the goal-error features
    :param tolerance: metres per unit of the tolerance feature
    """

    extension: float = 0.1
    error: float = 0.01
    tolerance: float = 0.01

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def make_observation(
    joints: np.ndarray,
    achieved_goal: np.ndarray,
    desired_goal: np.ndarray,
    tolerance: float,
    representation: Representation | str,
    measurement_offset: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The goal-env observation dict (SI units, float32).

    :param joints: measured joints (beta_1..3 m, alpha_1..3 rad)
    :param achieved_goal: measured tip position (m); the true one with ``measurement_offset``
    :param desired_goal: goal position (m)
    :param tolerance: goal tolerance in force (m)
    :param representation: joint representation of the features
    :param measurement_offset: measured - true tip (m), appended to ``observation`` when the
        reward is on the true tip (training only)
    """
    size = OBSERVATION_SIZE if measurement_offset is None else MEASUREMENT_OFFSET.stop
    observation = np.empty(size, dtype=np.float32)
    observation[:9] = joint_features(joints, representation)
    observation[9] = tolerance
    if measurement_offset is not None:
        observation[MEASUREMENT_OFFSET] = measurement_offset
    return {
        "observation": observation,
        "achieved_goal": np.asarray(achieved_goal, dtype=np.float32).copy(),
        "desired_goal": np.asarray(desired_goal, dtype=np.float32).copy(),
    }


def check_goal_distance_limit(value) -> float | None:
    """A goal distance limit as given (m): None (no limit) or a positive finite number.

    :raises ValueError: anything else
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"goal distance limit must be a positive number of metres or none,"
                         f" not {value!r}")
    return float(value)


def policy_input(observation: dict[str, np.ndarray], scaling: InputScaling,
                 goal_distance_limit: float | None = None) -> np.ndarray:
    """State of eq. 5, scaled: gamma (extensions / scale), (measured tip - desired) / scale,
    tolerance / scale, in float64. Works on single observations and on batches (leading axes).

    With ``goal_distance_limit`` (m) a goal farther than that from the measured tip is seen at
    that distance, in its direction: a sub-goal on the way. Why: hindsight relabelling trains
    the actor mostly on goals a few centimetres away, and the far goals of a new task (errors of
    30 units and more) are outside what it learnt; a limit keeps it where it did learn.

    ``ctr_core.learning.GoalErrorExtractor`` is the torch twin used during training (no
    limit); the tests check they agree.
    """
    base = np.asarray(observation["observation"], dtype=np.float64)
    error = (np.asarray(observation["achieved_goal"], dtype=np.float64)
             - np.asarray(observation["desired_goal"], dtype=np.float64))
    if base.shape[-1] > OBSERVATION_SIZE:  # achieved is the true tip: the measured one's error
        error = error + base[..., MEASUREMENT_OFFSET]
    if goal_distance_limit is not None:
        distance = np.linalg.norm(error, axis=-1, keepdims=True)
        error = error * np.minimum(1.0, goal_distance_limit / np.maximum(distance, 1e-300))
    features = base[..., :9].copy()
    features[..., 2::3] /= scaling.extension
    return np.concatenate(
        [features, error / scaling.error, base[..., 9:10] / scaling.tolerance], axis=-1
    )
