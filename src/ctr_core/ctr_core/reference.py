"""Independent, slow, high-accuracy reference solver for three-tube CTR kinematics.

Used by the tests and ``benchmarks/bench_kinematics.py`` to verify the fast solver.  It
deliberately shares no code with the rest of ``ctr_core``: it only reads tube attributes from
a description object (anything with a ``tubes`` sequence whose items have ``precurvature``,
``straight_length``, ``curved_length``, ``length``, ``bending_stiffness`` and
``torsional_stiffness``).

Model (load free, torsionally compliant, geometrically exact; Rucker 2010 / Dupont 2010)
------------------------------------------------------------------------------------------
Joints ``q = (beta1, beta2, beta3, alpha1, alpha2, alpha3)``; tube ``i`` occupies arc length
``s in [beta_i, l_i]`` with ``l_i = beta_i + L_i``; the constraint point (base) is ``s = 0``.
For ``s >= 0`` and the tubes present there (``l_i > s``), with ``c_i = k_ib kappa_i(s)`` and
``K = sum_present k_jb``::

    theta_i' = u_i
    k_it u_i' = -(c_i / K) sum_j c_j sin(theta_j - theta_i)

    theta_i(0) = alpha_i - beta_i x_i,  u_i(0) = x_i        (straight transmission behind s=0)
    r_i = u_i(l_i)  (free end), r_i = x_i when l_i = 0.

Backbone (Bishop frame): ``R' = R [u_b]x``, ``p' = R e_z``, ``u_b = (1/K) sum c_j (cos, sin)``.

Every solution satisfies the a-priori bound (``|sin| <= 1`` in the torsion equation and
``x_i = -int_0^{l_i} u_i' ds``)::

    |x_i| <= b_i = int_0^{l_i} c_i / (K k_it) * sum_{j != i, present} c_j ds,

which :func:`base_torsion_bound` evaluates exactly; the multi-start search covers that box.
Because the bound shrinks when the precurvatures are scaled down, the Brouwer degree of
``x -> r(x)`` on the box equals that of the identity: for non-degenerate solutions
``#(det dr/dx > 0) - #(det dr/dx < 0) = 1``, a completeness check on the search (necessary,
not sufficient: a missed pair of opposite signs goes unnoticed).

Stability: :func:`reference_hessian_min_eigenvalue` discretises the energy in theta alone and
returns the smallest Hessian eigenvalue; its Morse index m satisfies sign(det dr/dx) = (-1)^m.
So det > 0 <=> stable only while no equilibrium has index >= 2: true on every Table I
configuration examined (tube 3 is nearly straight), false in general for three curved tubes
(see test_det_positive_is_not_sufficient_with_three_curved_tubes).

Cost (2-core machine): one shooting integration with the variational equations ~3-4 ms,
reference_solve ~0.06 s, reference_equilibria ~0.1 s per start, Hessian test ~0.1 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import eig_banded
from scipy.optimize import root
from scipy.sparse import coo_matrix
from scipy.sparse.linalg import spsolve

RTOL = 1e-12
ATOL = 1e-14
RESIDUAL_TOL = 1e-10
DEDUP_TOL = 1e-6
_MERGE = 1e-13  # breakpoints closer than this (m) are merged


# --------------------------------------------------------------------------------------------
# Robot data and segmentation
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Robot:
    kappa: np.ndarray  # precurvature (1/m)
    length: np.ndarray  # overall length L_i
    curved: np.ndarray  # curved length Lc_i
    kb: np.ndarray  # E I
    kt: np.ndarray  # G J


def _robot(description) -> _Robot:
    tubes = list(description.tubes)
    if len(tubes) != 3:
        raise ValueError("the reference model is written for exactly three tubes")

    def arr(name):
        return np.array([float(getattr(t, name)) for t in tubes])

    return _Robot(
        kappa=arr("precurvature"),
        length=arr("length"),
        curved=arr("curved_length"),
        kb=arr("bending_stiffness"),
        kt=arr("torsional_stiffness"),
    )


@dataclass(frozen=True)
class _Segment:
    a: float
    b: float
    present: np.ndarray  # bool (3,)
    c: np.ndarray  # k_ib kappa_i(s) on the segment, 0 where absent or straight
    K: float  # sum of k_jb over present tubes
    ends: tuple  # tubes whose distal end is s = b


def _split_q(q):
    q = np.asarray(q, dtype=float).reshape(6)
    return q[:3].copy(), q[3:].copy()


def is_valid_joint(description, q, tol: float = 0.0) -> bool:
    """0 >= beta3 >= beta2 >= beta1 and 0 <= L3+beta3 <= L2+beta2 <= L1+beta1 (with tol)."""
    rob = _robot(description)
    beta, _ = _split_q(q)
    ell = beta + rob.length
    return bool(
        beta[2] <= tol
        and beta[1] <= beta[2] + tol
        and beta[0] <= beta[1] + tol
        and ell[2] >= -tol
        and ell[1] >= ell[2] - tol
        and ell[0] >= ell[1] - tol
    )


def _segments(rob: _Robot, beta: np.ndarray) -> list[_Segment]:
    ell = beta + rob.length
    top = float(ell[0])
    points = [0.0, top]
    for i in range(3):
        points.append(float(ell[i]))
        points.append(float(ell[i] - rob.curved[i]))
    points = sorted(min(max(p, 0.0), top) for p in points)
    merged = [points[0]]
    for p in points[1:]:
        if p - merged[-1] > _MERGE:
            merged.append(p)
    merged[-1] = top
    segs = []
    for a, b in zip(merged[:-1], merged[1:]):
        m = 0.5 * (a + b)
        present = ell > m
        curved = present & (m >= ell - rob.curved)
        c = np.where(curved, rob.kb * rob.kappa, 0.0)
        K = float(np.sum(rob.kb[present]))
        ends = tuple(i for i in range(3) if present[i] and ell[i] <= b + _MERGE)
        segs.append(_Segment(a, b, present, c, K, ends))
    return segs


def _bound(rob: _Robot, beta: np.ndarray) -> np.ndarray:
    bound = np.zeros(3)
    for seg in _segments(rob, beta):
        total = np.sum(seg.c)
        bound += (seg.b - seg.a) * seg.c * (total - seg.c) / (seg.K * rob.kt)
    return bound


def base_torsion_bound(description, q) -> np.ndarray:
    """Rigorous bound b_i >= |x_i| for every equilibrium at q (rad/m), see the module doc:
    b_i = int_0^{l_i} c_i / (K k_it) sum_{j != i} c_j ds, exact for piecewise-constant data."""
    beta, _ = _split_q(q)
    return _bound(_robot(description), beta)


def heuristic_torsion_scale(description) -> float:
    """q-independent scale sqrt(sum k_jb kappa_j^2 / min k_jt) (rad/m), for reference only."""
    rob = _robot(description)
    return float(math.sqrt(np.sum(rob.kb * rob.kappa**2) / np.min(rob.kt)))


# --------------------------------------------------------------------------------------------
# Integration
# --------------------------------------------------------------------------------------------
def _rhs_kernel(y, out, par, variational, full):
    """d/ds of the state on one segment; ``par`` = (c_0..2, coef_0..2, present_0..2,
    k_it/2 * present_0..2, K, sum c_i kappa_i).  Written with scalars only so that numba can
    compile it unchanged (it also runs as plain Python)."""
    c0, c1, c2 = par[0], par[1], par[2]
    k0, k1, k2 = par[3], par[4], par[5]
    p0, p1, p2 = par[6], par[7], par[8]
    h0, h1, h2 = par[9], par[10], par[11]
    K, ckappa = par[12], par[13]
    t0, t1, t2 = y[0], y[1], y[2]
    s01, s02, s12 = math.sin(t1 - t0), math.sin(t2 - t0), math.sin(t2 - t1)
    out[0] = p0 * y[3]
    out[1] = p1 * y[4]
    out[2] = p2 * y[5]
    # k_it u_i' = -(c_i / K) sum_j c_j sin(theta_j - theta_i),   coef_i = c_i / (K k_it)
    out[3] = -k0 * (c1 * s01 + c2 * s02)
    out[4] = -k1 * (-c0 * s01 + c2 * s12)
    out[5] = -k2 * (-c0 * s02 - c1 * s12)
    k = 6
    if variational:
        # Phi = d(theta, u)/dx: Phi_theta' = P Phi_u, Phi_u' = J Phi_theta with
        # J = d(u')/d(theta) = diag(rowsum A) - A, A_ij = coef_i c_j cos(theta_j - theta_i)
        g01, g02, g12 = math.cos(t1 - t0), math.cos(t2 - t0), math.cos(t2 - t1)
        a01, a02 = k0 * c1 * g01, k0 * c2 * g02
        a10, a12 = k1 * c0 * g01, k1 * c2 * g12
        a20, a21 = k2 * c0 * g02, k2 * c1 * g12
        for col in range(3):
            f0, f1, f2 = y[6 + col], y[9 + col], y[12 + col]  # Phi_theta[:, col]
            out[6 + col] = p0 * y[15 + col]
            out[9 + col] = p1 * y[18 + col]
            out[12 + col] = p2 * y[21 + col]
            out[15 + col] = (a01 + a02) * f0 - a01 * f1 - a02 * f2
            out[18 + col] = -a10 * f0 + (a10 + a12) * f1 - a12 * f2
            out[21 + col] = -a20 * f0 - a21 * f1 + (a20 + a21) * f2
        k = 24
    if full:
        cs = c0 * math.cos(t0) + c1 * math.cos(t1) + c2 * math.cos(t2)
        sn = c0 * math.sin(t0) + c1 * math.sin(t1) + c2 * math.sin(t2)
        ux = cs / K
        uy = sn / K
        # R (row-major at y[k:k+9]); R' = R [u]x, u = (ux, uy, 0):
        # columns of R' = (-uy R_col3, ux R_col3, uy R_col1 - ux R_col2)
        for row in range(3):
            r0, r1, r2 = y[k + 3 * row], y[k + 3 * row + 1], y[k + 3 * row + 2]
            out[k + 3 * row] = -uy * r2
            out[k + 3 * row + 1] = ux * r2
            out[k + 3 * row + 2] = uy * r0 - ux * r1
            out[k + 9 + row] = r2  # p' = R e_z
        w = 0.5 * (ckappa - (cs * cs + sn * sn) / K)
        out[k + 12] = h0 * y[3] * y[3] + h1 * y[4] * y[4] + h2 * y[5] * y[5] + w


try:  # numba only speeds the kernel up; the plain-Python path gives the same numbers
    from numba import njit

    _kernel = njit(cache=False)(_rhs_kernel)
except ImportError:  # pragma: no cover
    _kernel = _rhs_kernel


def _rhs_factory(seg: _Segment, rob: _Robot, variational: bool, full: bool, kernel=None):
    pres = seg.present.astype(float)
    par = np.concatenate([
        seg.c,
        seg.c / (seg.K * rob.kt),
        pres,
        0.5 * rob.kt * pres,
        [seg.K, float(np.sum(seg.c * rob.kappa))],
    ])
    kern = _kernel if kernel is None else kernel

    def rhs(s, y):
        out = np.empty_like(y)
        kern(y, out, par, variational, full)
        return out

    return rhs


def _integrate(rob, q, x, *, variational=False, full=False, s_eval=None, kernel=None):
    """Shoot from s = 0 to l_1; returns a dict with the residual (and more on request)."""
    beta, alpha = _split_q(q)
    x = np.asarray(x, dtype=float).reshape(3)
    ell = beta + rob.length
    th0 = alpha - beta * x
    y = np.concatenate([th0, x])
    if variational:
        y = np.concatenate([y, np.diag(-beta).ravel(), np.eye(3).ravel()])
    if full:
        y = np.concatenate([y, np.eye(3).ravel(), np.zeros(3), [0.0]])
    residual = x.copy()
    dres = np.eye(3)
    nfev = 0
    samples = {}
    for seg in _segments(rob, beta):
        rhs = _rhs_factory(seg, rob, variational, full, kernel)
        t_eval = None
        if s_eval is not None:
            sel = s_eval[(s_eval >= seg.a) & (s_eval <= seg.b)]
            t_eval = np.unique(np.concatenate([[seg.a], sel, [seg.b]]))
        sol = solve_ivp(
            rhs, (seg.a, seg.b), y, method="DOP853", rtol=RTOL, atol=ATOL, t_eval=t_eval
        )
        if not sol.success:
            raise RuntimeError(f"integration failed on [{seg.a}, {seg.b}]: {sol.message}")
        nfev += sol.nfev
        y = sol.y[:, -1].copy()
        if s_eval is not None:
            for j, s in enumerate(sol.t):
                samples[float(s)] = sol.y[:3, j].copy()
        for i in seg.ends:
            residual[i] = y[3 + i]
            if variational:
                dres[i] = y[15 + 3 * i:18 + 3 * i]
    out = {"residual": residual, "theta_end": y[0:3].copy(), "u_end": y[3:6].copy(), "nfev": nfev}
    if variational:
        out["jacobian"] = dres
    if full:
        k = 24 if variational else 6
        R = y[k:k + 9].reshape(3, 3)
        out["backbone_rotation"] = R
        out["position"] = y[k + 9:k + 12].copy()
        tip_theta = y[0] if ell[0] > 0.0 else th0[0]
        c, s = math.cos(tip_theta), math.sin(tip_theta)
        out["rotation"] = R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        transmission = float(np.sum(0.5 * rob.kt * (-beta) * x * x))
        behind = np.clip(rob.curved - ell, 0.0, rob.curved)
        held_straight = float(np.sum(0.5 * rob.kb * rob.kappa**2 * behind))
        out["energy"] = float(y[k + 12]) + transmission + held_straight
    if s_eval is not None:
        out["samples"] = samples
    return out


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------
@dataclass
class ReferenceSolution:
    """One equilibrium (or a failed attempt, ``converged=False``) at joint values ``q``."""

    base_torsion: np.ndarray  # x = u(0) (rad/m), shape (3,)
    position: np.ndarray  # tip position p(l_1) (m)
    rotation: np.ndarray  # tip rotation R(l_1) Rz(theta_1(l_1))
    residual_norm: float  # |r(x)|_2 (rad/m)
    energy: float  # elastic energy (J)
    shooting_jacobian: np.ndarray  # dr/dx (3x3), from the variational equations
    jacobian_det: float
    converged: bool
    q: np.ndarray = field(default_factory=lambda: np.zeros(6))
    residual: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_theta: np.ndarray = field(default_factory=lambda: np.zeros(3))  # theta_i at l_1 or l_i


def reference_residual(description, q, x) -> np.ndarray:
    """Shooting residual r(x) = (u_1(l_1), u_2(l_2), u_3(l_3)) (r_i = x_i when l_i = 0)."""
    return _integrate(_robot(description), q, x)["residual"]


def reference_shooting_jacobian(description, q, x) -> np.ndarray:
    """dr/dx from the variational equations."""
    return _integrate(_robot(description), q, x, variational=True)["jacobian"]


def reference_fd_jacobian(description, q, x, step: float = 1e-5) -> np.ndarray:
    """dr/dx by central finite differences (for cross-checking the variational equations)."""
    x = np.asarray(x, dtype=float)
    jac = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = step
        jac[:, j] = (reference_residual(description, q, x + e)
                     - reference_residual(description, q, x - e)) / (2 * step)
    return jac


def _evaluate(rob, q, x, converged_tol=RESIDUAL_TOL) -> ReferenceSolution:
    out = _integrate(rob, q, x, variational=True, full=True)
    res = out["residual"]
    norm = float(np.linalg.norm(res))
    jac = out["jacobian"]
    return ReferenceSolution(
        base_torsion=np.asarray(x, dtype=float).copy(),
        position=out["position"],
        rotation=out["rotation"],
        residual_norm=norm,
        energy=out["energy"],
        shooting_jacobian=jac,
        jacobian_det=float(np.linalg.det(jac)),
        converged=bool(np.isfinite(norm) and norm <= converged_tol),
        q=np.asarray(q, dtype=float).copy(),
        residual=res,
        tip_theta=out["theta_end"],
    )


def _search_cap(rob, q) -> float:
    """No equilibrium has |x_i| > b_i; beyond this cap the root finders get r = x instead.

    Without it hybr/lm occasionally jump to |x| ~ 1e6 rad/m, where theta winds so fast that one
    shooting integration takes minutes and gigabytes.
    """
    beta, _ = _split_q(q)
    bound = _bound(rob, beta)
    scale = math.sqrt(np.sum(rob.kb * rob.kappa**2) / np.min(rob.kt))
    return 4.0 * float(np.max(bound)) + scale + 1.0


def _find_root(rob, q, x0, xtol=1e-13):
    cap = _search_cap(rob, q)

    def fun(x):
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > cap:
            return np.where(np.isfinite(x), x, 1e300), np.eye(3)
        out = _integrate(rob, q, x, variational=True)
        return out["residual"], out["jacobian"]

    best_x, best_norm, best_jac = None, np.inf, None
    x0 = np.asarray(x0, dtype=float)
    methods = (("hybr", {"xtol": xtol, "maxfev": 200}),
               ("lm", {"xtol": xtol, "ftol": 1e-15, "maxiter": 100}))
    for method, options in methods:
        try:
            sol = root(fun, x0, jac=True, method=method, options=options)
        except (RuntimeError, ValueError, FloatingPointError):
            continue
        if not np.all(np.isfinite(sol.x)):
            continue
        r, jac = fun(sol.x)
        x = sol.x
        # A couple of plain Newton steps squeeze the last digits out of hybr/lm's answer.
        for _ in range(3):
            norm = float(np.linalg.norm(r))
            if norm <= 1e-13:
                break
            try:
                xn = x - np.linalg.solve(jac, r)
            except np.linalg.LinAlgError:
                break
            rn, jn = fun(xn)
            if not np.linalg.norm(rn) < norm:
                break
            x, r, jac = xn, rn, jn
        norm = float(np.linalg.norm(r))
        if norm < best_norm:
            best_x, best_norm, best_jac = x, norm, jac
        if best_norm <= RESIDUAL_TOL:
            break
    return best_x, best_norm, best_jac


def reference_solve(description, q, x0) -> ReferenceSolution:
    """Solve r(x) = 0 from x0 (hybr, then lm); ``converged`` iff |r| <= 1e-10."""
    rob = _robot(description)
    x, _, _ = _find_root(rob, q, x0)
    if x is None:
        x = np.asarray(x0, dtype=float)
    sol = _evaluate(rob, q, x)
    return sol


def _torque_axes(rob, bound):
    T = rob.kt * bound  # torque bounds |k_it x_i| <= T_i
    a, b, c = np.argsort(-T)  # a: largest torque bound, b: middle, c: smallest
    return T, a, b, c, min(T[a], T[b] + T[c])


def _plane_point(rob, bound, ga, gc):
    """Point of the plane sum k_it x_i = 0 inside the box, from coordinates in [-1, 1]^2."""
    T, a, b, c, ta_max = _torque_axes(rob, bound)
    tau = np.zeros(3)
    tau[a], tau[c] = ga * ta_max, gc * T[c]
    tau[b] = -tau[a] - tau[c]
    return tau / rob.kt if abs(tau[b]) <= T[b] * (1 + 1e-12) else None


def _random_start(rob, rng, bound, on_plane):
    if on_plane:
        for _ in range(1000):
            x = _plane_point(rob, bound, rng.uniform(-1, 1), rng.uniform(-1, 1))
            if x is not None:
                return x
    return rng.uniform(-1.0, 1.0, 3) * bound


def _starts(rob, n_starts, rng, bound):
    """Initial guesses: x = 0; about half on the conserved-torque plane sum k_it x_i = 0 (a grid
    in the torques tau = k_t x of the tubes with the largest and smallest torque bound, the grid
    density along each proportional to its extent, the third torque from the plane); the rest
    uniform in the box |x_i| <= bound_i ("free" starts, off the plane)."""
    starts = [np.zeros(3)]
    T, a, b, c, ta_max = _torque_axes(rob, bound)
    n_plane = max(0, n_starts // 2)
    ratio = T[c] / ta_max if ta_max > 0 else 0.0
    n_c = max(1, int(round(math.sqrt(n_plane * ratio))))
    n_a = max(1, n_plane // n_c)

    def nodes(n):
        return np.linspace(-1.0, 1.0, n) if n > 1 else np.zeros(1)

    for ga in nodes(n_a):
        for gc in nodes(n_c):
            x = _plane_point(rob, bound, ga, gc)
            if x is not None and np.any(x != 0.0):
                starts.append(x)
    while len(starts) < 1 + n_plane:
        starts.append(_random_start(rob, rng, bound, True))
    while len(starts) < n_starts:
        starts.append(_random_start(rob, rng, bound, False))
    return starts[: max(n_starts, 1)]


def equilibrium_degree(solutions) -> int:
    """sum of sign(det dr/dx) over the solutions; +1 for a complete set of regular solutions."""
    return int(sum(np.sign(s.jacobian_det) for s in solutions))


def reference_equilibria(
    description,
    q,
    n_starts: int = 40,
    seed: int = 0,
    bound_factor: float = 1.05,
    max_starts: int | None = None,
) -> list[ReferenceSolution]:
    """All equilibria found by brute-force multi-start, deduplicated, sorted by energy.

    Starts (see :func:`_starts`): x = 0, about half on a grid of the conserved-torque plane
    sum k_it x_i = 0, the rest uniform in the box |x_i| <= bound_factor * b_i (b from
    :func:`base_torsion_bound`, a rigorous bound on every equilibrium).  With ``max_starts``,
    random starts (alternately on and off the plane) are added in batches of 8 while the
    degree count sum sign(det dr/dx) differs from +1 (which a complete set must give), up to
    ``max_starts`` starts in all.
    """
    rob = _robot(description)
    rng = np.random.default_rng(seed)
    bound = bound_factor * base_torsion_bound(description, q) + 1e-9
    found: list[tuple[np.ndarray, float]] = []

    def attempt(x0):
        x, norm, jac = _find_root(rob, q, x0)
        if x is None or not norm <= RESIDUAL_TOL:
            return
        if any(np.max(np.abs(x - y)) <= DEDUP_TOL for y, _ in found):
            return
        found.append((x, float(np.linalg.det(jac))))

    for x0 in _starts(rob, n_starts, rng, bound):
        attempt(x0)
    used = n_starts
    limit = n_starts if max_starts is None else max_starts
    while used < limit and int(sum(np.sign(det) for _, det in found)) != 1:
        for k in range(min(8, limit - used)):
            attempt(_random_start(rob, rng, bound, on_plane=(k % 2 == 0)))
            used += 1
    sols = [_evaluate(rob, q, x) for x, _ in found]
    sols = [s for s in sols if s.converged]
    sols.sort(key=lambda s: s.energy)
    return sols


def sample_valid_joints(description, rng) -> np.ndarray:
    """Uniform sample of the valid joint space by rejection: q = (beta1..3, alpha1..3)."""
    rob = _robot(description)
    while True:
        beta = rng.uniform(-rob.length, 0.0)
        alpha = rng.uniform(-np.pi, np.pi, 3)
        q = np.concatenate([beta, alpha])
        if is_valid_joint(description, q):
            return q


# --------------------------------------------------------------------------------------------
# Independent stability test: discretised energy in theta alone
# --------------------------------------------------------------------------------------------
def _mesh(rob, beta, n_nodes):
    ell = beta + rob.length
    top = float(ell[0])
    lo = float(np.min(beta))
    points = [lo, 0.0, top] + list(beta)
    for i in range(3):
        points += [float(ell[i]), float(ell[i] - rob.curved[i])]
    points = sorted(p for p in points if lo - _MERGE <= p <= top + _MERGE)
    points = [min(max(p, lo), top) for p in points]
    bps = [points[0]]
    for p in points[1:]:
        if p - bps[-1] > _MERGE:
            bps.append(p)
    nodes = [bps[0]]
    span = max(top, 1e-12)
    for a, b in zip(bps[:-1], bps[1:]):
        if b <= 0.0:
            m = 2  # straight transmission: linear elements are exact there
        else:
            m = max(4, int(math.ceil(n_nodes * (b - a) / span)))
        nodes += list(np.linspace(a, b, m + 1)[1:])
    return np.array(nodes), bps


class _Discrete:
    """Discrete energy E(theta) = sum_i sum_e k_it/(2h) dtheta^2 + sum_e h W(theta_mid)."""

    def __init__(self, rob, q, n_nodes):
        beta, alpha = _split_q(q)
        self.rob, self.alpha, self.beta = rob, alpha, beta
        ell = beta + rob.length
        nodes, _ = _mesh(rob, beta, n_nodes)
        self.nodes = nodes
        # tube i lives on nodes [first_i, last_i]; node first_i (s = beta_i) is clamped
        self.first = [int(np.argmin(np.abs(nodes - beta[i]))) for i in range(3)]
        self.last = [int(np.argmin(np.abs(nodes - ell[i]))) for i in range(3)]
        # unknown numbering, node-major (keeps the Hessian banded)
        index = -np.ones((len(nodes), 3), dtype=int)
        k = 0
        for n in range(len(nodes)):
            for i in range(3):
                if self.first[i] < n <= self.last[i]:
                    index[n, i] = k
                    k += 1
        self.index, self.n = index, k
        # elements
        elems = []
        for e in range(len(nodes) - 1):
            s0, s1 = nodes[e], nodes[e + 1]
            h = s1 - s0
            m = 0.5 * (s0 + s1)
            tubes = [i for i in range(3) if self.first[i] <= e and e + 1 <= self.last[i]]
            bend = m > 0.0
            present = np.array([bend and (i in tubes) for i in range(3)])
            curved = present & (m >= ell - rob.curved)
            c = np.where(curved, rob.kb * rob.kappa, 0.0)
            K = float(np.sum(rob.kb[present])) if bend else 1.0
            elems.append((e, h, tubes, c, K))
        self.elems = elems
        behind = np.clip(rob.curved - ell, 0.0, rob.curved)
        self.held_straight = float(np.sum(0.5 * rob.kb * rob.kappa**2 * behind))

    def full_theta(self, v):
        """theta on every node (n_nodes, 3) from unknowns v (NaN where a tube is absent)."""
        th = np.full((len(self.nodes), 3), np.nan)
        for i in range(3):
            th[self.first[i], i] = self.alpha[i]
        mask = self.index >= 0
        th[mask] = v[self.index[mask]]
        return th

    def gradient_hessian(self, v):
        th = self.full_theta(v)
        g = np.zeros(self.n)
        rows, cols, vals = [], [], []
        kt = self.rob.kt

        def add(n, i, m, j, val):
            a, b = self.index[n, i], self.index[m, j]
            if a >= 0 and b >= 0:
                rows.append(a)
                cols.append(b)
                vals.append(val)

        energy = self.held_straight  # same constant as the ODE energy
        for e, h, tubes, c, K in self.elems:
            for i in tubes:
                k = kt[i] / h
                dth = th[e + 1, i] - th[e, i]
                energy += 0.5 * k * dth * dth
                for n, sgn in ((e, -1.0), (e + 1, 1.0)):
                    a = self.index[n, i]
                    if a >= 0:
                        g[a] += sgn * k * dth
                add(e, i, e, i, k)
                add(e + 1, i, e + 1, i, k)
                add(e, i, e + 1, i, -k)
                add(e + 1, i, e, i, -k)
            if not np.any(c):
                continue
            tm = 0.5 * (th[e] + th[e + 1])
            act = [i for i in range(3) if c[i] != 0.0]
            cs = sum(c[i] * math.cos(tm[i]) for i in act)
            sn = sum(c[i] * math.sin(tm[i]) for i in act)
            ckappa = sum(c[i] * self.rob.kappa[i] for i in act)
            energy += h * 0.5 * (ckappa - (cs * cs + sn * sn) / K)
            for i in act:
                # dW/dtheta_i = (c_i/K) sum_j c_j sin(theta_i - theta_j)
                gi = c[i] / K * sum(c[j] * math.sin(tm[i] - tm[j]) for j in act)
                for n in (e, e + 1):
                    a = self.index[n, i]
                    if a >= 0:
                        g[a] += 0.5 * h * gi
                for j in act:
                    if j == i:
                        hij = c[i] / K * sum(c[m] * math.cos(tm[i] - tm[m]) for m in act if m != i)
                    else:
                        hij = -c[i] * c[j] / K * math.cos(tm[i] - tm[j])
                    for n in (e, e + 1):
                        for m in (e, e + 1):
                            add(n, i, m, j, 0.25 * h * hij)
        H = coo_matrix((vals, (rows, cols)), shape=(self.n, self.n)).tocsc()
        return energy, g, H

    def lumped_mass(self):
        mass = np.zeros(self.n)
        for e, h, tubes, c, K in self.elems:
            for i in tubes:
                for n in (e, e + 1):
                    a = self.index[n, i]
                    if a >= 0:
                        mass[a] += 0.5 * h
        return mass


def _min_eig_banded(H):
    Hc = H.tocoo()
    bw = int(np.max(np.abs(Hc.row - Hc.col))) if Hc.nnz else 0
    n = H.shape[0]
    ab = np.zeros((bw + 1, n))
    dense_diag = {}
    for r, cidx, v in zip(Hc.row, Hc.col, Hc.data):
        if r >= cidx:
            dense_diag[(r, cidx)] = dense_diag.get((r, cidx), 0.0) + v
    for (r, cidx), v in dense_diag.items():
        ab[r - cidx, cidx] = v
    w = eig_banded(ab, lower=True, eigvals_only=True, select="i", select_range=(0, 0))
    negative = eig_banded(ab, lower=True, eigvals_only=True, select="v",
                          select_range=(-np.inf, 0.0))
    return float(w[0]), int(len(negative))


def reference_hessian_min_eigenvalue(
    description, q, solution, n_nodes: int = 400, mass_normalised: bool = True,
    return_details: bool = False,
):
    """Smallest eigenvalue of the Hessian of the theta-discretised energy at ``solution``.

    Each tube's theta lives on a mesh from its clamped base s = beta_i (theta_i = alpha_i)
    through the transmission to its free end l_i; the torsion term uses linear elements and the
    bending term W(theta) is evaluated at element midpoints (n_nodes elements on [0, l_1]).  The
    discrete equilibrium is initialised from the ODE solution and polished with Newton.  With
    ``mass_normalised`` the eigenvalue is that of M^-1/2 H M^-1/2 (lumped L2 mass M), which
    converges under mesh refinement (units N); the sign is the same either way (Sylvester).
    Positive means the equilibrium is elastically stable.  ``return_details`` adds a dict with
    the Morse index (number of negative eigenvalues; sign(det dr/dx) = (-1)^index), the discrete
    energy (J, same constants as :attr:`ReferenceSolution.energy`) and Newton diagnostics.
    """
    rob = _robot(description)
    disc = _Discrete(rob, q, n_nodes)
    beta, alpha = _split_q(q)
    x = np.asarray(solution.base_torsion if hasattr(solution, "base_torsion") else solution,
                   dtype=float)
    nodes = disc.nodes
    ode = _integrate(rob, q, x, s_eval=nodes[nodes >= 0.0])
    samples = ode["samples"]
    th = np.zeros((len(nodes), 3))
    keys = np.array(sorted(samples))
    for n, s in enumerate(nodes):
        if s < 0.0:
            th[n] = alpha + (s - beta) * x
        else:
            k = keys[np.argmin(np.abs(keys - s))]
            th[n] = samples[k]
    th_trans = alpha[None, :] + (nodes[:, None] - beta[None, :]) * x[None, :]
    v = np.zeros(disc.n)
    for n in range(len(nodes)):
        for i in range(3):
            a = disc.index[n, i]
            if a >= 0:
                # inside the transmission (s <= 0) theta is exactly linear
                v[a] = th_trans[n, i] if nodes[n] <= 0.0 else th[n, i]
    gnorm0 = None
    for _ in range(30):
        _, g, H = disc.gradient_hessian(v)
        gn = float(np.max(np.abs(g)))
        if gnorm0 is None:
            gnorm0 = gn
        if gn <= 1e-15:
            break
        dv = spsolve(H, -g)
        v = v + dv
        if float(np.max(np.abs(dv))) <= 1e-13:
            break
    energy, g, H = disc.gradient_hessian(v)
    if mass_normalised:
        d = 1.0 / np.sqrt(disc.lumped_mass())
        H = H.multiply(d[:, None]).multiply(d[None, :]).tocsc()
    lam, n_negative = _min_eig_banded(H)
    if return_details:
        return lam, {
            "morse_index": n_negative,  # number of negative eigenvalues
            "energy": energy,
            "gradient_inf": float(np.max(np.abs(g))),
            "gradient_inf_initial": gnorm0,
            "theta_change_inf": float(np.max(np.abs(disc.full_theta(v) - th)[disc.index >= 0]))
            if disc.n else 0.0,
            "n_unknowns": disc.n,
        }
    return lam
