"""PRB model and Algorithm 2 fit (Ch. 2.2-2.4) against hand-derivable cases and finite
differences."""
import math

import numpy as np
import pytest

from ctr_estimator.loads import LoadGrid, parse_range
from ctr_estimator.prb import (
    PowerLaw,
    PRBModel,
    fit_prb,
    fit_variable_length,
    rest_configuration,
    unloaded_points,
)
from ctr_estimator.prb_io import load_prb, save_prb
from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube, inner_tube
from ctr_sim.validate import InputError

SMALL_GRID = LoadGrid.from_spec((0.0, 5e-3, 4), 8, (0.0, 1e-4, 3))


def _random_model(n, seed=0):
    rng = np.random.default_rng(seed)
    tube = inner_tube()
    lengths = rng.uniform(0.5, 1.5, n)
    lengths *= tube.length / lengths.sum()
    return PRBModel(tube, lengths, rng.uniform(0.01, 0.1, n), rng.normal(0, 0.3, n), 0.1)


@pytest.mark.parametrize("n", [1, 3, 7])
def test_jacobian_matches_finite_differences(n):
    model = _random_model(n)
    phi = model.rest_angles + np.random.default_rng(1).normal(0, 0.2, n)
    jac = model.jacobian(phi)
    step = 1e-7
    numeric = np.empty((3, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = step
        numeric[:, i] = (model.tip_pose(phi + e) - model.tip_pose(phi - e)) / (2 * step)
    np.testing.assert_allclose(jac, numeric, atol=1e-9)


def test_jacobian_derivative_and_geometric_stiffness_match_finite_differences():
    n = 5
    model = _random_model(n, seed=3)
    phi = model.rest_angles + 0.1
    wrench = np.array([3e-3, -2e-3, 5e-5])
    step = 1e-7
    derivative = model.jacobian_derivative(phi)
    geometric = model.geometric_stiffness(phi, wrench)
    for k in range(n):
        e = np.zeros(n)
        e[k] = step
        numeric = (model.jacobian(phi + e) - model.jacobian(phi - e)) / (2 * step)
        np.testing.assert_allclose(derivative[k], numeric, atol=1e-8)
        torque = (model.joint_torques(phi + e, wrench) - model.joint_torques(phi - e, wrench))
        np.testing.assert_allclose(geometric[:, k], torque / (2 * step), atol=1e-10)
    np.testing.assert_allclose(geometric, geometric.T)


def test_batched_kinematics_equal_single():
    model = _random_model(4)
    phi = model.rest_angles + np.random.default_rng(2).normal(0, 0.1, (6, 4))
    batch = model.jacobian(phi)
    for q in range(6):
        np.testing.assert_allclose(batch[q], model.jacobian(phi[q]))
        np.testing.assert_allclose(model.tip_pose(phi)[q], model.tip_pose(phi[q]))


def test_uniform_straight_tube_gives_ei_over_l():
    """Hencky's bar chain: k_1 ~ 2 EI / l at the clamp, k_2..k_n ~ EI / l."""
    ei, length, n = 2.0e-5, 0.05, 10
    tube = Tube(length, ei, ei)
    fit = fit_prb(tube, n, LoadGrid.from_spec((0.0, 2e-3, 5), 8, (-1e-4, 1e-4, 5)))
    segment = length / n
    np.testing.assert_allclose(fit.model.stiffness[1:], ei / segment, rtol=0.01)
    np.testing.assert_allclose(fit.model.stiffness[0], 2 * ei / segment, rtol=0.03)
    np.testing.assert_allclose(fit.model.rest_angles, 0.0, atol=1e-15)


def test_pure_moment_on_straight_tube_is_exact():
    """A tip moment bends a uniform rod into an arc: every chord turns by M l / EI exactly."""
    ei, length, n = 1.5e-5, 0.04, 6
    tube = Tube(length, ei, ei)
    moments = np.array([[0.0, 0.0, 1e-4], [0.0, 0.0, -2e-4], [0.0, 0.0, 3e-5]])
    fit = fit_prb(tube, n, moments)
    segment = length / n
    np.testing.assert_allclose(fit.model.stiffness[1:], ei / segment, rtol=1e-8)
    np.testing.assert_allclose(fit.model.stiffness[0], 2 * ei / segment, rtol=1e-8)


def test_table_2_5_two_valued_stiffness_of_the_ctr_inner_tube():
    """Table 2.5 (n = 3: k1 = 0.0205, k2 = k3 = 0.0099 N m/rad) on a coarse copy of its grid."""
    fit = fit_prb(inner_tube(), 3, LoadGrid.from_spec((0.0, 7.5e-3, 6), 10, (0.0, 2e-4, 6)))
    k = fit.model.stiffness
    assert k[0] == pytest.approx(0.0205, abs=6e-4)
    np.testing.assert_allclose(k[1:], 0.0099, atol=2e-4)
    assert fit.errors["e_px"] < 1.0 and fit.errors["e_ptheta"] < 1.0


def test_rest_configuration_reproduces_the_unloaded_shape():
    tube = Tube(0.027, 8.9e-5, 8.9e-5, 0.027, 0.009)
    lengths = np.array([0.005, 0.01, 0.012])
    rest, offset = rest_configuration(tube, lengths)
    solution = solve_rod(tube, 0.0, 0.0, 0.0, s_eval=np.concatenate([[0], np.cumsum(lengths)]),
                         steps=2000)
    absolute = np.arctan2(np.diff(solution.y), np.diff(solution.x))
    np.testing.assert_allclose(np.cumsum(rest), absolute, atol=1e-9)
    assert np.cumsum(rest)[-1] + offset == pytest.approx(solution.tip[2], abs=1e-9)
    x, y, theta = unloaded_points(tube, [0.0, tube.length])
    np.testing.assert_allclose([x[-1], y[-1], theta], solution.tip, atol=1e-9)


def test_prb_fit_uses_loaded_relative_angles_and_eq_2_15():
    """Eq. 2.15 by hand on the fitted deflections and torques."""
    tube = inner_tube()
    fit = fit_prb(tube, 4, SMALL_GRID)
    model = fit.model
    phi = model.rest_angles + fit.joint_deflections
    torques = model.joint_torques(phi, fit.wrenches)
    by_hand = (torques * fit.joint_deflections).sum(0) / (fit.joint_deflections ** 2).sum(0)
    np.testing.assert_allclose(model.stiffness, by_hand)
    # the first link angle is the chord angle of the loaded continuum's first segment
    w = fit.wrenches[-1]
    solution = solve_rod(tube, *w, s_eval=[0.0, tube.length / 4])
    assert phi[-1, 0] == pytest.approx(math.atan2(solution.y[1], solution.x[1]), abs=1e-8)


def test_arbitrary_segment_lengths_and_errors_shrink_with_dof():
    tube = inner_tube()
    fit = fit_prb(tube, 3, SMALL_GRID, segment_lengths=[0.012, 0.009, 0.006])
    np.testing.assert_allclose(fit.model.segment_lengths, [0.012, 0.009, 0.006])
    coarse, fine = fit_prb(tube, 4, SMALL_GRID), fit_prb(tube, 12, SMALL_GRID)
    for key in ("e_px", "e_py", "e_ptheta", "e_fx", "e_fy", "e_m"):
        assert fine.errors[key] < coarse.errors[key]


def test_forward_statics_of_the_fitted_model_follow_the_continuum():
    tube = inner_tube()
    model = fit_prb(tube, 20, SMALL_GRID).model
    wrench = np.array([2e-3, -3e-3, 5e-5])
    phi, converged = model.solve_statics(wrench)
    assert converged
    np.testing.assert_allclose(model.stiffness * (phi - model.rest_angles),
                               model.joint_torques(phi, wrench), atol=1e-14)
    prb_deflection = model.tip_pose(phi) - model.rest_tip()
    continuum_deflection = solve_rod(tube, *wrench).tip - solve_rod(tube).tip
    np.testing.assert_allclose(prb_deflection[:2], continuum_deflection[:2],
                               atol=0.01 * np.abs(continuum_deflection[:2]).max())


def test_variable_length_power_law():
    tube = inner_tube()
    lengths = np.linspace(0.012, 0.027, 4)
    variable = fit_variable_length(tube, 6, lengths, SMALL_GRID)
    # a uniform tube: k2 = EI n / q3 exactly in the limit, so sigma ~ 1
    assert variable.k2_law.sigma == pytest.approx(1.0, abs=0.01)
    assert variable.k2_law.kappa == pytest.approx(tube.flexural_rigidity_base * 6, rel=0.02)
    model = variable.at_length(0.02)
    assert model.dof == 6 and model.length == pytest.approx(0.02)
    np.testing.assert_allclose(model.segment_lengths, 0.02 / 6)
    assert model.stiffness[1] == pytest.approx(variable.k2_law(0.02))
    direct = fit_prb(tube.exposed(0.02), 6, SMALL_GRID).model
    np.testing.assert_allclose(model.stiffness[1:], direct.stiffness[1:].mean(), rtol=0.01)
    np.testing.assert_allclose(model.rest_angles, direct.rest_angles, atol=1e-12)
    assert variable.at_length(0.02) is model        # cached per q3
    with pytest.raises(InputError, match="q3"):
        variable.at_length(0.005)


def test_power_law_fit_recovers_parameters():
    s = np.linspace(0.01, 0.03, 7)
    law = PowerLaw.fit(s, 0.002 * s ** -1.3)
    assert law.kappa == pytest.approx(0.002) and law.sigma == pytest.approx(1.3)


def test_yaml_round_trip(tmp_path):
    tube = inner_tube()
    fixed = fit_prb(tube, 5, SMALL_GRID).model
    save_prb(tmp_path / "fixed.yaml", fixed)
    loaded = load_prb(tmp_path / "fixed.yaml")
    assert loaded.tube == tube
    for name in ("segment_lengths", "stiffness", "rest_angles"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(fixed, name))
    assert loaded.tip_offset == fixed.tip_offset
    variable = fit_variable_length(tube, 4, [0.015, 0.027], SMALL_GRID)
    save_prb(tmp_path / "variable.yaml", variable)
    again = load_prb(tmp_path / "variable.yaml")
    assert again.k1_law == variable.k1_law and again.k2_law == variable.k2_law
    assert again.length_range == variable.length_range and again.tube == tube


@pytest.mark.parametrize("edit, field", [
    (lambda d: d.update(stiffness=[1.0, -2.0]), "stiffness"),
    (lambda d: d.pop("rest_angles"), "rest_angles"),
    (lambda d: d.update(dof=0), "dof"),
    (lambda d: d.update(kind="bendy"), "kind"),
    (lambda d: d["tube"].update(length=-1), "tube.length"),
    (lambda d: d.update(format="other"), "format"),
])
def test_bad_model_files_name_the_field(tmp_path, edit, field):
    import yaml

    from ctr_estimator.prb_io import to_dict

    data = to_dict(PRBModel(inner_tube(), [0.0135, 0.0135], [0.02, 0.01], [0.2, 0.5], 0.1))
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        load_prb(path)


def test_bad_fit_inputs_name_the_field():
    tube = inner_tube()
    with pytest.raises(InputError, match="dof"):
        fit_prb(tube, 0)
    with pytest.raises(InputError, match="segment_lengths"):
        fit_prb(tube, 2, SMALL_GRID, segment_lengths=[0.01, 0.01])
    with pytest.raises(InputError, match="loads"):
        fit_prb(tube, 2, np.zeros((4, 2)))
    with pytest.raises(InputError, match="loads"):
        fit_prb(tube, 2, np.zeros((4, 3)))          # no load deflects anything
    with pytest.raises(InputError, match="lengths"):
        fit_variable_length(tube, 3, [0.02], SMALL_GRID)
    with pytest.raises(InputError, match="forces"):
        parse_range("1:2", "forces")
    with pytest.raises(InputError, match="angles"):
        LoadGrid.from_spec(angles=0)


def test_default_grid_is_the_thesis_grid():
    grid = LoadGrid.default()
    assert grid.size == 6820
    w = grid.wrenches
    assert np.hypot(w[:, 0], w[:, 1]).max() == pytest.approx(7.5e-3)
    assert w[:, 2].max() == pytest.approx(2e-4) and w[:, 2].min() == 0.0
