"""The robot Jacobian in the deformed configuration (Eq. 4.11) against finite differences."""
import math

import numpy as np
import pytest

from ctr_controller.kinematics import base_curvature, tip_jacobian, world_compliance, world_force
from ctr_controller.laws import resultant_compliance
from ctr_sim.robot import Robot, base_to_world, world_to_base
from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube, inner_tube


def rotation(angle):
    return np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])


VARIABLE = Tube(0.027, 1.2e-4, 6.0e-5, 0.020, 0.040, "variable EI and curvature")


def loaded_pose(tube, joints, world_force, moment=0.0, steps=400):
    """World tip pose under a fixed world tip force, plus base-frame pose, wrench, compliance."""
    q1, q2, q3 = joints
    fx, fy = rotation(q2).T @ world_force
    solution = solve_rod(tube.exposed(q3), fx, fy, moment, compliance=True, steps=steps)
    tip = solution.tip.reshape(3)
    world = np.array(base_to_world(q1, q2, *tip))
    return world, tip, np.array([fx, fy, moment]), solution.compliance.reshape(3, 3)


def finite_difference(tube, joints, world_force, moment):
    steps = (1e-7, 1e-6, 1e-7)
    columns = []
    for j, h in enumerate(steps):
        dq = np.zeros(3)
        dq[j] = h
        plus = loaded_pose(tube, joints + dq, world_force, moment)[0]
        minus = loaded_pose(tube, joints - dq, world_force, moment)[0]
        columns.append((plus - minus) / (2 * h))
    return np.column_stack(columns)


@pytest.mark.parametrize("tube, joints, world_force, moment", [
    (inner_tube(), (0.010, -0.3, 0.020), (-4e-3, 0.0), 0.0),
    (inner_tube(), (0.012, 0.2, 0.026), (-2e-3, 1e-3), 2e-6),
    (inner_tube(), (0.008, -0.6, 0.012), (0.0, 0.0), 0.0),
    (VARIABLE, (0.010, -0.1, 0.018), (-6e-3, -2e-3), -5e-6),
])
def test_jacobian_matches_finite_differences_at_constant_world_load(tube, joints, world_force,
                                                                    moment):
    joints = np.array(joints)
    _, tip_base, wrench, compliance = loaded_pose(tube, joints, np.array(world_force), moment)
    analytic = tip_jacobian(tube, joints, tip_base, wrench, compliance)
    numeric = finite_difference(tube, joints, np.array(world_force), moment)
    scale = np.max(np.abs(numeric), axis=0)
    assert np.all(np.abs(analytic - numeric) <= 1e-6 * scale + 1e-9)


def test_extension_column_carries_the_base_curvature():
    """Extending q3 turns everything distal by kappa_b dq3: without it the column is wrong."""
    tube, joints = inner_tube(), np.array([0.010, -0.3, 0.020])
    _, tip_base, wrench, compliance = loaded_pose(tube, joints, np.array([-4e-3, 0.0]))
    kappa = base_curvature(tube, joints[2], tip_base, wrench)
    assert kappa == pytest.approx(1 / 0.027 + (wrench[1] * tip_base[0] - wrench[0] *
                                              tip_base[1]) / tube.flexural_rigidity(0.007))
    jacobian = tip_jacobian(tube, joints, tip_base, wrench, compliance)
    assert jacobian[2, 2] == pytest.approx(kappa * (1 + (compliance[2, :2] @
                                                         [wrench[1], -wrench[0]])))
    # a straight tube extends along the shaft only
    straight = Tube(0.027, 8.88e-5, 8.88e-5)
    _, tip_s, _, comp_s = loaded_pose(straight, joints, np.zeros(2))
    column = tip_jacobian(straight, joints, tip_s, np.zeros(3), comp_s)[:, 2]
    np.testing.assert_allclose(column, [math.cos(-0.3), math.sin(-0.3), 0.0], atol=1e-12)


