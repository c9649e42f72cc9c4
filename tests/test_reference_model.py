"""Tests of the independent reference solver (ctr_core.reference).

Closed forms (planar arcs) for the cases without torsional interaction, consistency checks
(variational vs finite-difference Jacobian, conserved torque, a-priori bound, degree count) and
the agreement of the two stability tests (det dr/dx > 0 and the discretised Hessian).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from ctr_core import reference as rm
from ctr_core.description import description_from_mapping, load_description

ROOT = Path(__file__).resolve().parents[1]

TABLE1 = ROOT / "src" / "ctr_core" / "ctr_core" / "robots" / "table1.yaml"


def table1():
    return load_description(TABLE1)


def table1_with(**precurvatures):
    """Table I robot with some precurvatures replaced, e.g. table1_with(tube_2=0.0)."""
    data = yaml.safe_load(TABLE1.read_text())
    for tube in data["tubes"]:
        if tube["name"] in precurvatures:
            tube["precurvature"] = precurvatures[tube["name"]]
    return description_from_mapping(data, "table1-modified")


# ------------------------------------------------------------------------------------------
# Closed form: planar, piecewise-circular backbone with curvature kappa_eff(s) in the plane
# spanned by e_z and d = Rz(alpha) (0, -1, 0).
# ------------------------------------------------------------------------------------------
def _tube_arrays(description):
    t = description.tubes
    return (
        np.array([x.precurvature for x in t]),
        np.array([x.length for x in t]),
        np.array([x.curved_length for x in t]),
        np.array([x.bending_stiffness for x in t]),
    )


def planar_closed_form(description, q, weights):
    """Tip position/rotation and bending energy when all material frames stay in one plane.

    weights[i] = +1 or -1: tube i's curvature points along +n or -n (n = (cos a, sin a, 0)),
    a = alpha_1; the torsion is zero everywhere.
    """
    kappa, length, curved, kb = _tube_arrays(description)
    beta, alpha = np.asarray(q[:3]), np.asarray(q[3:])
    ell = beta + length
    top = ell[0]
    cuts = sorted({0.0, top, *np.clip(ell, 0, top), *np.clip(ell - curved, 0, top)})
    phi = z = lateral = energy = 0.0
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b - a <= 0.0:
            continue
        m = 0.5 * (a + b)
        present = ell > m
        c = np.where(present & (m >= ell - curved), kb * kappa, 0.0)
        K = np.sum(kb[present])
        k = float(np.dot(weights, c) / K)
        L = b - a
        if k == 0.0:
            z += L * math.cos(phi)
            lateral += L * math.sin(phi)
        else:
            z += (math.sin(phi + k * L) - math.sin(phi)) / k
            lateral += (math.cos(phi) - math.cos(phi + k * L)) / k
        phi += k * L
        energy += 0.5 * L * (np.sum(c * kappa) - np.dot(weights, c) ** 2 / K)
    energy += float(np.sum(0.5 * kb * kappa**2 * np.clip(curved - ell, 0.0, curved)))
    a1 = alpha[0]
    d = np.array([math.sin(a1), -math.cos(a1), 0.0])
    position = z * np.array([0.0, 0.0, 1.0]) + lateral * d
    n = np.array([math.cos(a1), math.sin(a1), 0.0])
    N = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    bishop = np.eye(3) + math.sin(phi) * N + (1 - math.cos(phi)) * N @ N
    rz = np.array([[math.cos(a1), -math.sin(a1), 0], [math.sin(a1), math.cos(a1), 0], [0, 0, 1]])
    return position, bishop @ rz, energy


# ------------------------------------------------------------------------------------------
def test_sampled_joints_are_valid():
    d = table1()
    rng = np.random.default_rng(0)
    L = np.array([t.length for t in d.tubes])
    for _ in range(200):
        q = rm.sample_valid_joints(d, rng)
        beta = q[:3]
        ell = beta + L
        assert 0 >= beta[2] >= beta[1] >= beta[0]
        assert 0 <= ell[2] <= ell[1] <= ell[0]
        assert np.all((-np.pi <= q[3:]) & (q[3:] < np.pi))


def test_single_tube_circular_arc_table1():
    """Tubes 2 and 3 fully retracted (l_2 = l_3 = 0): tube 1 alone is a circular arc."""
    d = table1()
    kappa, length, curved, kb = _tube_arrays(d)
    for beta1, a1 in ((-0.46, 0.0), (-0.50, 1.1), (-0.45, -2.7)):
        q = np.array([beta1, -length[1], -length[2], a1, 0.4, -1.3])
        sols = rm.reference_equilibria(d, q, n_starts=6)
        assert len(sols) == 1
        s = sols[0]
        assert s.converged and np.max(np.abs(s.base_torsion)) < 1e-12
        ell1 = beta1 + length[0]
        phi = kappa[0] * min(ell1, curved[0])
        straight = ell1 - min(ell1, curved[0])
        r = 1 / kappa[0]
        # straight part, then an arc bending toward Rz(a1) (0, -1, 0)
        lateral = r * (1 - math.cos(phi))
        z = straight + r * math.sin(phi)
        expect = np.array([lateral * math.sin(a1), -lateral * math.cos(a1), z])
        np.testing.assert_allclose(s.position, expect, rtol=0, atol=1e-9)
        pos, rot, energy = planar_closed_form(d, q, np.ones(3))
        np.testing.assert_allclose(s.position, pos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.rotation, rot, rtol=0, atol=1e-9)
        assert s.energy == pytest.approx(energy, rel=1e-9, abs=1e-12)
        assert s.jacobian_det > 0
        assert rm.reference_hessian_min_eigenvalue(d, q, s, n_nodes=100) > 0


def test_alpha_zero_bends_toward_minus_y():
    d = table1()
    length = np.array([t.length for t in d.tubes])
    q = np.array([-0.45, -length[1], -length[2], 0.0, 0.0, 0.0])
    s = rm.reference_solve(d, q, np.zeros(3))
    assert s.position[1] < -1e-3 and abs(s.position[0]) < 1e-15


def test_one_curved_tube_with_straight_outer_tubes():
    """Tubes 2, 3 straight but present: no torsion, arcs of curvature k1 kappa1 / K(s)."""
    d = table1_with(tube_2=0.0, tube_3=0.0)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rm.sample_valid_joints(d, rng)
        assert np.allclose(rm.base_torsion_bound(d, q), 0.0)
        sols = rm.reference_equilibria(d, q, n_starts=4)
        assert len(sols) == 1
        s = sols[0]
        assert np.max(np.abs(s.base_torsion)) < 1e-12
        pos, rot, energy = planar_closed_form(d, q, np.array([1.0, 0.0, 0.0]))
        np.testing.assert_allclose(s.position, pos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.rotation, rot, rtol=0, atol=1e-9)
        assert s.energy == pytest.approx(energy, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("flip", [False, True])
def test_two_curved_tubes_in_one_plane(flip):
    """alpha1 = alpha2 (or alpha2 = alpha1 + pi), tube 3 straight: x = 0 is an exact solution
    and the backbone is planar with curvature (k1 kappa1 +- k2 kappa2) / K on the overlap."""
    d = table1_with(tube_3=0.0)
    rng = np.random.default_rng(11)
    for _ in range(4):
        q = rm.sample_valid_joints(d, rng)
        q[4] = q[3] + (math.pi if flip else 0.0)
        s = rm.reference_solve(d, q, np.zeros(3))
        assert s.converged and np.max(np.abs(s.base_torsion)) < 1e-12
        pos, rot, energy = planar_closed_form(d, q, np.array([1.0, -1.0 if flip else 1.0, 0.0]))
        np.testing.assert_allclose(s.position, pos, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.rotation, rot, rtol=0, atol=1e-9)
        assert s.energy == pytest.approx(energy, rel=1e-9, abs=1e-12)
        lam = rm.reference_hessian_min_eigenvalue(d, q, s, n_nodes=200)
        if not flip:
            assert s.jacobian_det > 0 and lam > 0  # aligned planes: the minimum
        else:
            # anti-aligned: stable or not, both tests must agree (unless nearly degenerate)
            if abs(lam) > 1e-4:
                assert (s.jacobian_det > 0) == (lam > 0)


def test_det_positive_is_not_sufficient_with_three_curved_tubes():
    """Counter-example for "det(dr/dx) > 0 <=> stable": three tubes with equal k_ib kappa_i,
    curved sections fully overlapping, base angles 120 degrees apart.  x = 0 is an exact
    equilibrium where W is at its maximum in both relative rotations: Morse index 2, so
    det > 0 although the equilibrium is unstable.  (Table I, whose tube 3 is almost straight,
    never shows this: see test_table1_random_configurations.)"""
    data = yaml.safe_load(TABLE1.read_text())
    for tube in data["tubes"]:
        tube.update(straight_length=0.1, curved_length=0.1)
    kb = [t.bending_stiffness for t in description_from_mapping(data).tubes]
    for tube, k in zip(data["tubes"], kb):
        tube["precurvature"] = 0.02 / k
    d = description_from_mapping(data, "symmetric")
    q = np.array([0.0, 0.0, 0.0, 0.0, 2 * math.pi / 3, -2 * math.pi / 3])
    s = rm.reference_solve(d, q, np.zeros(3))
    assert s.converged and np.max(np.abs(s.base_torsion)) < 1e-12
    lam, info = rm.reference_hessian_min_eigenvalue(d, q, s, n_nodes=200, return_details=True)
    assert s.jacobian_det > 0 and lam < 0 and info["morse_index"] == 2
    assert np.sum(np.linalg.eigvals(s.shooting_jacobian).real < 0) == 2


def test_variational_jacobian_matches_finite_differences():
    d = table1()
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = rm.sample_valid_joints(d, rng)
        x = rng.uniform(-1, 1, 3) * rm.base_torsion_bound(d, q)
        jv = rm.reference_shooting_jacobian(d, q, x)
        jf = rm.reference_fd_jacobian(d, q, x, step=1e-4)
        np.testing.assert_allclose(jv, jf, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(jv))))


def test_hessian_mesh_convergence_and_energy():
    d = table1()
    rng = np.random.default_rng(5)
    q = rm.sample_valid_joints(d, rng)
    s = rm.reference_solve(d, q, np.zeros(3))
    assert s.converged
    lam1, info1 = rm.reference_hessian_min_eigenvalue(d, q, s, n_nodes=150, return_details=True)
    lam2, info2 = rm.reference_hessian_min_eigenvalue(d, q, s, n_nodes=300, return_details=True)
    assert info2["gradient_inf"] < 1e-12
    # O(h^2) discretisation: energy and eigenvalue converge toward the ODE values
    e1, e2 = abs(info1["energy"] - s.energy), abs(info2["energy"] - s.energy)
    assert e2 < 1e-5 * abs(s.energy) and e2 < 0.5 * e1 + 1e-14
    assert abs(lam1 - lam2) < 0.05 * abs(lam2) + 1e-6


# ------------------------------------------------------------------------------------------
def test_python_and_compiled_kernels_agree():
    d = table1()
    rng = np.random.default_rng(9)
    q = rm.sample_valid_joints(d, rng)
    x = rng.uniform(-1, 1, 3) * rm.base_torsion_bound(d, q)
    rob = rm._robot(d)
    a = rm._integrate(rob, q, x, variational=True, full=True)
    b = rm._integrate(rob, q, x, variational=True, full=True, kernel=rm._rhs_kernel)
    for key in ("residual", "jacobian", "position", "rotation"):
        np.testing.assert_allclose(a[key], b[key], rtol=0, atol=1e-13)
    assert a["energy"] == pytest.approx(b["energy"], rel=1e-12)


def test_table1_random_configurations():
    """20 random configurations: every equilibrium found is a genuine root, satisfies the
    conserved torque and the a-priori bound; det(dr/dx) > 0 agrees with the Hessian test."""
    d = table1()
    kt = np.array([t.torsional_stiffness for t in d.tubes])
    rng = np.random.default_rng(20240613)
    n_conf = 20
    disagreements = []
    t_solve = t_eq = 0.0
    counts = []
    for k in range(n_conf):
        q = rm.sample_valid_joints(d, rng)
        t0 = time.perf_counter()
        rm.reference_solve(d, q, np.zeros(3))
        t_solve += time.perf_counter() - t0
        t0 = time.perf_counter()
        # few starts, topped up while the degree count says a solution is missing
        sols = rm.reference_equilibria(d, q, n_starts=8, seed=k, max_starts=64)
        t_eq += time.perf_counter() - t0
        assert len(sols) >= 1
        bound = rm.base_torsion_bound(d, q)
        n_stable = 0
        for s in sols:
            assert s.converged and s.residual_norm <= 1e-10
            assert abs(np.dot(kt, s.base_torsion)) <= 1e-9 * np.max(kt)
            assert np.all(np.abs(s.base_torsion) <= bound * (1 + 1e-9) + 1e-9)
            lam, info = rm.reference_hessian_min_eigenvalue(d, q, s, n_nodes=150,
                                                            return_details=True)
            n_stable += lam > 0
            # Morse index parity: sign det(dr/dx) = (-1)^(number of negative eigenvalues)
            assert np.sign(s.jacobian_det) == (-1) ** info["morse_index"]
            if (s.jacobian_det > 0) != (lam > 0):
                disagreements.append((k, q, s.base_torsion, s.jacobian_det, lam))
        energies = [s.energy for s in sols]
        assert energies == sorted(energies)
        # the lowest-energy equilibrium is a minimum
        assert sols[0].jacobian_det > 0
        tips = np.array([s.position for s in sols])
        spread = 1e3 * np.max(np.linalg.norm(tips[:, None] - tips[None], axis=-1))
        counts.append((len(sols), int(n_stable), rm.equilibrium_degree(sols), round(spread, 1)))
    print(f"\nreference_solve {t_solve / n_conf:.3f} s, reference_equilibria(8..64 starts) "
          f"{t_eq / n_conf:.3f} s per call")
    print("(distinct, stable, sum sign det, tip spread mm) per configuration:", counts)
    print("det/Hessian disagreements:", disagreements)
    assert not disagreements
    # Brouwer degree of r on the a-priori box is +1 (the top-up runs until it is)
    assert all(c[2] == 1 for c in counts)
