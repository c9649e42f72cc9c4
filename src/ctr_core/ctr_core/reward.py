"""Sparse reward of eq. 7, shared by the env and the HER replay buffer."""

from __future__ import annotations

import numpy as np

from ctr_core.observation import OBSERVATION_SIZE

# Position of the goal tolerance in the env's ``observation`` vector.
TOLERANCE_INDEX = OBSERVATION_SIZE - 1


def sparse_reward(achieved_goal: np.ndarray, desired_goal: np.ndarray,
                  tolerance: np.ndarray | float) -> np.ndarray:
    """0 where ||achieved - desired|| <= tolerance, else -1 (float32, leading axes kept)."""
    distance = np.linalg.norm(np.asarray(achieved_goal, dtype=np.float64)
                              - np.asarray(desired_goal, dtype=np.float64), axis=-1)
    return -(distance > np.asarray(tolerance, dtype=np.float64)).astype(np.float32)
