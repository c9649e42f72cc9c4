"""Gymnasium goal environment: reach a Cartesian goal with the concentric tube robot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ctr_core.curriculum import CurriculumKind, GoalTolerance
from ctr_core.joints import Representation
from ctr_core.observation import MEASUREMENT_OFFSET, make_observation
from ctr_core.reward import sparse_reward
from ctr_core.robot import ForwardResult, Robot, load_robot
from ctr_core.settings import ENV
from ctr_core.simulation import SensorNoise, SimulatedRobot, StepLimits, random_streams

__all__ = ["CTRReachEnv", "SensorNoise"]


class CTRReachEnv(gym.Env):
    """Place the tip of a three-tube concentric tube robot at a Cartesian goal.

    ## Description
    The MDP of the paper (Iyengar et al., goal-based curriculum): the agent changes the six
    joints by small increments; the robot is the torsionally compliant model of ``ctr_core``,
    moved by quasi-static continuation (it can snap; ``info["snapped"]`` says when). Goals are
    tip positions of uniformly sampled valid joints (minimum-energy equilibrium).

    ## Action Space
    ``Box(-1, 1, (6,), float32)``, scaled to joint increments (eq. 6) and applied
    ``substeps`` times per step, each projected onto the valid joints (eqs. 3-4) and solved:

    | index | action           | unit at +1, per substep     |
    |-------|------------------|-----------------------------|
    | 0-2   | delta beta_1..3  | ``max_extension_step`` (m)  |
    | 3-5   | delta alpha_1..3 | ``max_rotation_step`` (rad) |

    ## Observation Space
    Goal-env ``Dict`` (float32):

    | key             | content                                               | unit  |
    |-----------------|-------------------------------------------------------|-------|
    | `observation`   | cos alpha_i, sin alpha_i, beta_i per tube (eq. 1, in  | -, m  |
    |                 | the chosen representation), then the goal tolerance  | m     |
    | `achieved_goal` | measured tip position                                 | m     |
    | `desired_goal`  | goal position                                         | m     |

    The goal error of eq. 5 is formed from the two goals by
    :func:`ctr_core.observation.policy_input`, so hindsight relabelling keeps it consistent.
    With ``reward_on_true_tip``, `achieved_goal` is the true tip and `observation` ends with
    the measurement offset (measured - true tip, m), from which the policy input still forms
    the error of the measured tip.

    ## Rewards
    Sparse (eq. 7): 0 if ``||achieved - desired|| <= delta(t)``, else -1, with ``delta(t)`` the
    curriculum tolerance in force when the step was taken (``info["goal_tolerance"]``).

    ## Starting State
    Full extension at the first (and every seeded) reset; later episodes start where the robot
    is, unless ``resample_start`` (uniformly sampled valid joints). ``reset(options=...)``
    accepts ``{"joints": q}`` and ``{"goal": xyz}``.

    ## Random Streams
    A seed gives two streams: ``np_random`` draws the goals and starts, ``noise_random`` the
    sensor noise, so the same seed gives the same goals (and sampled starts) with or without
    noise and for every policy.

    ## Episode End
    Terminated when the achieved goal is within the tolerance; truncated by the
    ``max_episode_steps`` of the registration (150 for ``CTRReach-v0``).

    ## Info
    ``error`` (true tip to goal, m), ``measured_error`` (m), ``goal_tolerance`` (m),
    ``is_success``, ``snapped`` and ``converged`` (the model solved every substep).

    ## Arguments
    Those of :data:`ctr_core.settings.ENV` (names, defaults, units and bounds; the step limits
    included), and ``robot_file`` or ``robot`` (default: the paper's Table I robot).
    Training-only goal sampling is a wrapper: :mod:`ctr_core.goal_sampling`.

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        representation: Representation | str = ENV["representation"].default,
        curriculum: CurriculumKind | str = ENV["curriculum"].default,
        initial_tolerance: float = ENV["initial_tolerance"].default,
        final_tolerance: float = ENV["final_tolerance"].default,
        curriculum_steps: int = ENV["curriculum_steps"].default,
        curriculum_step_scale: int = ENV["curriculum_step_scale"].default,
        noise: SensorNoise | str | dict | None = ENV["noise"].default,
        max_extension_step: float = ENV["max_extension_step"].default,
        max_rotation_step: float = ENV["max_rotation_step"].default,
        substeps: int = ENV["substeps"].default,
        resample_start: bool = ENV["resample_start"].default,
        reward_on_true_tip: bool = ENV["reward_on_true_tip"].default,
        robot_file: str | Path | None = None,
        robot: Robot | None = None,
    ) -> None:
        super().__init__()
        settings = ENV.check({
            "representation": Representation(representation).value,
            "curriculum": CurriculumKind(curriculum).value,
            "initial_tolerance": initial_tolerance, "final_tolerance": final_tolerance,
            "curriculum_steps": curriculum_steps,
            "curriculum_step_scale": curriculum_step_scale, "noise": noise,
            "max_extension_step": max_extension_step, "max_rotation_step": max_rotation_step,
            "substeps": substeps, "resample_start": resample_start,
            "reward_on_true_tip": reward_on_true_tip,
        })
        self.representation = Representation(settings["representation"])
        self.tolerance_schedule = GoalTolerance(
            settings["curriculum"], settings["initial_tolerance"], settings["final_tolerance"],
            settings["curriculum_steps"])
        self.limits = StepLimits(settings["max_extension_step"], settings["max_rotation_step"],
                                 settings["substeps"])
        self.curriculum_step_scale = settings["curriculum_step_scale"]
        self.noise = SensorNoise.from_option(settings["noise"])
        self.resample_start = settings["resample_start"]
        self.reward_on_true_tip = settings["reward_on_true_tip"]
        self.robot = robot if robot is not None else load_robot(robot_file)
        self.curriculum_step = 0
        self.action_space = spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)
        # The tip never leaves the ball of tube 1's length; features are bounded likewise.
        reach = float(self.robot.lengths[0]) + 0.01
        goal_space = spaces.Box(-reach, reach, shape=(3,), dtype=np.float32)
        offset_bound = [reach] * 3 if self.reward_on_true_tip else []
        feature_bound = np.array([1.0, 1.0, reach] * 3 + [1.0] + offset_bound, dtype=np.float32)
        self.observation_space = spaces.Dict({
            "observation": spaces.Box(-feature_bound, feature_bound, dtype=np.float32),
            "achieved_goal": goal_space,
            "desired_goal": goal_space,
        })
        self._sim: SimulatedRobot | None = None
        self._measurement: tuple[np.ndarray, np.ndarray] | None = None  # the last (joints, tip)
        self.noise_random: np.random.Generator | None = None  # see _split_streams
        self.goal = np.zeros(3)
        self.goal_joints = np.zeros(6)

    # Curriculum -----------------------------------------------------------------------------

    @property
    def goal_tolerance(self) -> float:
        """Tolerance (m) in force now."""
        return self.tolerance_schedule(self.curriculum_step)

    def set_curriculum_step(self, step: int) -> None:
        """Synchronise the curriculum with the total step count of a training run."""
        if step < 0:
            raise ValueError(f"curriculum step must be >= 0, got {step}")
        self.curriculum_step = int(step)

    # Goal-env API ---------------------------------------------------------------------------

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                       info: dict | list | np.ndarray) -> np.ndarray | float:
        """Eq. 7, vectorised over leading axes; the tolerance comes from ``info`` (the one in
        force when each transition was collected)."""
        if isinstance(info, dict):
            tolerance = info["goal_tolerance"]
        else:
            tolerance = np.array([item["goal_tolerance"] for item in np.ravel(info)],
                                 dtype=np.float64).reshape(np.shape(achieved_goal)[:-1])
        return sparse_reward(achieved_goal, desired_goal, tolerance)

    def set_goal(self, goal: np.ndarray) -> None:
        """Replace the desired goal (m) without resetting, e.g. to stream a path."""
        goal = np.asarray(goal, dtype=float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            raise ValueError(f"goal must be 3 finite coordinates (m), got {goal!r}")
        self.goal = goal.copy()

    def reset_goal(self, goal: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Give the episode just reset another goal (m): its observation and info, as
        ``reset`` returns them, from the same measurement (no noise is drawn). For wrappers
        that pick their own goals (:mod:`ctr_core.goal_sampling`); ``goal_joints`` is then
        unknown (NaN).
        """
        self.set_goal(goal)
        self.goal_joints = np.full(6, np.nan)
        tolerance = self.goal_tolerance
        observation = self._observation(tolerance, measure=False)
        return observation, self._info(observation, tolerance, False, True)

    @property
    def joints(self) -> np.ndarray:
        """True joints of the simulated robot."""
        return self._require_state().joints.copy()

    @property
    def tip(self) -> np.ndarray:
        """True tip position (m)."""
        return self._require_state().position.copy()

    def _require_state(self) -> ForwardResult:
        if self._sim is None:
            raise RuntimeError("call reset() first")
        return self._sim.state

    def _split_streams(self, seed: int | None) -> None:
        """Two random streams from one seed (:func:`ctr_core.simulation.random_streams`):
        ``np_random`` for goals and starts, ``noise_random`` for the sensor noise. The same
        seed then gives the same goals and starts whatever the noise, and however many noise
        draws a policy's episodes took. Unseeded, both come from fresh entropy."""
        self.np_random, self.noise_random = random_streams(seed)

    def _sample_goal(self) -> None:
        result = self.robot.sample_tip(self.np_random)
        self.goal_joints = result.joints.copy()
        self.goal = result.position.copy()

    def _observation(self, tolerance: float, measure: bool = True) -> dict[str, np.ndarray]:
        """The observation of a new measurement (``measure``), else of the last one."""
        self._require_state()
        if measure or self._measurement is None:
            self._measurement = self._sim.measure(self.noise_random)
        joints, tip = self._measurement
        achieved, offset = tip, None
        if self.reward_on_true_tip:
            achieved = self._sim.state.position
            offset = np.asarray(tip, dtype=float) - achieved
        return make_observation(joints, achieved, self.goal, tolerance, self.representation,
                                measurement_offset=offset)

    def _info(self, observation: dict[str, np.ndarray], tolerance: float, snapped: bool,
              converged: bool) -> dict[str, Any]:
        info = {
            "error": float(np.linalg.norm(self._require_state().position - self.goal)),
            "measured_error": float(np.linalg.norm(self._measured_tip(observation) - self.goal)),
            "goal_tolerance": float(tolerance),
            "snapped": bool(snapped),
            "converged": bool(converged),
        }
        # Success is exactly the zero reward of the achieved goal (measured, or true tip).
        info["is_success"] = bool(self.compute_reward(observation["achieved_goal"],
                                                      observation["desired_goal"], info) == 0.0)
        return info

    def _measured_tip(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        """The tip the sensors reported, from an observation of this env."""
        measured = observation["achieved_goal"].astype(np.float64)
        if self.reward_on_true_tip:  # achieved is the true tip
            measured += observation["observation"][MEASUREMENT_OFFSET]
        return measured

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self.noise_random is None:
            self._split_streams(seed)
        options = dict(options or {})
        unknown = set(options) - {"joints", "goal"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}")
        start = None
        if "joints" in options:
            start = np.asarray(options["joints"], dtype=float)
            if not self.robot.is_valid(start):
                raise ValueError(f"reset joints {start.tolist()} are not valid (eqs. 3-4)")
        elif self._sim is None or seed is not None:
            # A seeded reset restarts robot and curriculum, so that it is reproducible (a
            # training run re-synchronises the curriculum with set_curriculum_step).
            start = self.robot.home_joints
            if seed is not None:
                self.curriculum_step = 0
        elif self.resample_start:
            start = self.robot.sample_joints(self.np_random)
        if start is not None:
            if self._sim is None:
                self._sim = SimulatedRobot(self.robot, self.limits, self.noise, start)
            else:
                self._sim.reset(start)
        if "goal" in options:
            self.set_goal(options["goal"])
        else:
            self._sample_goal()
        tolerance = self.goal_tolerance
        observation = self._observation(tolerance)
        return observation, self._info(observation, tolerance, False, True)

    def step(self, action: np.ndarray):
        self._require_state()
        action = np.asarray(action, dtype=float)
        if action.shape != (6,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 6 finite numbers, got {action!r}")
        # A substep the model cannot solve leaves the robot where the last one put it.
        outcome = self._sim.apply_delta(self.limits.delta_from_action(action))
        snapped, converged = outcome.snapped, outcome.converged
        self.curriculum_step += self.curriculum_step_scale
        tolerance = self.goal_tolerance
        observation = self._observation(tolerance)
        info = self._info(observation, tolerance, snapped, converged)
        reward = 0.0 if info["is_success"] else -1.0
        return observation, reward, info["is_success"], False, info
