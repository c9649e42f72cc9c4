"""Model non-convergence (issue item 4), in ``ctr_core.simulation.SimulatedRobot`` (what the sim
node steps with): a command the model cannot solve leaves the last valid state, is counted in
``failed_solves`` (the counter the sim node publishes on /diagnostics and warns about), and the
robot moves again once the model can solve.

The sim node itself is not driven into non-convergence here: with the Table I robot no solve
has been seen to fail (continuation that loses its branch snaps to the global scan's
equilibrium instead; the benchmark's 20,000-step random walk and the command floods of these
tests have no failed solve), and the node has no solver setting that could degrade the model
without a test-only hook."""

from __future__ import annotations

import math

import numpy as np

import ctr_core
from ctr_core.robot import Robot
from ctr_core.simulation import SimulatedRobot, StepLimits

DELTA = np.array([-4e-3, -3e-3, -2e-3, 0.3, -0.2, 0.1])  # within the bounds of one step


def _unsolvable(robot: Robot) -> Robot:
    """The same tubes with a solver that cannot meet its tolerance: one Newton iteration to a
    free-end residual of 1e-300 rad/m."""
    return Robot(robot.description, max_iterations=1, tolerance=1e-300)


def test_unsolvable_step_keeps_the_last_valid_state() -> None:
    robot = ctr_core.load_robot()
    limits = StepLimits(1e-3, math.radians(5.0), 10)
    sim = SimulatedRobot(robot, limits)
    sim.apply_delta(DELTA)  # away from full extension, where curved tubes interact
    assert sim.failed_solves == 0
    before = sim.state
    assert before.converged and robot.is_valid(before.joints, tolerance=1e-12)

    # The degraded model really fails at the next configuration (not a vacuous test).
    broken = _unsolvable(robot)
    target = robot.clip(before.joints + DELTA / limits.substeps)
    assert not broken.forward(target, warm_start=before.base_torsion).converged
    assert not broken.forward(target).converged

    sim.robot = broken
    for count in (1, 2, 3):
        outcome = sim.apply_delta(DELTA)
        assert not outcome.converged and not outcome.snapped and not outcome.limited
        assert sim.failed_solves == count and sim.rejected_commands == 0
        state = sim.state
        np.testing.assert_array_equal(state.joints, before.joints)
        np.testing.assert_array_equal(state.position, before.position)
        np.testing.assert_array_equal(state.base_torsion, before.base_torsion)
        assert np.all(np.isfinite(state.position))
        # Still a valid equilibrium of the real model: its residual is at the tolerance.
        check = robot.forward(state.joints, warm_start=state.base_torsion)
        assert check.converged and robot.is_valid(state.joints, tolerance=1e-12)
        np.testing.assert_allclose(check.position, state.position, atol=1e-9)
        joints, tip = sim.measure(np.random.default_rng(0))
        np.testing.assert_array_equal(tip, before.position)

    # The model restored, the same command moves the robot again, as a fresh sim would.
    sim.robot = robot
    outcome = sim.apply_delta(DELTA)
    assert outcome.converged and sim.failed_solves == 3
    assert np.linalg.norm(sim.state.position - before.position) > 1e-4
    replay = SimulatedRobot(robot, limits)
    replay.apply_delta(DELTA)
    replay.apply_delta(DELTA)
    np.testing.assert_allclose(sim.state.position, replay.state.position, atol=1e-12)
