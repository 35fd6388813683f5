"""Tip-loaded rod boundary value problem, Eq. (2.1)-(2.4) and (2.10).

One functional entry point, :func:`solve_rod`, in the manner of ``scipy.integrate.solve_bvp``:
inputs are checked up front, the answer is a :class:`RodSolution` with ``success`` and
``message``. A load that does not converge is flagged and its numbers are NaN, never a wrong
answer.

The method is shooting on the single unknown base moment m(0) with Newton on exact
sensitivities (the variational equations integrated alongside), fixed-step RK4 on a grid that
contains every requested arc length, and continuation in load when Newton alone fails.
"""
import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from . import _kernels
from .validate import InputError

#: Least RK4 steps over the tube; :func:`required_steps` adds what the precurvature and the load
#: need, which keeps the tip error below 1e-9 m (tests/test_rod.py, against solve_bvp).
DEFAULT_STEPS = 16
#: Most RK4 steps over the tube (``steps`` and what the load asks for): bounds the work of a shot.
MAX_STEPS = 2**16
DEFAULT_XTOL = 1e-12
MAX_ITERATIONS = 30
#: Wall-position continuation steps of the contact solve (:mod:`ctr_sim.robot`).
MAX_CONTINUATION = 64
#: Largest change of the tangent angle, or of sqrt(|f|/EI) s, allowed in one RK4 step (rad).
#: Loads that need it get more steps, so a large load is resolved rather than aliased.
MAX_STEP_ANGLE = 0.08

#: Largest tip force accepted, as the load number |f| S^2 / EI_min (EI_min / S^2 is the force
#: scale of the tube; 100 is 12 N on the Table 2.4 tube, far past its elastic limit). Larger
#: loads are refused up front: their shape is resolved only by ever more steps.
MAX_FORCE_NUMBER = 1e2
#: Largest tip moment accepted, as |m_t| S / EI_min: the bending angle it causes (16 turns).
MAX_MOMENT_NUMBER = 1e2
#: Up to this load number Newton starts from the rigid-body guess (or the caller's warm start);
#: above it the rod has other (looped) equilibria that Newton can land on, so the solution is
#: followed by continuation in load from the unloaded shape (tests/test_bounded_solves.py maps
#: where a direct start leaves the branch).
DIRECT_FORCE_NUMBER = 1.0
#: Continuation in load: Newton iterations per step, the largest tip pose change per step (rad,
#: and lengths S for the position), and the least load fraction step before it gives up (a fold:
#: the branch of the unloaded shape turns back, the rod snaps through).
CONTINUATION_ITERATIONS = 8
CONTINUATION_MAX_CHANGE = 0.2
CONTINUATION_LEAST_STEP = 1e-6
#: Work budget in RK4 steps (about 0.2 us each): per load, and for one call (a batch), so that
#: every solve ends within seconds; loads past the budget come back not converged.
MAX_RK4_STEPS_PER_LOAD = 10_000_000
MAX_RK4_STEPS_PER_SOLVE = 25_000_000


def required_steps(tube, force: float = 0.0, moment: float = 0.0) -> int:
    """RK4 steps that resolve the tube's precurvature and a load of this size (N, N m).

    Rounded up to a multiple of 4, so that a load changing slowly (a 1 kHz loop) keeps its grid.
    A non-finite force or moment is refused with an InputError naming it.
    """
    for name, value in (("force", force), ("moment", moment)):
        if not math.isfinite(value):
            raise InputError(f"{name}: expected a finite tip load (N or N m), got {value!r}")
    ei_min = min(tube.flexural_rigidity_base, tube.flexural_rigidity_tip)
    precurvature = 0.0 if tube.is_straight else 1.0 / min(tube.radius_base, tube.radius_tip)
    curvature = precurvature + abs(moment) / ei_min + math.sqrt(abs(force) / ei_min)
    return 4 * math.ceil(tube.length * curvature / MAX_STEP_ANGLE / 4)


def integration_grid(length: float, s_eval=None, steps: int = DEFAULT_STEPS):
    """RK4 nodes on [0, length] that include every ``s_eval`` point.

    Returns ``(grid, index)`` with ``grid[index] == s_eval``. Each interval between requested
    points gets ``ceil(width / (length / steps))`` equal steps. Grids are cached (read-only).
    """
    if s_eval is None:
        return _uniform_grid(float(length), int(steps))
    return _cached_grid(float(length), tuple(np.asarray(s_eval, dtype=float).ravel()),
                        int(steps))


@lru_cache(maxsize=64)
def _unit_grid(steps):
    return np.linspace(0.0, 1.0, steps + 1)


@lru_cache(maxsize=1024)
def _uniform_grid(length, steps):
    """Equal steps and the tip only: the 1 kHz case, where the length may change every tick."""
    grid = length * _unit_grid(steps)
    grid[-1] = length
    index = np.array([steps])
    grid.flags.writeable = False
    index.flags.writeable = False
    return grid, index


