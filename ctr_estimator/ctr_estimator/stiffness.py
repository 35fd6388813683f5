"""Cartesian stiffness of a PRB model and the tip wrench from the tip deflection (Ch. 3).

* Constant stiffness (Salisbury), Eq. (3.1): K = (J^T)^+ K_phi J^+ at the unloaded pose.
* Enhanced stiffness (Chen and Kao), Eq. (3.4)-(3.5): K = (J^T)^+ (K_phi - K_g) J^+, which needs
  the true wrench (simulation only).
* Proposed model, Eq. (3.6)-(3.14): a deformed Jacobian J_d = J_0 + eta dJ/dphi dphi_0, the
  minimum-energy joint deflection for a tip deflection (Eq. 3.11) and K = (J_0^T)^+ J_d^T
  (J_d K_phi^-1 J_d^T)^-1 (Eq. 3.14), from the measured tip deflection alone.

Every function takes the tip deflection with a leading batch shape (..., 3); a
:class:`ProposedModel` precomputes what depends only on the PRB model (the unloaded Jacobian
and its pseudo-inverses) so that one estimate costs a handful of small array operations.
"""
import numpy as np

from ctr_sim.validate import InputError

from ._kernels import proposed_solve
from .prb import suffix_sum

DEFAULT_ETA = 0.5


def check_eta(eta):
    """The tuning variable of Eq. (3.6): a finite number (0.5 in the thesis)."""
    try:
        eta = float(eta)
    except (TypeError, ValueError):
        raise InputError(f"eta: expected a number (0.5 in the thesis), got {eta!r}") from None
    if not (np.isfinite(eta) and -10.0 <= eta <= 10.0):
        raise InputError(f"eta: expected a finite number in [-10, 10] (0.5 in the thesis), "
                         f"got {eta!r}")
    return eta


def _pinv(matrix):
    """Moore-Penrose pseudo-inverse; J^T (J J^T)^-1 when J (3 x n, n >= 3) has full row rank."""
    if matrix.shape[-2] <= matrix.shape[-1]:
        gram = matrix @ np.swapaxes(matrix, -1, -2)
        scale = np.prod(np.diagonal(gram, axis1=-2, axis2=-1), axis=-1)
        if np.all(np.abs(np.linalg.det(gram)) > 1e-12 * scale):   # well inside full rank
            return np.swapaxes(matrix, -1, -2) @ np.linalg.inv(gram)
    return np.linalg.pinv(matrix)


def _rows(jacobian, force_only):
    """The Jacobian, or its two position rows when only tip forces are modelled."""
    return jacobian[..., :2, :] if force_only else jacobian


def constant_stiffness(model, phi=None, force_only: bool = False):
    """Eq. (3.1): (J^T)^+ K_phi J^+ at ``phi`` (default the unloaded configuration).

    ``force_only`` models pure tip forces (Ch. 3 treats "pure force loading at the tip"): J is
    the 2 x n position Jacobian and K the 2 x 2 force/position-deflection block.
    """
    jac = _rows(model.jacobian(model.rest_angles if phi is None else phi), force_only)
    jac_pinv = _pinv(jac)
    return np.swapaxes(jac_pinv, -1, -2) @ (model.stiffness[:, None] * jac_pinv)


def enhanced_stiffness(model, phi, wrench, force_only: bool = False,
                       rest_jacobian: bool = False):
    """Eq. (3.4): (J^T)^+ (K_phi - K_g) J^+ with K_g = dJ^T/dphi w (Eq. 3.5) at ``phi``.

    ``force_only`` as in :func:`constant_stiffness`; ``rest_jacobian`` takes J^+ of the
    unloaded configuration (as Eq. 3.1 does) while K_g stays that of the loaded ``phi``.
    """
    jac = model.jacobian(model.rest_angles if rest_jacobian else phi)
    jac_pinv = _pinv(_rows(jac, force_only))
    joint = np.diag(model.stiffness) - model.geometric_stiffness(phi, wrench)
    return np.swapaxes(jac_pinv, -1, -2) @ joint @ jac_pinv


