"""Joint representations: proprioceptive (absolute) and egocentric (relative, eqs. 11-13), and
the trigonometric form of eq. 1 that the learned controller sees."""

from __future__ import annotations

from enum import Enum

import numpy as np


class Representation(str, Enum):
    PROPRIOCEPTIVE = "proprioceptive"
    EGOCENTRIC = "egocentric"


def to_relative(joints: np.ndarray) -> np.ndarray:
    """Absolute (beta_1..3, alpha_1..3) to egocentric (eqs. 11-12): each tube relative to the
    next inner one, tube 1 relative to the base. Works on (..., 6) arrays."""
    joints = np.asarray(joints, dtype=float)
    relative = joints.copy()
    relative[..., 1:3] = joints[..., 1:3] - joints[..., 0:2]
    relative[..., 4:6] = joints[..., 4:6] - joints[..., 3:5]
    return relative


def to_absolute(relative: np.ndarray) -> np.ndarray:
    """Egocentric to absolute by cumulative sums (eq. 13). Works on (..., 6) arrays."""
    relative = np.asarray(relative, dtype=float)
    joints = relative.copy()
    joints[..., 0:3] = np.cumsum(relative[..., 0:3], axis=-1)
    joints[..., 3:6] = np.cumsum(relative[..., 3:6], axis=-1)
    return joints


def joint_features(joints: np.ndarray, representation: Representation | str) -> np.ndarray:
    """Trigonometric joint features gamma_1..3 of eq. 1, (cos alpha_i, sin alpha_i, beta_i) per
    tube (tube 1 first), in the chosen representation. Works on (..., 6) arrays -> (..., 9)."""
    representation = Representation(representation)
    joints = np.asarray(joints, dtype=float)
    if representation is Representation.EGOCENTRIC:
        joints = to_relative(joints)
    features = np.empty(joints.shape[:-1] + (9,))
    features[..., 0::3] = np.cos(joints[..., 3:6])
    features[..., 1::3] = np.sin(joints[..., 3:6])
    features[..., 2::3] = joints[..., 0:3]
    return features


def joints_from_features(features: np.ndarray, representation: Representation | str
                         ) -> np.ndarray:
    """Inverse of :func:`joint_features`: absolute joints (beta_1..3 m, alpha_1..3 rad in
    (-pi, pi]) from the nine features. Works on (..., 9) arrays -> (..., 6)."""
    features = np.asarray(features, dtype=float)
    joints = np.empty(features.shape[:-1] + (6,))
    joints[..., 0:3] = features[..., 2::3]
    joints[..., 3:6] = np.arctan2(features[..., 1::3], features[..., 0::3])
    if Representation(representation) is Representation.EGOCENTRIC:
        joints = to_absolute(joints)
    return joints


# Names of the six joints in the order of q (sensor_msgs/JointState of the ROS nodes).
JOINT_NAMES = (
    "tube_1_translation", "tube_2_translation", "tube_3_translation",
    "tube_1_rotation", "tube_2_rotation", "tube_3_rotation",
)


def joints_from_named(names: list[str] | tuple[str, ...],
                      positions: list[float] | np.ndarray) -> np.ndarray:
    """The joint vector q from named positions (any order, extra names ignored).

    :param names: joint names (see :data:`JOINT_NAMES`)
    :param positions: one position per name (m, rad)
    :raises ValueError: a joint of :data:`JOINT_NAMES` missing, or lengths that differ
    """
    if len(names) != len(positions):
        raise ValueError(f"{len(names)} joint names but {len(positions)} positions")
    index = {name: position for name, position in zip(names, positions)}
    missing = [name for name in JOINT_NAMES if name not in index]
    if missing:
        raise ValueError(f"joint state lacks {missing}")
    return np.array([index[name] for name in JOINT_NAMES], dtype=float)
