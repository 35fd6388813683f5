"""Pseudo-rigid-body (PRB) model of a tip-loaded tube: geometry and kinematics (Ch. 2.2).

An n-DoF PRB model is n rigid links of lengths l_i joined by torsional springs k_i; joint i sits
at the start of link i, joint 1 at the clamp (Fig. 2.3). The joint variables phi_i are relative
angles (phi_1 from the base x axis), the link angles are theta_j = sum_{i<=j} phi_i, and the tip
angle carries a constant offset phi_{n+1} (Eq. 2.5-2.6). Everything is vectorised over loads.
"""
import math
from dataclasses import dataclass

import numpy as np

from ctr_sim.tube import Tube
from ctr_sim.validate import InputError

#: Most PRB degrees of freedom: the fit's work grows like loads x n^2 and the thesis needs 30.
MAX_DOF = 500

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(10)


def wrap_angle(angle) -> np.ndarray:
    """Map angles to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def relative_angles(absolute) -> np.ndarray:
    """Joint variables phi from link angles theta (last axis): phi_1 = theta_1, phi_i = dtheta."""
    absolute = np.asarray(absolute, dtype=float)
    return np.concatenate([absolute[..., :1], wrap_angle(np.diff(absolute, axis=-1))], axis=-1)


def suffix_sum(values: np.ndarray) -> np.ndarray:
    """s_i = sum_{j >= i} values_j along the last axis."""
    return np.cumsum(values[..., ::-1], axis=-1)[..., ::-1]


def chord_angles(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Absolute link angles from the points at the segment ends, Eq. (2.11) (atan2)."""
    return np.arctan2(np.diff(y, axis=-1), np.diff(x, axis=-1))


def precurvature_integral(tube: Tube, s) -> np.ndarray:
    """Unloaded tangent angle theta^0(s) = int_0^s 1/r(u) du (exact for r linear in s)."""
    s = np.asarray(s, dtype=float)
    if tube.is_straight:
        return np.zeros_like(s)
    slope = (tube.radius_tip - tube.radius_base) / tube.length
    if abs(slope) < 1e-12:
        return s / tube.radius_base
    return np.log1p(slope * s / tube.radius_base) / slope


def unloaded_points(tube: Tube, knots) -> tuple[np.ndarray, np.ndarray, float]:
    """Unloaded centreline (x, y) at arc lengths ``knots`` (increasing, first 0) and tip angle.

    The angle is analytic; positions use 10-point Gauss-Legendre per interval, exact to
    round-off for these smooth shapes and cheap enough to redo for every exposed length.
    """
    knots = np.asarray(knots, dtype=float)
    a, b = knots[:-1, None], knots[1:, None]
    s = 0.5 * (a + b) + 0.5 * (b - a) * _GAUSS_NODES
    theta = precurvature_integral(tube, s)
    weight = 0.5 * (b - a) * _GAUSS_WEIGHTS
    dx = (weight * np.cos(theta)).sum(axis=1)
    dy = (weight * np.sin(theta)).sum(axis=1)
    x = np.concatenate([[0.0], np.cumsum(dx)])
    y = np.concatenate([[0.0], np.cumsum(dy)])
    return x, y, float(precurvature_integral(tube, knots[-1]))


def check_dof(dof) -> int:
    """``dof`` as an int in [1, MAX_DOF], else InputError naming the range."""
    if isinstance(dof, bool) or not isinstance(dof, (int, np.integer)) \
            or not 1 <= dof <= MAX_DOF:
        raise InputError(f"dof: expected an integer in [1, {MAX_DOF}], got {dof!r}")
    return int(dof)


def check_segment_lengths(lengths, total: float, dof: int | None = None) -> np.ndarray:
    """Segment lengths (m) adding up to the tube length ``total``.

    All must be positive except that the last may be zero: a zero-length last link is an elastic
    joint at the tip (the thesis's virtual tip segment, Eq. 2.6, given a spring).
    """
    lengths = np.atleast_1d(np.asarray(lengths, dtype=float))
    if lengths.ndim != 1 or lengths.size == 0 or not np.all(np.isfinite(lengths)) \
            or np.any(lengths[:-1] <= 0.0) or lengths[-1] < 0.0 or lengths.sum() <= 0.0:
        raise InputError("segment_lengths: expected positive lengths in m (the last may be 0, "
                         "a tip joint)")
    if dof is not None and lengths.size != dof:
        raise InputError(f"segment_lengths: expected {dof} lengths (one per DoF), "
                         f"got {lengths.size}")
    if abs(lengths.sum() - total) > 1e-9 * total:
        raise InputError(f"segment_lengths: expected lengths adding up to the tube length "
                         f"{total!r} m, got {lengths.sum()!r} m")
    return lengths * (total / lengths.sum())


