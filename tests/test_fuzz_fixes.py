"""Regression tests of the fuzz findings F1-F9 and F12 (/work/notes/fuzz-findings.md)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from ctr_sim import wall as wall_module
from ctr_sim.robot import Robot
from ctr_sim.tube import inner_tube
from ctr_sim.wall import Wall

JOINTS = [0.010, 0.0, 0.027]


def test_f6_a_singular_friction_contact_is_not_converged(monkeypatch):
    robot = Robot(inner_tube(), steps=64)
    free = robot.free_tip(*JOINTS)
    wall = Wall(free[0] - 2e-4, 5.0, reference_y=free[1], friction=0.1)
    # a shot with zero tangents makes the 2 x 2 Newton system singular
    flat = SimpleNamespace(STATE=wall_module._kernels.STATE,
                           shoot=lambda *args: np.zeros(4 * wall_module._kernels.STATE))
    monkeypatch.setattr(wall_module, "_kernels", flat)
    contact = wall.solve(robot, JOINTS, 0.0, slip_velocity=1e-3)
    assert not contact.converged and "singular" in contact.message
    assert math.isnan(contact.force)


def _variable_prb(dof=4, lengths=(0.0256519, 0.0269836), tube=None):
    """A variable-length PRB model with made-up stiffness laws (no fit needed)."""
    from ctr_estimator.prb_variable import PowerLaw, VariableLengthPRB

    return VariableLengthPRB(tube or inner_tube(), dof, PowerLaw(1e-4, 1.0),
                             PowerLaw(1e-4, 1.0), lengths)


def test_f4_q3_at_the_top_of_the_model_range_is_estimated():
    from ctr_estimator.estimator import ForceEstimator

    model = _variable_prb()
    estimator = ForceEstimator(model, method="proposed")
    high = model.length_range[1]      # rounds up to 0.026984, 0.4 um past the range
    assert estimator.cells.cell(high) <= high
    assert estimator.cells.cell(model.length_range[0]) >= model.length_range[0]
    estimate = estimator.estimate(estimator.unloaded_tip(high), high)
    assert estimate.valid


@pytest.mark.parametrize("method", ["proposed", "prb_statics", "known_normal"])
def test_f1_a_straight_low_dof_model_at_rest_estimates_no_force(method):
    from ctr_estimator.estimator import ForceEstimator
    from ctr_sim.tube import load_tube

    # a straight tube at rest: J_0 has no axial row, J_0 K^-1 J_0^T is singular
    model = _variable_prb(tube=load_tube("catheter_variable_stiffness"), lengths=(0.02, 0.03))
    estimator = ForceEstimator(model, method=method)
    q3 = 0.025
    for q2 in (0.0, 0.3):     # at q2 = 0 the wall normal is the tube's axis
        estimate = estimator.estimate(estimator.unloaded_tip(q3), q3, q2=q2)
        # no LinAlgError; an estimate is zero force or invalid (the controller then holds)
        if method == "proposed":
            assert estimate.valid, estimate.message
        if estimate.valid:
            np.testing.assert_allclose(estimate.wrench, 0.0, atol=1e-12)


def test_f3_known_normal_with_a_nan_start_is_invalid_not_a_crash():
    from ctr_estimator.estimator import ForceEstimator

    estimator = ForceEstimator(_variable_prb(), method="known_normal")
    q3 = 0.026
    estimator.cells.at(q3)["proposed"].solve = lambda dp: (np.full((3, 3), np.nan), np.zeros(4))
    pose = estimator.unloaded_tip(q3) + np.array([0.0, 1e-4, 0.0])
    estimate = estimator.estimate(pose, q3, q2=0.1)
    assert not estimate.valid and "known_normal" in estimate.message


@pytest.mark.parametrize("field", ["force", "moment"])
def test_f3_rod_refuses_a_non_finite_load_by_name(field):
    from ctr_sim.rod import required_steps
    from ctr_sim.validate import InputError

    with pytest.raises(InputError, match=f"^{field}: expected a finite"):
        required_steps(inner_tube(), **{field: math.nan})


# an ill-conditioned compliance whose inverted Fisher matrix is not positive definite in floats
ILL_CONDITIONED = [[0.0001257302210933933, 0.00010490011715303971, 0.00012573022239739334],
                   [-0.00013210486329130188, -0.000535669373161111, -0.00013210486234422093],
                   [0.0006404226504432821, 0.00036159505490948477, 0.0006404226497395469]]


@pytest.mark.parametrize("compliance", [ILL_CONDITIONED, np.zeros((3, 3))])
@pytest.mark.parametrize("model", ["full", "point", "normal"])
def test_f2_an_ill_conditioned_information_gives_no_bound(compliance, model):
    from ctr_estimator.bounds import noise_information, single_sample_bound

    bound = single_sample_bound(compliance, noise_information(5e-6, 5e-4), 0.1, model)
    assert bound > 0.0 and not math.isnan(bound)
    if model == "full" or np.all(np.asarray(compliance) == 0.0):
        assert bound == math.inf


def test_f5_a_continuum_force_past_the_load_limit_is_invalid_not_raised():
    from ctr_estimator.estimator import ForceEstimator
    from ctr_sim.rod import load_limits

    estimator = ForceEstimator(_variable_prb(), method="continuum", point_contact=True)
    q3 = 0.026
    limit = load_limits(inner_tube().exposed(q3))[0]
    pose = estimator.unloaded_tip(q3) + np.array([0.0, 1e-4, 0.0])
    # the Newton start (the last estimate on a hard wall) is past the rod's load range
    estimate = estimator.estimate(pose, q3, warm_start=(-1.5 * limit, 0.0, 0.0))
    assert not estimate.valid and "load limit" in estimate.message
    assert estimator.estimate(pose, q3).valid


@pytest.mark.parametrize("assignment, field", [
    ("reference.position.start=-1.0", "reference.position.start"),
    ("reference.position.start=0.1", "reference.position.start"),
    ("reference.position.amplitude=0.5", "reference.position.amplitude")])
def test_f9_a_reference_outside_the_workspace_is_refused_with_the_range(assignment, field):
    from ctr_controller.scenario import load_scenario
    from ctr_sim.validate import InputError

    with pytest.raises(InputError, match=rf"{field}: .*\[-0\.0\d+, 0\.0\d+\] m"):
        load_scenario("case1-soft-a", [assignment])
    assert load_scenario("case1-soft-a", ["reference.position.start=1e-3"])


# F8: a straight catheter at rest and near rest, with the starts the closed loop gave them
# (fuzz seeds 1000039 and 1000069 of the run with --seed 1): 52 000 and 376 000 RK4 steps
# (13 and 90 ms of CPU) before the solve had a work budget
HOPELESS_CONTINUUM = [
    (0.0383905786727711, [0.0383905786727711, -3.469446951953614e-18, 0.0],
     [0.0, 0.4640075638053322, -0.007422299534595851]),
    (0.03483902185022621,
     [0.034839019206898594, -1.3379988664550396e-05, -0.0005835759587147216],
     [8.838573563036953e-19, -0.00010972261593722225, 1.4999277450899026e-06])]


def _counted_rk4_steps(monkeypatch):
    """A list whose one entry counts the RK4 steps the continuum inverse's shots take."""
    from ctr_estimator import continuum

    steps = [0]
    kernels = continuum._kernels

    def shoot(grid, *args):
        steps[0] += grid.size - 1
        return kernels.shoot(grid, *args)

    monkeypatch.setattr(continuum, "_kernels", SimpleNamespace(STATE=kernels.STATE, shoot=shoot))
    return steps


