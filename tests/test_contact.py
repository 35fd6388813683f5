"""Robot against the spring wall (Eq. 4.1-4.3) against solve_bvp and physical limits."""
import math

import numpy as np
import pytest

from ctr_sim.reference import contact_bvp
from ctr_sim.robot import Robot, base_to_world
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube, load_tube
from ctr_sim.validate import InputError


@pytest.fixture(scope="module")
def robot():
    return Robot(inner_tube())


@pytest.mark.parametrize("ke", [5.0, 500.0, 5e4, 5e6])
@pytest.mark.parametrize("joints, penetration", [((0.010, 0.0, 0.027), 7e-4),
                                                 ((0.008, 0.25, 0.020), 3e-4),
                                                 ((0.012, -0.2, 0.015), 1e-4)])
def test_matches_solve_bvp_from_soft_to_stiff(robot, ke, joints, penetration):
    wall_x = robot.free_tip(*joints)[0] - penetration
    solution = robot.solve_contact(*joints, wall_x, ke)
    assert solution.converged and solution.in_contact
    tip, force, _ = contact_bvp(robot.tube.exposed(joints[2]), joints[0], joints[1], wall_x, ke,
                                tol=1e-9, max_nodes=200000)
    assert np.max(np.abs(np.array(solution.tip[:2]) - tip[:2])) < 1e-9
    assert solution.force == pytest.approx(force, rel=1e-6, abs=ke * 2e-9)


def test_contact_law_and_frictionless_wrench(robot):
    joints, wall_x, ke = (0.010, 0.1, 0.027), 0.031, 500.0
    solution = robot.solve_contact(*joints, wall_x, ke)
    X, _, _ = solution.tip
    assert solution.force == pytest.approx(ke * (X - wall_x), rel=1e-9)
    assert X > wall_x
    # the base-frame wrench is the world wrench (-force, 0, 0) rotated by -q2, with no moment
    q2 = joints[1]
    fx, fy, m = solution.wrench_base
    assert fx == pytest.approx(-solution.force * math.cos(q2))
    assert fy == pytest.approx(solution.force * math.sin(q2))
    assert m == 0.0
    # and the rod under that wrench ends where the contact solution says
    rod = solve_rod(robot.tube.exposed(joints[2]), fx, fy, 0.0)
    assert np.allclose(base_to_world(joints[0], q2, *rod.tip), solution.tip, atol=1e-12)


def test_stiff_wall_holds_the_tip_on_its_surface(robot):
    solution = robot.solve_contact(0.010, 0.0, 0.027, 0.032, 5e6)
    assert solution.tip[0] - 0.032 == pytest.approx(solution.force / 5e6, rel=1e-6)
    assert solution.wall_displacement < 1e-8


def test_no_contact_returns_the_free_tip(robot):
    free = robot.free_tip(0.010, 0.0, 0.027)
    solution = robot.solve_contact(0.010, 0.0, 0.027, free[0] + 1e-4, 5.0)
    assert solution.converged and not solution.in_contact and solution.force == 0.0
    assert np.allclose(solution.tip, free)
    assert free[0] == pytest.approx(0.010 + 0.027 * math.sin(1.0), abs=1e-9)  # the solver accuracy


def test_warm_start_changes_nothing_but_cost(robot):
    cold = robot.solve_contact(0.010, 0.05, 0.025, 0.030, 5e6)
    nearby = robot.solve_contact(0.0101, 0.05, 0.025, 0.030, 5e6)
    warm = robot.solve_contact(0.010, 0.05, 0.025, 0.030, 5e6, warm_start=nearby)
    assert np.allclose(warm.tip, cold.tip, atol=1e-12)
    assert warm.force == pytest.approx(cold.force, rel=1e-7)
    assert warm.iterations <= cold.iterations


@pytest.mark.parametrize("penetration, ke", [(1e-4, 5.0), (3e-3, 5e6), (-1e-3, 5.0)])
def test_the_shape_from_a_solutions_base_moment_is_the_solved_rods(penetration, ke):
    """The loaded shape as one RK4 shot from the contact solution's m(0) matches the rod
    solved again (ctr_sim.rod.solve_rod) and ends at the solution's tip, in contact or free;
    a shape of another q3 leaves the robot's cache of the last q3 as it was."""
    robot = Robot(inner_tube())
    joints = (0.01, -0.3, 0.02)
    solution = robot.solve_contact(*joints, robot.free_tip(*joints)[0] - penetration, ke)
    assert solution.converged and solution.in_contact == (penetration > 0)
    solved = robot.shape(*joints, solution.wrench_base, 32)
    shot = robot.shape(*joints, solution.wrench_base, 32, base_moment=solution.base_moment)
    np.testing.assert_allclose(shot, solved, rtol=0, atol=1e-10)
    assert math.hypot(shot[0][-1] - solution.tip[0], shot[1][-1] - solution.tip[1]) < 1e-9
    cache = robot._cache
    robot.shape(0.01, -0.3, 0.019, solution.wrench_base, 32, base_moment=solution.base_moment)
    assert robot._cache is cache and robot._cached_q3 == joints[2]


def test_force_grows_with_penetration_and_stiffness(robot):
    forces = [robot.solve_contact(0.010, 0.0, 0.027, wall, 500.0).force
              for wall in (0.0325, 0.032, 0.031, 0.030)]
    assert np.all(np.diff(forces) > 0)
    by_stiffness = [robot.solve_contact(0.010, 0.0, 0.027, 0.032, ke).force
                    for ke in (5.0, 50.0, 500.0, 5e6)]
    assert np.all(np.diff(by_stiffness) > 0)


def test_variable_curvature_tube_in_contact():
    tube = load_tube("variable_curvature")
    robot = Robot(tube)
    free = robot.free_tip(0.01, 0.0, 0.02)
    solution = robot.solve_contact(0.01, 0.0, 0.02, free[0] - 3e-4, 500.0)
    tip, force, _ = contact_bvp(tube.exposed(0.02), 0.01, 0.0, free[0] - 3e-4, 500.0, tol=1e-9)
    assert np.max(np.abs(np.array(solution.tip[:2]) - tip[:2])) < 1e-9


@pytest.mark.parametrize("args, field", [
    ((0.01, 0.0, 0.0, 0.03, 5.0), "q3"), ((0.01, 0.0, 0.03, 0.03, 5.0), "q3"),
    ((0.01, 0.0, 0.02, 0.03, 0.0), "ke"), ((math.nan, 0.0, 0.02, 0.03, 5.0), "q1"),
    ((0.01, 0.0, 0.02, math.inf, 5.0), "wall_x"), ((0.01, 9.0, 0.02, 0.03, 5.0), "q2"),
])
def test_bad_input_names_the_field(robot, args, field):
    with pytest.raises(InputError, match=field):
        robot.solve_contact(*args)
