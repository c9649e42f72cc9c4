"""The concentric tube robot: joint space and forward kinematics with equilibrium selection.

Conventions (tested in ``tests/test_kinematics.py``):

* joints ``q = (beta_1, beta_2, beta_3, alpha_1, alpha_2, alpha_3)``, tube 1 innermost, metres and
  radians (the order of the paper's eq. 6); ``beta_i <= 0`` is the translation of tube i's base
  behind the constraint point, ``alpha_i`` its base rotation, right-handed about +z;
* the base (constraint point) is the origin and tubes leave it along +z;
* each tube's precurvature is ``(kappa_i, 0, 0)`` in its material frame, so a single curved tube
  at ``alpha = 0`` bends toward -y;
* the reported tip ``rotation`` is tube 1's material frame at its distal end.

The load-free model generally has several equilibria for the same joints (the robot is
multistable). Which one a call returns:

* ``forward(q)`` (stateless) returns the **minimum-energy** equilibrium among all that a global
  scan finds (``equilibria(q)`` lists them, lowest energy first);
* ``forward(q, warm_start=x)`` follows the branch of the base torsions ``x`` (quasi-static
  continuation): Newton's method from ``x`` is accepted only while it behaves as a corrector
  on that branch (every iterate elastically stable, no step beyond the step limit, the residual
  at least halving per iteration). When the branch has folded away or lost stability the robot
  **snaps** to the minimum-energy equilibrium and the result has ``snapped=True``.

Elastic stability: an equilibrium is reported ``stable`` when det(d u_z(tube ends) / d u_z(0))
of the shooting map is positive. By the symplectic (Wronskian) identity of the Jacobi equation
its sign is that of the end-condition Jacobi matrix at the base times the transmission-spring
term, so a negative value proves instability (Ha et al. 2015; Gilbert et al. 2016); the sign
is (-1)^(Morse index). det > 0 is therefore exact as long as no equilibrium has two unstable
directions: true for the Table I robot (its outer tube is almost straight; the tests check the
criterion against the eigenvalues of an independently discretised energy Hessian), not for
every robot (three strongly curved, fully overlapping tubes can have index 2 and det > 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from ctr_core import _solver
from ctr_core.description import RobotDescription, load_description

N_JOINTS = 6


class InvalidJointsError(ValueError):
    """Joints outside the valid joint space (eqs. 3-4), of the wrong shape, or not finite."""


@dataclass(frozen=True, eq=False)
class ForwardResult:
    """One equilibrium of the robot for given joints.

    :param joints: the joints solved for (6,)
    :param position: tip position (m), NaN when not converged
    :param rotation: tip rotation (tube 1's material frame), NaN when not converged
    :param base_torsion: base torsions u_z(0) (rad/m); pass back as ``warm_start``
    :param converged: the free-end residual met the tolerance
    :param residual: max-norm of the free-end torsion residual (rad/m)
    :param energy: stored elastic energy (J), transmissions behind the base included
    :param stable: elastically stable (positive shooting-Jacobian determinant)
    :param snapped: a warm start was given and its branch could not be followed
    :param shooting_det: det of d u_z(tube ends) / d u_z(0)
    """

    joints: np.ndarray
    position: np.ndarray
    rotation: np.ndarray
    base_torsion: np.ndarray
    converged: bool
    residual: float
    energy: float
    stable: bool
    snapped: bool
    shooting_det: float
    _robot: "Robot" = field(repr=False)

    @cached_property
    def backbone(self) -> np.ndarray:
        """Backbone points from the base to the tip (N x 3, m), computed on first access."""
        if not self.converged:
            return np.full((1, 3), np.nan)
        return self._robot._backbone_points(self.joints, self.base_torsion)

    def tube_backbones(self) -> list[np.ndarray]:
        """The backbone of each tube's exposed part, tube 1 (innermost) first: the points of
        :attr:`backbone` from the base to arc length ``beta_i + L_i`` (where tube i ends),
        the end point interpolated. Each entry is (M_i x 3, m)."""
        points = self.backbone
        if not self.converged:
            return [points.copy() for _ in range(3)]
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0),
                                                              axis=1))])
        tubes = []
        for end in self.joints[:3] + self._robot.lengths:
            inside = arc < end
            last = int(np.count_nonzero(inside))
            if last >= len(arc):
                tubes.append(points.copy())
                continue
            fraction = (end - arc[last - 1]) / max(arc[last] - arc[last - 1], 1e-12)
            tip = points[last - 1] + fraction * (points[last] - points[last - 1])
            tubes.append(np.vstack([points[:last], tip]))
        return tubes


@dataclass(frozen=True)
class BatchResult:
    """Forward kinematics of many configurations; arrays indexed like the input rows."""

    position: np.ndarray
    rotation: np.ndarray
    base_torsion: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    energy: np.ndarray
    stable: np.ndarray
    snapped: np.ndarray


class Robot:
    """A three-tube concentric tube robot: joint space and forward kinematics.

    :param description: the tubes (default: the paper's Table I robot)
    :param max_step: RK4 step where curved tubes interact (m)
    :param tolerance: free-end torsion residual accepted as converged (rad/m)
    :param max_iterations: Newton iterations per solve
    :param grid_phase: spacing of the global scan, in radians of tube twist
    :param max_phase_step: largest change of any tube's total twist per Newton step (rad)
    :param sample_step: spacing of backbone points on closed-form sections (m)
    """

    def __init__(
        self,
        description: RobotDescription | None = None,
        *,
        max_step: float = 5e-3,
        tolerance: float = 1e-10,
        max_iterations: int = 30,
        grid_phase: float = 0.35,
        max_phase_step: float = 0.5,
        sample_step: float = 2e-3,
    ) -> None:
        self.description = description if description is not None else load_description()
        lengths = self.description.array("length")
        for name, value in (("max_step", max_step), ("tolerance", tolerance),
                            ("grid_phase", grid_phase), ("max_phase_step", max_phase_step),
                            ("sample_step", sample_step)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations}")
        self.lengths = lengths
        self._arrays = np.ascontiguousarray([
            lengths,
            self.description.array("curved_length"),
            self.description.array("precurvature"),
            self.description.array("bending_stiffness"),
            self.description.array("torsional_stiffness"),
        ])
        self._numeric = (float(max_step), float(tolerance), int(max_iterations),
                         float(grid_phase))
        self.max_phase_step = float(max_phase_step)
        self.sample_step = float(sample_step)

    # Joint space ----------------------------------------------------------------------------

    @property
    def home_joints(self) -> np.ndarray:
        """Full extension: every tube's base at the constraint point, no rotation."""
        return np.zeros(N_JOINTS)

    def _as_joints(self, q: np.ndarray | list[float]) -> np.ndarray:
        joints = np.asarray(q, dtype=float)
        if joints.shape != (N_JOINTS,):
            raise InvalidJointsError(f"joints must have shape (6,), got {joints.shape}")
        return joints

    def is_valid(self, q: np.ndarray | list[float], tolerance: float = 1e-9) -> bool:
        """Whether q is six finite joints satisfying eqs. 3-4 (to ``tolerance`` metres)."""
        try:
            joints = self._as_joints(q)
        except (InvalidJointsError, TypeError, ValueError):
            return False
        return _solver.joints_valid(joints, self.lengths, tolerance)

    def clip(self, q: np.ndarray | list[float]) -> np.ndarray:
        """Nearest valid configuration: extensions projected onto eqs. 3-4 (Euclidean), rotations
        wrapped to [-pi, pi).

        :raises InvalidJointsError: wrong shape or non-finite values (nothing to clip to)
        """
        joints = self._as_joints(q)
        if not np.all(np.isfinite(joints)):
            raise InvalidJointsError(f"joints must be finite, got {joints.tolist()}")
        return _solver.clip_joints(joints, self.lengths)

    # The bounds of eqs. 3-4 as the box of the relative extensions (beta_3, beta_3 - beta_2,
    # beta_2 - beta_1): (name, coordinate, lower or upper end).
    EXTENSION_LIMITS = (("outer tube fully extended (beta_3 = 0)", 0, "upper"),
                        ("outer tube fully retracted (beta_3 = -L_3)", 0, "lower"),
                        ("middle base at the outer base (beta_2 = beta_3)", 1, "lower"),
                        ("middle tube end at the outer end (L_2 + beta_2 = L_3 + beta_3)", 1,
                         "upper"),
                        ("inner base at the middle base (beta_1 = beta_2)", 2, "lower"),
                        ("inner tube end at the middle end (L_1 + beta_1 = L_2 + beta_2)", 2,
                         "upper"))

    def extension_limits_at(self, q: np.ndarray | list[float],
                            tolerance: float = 1e-4) -> list[str]:
        """The bounds of eqs. 3-4 that ``q`` lies on (within ``tolerance`` m), by name; there a
        step outward is clipped away (:meth:`clip`).

        :raises InvalidJointsError: wrong shape
        """
        joints = self._as_joints(q)
        lengths = self.lengths
        gaps = (joints[2], joints[2] - joints[1], joints[1] - joints[0])
        bounds = ((-lengths[2], 0.0), (0.0, lengths[1] - lengths[2]),
                  (0.0, lengths[0] - lengths[1]))
        return [name for name, index, end in self.EXTENSION_LIMITS
                if abs(gaps[index] - bounds[index][end == "upper"]) <= tolerance]

    def sample_joints(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform sample of the valid joint space (the valid extensions form a box in the
        relative coordinates of eq. 12, a volume-preserving map of the absolute ones)."""
        lengths = self.lengths
        outer = rng.uniform(-lengths[2], 0.0)
        middle_gap = rng.uniform(0.0, lengths[1] - lengths[2])
        inner_gap = rng.uniform(0.0, lengths[0] - lengths[1])
        beta_3 = outer
        beta_2 = beta_3 - middle_gap
        beta_1 = beta_2 - inner_gap
        alpha = rng.uniform(-math.pi, math.pi, size=3)
        return np.array([beta_1, beta_2, beta_3, *alpha])

    def sample_tip(self, rng: np.random.Generator, min_z: float = -math.inf) -> ForwardResult:
        """The minimum-energy equilibrium of uniformly sampled valid joints: a goal the robot
        can reach (resampled until it converges and its tip has z > ``min_z``, m)."""
        while True:
            result = self.forward(self.sample_joints(rng))
            if result.converged and result.position[2] > min_z:
                return result

    def _checked(self, q: np.ndarray | list[float]) -> np.ndarray:
        joints = self._as_joints(q)
        if not self.is_valid(joints):
            raise InvalidJointsError(
                f"joints {joints.tolist()} violate eqs. 3-4 (0 >= beta_3 >= beta_2 >= beta_1,"
                " 0 <= L_3 + beta_3 <= L_2 + beta_2 <= L_1 + beta_1) or are not finite;"
                " use Robot.clip() for the nearest valid configuration"
            )
        return joints

    # Kinematics -----------------------------------------------------------------------------

    def forward(
        self, q: np.ndarray | list[float], warm_start: np.ndarray | None = None
    ) -> ForwardResult:
        """Forward kinematics.

        :param q: joints (beta_1..3 m, alpha_1..3 rad); must be valid (see :meth:`clip`)
        :param warm_start: base torsions of the previous equilibrium to continue from; None for
            the stateless minimum-energy equilibrium
        :return: the equilibrium; ``converged=False`` (NaN pose) if none was found
        :raises InvalidJointsError: q invalid
        """
        joints = self._checked(q)
        use_warm = warm_start is not None
        x0 = np.zeros(3)
        if use_warm:
            x0 = np.asarray(warm_start, dtype=float)
            if x0.shape != (3,) or not np.all(np.isfinite(x0)):
                raise ValueError(f"warm_start must be 3 finite base torsions, got {warm_start!r}")
        x, converged, residual, det, energy, snapped, position, rotation = _solver.solve(
            joints, x0, use_warm, self._arrays, *self._numeric, self.max_phase_step
        )
        return self._result(joints, x, converged, residual, det, energy, snapped, position,
                            rotation)

    def move(self, start: ForwardResult, increment: np.ndarray,
             substeps: int = 1) -> tuple[ForwardResult, bool]:
        """Apply a joint increment ``substeps`` times from the equilibrium ``start``, each time
        clipped to the valid joints and solved by continuation (one compiled call).

        :param start: a converged equilibrium (its joints and base torsions)
        :param increment: joint increment per substep (m, rad)
        :param substeps: how many times to apply it (>= 1)
        :return: (the equilibrium after the last substep the model could solve, with
            ``snapped`` if any substep snapped; whether every substep was solved)
        """
        step = np.asarray(increment, dtype=float)
        if step.shape != (N_JOINTS,) or not np.all(np.isfinite(step)):
            raise InvalidJointsError(f"increment must be 6 finite numbers, got {increment!r}")
        if not start.converged:
            raise ValueError("start must be a converged equilibrium")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps}")
        joints, x, completed, residual, det, energy, snapped, position, rotation = _solver.walk(
            start.joints, step, int(substeps), start.base_torsion, self._arrays,
            *self._numeric, self.max_phase_step,
        )
        if not np.isfinite(position).all():
            return start, False  # not even the first substep could be solved
        result = self._result(joints, x, True, residual, det, energy, snapped, position,
                              rotation)
        return result, bool(completed)

    def _result(self, joints, x, converged, residual, det, energy, snapped, position, rotation):
        return ForwardResult(
            joints=joints, position=position, rotation=rotation, base_torsion=x,
            converged=bool(converged), residual=float(residual), energy=float(energy),
            stable=bool(converged and det > 0.0), snapped=bool(snapped),
            shooting_det=float(det), _robot=self,
        )

    def warm_up(self) -> None:
        """Load (or compile) the solver's kernels now, so that the first real call is as fast
        as the later ones (a node calls this before it starts taking commands)."""
        state = self.forward(self.home_joints)
        self.forward(self.home_joints, state.base_torsion)
        self.move(state, np.zeros(N_JOINTS), 2)
        state.tube_backbones()

    def equilibria(self, q: np.ndarray | list[float]) -> list[ForwardResult]:
        """Every equilibrium the global scan finds for q, lowest energy first."""
        joints = self._checked(q)
        max_step, tolerance, max_iterations, grid_phase = self._numeric
        count, roots, residuals, dets, energies = _solver.find_equilibria(
            joints, self._arrays, max_step, tolerance, max_iterations, grid_phase, 16
        )
        results = []
        for r in np.argsort(energies[:count]):
            position, rotation, _, _ = _solver.shape(
                roots[r], joints, self._arrays, max_step, 1.0, False
            )
            results.append(self._result(joints, roots[r].copy(), True, residuals[r], dets[r],
                                        energies[r], False, position, rotation))
        return results

    def forward_batch(
        self, joints: np.ndarray, warm_start: np.ndarray | None = None
    ) -> BatchResult:
        """Forward kinematics of many configurations (rows of ``joints``, N x 6).

        :param warm_start: N x 3 base torsions to continue from, or None (minimum energy)
        :raises InvalidJointsError: a row is invalid (its index is named)
        """
        rows = np.asarray(joints, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != N_JOINTS:
            raise InvalidJointsError(f"joints must have shape (N, 6), got {rows.shape}")
        for index, row in enumerate(rows):
            if not self.is_valid(row):
                raise InvalidJointsError(f"row {index} is not a valid configuration: {row}")
        use_warm = warm_start is not None
        warm = np.zeros((rows.shape[0], 3))
        if use_warm:
            warm = np.asarray(warm_start, dtype=float)
            if warm.shape != (rows.shape[0], 3) or not np.all(np.isfinite(warm)):
                raise ValueError(f"warm_start must be finite with shape {(rows.shape[0], 3)}")
        x, converged, residual, det, energy, snapped, position, rotation = _solver.solve_batch(
            np.ascontiguousarray(rows), np.ascontiguousarray(warm), use_warm, self._arrays,
            *self._numeric, self.max_phase_step,
        )
        return BatchResult(position=position, rotation=rotation, base_torsion=x,
                           converged=converged, residual=residual, energy=energy,
                           stable=converged & (det > 0.0), snapped=snapped)

    def _backbone_points(self, joints: np.ndarray, base_torsion: np.ndarray) -> np.ndarray:
        max_step = self._numeric[0]
        _, _, points, _ = _solver.shape(
            base_torsion, joints, self._arrays, max_step, self.sample_step, True
        )
        return points


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def load_robot(path: str | Path | None = None, **solver_kwargs: float) -> Robot:
    """Load a robot description YAML (default: the paper's Table I robot) as a :class:`Robot`.

    :param path: YAML file, or None for the shipped Table I robot
    :param solver_kwargs: numerical settings passed to :class:`Robot`
    :raises ctr_core.description.RobotDescriptionError: invalid file, naming tube and field
    """
    return Robot(load_description(path), **solver_kwargs)