def link_angles(x: np.ndarray, y: np.ndarray, end_angle, lengths: np.ndarray) -> np.ndarray:
    """Absolute link angles: chord angles, Eq. (2.11); a zero-length tip link takes the tip
    tangent angle (the limit of its chord)."""
    angles = chord_angles(x, y)
    if lengths[-1] == 0.0:
        angles[..., -1] = end_angle
    return angles


@dataclass(frozen=True)
class PRBModel:
    """An n-DoF PRB model (Fig. 2.3) of ``tube``.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
        The tube (or exposed part of a tube) this model stands for.
    segment_lengths : ndarray, shape (n,)
        Link lengths l_i in m (the arc lengths of the segments they replace).
    stiffness : ndarray, shape (n,)
        Joint stiffness k_i in N m/rad, the diagonal of K_phi.
    rest_angles : ndarray, shape (n,)
        Relative joint angles phi^0 at no load (rad).
    tip_offset : float
        phi_{n+1}: unloaded continuum tip angle minus the unloaded last link angle (rad).
    """

    tube: Tube
    segment_lengths: np.ndarray
    stiffness: np.ndarray
    rest_angles: np.ndarray
    tip_offset: float

    def __post_init__(self):
        for name in ("segment_lengths", "stiffness", "rest_angles"):
            value = np.array(getattr(self, name), dtype=float).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        n = self.segment_lengths.size
        if self.stiffness.size != n or self.rest_angles.size != n:
            raise InputError(f"stiffness, rest_angles: expected {n} values each (one per "
                             f"segment), got {self.stiffness.size} and {self.rest_angles.size}")
        if not (np.all(np.isfinite(self.stiffness)) and np.all(self.stiffness > 0.0)):
            raise InputError("stiffness: expected finite joint stiffnesses > 0 (N m/rad)")
        if not np.all(np.isfinite(self.rest_angles)) or not math.isfinite(self.tip_offset):
            raise InputError("rest_angles, tip_offset: expected finite angles (rad)")
        check_segment_lengths(self.segment_lengths, self.tube.length)
        object.__setattr__(self, "tip_offset", float(self.tip_offset))

    @property
    def dof(self) -> int:
        return self.segment_lengths.size

    @property
    def length(self) -> float:
        return self.tube.length

    # -- kinematics, Eq. (2.5)-(2.8) ------------------------------------------------------------
    def _links(self, phi):
        phi = np.asarray(phi, dtype=float)
        if phi.shape[-1:] != (self.dof,):
            raise InputError(f"phi: expected joint angles with last axis {self.dof}, "
                             f"got shape {phi.shape}")
        theta = np.cumsum(phi, axis=-1)
        return theta, self.segment_lengths * np.cos(theta), self.segment_lengths * np.sin(theta)

    def joint_positions(self, phi) -> np.ndarray:
        """Positions of joints 1..n and the tip, Eq. (2.5): shape (..., n + 1, 2)."""
        _, lc, ls = self._links(phi)
        zeros = np.zeros(lc.shape[:-1] + (1,))
        x = np.concatenate([zeros, np.cumsum(lc, axis=-1)], axis=-1)
        y = np.concatenate([zeros, np.cumsum(ls, axis=-1)], axis=-1)
        return np.stack([x, y], axis=-1)

    def tip_pose(self, phi) -> np.ndarray:
        """Tip pose (x_n, y_n, theta_{n+1}) of Eq. (2.6): shape (..., 3)."""
        theta, lc, ls = self._links(phi)
        return np.stack([lc.sum(-1), ls.sum(-1), theta[..., -1] + self.tip_offset], axis=-1)

    def _tip_arms(self, phi):
        """x_n - x_{i-1} and y_n - y_{i-1} for every joint i (suffix sums), plus lc, ls."""
        _, lc, ls = self._links(phi)
        arm_x = suffix_sum(lc)
        arm_y = suffix_sum(ls)
        return arm_x, arm_y, lc, ls

    def jacobian(self, phi) -> np.ndarray:
        """J = d(tip pose)/d(phi), Eq. (2.8): columns (-(y_n - y_{i-1}), x_n - x_{i-1}, 1)."""
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        return np.stack([-arm_y, arm_x, np.ones_like(arm_x)], axis=-2)

    def jacobian_derivative(self, phi) -> np.ndarray:
        """dJ/dphi_k stacked on axis -3: shape (..., n_k, 3, n_i).

        d J[:, i] / d phi_k = (-(x_n - x_{m-1}), -(y_n - y_{m-1}), 0) with m = max(i, k).
        """
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        n = self.dof
        index = np.maximum.outer(np.arange(n), np.arange(n))   # [k, i] -> max(i, k)
        out = np.zeros(arm_x.shape[:-1] + (n, 3, n))
        out[..., :, 0, :] = -arm_x[..., index]
        out[..., :, 1, :] = -arm_y[..., index]
        return out

    def joint_torques(self, phi, wrench) -> np.ndarray:
        """tau = J^T w, Eq. (2.7), for tip wrenches (..., 3) at configurations (..., n)."""
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        wrench = np.asarray(wrench, dtype=float)
        return (-arm_y * wrench[..., 0:1] + arm_x * wrench[..., 1:2] + wrench[..., 2:3])

    def geometric_stiffness(self, phi, wrench) -> np.ndarray:
        """K_g = d(J^T w)/d(phi) at fixed w, Eq. (3.5): symmetric, shape (..., n, n)."""
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        wrench = np.asarray(wrench, dtype=float)
        n = self.dof
        index = np.maximum.outer(np.arange(n), np.arange(n))
        per_joint = -arm_x * wrench[..., 0:1] - arm_y * wrench[..., 1:2]
        return per_joint[..., index]

    def rest_tip(self) -> np.ndarray:
        """Unloaded PRB tip pose (equals the continuum one up to the chord-vs-arc offset)."""
        return self.tip_pose(self.rest_angles)

    # -- forward statics ------------------------------------------------------------------------
    def solve_statics(self, wrench, phi_guess=None, tol: float = 1e-13,
                      max_iter: int = 50) -> tuple[np.ndarray, bool]:
        """Joint angles under a tip wrench: K (phi - phi^0) = J(phi)^T w, by damped Newton.

        Returns ``(phi, converged)`` for one wrench (3,). The tangent is K - K_g (Eq. 3.3-3.5).
        """
        wrench = np.asarray(wrench, dtype=float)
        phi = np.array(self.rest_angles if phi_guess is None else phi_guess, dtype=float)
        k = self.stiffness
        residual = k * (phi - self.rest_angles) - self.joint_torques(phi, wrench)
        scale = k.max()
        for _ in range(max_iter):
            tangent = np.diag(k) - self.geometric_stiffness(phi, wrench)
            try:
                step = np.linalg.solve(tangent, -residual)
            except np.linalg.LinAlgError:
                return phi, False
            if np.max(np.abs(step)) < tol:
                return phi + step, True
            damping = 1.0
            for _ in range(30):
                trial = phi + damping * step
                trial_residual = k * (trial - self.rest_angles) - self.joint_torques(trial,
                                                                                    wrench)
                if np.linalg.norm(trial_residual) < np.linalg.norm(residual) or \
                        np.linalg.norm(trial_residual) < tol * scale:
                    break
                damping *= 0.5
            phi, residual = trial, trial_residual
        return phi, bool(np.linalg.norm(residual) < 1e-9 * scale)

    def to_dict(self) -> dict:
        return {"dof": self.dof, "segment_lengths": self.segment_lengths.tolist(),
                "stiffness": self.stiffness.tolist(), "rest_angles": self.rest_angles.tolist(),
                "tip_offset": self.tip_offset}


def rest_configuration(tube: Tube, segment_lengths: np.ndarray) -> tuple[np.ndarray, float]:
    """phi^0 and the tip offset phi_{n+1} from the unloaded continuum shape (Alg. 2, l. 3-4)."""
    knots = np.concatenate([[0.0], np.cumsum(segment_lengths)])
    knots[-1] = tube.length
    x, y, tip_angle = unloaded_points(tube, knots)
    absolute = link_angles(x, y, tip_angle, segment_lengths)
    return relative_angles(absolute), tip_angle - absolute[-1]


def equal_segments(tube: Tube, dof: int, tip_joint: bool = False) -> np.ndarray:
    """Equal links S / n (Alg. 2 line 2); with ``tip_joint`` the last of the dof joints sits at
    the tip on a zero-length link, so there are dof - 1 links of S / (dof - 1)."""
    dof = check_dof(dof)
    if not tip_joint:
        return np.full(dof, tube.length / dof)
    if dof < 2:
        raise InputError(f"dof: expected >= 2 with a tip joint (links + the tip joint), got {dof}")
    return np.concatenate([np.full(dof - 1, tube.length / (dof - 1)), [0.0]])