@pytest.mark.parametrize("ke", [5.0, 500.0, 5e6])
def test_linear_contact_model_predicts_the_contact_plant(ke):
    """J and K_r^-1 (Eq. 4.5-4.6) predict the contact BVP's force and tip Y change for a dq."""
    tube, joints = inner_tube(), np.array([0.010, -0.3, 0.020])
    robot = Robot(tube)
    wall_x = robot.free_tip(*joints)[0] - 2e-3 * (1e-3 + 1.0 / ke)      # about 2 mN
    start = robot.solve_contact(*joints, wall_x, ke)
    assert start.in_contact and start.force > 1e-4
    fx, fy, m = start.wrench_base
    compliance = solve_rod(tube.exposed(joints[2]), fx, fy, m, compliance=True).compliance
    compliance = compliance.reshape(3, 3)
    jacobian = tip_jacobian(tube, joints, start.tip_base, start.wrench_base, compliance)[:2]
    resultant = resultant_compliance(world_compliance(joints[1], compliance), 1.0 / ke)
    for dq in (np.array([2e-8, 0.0, 0.0]), np.array([0.0, 1e-6, 0.0]),
               np.array([0.0, 0.0, 2e-8])):
        after = robot.solve_contact(*(joints + dq), wall_x, ke, warm_start=start)
        free_motion = jacobian @ dq
        force_change = free_motion[0] / resultant[0, 0]
        tip_y_change = free_motion[1] - resultant[1, 0] * force_change
        scale = max(abs(force_change), 1e-9)
        assert after.force - start.force == pytest.approx(force_change, rel=2e-3, abs=1e-3 *
                                                          scale)
        assert after.tip[1] - start.tip[1] == pytest.approx(tip_y_change, rel=2e-3, abs=1e-12)


def test_world_to_base_inverts_base_to_world():
    joints = (0.011, 0.37, 0.02)
    pose = (0.0171, 0.0052, 0.61)
    world = base_to_world(joints[0], joints[1], *pose)
    np.testing.assert_allclose(world_to_base(joints, world), pose, atol=1e-15)


def test_world_compliance_rotates_the_force_block():
    compliance = np.array([[0.01, 0.003, 0.2], [0.003, 0.05, 0.9], [0.2, 0.9, 40.0]])
    rot = rotation(0.4)
    np.testing.assert_allclose(world_compliance(0.4, compliance),
                               rot @ compliance[:2, :2] @ rot.T, rtol=1e-13)
    np.testing.assert_allclose(world_force(0.4, [1e-3, -2e-3, 5e-6]), rot @ [1e-3, -2e-3],
                               rtol=1e-13)


@pytest.mark.parametrize("ke", [500.0, 5e4])
def test_stuck_gain_predicts_the_rough_wall_plant_where_the_sliding_one_under_reads(ke):
    """A tip stuck by friction (ctr_sim.wall's stick): the normal force answers a dq by the
    first row of (K_r^-1)^-1 J dq (ctr_controller.safety.wall_force_gains), more than the
    frictionless wall's 1 / (K_r^-1)_XX predicts; the ceiling's prediction takes the larger."""
    from ctr_controller.safety import wall_force_gains
    from ctr_sim.wall import Wall

    tube, joints = inner_tube(), np.array([0.010, -0.3, 0.020])
    robot = Robot(tube)
    wall_x = robot.free_tip(*joints)[0] - 2e-3 * (1e-3 + 1.0 / ke)      # about 2 mN
    wall = Wall(wall_x, ke, friction=1.0)
    start = robot.solve_contact(*joints, wall_x, ke)                # touched: it sticks there
    fx, fy, m = start.wrench_base
    compliance = solve_rod(tube.exposed(joints[2]), fx, fy, m, compliance=True).compliance
    jacobian = tip_jacobian(tube, joints, start.tip_base, start.wrench_base,
                            compliance.reshape(3, 3))[:2]
    resultant = resultant_compliance(world_compliance(joints[1], compliance.reshape(3, 3)),
                                     1.0 / ke)
    sliding, stuck = wall_force_gains(resultant, 0.0), wall_force_gains(resultant, 1.0, True)
    assert len(sliding) == 1 and stuck[0] == sliding[0]
    assert len(stuck) == 2      # mu = 1 locks the slide: the stuck wall is the other
    for dq in (np.array([2e-8, 0.0, 0.0]), np.array([0.0, 1e-6, 0.0]),
               np.array([0.0, 0.0, 2e-8])):
        after = wall.solve(robot, joints + dq, 0.0, warm_start=start)
        assert after.in_contact and after.tip[1] == pytest.approx(start.tip[1], abs=1e-12)
        free_motion = jacobian @ dq
        predicted = np.array(stuck[-1]) @ free_motion
        change = after.force - start.force
        assert change == pytest.approx(predicted, rel=5e-3, abs=1e-3 * abs(predicted))
        frictionless = sliding[0][0] * free_motion[0]
        assert abs(change - frictionless) > 0.05 * abs(change)
    assert stuck[-1][0] > 1.25 * sliding[0][0]
