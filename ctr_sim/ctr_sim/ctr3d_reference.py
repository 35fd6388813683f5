"""Independent reference: the spatial CTR equations solved by ``scipy.integrate.solve_bvp``.

Written afresh in numpy from the model of Dupont et al. 2010 / Rucker et al. 2010 (see
:mod:`ctr_sim._ctr3d_kernels` for the equations), not through the compiled kernels. The robot is
cut into sections at every tube end, curvature start and point force; each section is mapped to
tau in [0, 1] and the sections are stacked into one state, so solve_bvp sees a smooth problem
whose boundary conditions join the sections. Used by the tests and as the bench baseline.
"""
import numpy as np
from scipy.integrate import solve_bvp

from ._ctr3d_kernels import BASE, CURVE_START, CURVED, EI, END, GJ, RADIUS, RADIUS_SLOPE


def _sections(table, point_s, length):
    knots = np.concatenate(([0.0, length], table[:, CURVE_START], table[:, END], point_s))
    return np.unique(knots[(knots >= 0.0) & (knots <= length)])


def _section_rhs(table, start, width, force):
    """Right-hand side in tau of one section (tubes present and curved judged at its middle)."""
    nt = table.shape[0]
    mid = start + 0.5 * width
    present = mid < table[:, END]
    curved = present & (table[:, CURVED] > 0.0) & (mid > table[:, CURVE_START])
    ei = table[:, EI]
    ratio = table[:, EI] / table[:, GJ]

    def rhs(tau, y):
        s = start + width * tau
        rotation = y[3:12].reshape(3, 3, -1)
        m = y[12:15]
        psi, uz = y[BASE:BASE + nt], y[BASE + nt:]
        radius = table[:, RADIUS, None] + table[:, RADIUS_SLOPE, None] * (
            s[None, :] - table[:, CURVE_START, None])
        kappa = np.where(curved[:, None], 1.0 / np.where(curved[:, None], radius, 1.0), 0.0)
        local = np.einsum("bas,bs->as", rotation, m)  # R^T m
        total = ei[present].sum()
        ux = (local[0] - (ei[:, None] * kappa * np.sin(psi)).sum(axis=0)) / total
        uy = (local[1] + (ei[:, None] * kappa * np.cos(psi)).sum(axis=0)) / total
        tangent = rotation[:, 2]
        d_rotation = np.stack((-uy * tangent, ux * tangent,
                               uy * rotation[:, 0] - ux * rotation[:, 1]), axis=1)
        d_m = np.cross(force, tangent.T).T
        d_psi = np.where(present[:, None], uz, 0.0)
        d_uz = ratio[:, None] * kappa * (np.cos(psi) * ux + np.sin(psi) * uy)
        return width * np.vstack((tangent, d_rotation.reshape(9, -1), d_m, d_psi, d_uz))
    return rhs


def ctr3d_bvp(robot, alpha, beta, wrench=None, point_forces=None, tol=1e-10, nodes=20,
              max_nodes=200000):
    """Tip position, tip rotation, base unknowns and the result of solve_bvp; raises if it fails.

    Same arguments and conventions as :func:`ctr_sim.ctr3d.solve_ctr3d`. Returns
    ``(tip_position, tip_rotation, unknowns, result)`` with ``unknowns`` = (m_x(0), m_y(0),
    u_1z(0), ..).
    """
    table = robot.kernel_table(np.asarray(beta, dtype=float))
    alpha = np.asarray(alpha, dtype=float)
    wrench = np.zeros(6) if wrench is None else np.asarray(wrench, dtype=float)
    points = np.zeros((0, 4)) if point_forces is None else np.asarray(point_forces, float)
    nt = table.shape[0]
    size = BASE + 2 * nt
    tip_tube = int(np.argmax(table[:, END]))
    length = float(table[tip_tube, END])
    knots = _sections(table, points[:, 0], length)
    rhs_list = []
    for start, stop in zip(knots[:-1], knots[1:]):
        force = wrench[:3] + points[points[:, 0] > 0.5 * (start + stop), 1:].sum(axis=0)
        rhs_list.append(_section_rhs(table, start, stop - start, force))

    def fun(tau, y):
        return np.vstack([rhs(tau, y[k * size:(k + 1) * size]) for k, rhs in enumerate(rhs_list)])

    def bc(ya, yb):
        first = ya[:size]
        base = [first[:3], first[3:12] - np.eye(3).ravel(), first[BASE:BASE + nt] - alpha,
                [first[14] - table[:, GJ] @ first[BASE + nt:]]]
        joins = [ya[(k + 1) * size:(k + 2) * size] - yb[k * size:(k + 1) * size]
                 for k in range(len(rhs_list) - 1)]
        last = yb[-size:]
        rotation = last[3:12].reshape(3, 3)
        excess = rotation.T @ (last[12:15] - wrench[3:])
        target = np.zeros(nt)
        target[tip_tube] = (rotation.T @ wrench[3:])[2] / table[tip_tube, GJ]
        end = [excess[:2], last[BASE + nt:] - target]
        return np.concatenate([np.ravel(v) for v in base + joins + end])

    tau = np.linspace(0.0, 1.0, nodes)
    guess = np.zeros((size * len(rhs_list), nodes))
    for k, (start, stop) in enumerate(zip(knots[:-1], knots[1:])):
        block = guess[k * size:(k + 1) * size]
        block[2] = start + (stop - start) * tau
        block[[3, 7, 11]] = 1.0
        block[BASE:BASE + nt] = alpha[:, None]
    result = solve_bvp(fun, bc, tau, guess, tol=tol, max_nodes=max_nodes)
    if not result.success:
        raise RuntimeError(f"solve_bvp failed: {result.message}")
    start, end = result.sol(0.0)[:size], result.sol(1.0)[-size:]
    psi = end[BASE + tip_tube]
    rz = np.array([[np.cos(psi), -np.sin(psi), 0.0], [np.sin(psi), np.cos(psi), 0.0],
                   [0.0, 0.0, 1.0]])
    unknowns = np.concatenate((start[12:14], start[BASE + nt:]))
    return end[:3], end[3:12].reshape(3, 3) @ rz, unknowns, result
