"""Continuum inverse: Newton on the wrench of the rod BVP with exact sensitivities."""
import numpy as np
import pytest

from ctr_estimator.continuum import ContinuumInverse
from ctr_sim.robot import Robot
from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube, inner_tube
from ctr_sim.validate import InputError

WRENCHES = [(3e-3, -4e-3, 1e-5), (-8e-3, 5e-3, -1e-4), (0.0, 1e-2, 0.0), (2e-2, 0.0, 2e-4)]


@pytest.mark.parametrize("wrench", WRENCHES)
def test_recovers_a_known_wrench_to_solver_tolerance(wrench):
    tube = inner_tube()
    pose = solve_rod(tube, *wrench, xtol=1e-15).tip
    solution = ContinuumInverse(tube).solve(pose, tube.length)
    assert solution.converged and solution.residual <= 1e-12
    # a 1e-12 m tip tolerance bounds the wrench error by |K| 1e-12 (K ~ 3.5e3 N/m here)
    np.testing.assert_allclose(solution.wrench, wrench, atol=1e-11)


def test_stiffness_is_the_inverse_tip_compliance_of_solve_rod():
    tube = inner_tube()
    wrench = WRENCHES[1]
    reference = solve_rod(tube, *wrench, compliance=True, xtol=1e-15)
    solution = ContinuumInverse(tube).solve(reference.tip, tube.length)
    np.testing.assert_allclose(solution.compliance, reference.compliance, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(solution.stiffness @ reference.compliance, np.eye(3), atol=1e-7)


def test_exposed_length_matches_the_robot_simulator():
    """Contact wrench from the simulator (Eq. 4.1-4.3), recovered from the tip pose alone."""
    tube = Tube(0.027, 8.9e-5, 8.9e-5, 0.027, 0.009)
    robot = Robot(tube)
    q1, q2, q3 = 0.01, 0.3, 0.018
    free = robot.free_tip(q1, q2, q3)
    contact = robot.solve_contact(q1, q2, q3, free[0] - 5e-4, 200.0)
    assert contact.in_contact and contact.force > 0
    solution = ContinuumInverse(tube).solve(contact.tip_base, q3)
    assert solution.converged
    np.testing.assert_allclose(solution.wrench, contact.wrench_base, atol=1e-9)


def test_warm_start_changes_cost_not_answer():
    tube = inner_tube()
    pose = solve_rod(tube, *WRENCHES[0], xtol=1e-15).tip
    inverse = ContinuumInverse(tube)
    cold = inverse.solve(pose, tube.length)
    warm = inverse.solve(pose, tube.length, np.array(WRENCHES[0]) * 1.01)
    assert warm.iterations < cold.iterations
    np.testing.assert_allclose(warm.wrench, cold.wrench, atol=1e-11)


def test_unreachable_pose_is_reported_not_nan():
    tube = inner_tube()
    solution = ContinuumInverse(tube).solve([0.05, 0.0, 0.0], tube.length)   # beyond its length
    assert not solution.converged
    assert "did not converge" in solution.message


def test_q3_is_checked():
    with pytest.raises(InputError, match="q3"):
        ContinuumInverse(inner_tube()).solve([0.0, 0.0, 0.0], 0.03)
