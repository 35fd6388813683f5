"""Algorithm 1: the general two-objective PRB optimisation the thesis improves on (Ch. 2.2.1).

Unknowns are the segment lengths l, the stiffnesses k and the joint angles phi^q of every load
(n (N + 2) unknowns, Eq. 2.9); the no-load joints are kept on the centreline by building
phi^0(l) from the unloaded shape (the constraint g(x, y) = 0). Both objectives, the tip error
E_x = |p - p_hat| and the force-mapping error E_f = |K dphi - J^T w|, are minimised together as
one weighted least-squares problem (scipy ``least_squares``), which is the usual way to solve it.
It serves as the baseline of the report: slower and less accurate than Algorithm 2.
"""
import time

import numpy as np
from scipy.optimize import least_squares

from ctr_sim.rod import solve_rod

from .loads import as_wrenches
from .prb_fit import error_metrics, estimate_wrenches
from .prb_model import PRBModel, rest_configuration, wrap_angle


def fit_algorithm1(tube, loads, dof: int = 3, force_weight: float = 1.0,
                   max_nfev: int = 100) -> tuple:
    """Fit l, k and every phi^q by Algorithm 1; returns (PRBModel, errors, seconds, info)."""
    started = time.perf_counter()
    wrenches = as_wrenches(loads)
    count = wrenches.shape[0]
    tips = solve_rod(tube, wrenches[:, 0], wrenches[:, 1], wrenches[:, 2]).tip
    length = tube.length
    k_scale = tube.flexural_rigidity_base * dof / length
    torque_scale = np.abs(wrenches[:, :2]).max() * length + np.abs(wrenches[:, 2]).max()

    def unpack(z):
        fractions = np.abs(z[:dof - 1]) + 1e-6
        lengths = np.append(fractions, max(1.0 - fractions.sum(), 1e-6))
        lengths *= length / lengths.sum()
        k = np.abs(z[dof - 1:2 * dof - 1]) * k_scale + 1e-12
        phi = z[2 * dof - 1:].reshape(count, dof)
        return lengths, k, phi

    def residual(z):
        lengths, k, phi = unpack(z)
        rest, offset = rest_configuration(tube, lengths)
        model = PRBModel(tube, lengths, k, rest, offset)
        position = (model.tip_pose(phi) - tips) / np.array([length, length, 1.0])
        force = (k * wrap_angle(phi - rest) - model.joint_torques(phi, wrenches)) / torque_scale
        return np.concatenate([position.ravel(), force_weight * force.ravel()])

    # start: equal segments, k = EI / l, joint angles from the rigid-body guess (rest angles)
    start_lengths = np.full(dof, length / dof)
    rest, _ = rest_configuration(tube, start_lengths)
    z0 = np.concatenate([np.full(dof - 1, 1.0 / dof), np.ones(dof),
                         np.tile(rest, count)])
    # each load's angles touch only its own 3 + n residuals: a sparse finite-difference Jacobian
    from scipy.sparse import lil_matrix

    sparsity = lil_matrix((count * (3 + dof), z0.size), dtype=int)
    sparsity[:, :2 * dof - 1] = 1
    for q in range(count):
        columns = slice(2 * dof - 1 + q * dof, 2 * dof - 1 + (q + 1) * dof)
        sparsity[3 * q:3 * q + 3, columns] = 1
        sparsity[3 * count + q * dof:3 * count + (q + 1) * dof, columns] = 1
    solution = least_squares(residual, z0, method="trf", x_scale="jac", max_nfev=max_nfev,
                             jac_sparsity=sparsity)
    lengths, k, phi = unpack(solution.x)
    rest, offset = rest_configuration(tube, lengths)
    model = PRBModel(tube, lengths, k, rest, offset)
    deflections = wrap_angle(phi - rest)
    errors = error_metrics(tube, wrenches, tips, model.tip_pose(phi),
                           estimate_wrenches(model, phi, deflections))
    return model, errors, time.perf_counter() - started, {
        "unknowns": int(z0.size), "evaluations": int(solution.nfev), "cost": float(solution.cost),
        "success": bool(solution.success), "message": solution.message}
