"""Compiled hot path of the spatial multi-tube CTR: RK4 shooting with variational equations.

The model is the one of Dupont et al. 2010 and Rucker et al. 2010 (the thesis's reference [10])
written in a twist-free reference frame R(s) (a Bishop frame of the common backbone, u_z = 0),
so no single tube has to be present everywhere. Tube i's material frame is R Rz(psi_i).

State (size ``15 + 2 N``): p (3), R (9, row-major), m (3, total internal moment, base frame),
psi_i (N), u_iz (N), with n(s) the internal force (known: the tip force plus the point forces
distal to s) and, for the tubes present at s,

    u_xy  = (R^T m + sum EI_i Rz(psi_i) u*_i)_xy / sum EI_i      (bending, common centreline)
    p' = R e3,   R' = R [u]x,   m' = n x p',   psi_i' = u_iz,
    u_iz' = EI_i / GJ_i (u_ix u*_iy - u_iy u*_ix)                 (torsion, u*_i = (0, k_i, 0))

A tube that has ended keeps its psi and u_iz frozen, so the final state holds each tube's
distal values. Each shot also integrates tangent columns (the same RK4 on the variational
equations), so Newton and the compliance use exact derivatives of the discrete solution.
Column j starts from ``col_init[j]`` (a state perturbation) and differentiates along the
internal-force direction ``col_dn[j]``.

Tube table ``tubes[i]``: EI, GJ, s where the precurved part starts, s of the distal end,
radius at the start of the precurved part, d(radius)/ds, precurved flag.
"""
import math

import numpy as np

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is pinned in requirements.txt
    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda func: func

BASE = 15  # p (3), R (9), m (3); then psi (N) and u_z (N)
EI, GJ, CURVE_START, END, RADIUS, RADIUS_SLOPE, CURVED = range(7)


def state_size(n_tubes):
    """Length of one state block (the state or one tangent column) for ``n_tubes`` tubes."""
    return BASE + 2 * n_tubes


@njit(cache=True)
def _tube_terms(s, mid, y, tubes, bend, gain, cs, sn):
    """EI kappa, EI kappa / GJ and cos/sin of psi of each tube (kappa = 0 where it is absent);
    returns 1 / sum EI of the tubes present."""
    nt = tubes.shape[0]
    total_ei = 0.0
    for i in range(nt):
        cs[i] = math.cos(y[BASE + i])
        sn[i] = math.sin(y[BASE + i])
        bend[i] = 0.0
        gain[i] = 0.0
        if mid < tubes[i, END]:
            total_ei += tubes[i, EI]
            if tubes[i, CURVED] > 0.0 and mid > tubes[i, CURVE_START]:
                kappa = 1.0 / (tubes[i, RADIUS]
                               + tubes[i, RADIUS_SLOPE] * (s - tubes[i, CURVE_START]))
                bend[i] = tubes[i, EI] * kappa
                gain[i] = bend[i] / tubes[i, GJ]
    return 1.0 / total_ei


@njit(cache=True)
def _derivatives(s, mid, y, tubes, n, col_dn, ncol, out, bend, gain, cs, sn):
    nt = tubes.shape[0]
    size = BASE + 2 * nt
    inv_ei = _tube_terms(s, mid, y, tubes, bend, gain, cs, sn)
    mrx = y[3] * y[12] + y[6] * y[13] + y[9] * y[14]
    mry = y[4] * y[12] + y[7] * y[13] + y[10] * y[14]
    sum_x = 0.0
    sum_y = 0.0
    for i in range(nt):
        sum_x -= bend[i] * sn[i]
        sum_y += bend[i] * cs[i]
    ux = (mrx + sum_x) * inv_ei
    uy = (mry + sum_y) * inv_ei
    for a in range(3):
        r0 = y[3 + 3 * a]
        r1 = y[4 + 3 * a]
        r2 = y[5 + 3 * a]
        out[a] = r2
        out[3 + 3 * a] = -uy * r2
        out[4 + 3 * a] = ux * r2
        out[5 + 3 * a] = uy * r0 - ux * r1
    out[12] = n[1] * y[11] - n[2] * y[8]
    out[13] = n[2] * y[5] - n[0] * y[11]
    out[14] = n[0] * y[8] - n[1] * y[5]
    for i in range(nt):
        present = mid < tubes[i, END]
        out[BASE + i] = y[BASE + nt + i] if present else 0.0
        out[BASE + nt + i] = gain[i] * (cs[i] * ux + sn[i] * uy)
    for j in range(ncol):
        b = size * (j + 1)
        dmrx = 0.0
        dmry = 0.0
        for q in range(3):
            dmrx += y[b + 3 + 3 * q] * y[12 + q] + y[3 + 3 * q] * y[b + 12 + q]
            dmry += y[b + 4 + 3 * q] * y[12 + q] + y[4 + 3 * q] * y[b + 12 + q]
        dsum_x = 0.0
        dsum_y = 0.0
        for i in range(nt):
            weight = bend[i] * y[b + BASE + i]
            dsum_x -= weight * cs[i]
            dsum_y -= weight * sn[i]
        dux = (dmrx + dsum_x) * inv_ei
        duy = (dmry + dsum_y) * inv_ei
        for a in range(3):
            r0 = y[3 + 3 * a]
            r1 = y[4 + 3 * a]
            r2 = y[5 + 3 * a]
            d0 = y[b + 3 + 3 * a]
            d1 = y[b + 4 + 3 * a]
            d2 = y[b + 5 + 3 * a]
            out[b + a] = d2
            out[b + 3 + 3 * a] = -duy * r2 - uy * d2
            out[b + 4 + 3 * a] = dux * r2 + ux * d2
            out[b + 5 + 3 * a] = duy * r0 + uy * d0 - dux * r1 - ux * d1
        dn = col_dn[j]
        out[b + 12] = dn[1] * y[11] - dn[2] * y[8] + n[1] * y[b + 11] - n[2] * y[b + 8]
        out[b + 13] = dn[2] * y[5] - dn[0] * y[11] + n[2] * y[b + 5] - n[0] * y[b + 11]
        out[b + 14] = dn[0] * y[8] - dn[1] * y[5] + n[0] * y[b + 8] - n[1] * y[b + 5]
        for i in range(nt):
            present = mid < tubes[i, END]
            out[b + BASE + i] = y[b + BASE + nt + i] if present else 0.0
            out[b + BASE + nt + i] = gain[i] * ((cs[i] * uy - sn[i] * ux) * y[b + BASE + i]
                                                + cs[i] * dux + sn[i] * duy)


