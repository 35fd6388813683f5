"""The spatial CTR solver against the planar rod, closed forms, solve_bvp and finite differences."""
import math

import numpy as np
import pytest
from scipy.linalg import expm

from ctr_sim import _ctr3d_kernels as kernels
from ctr_sim.ctr3d import make_problem, quaternion, solve_ctr3d
from ctr_sim.ctr3d_reference import ctr3d_bvp
from ctr_sim.ctr3d_robot import SpatialRobot, load_robot
from ctr_sim.rod import solve_rod
from ctr_sim.tube import load_tube
from ctr_sim.validate import InputError

NITINOL = {"youngs_modulus": 71.0e9, "poissons_ratio": 0.33}


def tube_entry(length, straight, od, id_, radius, **extra):
    return {"length": length, "straight_length": straight, "outer_diameter": od,
            "inner_diameter": id_, "radius_of_curvature": radius, **NITINOL, **extra}


def single(tube_name):
    """The planar tube file as a one-tube spatial robot (all of it precurved)."""
    data = load_tube(tube_name).to_dict()
    data.pop("name", None)
    return SpatialRobot.from_dict({"tubes": [data]}), load_tube(tube_name)


@pytest.mark.parametrize("tube_name, load", [
    ("ctr_inner", (0.005, 0.003, 1e-4)),
    ("ctr_inner", (-0.1 * np.cos(2.72), 0.1 * np.sin(2.72), 0.0)),
    ("ctr_inner", (0.15, -0.1, -2e-4)),
    ("variable_curvature", (0.004, -0.006, 2e-4)),
    ("catheter", (-0.004, 0.002, 2.5e-4)),
])
def test_one_tube_in_plane_equals_the_planar_rod(tube_name, load):
    # planar (x, y, moment about z) is spatial (z, x, moment about y): the bending plane is x-z
    robot, tube = single(tube_name)
    fx, fy, mt = load
    planar = solve_rod(tube, fx, fy, mt)
    spatial = solve_ctr3d(robot, [0.0], [0.0], [fy, 0.0, fx, 0.0, mt, 0.0])
    assert spatial.converged and planar.success
    x, y, theta = planar.tip
    assert np.max(np.abs(spatial.tip_position - [y, 0.0, x])) < 1e-9
    expected = [math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0]
    assert np.allclose(spatial.tip_quaternion, expected, atol=1e-8)
    assert spatial.base_wrench[4] == pytest.approx(planar.base_moment, rel=1e-7, abs=1e-11)
    assert np.allclose(spatial.twist, 0.0, atol=1e-12)


def test_turning_one_tube_and_its_load_turns_the_solution():
    robot, _ = single("ctr_inner")
    wrench = np.array([0.01, -0.004, 0.006, 1e-4, -5e-5, 2e-5])
    angle = 0.7
    rz = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0],
                   [0, 0, 1]])
    plain = solve_ctr3d(robot, [0.0], [0.0], wrench)
    turned = solve_ctr3d(robot, [angle], [0.0], np.concatenate((rz @ wrench[:3],
                                                                rz @ wrench[3:])))
    assert np.allclose(turned.tip_position, rz @ plain.tip_position, atol=1e-13)
    assert np.allclose(turned.tip_rotation, rz @ plain.tip_rotation, atol=1e-11)
    assert turned.twist == pytest.approx(plain.twist, abs=1e-11)
    assert abs(plain.twist[0]) > 1e-3  # the tip moment's axial part twists it


def rigid_tip(robot, alpha, beta):
    """Unloaded tip of torsionally rigid tubes: constant-curvature arcs of the weighted curvature.

    In each section u = sum EI_i Rz(alpha_i) u*_i / sum EI_i (the tubes present), and p, R follow
    from the matrix exponential of the twist (u, e3).
    """
    table = robot.kernel_table(beta)
    tip_tube = int(np.argmax(table[:, kernels.END]))
    knots = np.unique(np.concatenate(([0.0], table[:, kernels.CURVE_START],
                                      table[:, kernels.END])))
    knots = knots[(knots >= 0) & (knots <= table[tip_tube, kernels.END])]
    pose = np.eye(4)
    for start, stop in zip(knots[:-1], knots[1:]):
        mid = 0.5 * (start + stop)
        present = table[:, kernels.END] > mid
        curved = present & (table[:, kernels.CURVED] > 0) & (table[:, kernels.CURVE_START] < mid)
        ei = table[:, kernels.EI]
        kappa = np.where(curved, 1.0 / np.where(curved, table[:, kernels.RADIUS], 1.0), 0.0)
        u = np.array([-(ei * kappa * np.sin(alpha)).sum(), (ei * kappa * np.cos(alpha)).sum(),
                      0.0]) / ei[present].sum()
        twist = np.zeros((4, 4))
        twist[:3, :3] = [[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]]
        twist[2, 3] = 1.0
        pose = pose @ expm(twist * (stop - start))
    return pose[:3, 3], pose[:3, :3] @ np.array(
        [[math.cos(alpha[tip_tube]), -math.sin(alpha[tip_tube]), 0],
         [math.sin(alpha[tip_tube]), math.cos(alpha[tip_tube]), 0], [0, 0, 1]])


