"""Compiled (numba) kernels of the torsionally compliant CTR model.

Model (load-free, Rucker et al. 2010 / Dupont et al. 2010), written in a torsion-free (Bishop)
backbone frame so the torsion problem decouples from the backbone shape:

    theta_i' = u_i
    k_it u_i' = -(k_ib kappa_i / K) sum_j k_jb kappa_j sin(theta_j - theta_i)
    theta_i(0) = alpha_i - beta_i u_i(0)      (straight transmission behind the base)
    u_i(l_i) = 0                              (free distal end of every tube)

theta_i is tube i's material angle about the tangent, u_i its torsion, K the summed bending
stiffness of the tubes present. The unknowns are the base torsions x = u(0). The bending shared by
the tubes is (u_x, u_y) = sum_j k_jb kappa_j (cos theta_j, sin theta_j) / K; the backbone follows
R' = R [u]_x, p' = R e_z from R(0) = I, p(0) = 0.

Where at most one tube is curved the torsions are constant and the shape is an exact screw
motion, evaluated in closed form; where two or more curved tubes overlap, a fixed-step RK4 with
the variational equations (exact derivative of the discrete map) is used. Everything here works
on flat float arrays so that numba compiles it once; ``ctr_core.robot`` wraps it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

MAX_SEGMENTS = 8
STATUS_CONVERGED = 0
STATUS_MAX_ITER = 1
STATUS_LEFT_BRANCH = 2
STATUS_NOT_FINITE = 3


@njit(cache=True)
def robot_rows(robot):
    """Unpack the 5 x 3 robot array: lengths, curved lengths, precurvatures, E I, G J."""
    return robot[0], robot[1], robot[2], robot[3], robot[4]


@njit(cache=True)
def segments(q, lengths, curved_lengths, precurvatures, bending):
    """Split [0, l_1] at tube ends and curved-section starts.

    :return: (n, start, end, kappa (n x 3, zero where straight or absent), present (n x 3),
        total bending stiffness per segment)
    """
    points = np.empty(7)
    points[0] = 0.0
    n_points = 1
    tip = lengths[0] + q[0]
    for i in range(3):
        end = lengths[i] + q[i]
        bend_start = end - curved_lengths[i]
        for value in (end, bend_start):
            if 0.0 < value < tip:
                points[n_points] = value
                n_points += 1
    points[n_points] = tip
    n_points += 1
    points[:n_points] = np.sort(points[:n_points])
    start = np.empty(MAX_SEGMENTS)
    stop = np.empty(MAX_SEGMENTS)
    kappa = np.zeros((MAX_SEGMENTS, 3))
    present = np.zeros((MAX_SEGMENTS, 3))
    total_bending = np.zeros(MAX_SEGMENTS)
    n = 0
    for k in range(n_points - 1):
        a = points[k]
        b = points[k + 1]
        if b - a <= 1e-15:
            continue
        middle = 0.5 * (a + b)
        start[n] = a
        stop[n] = b
        for i in range(3):
            end = lengths[i] + q[i]
            if end > middle:
                present[n, i] = 1.0
                total_bending[n] += bending[i]
                if middle > end - curved_lengths[i]:
                    kappa[n, i] = precurvatures[i]
        n += 1
    return n, start, stop, kappa, present, total_bending


@njit(cache=True)
def coupling_matrix(kappa_row, total_bending, bending, torsional):
    """A_ij with u_i' = sum_j A_ij sin(theta_j - theta_i) on one segment (A_ii = 0)."""
    coupling = np.zeros((3, 3))
    n_curved = 0
    for i in range(3):
        if kappa_row[i] != 0.0:
            n_curved += 1
    if n_curved < 2:
        return coupling, False
    for i in range(3):
        for j in range(3):
            if i != j:
                coupling[i, j] = -(
                    bending[i] * kappa_row[i] * bending[j] * kappa_row[j]
                ) / (torsional[i] * total_bending)
    return coupling, True


@njit(cache=True)
def _bending_sums(theta, kappa_row, bending):
    """(sum k kappa^2, sum k kappa cos theta, sum k kappa sin theta) over the tubes."""
    squares = 0.0
    cos_sum = 0.0
    sin_sum = 0.0
    for j in range(3):
        weight = bending[j] * kappa_row[j]
        squares += weight * kappa_row[j]
        cos_sum += weight * math.cos(theta[j])
        sin_sum += weight * math.sin(theta[j])
    return squares, cos_sum, sin_sum


