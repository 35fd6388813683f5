"""Compiled hot path: RK4 shooting for the tip-loaded rod, Eq. (2.1)-(2.2) / (2.10).

State along the rod: theta, x, y, m with
    theta' = m / EI(s) + 1 / r(s),   x' = cos theta,   y' = sin theta,
    m'     = fx sin theta - fy cos theta          (the derivative of m(s) in Eq. 2.1),
clamped at s = 0 (theta = x = y = 0) and m(S) = m_t. The one unknown is the base moment m(0).

Each shot also integrates tangent columns (the variational equations), so Newton and the tip
compliance use exact sensitivities of the discrete solution. A column j is defined by
``cols[j] = (dm0, dfx, dfy)``: its initial moment perturbation and the load direction it
differentiates along.

Without numba the same functions run as plain Python (slow, but identical results).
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

STATE = 4  # theta, x, y, m
#: Newton also stops when its step is within this many units of round-off of m0 and the tip it
#: would move is below ROUNDOFF_TIP_CHANGE S: under a large tension dm(S)/dm0 grows like
#: exp(S sqrt(|f|/EI)), and the last bit of m0 then moves the tip more than ``xtol``.
M0_ROUNDOFF = 8.0 * 2.220446049250313e-16
ROUNDOFF_TIP_CHANGE = 1e-8


@njit(cache=True)
def _derivatives(s, state, fx, fy, params, cols, ncol, out):
    ei = params[1] + params[2] * s
    precurvature = params[5] / (params[3] + params[4] * s)
    theta = state[0]
    moment = state[3]
    c = math.cos(theta)
    sn = math.sin(theta)
    out[0] = moment / ei + precurvature
    out[1] = c
    out[2] = sn
    out[3] = fx * sn - fy * c
    gain = fx * c + fy * sn
    for j in range(ncol):
        b = STATE + STATE * j
        dtheta = state[b]
        out[b] = state[b + 3] / ei
        out[b + 1] = -sn * dtheta
        out[b + 2] = c * dtheta
        out[b + 3] = gain * dtheta + cols[j, 1] * sn - cols[j, 2] * c


@njit(cache=True)
def shoot(grid, params, m0, fx, fy, cols, ncol, path):
    """Integrate from the clamp to the tip; return the state and tangents at s = S.

    ``path`` (len(grid) x 4) receives theta, x, y, m at every grid node when it has rows.
    """
    n = STATE + STATE * ncol
    state = np.zeros(n)
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    trial = np.empty(n)
    state[3] = m0
    for j in range(ncol):
        state[STATE + STATE * j + 3] = cols[j, 0]
    record = path.shape[0] == grid.shape[0]
    if record:
        for q in range(STATE):
            path[0, q] = state[q]
    for i in range(grid.shape[0] - 1):
        s = grid[i]
        h = grid[i + 1] - s
        _derivatives(s, state, fx, fy, params, cols, ncol, k1)
        for q in range(n):
            trial[q] = state[q] + 0.5 * h * k1[q]
        _derivatives(s + 0.5 * h, trial, fx, fy, params, cols, ncol, k2)
        for q in range(n):
            trial[q] = state[q] + 0.5 * h * k2[q]
        _derivatives(s + 0.5 * h, trial, fx, fy, params, cols, ncol, k3)
        for q in range(n):
            trial[q] = state[q] + h * k3[q]
        _derivatives(s + h, trial, fx, fy, params, cols, ncol, k4)
        for q in range(n):
            state[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        if record:
            for q in range(STATE):
                path[i + 1, q] = state[q]
    return state


@njit(cache=True)
def _newton_rod(grid, params, fx, fy, mt, m0, xtol, max_iter, col_m0, path):
    """Newton on the base moment with backtracking; returns (m0, converged, shots, tip).

    Every shot records into ``path``, so on success it holds the shape of the returned m0.
    """
    length = params[0]
    tip = shoot(grid, params, m0, fx, fy, col_m0, 1, path)
    residual = tip[3] - mt
    shots = 1
    for _ in range(max_iter):
        slope = tip[7]
        if not (math.isfinite(residual) and math.isfinite(slope)) or slope == 0.0:
            return m0, False, shots, tip
        step = -residual / slope
        # the tip moves by the Newton step times its sensitivity: stop when that is below xtol
        tip_change = abs(step) * (abs(tip[5]) + abs(tip[6]) + length * abs(tip[4]))
        if tip_change <= xtol:
            return m0, True, shots, tip
        if abs(step) <= M0_ROUNDOFF * abs(m0) and tip_change <= ROUNDOFF_TIP_CHANGE * length:
            return m0, True, shots, tip
        scale = 1.0
        for _ in range(12):
            trial_tip = shoot(grid, params, m0 + scale * step, fx, fy, col_m0, 1, path)
            shots += 1
            trial_residual = trial_tip[3] - mt
            if math.isfinite(trial_residual) and abs(trial_residual) < abs(residual):
                break
            scale *= 0.5
        else:
            return m0, False, shots, tip
        m0 += scale * step
        tip = trial_tip
        residual = trial_residual
    return m0, False, shots, tip


@njit(cache=True)
def _continuation(grid, params, fx, fy, mt, m0_rate, xtol, controls, col_m0, path):
    """Follow the equilibrium from zero load to (fx, fy, mt) in adaptive load fractions.

    ``m0_rate`` is dm0/dload fraction at zero load (the rigid-body moment of the load about the
    clamp), the first predictor; later steps extrapolate the last two. A step is accepted when
    Newton converges and the tip pose moves by at most ``controls[3]`` (rad, or lengths), so the
    path cannot jump to another branch; otherwise the fraction step is halved. ``controls`` =
    (iterations per step, shot budget, first fraction step, largest tip change, least step).
    Returns (m0, converged, shots, tip, reached fraction, budget exhausted).
    """
    length = params[0]
    max_iter = int(controls[0])
    max_shots = controls[1]
    step = controls[2]
    max_change = controls[3]
    least_step = controls[4]
    tip = shoot(grid, params, 0.0, 0.0, 0.0, col_m0, 1, path)
    shots = 1
    reached = 0.0
    m0 = 0.0
    rate = m0_rate
    while reached < 1.0:
        if shots >= max_shots:
            return m0, False, shots, tip, reached, True
        target = min(1.0, reached + step)
        guess = m0 + rate * (target - reached)
        trial_m0, ok, used, trial_tip = _newton_rod(grid, params, target * fx, target * fy,
                                                    target * mt, guess, xtol, max_iter, col_m0,
                                                    path)
        shots += used
        change = abs(trial_tip[0] - tip[0]) + (abs(trial_tip[1] - tip[1])
                                               + abs(trial_tip[2] - tip[2])) / length
        if ok and change <= max_change:
            rate = (trial_m0 - m0) / (target - reached)
            m0 = trial_m0
            tip = trial_tip
            reached = target
            step *= 2.0
        else:
            step *= 0.5
            if step < least_step:
                return m0, False, shots, tip, reached, False
    return m0, True, shots, tip, reached, False


@njit(cache=True)
def solve_rod_one(grid, params, fx, fy, mt, m0_guess, m0_rate, direct, xtol, max_iter,
                  controls, path):
    """Base moment for one load: Newton from ``m0_guess`` when ``direct``, else (or when that
    fails) continuation in load from the unloaded shape (:func:`_continuation`).

    Returns (m0, converged, shots, tip state, reached fraction, budget exhausted); ``path``
    holds the shape on success.
    """
    col_m0 = np.zeros((1, 3))
    col_m0[0, 0] = 1.0
    shots = 0
    if direct:
        m0, ok, shots, tip = _newton_rod(grid, params, fx, fy, mt, m0_guess, xtol, max_iter,
                                         col_m0, path)
        if ok:
            return m0, True, shots, tip, 1.0, False
    m0, ok, used, tip, reached, exhausted = _continuation(grid, params, fx, fy, mt, m0_rate,
                                                         xtol, controls, col_m0, path)
    return m0, ok, shots + used, tip, reached, exhausted


@njit(cache=True)
def solve_rod_batch(grid, index, params, fx, fy, mt, m0_guess, m0_rate, direct, xtol,
                    max_iter, controls, total_shots, cols):
    """Solve every load of a batch.

    Returns (m0, status, shots, shape, tip_pose, tips, reached): ``status`` is 0 (converged),
    1 (not converged) or 2 (work budget spent: this load's ``controls[1]`` shots or the batch's
    ``total_shots``); ``shape`` (batch x len(index) x 4) is the state at ``grid[index]``,
    ``tip_pose`` (batch x 3) the tip (x, y, theta), ``tips`` (batch x (4 + 4 ncol)) the tip
    state and tangent columns, ``reached`` the load fraction followed from zero. With more than
    the m0 column requested (compliance), one extra shot integrates them. Entries of loads
    that did not converge are NaN.
    """
    batch = fx.shape[0]
    ncol = cols.shape[0]
    m0_out = np.empty(batch)
    status = np.zeros(batch, dtype=np.int64)
    shots = np.zeros(batch, dtype=np.int64)
    reached = np.zeros(batch)
    shape = np.empty((batch, index.shape[0], STATE))
    tips = np.empty((batch, STATE + STATE * ncol))
    tip_pose = np.empty((batch, 3))
    path = np.empty((grid.shape[0], STATE))
    spent = 0
    for b in range(batch):
        ok = False
        m0 = np.nan
        tip = np.empty(0)
        if spent < total_shots:
            m0, ok, used, tip, fraction, exhausted = solve_rod_one(
                grid, params, fx[b], fy[b], mt[b], m0_guess[b], m0_rate[b], direct[b], xtol,
                max_iter, controls, path)
            reached[b] = fraction
            if ok and ncol > 1:
                tip = shoot(grid, params, m0, fx[b], fy[b], cols, ncol, path)
                used += 1
            shots[b] = used
            spent += used
            status[b] = 0 if ok else (2 if exhausted else 1)
        else:
            status[b] = 2
        m0_out[b] = m0 if ok else np.nan
        for k in range(index.shape[0]):
            for q in range(STATE):
                shape[b, k, q] = path[index[k], q] if ok else np.nan
        for q in range(tips.shape[1]):
            tips[b, q] = tip[q] if ok and q < tip.shape[0] else np.nan
        tip_pose[b, 0] = tips[b, 1]
        tip_pose[b, 1] = tips[b, 2]
        tip_pose[b, 2] = tips[b, 0]
    return m0_out, status, shots, shape, tip_pose, tips, reached


@njit(cache=True)
def _contact_residual(tip, q1, q2, wall_x, ke, length, ei_ref):
    """Residuals in metres: tip moment (scaled by S^2/EI) and wall compatibility (Eq. 4.1)."""
    c = math.cos(q2)
    sn = math.sin(q2)
    tip_world_x = (q1 + tip[1]) * c - tip[2] * sn
    return tip[3] * length * length / ei_ref, tip_world_x - wall_x


@njit(cache=True)
def solve_contact_one(grid, params, q1, q2, wall_x, ke, m0, force, xtol, max_iter,
                      max_continuation, free_world_x, max_shots):
    """Base moment and normal force of a tip pressed on the spring wall X = wall_x.

    Unknowns (m0, force): the tip moment vanishes (point contact) and the tip sits on the
    displaced wall, X_tip - wall_x - force / ke = 0 (Eq. 4.1-4.3). Written with 1/ke the
    Jacobian stays regular from soft walls to nearly rigid ones.
    Stops, not converged, once ``max_shots`` RK4 shots are spent.
    Returns (m0, force, converged, shots, tip state).
    """
    length = params[0]
    ei_ref = params[1]
    c = math.cos(q2)
    sn = math.sin(q2)
    cols = np.zeros((2, 3))
    cols[0, 0] = 1.0
    cols[1, 1] = -c  # d(fx)/d(force): the wall pushes the tip toward -X
    cols[1, 2] = sn
    no_path = np.empty((0, STATE))
    tip = np.zeros(STATE + 2 * STATE)
    shots = 0
    steps = 1
    start_m0 = m0
    start_force = force
    while steps <= max_continuation:
        m0 = start_m0
        force = start_force
        ok = True
        for i in range(1, steps + 1):
            # continuation in wall position, from the free tip toward the real wall
            wall = free_world_x + (wall_x - free_world_x) * i / steps if steps > 1 else wall_x
            ok = False
            tip = shoot(grid, params, m0, -force * c, force * sn, cols, 2, no_path)
            shots += 1
            r1, r2 = _contact_residual(tip, q1, q2, wall, ke, length, ei_ref)
            r2 -= force / ke
            for _ in range(max_iter):
                if shots >= max_shots:
                    return m0, force, False, shots, tip
                scale_m = length * length / ei_ref
                a11 = tip[7] * scale_m
                a12 = tip[11] * scale_m
                a21 = tip[5] * c - tip[6] * sn
                a22 = tip[9] * c - tip[10] * sn - 1.0 / ke
                det = a11 * a22 - a12 * a21
                if not (math.isfinite(det) and math.isfinite(r1) and math.isfinite(r2)) \
                        or det == 0.0:
                    break
                d_m0 = (-r1 * a22 + r2 * a12) / det
                d_force = (r1 * a21 - r2 * a11) / det
                change = (abs(d_m0) * (abs(tip[5]) + abs(tip[6]) + length * abs(tip[4]))
                          + abs(d_force) * (abs(tip[9]) + abs(tip[10]) + length * abs(tip[8])
                                            + 1.0 / ke))
                if change <= xtol:
                    ok = True
                    break
                merit = r1 * r1 + r2 * r2
                scale = 1.0
                accepted = False
                for _ in range(12):
                    trial_m0 = m0 + scale * d_m0
                    trial_force = force + scale * d_force
                    trial = shoot(grid, params, trial_m0, -trial_force * c, trial_force * sn,
                                  cols, 2, no_path)
                    shots += 1
                    t1, t2 = _contact_residual(trial, q1, q2, wall, ke, length, ei_ref)
                    t2 -= trial_force / ke
                    if math.isfinite(t1) and math.isfinite(t2) and t1 * t1 + t2 * t2 < merit:
                        accepted = True
                        break
                    scale *= 0.5
                if not accepted:
                    break
                m0 = trial_m0
                force = trial_force
                tip = trial
                r1 = t1
                r2 = t2
            if not ok:
                break
        if ok:
            return m0, force, True, shots, tip
        steps *= 2
        start_m0 = 0.0
        start_force = 0.0
    return m0, force, False, shots, tip
