"""The simulated robot as a device: one home for how a joint command moves the robot and how
the robot is measured, shared by the gym env (``CTRReachEnv``) and the ROS sim node.

A command is a joint *delta* for one control step (m, rad). It is limited per joint to the
step bounds, split into ``substeps`` equal increments, and each increment is projected onto
the valid joints (eqs. 3-4) and solved by continuation (``Robot.move``). A command that is not
six finite numbers is rejected and leaves the robot untouched; a substep the model cannot solve
leaves the robot at the last solved one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ctr_core.robot import N_JOINTS, ForwardResult, InvalidJointsError, Robot
from ctr_core.settings import ENV, SENSOR_NOISE, STEP_LIMITS


def random_streams(seed: int | None) -> tuple[np.random.Generator, np.random.Generator]:
    """The two random streams of a seed: (goals and starts, sensor noise), from
    ``SeedSequence(seed).spawn(2)``. The env and the sim node draw the noise of a seed alike, so
    that the ROS loop and the offline evaluation see the same noise; None: fresh entropy."""
    tasks, noise = np.random.SeedSequence(seed).spawn(2)
    return np.random.Generator(np.random.PCG64(tasks)), np.random.Generator(np.random.PCG64(noise))


@dataclass(frozen=True)
class SensorNoise:
    """Zero-mean Gaussian measurement noise (standard deviations, SI units); 0 disables each.

    :param rotation: rotation encoder noise (rad)
    :param extension: extension encoder noise (m)
    :param tracking: tip tracking noise per axis (m)
    """

    rotation: float = 0.0
    extension: float = 0.0
    tracking: float = 0.0

    def __post_init__(self) -> None:
        for name in ("rotation", "extension", "tracking"):
            object.__setattr__(self, name, SENSOR_NOISE[f"{name}_noise_std"].check(
                getattr(self, name)))

    @classmethod
    def paper(cls) -> "SensorNoise":
        """The paper's noise-induced set, :data:`ctr_core.settings.SENSOR_NOISE`'s defaults:
        1 deg rotation encoder, extension through a gear ratio of 0.001 (0.001 x 1 deg),
        0.8 mm tracking (EM tracker precision)."""
        return cls(**{name: SENSOR_NOISE[f"{name}_noise_std"].default
                      for name in ("rotation", "extension", "tracking")})

    @classmethod
    def from_option(cls, option: "SensorNoise | str | dict | None") -> "SensorNoise":
        """``None``/``"none"``, ``"paper"``, a dict of stds, or an instance, as the env's
        ``noise`` setting (:data:`ctr_core.settings.ENV`) checks it.

        :raises ParameterError: anything else, or a bad std
        """
        option = ENV["noise"].check(option)
        if option is None or option == "none":
            return cls()
        if option == "paper":
            return cls.paper()
        if isinstance(option, cls):
            return option
        return cls(**option)

    @property
    def enabled(self) -> bool:
        return self.rotation > 0.0 or self.extension > 0.0 or self.tracking > 0.0

    def measure(self, rng: np.random.Generator, joints: np.ndarray,
                tip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Noisy copies of true joints and tip (nothing is drawn when noise is disabled).

        :param rng: random generator
        :param joints: true joints (m, rad)
        :param tip: true tip position (m)
        :return: (measured joints, measured tip)
        """
        if not self.enabled:
            return joints.copy(), tip.copy()
        noise = rng.normal(size=9)
        measured_joints = joints + np.concatenate([noise[:3] * self.extension,
                                                   noise[3:6] * self.rotation])
        return measured_joints, tip + noise[6:9] * self.tracking


