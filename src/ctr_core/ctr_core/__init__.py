"""ctr_core: ROS-free core of the concentric tube robot stack (model, joint space, learning)."""

from ctr_core.description import RobotDescription, RobotDescriptionError, Tube, load_description
from ctr_core.robot import (
    BatchResult,
    ForwardResult,
    InvalidJointsError,
    Robot,
    load_robot,
    wrap_angle,
)

__all__ = [
    "BatchResult",
    "ForwardResult",
    "InvalidJointsError",
    "Robot",
    "RobotDescription",
    "RobotDescriptionError",
    "Tube",
    "load_description",
    "load_robot",
    "wrap_angle",
]