@pytest.mark.parametrize("alpha, beta", [
    ([0.0, 1.0], [-0.02, -0.005]),
    ([0.4, -2.5], [-0.03, 0.0]),
    ([0.2, 2.0, -1.0], [-0.035, -0.02, -0.01]),
])
def test_torsionally_rigid_limit_is_the_weighted_precurvature(alpha, beta):
    stiff = {"shear_modulus": 1e21, "youngs_modulus": 71.0e9}
    tubes = [tube_entry(0.08, 0.053, 0.406e-3, 0.203e-3, 0.027),
             tube_entry(0.06, 0.0335, 0.635e-3, 0.432e-3, 0.080),
             tube_entry(0.04, 0.0, 0.9e-3, 0.7e-3, 0.2)][:len(alpha)]
    for entry in tubes:
        entry.pop("poissons_ratio")
        entry.update(stiff)
    robot = SpatialRobot.from_dict({"tubes": tubes})
    solution = solve_ctr3d(robot, alpha, beta)
    position, rotation = rigid_tip(robot, np.array(alpha), np.array(beta))
    assert solution.converged
    assert np.max(np.abs(solution.tip_position - position)) < 1e-9
    assert np.max(np.abs(solution.tip_rotation - rotation)) < 1e-8
    # the same robot with GJ = EI / 1.33 twists and lands elsewhere
    compliant = SpatialRobot.from_dict({"tubes": [
        {k: v for k, v in t.items() if k != "shear_modulus"} for t in tubes]})
    assert np.max(np.abs(solve_ctr3d(compliant, alpha, beta).tip_position - position)) > 1e-5


def random_case(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 4))
    tubes, length, od = [], 0.03 + 0.02 * n, 0.3e-3
    for i in range(n):
        curved = rng.uniform(0.01, 0.025)
        tubes.append(tube_entry(length, length - curved, od, od - 0.1e-3,
                                float(rng.uniform(0.03, 0.1)),
                                poissons_ratio=float(rng.uniform(0.2, 0.4))))
        length, od = length - 0.012, od + 0.25e-3
    robot = SpatialRobot.from_dict({"tubes": tubes})
    beta = [-float(rng.uniform(0.4, 0.8)) * (t.length - t.curved_length) for t in robot.tubes]
    wrench = np.concatenate((rng.normal(0, 0.01, 3), rng.normal(0, 1e-4, 3)))
    return robot, rng.uniform(-np.pi, np.pi, n), beta, wrench


@pytest.mark.parametrize("seed", [1, 2])
def test_random_robots_match_solve_bvp(seed):
    robot, alpha, beta, wrench = random_case(seed)
    points = [[0.01, 0.004, -0.002, 0.001]]
    solution = solve_ctr3d(robot, alpha, beta, wrench, point_forces=points)
    position, rotation, unknowns, _ = ctr3d_bvp(robot, alpha, beta, wrench, points, tol=1e-9)
    assert solution.converged
    assert np.max(np.abs(solution.tip_position - position)) < 2e-9
    assert np.max(np.abs(solution.tip_rotation - rotation)) < 1e-7
    assert np.allclose(solution.unknowns, unknowns, rtol=1e-5, atol=1e-9)


def test_shipped_three_tube_matches_solve_bvp():
    robot = load_robot("three_tube")
    alpha, beta, wrench = [0.5, -1.0, 0.2], [-0.03, -0.02, -0.01], [5e-3, 0, -0.01, 1e-5, 0, 2e-5]
    solution = solve_ctr3d(robot, alpha, beta, wrench)
    position, rotation, _, _ = ctr3d_bvp(robot, alpha, beta, wrench, tol=1e-9)
    assert np.max(np.abs(solution.tip_position - position)) < 2e-9


def test_shooting_jacobian_matches_finite_differences():
    robot, alpha, beta, wrench = random_case(3)
    problem = make_problem(robot, alpha, beta, wrench)
    nx = 2 + len(alpha)
    x = solve_ctr3d(robot, alpha, beta, wrench).unknowns + 1e-3 * np.arange(1, nx + 1) * 1e-3

    def residuals(x):
        y = kernels.shoot(problem.grid, problem.table, kernels.initial_state(
            problem.table, problem.alpha, x, 0), problem.force, problem.point_s,
            problem.point_f, np.zeros((nx, 3)), np.empty((0, kernels.state_size(nx - 2))))
        out = np.empty((nx + 1, nx))
        kernels.residual(y, problem.table, problem.tip_tube, problem.moment,
                         problem.scale_moment, problem.length, nx, out)
        return out[0], out[1:].T, y

    _, exact, y = residuals(x)
    numeric = np.empty((nx, nx))
    for j in range(nx):
        h = 1e-7 * max(1.0, abs(x[j]))
        step = np.zeros(nx)
        step[j] = h
        numeric[:, j] = (residuals(x + step)[0] - residuals(x - step)[0]) / (2 * h)
    assert np.allclose(exact, numeric, rtol=1e-6, atol=1e-6 * np.abs(exact).max())