@pytest.mark.parametrize("q3, pose, guess", HOPELESS_CONTINUUM)
def test_f8_a_hopeless_continuum_solve_stops_at_its_work_budget(monkeypatch, q3, pose, guess):
    from ctr_estimator import continuum
    from ctr_sim.tube import load_tube

    inverse = continuum.ContinuumInverse(load_tube("catheter_variable_stiffness"))
    inverse.unloaded_tip(q3)          # the per-q3 unloaded shot, done once, is not the solve's
    steps = _counted_rk4_steps(monkeypatch)
    solution = inverse.solve(pose, q3, guess)
    assert steps[0] <= continuum.MAX_WORK
    assert not solution.converged and solution.exhausted
    assert "work budget of 8192 RK4 steps" in solution.message
    assert solution.work == steps[0] and np.all(np.isfinite(solution.wrench))


@pytest.mark.parametrize("q3, pose, guess", HOPELESS_CONTINUUM)
def test_f8_a_continuum_estimate_over_budget_is_invalid_and_bounded(monkeypatch, q3, pose,
                                                                       guess):
    from ctr_estimator import continuum
    from ctr_estimator.estimator import ForceEstimator
    from ctr_sim.tube import load_tube

    tube = load_tube("catheter_variable_stiffness")
    estimator = ForceEstimator(_variable_prb(tube=tube, lengths=(0.02, 0.05)),
                               method="continuum")
    steps = _counted_rk4_steps(monkeypatch)
    estimate = estimator.estimate(pose, q3, warm_start=guess)
    # the estimator's retry from no load is a second solve: two budgets per tick at most
    assert steps[0] <= 2 * continuum.MAX_WORK
    assert not estimate.valid and "continuum" in estimate.message


