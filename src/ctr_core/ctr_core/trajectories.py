"""Goal paths for path following (line, circle, waypoints), in metres in the robot base frame.

The defaults lie inside the workspace of the default (Table I) robot, whose tips fill a shell
about 60-140 mm from the z axis for z between 80 and 400 mm.
"""

from __future__ import annotations

import csv
import math
from enum import Enum
from pathlib import Path

import numpy as np

DEFAULT_CIRCLE_CENTER = (0.10, 0.0, 0.25)
DEFAULT_CIRCLE_RADIUS = 0.02
DEFAULT_CIRCLE_NORMAL = (0.0, 0.0, 1.0)
DEFAULT_LINE_START = (0.09, -0.02, 0.22)
DEFAULT_LINE_END = (0.11, 0.02, 0.28)
DEFAULT_POINTS = 40


class PathKind(str, Enum):
    CIRCLE = "circle"
    LINE = "line"
    WAYPOINTS = "waypoints"


def _vector(value, name: str) -> np.ndarray:
    vector = np.asarray(value, dtype=float)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be 3 finite coordinates, got {value!r}")
    return vector


def _count(n_points: int) -> int:
    if int(n_points) != n_points or n_points < 2:
        raise ValueError(f"n_points must be an integer >= 2, got {n_points}")
    return int(n_points)


def circle(center=DEFAULT_CIRCLE_CENTER, radius: float = DEFAULT_CIRCLE_RADIUS,
           normal=DEFAULT_CIRCLE_NORMAL, n_points: int = DEFAULT_POINTS) -> np.ndarray:
    """Points on a circle, counter-clockwise about ``normal``, first point repeated not.

    :param center: circle centre (m)
    :param radius: radius (m), > 0
    :param normal: plane normal (any length)
    :param n_points: points on the circle
    :return: (n_points, 3) array
    """
    center = _vector(center, "center")
    normal = _vector(normal, "normal")
    n_points = _count(n_points)
    if not (math.isfinite(radius) and radius > 0.0):
        raise ValueError(f"radius must be positive, got {radius}")
    length = np.linalg.norm(normal)
    if length == 0.0:
        raise ValueError("normal must not be zero")
    normal = normal / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(normal, helper)
    first /= np.linalg.norm(first)
    second = np.cross(normal, first)
    angles = 2.0 * math.pi * np.arange(n_points) / n_points
    return center + radius * (np.cos(angles)[:, None] * first + np.sin(angles)[:, None] * second)


def line(start=DEFAULT_LINE_START, end=DEFAULT_LINE_END,
         n_points: int = DEFAULT_POINTS) -> np.ndarray:
    """Evenly spaced points from ``start`` to ``end`` (both included), (n_points, 3)."""
    start = _vector(start, "start")
    end = _vector(end, "end")
    fractions = np.linspace(0.0, 1.0, _count(n_points))[:, None]
    return start + fractions * (end - start)


# A cell starting with one of these that is not a number would be a formula in a spreadsheet
# (CSV injection): rejected, also in the header row, rather than skipped.
FORMULA_PREFIXES = ("=", "+", "-", "@")


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def load_waypoints(path: str | Path) -> np.ndarray:
    """Waypoints from a CSV file of ``x,y,z`` rows in metres (an optional header row).

    :raises ValueError: unreadable file, a row that is not three finite numbers, a cell that
        looks like a spreadsheet formula (``=...``, ``@...``, a non-number after ``+``/``-``),
        or < 1 row
    """
    path = Path(path)
    try:
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError) as error:  # unreadable, or not text
        raise ValueError(f"{path}: cannot read waypoints: {error}") from None
    points = []
    for number, row in enumerate(rows, start=1):
        cells = [cell.strip() for cell in row]
        if not any(cells) or cells[0].startswith("#"):
            continue
        try:
            values = [float(cell) for cell in cells]
        except ValueError:
            formula = next((cell for cell in cells if cell[:1] in FORMULA_PREFIXES
                            and not _is_number(cell)), None)
            if formula is not None:
                raise ValueError(f"{path}:{number}: cell {formula!r} looks like a spreadsheet "
                                 "formula; waypoints must be plain numbers") from None
            if number == 1 and not points:
                continue  # header
            raise ValueError(f"{path}:{number}: expected x,y,z numbers, got {row!r}") from None
        if len(values) != 3 or not all(math.isfinite(value) for value in values):
            raise ValueError(f"{path}:{number}: expected 3 finite numbers, got {row!r}")
        points.append(values)
    if not points:
        raise ValueError(f"{path}: no waypoints")
    return np.array(points)


def make_path(kind: PathKind | str, *, center=DEFAULT_CIRCLE_CENTER,
              radius: float = DEFAULT_CIRCLE_RADIUS, normal=DEFAULT_CIRCLE_NORMAL,
              start=DEFAULT_LINE_START, end=DEFAULT_LINE_END, n_points: int = DEFAULT_POINTS,
              waypoints_file: str | Path | None = None) -> np.ndarray:
    """One entry point for the path types (used by ctr-follow-path and the trajectory node)."""
    kind = PathKind(kind)
    if kind is PathKind.CIRCLE:
        return circle(center, radius, normal, n_points)
    if kind is PathKind.LINE:
        return line(start, end, n_points)
    if waypoints_file is None:
        raise ValueError("path 'waypoints' needs a waypoints_file")
    return load_waypoints(waypoints_file)


def segment_tracking_errors(goal_times: np.ndarray, goals: np.ndarray, tip_times: np.ndarray,
                            tips: np.ndarray, start_time: float = -np.inf
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tracking errors of a recorded goal stream, as :func:`follow_path` defines them: for each
    goal, the true tip at the end of its period (the last tip sample stamped at or before the
    next goal's time: in lockstep, the state that the goal's last command led to, which is
    stamped with the next goal's time).

    :param goal_times: times the goals were issued (s), not decreasing (of goals with the same
        time the last is the one in force)
    :param goals: (N, 3) goals (m)
    :param tip_times: times of the tip samples (s), increasing
    :param tips: (M, 3) true tip positions (m)
    :param start_time: goals issued before this are not counted (the approach)
    :return: (errors (m), desired (K, 3), achieved (K, 3)) of the counted goals; a goal whose
        period had not ended by the last tip sample (the last goal, and those the run stopped
        within) is not counted
    """
    goal_times = np.asarray(goal_times, dtype=float)
    tip_times = np.asarray(tip_times, dtype=float)
    goals = np.asarray(goals, dtype=float).reshape(-1, 3)
    tips = np.asarray(tips, dtype=float).reshape(-1, 3)
    if len(goal_times) != len(goals) or len(tip_times) != len(tips):
        raise ValueError("times and samples must have the same lengths")
    desired, achieved = [], []
    for index in range(len(goals) - 1):
        begin, end = goal_times[index], goal_times[index + 1]
        if begin < start_time or end == begin or len(tip_times) == 0 or tip_times[-1] < end:
            continue  # the approach; superseded by a goal of the same time (sent again); or
            # not over when the recording ended
        last = np.searchsorted(tip_times, end, side="right") - 1
        if last < 0 or tip_times[last] < begin:
            continue  # no tip sample while this goal was active
        desired.append(goals[index])
        achieved.append(tips[last])
    desired = np.array(desired).reshape(-1, 3)
    achieved = np.array(achieved).reshape(-1, 3)
    return np.linalg.norm(achieved - desired, axis=1), desired, achieved