def test_compliance_matches_finite_differences():
    robot, alpha, beta, wrench = random_case(4)
    solution = solve_ctr3d(robot, alpha, beta, wrench, compliance=True)
    steps = np.array([1e-6] * 3 + [1e-8] * 3)
    numeric = np.empty((6, 6))
    for j in range(6):
        delta = np.zeros(6)
        delta[j] = steps[j]
        plus = solve_ctr3d(robot, alpha, beta, wrench + delta, guess=solution.unknowns)
        minus = solve_ctr3d(robot, alpha, beta, wrench - delta, guess=solution.unknowns)
        turn = plus.tip_rotation @ minus.tip_rotation.T
        numeric[:3, j] = (plus.tip_position - minus.tip_position) / (2 * steps[j])
        numeric[3:, j] = 0.5 * np.array([turn[2, 1] - turn[1, 2], turn[0, 2] - turn[2, 0],
                                         turn[1, 0] - turn[0, 1]]) / (2 * steps[j])
    scale = np.abs(numeric).max(axis=0)
    assert np.all(np.abs(solution.compliance - numeric) <= 1e-5 * scale + 1e-12)


def test_point_force_at_the_tip_is_the_tip_force():
    robot = load_robot("two_tube")
    force = [0.004, -0.003, 0.002]
    tip = solve_ctr3d(robot, [0.0, 1.0], [-0.02, -0.01], force + [0, 0, 0])
    point = solve_ctr3d(robot, [0.0, 1.0], [-0.02, -0.01], point_forces=[[0.04] + force])
    assert np.allclose(tip.tip_position, point.tip_position, atol=1e-14)
    assert np.allclose(point.base_wrench[:3], force)


def test_continuation_recovers_from_a_bad_start():
    robot = load_robot("two_tube")
    args = ([0.0, 2.5], [-0.02, -0.005], [0.05, -0.08, 0.02, 0, 0, 0])
    direct = solve_ctr3d(*((robot,) + args))
    rescued = solve_ctr3d(*((robot,) + args), guess=[1.0, -1.0, 500.0, -500.0])
    assert rescued.converged and rescued.continuation == "alpha and load"
    assert np.allclose(rescued.tip_position, direct.tip_position, atol=1e-11)


def test_non_convergence_is_reported_not_returned():
    solution = solve_ctr3d(load_robot("two_tube"), [0, 1], [-0.02, 0], xtol=1e-30)
    assert not solution.converged and "no solution" in solution.message
    assert np.isnan(solution.tip_position).all() and np.isnan(solution.twist).all()


def test_quaternion_and_shape():
    robot = load_robot("three_tube")
    solution = solve_ctr3d(robot, [0.3, 1.0, 0.0], [-0.03, -0.02, -0.01],
                           s_eval=np.linspace(0, 0.05, 11))
    w, x, y, z = solution.tip_quaternion
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(rotation, solution.tip_rotation, atol=1e-12)
    assert np.allclose(solution.positions[-1], solution.tip_position, atol=1e-15)
    assert list(solution.sections) == [3] * 7 + [2] * 2 + [1] * 2  # ends at 30, 40, 50 mm
    for turn in (np.diag([1.0, -1, -1]), np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1])):
        assert np.allclose(np.abs(quaternion(turn)), np.abs(quaternion(turn)).round())


@pytest.mark.parametrize("kwargs, field", [
    ({"alpha": [0.0]}, "alpha"), ({"beta": [0.0, 0.01]}, "beta\\[1\\]"),
    ({"beta": [-0.07, 0.0]}, "beta\\[0\\]"), ({"wrench": [1, 2, 3]}, "wrench"),
    ({"wrench": [0, 0, 0, np.nan, 0, 0]}, "wrench"), ({"steps": 2}, "steps"),
    ({"xtol": 0.0}, "xtol"), ({"point_forces": [[0.5, 0, 0, 1]]}, "point_forces"),
    ({"s_eval": [0.3]}, "s_eval"), ({"guess": [0, 0]}, "guess"),
])
def test_bad_input_names_the_argument(kwargs, field):
    args = {"alpha": [0.0, 0.0], "beta": [0.0, 0.0], **kwargs}
    with pytest.raises(InputError, match=field):
        solve_ctr3d(load_robot("two_tube"), **args)