@njit(cache=True)
def _internal_force(mid, tip_force, point_s, point_f, n):
    for a in range(3):
        n[a] = tip_force[a]
    for k in range(point_s.shape[0]):
        if point_s[k] > mid:
            for a in range(3):
                n[a] += point_f[k, a]


@njit(cache=True)
def shoot(grid, tubes, y0, tip_force, point_s, point_f, col_dn, path):
    """RK4 from the base to the tip; returns the final state with its tangent columns.

    ``y0`` holds the initial state and columns (``(1 + ncol) * size``). ``path`` (len(grid) x
    size) receives the state at every node when it has that many rows.
    """
    ncol = col_dn.shape[0]
    total = y0.shape[0]
    size = total // (1 + ncol)
    y = y0.copy()
    k1 = np.empty(total)
    k2 = np.empty(total)
    k3 = np.empty(total)
    k4 = np.empty(total)
    trial = np.empty(total)
    nt = tubes.shape[0]
    bend = np.empty(nt)
    gain = np.empty(nt)
    cs = np.empty(nt)
    sn = np.empty(nt)
    n = np.empty(3)
    record = path.shape[0] == grid.shape[0]
    if record:
        for q in range(size):
            path[0, q] = y[q]
    for i in range(grid.shape[0] - 1):
        s = grid[i]
        h = grid[i + 1] - s
        mid = s + 0.5 * h
        _internal_force(mid, tip_force, point_s, point_f, n)
        _derivatives(s, mid, y, tubes, n, col_dn, ncol, k1, bend, gain, cs, sn)
        for q in range(total):
            trial[q] = y[q] + 0.5 * h * k1[q]
        _derivatives(mid, mid, trial, tubes, n, col_dn, ncol, k2, bend, gain, cs, sn)
        for q in range(total):
            trial[q] = y[q] + 0.5 * h * k2[q]
        _derivatives(mid, mid, trial, tubes, n, col_dn, ncol, k3, bend, gain, cs, sn)
        for q in range(total):
            trial[q] = y[q] + h * k3[q]
        _derivatives(s + h, mid, trial, tubes, n, col_dn, ncol, k4, bend, gain, cs, sn)
        for q in range(total):
            y[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        if record:
            for q in range(size):
                path[i + 1, q] = y[q]
    return y


@njit(cache=True)
def initial_state(tubes, alpha, x, ncol_extra):
    """State at s = 0 for the unknowns x = (m_x(0), m_y(0), u_1z(0) .. u_Nz(0)).

    Columns 0 .. 1 + N are the unknowns' unit perturbations; ``ncol_extra`` zero columns follow
    (load directions, seeded by their ``col_dn``). m_z(0) = sum GJ_i u_iz(0), which makes the
    axial component of the total moment the sum of the tubes' torsional moments.
    """
    nt = tubes.shape[0]
    size = BASE + 2 * nt
    nx = 2 + nt
    y = np.zeros(size * (1 + nx + ncol_extra))
    for c in range(1 + nx + ncol_extra):
        b = size * c
        y[b + 3] = 1.0 if c == 0 else 0.0
        y[b + 7] = y[b + 3]
        y[b + 11] = y[b + 3]
    y[12] = x[0]
    y[13] = x[1]
    for i in range(nt):
        y[BASE + i] = alpha[i]
        y[BASE + nt + i] = x[2 + i]
        y[14] += tubes[i, GJ] * x[2 + i]
    y[size * 1 + 12] = 1.0
    y[size * 2 + 13] = 1.0
    for i in range(nt):
        b = size * (3 + i)
        y[b + BASE + nt + i] = 1.0
        y[b + 14] = tubes[i, GJ]
    return y


@njit(cache=True)
def residual(y, tubes, tip_tube, tip_moment, scale_moment, length, ncol, out):
    """Distal conditions (dimensionless, rad) in ``out[0]``, their derivatives along the first
    ``ncol`` columns in ``out[1:]`` (the transposed Jacobian).

    Bending: (R^T (m - M))_xy = 0 at the tip; torsion: u_iz = 0 at each tube's distal end, except
    the tip tube, whose GJ u_z equals the axial component of the tip moment M.
    """
    nt = tubes.shape[0]
    size = BASE + 2 * nt
    for c in range(ncol + 1):
        b = size * c
        ex = 0.0
        ey = 0.0
        axial = 0.0
        for q in range(3):
            excess = y[12 + q] - tip_moment[q]
            ex += y[b + 3 + 3 * q] * excess
            ey += y[b + 4 + 3 * q] * excess
            axial += y[b + 5 + 3 * q] * tip_moment[q]
            if c > 0:
                ex += y[3 + 3 * q] * y[b + 12 + q]
                ey += y[4 + 3 * q] * y[b + 12 + q]
        out[c, 0] = ex * scale_moment
        out[c, 1] = ey * scale_moment
        for i in range(nt):
            target = axial / tubes[i, GJ] if i == tip_tube else 0.0
            out[c, 2 + i] = (y[b + BASE + nt + i] - target) * length


@njit(cache=True)
def newton(grid, tubes, alpha, tip_tube, tip_force, tip_moment, point_s, point_f, x0,
           scale_moment, xtol, max_iter):
    """Newton with backtracking on the base unknowns.

    Returns (x, converged, shots, final y, det of the Jacobian at y); the determinant's sign is
    what the stability report reads.
    """
    nt = tubes.shape[0]
    nx = 2 + nt
    length = grid[-1]
    col_dn = np.zeros((nx, 3))
    no_path = np.empty((0, BASE + 2 * nt))
    out = np.empty((nx + 1, nx))
    x = x0.copy()
    y = shoot(grid, tubes, initial_state(tubes, alpha, x, 0), tip_force, point_s, point_f,
              col_dn, no_path)
    residual(y, tubes, tip_tube, tip_moment, scale_moment, length, nx, out)
    shots = 1
    size = BASE + 2 * nt
    for _ in range(max_iter):
        if not np.all(np.isfinite(out)):
            return x, False, shots, y, 0.0
        r = out[0].copy()
        step = np.linalg.solve(out[1:].T.copy(), -r)
        # the tip moves by the Newton step times its sensitivity: stop when that is below xtol
        change = 0.0
        for a in range(12):
            moved = 0.0
            for j in range(nx):
                moved += y[size * (j + 1) + a] * step[j]
            change += abs(moved) * (1.0 if a < 3 else length)
        if change <= xtol:
            return x, True, shots, y, np.linalg.det(out[1:].T.copy())
        merit = np.sum(r * r)
        scale = 1.0
        accepted = False
        for _ in range(12):
            trial_x = x + scale * step
            trial = shoot(grid, tubes, initial_state(tubes, alpha, trial_x, 0), tip_force,
                          point_s, point_f, col_dn, no_path)
            shots += 1
            residual(trial, tubes, tip_tube, tip_moment, scale_moment, length, nx, out)
            if np.all(np.isfinite(out[0])) and np.sum(out[0] * out[0]) < merit:
                accepted = True
                break
            scale *= 0.5
        if not accepted:
            return x, False, shots, y, 0.0
        x = trial_x
        y = trial
    return x, False, shots, y, 0.0


@njit(cache=True)
def first_guess(coarse_grid, tubes, alpha, tip_tube, total_force, tip_moment):
    """Base unknowns of the tip wrench carried rigidly by the unloaded shape (exact as the load
    goes to zero): m(0) = M + p_free(L) x F, its axial part in the tip tube's torsion."""
    nt = tubes.shape[0]
    size = BASE + 2 * nt
    x = np.zeros(2 + nt)
    free = shoot(coarse_grid, tubes, initial_state(tubes, alpha, x, 0)[:size], np.zeros(3),
                 np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.empty((0, size)))
    f = total_force
    x[0] = tip_moment[0] + free[1] * f[2] - free[2] * f[1]
    x[1] = tip_moment[1] + free[2] * f[0] - free[0] * f[2]
    x[2 + tip_tube] = (tip_moment[2] + free[0] * f[1] - free[1] * f[0]) / tubes[tip_tube, GJ]
    return x
