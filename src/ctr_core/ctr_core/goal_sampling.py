"""Training-only goal sampling: wrappers of ``CTRReach-v0`` that give some episodes other goals
than the paper's (the tip of uniformly sampled joints). Evaluation never uses them.

| wrapper     | settings (:data:`NEAR_GOALS`)                | what it does                       |
|-------------|----------------------------------------------|------------------------------------|
| `NearGoals` | ``near_goal_fraction``, ``near_goal_radius`` | that share of episodes gets a goal |
|             |                                              | near the true tip                  |

Near goals are for the noisy env: there the robot starts about as close as the noise is large,
where moving the whole measured error chases the noise. The paper's episodes hardly ever start
there, and end at success before they could stay there.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from ctr_core.settings import Schema, Setting

NEAR_GOALS = Schema(
    "near goals (training only)",
    Setting("near_goal_fraction", 0.0, "share of episodes whose goal is near the true tip; "
            "0: none", "", 0.0, 1.0),
    Setting("near_goal_radius", 2.0, "largest distance of a near goal from the tip, in goal "
            "tolerances in force", "", 0.0, strict=True),
)


class NearGoals(gym.Wrapper):
    """That share of episodes gets, at reset, a goal near the true tip: in a uniformly random
    direction, at a distance uniform in [0, ``near_goal_radius`` x the tolerance in force].
    The draws come from the env's generator, after the reset's own, and only when
    ``near_goal_fraction`` > 0. A goal given by ``reset(options={"goal": ...})`` is kept.

    :param env: a ``CTRReach-v0`` env (wrapped or not)
    :param near_goal_fraction: share of episodes, in [0, 1]
    :param near_goal_radius: in goal tolerances, > 0
    """

    def __init__(self, env: gym.Env,
                 near_goal_fraction: float = NEAR_GOALS["near_goal_fraction"].default,
                 near_goal_radius: float = NEAR_GOALS["near_goal_radius"].default) -> None:
        super().__init__(env)
        settings = NEAR_GOALS.check({"near_goal_fraction": near_goal_fraction,
                                     "near_goal_radius": near_goal_radius})
        self.near_goal_fraction = settings["near_goal_fraction"]
        self.near_goal_radius = settings["near_goal_radius"]

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        observation, info = self.env.reset(seed=seed, options=options)
        reach_env = self.env.unwrapped
        rng = reach_env.np_random
        if (self.near_goal_fraction == 0.0 or (options and "goal" in options)
                or rng.random() >= self.near_goal_fraction):
            return observation, info
        direction = rng.normal(size=3)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        distance = rng.uniform(0.0, self.near_goal_radius * reach_env.goal_tolerance)
        return reach_env.reset_goal(reach_env.tip + distance * direction)


def wrap(env: gym.Env, goal_sampling: dict[str, Any] | None) -> gym.Env:
    """``env`` with the wrappers that ``goal_sampling`` (settings of :data:`NEAR_GOALS`)
    turns on; unchanged for None or the defaults."""
    settings = NEAR_GOALS.check(goal_sampling or {})
    if settings["near_goal_fraction"] > 0.0:
        env = NearGoals(env, **settings)
    return env
