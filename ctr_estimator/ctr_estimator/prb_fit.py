"""Fit of a PRB model to the continuum rod by Algorithm 2 (Ch. 2.3).

Algorithm 2 takes the link angles from the continuum solution itself (Eq. 2.10-2.11: atan2 of
the chords between segment ends), so the inverse kinematics is exact and the only unknowns are
the stiffnesses, which Eq. (2.15) gives in closed form: one batched rod solve, then array
algebra.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ctr_sim.rod import solve_rod
from ctr_sim.validate import InputError

from .loads import as_wrenches
from .prb_model import (
    PRBModel,
    check_dof,
    check_segment_lengths,
    equal_segments,
    link_angles,
    precurvature_integral,
    relative_angles,
    rest_configuration,
    wrap_angle,
)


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


def continuum_joint_angles(tube, segment_lengths: np.ndarray, wrenches: np.ndarray,
                           progress: bool = False, chunk: int = 2000,
                           steps: int = 64) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def optimal_stiffness(torques: np.ndarray, deflections: np.ndarray,
                      groups=None) -> np.ndarray:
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


def estimate_wrenches(model: PRBModel, phi: np.ndarray,
                      joint_deflections: np.ndarray) -> np.ndarray:
    """w_hat = (J^T)^+ K dphi (pseudo-inverse), as used by Eq. (2.17). Batched over loads."""
    jac_t = np.swapaxes(model.jacobian(phi), -1, -2)
    torques = model.stiffness * joint_deflections
    return np.einsum("...ij,...j->...i", np.linalg.pinv(jac_t), torques)


def error_metrics(tube, wrenches: np.ndarray, tip: np.ndarray, prb_tip: np.ndarray,
                  estimated: np.ndarray) -> dict:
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


def fit_prb(tube, dof: int, loads=None, segment_lengths=None, progress: bool = False, *,
            tip_joint: bool = False, groups=None, steps: int = 64) -> PRBFit:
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
