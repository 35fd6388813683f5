"""The shooting rod solver against analytic solutions and scipy.integrate.solve_bvp."""
import numpy as np
import pytest

from ctr_sim.reference import rod_bvp
from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube, inner_tube, load_tube
from ctr_sim.validate import InputError

STRAIGHT = Tube(0.027, 8.88e-5, 8.88e-5)


def test_pure_tip_moment_bends_a_straight_tube_into_a_circular_arc():
    mt = 1.5e-3
    kappa = mt / STRAIGHT.flexural_rigidity_base
    s = np.linspace(0, STRAIGHT.length, 9)
    sol = solve_rod(STRAIGHT, 0.0, 0.0, mt, s)
    assert sol.success
    assert np.allclose(sol.x, np.sin(kappa * s) / kappa, atol=1e-12)
    assert np.allclose(sol.y, (1 - np.cos(kappa * s)) / kappa, atol=1e-12)
    assert np.allclose(sol.theta, kappa * s, atol=1e-12)
    assert np.allclose(sol.m, mt, rtol=1e-12)


def test_small_load_cantilever_deflection():
    force = 1e-6  # tiny: the linear beam theory limit
    ei, length = STRAIGHT.flexural_rigidity_base, STRAIGHT.length
    sol = solve_rod(STRAIGHT, 0.0, force, 0.0)
    assert sol.tip[1] == pytest.approx(force * length**3 / (3 * ei), rel=1e-6)
    assert sol.tip[2] == pytest.approx(force * length**2 / (2 * ei), rel=1e-6)
    assert sol.base_moment == pytest.approx(force * length, rel=1e-6)


def test_unloaded_precurved_tube_is_an_exact_arc():
    tube = inner_tube()
    radius = tube.radius_base
    s = np.linspace(0, tube.length, 11)
    sol = solve_rod(tube, 0, 0, 0, s)
    assert np.allclose(sol.x, radius * np.sin(s / radius), atol=1e-12)
    assert np.allclose(sol.y, radius * (1 - np.cos(s / radius)), atol=1e-12)
    assert np.allclose(sol.m, 0.0)


def test_unloaded_linear_radius_gives_logarithmic_angle():
    tube = load_tube("variable_curvature")  # r(s) = b + a s
    a = (tube.radius_tip - tube.radius_base) / tube.length
    s = np.linspace(0, tube.length, 11)
    sol = solve_rod(tube, 0, 0, 0, s)
    assert np.allclose(sol.theta, np.log((tube.radius_base + a * s) / tube.radius_base) / a,
                       atol=1e-11)


def test_tip_moment_on_linear_stiffness_gives_logarithmic_angle():
    tube = load_tube("catheter_variable_stiffness")  # EI(s) = EI0 + c s, straight
    c = (tube.flexural_rigidity_tip - tube.flexural_rigidity_base) / tube.length
    mt = 2e-4
    s = np.linspace(0, tube.length, 11)
    sol = solve_rod(tube, 0, 0, mt, s)
    expected = mt / c * np.log(tube.flexural_rigidity(s) / tube.flexural_rigidity_base)
    assert np.allclose(sol.theta, expected, atol=1e-11)


@pytest.mark.parametrize("tube_name, load", [
    ("ctr_inner", (0.005, 0.003, 1e-4)),
    ("ctr_inner", (-0.1 * np.cos(2.72), 0.1 * np.sin(2.72), 0.0)),   # Fig. 2.4: 100 mN at 156 deg
    ("ctr_inner", (0.15, -0.1, -2e-4)),
    ("variable_curvature", (0.004, -0.006, 2e-4)),
    ("catheter_variable_stiffness", (0.004, -0.004, -2.5e-4)),
    ("catheter", (-0.004, 0.002, 2.5e-4)),
])
def test_matches_solve_bvp(tube_name, load):
    tube = load_tube(tube_name)
    reference_tip, reference_m0, _ = rod_bvp(tube, *load, tol=1e-10, max_nodes=200000)
    sol = solve_rod(tube, *load)
    assert sol.success
    assert np.max(np.abs(sol.tip[:2] - reference_tip[:2])) < 1e-9
    assert sol.tip[2] == pytest.approx(reference_tip[2], abs=1e-7)
    assert sol.base_moment == pytest.approx(reference_m0, rel=1e-6, abs=1e-10)


def test_batch_equals_single_solves_and_shape_points_are_exact():
    tube = inner_tube()
    angles = np.linspace(0, 2 * np.pi, 7)
    fx, fy = 0.0075 * np.cos(angles), 0.0075 * np.sin(angles)
    s = np.linspace(0, tube.length, 31)
    batch = solve_rod(tube, fx, fy, 1e-4, s)
    assert batch.x.shape == (7, 31) and np.array_equal(batch.s, s)
    for i in range(7):
        single = solve_rod(tube, fx[i], fy[i], 1e-4, s)
        assert np.allclose(single.x, batch.x[i], atol=1e-13)
        assert np.allclose(single.tip, batch.tip[i], atol=1e-13)


def test_compliance_matches_finite_differences_and_is_symmetric():
    tube = inner_tube()
    load = np.array([0.004, -0.003, 5e-5])
    sol = solve_rod(tube, *load, compliance=True)
    steps = np.array([1e-7, 1e-7, 1e-9])
    numeric = np.empty((3, 3))
    for j in range(3):
        delta = np.zeros(3)
        delta[j] = steps[j]
        plus = solve_rod(tube, *(load + delta), steps=64).tip
        minus = solve_rod(tube, *(load - delta), steps=64).tip
        numeric[:, j] = (plus - minus) / (2 * steps[j])
    assert np.allclose(sol.compliance, numeric, rtol=1e-5, atol=1e-9)
    assert np.allclose(sol.compliance, sol.compliance.T, rtol=1e-8)


def test_large_load_converges_and_is_resolved():
    # 1 N on a 27 mm nitinol tube: far beyond surgery, needs continuation and more steps
    tube = inner_tube()
    sol = solve_rod(tube, -0.6, 0.8, 0.0)
    assert sol.success
    reference_tip, _, _ = rod_bvp(tube, -0.6, 0.8, 0.0, tol=1e-8, max_nodes=400000)
    assert np.max(np.abs(sol.tip[:2] - reference_tip[:2])) < 1e-7


def test_non_convergence_is_reported_not_returned():
    # the branch of the unloaded shape folds (snap-through) before this load: no solution on it
    tube = inner_tube()
    scale = tube.flexural_rigidity_base / tube.length
    sol = solve_rod(tube, [0.001, 0.0], [0.0, -4 * scale / tube.length], [0.0, 2 * scale])
    assert not sol.success and list(sol.converged) == [True, False]
    assert np.isnan(sol.tip[1]).all() and np.isfinite(sol.tip[0]).all()
    assert "did not converge" in sol.message and "fold" in sol.message


@pytest.mark.parametrize("kwargs, field", [
    ({"fx": np.nan}, "fx"), ({"mt": [1.0, np.inf]}, "mt"), ({"s_eval": [0.03]}, "s_eval"),
    ({"steps": 2}, "steps"), ({"steps": 2**20}, "steps"), ({"xtol": -1.0}, "xtol"),
    ({"fx": 1e6}, "fx, fy"), ({"mt": [0.0, 1.0]}, "mt"),
    ({"fx": [1, 2], "fy": [1, 2, 3]}, "broadcast"),
])
def test_bad_input_names_the_argument(kwargs, field):
    with pytest.raises(InputError, match=field):
        solve_rod(inner_tube(), **kwargs)