def test_f8_the_budget_does_not_touch_a_warm_started_surgical_solve(monkeypatch):
    from ctr_estimator import continuum
    from ctr_sim.rod import solve_rod

    q3 = JOINTS[2]
    inverse = continuum.ContinuumInverse(inner_tube())
    load = np.array([-7.5e-3, 2e-3, 0.0])      # the retinal limit, and a tangential part
    pose = solve_rod(inner_tube().exposed(q3), *load).tip
    steps = _counted_rk4_steps(monkeypatch)
    solution = inverse.solve(pose, q3, 0.9 * load)
    assert solution.converged and not solution.exhausted, solution.message
    np.testing.assert_allclose(solution.wrench[:2], load[:2], rtol=1e-3)
    assert steps[0] <= continuum.MAX_WORK / 50


# F7: the ceiling acts on the estimate; a run sees the true force. The 2 mN ceiling binds on a
# ramp to 3 mN in 0.5 s; before the fix a plant 10 % stiffer than the model (the estimate reads
# ~10 % low) reached 2.14 mN against a bound of 2.0025 mN, and a 5-DoF PRB model 2.17 mN.
CEILING_RUN = ["safety.force_ceiling=2e-3",
               'reference.force={"type": "ramp", "start": 2e-5, "final": 3e-3, "duration": 0.5}']


def test_f7_the_ceiling_holds_when_the_estimate_reads_low():
    from ctr_controller.closed_loop import run_scenario
    from ctr_controller.scenario import load_scenario

    scenario = load_scenario("case1-soft-a", CEILING_RUN + ["plant.ei_scale=1.1"])
    summary = run_scenario(scenario, duration=1.0).summary
    assert summary["saturation_ticks"].get("force_ceiling", 0) > 100    # the ceiling bound
    assert summary["force_ceiling_held"] is True
    assert 0.9 * 2e-3 < summary["max_true_force"] <= summary["max_true_force_bound"]