@njit(cache=True)
def bending_energy_density(theta, kappa_row, total_bending, bending):
    """W = (sum k kappa^2 - |sum k kappa e^{i theta}|^2 / K) / 2 on one segment."""
    if total_bending <= 0.0:
        return 0.0
    squares, cos_sum, sin_sum = _bending_sums(theta, kappa_row, bending)
    return 0.5 * (squares - (cos_sum * cos_sum + sin_sum * sin_sum) / total_bending)


# Flat state layouts of the coupled-segment RK4.
# Shooting: theta (0:3), torsion (3:6), d theta / d x (6:15, row-major), d torsion / d x (15:24).
SHOOT_SIZE = 24
# Shape: theta (0:3), torsion (3:6), Bishop frame R (6:15, row-major), position (15:18),
# elastic energy (18).
SHAPE_SIZE = 19


@njit(cache=True)
def _torsion_rates(y, out, coupling, present, with_jacobian):
    """Torsion ODE and (optionally) its variational equations on a coupled segment."""
    t0 = y[0]
    t1 = y[1]
    t2 = y[2]
    a01 = coupling[0, 1]
    a02 = coupling[0, 2]
    a12 = coupling[1, 2]
    a10 = coupling[1, 0]
    a20 = coupling[2, 0]
    a21 = coupling[2, 1]
    s01 = math.sin(t1 - t0)
    s02 = math.sin(t2 - t0)
    s12 = math.sin(t2 - t1)
    out[0] = y[3] * present[0]
    out[1] = y[4] * present[1]
    out[2] = y[5] * present[2]
    out[3] = a01 * s01 + a02 * s02
    out[4] = -a10 * s01 + a12 * s12
    out[5] = -a20 * s02 - a21 * s12
    if with_jacobian:
        c01 = math.cos(t1 - t0)
        c02 = math.cos(t2 - t0)
        c12 = math.cos(t2 - t1)
        for c in range(3):
            d0 = y[6 + c]
            d1 = y[9 + c]
            d2 = y[12 + c]
            out[6 + c] = y[15 + c] * present[0]
            out[9 + c] = y[18 + c] * present[1]
            out[12 + c] = y[21 + c] * present[2]
            out[15 + c] = a01 * c01 * (d1 - d0) + a02 * c02 * (d2 - d0)
            out[18 + c] = -a10 * c01 * (d1 - d0) + a12 * c12 * (d2 - d1)
            out[21 + c] = -a20 * c02 * (d2 - d0) - a21 * c12 * (d2 - d1)


@njit(cache=True)
def _shape_rates(y, out, coupling, present, kappa_row, total_bending, bending, torsional):
    _torsion_rates(y, out, coupling, present, False)
    squares, ux, uy = _bending_sums(y[0:3], kappa_row, bending)
    # Energy density: W = (sum k kappa^2 - K |u|^2) / 2 plus the torsion terms.
    energy_rate = 0.5 * (squares - (ux * ux + uy * uy) / total_bending)
    for i in range(3):
        energy_rate += 0.5 * torsional[i] * y[3 + i] * y[3 + i] * present[i]
    out[18] = energy_rate
    ux /= total_bending
    uy /= total_bending
    # R' = R [u]x with u = (ux, uy, 0); R is row-major at y[6:15].
    for r in range(3):
        base = 6 + 3 * r
        out[base] = -uy * y[base + 2]
        out[base + 1] = ux * y[base + 2]
        out[base + 2] = uy * y[base] - ux * y[base + 1]
        out[15 + r] = y[base + 2]


@njit(cache=True)
def _rk4_combine(y, h, k1, k2, k3, k4, size):
    for m in range(size):
        y[m] += h / 6.0 * (k1[m] + 2.0 * k2[m] + 2.0 * k3[m] + k4[m])


@njit(cache=True)
def _stage(y, h, k, stage_y, size):
    for m in range(size):
        stage_y[m] = y[m] + h * k[m]


