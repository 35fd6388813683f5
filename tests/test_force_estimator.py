"""ForceEstimator: the interface the controller and the estimator node code against."""
import math

import numpy as np
import pytest

from ctr_estimator.estimator import ForceEstimator, WrenchEstimate
from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import fit_prb, fit_variable_length
from ctr_estimator.prb_io import save_prb
from ctr_sim.rod import DEFAULT_STEPS, solve_rod
from ctr_sim.tube import inner_tube
from ctr_sim.validate import InputError

GRID = LoadGrid.from_spec((0.0, 7.5e-3, 6), 10, (0.0, 2e-4, 6))


@pytest.fixture(scope="module")
def fixed():
    return fit_prb(inner_tube(), 20, GRID).model


@pytest.fixture(scope="module")
def variable():
    return fit_variable_length(inner_tube(), 20, np.linspace(0.01, 0.027, 5), GRID)


def _pose(q3, wrench):
    """Tip pose simulated on the grid ctr_sim's Robot uses for an exposed length q3."""
    steps = max(4, math.ceil(DEFAULT_STEPS * q3 / inner_tube().length))
    return solve_rod(inner_tube().exposed(q3), *wrench, steps=steps, xtol=1e-15).tip


@pytest.mark.parametrize("method", ["proposed", "constant", "prb_statics", "continuum"])
def test_every_method_returns_a_valid_estimate(fixed, method):
    estimator = ForceEstimator(fixed, method)
    wrench = np.array([4e-3, -2e-3, 0.0])
    result = estimator.estimate(_pose(0.027, wrench), 0.027)
    assert isinstance(result, WrenchEstimate) and result.valid
    assert result.wrench.shape == (3,) and result.stiffness.shape == (3, 3)
    assert np.all(np.isfinite(result.wrench))
    np.testing.assert_allclose(result.deflection,
                               _pose(0.027, wrench) - estimator.unloaded_tip(0.027))
    if method != "constant":   # Eq. (3.1) is the poor one (Table 3.1)
        assert np.abs(result.wrench[:2] - wrench[:2]).max() < 0.1 * np.abs(wrench).max()


def test_continuum_is_exact_and_proposed_close_on_a_variable_length_model(variable):
    # force only, as in Table 3.1: with a tip moment the thesis PRB is far off (see reproduce)
    wrench = np.array([3e-3, 5e-3, 0.0])
    for q3 in (0.012, 0.02, 0.027):
        pose = _pose(q3, wrench)
        continuum = ForceEstimator(variable, "continuum").estimate(pose, q3)
        assert continuum.valid
        np.testing.assert_allclose(continuum.wrench, wrench, atol=1e-10)
        proposed = ForceEstimator(variable, "proposed").estimate(pose, q3)
        assert proposed.valid
        assert np.abs(proposed.wrench[:2] - wrench[:2]).max() < 0.15 * np.abs(wrench).max()


def test_unloaded_tip_and_zero_deflection(variable):
    estimator = ForceEstimator(variable)
    q3 = 0.02
    np.testing.assert_allclose(estimator.unloaded_tip(q3), solve_rod(inner_tube().exposed(q3)).tip,
                               atol=1e-9)
    result = estimator.estimate(estimator.unloaded_tip(q3), q3)
    assert result.valid
    np.testing.assert_allclose(result.wrench, 0.0, atol=1e-15)
    assert estimator.tube == inner_tube()


def test_warm_start_with_previous_estimate(fixed):
    estimator = ForceEstimator(fixed, "continuum")
    pose = _pose(0.027, [2e-3, 2e-3, 0.0])
    first = estimator.estimate(pose, 0.027)
    second = estimator.estimate(pose, 0.027, warm_start=first)
    assert second.iterations <= first.iterations
    np.testing.assert_allclose(second.wrench, first.wrench, atol=1e-12)


def test_non_finite_input_is_invalid_not_nan_valid(fixed):
    for method in ("proposed", "continuum"):
        result = ForceEstimator(fixed, method).estimate([math.nan, 0.0, 0.0], 0.027)
        assert not result.valid and "finite" in result.message


def test_unreachable_pose_is_invalid(fixed):
    result = ForceEstimator(fixed, "continuum").estimate([0.2, 0.0, 0.0], 0.027)
    assert not result.valid


