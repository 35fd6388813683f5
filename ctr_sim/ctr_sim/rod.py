"""Tip-loaded rod boundary value problem, Eq. (2.1)-(2.4) and (2.10).

One functional entry point, :func:`solve_rod`, in the manner of ``scipy.integrate.solve_bvp``:
inputs are checked up front, the answer is a :class:`RodSolution` with ``success`` and
``message``. A load that does not converge is flagged and its numbers are NaN, never a wrong
answer.

The method is shooting on the single unknown base moment m(0) with Newton on exact
sensitivities (the variational equations integrated alongside), fixed-step RK4 on a grid that
contains every requested arc length, and continuation in load when Newton alone fails.
"""
from dataclasses import dataclass, field
import math

import numpy as np

from . import _kernels
from .cli_util import InputError

#: Default RK4 steps over the tube; 64 steps give < 1e-9 m tip error on the Table 2.4 tube
#: up to 100 mN (see tests/test_rod.py), at a few microseconds a shot.
DEFAULT_STEPS = 64
DEFAULT_XTOL = 1e-12
MAX_ITERATIONS = 30
MAX_CONTINUATION = 64
#: Largest change of the tangent angle, or of sqrt(|f|/EI) s, allowed in one RK4 step (rad).
#: Loads that need it get more steps, so a large load is resolved rather than aliased.
MAX_STEP_ANGLE = 0.05


def required_steps(tube, force=0.0, moment=0.0):
    """RK4 steps that resolve the tube's precurvature and a load of this size (N, N m)."""
    ei_min = min(tube.flexural_rigidity_base, tube.flexural_rigidity_tip)
    curvature = float(np.max(np.abs(tube.precurvature([0.0, tube.length])))) \
        + abs(moment) / ei_min + math.sqrt(abs(force) / ei_min)
    return math.ceil(tube.length * curvature / MAX_STEP_ANGLE)


def integration_grid(length, s_eval=None, steps=DEFAULT_STEPS):
    """RK4 nodes on [0, length] that include every ``s_eval`` point.

    Returns ``(grid, index)`` with ``grid[index] == s_eval``. Each interval between requested
    points gets ``ceil(width / (length / steps))`` equal steps.
    """
    s_eval = np.array([length] if s_eval is None else s_eval, dtype=float).ravel()
    if s_eval.size == 0:
        raise InputError("s_eval: expected at least one arc length")
    if not np.all(np.isfinite(s_eval)) or s_eval.min() < 0.0 or \
            s_eval.max() > length * (1 + 1e-12):
        raise InputError(f"s_eval: expected arc lengths in [0, {length!r}] m")
    s_eval = np.minimum(s_eval, length)
    knots = np.unique(np.concatenate(([0.0, length], s_eval)))
    h_max = length / steps
    pieces = [np.array([0.0])]
    for a, b in zip(knots[:-1], knots[1:]):
        n = max(1, math.ceil((b - a) / h_max - 1e-9))
        pieces.append(np.linspace(a, b, n + 1)[1:])
    grid = np.concatenate(pieces)
    # knots are hit exactly by construction; map each requested s to its node
    index = np.searchsorted(grid, s_eval - 1e-15 * length)
    index = np.clip(index, 0, grid.size - 1)
    return grid, index


def _loads(fx, fy, mt):
    try:
        arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (fx, fy, mt)))
    except ValueError:
        raise InputError("fx, fy, mt: expected scalars or arrays of one broadcastable shape") \
            from None
    for name, value in zip(("fx", "fy", "mt"), arrays):
        if not np.all(np.isfinite(value)):
            raise InputError(f"{name}: expected finite numbers (N or N m)")
    return [np.ascontiguousarray(a.ravel()) for a in arrays], arrays[0].shape


@dataclass
class RodSolution:
    """Solution of the tip-loaded rod BVP for a batch of loads.

    Attributes
    ----------
    success : bool
        True when every load converged.
    message : str
        What went wrong, or that all converged.
    converged : ndarray of bool, shape (batch,)
    iterations : ndarray of int, shape (batch,)
        RK4 shots spent on each load (Newton, line search and continuation).
    base_moment : ndarray, shape (batch,)
        m(0) in N m.
    s : ndarray, shape (n_eval,)
        Arc lengths at which the shape is given.
    theta, x, y, m : ndarray, shape (batch, n_eval)
        Tangent angle (rad), position (m) and bending moment (N m) at ``s`` in the base frame.
    tip : ndarray, shape (batch, 3)
        Tip pose (x_t, y_t, theta_t).
    compliance : ndarray, shape (batch, 3, 3) or None
        d(x_t, y_t, theta_t) / d(fx, fy, m_t) when requested: the inverse Cartesian stiffness.
    """

    success: bool
    message: str
    converged: np.ndarray
    iterations: np.ndarray
    base_moment: np.ndarray
    s: np.ndarray
    theta: np.ndarray
    x: np.ndarray
    y: np.ndarray
    m: np.ndarray
    tip: np.ndarray
    compliance: np.ndarray | None = field(default=None)