@njit(cache=True)
def shoot(x, q, n_seg, start, stop, kappa, present, total_bending, bending, torsional,
          max_step, with_jacobian):
    """Integrate the torsion problem from the base torsions ``x``.

    Tubes that have ended keep their final torsion, so the returned torsion is the free-end
    residual u_i(l_i) of every tube.

    :return: (residual (3,), jacobian d residual / d x (3 x 3))
    """
    y = np.zeros(SHOOT_SIZE)
    for i in range(3):
        y[3 + i] = x[i]
        y[i] = q[3 + i] - q[i] * x[i]
        y[6 + 4 * i] = -q[i]
        y[15 + 4 * i] = 1.0
    size = SHOOT_SIZE if with_jacobian else 6
    k1 = np.zeros(SHOOT_SIZE)
    k2 = np.zeros(SHOOT_SIZE)
    k3 = np.zeros(SHOOT_SIZE)
    k4 = np.zeros(SHOOT_SIZE)
    stage_y = np.zeros(SHOOT_SIZE)
    for k in range(n_seg):
        length = stop[k] - start[k]
        present_row = present[k]
        coupling, coupled = coupling_matrix(kappa[k], total_bending[k], bending, torsional)
        if not coupled:
            # Constant torsion: exact update.
            for i in range(3):
                if present_row[i] > 0.0:
                    y[i] += length * y[3 + i]
                    if with_jacobian:
                        for c in range(3):
                            y[6 + 3 * i + c] += length * y[15 + 3 * i + c]
            continue
        n_steps = max(1, int(math.ceil(length / max_step - 1e-9)))
        h = length / n_steps
        for _ in range(n_steps):
            _torsion_rates(y, k1, coupling, present_row, with_jacobian)
            _stage(y, 0.5 * h, k1, stage_y, size)
            _torsion_rates(stage_y, k2, coupling, present_row, with_jacobian)
            _stage(y, 0.5 * h, k2, stage_y, size)
            _torsion_rates(stage_y, k3, coupling, present_row, with_jacobian)
            _stage(y, h, k3, stage_y, size)
            _torsion_rates(stage_y, k4, coupling, present_row, with_jacobian)
            _rk4_combine(y, h, k1, k2, k3, k4, size)
    jacobian = np.empty((3, 3))
    for i in range(3):
        for c in range(3):
            jacobian[i, c] = y[15 + 3 * i + c]
    return y[3:6].copy(), jacobian


@njit(cache=True)
def det3(m):
    return (
        m[0, 0] * (m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1])
        - m[0, 1] * (m[1, 0] * m[2, 2] - m[1, 2] * m[2, 0])
        + m[0, 2] * (m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0])
    )


@njit(cache=True)
def solve3(m, rhs):
    """Cramer's rule for a 3 x 3 system (the shooting Jacobian is small and well scaled)."""
    det = det3(m)
    out = np.empty(3)
    for c in range(3):
        replaced = m.copy()
        for r in range(3):
            replaced[r, c] = rhs[r]
        out[c] = det3(replaced) / det
    return out


@njit(cache=True)
def transmission_energy(x, q, lengths, curved_lengths, precurvatures, bending, torsional):
    """Elastic energy behind the base: twist of the straight transmissions, plus the constant
    bending energy of any curved section pulled behind the base and held straight there."""
    energy = 0.0
    for i in range(3):
        energy += 0.5 * torsional[i] * (-q[i]) * x[i] * x[i]
        end = lengths[i] + q[i]
        hidden = min(curved_lengths[i], max(0.0, -(end - curved_lengths[i])))
        energy += 0.5 * bending[i] * precurvatures[i] ** 2 * hidden
    return energy