def jacobian_directional_derivative(model, phi, direction):
    """(dJ/dphi) dphi of Eq. (3.7): sum_k dJ/dphi_k direction_k, shape (..., 3, n).

    With dJ[:, i]/dphi_k = -(x_n - x_{max(i,k)-1}, y_n - y_{max(i,k)-1}, 0) the sum collapses to
    suffix sums of l_j (cos, sin) theta_j times the cumulative deflection, O(n) per load.
    """
    _, _, lc, ls = model._tip_arms(phi)
    cumulative = np.cumsum(direction, axis=-1)

    out = np.zeros(np.broadcast_shapes(lc.shape, cumulative.shape)[:-1] + (3, model.dof))
    out[..., 0, :] = -suffix_sum(lc * cumulative)
    out[..., 1, :] = -suffix_sum(ls * cumulative)
    return out


class ProposedModel:
    """The proposed stiffness model of Ch. 3.3 for one PRB model, with precomputed J_0 terms.

    Parameters
    ----------
    model : PRBModel
    eta : float
        Tuning variable of Eq. (3.6), default 0.5.
    """

    def __init__(self, model, eta=DEFAULT_ETA):
        self.model = model
        self.eta = check_eta(eta)
        self.jacobian0 = model.jacobian(model.rest_angles)
        self.jacobian0_pinv = _pinv(self.jacobian0)                       # n x 3
        self.force_map = np.ascontiguousarray(self.jacobian0_pinv.T)     # (J_0^T)^+, 3 x n
        self.compliance_joint = 1.0 / model.stiffness                       # K_phi^-1
        _, _, self._link_x, self._link_y = model._tip_arms(model.rest_angles)

    def deformed_jacobian(self, tip_deflection):
        """J_d = J_0 + eta (dJ/dphi) dphi_0 with dphi_0 = J_0^+ dp, Eq. (3.6)-(3.7)."""
        dphi0 = np.asarray(tip_deflection, dtype=float) @ self.jacobian0_pinv.T
        cumulative = np.cumsum(dphi0, axis=-1)
        jac_d = np.broadcast_to(self.jacobian0, dphi0.shape[:-1] + self.jacobian0.shape).copy()
        # Eq. (3.7) at the rest configuration: suffix sums of l_j (cos, sin) theta_j^0 dPhi_j
        jac_d[..., 0, :] -= self.eta * suffix_sum(self._link_x * cumulative)
        jac_d[..., 1, :] -= self.eta * suffix_sum(self._link_y * cumulative)
        return jac_d

    def _gain(self, jac_d):
        """J_d^T (J_d K^-1 J_d^T)^-1, shape (..., n, 3).

        A rank-deficient J_d (a straight tube at rest moves its tip only across its axis) has
        a singular (J_d K^-1 J_d^T): its pseudo-inverse then gives the least-squares answer.
        """
        jac_d_t = np.swapaxes(jac_d, -1, -2)
        gram = (jac_d * self.compliance_joint) @ jac_d_t
        try:
            return jac_d_t @ np.linalg.inv(gram)
        except np.linalg.LinAlgError:
            return jac_d_t @ np.linalg.pinv(gram)

    def solve(self, tip_deflection):
        """Stiffness (Eq. 3.14) and joint deflection (Eq. 3.11) for tip deflections (..., 3).

        Returns ``(stiffness (..., 3, 3), joint_deflection (..., n))``; the wrench is
        ``stiffness @ tip_deflection`` (Eq. 3.13), equal to (J_0^T)^+ K_phi dphi (Eq. 3.12).
        """
        dp = np.asarray(tip_deflection, dtype=float)
        if dp.shape == (3,):    # the per-tick call: compiled
            stiffness, joint_deflection, ok = proposed_solve(
                self.jacobian0, self.jacobian0_pinv, self._link_x, self._link_y,
                self.compliance_joint, self.force_map, self.eta, dp)
            if ok:
                return stiffness, joint_deflection
        gain = self._gain(self.deformed_jacobian(dp))
        joint_deflection = self.compliance_joint * np.einsum("...ij,...j->...i", gain, dp)
        return self.force_map @ gain, joint_deflection

    def joint_deflection(self, tip_deflection):
        """Minimum-energy joint deflection with J_d dphi = dp, Eq. (3.11)."""
        return self.solve(tip_deflection)[1]

    def stiffness(self, tip_deflection):
        """Cartesian stiffness at this deflection, Eq. (3.14)."""
        return self.solve(tip_deflection)[0]

    def wrench(self, tip_deflection):
        """Tip wrench from the tip deflection, Eq. (3.13): w = K dp."""
        dp = np.asarray(tip_deflection, dtype=float)
        return np.einsum("...ij,...j->...i", self.solve(dp)[0], dp)