def _compliance(tips):
    """Tip compliance from the tangent columns (m0, fx, fy) by the implicit function theorem."""
    def column(j):
        b = _kernels.STATE * (1 + j)
        return tips[:, [b + 1, b + 2, b]], tips[:, b + 3]   # (x, y, theta), m at the tip

    pose_m0, moment_m0 = column(0)
    result = np.empty((tips.shape[0], 3, 3))
    for j, name in ((0, "fx"), (1, "fy")):
        pose_f, moment_f = column(j + 1)
        result[:, :, j] = pose_f - pose_m0 * (moment_f / moment_m0)[:, None]
    result[:, :, 2] = pose_m0 / moment_m0[:, None]   # dm(S)/dm_t = 1 through m0
    return result


def solve_rod(tube, fx=0.0, fy=0.0, mt=0.0, s_eval=None, *, compliance=False,
              steps=DEFAULT_STEPS, xtol=DEFAULT_XTOL, m0_guess=None):
    """Solve the rod clamped at s = 0 under a tip force (fx, fy) and tip moment m_t.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
    fx, fy : float or array_like
        Tip force in N in the base frame (any broadcastable shapes; a batch of loads).
    mt : float or array_like
        Tip moment in N m, counter-clockwise positive (Eq. 2.1).
    s_eval : array_like, optional
        Arc lengths in [0, S] at which to return the shape; default the tip only.
    compliance : bool
        Also return the 3x3 tip compliance d(tip pose)/d(wrench) of each load.
    steps : int
        Least number of RK4 steps over the tube length; more are taken when the load or the
        precurvature needs them (:func:`required_steps`).
    xtol : float
        Newton stops when its next step would move the tip less than this (m).
    m0_guess : array_like, optional
        Warm start for the base moment (e.g. the previous solution in a loop).

    Returns
    -------
    RodSolution
    """
    if not isinstance(steps, (int, np.integer)) or steps < 4:
        raise InputError(f"steps: expected an integer >= 4, got {steps!r}")
    if not (math.isfinite(xtol) and xtol > 0):
        raise InputError(f"xtol: expected a tolerance > 0 in m, got {xtol!r}")
    (fx, fy, mt), shape = _loads(fx, fy, mt)
    steps = max(steps, required_steps(tube, np.max(np.hypot(fx, fy)),
                                      np.max(np.abs(mt)) + np.max(np.hypot(fx, fy)) * tube.length))
    grid, index = integration_grid(tube.length, s_eval, steps)
    params = tube.kernel_parameters()
    if m0_guess is None:
        # rigid-body estimate from the unloaded tip: exact as the load goes to zero
        free = _kernels.shoot(grid, params, 0.0, 0.0, 0.0, np.zeros((0, 3)), 0,
                              np.empty((0, 4)))
        m0_guess = mt + fy * free[1] - fx * free[2]
    else:
        m0_guess = np.ascontiguousarray(np.broadcast_to(np.asarray(m0_guess, float),
                                                        shape).ravel())
    cols = np.eye(3) if compliance else np.eye(3)[:1]
    batch = fx.size
    paths = np.empty((batch, grid.size, 4))
    tips = np.empty((batch, 4 + 4 * cols.shape[0]))
    m0, converged, shots = _kernels.solve_rod_batch(
        grid, params, fx, fy, mt, m0_guess, xtol, MAX_ITERATIONS, MAX_CONTINUATION,
        cols, cols.shape[0], paths, tips)
    shape_at = paths[:, index, :]
    shape_at[~converged] = np.nan
    tips[~converged] = np.nan
    m0 = np.where(converged, m0, np.nan)
    failed = np.flatnonzero(~converged)
    message = ("all loads converged" if failed.size == 0 else
               f"{failed.size} of {batch} loads did not converge (first: index {failed[0]}, "
               f"fx={fx[failed[0]]!r} N, fy={fy[failed[0]]!r} N, mt={mt[failed[0]]!r} N m)")
    return RodSolution(
        success=bool(failed.size == 0), message=message,
        converged=converged.reshape(shape), iterations=shots.reshape(shape),
        base_moment=m0.reshape(shape), s=grid[index],
        theta=shape_at[:, :, 0].reshape(shape + (-1,)), x=shape_at[:, :, 1].reshape(shape + (-1,)),
        y=shape_at[:, :, 2].reshape(shape + (-1,)), m=shape_at[:, :, 3].reshape(shape + (-1,)),
        tip=tips[:, [1, 2, 0]].reshape(shape + (3,)),
        compliance=_compliance(tips).reshape(shape + (3, 3)) if compliance else None)


def unloaded_shape(tube, s_eval=None, steps=DEFAULT_STEPS):
    """Shape with no load (m = 0 everywhere): returns (theta, x, y) at ``s_eval``."""
    solution = solve_rod(tube, 0.0, 0.0, 0.0, s_eval, steps=steps)
    return solution.theta, solution.x, solution.y