@njit(cache=True)
def newton(x0, q, robot, max_step, tolerance, max_iterations, continuation, max_phase_step):
    """Newton's method on the free-end residual from ``x0``.

    With ``continuation`` the iteration must behave like a corrector on the branch of ``x0``:
    every iterate keeps det(d residual / d x) > 0 (elastic stability), no step needs the step
    limit, and the residual at least halves at every iteration. A branch that has folded away
    (or a joint step too large to follow) breaks one of these and returns
    STATUS_LEFT_BRANCH instead of converging onto some other branch.

    :param robot: 5 x 3 rows: lengths, curved lengths, precurvatures, E I, G J (tube 1 first)
    :return: (x, status, residual max-norm, det, iterations)
    """
    lengths, curved_lengths, precurvatures, bending, torsional = robot_rows(robot)
    n_seg, start, stop, kappa, present, total_bending = segments(
        q, lengths, curved_lengths, precurvatures, bending
    )
    x = x0.copy()
    residual_norm = np.inf
    previous_norm = np.inf
    det = 0.0
    for iteration in range(max_iterations + 1):
        residual, jacobian = shoot(
            x, q, n_seg, start, stop, kappa, present, total_bending, bending, torsional,
            max_step, True,
        )
        residual_norm = np.max(np.abs(residual))
        det = det3(jacobian)
        if not (math.isfinite(residual_norm) and math.isfinite(det)):
            return x, STATUS_NOT_FINITE, residual_norm, det, iteration
        if residual_norm <= tolerance and (not continuation or det > 0.0):
            return x, STATUS_CONVERGED, residual_norm, det, iteration
        if continuation and (det <= 0.0 or residual_norm > 0.5 * previous_norm):
            return x, STATUS_LEFT_BRANCH, residual_norm, det, iteration
        if iteration == max_iterations or det == 0.0:
            break
        previous_norm = residual_norm
        step = solve3(jacobian, -residual)
        # Limit the change of each tube's total twist angle per iteration.
        phase = 0.0
        for i in range(3):
            phase = max(phase, abs(step[i]) * lengths[i])
        scale = 1.0
        if phase > max_phase_step:
            if continuation:
                return x, STATUS_LEFT_BRANCH, residual_norm, det, iteration
            scale = max_phase_step / phase
        for i in range(3):
            x[i] += scale * step[i]
    return x, STATUS_MAX_ITER, residual_norm, det, max_iterations


@njit(cache=True)
def torsion_bounds(q, robot):
    """Rigorous bound on |u_i(0)| at any equilibrium: |u_i'| <= sum_j |A_ij| on coupled
    segments, u_i' = 0 elsewhere, and u_i(l_i) = 0."""
    lengths, curved_lengths, precurvatures, bending, torsional = robot_rows(robot)
    n_seg, start, stop, kappa, present, total_bending = segments(
        q, lengths, curved_lengths, precurvatures, bending
    )
    bound = np.zeros(3)
    coupled_end = 0.0
    for k in range(n_seg):
        coupling, coupled = coupling_matrix(kappa[k], total_bending[k], bending, torsional)
        if coupled:
            coupled_end = stop[k]
            for i in range(3):
                for j in range(3):
                    bound[i] += abs(coupling[i, j]) * (stop[k] - start[k])
    return bound, coupled_end


@njit(cache=True)
def _add_root(root, residual, det, roots, residuals, dets, count):
    """Append an equilibrium unless it is already known; returns the new count."""
    if count >= roots.shape[0]:
        return count
    for r in range(count):
        if np.max(np.abs(roots[r] - root)) < 1e-6:
            return count
    roots[count] = root
    residuals[count] = residual
    dets[count] = det
    return count + 1


@njit(cache=True)
def _scan_line(q, robot, max_step, tolerance, max_iterations, n_grid, axes, bound, ratio,
               roots, residuals, dets, count):
    """Sample the torque-free line x_dominant = t, x_other = -ratio t, x_weakest = 0 over
    |t| <= bound at n_grid points; Newton-polish every bracket where the free-end residual of
    the other or of the dominant tube changes sign. Returns the new root count.

    With the least coupled tube's base torsion held at zero the two residuals need not vanish
    at the same point of the line, so both are watched (one Newton solve per bracket).
    """
    lengths, curved_lengths, precurvatures, bending, torsional = robot_rows(robot)
    n_seg, start, stop, kappa, present, total_bending = segments(
        q, lengths, curved_lengths, precurvatures, bending
    )
    dominant, other, weakest = axes
    x = np.zeros(3)
    previous = np.zeros(2)
    previous_t = 0.0
    for g in range(n_grid):
        t = -bound + 2.0 * bound * g / (n_grid - 1)
        x[dominant] = t
        x[weakest] = 0.0
        x[other] = -ratio * t
        residual, _ = shoot(x, q, n_seg, start, stop, kappa, present, total_bending, bending,
                            torsional, max_step, False)
        current = (residual[other], residual[dominant])
        bracket = -1
        for m in range(2):
            if g > 0 and (current[m] == 0.0 or (current[m] > 0.0) != (previous[m] > 0.0)):
                bracket = m
                break
        if bracket >= 0:
            weight = 0.5
            if current[bracket] != previous[bracket]:
                weight = previous[bracket] / (previous[bracket] - current[bracket])
            guess = np.zeros(3)
            guess[dominant] = previous_t + weight * (t - previous_t)
            guess[other] = -ratio * guess[dominant]
            root, status, res, det, _ = newton(guess, q, robot, max_step, tolerance,
                                               max_iterations, False, 1.0)
            if status == STATUS_CONVERGED:
                count = _add_root(root, res, det, roots, residuals, dets, count)
        previous[0] = current[0]
        previous[1] = current[1]
        previous_t = t
    return count