def test_f7_an_estimator_that_misreads_the_tube_is_refused_in_one_line(tmp_path, capsys):
    from ctr_controller.scenario import load_scenario
    from ctr_sim.validate import InputError
    from ctr_tools.cli import main as ctr_main

    low_dof = CEILING_RUN + ["prb.file=null", "prb.dof=5"]
    scenario = load_scenario("case1-soft-a", low_dof)
    with pytest.raises(InputError, match=r"^estimator.method: proposed \(5-DoF PRB\): reads a "
                                         r"true normal force of .* expected at least 0.5 x "):
        scenario.make_controller(scenario.make_estimator())
    args = ["sim", "run", "case1-soft-a", "--out", str(tmp_path), "--no-progress"]
    assert ctr_main(args + [a for s in low_dof for a in ("--set", s)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "estimator.method: proposed (5-DoF PRB)" in err[0]


def test_f7_the_check_finds_no_error_in_the_exact_inverse_and_the_prb_models_own():
    from ctr_controller.safety import CHECK_FORCES, check_angles, check_estimator
    from ctr_controller.scenario import load_scenario

    scenario = load_scenario("case2-soft")
    q2_values = check_angles(scenario.joint_limits[1], scenario.initial_joints[1])
    q3_values = scenario.joint_limits[2]
    ceiling = scenario.safety.force_ceiling
    exact = check_estimator(scenario.make_estimator("continuum"), scenario.tube, q2_values,
                            q3_values, ceiling)
    assert exact.samples == len(q2_values) * len(q3_values) * len(CHECK_FORCES)
    assert exact.under_read == pytest.approx(0.0, abs=1e-6)
    prb = check_estimator(scenario.make_estimator(), scenario.tube, q2_values, q3_values,
                          ceiling)
    assert 0.0 < prb.under_read < 0.1          # the 30-DoF model's own error, a few percent
    controller = scenario.make_controller(scenario.make_estimator())
    assert controller.limits.estimate_limit < ceiling
    assert controller.limits.force_ceiling == ceiling


@pytest.mark.parametrize("assignments, field", [
    (["environment.motion.amplitude=3e-5", "environment.motion.frequency=1.0"],
     r"environment.motion.amplitude: expected < 2e-05 m"),
    (["environment.motion.amplitude=1e-5", "environment.motion.frequency=10.0"],
     r"environment.motion: expected a peak wall speed .* got 0.000628319 m/s")])
def test_f7_a_wall_that_reaches_the_start_or_outruns_the_tip_is_refused(assignments, field):
    from ctr_controller.scenario import load_scenario
    from ctr_sim.validate import InputError

    with pytest.raises(InputError, match=field):
        load_scenario("case1-soft-a", assignments)
    assert load_scenario("case1-soft-a", ["environment.motion.amplitude=1e-5",
                                          "environment.motion.frequency=1.0"])


@pytest.mark.parametrize("pull, holds", [(1.0, True), (0.25, False)])
def test_f7_an_estimate_of_the_wall_pulling_the_tip_holds_the_robot(pull, holds):
    from ctr_controller.kinematics import world_force
    from ctr_controller.scenario import load_scenario
    from ctr_sim.robot import base_to_world
    from ctr_sim.rod import solve_rod

    # fuzz seed 2000083 (the model estimator on a tilted wall) read -45 mN against a true
    # +77 mN and pushed on; a wall cannot pull, so such an estimate is the estimator's error
    scenario = load_scenario("case1-soft-a")
    controller = scenario.make_controller(scenario.make_estimator())
    q1, q2, q3 = scenario.initial_joints
    ceiling = scenario.safety.force_ceiling
    c, s = math.cos(q2), math.sin(q2)
    world = np.array([pull * ceiling, 0.0])            # on the tube, toward the wall
    tip = solve_rod(scenario.tube.exposed(q3), c * world[0] + s * world[1],
                    -s * world[0] + c * world[1], 0.0).tip
    estimate = controller.estimator.estimate(tip, q3, q2=q2)
    assert -world_force(q2, estimate.wrench)[0] == pytest.approx(-pull * ceiling, rel=0.05)
    step = controller.step(0.0, scenario.initial_joints, base_to_world(q1, q2, *tip),
                           estimate=estimate)
    assert (step.phase == "hold" and step.active_limits == ["implausible"]) is holds
    assert np.all(step.setpoint == scenario.initial_joints) or not holds


def _pushed_tip(scenario, force):
    """Base-frame tip pose of the scenario's tube at its initial joints under a wall force
    (world X, N) on the tube."""
    from ctr_sim.rod import solve_rod

    _, q2, q3 = scenario.initial_joints
    c, s = math.cos(q2), math.sin(q2)
    return solve_rod(scenario.tube.exposed(q3), c * force, -s * force, 0.0).tip


def test_f7_a_deflection_channel_bounds_the_model_estimator_that_reads_low():
    from ctr_controller.safety import GuardChannel
    from ctr_controller.scenario import load_scenario
    from ctr_sim.robot import base_to_world

    # fuzz seed 2000044: the model estimator on a wall tilted by 0.28 rad read 2.7 mN of a
    # true 4.8 mN (ceiling 3.0 mN); the tip's deflection showed the force all along
    scenario = load_scenario("case1-soft-a", ["estimator.method=model"])
    controller = scenario.make_controller(scenario.make_estimator())
    assert isinstance(controller.guard, GuardChannel)
    assert controller.guard.limit <= scenario.safety.force_ceiling
    q1, q2, q3 = scenario.initial_joints
    tip = _pushed_tip(scenario, -scenario.safety.force_ceiling)       # at the ceiling
    low = controller.guard.estimator.estimate(tip, q3, q2=q2)
    low.wrench = 0.5 * low.wrench                  # a primary estimate reading half of it
    world = base_to_world(q1, q2, *tip)
    # a force reference at the ceiling: the law pushes on while the estimate reads half of it
    reference = {"desired_force": scenario.safety.force_ceiling, "desired_force_rate": 0.0,
                 "desired_position": world[1], "desired_velocity": 0.0}
    for guard, binds in ((controller.guard, True), (None, False)):
        controller.guard = guard
        controller.reset(scenario.initial_joints)
        step = controller.step(0.0, scenario.initial_joints, world, estimate=low,
                               reference=reference)
        assert ("force_ceiling" in step.active_limits) is binds
        assert bool(step.task_velocity[0] <= 0.0) is binds    # no push into the wall


def test_f12_a_noisy_deflection_channel_binds_on_its_lower_bound():
    from ctr_controller.kinematics import world_force
    from ctr_controller.scenario import load_scenario

    scenario = load_scenario("case1-soft-a", ["estimator.method=model", "tracker.noise=1e-6",
                                              "tracker.angle_noise=5e-5"])
    guard = scenario.make_controller(scenario.make_estimator()).guard
    _, q2, q3 = scenario.initial_joints
    # 1 um of tracker noise is ~16 mN of sigma in the deflection reading, over the controller's
    # force_sigma_limit; a true 100 mN (fuzz seed 365: 152 mN, read as 139) still shows
    pushed = _pushed_tip(scenario, -0.1)
    reading = guard.estimator.estimate(pushed, q3, q2=q2)
    sigma = reading.normal_force_sigma(q2)
    assert sigma > scenario.force_sigma_limit
    lower = -world_force(q2, reading.wrench)[0] - guard.confidence * sigma
    assert guard.margin(pushed, q3, q2) == pytest.approx(guard.limit - lower, rel=1e-12)
    assert guard.margin(pushed, q3, q2) < 0.0                      # the ceiling binds
    # at the ceiling the noise band hides the force: no binding (and no false alarm)
    assert guard.margin(_pushed_tip(scenario, -scenario.safety.force_ceiling), q3, q2) > 0.0
    assert load_scenario("case1-soft-a").make_controller(
        load_scenario("case1-soft-a").make_estimator()).guard is None


def test_f12_a_hold_stops_the_servos_where_they_are():
    from ctr_controller.scenario import load_scenario
    from ctr_sim.robot import base_to_world

    # fuzz seed 2000083: the hold came with the joints 0.07 um (q1) and 2.6 urad (q2) short of
    # the last setpoint; the servo lag carried them on into the stuck contact, 26.9 -> 34.0 mN
    scenario = load_scenario("case1-soft-a")
    controller = scenario.make_controller(scenario.make_estimator())
    joints = np.asarray(scenario.initial_joints, dtype=float)
    pending = joints + np.array([0.1e-6, -3e-6, 0.0])      # the setpoint the servos lag behind
    controller.setpoint = pending.copy()
    ceiling = scenario.safety.force_ceiling
    tip = _pushed_tip(scenario, ceiling)                  # the wall pulling the tip: implausible
    estimate = controller.estimator.estimate(tip, joints[2], q2=joints[1])
    step = controller.step(0.0, joints, base_to_world(*joints[:2], *tip), estimate=estimate)
    assert step.phase == "hold" and step.active_limits == ["implausible"]
    np.testing.assert_array_equal(step.setpoint, joints)
    np.testing.assert_array_equal(controller.setpoint, joints)      # resumes from there
    # no readings to trust: the last setpoint again
    held = controller.hold("stale_input", time=0.01)
    np.testing.assert_array_equal(held.setpoint, joints)


#: Fuzz cases of F12 (/work/notes/fuzz-findings.md), saved by `scripts/fuzz --replay SEED
#: --save`: a tip stuck by friction that the model estimator does not see (365: reads 0.2 of
#: 152 mN; 2000083: reads the wall pulling). Before the fix 152 and 34.0 mN against bounds of
#: 45.4 and 29.4 mN.
F12_CASES = ["fuzz-365.yaml", "fuzz-2000083.yaml"]
#: A tip stuck by friction that gains force faster than on the frictionless wall the ceiling's
#: prediction assumed (`scripts/fuzz --seed 21`, run 726): a prb_statics estimate two ticks
#: late, exact otherwise; the prediction read 4.17 mN where the setpoint gave 7.05 mN. Before
#: the fix 6.88 mN against a bound of 5.98 mN.
STUCK_PREDICTION_CASES = ["fuzz-21000726.yaml"]


@pytest.mark.parametrize("name", F12_CASES + STUCK_PREDICTION_CASES)
def test_f12_a_stuck_tip_stays_under_the_force_bound(name, tmp_path, capsys):
    import json
    from pathlib import Path

    from ctr_tools.cli import main as ctr_main

    path = Path(__file__).parent / "data" / name
    assert ctr_main(["sim", "run", str(path), "--out", str(tmp_path), "--json",
                     "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["max_true_force"] > summary["max_true_force_bound"] / 2    # it did press
    assert summary["max_true_force"] <= summary["max_true_force_bound"]
    assert summary["force_ceiling_held"] is True


def test_f7_a_low_pass_on_the_estimate_costs_the_ceiling_its_lag_or_is_refused():
    import ctr_controller.scenario as scenario_module
    from ctr_controller.closed_loop import run_scenario
    from ctr_sim.validate import InputError

    # fuzz seeds 320 and 857 (--seed 0): a 17.6 Hz and a 2.3 Hz low-pass on the estimate let
    # the true force reach 2.2 and 5.2 x the ceiling on walls of 2.6e4 and 4.7e3 N/m
    lagging = CEILING_RUN + ["environment.ke=100", "estimator.bandwidth=5"]   # 1.6 mN of lag
    with pytest.raises(InputError, match=r"^estimator.bandwidth: a 5 Hz low-pass lags a force "
                                         r"rising at k_e x safety.tip_speed by 0.00159\d* N"):
        scenario = scenario_module.load_scenario("case1-soft-a", lagging)
        scenario.make_controller(scenario.make_estimator())
    scenario = scenario_module.load_scenario(
        "case1-soft-a", CEILING_RUN + ["environment.ke=200", "estimator.bandwidth=20"])
    lag = 200 * scenario.safety.tip_speed / (2 * math.pi * 20)
    limits = scenario.make_controller(scenario.make_estimator()).limits
    unfiltered = scenario_module.load_scenario(
        "case1-soft-a", CEILING_RUN + ["environment.ke=200"])
    assert limits.estimate_limit == pytest.approx(unfiltered.make_controller(
        unfiltered.make_estimator()).limits.estimate_limit - lag, rel=1e-12)
    summary = run_scenario(scenario, duration=1.0).summary
    assert summary["force_ceiling_held"] is True