@dataclass(frozen=True)
class StepLimits:
    """How far one control step may move the joints.

    The fields, their defaults and bounds: :data:`ctr_core.settings.STEP_LIMITS`.
    """

    max_extension_step: float = STEP_LIMITS["max_extension_step"].default
    max_rotation_step: float = STEP_LIMITS["max_rotation_step"].default
    substeps: int = STEP_LIMITS["substeps"].default

    def __post_init__(self) -> None:
        for setting in STEP_LIMITS:
            object.__setattr__(self, setting.name, setting.check(getattr(self, setting.name)))

    @property
    def increment_bound(self) -> np.ndarray:
        """Largest |increment| per joint and substep (m, rad), the unit of a normalised action."""
        return np.array([self.max_extension_step] * 3 + [self.max_rotation_step] * 3)

    @property
    def delta_bound(self) -> np.ndarray:
        """Largest |delta| per joint and control step (m, rad)."""
        return self.increment_bound * self.substeps

    def delta_from_action(self, action: np.ndarray) -> np.ndarray:
        """A normalised action in [-1, 1]^6 (clipped) as the delta of one control step."""
        return np.clip(np.asarray(action, dtype=float), -1.0, 1.0) * self.delta_bound


@dataclass(frozen=True)
class StepOutcome:
    """What one command did.

    :param state: the equilibrium after the command
    :param converged: every substep was solved
    :param snapped: the robot left its equilibrium branch (see ``Robot``)
    :param limited: the command exceeded the step bounds and was limited
    """

    state: ForwardResult
    converged: bool
    snapped: bool
    limited: bool


class SimulatedRobot:
    """The robot as a device: its current equilibrium, joint commands, noisy measurements.

    :param robot: the kinematic model
    :param limits: per-step bounds and substeps
    :param noise: sensor noise of :meth:`measure`
    :param initial_joints: start joints (default: full extension)
    :raises InvalidJointsError: initial joints not valid
    :raises RuntimeError: no equilibrium for the initial joints
    """

    def __init__(self, robot: Robot, limits: StepLimits | None = None,
                 noise: SensorNoise | None = None,
                 initial_joints: np.ndarray | None = None) -> None:
        self.robot = robot
        self.limits = limits if limits is not None else StepLimits()
        self.noise = noise if noise is not None else SensorNoise()
        self.rejected_commands = 0
        self.limited_commands = 0
        self.failed_solves = 0
        self._state = self._solve(robot.home_joints if initial_joints is None
                                  else initial_joints)

    @property
    def state(self) -> ForwardResult:
        """The current equilibrium (true joints and tip)."""
        return self._state

    def _solve(self, joints: np.ndarray) -> ForwardResult:
        joints = np.asarray(joints, dtype=float)
        if not self.robot.is_valid(joints):
            raise InvalidJointsError(f"joints {np.asarray(joints).tolist()} are not valid "
                                     "(eqs. 3-4, finite)")
        state = self.robot.forward(joints)
        if not state.converged:
            raise RuntimeError(f"no equilibrium found for joints {joints.tolist()}")
        return state

    def reset(self, joints: np.ndarray | None = None) -> ForwardResult:
        """Back to full extension or to ``joints``, at their minimum-energy equilibrium; on an
        error the robot stays where it is.

        :raises InvalidJointsError: joints not valid
        :raises RuntimeError: no equilibrium for the joints
        """
        self._state = self._solve(self.robot.home_joints if joints is None else joints)
        return self._state

    def apply_delta(self, delta: np.ndarray) -> StepOutcome:
        """Move by one control step's joint delta (m, rad), limited to the step bounds.

        :raises InvalidJointsError: delta not six finite numbers (counted, robot untouched)
        """
        delta = np.asarray(delta, dtype=float)
        if delta.shape != (N_JOINTS,) or not np.all(np.isfinite(delta)):
            self.rejected_commands += 1
            raise InvalidJointsError(f"joint delta must be 6 finite numbers, got "
                                     f"{np.asarray(delta).tolist()}")
        bound = self.limits.delta_bound
        limited = bool(np.any(np.abs(delta) > bound))
        if limited:
            self.limited_commands += 1
            delta = np.clip(delta, -bound, bound)
        previous = self._state
        state, converged = self.robot.move(previous, delta / self.limits.substeps,
                                           self.limits.substeps)
        if not converged:
            self.failed_solves += 1
        self._state = state
        return StepOutcome(state, bool(converged), bool(state.snapped and state is not previous),
                           limited)

    def measure(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Measured (noisy) joints and tip position of the current state."""
        return self.noise.measure(rng, self._state.joints, self._state.position)