@njit(cache=True)
def find_equilibria(q, robot, max_step, tolerance, max_iterations, grid_phase, max_roots):
    """All equilibria a scan along the dominant base torsion finds, each polished by Newton.

    The scan runs on the torque-free plane sum_i k_it x_i = 0 (every equilibrium lies on it:
    the summed torque is conserved along the robot and vanishes past the tip). Along it the
    dominant unknown (the tube whose base torsion turns the tube angles most) is sampled over
    its rigorous bound at ``grid_phase`` radians of twist, the least coupled tube keeps zero
    base torsion (see :func:`_scan_line`).

    The signs of det(d residual / d x) over all equilibria sum to +1 (the degree of the
    shooting map); another sum means a bracket was missed (two close roots in one grid
    interval), and the scan is repeated on a 4x, then 16x finer grid. A pair of close roots
    both missed leaves the sum at +1: such near-fold pairs can go unreported.

    :return: (count, x (max_roots x 3), residual max-norm, det, energy)
    """
    lengths, curved_lengths, precurvatures, bending, torsional = robot_rows(robot)
    roots = np.zeros((max_roots, 3))
    residuals = np.zeros(max_roots)
    dets = np.zeros(max_roots)
    energies = np.zeros(max_roots)
    bound, coupled_end = torsion_bounds(q, robot)
    count = 0
    if bound.max() == 0.0:
        # No two curved tubes overlap: zero torsion is the only equilibrium.
        x, status, res, det, _ = newton(np.zeros(3), q, robot, max_step, tolerance,
                                        max_iterations, False, 1.0)
        if status == STATUS_CONVERGED:
            count = _add_root(x, res, det, roots, residuals, dets, count)
    else:
        # Twist lever of each tube's base torsion: transmission plus exposed part.
        lever = np.empty(3)
        for i in range(3):
            lever[i] = bound[i] * (coupled_end - q[i])
        dominant = int(np.argmax(lever))
        weakest = int(np.argmin(lever))
        if weakest == dominant:
            weakest = (dominant + 1) % 3
        other = 3 - dominant - weakest
        phase_range = 2.0 * (lever[dominant] + lever[other])
        ratio = torsional[dominant] / torsional[other]
        for refinement in range(3):
            spacing = grid_phase / 4.0 ** refinement
            n_grid = min(8000, max(16, int(math.ceil(phase_range / spacing)) + 1))
            count = _scan_line(q, robot, max_step, tolerance, max_iterations, n_grid,
                               (dominant, other, weakest), bound[dominant], ratio, roots,
                               residuals, dets, count)
            degree = 0
            for r in range(count):
                degree += 1 if dets[r] > 0.0 else (-1 if dets[r] < 0.0 else 0)
            if degree == 1 or count >= max_roots:
                break
    for r in range(count):
        energies[r] = shape(roots[r], q, robot, max_step, 1.0, False)[3]
    return count, roots, residuals, dets, energies