def prb_inverse_statics(model, tip_deflection, phi_guess=None, wrench_guess=None, tol=1e-12,
                        max_iter=30):
    """Solve the PRB statics exactly for a measured tip deflection (one deflection (3,)).

    Unknowns phi (n) and w (3): p_hat(phi) - p_hat(phi^0) = dp and K (phi - phi^0) = J(phi)^T w.
    Newton on the saddle-point system [[K - K_g, -J^T], [J, 0]]. Returns
    ``(wrench, stiffness, phi, converged, iterations)``; the stiffness is the PRB's exact
    tangent stiffness (J (K - K_g)^-1 J^T)^-1 at the solution.
    """
    n = model.dof
    k = model.stiffness
    target = model.rest_tip() + np.asarray(tip_deflection, dtype=float)
    phi = np.array(model.rest_angles if phi_guess is None else phi_guess, dtype=float)
    wrench = np.zeros(3) if wrench_guess is None else np.array(wrench_guess, dtype=float)
    length = model.length
    scale = np.array([1.0, 1.0, length])
    converged = False
    iterations = 0
    for iterations in range(1, max_iter + 1):
        jac = model.jacobian(phi)
        residual = np.concatenate([k * (phi - model.rest_angles) - model.joint_torques(phi, wrench),
                                   model.tip_pose(phi) - target])
        tangent = np.diag(k) - model.geometric_stiffness(phi, wrench)
        system = np.block([[tangent, -jac.T], [jac, np.zeros((3, 3))]])
        try:
            step = np.linalg.solve(system, -residual)
        except np.linalg.LinAlgError:
            break
        phi = phi + step[:n]
        wrench = wrench + step[n:]
        if np.max(np.abs(step[:n])) * length < tol and \
                np.max(np.abs(residual[n:] * scale)) < 1e3 * tol:
            converged = True
            break
    jac = model.jacobian(phi)
    tangent = np.diag(k) - model.geometric_stiffness(phi, wrench)
    try:
        stiffness = np.linalg.inv(jac @ np.linalg.solve(tangent, jac.T))
    except np.linalg.LinAlgError:
        stiffness = np.full((3, 3), np.nan)
        converged = False
    return wrench, stiffness, phi, converged, iterations


def _apply(stiffness, tip_deflection):
    """w = K dp; a 2 x 2 force-only K acts on (dx, dy) and gives (fx, fy, 0)."""
    dp = np.asarray(tip_deflection, dtype=float)
    size = stiffness.shape[-1]
    wrench = np.einsum("...ij,...j->...i", stiffness, dp[..., :size])
    if size == 3:
        return wrench
    return np.concatenate([wrench, np.zeros(wrench.shape[:-1] + (1,))], axis=-1)


def constant_wrench(model, tip_deflection, force_only: bool = False):
    """w = K dp with the constant stiffness of Eq. (3.1) (``force_only``: see there)."""
    return _apply(constant_stiffness(model, force_only=force_only), tip_deflection)


def enhanced_wrench(model, phi, true_wrench, tip_deflection, force_only: bool = False,
                    rest_jacobian: bool = False):
    """w = K dp with the enhanced stiffness of Eq. (3.4) (needs the true wrench)."""
    stiffness = enhanced_stiffness(model, phi, true_wrench, force_only, rest_jacobian)
    return _apply(stiffness, tip_deflection)
