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

ENV_ID = "CTRReach-v0"


def _register_envs() -> None:
    """Register the learning env where gymnasium is installed; the deploy path (the nodes, the
    policy runtime) does not need it."""
    try:
        import gymnasium
    except ImportError:
        return
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="ctr_core.env:CTRReachEnv", max_episode_steps=150)


_register_envs()

__all__ = [
    "ENV_ID",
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