@njit(cache=True)
def _screw(frame, position, curvature, twist, length):
    """Advance a frame with constant body Darboux vector (curvature, 0, twist) over ``length``.

    :return: (new frame, new position)
    """
    w0 = curvature
    w2 = twist
    rate_sq = w0 * w0 + w2 * w2
    angle_sq = rate_sq * length * length
    # c1 = sin(a)/|w|, c2 = (1 - cos a)/|w|^2, c3 = (a - sin a)/|w|^3, written in the length.
    if angle_sq < 1e-8:
        c1 = length * (1.0 - angle_sq / 6.0)
        c2 = length * length * (0.5 - angle_sq / 24.0)
        c3 = length ** 3 * (1.0 / 6.0 - angle_sq / 120.0)
    else:
        rate = math.sqrt(rate_sq)
        angle = rate * length
        c1 = math.sin(angle) / rate
        c2 = (1.0 - math.cos(angle)) / rate_sq
        c3 = (angle - math.sin(angle)) / (rate_sq * rate)
    # [w]x and [w]x^2 for w = (w0, 0, w2).
    wx = np.array([[0.0, -w2, 0.0], [w2, 0.0, -w0], [0.0, w0, 0.0]])
    wx2 = wx @ wx
    # exp(L [w]x) = I + sin(a)/|w| [w]x + (1 - cos a)/|w|^2 [w]x^2, with the series above.
    rotation = np.eye(3) + c1 * wx + c2 * wx2
    integral_ez = np.empty(3)
    for r in range(3):
        integral_ez[r] = (length if r == 2 else 0.0) + c2 * wx[r, 2] + c3 * wx2[r, 2]
    return frame @ rotation, position + frame @ integral_ez


@njit(cache=True)
def _rz(angle):
    c = math.cos(angle)
    s = math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@njit(cache=True)
def shape(x, q, robot, max_step, sample_step, record):
    """Backbone shape and elastic energy for the base torsions ``x`` (an equilibrium).

    :param sample_step: spacing of recorded points on closed-form sections (m)
    :param record: whether to record backbone points (else only the tip pose)
    :return: (tip position (3,), tip rotation of tube 1's material frame (3 x 3),
        points (N x 3), stored elastic energy (J))
    """
    lengths, curved_lengths, precurvatures, bending, torsional = robot_rows(robot)
    n_seg, start, stop, kappa, present, total_bending = segments(
        q, lengths, curved_lengths, precurvatures, bending
    )
    capacity = 2
    if record:
        for k in range(n_seg):
            step = min(max_step, sample_step)
            capacity += int(math.ceil((stop[k] - start[k]) / step)) + 2
    points = np.zeros((capacity, 3))
    n_points = 1
    frame = np.eye(3)
    position = np.zeros(3)
    theta = np.empty(3)
    torsion = np.empty(3)
    for i in range(3):
        torsion[i] = x[i]
        theta[i] = q[3 + i] - q[i] * x[i]
    energy = transmission_energy(x, q, lengths, curved_lengths, precurvatures, bending,
                                 torsional)
    y = np.zeros(SHAPE_SIZE)
    k1 = np.zeros(SHAPE_SIZE)
    k2 = np.zeros(SHAPE_SIZE)
    k3 = np.zeros(SHAPE_SIZE)
    k4 = np.zeros(SHAPE_SIZE)
    stage_y = np.zeros(SHAPE_SIZE)
    for k in range(n_seg):
        length = stop[k] - start[k]
        coupling, coupled = coupling_matrix(kappa[k], total_bending[k], bending, torsional)
        if not coupled:
            # Constant torsions and at most one curved tube: an exact screw motion.
            energy += length * bending_energy_density(theta, kappa[k], total_bending[k], bending)
            curved = -1
            for i in range(3):
                if present[k, i] > 0.0:
                    energy += length * 0.5 * torsional[i] * torsion[i] * torsion[i]
                if kappa[k, i] != 0.0:
                    curved = i
            n_sub = max(1, int(math.ceil(length / sample_step - 1e-9))) if record else 1
            h = length / n_sub
            for _ in range(n_sub):
                if curved < 0:
                    position = position + h * frame[:, 2]
                else:
                    material = frame @ _rz(theta[curved])
                    material, position = _screw(
                        material, position,
                        bending[curved] * kappa[k, curved] / total_bending[k],
                        torsion[curved], h,
                    )
                    theta[curved] += h * torsion[curved]
                    frame = material @ _rz(-theta[curved])
                for i in range(3):
                    if present[k, i] > 0.0 and i != curved:
                        theta[i] += h * torsion[i]
                if record:
                    points[n_points] = position
                    n_points += 1
            continue
        # Recording refines the steps to the sample spacing (the tip moves by far below 1 um).
        step = min(max_step, sample_step) if record else max_step
        n_steps = max(1, int(math.ceil(length / step - 1e-9)))
        h = length / n_steps
        for i in range(3):
            y[i] = theta[i]
            y[3 + i] = torsion[i]
            y[15 + i] = position[i]
            for c in range(3):
                y[6 + 3 * i + c] = frame[i, c]
        y[18] = 0.0
        args = (coupling, present[k], kappa[k], total_bending[k], bending, torsional)
        for _ in range(n_steps):
            _shape_rates(y, k1, *args)
            _stage(y, 0.5 * h, k1, stage_y, SHAPE_SIZE)
            _shape_rates(stage_y, k2, *args)
            _stage(y, 0.5 * h, k2, stage_y, SHAPE_SIZE)
            _shape_rates(stage_y, k3, *args)
            _stage(y, h, k3, stage_y, SHAPE_SIZE)
            _shape_rates(stage_y, k4, *args)
            _rk4_combine(y, h, k1, k2, k3, k4, SHAPE_SIZE)
            if record:
                points[n_points] = y[15:18]
                n_points += 1
        energy += y[18]
        for i in range(3):
            theta[i] = y[i]
            torsion[i] = y[3 + i]
            position[i] = y[15 + i]
            for c in range(3):
                frame[i, c] = y[6 + 3 * i + c]
        # RK4 drifts off SO(3) by ~1e-8: one Newton step of the polar decomposition removes it.
        frame = frame @ (1.5 * np.eye(3) - 0.5 * (frame.T @ frame))
    return position, frame @ _rz(theta[0]), points[:n_points], energy


