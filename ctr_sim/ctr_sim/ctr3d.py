"""Spatial multi-tube concentric-tube robot under a tip wrench and point forces.

One functional entry point, :func:`solve_ctr3d`, in the manner of ``scipy.integrate.solve_bvp``:
inputs are checked up front, the answer is a :class:`Ctr3dSolution` with ``converged`` and
``message``; a solve that does not converge says so and carries no numbers (NaN).

Model: Dupont et al. 2010 / Rucker et al. 2010 (bending coupled through the common centreline,
torsion per tube), the equations in :mod:`ctr_sim._ctr3d_kernels`. Method: shooting on the base
unknowns (m_x(0), m_y(0), u_iz(0)) with Newton on exact sensitivities, fixed-step RK4 on a grid
with a node at every section boundary, continuation in alpha (from the aligned tubes) and then
in load when Newton alone fails.

Frames and signs: the base frame has the backbone leaving along +z; at alpha_i = 0 tube i's
precurvature bends it toward +x (u* = (0, kappa, 0)). beta_i <= 0 is the arc length of tube i's
proximal end, so its distal end is at beta_i + length_i; only s >= 0 is modelled and tube i's
frame at s = 0 is the base frame turned by alpha_i about z. Loads are in the base frame.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from . import _ctr3d_kernels as kernels
from . import ctr3d_grid as grids
from .ctr3d_robot import SpatialRobot
from .ctr3d_stability import StabilityReport, stability_report
from .validate import InputError

#: Least RK4 steps over the robot; sections get more when their curvature or the load need them.
DEFAULT_STEPS = 16
#: Largest bending angle, or sqrt(|f|/EI) s, in one RK4 step (rad); smaller than in :mod:`rod`
#: because the frame is integrated as a matrix: tip error about 1e-10 m (tests/test_ctr3d.py).
MAX_STEP_ANGLE = 0.05
DEFAULT_XTOL = 1e-12
MAX_ITERATIONS = 30
#: Smallest continuation step is 1 / MAX_CONTINUATION of the way.
MAX_CONTINUATION = 64


@dataclass(frozen=True)
class Problem:
    """A checked spatial CTR problem, ready for the kernels (all arrays float64)."""

    robot: SpatialRobot
    table: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    tip_tube: int
    grid: np.ndarray
    index: np.ndarray
    coarse_grid: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    point_s: np.ndarray
    point_f: np.ndarray
    scale_moment: float

    @property
    def length(self) -> float:
        return float(self.grid[-1])


@dataclass
class Ctr3dSolution:
    """Equilibrium of the spatial CTR.

    Attributes
    ----------
    converged : bool
    message : str
    shots : int
        RK4 shots spent (Newton, line search, continuation).
    tip_position : ndarray (3,)
        m, base frame.
    tip_rotation : ndarray (3, 3)
        Tip frame (material frame of the tube that reaches furthest) in the base frame.
    tip_quaternion : ndarray (4,)
        The same rotation as (w, x, y, z), w >= 0.
    base_wrench : ndarray (6,)
        Internal force and moment at s = 0 (N, N m, base frame): what the robot loads its base
        with; the base's reaction is the negative.
    twist : ndarray (N,)
        Torsion angle of each tube at its distal end, psi_i(end) - alpha_i (rad).
    unknowns : ndarray (2 + N,)
        (m_x(0), m_y(0), u_1z(0), ..): a warm start for a nearby solve.
    stable : bool or None
        Whether the solution is on a stable branch (see :mod:`ctr_sim.ctr3d_stability`).
    stability : StabilityReport or None
    continuation : str
        "none", or the continuation that was needed.
    s, positions, sections : ndarray
        Arc lengths, backbone points (n x 3) and the number of tubes present at each point (a
        tube counts up to and including its distal end).
    compliance : ndarray (6, 6) or None
        d(tip position, tip rotation vector in the base frame) / d(tip force, tip moment).
    """

    converged: bool
    message: str
    shots: int
    tip_position: np.ndarray
    tip_rotation: np.ndarray
    tip_quaternion: np.ndarray
    base_wrench: np.ndarray
    twist: np.ndarray
    unknowns: np.ndarray
    stable: bool | None = None
    stability: StabilityReport | None = None
    continuation: str = "none"
    s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sections: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    compliance: np.ndarray | None = None


def _vector(value, size, name, unit):
    try:
        array = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected {size} numbers ({unit}), got {value!r}") from None
    if array.size != size:
        raise InputError(f"{name}: expected {size} numbers ({unit}), got {array.size}")
    if not all(map(math.isfinite, array.tolist())):
        raise InputError(f"{name}: expected finite numbers ({unit})")
    return array


def _check_beta(robot, beta):
    for i, (b, tube) in enumerate(zip(beta, robot.tubes)):
        if not (-tube.length < b <= 0.0):
            raise InputError(f"beta[{i}]: expected a number in ({-tube.length:g}, 0] m (minus "
                             f"the tube length: its distal end must be out), got {b!r}")


def _point_forces(point_forces, length):
    """Point forces as (s, (3,)) arrays; rows (s, fx, fy, fz) with 0 < s <= length."""
    if point_forces is None or len(point_forces) == 0:
        return np.zeros(0), np.zeros((0, 3))
    rows = np.asarray(point_forces, dtype=float)
    if rows.ndim != 2 or rows.shape[1] != 4 or not np.isfinite(rows).all():
        raise InputError("point_forces: expected rows (s, fx, fy, fz) of finite numbers (m, N)")
    if rows[:, 0].min() <= 0.0 or rows[:, 0].max() > length * (1.0 + 1e-12):
        raise InputError(f"point_forces: expected arc lengths s in (0, {length:g}] m")
    return np.minimum(rows[:, 0], length), np.ascontiguousarray(rows[:, 1:])


def make_problem(robot, alpha, beta, wrench=None, point_forces=None, s_eval=None,
                 steps=DEFAULT_STEPS, step_angle=MAX_STEP_ANGLE) -> Problem:
    """Check the inputs and build the grid; errors name the argument."""
    if not isinstance(robot, SpatialRobot):
        raise InputError(f"robot: expected a SpatialRobot, got {type(robot).__name__}")
    n = len(robot.tubes)
    alpha = _vector(alpha, n, "alpha", "rad, one per tube")
    beta = _vector(beta, n, "beta", "m, one per tube")
    _check_beta(robot, beta)
    wrench = np.zeros(6) if wrench is None else _vector(wrench, 6, "wrench", "N and N m")
    if not isinstance(steps, (int, np.integer)) or steps < 4:
        raise InputError(f"steps: expected an integer >= 4, got {steps!r}")
    if not (isinstance(step_angle, (int, float)) and 0.0 < step_angle <= 1.0):
        raise InputError(f"step_angle: expected a number in (0, 1] rad, got {step_angle!r}")
    beta_key = tuple(beta.tolist())
    table = grids.kernel_table(robot, beta_key)
    length = max(table[:, kernels.END].tolist())
    point_s, point_f = _point_forces(point_forces, length)
    if s_eval is not None:
        s_eval = _arc_lengths(s_eval, length)
    parts = grids.sections(robot, beta_key, tuple(point_s.tolist()))
    loads = np.abs(wrench).tolist()
    force = sum(loads[:3]) + (float(np.abs(point_f).sum()) if point_f.size else 0.0)
    ei_min = grids.smallest_flexural_rigidity(robot)
    load_curvature = (sum(loads[3:]) + force * length) / ei_min + math.sqrt(force / ei_min)
    layout = grids.layout(parts, grids.section_steps(parts, load_curvature, int(steps),
                                                     step_angle), s_eval)
    return Problem(robot, table, alpha, beta, parts.tip_tube, layout.grid, layout.index,
                   layout.coarse_grid, wrench[:3].copy(), wrench[3:].copy(), point_s, point_f,
                   length / ei_min)


def _arc_lengths(s_eval, length):
    """``s_eval`` as a tuple of arc lengths in [0, length]; the error names it."""
    try:
        values = np.asarray(s_eval, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"s_eval: expected arc lengths in [0, {length:g}] m") from None
    if values.size == 0 or not np.isfinite(values).all() or values.min() < 0.0 or \
            values.max() > length * (1.0 + 1e-12):
        raise InputError(f"s_eval: expected arc lengths in [0, {length:g}] m")
    return tuple(np.minimum(values, length).tolist())


def _newton(problem, alpha, load_fraction, x0, xtol):
    """Kernel Newton at a given alpha and load fraction; a singular Jacobian is a failure."""
    try:
        force, moment, point_f = (problem.force, problem.moment, problem.point_f) \
            if load_fraction == 1.0 else (load_fraction * problem.force,
                                          load_fraction * problem.moment,
                                          load_fraction * problem.point_f)
        x, ok, shots, y, det = kernels.newton(
            problem.grid, problem.table, alpha, problem.tip_tube, force, moment, problem.point_s,
            point_f, x0, problem.scale_moment, xtol, MAX_ITERATIONS)
    except np.linalg.LinAlgError:
        return x0, False, 1, None
    return x, bool(ok), int(shots), (y, det)


def _march(solve_at, x):
    """Natural-parameter continuation over t in (0, 1] with step halving and doubling."""
    t, dt, shots, y = 0.0, 0.5, 0, None
    while t < 1.0:
        t_next = min(1.0, t + dt)
        x_next, ok, used, y_next = solve_at(t_next, x)
        shots += used
        if ok:
            t, x, y, dt = t_next, x_next, y_next, min(2.0 * dt, 0.5)
        else:
            dt *= 0.5
            if dt < 1.0 / MAX_CONTINUATION:
                return x, False, shots, t, y
    return x, True, shots, 1.0, y


def _aligned_alpha(problem):
    """The tubes all turned like the tip tube, alpha wrapped to the nearest relative turn."""
    reference = problem.alpha[problem.tip_tube]
    relative = np.angle(np.exp(1j * (problem.alpha - reference)))
    return np.full_like(problem.alpha, reference), reference + relative


def _solve_unknowns(problem, x0, xtol):
    """Newton from ``x0``; else continuation in alpha (no load) and then in load."""
    x, ok, shots, y = _newton(problem, problem.alpha, 1.0, x0, xtol)
    if ok:
        return x, True, shots, "none", "", y
    start, target = _aligned_alpha(problem)
    zero = np.zeros_like(x0)  # exact with the tubes aligned and no load: m = 0, no torsion
    x, ok, used, t, _ = _march(lambda t, x: _newton(problem, start + t * (target - start), 0.0,
                                                    x, xtol), zero)
    shots += used
    if not ok:
        return x, False, shots, "alpha", (
            f"no solution connected to the unloaded aligned tubes: continuation in alpha stopped "
            f"at {t:.3f} of the way (the tubes may snap there; see stability)"), None
    x, ok, used, t, y = _march(lambda t, x: _newton(problem, target, t, x, xtol), x)
    shots += used
    if not ok:
        return x, False, shots, "alpha and load", (
            f"no solution connected to the unloaded one: continuation in load stopped at "
            f"{t:.3f} of the load"), None
    return x, True, shots, "alpha and load", "", y


def _initial_guess(problem):
    """Base moment of the tip wrench carried rigidly by the unloaded shape (exact as load -> 0).

    Point forces count as if at the tip: a guess, not an answer.
    """
    return kernels.first_guess(problem.coarse_grid, problem.table, problem.alpha,
                               problem.tip_tube, problem.force + problem.point_f.sum(axis=0),
                               problem.moment)


def quaternion(rotation) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(rotation, float).tolist()
    trace = r00 + r11 + r22
    largest = max(trace, r00, r11, r22)
    if largest == trace:
        w = 0.5 * math.sqrt(1.0 + trace)
        q = (w, (r21 - r12) / (4 * w), (r02 - r20) / (4 * w), (r10 - r01) / (4 * w))
    elif largest == r00:
        x = 0.5 * math.sqrt(1.0 + 2.0 * r00 - trace)
        q = ((r21 - r12) / (4 * x), x, (r10 + r01) / (4 * x), (r20 + r02) / (4 * x))
    elif largest == r11:
        y = 0.5 * math.sqrt(1.0 + 2.0 * r11 - trace)
        q = ((r02 - r20) / (4 * y), (r10 + r01) / (4 * y), y, (r21 + r12) / (4 * y))
    else:
        z = 0.5 * math.sqrt(1.0 + 2.0 * r22 - trace)
        q = ((r10 - r01) / (4 * z), (r20 + r02) / (4 * z), (r21 + r12) / (4 * z), z)
    q = np.array(q)
    return q if q[0] >= 0.0 else -q


def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _tip_rotation(block, tip_tube, nt):
    """R Rz(psi_tip) of one state block."""
    return block[3:12].reshape(3, 3) @ _rz(block[kernels.BASE + tip_tube])


def _vee(skew):
    return 0.5 * np.array([skew[2, 1] - skew[1, 2], skew[0, 2] - skew[2, 0],
                           skew[1, 0] - skew[0, 1]])


def _compliance(problem, y):
    """6 x 6 d(tip position, tip rotation vector)/d(F, M) by the implicit function theorem.

    ``y`` holds the unknowns' columns and then three tip-force columns.
    """
    nt = problem.alpha.size
    nx, size = 2 + nt, kernels.state_size(nt)
    out = np.empty((nx + 4, nx))
    kernels.residual(y, problem.table, problem.tip_tube, problem.moment, problem.scale_moment,
                     problem.length, nx + 3, out)
    jac, dr_force = out[1:nx + 1].T, out[nx + 1:].T
    rotation = y[3:12].reshape(3, 3)
    dr_moment = np.zeros((nx, 3))
    dr_moment[:2] = -rotation[:, :2].T * problem.scale_moment
    gj_tip = problem.table[problem.tip_tube, kernels.GJ]
    dr_moment[2 + problem.tip_tube] = -rotation[:, 2] / gj_tip * problem.length
    dx = -np.linalg.solve(jac, np.hstack((dr_force, dr_moment)))
    psi = y[kernels.BASE + problem.tip_tube]
    tip = _tip_rotation(y, problem.tip_tube, nt)
    drz = np.array([[-math.sin(psi), -math.cos(psi), 0.0], [math.cos(psi), -math.sin(psi), 0.0],
                    [0.0, 0.0, 0.0]])
    columns = np.empty((6, nx + 3))
    for c in range(nx + 3):
        block = y[size * (c + 1):size * (c + 2)]
        d_tip = block[3:12].reshape(3, 3) @ _rz(psi) + \
            rotation @ drz * block[kernels.BASE + problem.tip_tube]
        columns[:3, c] = block[:3]
        columns[3:, c] = _vee(d_tip @ tip.T)
    direct = np.hstack((columns[:, nx:], np.zeros((6, 3))))
    return direct + columns[:, :nx] @ dx


def _nan_solution(nt, message, shots, continuation):
    nan3 = np.full(3, np.nan)
    return Ctr3dSolution(False, message, shots, nan3, np.full((3, 3), np.nan), np.full(4, np.nan),
                         np.full(6, np.nan), np.full(nt, np.nan), np.full(2 + nt, np.nan),
                         continuation=continuation)


def solve_ctr3d(robot: SpatialRobot, alpha, beta, wrench=None, *, point_forces=None,
                s_eval=None, compliance: bool = False, stability: bool = True,
                steps: int = DEFAULT_STEPS, step_angle: float = MAX_STEP_ANGLE,
                xtol: float = DEFAULT_XTOL,
                guess=None) -> Ctr3dSolution:
    """Equilibrium of the concentric tubes under a tip wrench (and point forces).

    Parameters
    ----------
    robot : SpatialRobot
        Tubes innermost first (:func:`ctr_sim.ctr3d_robot.load_robot`).
    alpha : array_like (N,)
        Base rotation of each tube about z in rad.
    beta : array_like (N,)
        Arc length of each tube's proximal end in m, in (-length_i, 0].
    wrench : array_like (6,), optional
        Tip force (N) and tip moment (N m) in the base frame.
    point_forces : array_like (K, 4), optional
        Rows (s, fx, fy, fz): forces on the backbone at arc length s (base frame).
    s_eval : array_like, optional
        Arc lengths in [0, tip] at which to return the backbone.
    compliance : bool
        Also return the 6 x 6 tip compliance.
    stability : bool
        Also classify the branch (one extra shot per robot and beta, cached).
    steps : int
        Least RK4 steps over the robot (more when the curvature or the load need them).
    step_angle : float
        Largest bending angle per RK4 step in rad (the default gives a tip error about
        1e-10 m; the error scales with its fourth power).
    xtol : float
        Newton stops when its next step would move the tip less than this (m).
    guess : array_like (2 + N,), optional
        Warm start: ``unknowns`` of a nearby solution.

    Returns
    -------
    Ctr3dSolution
    """
    if not (isinstance(xtol, (int, float)) and math.isfinite(xtol) and xtol > 0):
        raise InputError(f"xtol: expected a tolerance > 0 in m, got {xtol!r}")
    problem = make_problem(robot, alpha, beta, wrench, point_forces, s_eval, steps, step_angle)
    nt = problem.alpha.size
    x0 = _initial_guess(problem) if guess is None else _vector(guess, 2 + nt, "guess", "N m, 1/m")
    x, ok, shots, continuation, message, final = _solve_unknowns(problem, x0, xtol)
    if not ok:
        return _nan_solution(nt, message, shots, continuation)
    y, determinant = final
    if s_eval is not None or compliance:
        # one more shot for the shape or the load columns; else Newton's last shot is the answer
        extra = 3 if compliance else 0
        col_dn = np.zeros((2 + nt + extra, 3))
        col_dn[2 + nt:] = np.eye(3)[:extra]
        path = np.empty((problem.grid.size, kernels.state_size(nt)))
        y = kernels.shoot(problem.grid, problem.table,
                          kernels.initial_state(problem.table, problem.alpha, x, extra),
                          problem.force, problem.point_s, problem.point_f, col_dn, path)
        shots += 1
        positions = path[problem.index, :3].copy()
    else:
        positions = y[None, :3].copy()
    report = stability_report(problem, determinant) if stability else None
    base_moment = np.array([x[0], x[1], problem.table[:, kernels.GJ] @ x[2:]])
    twist = y[kernels.BASE:kernels.BASE + nt] - problem.alpha
    tip_rotation = _tip_rotation(y, problem.tip_tube, nt)
    base_force = problem.force + problem.point_f.sum(axis=0)
    points = problem.grid[problem.index]
    return Ctr3dSolution(
        True, "converged", shots, y[:3].copy(), tip_rotation, quaternion(tip_rotation),
        np.concatenate((base_force, base_moment)), twist, x,
        stable=None if report is None else report.stable, stability=report,
        continuation=continuation, s=points, positions=positions,
        sections=(points[:, None] <= problem.table[:, kernels.END][None, :] + 1e-12 * problem.length
                  ).sum(axis=1),
        compliance=_compliance(problem, y) if compliance else None)
