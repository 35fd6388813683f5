"""Continuum inverse: the tip wrench whose rod BVP solution (Eq. 2.10) reaches a measured tip pose.

The thesis avoids the continuum model in real time because solving Eq. (2.3) was slow; with the
compiled shooting solver of ``ctr_sim`` one RK4 shot with its variational equations costs a few
microseconds, so Newton on the wrench is affordable at 1 kHz.

Unknowns are the tip wrench w = (fx, fy, m_t). The base moment follows from the moment balance
of Eq. (2.1) at s = 0 for the *measured* tip (x*, y*): m(0) = m_t + fy x* - fx y*. The ODE keeps
m - fx y + fy x constant and RK4 keeps linear invariants exactly, so once the shot reaches
(x*, y*) the tip moment equals m_t: the free-end condition holds without being a residual.
Newton then has three residuals (tip pose minus measured pose) and exact sensitivities from one
shot with three tangent columns.

Every solve has a work budget, ``max_work`` RK4 steps summed over its shots (the cost of a shot
is its grid size): a warm-started solve on a surgical load takes a few shots of a few dozen
steps, so the budget only stops the hopeless ones (a pose the rod cannot reach, a straight tube
at rest whose axial force the pose does not show, an absurd start). Such a solve comes back
``converged: false`` saying that it stopped at its budget, with the best finite wrench so far.
"""
import math
from dataclasses import dataclass

import numpy as np

from ctr_sim import _kernels
from ctr_sim.robot import exposed_steps
from ctr_sim.rod import DEFAULT_STEPS, integration_grid, load_limits, solve_rod
from ctr_sim.validate import InputError, number

#: Finest RK4 grid tried; a wrench that needs more (far beyond any surgical load) is refused.
MAX_STEPS = 4096
#: RK4 steps one solve may take over all its shots (~2 ms of CPU at ~0.25 us per step with its
#: three tangent columns): ~200 times what a warm-started solve at the retinal force limit
#: takes, so that an estimator calling it at most twice per tick stays within a few ms.
MAX_WORK = 8192
_COLUMNS = np.eye(3)            # tangent columns: d/dm0, d/dfx, d/dfy
_NO_PATH = np.empty((0, _kernels.STATE))


@dataclass
class ContinuumSolution:
    """Result of :meth:`ContinuumInverse.solve`.

    Attributes
    ----------
    wrench : ndarray (3,)
        (fx, fy, m_t) in N, N, N m in the tube base frame.
    compliance : ndarray (3, 3)
        d(tip pose)/d(wrench) at the solution (exact for the discrete rod).
    stiffness : ndarray (3, 3)
        Its inverse: the Cartesian stiffness.
    converged : bool
    iterations : int
        RK4 shots.
    residual : float
        Final tip mismatch max(|dx|, |dy|, q3 |dtheta|) in m.
    message : str
    work : int
        RK4 steps taken over all shots (at most the solver's ``max_work``).
    exhausted : bool
        The solve stopped at its work budget.
    """

    wrench: np.ndarray
    compliance: np.ndarray
    stiffness: np.ndarray
    converged: bool
    iterations: int
    residual: float
    message: str
    work: int = 0
    exhausted: bool = False