def test_bad_inputs_name_the_field(fixed, variable):
    with pytest.raises(InputError, match="method"):
        ForceEstimator(fixed, "magic")
    with pytest.raises(InputError, match="eta"):
        ForceEstimator(fixed, eta="x")
    with pytest.raises(InputError, match="q3"):
        ForceEstimator(fixed).estimate([0.0, 0.0, 0.0], 0.02)      # fixed-length model
    with pytest.raises(InputError, match="q3"):
        ForceEstimator(variable).estimate([0.0, 0.0, 0.0], 0.005)  # outside the fitted range
    with pytest.raises(InputError, match="tip_pose_base"):
        ForceEstimator(fixed).estimate([0.0, 0.0], 0.027)
    with pytest.raises(InputError, match="model"):
        ForceEstimator("model.yaml")


def test_from_yaml(tmp_path, variable):
    path = tmp_path / "prb.yaml"
    save_prb(path, variable)
    estimator = ForceEstimator.from_yaml(path, "proposed", 0.45)
    assert estimator.eta == 0.45
    pose = _pose(0.02, [1e-3, 1e-3, 0.0])
    np.testing.assert_allclose(estimator.estimate(pose, 0.02).wrench,
                               ForceEstimator(variable, eta=0.45).estimate(pose, 0.02).wrench,
                               rtol=1e-12)


def test_point_contact_recovers_a_contact_force(fixed):
    wrench = np.array([3e-3, -4e-3, 0.0])
    pose = _pose(0.027, wrench)
    continuum = ForceEstimator(fixed, "continuum", point_contact=True).estimate(pose, 0.027)
    assert continuum.valid and continuum.wrench[2] == 0.0
    np.testing.assert_allclose(continuum.wrench, wrench, atol=1e-9)
    proposed = ForceEstimator(fixed, "proposed", point_contact=True).estimate(pose, 0.027)
    assert proposed.valid and proposed.wrench[2] == 0.0
    assert np.abs(proposed.wrench - wrench).max() < 0.05 * np.abs(wrench).max()


def test_point_contact_damps_tracker_noise(fixed):
    """With a tracker's noise, using m = 0 beats reading all three components (measured ~7x)."""
    wrench = np.array([3e-3, 5e-3, 0.0])
    pose = _pose(0.027, wrench)
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.0, (40, 3)) * [20e-6, 20e-6, 2e-3]
    errors = {}
    for point_contact in (False, True):
        estimator = ForceEstimator(fixed, "proposed", point_contact=point_contact,
                                   tracker_noise=(20e-6, 2e-3))
        errors[point_contact] = np.mean([np.abs(estimator.estimate(pose + n, 0.027).wrench[:2]
                                                - wrench[:2]).sum() for n in noise])
    assert errors[True] < errors[False] / 3


def test_tracker_noise_is_checked(fixed):
    with pytest.raises(InputError, match="tracker_noise"):
        ForceEstimator(fixed, point_contact=True, tracker_noise=(0.0, 1e-3))


def test_prefetch_builds_the_next_length_cells_and_changes_no_estimate(variable, fixed):
    """The composed loop builds a moving q3's next PRB cell between ticks: the estimates along
    a q3 ramp are those of an estimator that builds each cell when it is first needed."""
    ahead, plain = ForceEstimator(variable), ForceEstimator(variable)
    resolution = ahead.cells.resolution
    wrench = np.array([3e-3, 1e-3, 0.0])
    built = []
    for q3 in 0.02 + resolution * np.arange(0.0, 6.0, 0.5):     # two ticks per cell
        before = len(ahead.cells.entries)
        built.append((ahead.prefetch(q3), len(ahead.cells.entries) - before))
        pose = _pose(q3, wrench)
        assert ahead.estimate(pose, q3).wrench.tolist() == plain.estimate(pose, q3).wrench.tolist()
    assert all(count == int(did) for did, count in built), built   # one cell per call at most
    # the cell ahead of each new cell was ready when the ramp reached it
    assert set(plain.cells.entries) <= set(ahead.cells.entries)
    assert len(ahead.cells.entries) > len(plain.cells.entries)
    high = variable.length_range[1]
    edge = ForceEstimator(variable)
    # the cell above is the edge's own (clipped), then the one below: then nothing to do
    assert [edge.prefetch(high) for _ in range(3)] == [True, True, False]
    assert ForceEstimator(fixed).prefetch(0.027) is False    # one length: nothing to build