@lru_cache(maxsize=256)
def _cached_grid(length, s_eval, steps):
    s_eval = np.array(s_eval, dtype=float)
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
    grid.flags.writeable = False
    index.flags.writeable = False
    return grid, index


@lru_cache(maxsize=256)
def _tube_constants(tube, steps):
    """Per tube: unloaded tip (x, y), packed kernel parameters, S^2 / EI_min, load limits."""
    grid, _ = integration_grid(tube.length, None, steps)
    params = tube.kernel_parameters()
    free = _kernels.shoot(grid, params, 0.0, 0.0, 0.0, np.zeros((0, 3)), 0, np.empty((0, 4)))
    ei_min = min(tube.flexural_rigidity_base, tube.flexural_rigidity_tip)
    return (float(free[1]), float(free[2]), params, tube.length**2 / ei_min,
            load_limits(tube))


@lru_cache(maxsize=1024)
def _controls(rk4_steps, first_step, budget):
    """Continuation controls of the kernel (read-only), for a grid of ``rk4_steps``."""
    controls = np.array([CONTINUATION_ITERATIONS, budget // rk4_steps, first_step,
                         CONTINUATION_MAX_CHANGE, CONTINUATION_LEAST_STEP])
    controls.flags.writeable = False
    return controls


#: "Newton first" flag of a single load (read-only, shared).
_DIRECT = {flag: np.array([flag]) for flag in (False, True)}
for _flag in _DIRECT.values():
    _flag.flags.writeable = False


def _loads(fx, fy, mt):
    """The loads as flat float arrays of one broadcast shape, checked finite."""
    if all(isinstance(value, (float, int)) and not isinstance(value, bool)
           for value in (fx, fy, mt)):
        # one load, the 1 kHz case: skip numpy's broadcasting machinery
        for name, value in zip(("fx", "fy", "mt"), (fx, fy, mt)):
            if not math.isfinite(value):
                raise InputError(f"{name}: expected finite numbers (N or N m)")
        loads = np.array([fx, fy, mt], dtype=float)
        return [loads[0:1], loads[1:2], loads[2:3]], ()
    arrays = [np.asarray(value, dtype=float) for value in (fx, fy, mt)]
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays))
    except ValueError:
        raise InputError("fx, fy, mt: expected scalars or arrays of one broadcastable shape") \
            from None
    flat = []
    for name, value in zip(("fx", "fy", "mt"), arrays):
        if not np.isfinite(value).all():
            raise InputError(f"{name}: expected finite numbers (N or N m)")
        flat.append(np.ascontiguousarray(np.broadcast_to(value, shape)).ravel())
    return flat, shape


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


#: Tangent columns (m0, fx, fy) integrated with the state; Newton needs only the first.
_COLUMNS = {False: np.eye(3)[:1].copy(), True: np.eye(3)}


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


def load_limits(tube) -> tuple[float, float]:
    """Largest tip force (N) and moment (N m) :func:`solve_rod` accepts for ``tube``.

    ``MAX_FORCE_NUMBER`` EI_min / S^2 and ``MAX_MOMENT_NUMBER`` EI_min / S.
    """
    ei_min = min(tube.flexural_rigidity_base, tube.flexural_rigidity_tip)
    return MAX_FORCE_NUMBER * ei_min / tube.length**2, MAX_MOMENT_NUMBER * ei_min / tube.length


def _check_load_size(limits, force, moment):
    """Refuse a largest force (N) or moment (N m) beyond ``limits`` (:func:`load_limits`)."""
    max_force, max_moment = limits
    if not force <= max_force:
        raise InputError(f"fx, fy: expected a tip force of at most {max_force:.6g} N for this "
                         f"tube (|f| S^2/EI <= {MAX_FORCE_NUMBER:g}), got {force:.6g} N")
    if not moment <= max_moment:
        raise InputError(f"mt: expected a tip moment of at most {max_moment:.6g} N m for this "
                         f"tube (|m_t| S/EI <= {MAX_MOMENT_NUMBER:g}), got {moment:.6g} N m")


def _failure_message(status, reached, fx, fy, mt):
    """Why loads failed: the count, the first one, and whether the budget or the branch ended."""
    failed = np.flatnonzero(status != 0)
    first = int(failed[0])
    load = f"fx={float(fx[first])!r} N, fy={float(fy[first])!r} N, mt={float(mt[first])!r} N m"
    if status[first] == 2:
        why = (f"the work budget ({MAX_RK4_STEPS_PER_LOAD:g} RK4 steps a load, "
               f"{MAX_RK4_STEPS_PER_SOLVE:g} a call) ran out")
    elif reached[first] > 0.0:
        why = (f"the equilibrium connected to the unloaded shape was followed to "
               f"{reached[first]:.4g} of the load only (a fold: the rod snaps through)")
    else:
        why = "Newton did not converge"
    return (f"{failed.size} of {fx.size} loads did not converge (first: index {first}, {load}; "
            f"{why})")


