"""Path generators shared by ctr-follow-path and the trajectory node."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ctr_core
from ctr_core import trajectories


def test_circle_lies_on_the_requested_circle() -> None:
    center = np.array([0.1, -0.02, 0.3])
    normal = np.array([1.0, 1.0, 2.0])
    points = trajectories.circle(center, 0.015, normal, 24)
    assert points.shape == (24, 3)
    np.testing.assert_allclose(np.linalg.norm(points - center, axis=1), 0.015, atol=1e-15)
    np.testing.assert_allclose((points - center) @ (normal / np.linalg.norm(normal)), 0.0,
                               atol=1e-15)
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    np.testing.assert_allclose(steps, steps[0], rtol=1e-9)
    # Counter-clockwise about the normal.
    turn = np.cross(points[0] - center, points[1] - center)
    assert turn @ normal > 0


def test_line_is_evenly_spaced_between_the_ends() -> None:
    points = trajectories.line([0.0, 0.0, 0.2], [0.02, 0.0, 0.25], 11)
    np.testing.assert_allclose(points[0], [0.0, 0.0, 0.2])
    np.testing.assert_allclose(points[-1], [0.02, 0.0, 0.25])
    np.testing.assert_allclose(np.diff(points, axis=0),
                               np.tile((points[-1] - points[0]) / 10, (10, 1)), atol=1e-15)


def test_bad_path_arguments() -> None:
    with pytest.raises(ValueError, match="radius"):
        trajectories.circle(radius=-1.0)
    with pytest.raises(ValueError, match="normal"):
        trajectories.circle(normal=[0, 0, 0])
    with pytest.raises(ValueError, match="n_points"):
        trajectories.line(n_points=1)
    with pytest.raises(ValueError, match="center"):
        trajectories.circle(center=[0, float("nan"), 0])
    with pytest.raises(ValueError):
        trajectories.make_path("spiral")
    with pytest.raises(ValueError, match="waypoints_file"):
        trajectories.make_path("waypoints")


def test_waypoints_csv(tmp_path: Path) -> None:
    good = tmp_path / "good.csv"
    good.write_text("x,y,z\n0.1,0,0.2\n# comment\n\n0.11, 0.01, 0.21\n")
    np.testing.assert_allclose(trajectories.load_waypoints(good),
                               [[0.1, 0, 0.2], [0.11, 0.01, 0.21]])
    bad = tmp_path / "bad.csv"
    bad.write_text("0.1,0,0.2\n0.1,zero,0.2\n")
    with pytest.raises(ValueError, match="bad.csv:2"):
        trajectories.load_waypoints(bad)
    short = tmp_path / "short.csv"
    short.write_text("0.1,0\n")
    with pytest.raises(ValueError, match="3 finite numbers"):
        trajectories.load_waypoints(short)
    with pytest.raises(ValueError, match="cannot read"):
        trajectories.load_waypoints(tmp_path / "none.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("x,y,z\n")
    with pytest.raises(ValueError, match="no waypoints"):
        trajectories.load_waypoints(empty)


def test_default_paths_are_reachable() -> None:
    from scipy.optimize import least_squares

    robot = ctr_core.load_robot()
    lengths = robot.lengths
    rng = np.random.default_rng(0)
    samples = np.array([robot.sample_joints(rng) for _ in range(3000)])
    tips = robot.forward_batch(samples).position
    # The valid extensions are a box in relative coordinates (eq. 12).
    lower = np.array([-lengths[2], 0.0, 0.0, -10.0, -10.0, -10.0])
    upper = np.array([0.0, lengths[1] - lengths[2], lengths[0] - lengths[1], 10.0, 10.0, 10.0])

    def joints(z: np.ndarray) -> np.ndarray:
        return np.array([z[0] - z[1] - z[2], z[0] - z[1], z[0], *z[3:]])

    for points in (trajectories.circle(), trajectories.line()):
        for point in points[::4]:
            start = samples[np.argmin(np.linalg.norm(tips - point, axis=1))]
            z0 = np.array([start[2], start[2] - start[1], start[1] - start[0], *start[3:]])
            fit = least_squares(lambda z: robot.forward(joints(z)).position - point,
                                np.clip(z0, lower, upper), bounds=(lower, upper),
                                diff_step=1e-6, xtol=1e-12, ftol=1e-12)
            assert np.linalg.norm(fit.fun) < 1e-4, f"{point} not reached ({fit.fun})"


def test_segment_errors_take_the_state_at_the_next_goal_and_skip_unfinished_goals() -> None:
    """Lockstep timing: goal i in force from its stamp; the state stamped with the next goal's
    time is the one its last command led to. A goal sent again with the same stamp supersedes
    the first; a goal still running when the recording ends is not counted."""
    from ctr_core.trajectories import segment_tracking_errors

    goal_times = np.array([0.0, 0.0, 1.0, 2.0, 3.0])
    goals = np.array([[9.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0], [4.0, 0, 0]])
    tip_times = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
    tips = np.array([[0.0, 0, 0], [0.5, 0, 0], [0.9, 0, 0], [1.5, 0, 0], [2.2, 0, 0],
                     [2.6, 0, 0]])
    errors, desired, achieved = segment_tracking_errors(goal_times, goals, tip_times, tips)
    np.testing.assert_array_equal(desired, goals[1:3])  # goal 3 (until 3.0) unfinished
    np.testing.assert_array_equal(achieved, tips[[2, 4]])
    np.testing.assert_allclose(errors, [0.1, 0.2])
