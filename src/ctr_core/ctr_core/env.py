"""Gymnasium goal environment: reach a Cartesian goal with the concentric tube robot."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ctr_core.curriculum import CurriculumKind, GoalTolerance
from ctr_core.joints import Representation
from ctr_core.observation import MEASUREMENT_OFFSET, make_observation
from ctr_core.parameters import real
from ctr_core.reward import sparse_reward
from ctr_core.robot import ForwardResult, Robot, load_robot
from ctr_core.simulation import SensorNoise, SimulatedRobot, StepLimits

__all__ = ["CTRReachEnv", "SensorNoise"]


def _checked_number(name: str, value, minimum: float, strict: bool = False,
                    maximum: float | None = None) -> float:
    """:func:`ctr_core.parameters.real` for a keyword argument: a number type only (no
    strings), finite, in range; else a ValueError naming it."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return real(name, value, minimum, strict, maximum)


class CTRReachEnv(gym.Env):
    """Place the tip of a three-tube concentric tube robot at a Cartesian goal.

    ## Description
    The MDP of the paper (Iyengar et al., goal-based curriculum): the agent changes the six
    joints by small increments; the robot is the torsionally compliant model of ``ctr_core``,
    moved by quasi-static continuation (it can snap; ``info["snapped"]`` says when). Goals are
    tip positions of uniformly sampled valid joints (minimum-energy equilibrium).

    ## Action Space
    ``Box(-1, 1, (6,))``, scaled to joint increments (eq. 6):

    | index | action                 | unit at +1                   |
    |-------|------------------------|------------------------------|
    | 0-2   | delta beta_1..3        | ``max_extension_step`` (m)   |
    | 3-5   | delta alpha_1..3       | ``max_rotation_step`` (rad)  |

    The increment is applied ``substeps`` times per step (each a continuation solve; the
    authors' environment applied its action 10 times), and the new joints are projected onto
    the valid joint space (eqs. 3-4) after each.

    ## Observation Space
    Goal-env ``Dict``:

    | key             | content                                                | unit    |
    |-----------------|--------------------------------------------------------|---------|
    | `observation`   | cos alpha_i, sin alpha_i, beta_i per tube (eq. 1, in   | -, m    |
    |                 | the chosen representation), then the goal tolerance    | m       |
    | `achieved_goal` | measured tip position                                  | m       |
    | `desired_goal`  | goal position                                          | m       |

    The goal error of eq. 5 is formed from the two goals by
    :func:`ctr_core.observation.policy_input`, so hindsight relabelling keeps it consistent.
    With ``reward_on_true_tip``, `achieved_goal` is the true tip and `observation` ends with
    the measurement offset (measured - true tip, m), from which the policy input still forms
    the error of the measured tip.

    ## Rewards
    Sparse (eq. 7): 0 if ``||achieved - desired|| <= delta(t)``, else -1, with ``delta(t)`` the
    curriculum tolerance in force when the step was taken (``info["goal_tolerance"]``). The
    achieved goal is the measured tip, as a robot would judge it; ``reward_on_true_tip``
    judges the true one instead (a training signal a simulator has and the robot does not),
    which the sensor noise then no longer blurs.

    ## Starting State
    Full extension at the first reset; later episodes start where the robot is, unless
    ``resample_start`` (then uniformly sampled valid joints). ``reset(options=...)`` accepts
    ``{"joints": q}`` and ``{"goal": xyz}``.

    ## Episode End
    Terminated when the achieved goal is within the tolerance; truncated by the
    ``max_episode_steps`` of the registration (150 for ``CTRReach-v0``). Training options
    (the paper's episodes end at the first success): ``success_steps=N`` ends an episode only
    after N successful steps in a row, and ``terminate_on_success=False`` never, so the
    robot must also stay at the goal, which under sensor noise means not chasing the noise.

    ## Goals
    A goal is the tip of uniformly sampled valid joints. Training option
    ``near_goal_fraction=p``: that share of episodes instead gets a goal near the true tip,
    in a uniformly random direction at a distance uniform in [0, ``near_goal_radius`` x the
    tolerance in force]. Under sensor noise the robot then starts about as close as the noise
    is large, where moving the whole measured error chases the noise; the paper's episodes
    hardly ever start there, and end at success before they could stay there.
    Training option ``retry_failed_fraction=p``: after an episode that ended without success,
    that share of resets keeps its goal, so the next episode starts again from the state the
    failure ended in (the robot always starts where the last episode left it). The
    deterministic policy fails by swinging back and forth across a goal it cannot settle on;
    with exploration noise such states are rare in training, and a retry gives them episodes.
    Training option ``rim_goal_fraction=p``: that share of the sampled goals is instead the
    tip farthest from the robot's axis (largest sqrt(x^2 + y^2)) among ``rim_goal_draws``
    uniformly sampled ones: more goals on the rim of the workspace, where the tubes are at
    their bounds and the deterministic policy fails most often.

    ## Arguments
    ``representation`` (``"egocentric"`` | ``"proprioceptive"``), ``curriculum`` (``"constant"``
    | ``"linear"`` | ``"decay"``), ``initial_tolerance`` (20 mm), ``final_tolerance`` (1 mm),
    ``curriculum_steps`` (N_ts, 200,000), ``curriculum_step_scale`` (curriculum steps per env
    step: the number of vectorised envs, so the schedule follows the total step count),
    ``noise`` (None | ``"paper"`` | dict of stds, see :class:`SensorNoise`),
    ``max_extension_step`` (1 mm), ``max_rotation_step`` (5 deg), ``substeps`` (1),
    ``resample_start``, ``reward_on_true_tip`` (False), ``terminate_on_success`` (True),
    ``success_steps`` (1), ``near_goal_fraction`` (0), ``near_goal_radius`` (2 tolerances),
    ``retry_failed_fraction`` (0, below 1), ``rim_goal_fraction`` (0), ``rim_goal_draws`` (4),
    ``robot_file`` or ``robot``.

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        representation: Representation | str = Representation.EGOCENTRIC,
        curriculum: CurriculumKind | str = CurriculumKind.DECAY,
        initial_tolerance: float = 0.020,
        final_tolerance: float = 0.001,
        curriculum_steps: int = 200_000,
        curriculum_step_scale: int = 1,
        noise: SensorNoise | str | dict | None = None,
        max_extension_step: float = 1e-3,
        max_rotation_step: float = math.radians(5.0),
        substeps: int = 1,
        resample_start: bool = False,
        reward_on_true_tip: bool = False,
        terminate_on_success: bool = True,
        success_steps: int = 1,
        near_goal_fraction: float = 0.0,
        near_goal_radius: float = 2.0,
        retry_failed_fraction: float = 0.0,
        rim_goal_fraction: float = 0.0,
        rim_goal_draws: int = 4,
        robot_file: str | Path | None = None,
        robot: Robot | None = None,
    ) -> None:
        super().__init__()
        self.representation = Representation(representation)
        self.tolerance_schedule = GoalTolerance(curriculum, initial_tolerance, final_tolerance,
                                                curriculum_steps)
        if int(curriculum_step_scale) != curriculum_step_scale or curriculum_step_scale < 1:
            raise ValueError(
                f"curriculum_step_scale must be a positive integer, got {curriculum_step_scale}"
            )
        self.limits = StepLimits(max_extension_step, max_rotation_step, int(substeps))
        self.substeps = self.limits.substeps
        self.curriculum_step_scale = int(curriculum_step_scale)
        self.noise = SensorNoise.from_option(noise)
        self.action_scale = self.limits.increment_bound
        self.resample_start = bool(resample_start)
        if not isinstance(reward_on_true_tip, (bool, np.bool_)):
            raise ValueError(f"reward_on_true_tip must be a boolean, got {reward_on_true_tip!r}")
        self.reward_on_true_tip = bool(reward_on_true_tip)
        if not isinstance(terminate_on_success, (bool, np.bool_)):
            raise ValueError(
                f"terminate_on_success must be a boolean, got {terminate_on_success!r}")
        self.terminate_on_success = bool(terminate_on_success)
        if (isinstance(success_steps, (bool, np.bool_))
                or not isinstance(success_steps, (int, np.integer)) or success_steps < 1):
            raise ValueError(f"success_steps must be a positive integer, got {success_steps!r}")
        self.success_steps = int(success_steps)
        self.near_goal_fraction = _checked_number("near_goal_fraction", near_goal_fraction,
                                                  0.0, maximum=1.0)
        self.near_goal_radius = _checked_number("near_goal_radius", near_goal_radius, 0.0,
                                                strict=True)
        self.retry_failed_fraction = _checked_number("retry_failed_fraction",
                                                     retry_failed_fraction, 0.0, maximum=1.0)
        if self.retry_failed_fraction >= 1.0:  # an unreachable state would retry forever
            raise ValueError(f"retry_failed_fraction must be below 1, got {retry_failed_fraction}")
        self.rim_goal_fraction = _checked_number("rim_goal_fraction", rim_goal_fraction, 0.0,
                                                 maximum=1.0)
        if (isinstance(rim_goal_draws, (bool, np.bool_))
                or not isinstance(rim_goal_draws, (int, np.integer)) or rim_goal_draws < 2):
            raise ValueError(f"rim_goal_draws must be an integer >= 2, got {rim_goal_draws!r}")
        self.rim_goal_draws = int(rim_goal_draws)
        self._success_streak = 0
        # Whether the last step succeeded; None before the episode's first step.
        self._last_step_succeeded: bool | None = None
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
        self._success_streak = 0  # successes in a row count towards this goal only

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

    def _retry_failed_goal(self) -> bool:
        """Whether this reset keeps the goal of the episode that just failed (drawn only then,
        so that runs without retries keep their goals)."""
        return (self.retry_failed_fraction > 0.0 and self._last_step_succeeded is False
                and self.np_random.random() < self.retry_failed_fraction)

    def _sample_goal(self) -> None:
        # Draw only when near goals are on, so that runs without them keep their goals.
        if self.near_goal_fraction > 0.0 and self.np_random.random() < self.near_goal_fraction:
            direction = self.np_random.normal(size=3)
            direction /= max(float(np.linalg.norm(direction)), 1e-12)
            distance = self.np_random.uniform(0.0, self.near_goal_radius * self.goal_tolerance)
            state = self._require_state()
            self.goal_joints = state.joints.copy()  # the joints the goal is near
            self.goal = state.position + distance * direction
            return
        result = self.robot.sample_tip(self.np_random)
        # Drawn only when rim goals are on, as near goals.
        if self.rim_goal_fraction > 0.0 and self.np_random.random() < self.rim_goal_fraction:
            others = [self.robot.sample_tip(self.np_random)
                      for _ in range(self.rim_goal_draws - 1)]
            result = max([result, *others], key=lambda tip: math.hypot(*tip.position[:2]))
        self.goal_joints = result.joints.copy()
        self.goal = result.position.copy()

    def _observation(self, tolerance: float) -> dict[str, np.ndarray]:
        self._require_state()
        joints, tip = self._sim.measure(self.np_random)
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
        elif not (start is None and self._retry_failed_goal()):
            self._sample_goal()
        self._success_streak = 0
        self._last_step_succeeded = None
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
        self._success_streak = self._success_streak + 1 if info["is_success"] else 0
        self._last_step_succeeded = info["is_success"]
        terminated = (self.terminate_on_success
                      and self._success_streak >= self.success_steps)
        return observation, reward, terminated, False, info