def solve_rod(tube, fx=0.0, fy=0.0, mt=0.0, s_eval=None, *, compliance: bool = False,
              steps: int = DEFAULT_STEPS, xtol: float = DEFAULT_XTOL,
              m0_guess=None) -> RodSolution:
    """Solve the rod clamped at s = 0 under a tip force (fx, fy) and tip moment m_t.

    The answer is the equilibrium connected to the unloaded shape by continuation in load:
    loads up to ``DIRECT_FORCE_NUMBER`` start Newton from the rigid-body guess (or
    ``m0_guess``), larger ones follow the load up from zero. A load whose branch ends in a fold
    before the full load, or that exceeds the work budget, comes back not converged.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
    fx, fy : float or array_like
        Tip force in N in the base frame (any broadcastable shapes; a batch of loads), at most
        :func:`load_limits` in magnitude.
    mt : float or array_like
        Tip moment in N m, counter-clockwise positive (Eq. 2.1).
    s_eval : array_like, optional
        Arc lengths in [0, S] at which to return the shape; default the tip only.
    compliance : bool
        Also return the 3x3 tip compliance d(tip pose)/d(wrench) of each load.
    steps : int
        Least number of RK4 steps over the tube length, in [4, MAX_STEPS]; more are taken when
        the load or the precurvature needs them (:func:`required_steps`).
    xtol : float
        Newton stops when its next step would move the tip less than this (m), or less than
        the round-off of m0 moves it (``_kernels.M0_ROUNDOFF``), whichever is larger.
    m0_guess : array_like, optional
        Warm start for the base moment (e.g. the previous solution in a loop); used for loads up
        to ``DIRECT_FORCE_NUMBER``.

    Returns
    -------
    RodSolution
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) \
            or not 4 <= steps <= MAX_STEPS:
        raise InputError(f"steps: expected an integer in [4, {MAX_STEPS}], got {steps!r}")
    if not (math.isfinite(xtol) and xtol > 0):
        raise InputError(f"xtol: expected a tolerance > 0 in m, got {xtol!r}")
    (fx, fy, mt), shape = _loads(fx, fy, mt)
    if shape == ():
        force, largest_moment = math.hypot(fx[0], fy[0]), abs(float(mt[0]))
    else:
        force, largest_moment = float(np.hypot(fx, fy).max()), float(np.abs(mt).max())
    free_x, free_y, params, to_number, limits = _tube_constants(tube, DEFAULT_STEPS)
    _check_load_size(limits, force, largest_moment)
    steps = max(steps, required_steps(tube, force, largest_moment + force * tube.length))
    grid, index = integration_grid(tube.length, s_eval, steps)
    # the rigid-body moment of the load about the clamp: exact as the load goes to zero
    if shape == ():
        m0_rate = np.array([float(mt[0]) + float(fy[0]) * free_x - float(fx[0]) * free_y])
    else:
        m0_rate = mt + fy * free_x - fx * free_y
    if m0_guess is None:
        m0_guess = m0_rate
    else:
        m0_guess = np.ascontiguousarray(np.broadcast_to(np.asarray(m0_guess, dtype=float),
                                                        shape)).ravel()
    force_number = force * to_number
    if shape == ():
        direct = _DIRECT[force_number <= DIRECT_FORCE_NUMBER]
    else:
        direct = np.hypot(fx, fy) * to_number <= DIRECT_FORCE_NUMBER
    first_step = 1.0 if force_number <= DIRECT_FORCE_NUMBER else \
        DIRECT_FORCE_NUMBER / force_number
    rk4_steps = grid.size - 1
    controls = _controls(rk4_steps, first_step, MAX_RK4_STEPS_PER_LOAD)
    m0, status, shots, shape_at, tip, tips, reached = _kernels.solve_rod_batch(
        grid, index, params, fx, fy, mt, m0_guess, m0_rate, direct, xtol, MAX_ITERATIONS,
        controls, MAX_RK4_STEPS_PER_SOLVE // rk4_steps, _COLUMNS[compliance])
    converged = status == 0
    success = bool(converged.all())
    message = "all loads converged" if success else \
        _failure_message(status, reached, fx, fy, mt)

    def unflatten(values):
        # batch axis back to the loads' shape; a single load gives its own values unwrapped
        return values[0] if shape == () else values.reshape(shape + values.shape[1:])

    return RodSolution(
        success=success, message=message, converged=unflatten(converged),
        iterations=unflatten(shots), base_moment=unflatten(m0), s=grid[index],
        theta=unflatten(shape_at[:, :, 0]), x=unflatten(shape_at[:, :, 1]),
        y=unflatten(shape_at[:, :, 2]), m=unflatten(shape_at[:, :, 3]), tip=unflatten(tip),
        compliance=unflatten(_compliance(tips)) if compliance else None)


def unloaded_shape(tube, s_eval=None, steps: int = DEFAULT_STEPS):
    """Shape with no load (m = 0 everywhere): returns (theta, x, y) at ``s_eval``."""
    solution = solve_rod(tube, 0.0, 0.0, 0.0, s_eval, steps=steps)
    return solution.theta, solution.x, solution.y
