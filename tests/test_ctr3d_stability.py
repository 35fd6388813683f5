"""Torsional stability of two precurved tubes (Dupont et al. 2010) in the spatial solver."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from ctr_sim.ctr3d import solve_ctr3d
from ctr_sim.ctr3d_robot import SpatialRobot
from ctr_sim.ctr3d_stability import CRITICAL_LAMBDA

NU = 0.33


def overlapping_pair(length, radius):
    """Two nitinol tubes, both precurved over their whole common length (beta = 0)."""
    tube = {"length": length, "youngs_modulus": 71.0e9, "radius_of_curvature": radius,
            "poissons_ratio": NU}
    return SpatialRobot.from_dict({"tubes": [
        {**tube, "outer_diameter": 0.406e-3, "inner_diameter": 0.203e-3},
        {**tube, "outer_diameter": 0.635e-3, "inner_diameter": 0.432e-3}]})


def lam(length, radius):
    return length * math.sqrt((1 + NU)) / radius  # L sqrt((1 + nu) k1 k2), k1 = k2


def test_dupont_parameter_is_the_closed_form():
    robot = overlapping_pair(0.04, 0.0385)
    report = solve_ctr3d(robot, [0, 1], [0, 0]).stability
    assert report.dupont_lambda == pytest.approx(lam(0.04, 0.0385), rel=1e-12)
    assert not report.past_bifurcation


@pytest.mark.parametrize("relative", [0.8, 2.0, 3.0])
def test_unloaded_relative_twist_solves_the_pendulum_bvp(relative):
    # no load: m = 0 and bending is the weighted precurvature, so theta = psi_2 - psi_1 obeys
    # theta'' = c sin(theta), theta(0) = alpha_2 - alpha_1, theta'(L) = 0 exactly
    length, radius = 0.04, 0.0385
    robot = overlapping_pair(length, radius)
    c = (lam(length, radius) / length) ** 2
    solution = solve_ctr3d(robot, [0.0, relative], [0.0, 0.0])
    reference = solve_bvp(lambda s, y: np.vstack((y[1], c * np.sin(y[0]))),
                          lambda a, b: np.array([a[0] - relative, b[1]]),
                          np.linspace(0, length, 30), np.vstack((np.full(30, relative),
                                                                 np.zeros(30))), tol=1e-10)
    tip_relative = relative + solution.twist[1] - solution.twist[0]
    assert reference.success and solution.converged and solution.stable
    assert tip_relative == pytest.approx(reference.sol(length)[0], abs=1e-7)


@pytest.mark.parametrize("length, radius", [(0.04, 0.0385), (0.06, 0.0314)])
def test_antiparallel_tubes_are_unstable_only_past_the_bifurcation(length, radius):
    robot = overlapping_pair(length, radius)
    past = lam(length, radius) > CRITICAL_LAMBDA
    # at alpha_2 - alpha_1 = pi the untwisted state is an equilibrium (x = 0 is exact)
    straight = solve_ctr3d(robot, [0.0, math.pi], [0.0, 0.0], guess=np.zeros(4))
    assert straight.converged and np.allclose(straight.twist, 0.0, atol=1e-12)
    assert straight.stability.past_bifurcation == past
    assert straight.stable == (not past)
    if past:
        # the twisted equilibria beside it are the stable ones: the tubes have snapped
        twisted = solve_ctr3d(robot, [0.0, math.pi], [0.0, 0.0], guess=[0, 0, 30.0, -30.0])
        assert twisted.converged and twisted.stable
        assert abs(twisted.twist[1] - twisted.twist[0]) > 0.5


def test_turning_past_the_fold_needs_a_jump():
    # lambda > pi/2: following the stable branch by warm starts, the tip relative rotation
    # lags behind alpha and then jumps (snaps) as the branch ends at a fold
    robot = overlapping_pair(0.06, 0.0314)
    guess, tips = None, []
    for relative in np.linspace(0.0, 2 * math.pi, 73)[1:]:
        solution = solve_ctr3d(robot, [0.0, relative], [0.0, 0.0], guess=guess)
        assert solution.converged and solution.stable
        guess = solution.unknowns
        tips.append(relative + solution.twist[1] - solution.twist[0])
    assert np.max(np.diff(tips)) > 1.0  # a snap larger than ten alpha steps
