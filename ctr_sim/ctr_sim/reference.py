"""Independent references: the same BVPs solved by ``scipy.integrate.solve_bvp``.

Used by the tests to check the shooting solver and by the benchmark as the speed baseline. The
equations are written afresh from Eq. (2.10) and (4.1)-(4.3), not through the compiled kernels.
"""
import math

import numpy as np
from scipy.integrate import solve_bvp


def _rhs(tube, fx, fy):
    def rhs(s, state, *params):
        theta, _, _, moment = state
        if params:  # contact: the force is the unknown parameter
            fx_, fy_ = fx * params[0][0], fy * params[0][0]
        else:
            fx_, fy_ = fx, fy
        return np.vstack((moment / tube.flexural_rigidity(s) + tube.precurvature(s),
                          np.cos(theta), np.sin(theta),
                          fx_ * np.sin(theta) - fy_ * np.cos(theta)))
    return rhs


def _initial_guess(tube, nodes):
    s = np.linspace(0.0, tube.length, nodes)
    theta = np.cumsum(np.concatenate(([0.0], np.diff(s) * tube.precurvature(s[1:]))))
    return s, np.vstack((theta, np.cumsum(np.concatenate(([0.0], np.diff(s) * np.cos(theta[1:])))),
                         np.cumsum(np.concatenate(([0.0], np.diff(s) * np.sin(theta[1:])))),
                         np.zeros_like(s)))


def rod_bvp(tube, fx: float, fy: float, mt: float, tol: float = 1e-10, nodes: int = 50,
            max_nodes: int = 100000):
    """Tip pose (x, y, theta) and base moment of the rod by ``solve_bvp``; raises if it fails."""
    def bc(start, end):
        return np.array([start[0], start[1], start[2], end[3] - mt])

    s, guess = _initial_guess(tube, nodes)
    result = solve_bvp(_rhs(tube, fx, fy), bc, s, guess, tol=tol, max_nodes=max_nodes)
    if not result.success:
        raise RuntimeError(f"solve_bvp failed: {result.message}")
    end = result.sol(tube.length)
    return np.array([end[1], end[2], end[0]]), float(result.sol(0.0)[3]), result


def rod_bvp_continuation(tube, fx: float, fy: float, mt: float, steps: int = 60,
                         tol: float = 1e-8, nodes: int = 200, max_nodes: int = 400000):
    """``rod_bvp`` followed from zero load in ``steps`` equal load fractions.

    Each step starts solve_bvp from the previous solution, so the answer is the equilibrium
    connected to the unloaded shape (unless a step jumps a fold). Returns tip pose (x, y,
    theta) and base moment; raises if a step fails.
    """
    s, guess = _initial_guess(tube, nodes)
    result = None
    for k in range(1, steps + 1):
        frac = k / steps

        def bc(start, end, frac=frac):
            return np.array([start[0], start[1], start[2], end[3] - frac * mt])

        result = solve_bvp(_rhs(tube, frac * fx, frac * fy), bc, s, guess, tol=tol,
                           max_nodes=max_nodes)
        if not result.success:
            raise RuntimeError(f"solve_bvp failed at load fraction {frac:.3g}: "
                               f"{result.message}")
        s, guess = result.x, result.y
    end = result.sol(tube.length)
    return np.array([end[1], end[2], end[0]]), float(result.sol(0.0)[3])


def contact_bvp(tube_exposed, q1, q2, wall_x, ke, tol=1e-10, nodes=50, force_guess=1e-3,
                max_nodes=100000):
    """World tip pose and normal force of the robot pressed on the wall, by ``solve_bvp``.

    The force magnitude is solve_bvp's unknown parameter; direction (-1, 0) in the world.
    """
    c, sn = math.cos(q2), math.sin(q2)

    def bc(start, end, params):
        tip_x = (q1 + end[1]) * c - end[2] * sn
        return np.array([start[0], start[1], start[2], end[3],
                         (tip_x - wall_x) - params[0] / ke])

    s, guess = _initial_guess(tube_exposed, nodes)
    result = solve_bvp(_rhs(tube_exposed, -c, sn), bc, s, guess, p=[force_guess], tol=tol,
                       max_nodes=max_nodes)
    if not result.success:
        raise RuntimeError(f"solve_bvp failed: {result.message}")
    end = result.sol(tube_exposed.length)
    world = ((q1 + end[1]) * c - end[2] * sn, (q1 + end[1]) * sn + end[2] * c, q2 + end[0])
    return np.array(world), float(result.p[0]), result
