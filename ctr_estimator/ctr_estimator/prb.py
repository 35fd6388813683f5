"""Pseudo-rigid-body (PRB) model of a tip-loaded tube and its fit by Algorithm 2 (Ch. 2.2-2.4).

An n-DoF PRB model is n rigid links of lengths l_i joined by torsional springs k_i; joint i sits
at the start of link i, joint 1 at the clamp (Fig. 2.3). The joint variables phi_i are relative
angles (phi_1 from the base x axis), the link angles are theta_j = sum_{i<=j} phi_i, and the tip
angle carries a constant offset phi_{n+1} (Eq. 2.5-2.6).

Algorithm 2 takes the link angles from the continuum solution itself (Eq. 2.10-2.11: atan2 of
the chords between segment ends), so the inverse kinematics is exact and the only unknowns are
the stiffnesses, which Eq. (2.15) gives in closed form. Everything here is vectorised over loads:
one batched rod solve, then array algebra.
"""
import functools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube
from ctr_sim.validate import InputError, number

from .loads import LoadGrid, as_wrenches

_GAUSS_NODES, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(10)


def wrap_angle(angle):
    """Map angles to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


def relative_angles(absolute):
    """Joint variables phi from link angles theta (last axis): phi_1 = theta_1, phi_i = dtheta."""
    absolute = np.asarray(absolute, dtype=float)
    return np.concatenate([absolute[..., :1], wrap_angle(np.diff(absolute, axis=-1))], axis=-1)


def suffix_sum(values):
    """s_i = sum_{j >= i} values_j along the last axis."""
    return np.cumsum(values[..., ::-1], axis=-1)[..., ::-1]


def chord_angles(x, y):
    """Absolute link angles from the points at the segment ends, Eq. (2.11) (atan2)."""
    return np.arctan2(np.diff(y, axis=-1), np.diff(x, axis=-1))


def precurvature_integral(tube, s):
    """Unloaded tangent angle theta^0(s) = int_0^s 1/r(u) du (exact for r linear in s)."""
    s = np.asarray(s, dtype=float)
    if tube.is_straight:
        return np.zeros_like(s)
    slope = (tube.radius_tip - tube.radius_base) / tube.length
    if abs(slope) < 1e-12:
        return s / tube.radius_base
    return np.log1p(slope * s / tube.radius_base) / slope


def unloaded_points(tube, knots):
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


def check_dof(dof):
    if isinstance(dof, bool) or not isinstance(dof, (int, np.integer)) or dof < 1:
        raise InputError(f"dof: expected an integer >= 1, got {dof!r}")
    return int(dof)


def check_segment_lengths(lengths, total, dof=None):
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


def link_angles(x, y, end_angle, lengths):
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
    def dof(self):
        return self.segment_lengths.size

    @property
    def length(self):
        return self.tube.length

    # -- kinematics, Eq. (2.5)-(2.8) ------------------------------------------------------------
    def _links(self, phi):
        phi = np.asarray(phi, dtype=float)
        if phi.shape[-1:] != (self.dof,):
            raise InputError(f"phi: expected joint angles with last axis {self.dof}, "
                             f"got shape {phi.shape}")
        theta = np.cumsum(phi, axis=-1)
        return theta, self.segment_lengths * np.cos(theta), self.segment_lengths * np.sin(theta)

    def joint_positions(self, phi):
        """Positions of joints 1..n and the tip, Eq. (2.5): shape (..., n + 1, 2)."""
        _, lc, ls = self._links(phi)
        zeros = np.zeros(lc.shape[:-1] + (1,))
        x = np.concatenate([zeros, np.cumsum(lc, axis=-1)], axis=-1)
        y = np.concatenate([zeros, np.cumsum(ls, axis=-1)], axis=-1)
        return np.stack([x, y], axis=-1)

    def tip_pose(self, phi):
        """Tip pose (x_n, y_n, theta_{n+1}) of Eq. (2.6): shape (..., 3)."""
        theta, lc, ls = self._links(phi)
        return np.stack([lc.sum(-1), ls.sum(-1), theta[..., -1] + self.tip_offset], axis=-1)

    def _tip_arms(self, phi):
        """x_n - x_{i-1} and y_n - y_{i-1} for every joint i (suffix sums), plus lc, ls."""
        _, lc, ls = self._links(phi)
        arm_x = suffix_sum(lc)
        arm_y = suffix_sum(ls)
        return arm_x, arm_y, lc, ls

    def jacobian(self, phi):
        """J = d(tip pose)/d(phi), Eq. (2.8): columns (-(y_n - y_{i-1}), x_n - x_{i-1}, 1)."""
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        return np.stack([-arm_y, arm_x, np.ones_like(arm_x)], axis=-2)

    def jacobian_derivative(self, phi):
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

    def joint_torques(self, phi, wrench):
        """tau = J^T w, Eq. (2.7), for tip wrenches (..., 3) at configurations (..., n)."""
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        wrench = np.asarray(wrench, dtype=float)
        return (-arm_y * wrench[..., 0:1] + arm_x * wrench[..., 1:2] + wrench[..., 2:3])

    def geometric_stiffness(self, phi, wrench):
        """K_g = d(J^T w)/d(phi) at fixed w, Eq. (3.5): symmetric, shape (..., n, n)."""
        arm_x, arm_y, _, _ = self._tip_arms(phi)
        wrench = np.asarray(wrench, dtype=float)
        n = self.dof
        index = np.maximum.outer(np.arange(n), np.arange(n))
        per_joint = -arm_x * wrench[..., 0:1] - arm_y * wrench[..., 1:2]
        return per_joint[..., index]

    def rest_tip(self):
        """Unloaded PRB tip pose (equals the continuum one up to the chord-vs-arc offset)."""
        return self.tip_pose(self.rest_angles)

    # -- forward statics ------------------------------------------------------------------------
    def solve_statics(self, wrench, phi_guess=None, tol=1e-13, max_iter=50):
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

    def to_dict(self):
        return {"dof": self.dof, "segment_lengths": self.segment_lengths.tolist(),
                "stiffness": self.stiffness.tolist(), "rest_angles": self.rest_angles.tolist(),
                "tip_offset": self.tip_offset}


def rest_configuration(tube, segment_lengths):
    """phi^0 and the tip offset phi_{n+1} from the unloaded continuum shape (Alg. 2, l. 3-4)."""
    knots = np.concatenate([[0.0], np.cumsum(segment_lengths)])
    knots[-1] = tube.length
    x, y, tip_angle = unloaded_points(tube, knots)
    absolute = link_angles(x, y, tip_angle, segment_lengths)
    return relative_angles(absolute), tip_angle - absolute[-1]


def equal_segments(tube, dof, tip_joint=False):
    """Equal links S / n (Alg. 2 line 2); with ``tip_joint`` the last of the dof joints sits at
    the tip on a zero-length link, so there are dof - 1 links of S / (dof - 1)."""
    dof = check_dof(dof)
    if not tip_joint:
        return np.full(dof, tube.length / dof)
    if dof < 2:
        raise InputError(f"dof: expected >= 2 with a tip joint (links + the tip joint), got {dof}")
    return np.concatenate([np.full(dof - 1, tube.length / (dof - 1)), [0.0]])


@dataclass
class PRBFit:
    """Result of :func:`fit_prb`.

    Attributes
    ----------
    model : PRBModel
    errors : dict
        Eq. (2.17) in percent: e_px, e_py, e_ptheta, e_fx, e_fy, e_m.
    wrenches : ndarray (N, 3)
        Loads used (non-converged ones dropped).
    joint_deflections : ndarray (N, n)
        Delta phi of every load.
    tip : ndarray (N, 3)
        Continuum tip poses.
    prb_tip : ndarray (N, 3)
        PRB tip poses at the same joint angles, Eq. (2.6).
    estimated_wrenches : ndarray (N, 3)
        J^{-T} K Delta phi.
    dropped : int
        Loads the rod solver did not converge on (left out of the fit).
    seconds : float
        Wall time of the fit.
    """

    model: PRBModel
    errors: dict
    wrenches: np.ndarray
    joint_deflections: np.ndarray
    tip: np.ndarray
    prb_tip: np.ndarray
    estimated_wrenches: np.ndarray
    dropped: int = 0
    seconds: float = 0.0
    success: bool = True
    message: str = "fitted"
    extra: dict = field(default_factory=dict)


def continuum_joint_angles(tube, segment_lengths, wrenches, progress=False, chunk=2000,
                           steps=64):
    """Loaded relative joint angles phi^q (Alg. 2, l. 6-7) for every wrench, one batched solve.

    Returns ``(phi, tip, converged)`` with shapes (N, n), (N, 3), (N,).
    """
    knots = np.concatenate([[0.0], np.cumsum(segment_lengths)])
    knots[-1] = tube.length
    parts = range(0, wrenches.shape[0], chunk)
    if progress and len(parts) > 1:
        from tqdm import tqdm
        parts = tqdm(parts, desc=f"rod solves ({wrenches.shape[0]} loads)", unit="chunk",
                     leave=False)
    phis, tips, oks = [], [], []
    for start in parts:
        w = wrenches[start:start + chunk]
        solution = solve_rod(tube, w[:, 0], w[:, 1], w[:, 2], s_eval=knots, steps=steps)
        phis.append(relative_angles(link_angles(solution.x, solution.y, solution.tip[:, 2],
                                                segment_lengths)))
        tips.append(solution.tip)
        oks.append(solution.converged)
    return np.concatenate(phis), np.concatenate(tips), np.concatenate(oks)


def optimal_stiffness(torques, deflections, groups=None):
    """Eq. (2.15): k_i = sum_q tau_i dphi_i / sum_q dphi_i^2 (least squares, one per joint).

    ``groups`` (n,) of labels pools joints that share one stiffness (e.g. k_2..k_n).
    """
    numerator = np.einsum("qi,qi->i", torques, deflections)
    denominator = np.einsum("qi,qi->i", deflections, deflections)
    if groups is not None:
        groups = np.asarray(groups)
        for label in np.unique(groups):
            members = groups == label
            numerator[members] = numerator[members].sum()
            denominator[members] = denominator[members].sum()
    # below 1e-8 rad rms a "deflection" is solver round-off, not a load response
    if np.any(denominator <= (1e-8) ** 2 * deflections.shape[0]):
        raise InputError("loads: every joint must deflect under some load; the load set gives "
                         "zero deflection at a joint (add non-zero loads)")
    return numerator / denominator


def estimate_wrenches(model, phi, joint_deflections):
    """w_hat = (J^T)^+ K dphi (pseudo-inverse), as used by Eq. (2.17). Batched over loads."""
    jac_t = np.swapaxes(model.jacobian(phi), -1, -2)
    torques = model.stiffness * joint_deflections
    return np.einsum("...ij,...j->...i", np.linalg.pinv(jac_t), torques)


def error_metrics(tube, wrenches, tip, prb_tip, estimated):
    """Normalised mean absolute errors in percent, Eq. (2.17).

    The tip angle error is normalised by the unloaded tip angle theta_t^0; for a straight tube
    (theta_t^0 = 0) by the largest |theta_t| of the load set instead. Force errors are
    normalised by the largest |f_x|, |f_y|, |m_t| of the set.
    """
    rest_angle = abs(precurvature_integral(tube, tube.length))
    angle_scale = rest_angle if rest_angle > 1e-12 else max(np.abs(tip[:, 2]).max(), 1e-300)

    def normalised(error, scale):
        return float(np.mean(np.abs(error)) / scale * 100.0) if scale > 0 else 0.0

    return {"e_px": normalised(tip[:, 0] - prb_tip[:, 0], tube.length),
            "e_py": normalised(tip[:, 1] - prb_tip[:, 1], tube.length),
            "e_ptheta": normalised(tip[:, 2] - prb_tip[:, 2], angle_scale),
            "e_fx": normalised(wrenches[:, 0] - estimated[:, 0], np.abs(wrenches[:, 0]).max()),
            "e_fy": normalised(wrenches[:, 1] - estimated[:, 1], np.abs(wrenches[:, 1]).max()),
            "e_m": normalised(wrenches[:, 2] - estimated[:, 2], np.abs(wrenches[:, 2]).max())}


def fit_prb(tube, dof, loads=None, segment_lengths=None, progress=False, *, tip_joint=False,
            groups=None, steps=64):
    """Fit an n-DoF PRB model to ``tube`` by Algorithm 2 (Ch. 2.3).

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
    dof : int
        n >= 1.
    loads : LoadGrid or (N, 3) array, optional
        Wrenches (fx, fy, m_t) in the base frame; default the 6820-load grid of Ch. 2.4.2.
    segment_lengths : array_like (n,), optional
        Arc lengths of the segments (sum = tube length); default equal, S / n.
    progress : bool
        Show a tqdm bar over chunks of loads.
    tip_joint : bool
        Make the last joint an elastic tip joint on a zero-length link (the "better PRB" of the
        reproduction: it carries the bending of the last half segment that the thesis layout
        leaves out, which matters under tip moments). Ignored when segment_lengths is given.
    groups : array_like (n,), optional
        Joints with the same label share one stiffness (pooled Eq. 2.15).
    steps : int
        RK4 steps of the rod solver over the tube.

    Returns
    -------
    PRBFit
    """
    started = time.perf_counter()
    dof = check_dof(dof)
    lengths = (equal_segments(tube, dof, tip_joint) if segment_lengths is None
               else check_segment_lengths(segment_lengths, tube.length, dof))
    wrenches = as_wrenches(loads)
    rest, tip_offset = rest_configuration(tube, lengths)
    phi, tip, converged = continuum_joint_angles(tube, lengths, wrenches, progress, steps=steps)
    dropped = int((~converged).sum())
    wrenches, phi, tip = wrenches[converged], phi[converged], tip[converged]
    deflections = wrap_angle(phi - rest)
    # a model with unit stiffness gives the Jacobian and J^T w at the loaded angles (Alg. 2 l. 9)
    probe = PRBModel(tube, lengths, np.ones(dof), rest, tip_offset)
    torques = probe.joint_torques(phi, wrenches)
    model = PRBModel(tube, lengths, optimal_stiffness(torques, deflections, groups), rest,
                     tip_offset)
    prb_tip = model.tip_pose(phi)
    estimated = estimate_wrenches(model, phi, deflections)
    errors = error_metrics(tube, wrenches, tip, prb_tip, estimated)
    message = "fitted" if dropped == 0 else \
        f"fitted; {dropped} loads did not converge in the rod solver and were left out"
    return PRBFit(model, errors, wrenches, deflections, tip, prb_tip, estimated, dropped,
                  time.perf_counter() - started, True, message)


# -- variable length, Ch. 2.4.5 ----------------------------------------------------------------
@dataclass(frozen=True)
class PowerLaw:
    """k = kappa * s^(-sigma), Eq. (2.18); s in m, k in N m/rad."""

    kappa: float
    sigma: float

    def __call__(self, s):
        return self.kappa * np.asarray(s, dtype=float) ** (-self.sigma)

    @classmethod
    def fit(cls, lengths, values):
        """Least squares on log k = log kappa - sigma log s."""
        slope, intercept = np.polyfit(np.log(lengths), np.log(values), 1)
        return cls(float(math.exp(intercept)), float(-slope))


@dataclass(frozen=True, eq=False)
class VariableLengthPRB:
    """n-DoF PRB model of a tube whose exposed length q3 varies (Ch. 2.4.5).

    k_1(q3) and k_2(q3) (shared by joints 2..n) follow power laws, Eq. (2.18); segments are
    equal, q3 / n; the rest angles come from the unloaded exposed tube.

    Attributes
    ----------
    tube : Tube
        The whole tube; q3 exposes its distal part.
    dof : int
    k1_law, k2_law : PowerLaw
    length_range : tuple of float
        (q3_min, q3_max) in m over which the laws were fitted.
    samples : dict
        Fitted lengths, k1, k2 (and k_tip) and per-length errors (for plots and reports).
    tip_law : PowerLaw or None
        Stiffness law of an elastic tip joint (see :func:`fit_prb`); None for the thesis layout.
    """

    tube: Tube
    dof: int
    k1_law: PowerLaw
    k2_law: PowerLaw
    length_range: tuple
    samples: dict = field(default_factory=dict, compare=False)
    tip_law: PowerLaw | None = None

    def __post_init__(self):
        check_dof(self.dof)
        low, high = (float(v) for v in self.length_range)
        if not (0.0 < low <= high <= self.tube.length * (1 + 1e-12)):
            raise InputError(f"length_range: expected 0 < q3_min <= q3_max <= tube length "
                             f"({self.tube.length!r} m), got {self.length_range!r}")
        object.__setattr__(self, "length_range", (low, high))
        # a per-instance cache: the estimator asks for the same q3 every tick
        object.__setattr__(self, "_cached", functools.lru_cache(maxsize=256)(self._build))

    @property
    def tip_joint(self):
        return self.tip_law is not None

    def stiffness_at(self, q3):
        k = np.full(self.dof, float(self.k2_law(q3)))
        k[0] = float(self.k1_law(q3))
        if self.tip_law is not None:
            k[-1] = float(self.tip_law(q3))
        return k

    def check_length(self, q3):
        low, high = self.length_range
        tolerance = 1e-9 * high
        q3 = number(q3, "q3", low - tolerance, high + tolerance,
                    unit="m (the exposed lengths the model was fitted over)")
        return min(max(q3, low), high)

    def _build(self, q3):
        exposed = self.tube.exposed(q3)
        lengths = equal_segments(exposed, self.dof, self.tip_joint)
        rest, tip_offset = rest_configuration(exposed, lengths)
        return PRBModel(exposed, lengths, self.stiffness_at(q3), rest, tip_offset)

    def at_length(self, q3):
        """The PRB model of the exposed distal ``q3`` m (cached; InputError outside range)."""
        return self._cached(self.check_length(q3))


def fit_variable_length(tube, dof, lengths, loads=None, progress=False, *, tip_joint=False,
                        steps=64):
    """Fit k_1, k_2 at each exposed length and the power laws of Eq. (2.18).

    Parameters
    ----------
    tube : Tube
        The whole tube; each length L exposes its distal L.
    dof : int
    lengths : array_like
        Exposed lengths in m (at least two distinct ones), each in (0, tube length].
    loads : LoadGrid or (N, 3) array, optional
        Default: the 6820-load grid.
    progress : bool
        tqdm bar over the lengths.
    tip_joint : bool
        Last joint an elastic tip joint with a power law of its own (see :func:`fit_prb`).

    Returns
    -------
    VariableLengthPRB
    """
    dof = check_dof(dof)
    lengths = np.unique(np.asarray(lengths, dtype=float).ravel())
    if lengths.size < 2 or not np.all(np.isfinite(lengths)) or lengths.min() <= 0.0 or \
            lengths.max() > tube.length * (1 + 1e-12):
        raise InputError(f"lengths: expected at least two distinct exposed lengths in "
                         f"(0, {tube.length!r}] m")
    wrenches = as_wrenches(loads)
    groups = np.minimum(np.arange(dof), 1)      # joint 1 alone, joints 2..n pooled
    if tip_joint:
        equal_segments(tube, dof, True)         # checks dof >= 2
        groups[-1] = 2                          # the tip joint has its own law
    iterator = lengths
    if progress:
        from tqdm import tqdm
        iterator = tqdm(lengths, desc=f"{dof}-DoF fits over lengths", unit="length")
    k1, k2, k_tip, errors = [], [], [], []
    for length in iterator:
        fit = fit_prb(tube.exposed(float(length)), dof, wrenches, tip_joint=tip_joint,
                      groups=groups, steps=steps)
        k = fit.model.stiffness
        k1.append(k[0])
        k2.append(k[min(1, dof - 1)])
        k_tip.append(k[-1])
        errors.append(fit.errors)
    samples = {"lengths": lengths.tolist(), "k1": k1, "k2": k2, "errors": errors}
    if tip_joint:
        samples["k_tip"] = k_tip
    return VariableLengthPRB(tube, dof, PowerLaw.fit(lengths, k1), PowerLaw.fit(lengths, k2),
                             (float(lengths.min()), float(lengths.max())), samples,
                             PowerLaw.fit(lengths, k_tip) if tip_joint else None)


__all__ = ["LoadGrid", "PRBModel", "PRBFit", "PowerLaw", "VariableLengthPRB", "fit_prb",
           "fit_variable_length", "optimal_stiffness", "estimate_wrenches", "error_metrics",
           "rest_configuration", "continuum_joint_angles", "unloaded_points"]