@njit(cache=True)
def solve(q, x0, use_warm_start, robot, max_step, tolerance, max_iterations, grid_phase,
          max_phase_step):
    """Warm continuation, or the minimum-energy equilibrium, and its tip pose.

    :return: (x, converged, residual, det, energy, snapped, position, rotation)
    """
    if use_warm_start:
        x, status, residual, det, _ = newton(
            x0, q, robot, max_step, tolerance, max_iterations, True, max_phase_step
        )
        if status == STATUS_CONVERGED:
            position, rotation, _, energy = shape(x, q, robot, max_step, 1.0, False)
            return x, True, residual, det, energy, False, position, rotation
    count, roots, residuals, dets, energies = find_equilibria(
        q, robot, max_step, tolerance, max_iterations, grid_phase, 16
    )
    if count == 0:
        nan3 = np.full(3, np.nan)
        return nan3, False, np.inf, np.nan, np.nan, use_warm_start, nan3, np.full((3, 3), np.nan)
    best = -1
    for r in range(count):
        if dets[r] > 0.0 and (best < 0 or energies[r] < energies[best]):
            best = r
    if best < 0:
        best = int(np.argmin(energies[:count]))
    x = roots[best].copy()
    position, rotation, _, _ = shape(x, q, robot, max_step, 1.0, False)
    return (x, True, residuals[best], dets[best], energies[best], use_warm_start, position,
            rotation)


@njit(cache=True)
def solve_batch(joints, warm, use_warm_start, robot, max_step, tolerance, max_iterations,
                grid_phase, max_phase_step):
    n = joints.shape[0]
    x_out = np.empty((n, 3))
    converged = np.zeros(n, dtype=np.bool_)
    residual = np.empty(n)
    det = np.empty(n)
    energy = np.empty(n)
    snapped = np.zeros(n, dtype=np.bool_)
    position = np.empty((n, 3))
    rotation = np.empty((n, 3, 3))
    for k in range(n):
        x, ok, res, d, e, snap, p, rot = solve(
            joints[k], warm[k], use_warm_start, robot, max_step, tolerance, max_iterations,
            grid_phase, max_phase_step,
        )
        x_out[k] = x
        converged[k] = ok
        residual[k] = res
        det[k] = d
        energy[k] = e
        snapped[k] = snap
        position[k] = p
        rotation[k] = rot
    return x_out, converged, residual, det, energy, snapped, position, rotation


