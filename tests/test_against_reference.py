"""The fast solver against the slow, independent SciPy reference (tests/reference_model.py)."""

from __future__ import annotations

import numpy as np
import pytest

import ctr_core
from ctr_core.reference import (
    reference_equilibria,
    reference_hessian_min_eigenvalue,
    reference_solve,
)


@pytest.fixture(scope="module")
def robot() -> ctr_core.Robot:
    return ctr_core.load_robot()


def test_tip_agrees_with_reference_to_a_micrometre(robot: ctr_core.Robot) -> None:
    rng = np.random.default_rng(2024)
    errors = []
    for _ in range(200):
        q = robot.sample_joints(rng)
        fast = robot.forward(q)
        assert fast.converged and fast.residual <= 1e-9
        reference = reference_solve(robot.description, q, fast.base_torsion)
        assert reference.converged
        np.testing.assert_allclose(reference.base_torsion, fast.base_torsion, atol=1e-6)
        errors.append(np.linalg.norm(reference.position - fast.position))
        np.testing.assert_allclose(reference.rotation, fast.rotation, atol=1e-6)
        assert fast.energy == pytest.approx(reference.energy, rel=1e-6, abs=1e-12)
    errors = np.array(errors)
    assert errors.max() <= 1e-6, f"max tip error {errors.max() * 1e6:.3f} um"


def test_scan_finds_every_equilibrium_of_the_brute_force_search(robot: ctr_core.Robot) -> None:
    rng = np.random.default_rng(7)
    for _ in range(12):
        q = robot.sample_joints(rng)
        reference = [s for s in reference_equilibria(robot.description, q, n_starts=40,
                                                     max_starts=160) if s.converged]
        found = robot.equilibria(q)
        assert reference, f"reference found nothing at {q.tolist()}"
        for solution in reference:
            distances = [np.max(np.abs(result.base_torsion - solution.base_torsion))
                         for result in found]
            assert min(distances) < 1e-4, (
                f"equilibrium x={solution.base_torsion} (energy {solution.energy:.3e} J,"
                f" det {solution.jacobian_det:.3g}) missed at q={q.tolist()}"
            )
        # Minimum energy: the stateless forward picks the brute-force minimum.
        best = min((s for s in reference if s.jacobian_det > 0), key=lambda s: s.energy)
        stateless = robot.forward(q)
        assert np.linalg.norm(stateless.position - best.position) <= 1e-6
        assert stateless.energy == pytest.approx(best.energy, rel=1e-6)


def test_found_equilibria_have_degree_one(robot: ctr_core.Robot) -> None:
    # The shooting map's equilibria carry signs sign(det); a complete set sums to +1.
    rng = np.random.default_rng(11)
    for _ in range(150):
        q = robot.sample_joints(rng)
        degree = sum(int(np.sign(result.shooting_det)) for result in robot.equilibria(q))
        assert degree == 1, f"incomplete equilibrium set at q={q.tolist()}"


def test_stability_criterion_matches_discretised_energy_hessian(robot: ctr_core.Robot) -> None:
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 16:
        q = robot.sample_joints(rng)
        for result in robot.equilibria(q)[:3]:
            solution = reference_solve(robot.description, q, result.base_torsion)
            eigenvalue = reference_hessian_min_eigenvalue(robot.description, q, solution)
            assert (eigenvalue > 0) == result.stable, (
                f"det {result.shooting_det:.3g} but Hessian eigenvalue {eigenvalue:.3g} at"
                f" q={q.tolist()}, x={result.base_torsion}"
            )
            checked += 1
