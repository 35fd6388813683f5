"""The model-based estimator's update, residual tests and free-space tare, against independent
references: the averaged Cramer-Rao bound in closed form, white-noise statistics, a known
injected tracker bias."""
import math

import numpy as np
import pytest

from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario
from ctr_estimator.bounds import noise_information, rms_causal_bound, single_sample_bound
from ctr_estimator.continuum import ContinuumInverse
from ctr_estimator.estimator import ForceEstimator
from ctr_estimator.model_based import ModelBasedEstimator, contact_probability
from ctr_estimator.residual_test import MISMATCH_SIGMAS, ResidualTest
from ctr_estimator.tare import FreeSpaceTare
from ctr_sim.robot import Robot

SIGMA = 1e-6
ANGLE = SIGMA / 0.020


def model_sets(sigma=SIGMA, *extra):
    return ["estimator.method=model", f"tracker.noise={sigma!r}",
            f"tracker.angle_noise={sigma / 0.020!r}", *extra]


def one_sample_normal_bound(name, sigma, force=1e-3):
    """The known-normal one-sample bound at a contact of the scenario's robot (independent of
    the estimator: the exact rod compliance, 64 RK4 steps)."""
    scenario = load_scenario(name)
    joints = np.array(scenario.initial_joints)
    contact = Robot(scenario.tube, steps=64).solve_contact(
        *joints, scenario.wall_x - force / scenario.ke, scenario.ke)
    compliance = ContinuumInverse(scenario.tube, steps=64).compliance_at(
        joints[2], np.array(contact.wrench_base), contact.base_moment)
    return single_sample_bound(compliance, noise_information(sigma, sigma / 0.020), joints[1],
                               "normal")


def test_contact_probability_is_the_normal_cdf():
    assert contact_probability(0.0, 1.0) == pytest.approx(0.5)
    assert contact_probability(-1.0, 1.0) == pytest.approx(0.158655, rel=1e-5)
    assert contact_probability(2.0, 4.0) == pytest.approx(0.841345, rel=1e-5)
    assert contact_probability(1e-9, 0.0) == 1.0 and contact_probability(-1e-9, 0.0) == 0.0


@pytest.mark.parametrize("earlier", [0, 64])
def test_causal_bound_in_closed_form_against_the_sum(earlier):
    single, rate, start, end = 1e-4, 1000.0, 0.1, 2.6
    ticks = np.arange(int(start * rate), int(end * rate)) / rate
    direct = math.sqrt(np.mean(single ** 2 / (rate * ticks + earlier)))
    assert rms_causal_bound(single, rate, start, end, earlier) == \
        pytest.approx(direct, rel=1e-3)


def test_reported_bound_is_the_averaged_one_sample_bound():
    """A k_e-known run's crlb_rms_force is sigma_1 sqrt(ln(T/s) / (f T')) of the exact
    one-sample bound, with the information from touch-down on or from the touch-down window's
    64 samples before it (the filter neither invents nor loses information)."""
    summary = run_scenario(load_scenario("case1-soft-a", model_sets()), duration=1.5).summary
    single = one_sample_normal_bound("case1-soft-a", SIGMA)
    settle, end = 0.1, 1.5 - summary["contact_time"]
    assert 0.9 * rms_causal_bound(single, 1000.0, settle, end, 64) < \
        summary["crlb_rms_force"] < 1.1 * rms_causal_bound(single, 1000.0, settle, end)


def test_hard_wall_lift_off_at_10um_keeps_the_estimate_within_its_sigma():
    """At 10 um the tip lifts off a hard wall after touch-down; samples off the wall carry no
    information on X_w, and a filter that shrank its covariance on them sat 5 sigma off."""
    summary = run_scenario(load_scenario("case1-hard", model_sets(1e-5)),
                           duration=2.0).summary
    assert summary["rms_estimate_error"] < 1.5 * summary["crlb_rms_force"]
    assert summary["coverage_2sigma"] > 0.8
    assert summary["rms_force_error"] < 100e-6


