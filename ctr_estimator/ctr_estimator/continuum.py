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
"""
from dataclasses import dataclass
import math

import numpy as np

from ctr_sim import _kernels
from ctr_sim.cli_util import InputError
from ctr_sim.rod import DEFAULT_STEPS, integration_grid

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
    """

    wrench: np.ndarray
    compliance: np.ndarray
    stiffness: np.ndarray
    converged: bool
    iterations: int
    residual: float
    message: str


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
    """

    def __init__(self, tube, steps=DEFAULT_STEPS, xtol=1e-12, max_iter=20):
        if not isinstance(steps, (int, np.integer)) or steps < 4:
            raise InputError(f"steps: expected an integer >= 4, got {steps!r}")
        if not (math.isfinite(xtol) and xtol > 0.0):
            raise InputError(f"xtol: expected a tolerance > 0 in m, got {xtol!r}")
        self.tube = tube
        self.steps = int(steps)
        self.xtol = float(xtol)
        self.max_iter = int(max_iter)
        self._cache = {}

    def check_q3(self, q3):
        try:
            q3 = float(q3)
        except (TypeError, ValueError):
            raise InputError(f"q3: expected a number in m, got {q3!r}") from None
        if not (math.isfinite(q3) and 0.0 < q3 <= self.tube.length * (1 + 1e-12)):
            raise InputError(f"q3: expected 0 < q3 <= tube length ({self.tube.length!r} m), "
                             f"got {q3!r}")
        return min(q3, self.tube.length)

    def exposed(self, q3):
        """(grid, kernel parameters, unloaded tip pose) for exposed length q3 (cached)."""
        entry = self._cache.get(q3)
        if entry is None:
            q3 = self.check_q3(q3)
            steps = max(4, math.ceil(self.steps * q3 / self.tube.length))
            grid, _ = integration_grid(q3, None, steps)
            params = self.tube.exposed(q3).kernel_parameters()
            free = _kernels.shoot(grid, params, 0.0, 0.0, 0.0, _COLUMNS[:0], 0, _NO_PATH)
            entry = (grid, params, np.array([free[1], free[2], free[0]]))
            if len(self._cache) > 256:
                self._cache.clear()
            self._cache[q3] = entry
        return entry

    def unloaded_tip(self, q3):
        return self.exposed(q3)[2].copy()

    def solve(self, tip_pose, q3, wrench_guess=None):
        """Wrench (fx, fy, m_t) that puts the tip of the exposed q3 at ``tip_pose`` (x, y, theta).

        ``wrench_guess`` warm-starts Newton (the last estimate in a loop, or a PRB estimate);
        default zero. It changes the cost, not the answer.
        """
        grid, params, _ = self.exposed(q3)
        target = np.asarray(tip_pose, dtype=float)
        wrench = np.zeros(3) if wrench_guess is None else np.array(wrench_guess, dtype=float)
        if not np.all(np.isfinite(wrench)):
            wrench = np.zeros(3)
        length = params[0]
        tx, ty, ttheta = target

        def shoot(w):
            m0 = w[2] + w[1] * tx - w[0] * ty
            tip = _kernels.shoot(grid, params, m0, w[0], w[1], _COLUMNS, 3, _NO_PATH)
            residual = np.array([tip[1] - tx, tip[2] - ty, tip[0] - ttheta])
            return tip, residual

        def size(residual):
            return max(abs(residual[0]), abs(residual[1]), length * abs(residual[2]))

        tip, residual = shoot(wrench)
        shots = 1
        converged = False
        for _ in range(self.max_iter):
            if not np.all(np.isfinite(residual)):
                break
            # columns of d(x, y, theta)/d(m0, fx, fy); m0 depends on w through the balance
            d_m0 = tip[[5, 6, 4]]
            d_fx = tip[[9, 10, 8]]
            d_fy = tip[[13, 14, 12]]
            jac = np.column_stack([d_fx - ty * d_m0, d_fy + tx * d_m0, d_m0])
            try:
                step = np.linalg.solve(jac, -residual)
            except np.linalg.LinAlgError:
                break
            # the tip change Newton predicts bounds the remaining error
            if size(residual) <= self.xtol:
                converged = True
                break
            merit = size(residual)
            damping = 1.0
            for _ in range(8):
                trial = wrench + damping * step
                trial_tip, trial_residual = shoot(trial)
                shots += 1
                if np.all(np.isfinite(trial_residual)) and size(trial_residual) < merit:
                    break
                damping *= 0.5
            else:
                break
            wrench, tip, residual = trial, trial_tip, trial_residual
        compliance = _tip_compliance(tip)
        final = size(residual) if np.all(np.isfinite(residual)) else math.inf
        converged = converged or final <= self.xtol
        try:
            stiffness = np.linalg.inv(compliance)
        except np.linalg.LinAlgError:
            stiffness = np.full((3, 3), np.nan)
            converged = False
        if converged and not (np.all(np.isfinite(wrench)) and np.all(np.isfinite(stiffness))):
            converged = False
        message = (f"converged in {shots} shots (tip mismatch {final:.1e} m)" if converged else
                   f"did not converge in {shots} shots (tip mismatch {final:.1e} m)")
        return ContinuumSolution(wrench, compliance, stiffness, converged, shots, final, message)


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