class ContinuumInverse:
    """Newton on the tip wrench of the exposed tube, with a per-q3 cache of the RK4 grid.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
        The whole tube; ``q3`` exposes its distal part.
    steps : int
        RK4 steps over the whole tube length; an exposed part gets proportionally fewer, as in
        ``ctr_sim.robot.Robot`` (so an estimate from simulated data is exact to round-off).
    xtol : float
        Stop when the tip matches to this many metres (angle scaled by q3).
    max_iter : int
    max_work : int
        Work budget of one solve in RK4 steps over all its shots, at least one shot on the
        finest grid (:data:`MAX_STEPS`).
    """

    def __init__(self, tube, steps=DEFAULT_STEPS, xtol=1e-12, max_iter=20, max_work=MAX_WORK):
        if not isinstance(steps, (int, np.integer)) or steps < 4:
            raise InputError(f"steps: expected an integer >= 4, got {steps!r}")
        if not (math.isfinite(xtol) and xtol > 0.0):
            raise InputError(f"xtol: expected a tolerance > 0 in m, got {xtol!r}")
        if isinstance(max_work, bool) or not isinstance(max_work, (int, np.integer)) or \
                not MAX_STEPS <= max_work <= 1000 * MAX_WORK:
            raise InputError(f"max_work: expected an integer in [{MAX_STEPS}, "
                             f"{1000 * MAX_WORK}] RK4 steps, got {max_work!r}")
        self.tube = tube
        self.steps = int(steps)
        self.xtol = float(xtol)
        self.max_iter = int(max_iter)
        self.max_work = int(max_work)
        self._cache = {}

    def check_q3(self, q3):
        return min(number(q3, "q3", 0.0, self.tube.length * (1 + 1e-12), low_open=True,
                          unit="m (the tube length)"), self.tube.length)

    def exposed(self, q3):
        """(exposed tube, kernel parameters, unloaded tip pose) for exposed length q3 (cached)."""
        entry = self._cache.get(q3)
        if entry is None:
            q3 = self.check_q3(q3)
            exposed = self.tube.exposed(q3)
            params = exposed.kernel_parameters()
            free = _kernels.shoot(self.grid(exposed, np.zeros(3)), params, 0.0, 0.0, 0.0,
                                  _COLUMNS[:0], 0, _NO_PATH)
            entry = (exposed, params, np.array([free[1], free[2], free[0]]))
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[q3] = entry
        return entry

    def grid(self, exposed, wrench):
        """The RK4 grid ctr_sim's Robot uses for this exposed length and tip load (None: none).

        None for a load past :data:`MAX_STEPS` or not finite (a failed previous estimate).
        """
        if not np.all(np.isfinite(wrench)):
            return None
        steps = exposed_steps(self.tube, exposed, math.hypot(wrench[0], wrench[1]), wrench[2],
                              self.steps)
        if not steps <= MAX_STEPS:
            return None
        return integration_grid(exposed.length, None, steps)[0]

    def unloaded_tip(self, q3):
        return self.exposed(q3)[2].copy()

    def unloaded_slope(self, q3):
        """d(x, y, theta)/d q3 of the unloaded tip: tube added at the base turns the exposed
        part beyond it by the precurvature there."""
        x, y, _ = self.exposed(q3)[2]
        curvature = float(self.tube.precurvature(self.tube.length - self.check_q3(q3)))
        return np.array([1.0 - curvature * y, curvature * x, curvature])

    def compliance_at(self, q3, wrench, base_moment):
        """Tip compliance d(x, y, theta)/d(fx, fy, m_t) of the exposed q3 under ``wrench``.

        One RK4 shot with its three tangent columns from the known base moment (e.g. of a
        contact solution); NaN when the load needs a grid beyond :data:`MAX_STEPS`.
        """
        return self.shot(q3, wrench, base_moment)[1]

    def shot(self, q3, wrench, base_moment):
        """(tip pose (x, y, theta), tip compliance) of one shot from (m0, fx, fy)."""
        exposed, params, _ = self.exposed(q3)
        grid = self.grid(exposed, wrench)
        if grid is None:
            return np.full(3, np.nan), np.full((3, 3), np.nan)
        tip = _kernels.shoot(grid, params, float(base_moment), float(wrench[0]),
                             float(wrench[1]), _COLUMNS, 3, _NO_PATH)
        return np.array([tip[1], tip[2], tip[0]]), _tip_compliance(tip)

    def solve(self, tip_pose, q3, wrench_guess=None):
        """Wrench (fx, fy, m_t) that puts the tip of the exposed q3 at ``tip_pose`` (x, y, theta).

        ``wrench_guess`` warm-starts Newton (the last estimate in a loop, or a PRB estimate);
        default zero. It changes the cost, not the answer. The RK4 grid follows the load as in
        ctr_sim, so a pose simulated there is inverted to round-off. At most ``max_work`` RK4
        steps are taken; a solve that needs more is not converged (``exhausted``).
        """
        exposed, params, _ = self.exposed(q3)
        target = np.asarray(tip_pose, dtype=float)
        wrench = np.zeros(3) if wrench_guess is None else np.array(wrench_guess, dtype=float)
        if not np.all(np.isfinite(wrench)):
            wrench = np.zeros(3)
        grid = self.grid(exposed, wrench)
        if grid is None:                      # an absurd guess: start from no load instead
            wrench = np.zeros(3)
            grid = self.grid(exposed, wrench)
        total = work = 0
        exhausted = False
        for _ in range(3):
            max_shots = (self.max_work - work) // (grid.size - 1)
            if max_shots < 1:
                exhausted = True
                break
            wrench, tip, final, shots, exhausted = self._newton(grid, params, target, wrench,
                                                                 max_shots)
            total += shots
            work += shots * (grid.size - 1)
            if exhausted:
                break
            finer = self.grid(exposed, wrench) if np.all(np.isfinite(wrench)) else grid
            if finer is None:
                final = math.inf
                break
            if finer.size == grid.size:
                break
            grid = finer          # the answer needs another grid: polish on it
        converged = final <= self.xtol and not exhausted
        compliance = _tip_compliance(tip)
        try:
            stiffness = np.linalg.inv(compliance)
        except np.linalg.LinAlgError:
            stiffness = np.full((3, 3), np.nan)
            converged = False
        if converged and not (np.all(np.isfinite(wrench)) and np.all(np.isfinite(stiffness))):
            converged = False
        if converged:
            message = f"converged in {total} shots (tip mismatch {final:.1e} m)"
        elif exhausted:
            message = (f"stopped at its work budget of {self.max_work} RK4 steps after {total} "
                       f"shots (tip mismatch {final:.1e} m)")
        else:
            message = f"did not converge in {total} shots (tip mismatch {final:.1e} m)"
        return ContinuumSolution(wrench, compliance, stiffness, converged, total, final, message,
                                 work, exhausted)

    def _newton(self, grid, params, target, wrench, max_shots):
        """Damped Newton on one grid in at most ``max_shots`` shots; returns (wrench, tip state,
        tip mismatch, shots, whether it stopped at ``max_shots`` short of convergence)."""
        length = params[0]
        tx, ty, ttheta = target

        def shoot(w):
            m0 = w[2] + w[1] * tx - w[0] * ty
            tip = _kernels.shoot(grid, params, m0, w[0], w[1], _COLUMNS, 3, _NO_PATH)
            return tip, np.array([tip[1] - tx, tip[2] - ty, tip[0] - ttheta])

        def size(residual):
            if not np.all(np.isfinite(residual)):
                return math.inf
            return max(abs(residual[0]), abs(residual[1]), length * abs(residual[2]))

        tip, residual = shoot(wrench)
        shots = 1
        polished = False
        for _ in range(self.max_iter):
            merit = size(residual)
            if merit == math.inf:
                break
            if shots >= max_shots:
                return wrench, tip, merit, shots, merit > self.xtol
            # columns of d(x, y, theta)/d(m0, fx, fy); m0 depends on w through the balance
            d_m0 = tip[[5, 6, 4]]
            jac = np.column_stack([tip[[9, 10, 8]] - ty * d_m0, tip[[13, 14, 12]] + tx * d_m0,
                                   d_m0])
            try:
                step = np.linalg.solve(jac, -residual)
            except np.linalg.LinAlgError:
                break
            if merit <= self.xtol:
                # one more full step takes a quadratically converging Newton to round-off
                if polished or shots >= max_shots:
                    break
                polished = True
                trial_tip, trial_residual = shoot(wrench + step)
                shots += 1
                if size(trial_residual) <= merit:
                    wrench, tip, residual = wrench + step, trial_tip, trial_residual
                break
            damping = 1.0
            for _ in range(8):
                if shots >= max_shots:
                    return wrench, tip, merit, shots, True
                trial = wrench + damping * step
                trial_tip, trial_residual = shoot(trial)
                shots += 1
                if size(trial_residual) < merit:
                    break
                damping *= 0.5
            else:
                break
            wrench, tip, residual = trial, trial_tip, trial_residual
        return wrench, tip, size(residual), shots, False

    def solve_point_contact(self, tip_pose, q3, weights, force_guess=None, max_iter=20):
        """Tip force (fx, fy) with m_t = 0 that best explains a noisy tip pose.

        Gauss-Newton on the weighted residual diag(weights) (tip(f) - tip_pose), with the exact
        compliance columns d tip / d(fx, fy). For a point contact (Ch. 4) this uses the known
        m_t = 0 instead of reading it from the (noisy) deflection, which damps the noise the
        stiff directions of the tube amplify. Within the same ``max_work`` budget as
        :meth:`solve` (the rod solves' RK4 steps).
        """
        exposed, _, _ = self.exposed(q3)
        target = np.asarray(tip_pose, dtype=float)
        weights = np.asarray(weights, dtype=float)
        force = np.zeros(2) if force_guess is None else np.array(force_guess[:2], dtype=float)
        m0 = None
        converged, shots, cost = False, 0, math.inf
        compliance = np.full((3, 3), np.nan)
        max_force = load_limits(exposed)[0]
        beyond = ""
        work = 0
        for _ in range(max_iter):
            grid = self.grid(exposed, (force[0], force[1], 0.0))
            if grid is None:
                break
            if work >= self.max_work:
                beyond = f", stopped at its work budget of {self.max_work} RK4 steps"
                break
            if not math.hypot(force[0], force[1]) <= max_force:
                # a Newton step past what the rod model accepts (a hard wall): no estimate
                beyond = (f", a force of {math.hypot(force[0], force[1]):.6g} N beyond the "
                          f"rod's load limit {max_force:.6g} N")
                break
            solution = solve_rod(exposed, force[0], force[1], 0.0, compliance=True,
                                 steps=grid.size - 1, xtol=self.xtol, m0_guess=m0)
            shots += int(solution.iterations)
            work += int(solution.iterations) * (grid.size - 1)
            if not solution.success:
                break
            m0 = solution.base_moment
            compliance = solution.compliance
            residual = weights * (solution.tip - target)
            jac = weights[:, None] * solution.compliance[:, :2]
            step = np.linalg.lstsq(jac, -residual, rcond=None)[0]
            cost = float(residual @ residual)
            force = force + step
            if np.max(np.abs(step)) <= 1e-12 * max(1.0, np.max(np.abs(force))):
                converged = True
                break
        wrench = np.array([force[0], force[1], 0.0])
        try:
            stiffness = np.linalg.inv(compliance)
        except np.linalg.LinAlgError:
            stiffness = np.full((3, 3), np.nan)
            converged = False
        converged = converged and bool(np.all(np.isfinite(stiffness)))
        message = (f"point-contact fit converged ({shots} shots, weighted residual "
                   f"{math.sqrt(cost):.2g})" if converged else
                   f"point-contact fit did not converge ({shots} shots{beyond})")
        return ContinuumSolution(wrench, compliance, stiffness, converged, shots,
                                 math.sqrt(cost), message, work, "work budget" in beyond)


def _tip_compliance(tip):
    """d(x, y, theta)(S)/d(fx, fy, m_t) with the free end m(S) = m_t (implicit function theorem).

    Same construction as ``ctr_sim.rod`` uses for ``solve_rod(..., compliance=True)``.
    """
    pose_m0, moment_m0 = tip[[5, 6, 4]], tip[7]
    pose_fx, moment_fx = tip[[9, 10, 8]], tip[11]
    pose_fy, moment_fy = tip[[13, 14, 12]], tip[15]
    return np.column_stack([pose_fx - pose_m0 * (moment_fx / moment_m0),
                            pose_fy - pose_m0 * (moment_fy / moment_m0),
                            pose_m0 / moment_m0])