@pytest.mark.parametrize("sigma, guess", [(SIGMA, 50.0), (SIGMA, 0.5), (1e-7, 50.0)])
def test_ke_identified_from_10x_off_is_near_its_bound_and_honest(sigma, guess):
    """From a guess 10x too stiff or 10x too soft (the true k_e is 5 N/m), the run is within
    1.5x of its own causal bound, its 2 sigma covers the error, nothing is flagged."""
    summary = run_scenario(load_scenario("case1-soft-a", model_sets(
        sigma, f"controller.ke_guess={guess!r}")), duration=2.0).summary
    assert summary["rms_force_error"] < 1.5 * summary["crlb_rms_force"]
    assert summary["rms_estimate_error"] < 1.5 * summary["crlb_rms_force"]
    assert summary["coverage_2sigma"] > 0.8
    assert summary["mismatch_flagged"] is False


def white_test(samples, bias=0.0, scale=0.0, seed=0):
    rng = np.random.default_rng(seed)
    test = ResidualTest(250, 3)
    flagged_at = None
    for k in range(samples):
        sensitivity = 1.0 + 0.001 * k          # a force ramp: what a scale error multiplies
        innovation = rng.normal() + bias + scale * sensitivity
        nis = innovation ** 2 + rng.chisquare(2)
        test.add(innovation, nis, sensitivity)
        if test.mismatch and flagged_at is None:
            flagged_at = k
    return test, flagged_at


def test_residual_test_is_quiet_on_white_noise_and_flags_a_bias_and_a_scale():
    test, flagged = white_test(20000)
    assert flagged is None
    _, flagged = white_test(2000, bias=0.5)           # 0.5 sigma: sqrt(250) * 0.5 = 7.9
    assert flagged is not None and flagged < 300
    _, flagged = white_test(4000, scale=0.1)
    assert flagged is not None


def test_scale_score_is_standard_normal_under_the_model():
    scores = [white_test(600, seed=seed)[0].statistics()[2] for seed in range(200)]
    assert abs(np.mean(scores)) < 4 / math.sqrt(200)
    assert np.std(scores) == pytest.approx(1.0, rel=0.15)
    assert MISMATCH_SIGMAS >= 5.0


def test_ei_two_percent_is_flagged():
    summary = run_scenario(load_scenario("case1-soft-a", model_sets(SIGMA,
                                                                    "plant.ei_scale=1.02")),
                           duration=3.0).summary
    assert summary["mismatch_flagged"] is True


def test_a_declared_force_tolerance_makes_sigma_cover_ei_two_percent():
    """A 2 % EI error scales the force by 1.02, which the tracker tells from k_e only after ~2 s
    of contact: declared (estimator.force_tolerance), sigma covers it; the bound stays the
    noise's (a tolerance is no information)."""
    summaries = {tolerance: run_scenario(load_scenario("case1-soft-a", model_sets(
        SIGMA, "plant.ei_scale=1.02", f"estimator.force_tolerance={tolerance}")),
        duration=1.5).summary for tolerance in (0.0, 0.02)}
    assert summaries[0.0]["coverage_2sigma"] < 0.5
    assert summaries[0.02]["coverage_2sigma"] >= 0.9
    assert summaries[0.02]["crlb_rms_force"] == pytest.approx(summaries[0.0]["crlb_rms_force"],
                                                              rel=0.2)
    assert summaries[0.02]["max_true_force"] <= load_scenario("case1-soft-a").safety.force_ceiling


def test_moving_wall_is_flagged_within_half_a_second_of_contact():
    summary = run_scenario(load_scenario("case1-soft-a", model_sets(
        SIGMA, "environment.motion.amplitude=1e-5", "environment.motion.frequency=1.0")),
        duration=1.0).summary
    assert summary["mismatch_flagged"] is True
    assert summary["mismatch_time"] - summary["contact_time"] <= 0.5


@pytest.fixture(scope="module")
def free_tip():
    scenario = load_scenario("case1-soft-a")
    joints = np.array(scenario.initial_joints)
    return scenario, joints, np.array(ContinuumInverse(scenario.tube).unloaded_tip(joints[2]))