@njit(cache=True)
def joints_valid(joints, lengths, tolerance):
    for value in joints:
        if not math.isfinite(value):
            return False
    b1, b2, b3 = joints[0], joints[1], joints[2]
    e1, e2, e3 = lengths[0] + b1, lengths[1] + b2, lengths[2] + b3
    return (b3 <= tolerance and b2 <= b3 + tolerance and b1 <= b2 + tolerance
            and e3 >= -tolerance and e2 >= e3 - tolerance and e1 >= e2 - tolerance)


@njit(cache=True)
def project_extensions(beta, lengths):
    """Euclidean projection of beta onto eqs. 3-4.

    In z = (beta_3, beta_3 - beta_2, beta_2 - beta_1) the valid set is the box
    [-L_3, 0] x [0, L_2 - L_3] x [0, L_1 - L_2]; the projection is found by enumerating which
    bound (or none) is active for each z coordinate and keeping the closest feasible candidate.
    """
    lower = np.array([-lengths[2], 0.0, 0.0])
    upper = np.array([0.0, lengths[1] - lengths[2], lengths[0] - lengths[1]])
    gaps = np.array([beta[2], beta[2] - beta[1], beta[1] - beta[0]])
    if np.all(gaps >= lower) and np.all(gaps <= upper):
        return beta.copy()  # already valid: its own projection
    # beta = T z
    transform = np.array([[1.0, -1.0, -1.0], [1.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    best = np.zeros(3)
    best_distance = np.inf
    z = np.zeros(3)
    for code in range(27):
        states = np.array([code % 3, (code // 3) % 3, code // 9])
        free = np.zeros(3, dtype=np.bool_)
        for c in range(3):
            if states[c] == 1:
                z[c] = lower[c]
            elif states[c] == 2:
                z[c] = upper[c]
            else:
                free[c] = True
                z[c] = 0.0
        n_free = int(free.sum())
        if n_free > 0:
            columns = np.where(free)[0]
            sub = transform[:, columns]
            target = beta - transform @ z
            z_free = np.linalg.solve(sub.T @ sub, sub.T @ target)
            for m in range(n_free):
                z[columns[m]] = z_free[m]
        feasible = True
        for c in range(3):
            if z[c] < lower[c] - 1e-12 or z[c] > upper[c] + 1e-12:
                feasible = False
        if not feasible:
            continue
        candidate = transform @ np.minimum(np.maximum(z, lower), upper)
        distance = np.sum((candidate - beta) ** 2)
        if distance < best_distance:
            best_distance = distance
            best = candidate
    return best


@njit(cache=True)
def walk(q, increment, substeps, x0, robot, max_step, tolerance, max_iterations, grid_phase,
         max_phase_step):
    """Apply ``increment`` ``substeps`` times, each projected onto the valid joints (rotations
    wrapped) and solved by continuation; stops before a substep the model cannot solve.

    :return: (joints, x, converged, residual, det, energy, snapped (any substep), position,
        rotation) of the last solved substep
    """
    joints = q.copy()
    x = x0.copy()
    converged = True
    snapped = False
    residual = 0.0
    det = 0.0
    energy = 0.0
    position = np.full(3, np.nan)
    rotation = np.full((3, 3), np.nan)
    for _ in range(substeps):
        target = clip_joints(joints + increment, robot[0])
        new_x, ok, res, d, e, snap, p, rot = solve(
            target, x, True, robot, max_step, tolerance, max_iterations, grid_phase,
            max_phase_step,
        )
        if not ok:
            converged = False
            break
        snapped = snapped or snap
        joints = target
        x = new_x
        residual, det, energy, position, rotation = res, d, e, p, rot
    return joints, x, converged, residual, det, energy, snapped, position, rotation


@njit(cache=True)
def clip_joints(joints, lengths):
    """Nearest valid joints: extensions projected onto eqs. 3-4, rotations wrapped to
    [-pi, pi)."""
    clipped = np.empty(6)
    clipped[:3] = project_extensions(joints[:3].copy(), lengths)
    for i in range(3, 6):
        clipped[i] = (joints[i] + math.pi) % (2.0 * math.pi) - math.pi
    return clipped
