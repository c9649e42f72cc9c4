"""Model-based baseline controller: damped least squares on the kinematic model.

What a user compares the learned controller with (the paper cites Jacobian and MPC
controllers). Unlike the policy it *uses* the model: each step it solves the forward
kinematics at the measured joints (continuing the branch of its previous step), takes a
forward-difference Jacobian of the tip, and commands

    dq = D (J D)^T ((J D)(J D)^T + lambda^2 I)^-1 * gain * (goal - tip)

where D scales each joint to its per-step bound, so that translations (m) and rotations (rad)
are weighed by how far one step may move them. The step is scaled down as a whole (keeping its
direction) to the step bounds, and the target joints are projected onto eqs. 3-4.
"""

from __future__ import annotations


import numpy as np

from ctr_core.robot import N_JOINTS, Robot
from ctr_core.settings import JACOBIAN
from ctr_core.simulation import StepLimits

# The controllers a user can pick (the policy node's ``controller`` parameter).
CONTROLLERS = ("policy", "jacobian")


class JacobianController:
    """Damped least-squares tip-position controller.

    :param robot: the kinematic model
    :param limits: step bounds of one control step (as the robot applies them)
    :param damping, gain, difference_step: see :data:`ctr_core.settings.JACOBIAN` (defaults,
        units and bounds)
    :raises ParameterError: a setting out of its bounds
    """

    def __init__(self, robot: Robot, limits: StepLimits | None = None,
                 damping: float = JACOBIAN["damping"].default,
                 gain: float = JACOBIAN["gain"].default,
                 difference_step: float = JACOBIAN["difference_step"].default) -> None:
        settings = JACOBIAN.check({"damping": damping, "gain": gain,
                                   "difference_step": difference_step})
        self.robot = robot
        self.limits = limits if limits is not None else StepLimits()
        self.damping = settings["damping"]
        self.gain = settings["gain"]
        self.difference_step = settings["difference_step"]
        self._base_torsion: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the equilibrium branch (e.g. after the robot was reset)."""
        self._base_torsion = None

    def jacobian(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Model tip and d tip / d (normalised joint step) at ``joints`` (3 x 6, m).

        :raises RuntimeError: the model has no equilibrium at ``joints``
        """
        return self._jacobian_at(self.robot.clip(joints))

    def _jacobian_at(self, joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`jacobian` at joints that are valid already."""
        state = self.robot.forward(joints, self._base_torsion)
        if not state.converged:
            state = self.robot.forward(joints)
            if not state.converged:
                raise RuntimeError(f"model has no equilibrium at joints {joints.tolist()}")
        self._base_torsion = state.base_torsion
        scale = self.limits.delta_bound
        jacobian = np.empty((3, N_JOINTS))
        for index in range(N_JOINTS):
            step = np.zeros(N_JOINTS)
            step[index] = self.difference_step
            # Difference towards the inside of the joint space, so both points are valid.
            forward = joints + step * scale
            sign = 1.0
            if not self.robot.is_valid(forward):
                forward = joints - step * scale
                sign = -1.0
            if not self.robot.is_valid(forward):
                jacobian[:, index] = 0.0  # pinned by the constraints both ways
                continue
            moved = self.robot.forward(forward, state.base_torsion)
            if not moved.converged:
                jacobian[:, index] = 0.0
                continue
            jacobian[:, index] = sign * (moved.position - state.position) / self.difference_step
        return state.position, jacobian

    def joint_delta(self, joints: np.ndarray, tip: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Joint delta of one control step towards ``goal``.

        :param joints: measured joints (m, rad)
        :param tip: measured tip position (m)
        :param goal: goal position (m)
        :raises RuntimeError: the model has no equilibrium at the measured joints
        """
        current = self.robot.clip(np.asarray(joints, dtype=float))
        _, jacobian = self._jacobian_at(current)
        bound = self.limits.delta_bound
        error = self.gain * (np.asarray(goal, dtype=float) - np.asarray(tip, dtype=float))
        gram = jacobian @ jacobian.T + self.damping ** 2 * np.eye(3)
        normalised = jacobian.T @ np.linalg.solve(gram, error)
        largest = float(np.max(np.abs(normalised)))
        if largest > 1.0:
            normalised /= largest
        delta = normalised * bound
        # Command only what keeps the joints valid (the robot would project it anyway).
        delta[:3] = self.robot.clip(current + delta)[:3] - current[:3]
        return np.clip(delta, -bound, bound)