def free_space_forces(estimator, joints, tip, bias, samples, seed=0):
    rng = np.random.default_rng(seed)
    estimates = []
    for _ in range(samples):
        pose = tip + bias + rng.normal(0.0, 1.0, 3) * [SIGMA, SIGMA, ANGLE]
        estimates.append(estimator.observe(joints, joints, pose))
    return estimates


def test_tare_removes_an_injected_tracker_bias(free_tip):
    scenario, joints, tip = free_tip
    bias = np.array([3e-6, -4e-6, 2e-4])               # m, m, rad: far above the noise
    options = dict(ke=scenario.ke, noise=(SIGMA, ANGLE), sample_rate=1000.0)
    plain = ModelBasedEstimator(scenario.tube, **options)
    tared = ModelBasedEstimator(scenario.tube, tare=0.1, **options)
    untared = free_space_forces(plain, joints, tip, bias, 400)
    estimates = free_space_forces(tared, joints, tip, bias, 400)
    # while learning: no force known (the controller holds), afterwards the bias is gone
    assert all(e.normal_sigma == math.inf for e in estimates[:100])
    assert np.all(np.abs(tared.tare.offset - bias) <
                  4 * np.array([SIGMA, SIGMA, ANGLE]) / math.sqrt(100))
    sigma = estimates[-1].normal_sigma
    forces = np.array([-(math.cos(joints[1]) * e.wrench[0] - math.sin(joints[1]) * e.wrench[1])
                       for e in estimates[100:]])
    biased = np.array([-(math.cos(joints[1]) * e.wrench[0] - math.sin(joints[1]) * e.wrench[1])
                       for e in untared[100:]])
    assert abs(forces.mean()) < 4 * sigma / math.sqrt(100)        # the offset's own error
    assert abs(biased.mean()) > 10 * sigma / math.sqrt(300)
    assert not tared.started and plain.started                     # the bias faked a contact


def test_tare_fields_are_checked():
    with pytest.raises(Exception, match="tare"):
        FreeSpaceTare.over(5.0, 1000.0)
    tare = FreeSpaceTare(2, position_only=True)
    tare.add([1.0, 2.0, 3.0])
    assert tare.learning and not tare.offset.any()
    tare.add([3.0, 4.0, 5.0])
    assert not tare.learning and list(tare.offset) == [2.0, 3.0, 0.0]


def test_deflection_method_tare_removes_the_bias_and_widens_sigma_by_the_offsets_error(
        free_tip):
    scenario, joints, tip = free_tip
    bias = np.array([3e-6, -4e-6, 2e-4])
    options = dict(method="known_normal", noise=(SIGMA, ANGLE))
    plain = ForceEstimator(scenario.prb_model(), **options)
    tared = ForceEstimator(scenario.prb_model(), tare=0.1, **options)
    untared = free_space_forces(plain, joints, tip, bias, 300)
    estimates = free_space_forces(tared, joints, tip, bias, 300)
    assert all(e.normal_sigma == math.inf for e in estimates[:100])
    sigma = estimates[-1].normal_sigma
    # the same corrected pose without a tare: sigma smaller by sqrt(1 + 1/n) exactly
    corrected = tared.unloaded_tip(joints[2]) + estimates[-1].deflection
    reference = ForceEstimator(scenario.prb_model(), **options).observe(joints, joints,
                                                                        corrected)
    assert sigma == pytest.approx(reference.normal_sigma * math.sqrt(1.0 + 1.0 / 100),
                                  rel=1e-9)
    normal = np.array([-math.cos(joints[1]), math.sin(joints[1]), 0.0])
    forces = np.array([normal @ e.wrench for e in estimates[100:]])
    biased = np.array([normal @ e.wrench for e in untared[100:]])
    assert abs(forces.mean()) < 4 * sigma / math.sqrt(100)
    assert abs(biased.mean()) > 10 * sigma / math.sqrt(200)