def test_the_unloaded_tip_between_length_cells_is_the_exact_one(variable):
    """The unloaded tip from which the deflection is taken comes, between two 50 um cells,
    from their exact tips and slopes (cubic): it matches the RK4 shot at the exact q3 where a
    line between the cells would be off by nanometres; the slope is the shot's own
    derivative, on a tube whose precurvature varies too."""
    from ctr_estimator.continuum import ContinuumInverse
    from ctr_sim.tube import load_tube

    gridded = ForceEstimator(variable)
    shot = ContinuumInverse(inner_tube())
    low, high, _ = gridded.cells.around(0.020013)
    line_worst = cubic_worst = 0.0
    for q3 in (0.020013, 0.020024, 0.020037):
        exact = shot.unloaded_tip(q3)
        weight = (q3 - low) / (high - low)
        line = (1 - weight) * shot.unloaded_tip(low) + weight * shot.unloaded_tip(high)
        line_worst = max(line_worst, np.abs(line - exact)[:2].max())
        cubic_worst = max(cubic_worst, np.abs(gridded.unloaded_tip(q3) - exact).max())
    assert line_worst > 1e-9 and cubic_worst < 1e-12, (line_worst, cubic_worst)
    varying = ContinuumInverse(load_tube("variable_curvature"))
    q3, step = 0.02, 1e-6
    central = (varying.unloaded_tip(q3 + step) - varying.unloaded_tip(q3 - step)) / (2 * step)
    np.testing.assert_allclose(varying.unloaded_slope(q3), central, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("resolution", [3e-5, 6e-5])
def test_the_cells_next_to_an_off_grid_shortest_length_are_the_ones_weighed(variable, resolution):
    """The shortest fitted length (10 mm) off the grid of ``resolution`` (a third and two
    thirds of a cell past a multiple): between it and the next multiple the estimator weighs
    the cells built at those two lengths, so the unloaded tip is the shot's there too. Reading
    the cells rounded to the grid instead put one of them a fraction of a cell off."""
    from ctr_estimator.continuum import ContinuumInverse

    gridded = ForceEstimator(variable, length_resolution=resolution)
    shortest = variable.length_range[0]
    low, high, _ = gridded.cells.around(shortest + 1e-6)
    assert low == shortest and high == gridded.cells.cell(high) and \
        shortest < high < shortest + resolution
    shot = ContinuumInverse(inner_tube())
    for q3 in np.linspace(shortest, high, 5)[1:-1]:
        start, end, _, step = gridded.cells.pair(q3)
        assert step == pytest.approx(high - low, rel=1e-12)
        np.testing.assert_allclose(start["unloaded"], shot.unloaded_tip(low), atol=1e-15)
        np.testing.assert_allclose(end["unloaded"], shot.unloaded_tip(high), atol=1e-15)
        assert np.abs(gridded.unloaded_tip(q3) - shot.unloaded_tip(q3)).max() < 1e-11, q3


@pytest.mark.parametrize("method", ["proposed", "constant"])
def test_the_stiffness_between_length_cells_is_interpolated_to_second_order(variable, method):
    """Against the PRB built at the exact q3 (resolution 0), a q3 between two 50 um cells is
    read far closer with the stiffness interpolated between them than with the nearest cell's
    (what ``prb_statics`` keeps), and exactly on a cell."""
    exact = ForceEstimator(variable, method=method, length_resolution=0.0)
    gridded = ForceEstimator(variable, method=method)
    assert gridded.cells.resolution == 5e-5
    wrench = np.array([3e-3, 1e-3, 0.0])
    for q3, on_cell in ((0.02, True), (0.020013, False), (0.020024, False), (0.020037, False)):
        pose = _pose(q3, wrench)
        truth = exact.estimate(pose, q3).wrench
        got = gridded.estimate(pose, q3).wrench
        deflection = pose - exact.unloaded_tip(q3)
        cell = gridded.cells.cell(q3)
        entry = gridded.cells.at(cell)
        near_stiffness = entry["constant"] if method == "constant" else \
            entry["proposed"].solve(deflection)[0]
        near = near_stiffness @ deflection
        if on_cell:
            np.testing.assert_allclose(got, truth, rtol=1e-12, atol=1e-15)
        else:
            assert np.linalg.norm(got - truth) < 0.05 * np.linalg.norm(near - truth), q3
