"""Estimates with their uncertainty: covariances against Monte Carlo, the Cramer-Rao bounds,
touch-down that noise cannot fake, and the model-based estimator near its bound."""
import math

import numpy as np
import pytest

from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario
from ctr_estimator.bounds import noise_information, single_sample_bound
from ctr_estimator.estimator import ForceEstimator
from ctr_estimator.touchdown import Touchdown
from ctr_sim.robot import Robot, world_to_base

SIGMA = 1e-6
ANGLE = SIGMA / 0.020


@pytest.fixture(scope="module")
def contact():
    """A contact of case1-soft-a's robot at 1.5 mN: joints, base-frame tip, true force."""
    scenario = load_scenario("case1-soft-a")
    robot = Robot(scenario.tube, steps=64)
    joints = np.array(scenario.initial_joints)
    wall_x = scenario.wall_x - 1.5e-3 / scenario.ke      # pressed 1.5 mN / k_e further
    solution = robot.solve_contact(*joints, wall_x, scenario.ke)
    assert solution.in_contact
    return scenario, joints, np.array(solution.tip), solution.force


def monte_carlo(estimator, joints, tip_world, samples=300, seed=0):
    rng = np.random.default_rng(seed)
    forces, sigmas = [], []
    for _ in range(samples):
        noisy = tip_world + rng.normal(0.0, 1.0, 3) * [SIGMA, SIGMA, ANGLE]
        estimate = estimator.observe(joints, joints, world_to_base(joints, noisy))
        on_wall = -(math.cos(joints[1]) * estimate.wrench[0] -
                    math.sin(joints[1]) * estimate.wrench[1])
        forces.append(on_wall)
        sigmas.append(estimate.normal_force_sigma(joints[1]))
    return np.array(forces), np.array(sigmas)


@pytest.mark.parametrize("method, point_contact", [("known_normal", False),
                                                   ("proposed", False), ("proposed", True)])
def test_reported_sigma_matches_the_spread_of_the_estimates(contact, method, point_contact):
    scenario, joints, tip, force = contact
    estimator = ForceEstimator(scenario.prb_model(), method=method, point_contact=point_contact,
                               noise=(SIGMA, ANGLE), tracker_noise=(SIGMA, ANGLE))
    forces, sigmas = monte_carlo(estimator, joints, tip)
    # 300 samples: the sample standard deviation is within ~12 % of the truth at 3 sigma
    assert np.std(forces) == pytest.approx(np.mean(sigmas), rel=0.15)
    assert abs(np.mean(forces) - force) < 4 * np.mean(sigmas) / math.sqrt(len(forces)) + \
        0.05 * np.mean(sigmas) + 30e-6


def test_bounds_order_full_point_normal(contact):
    scenario, joints, tip, _ = contact
    estimator = ForceEstimator(scenario.prb_model(), method="continuum")
    base = world_to_base(joints, tip)
    compliance = estimator._continuum.solve(base, joints[2]).compliance
    information = noise_information(SIGMA, ANGLE)
    bounds = [single_sample_bound(compliance, information, joints[1], model)
              for model in ("full", "point", "normal")]
    assert bounds[0] > bounds[1] > bounds[2] > 0
    # one sample along the normal: 1 / sqrt(g^T W g) by hand
    normal = np.array([-math.cos(joints[1]), math.sin(joints[1]), 0.0])
    g = compliance @ normal
    assert bounds[2] == pytest.approx(1 / math.sqrt(g @ (information * g)), rel=1e-12)


def test_touchdown_is_not_faked_by_noise_and_noise_free_is_the_thesis_rule():
    rng = np.random.default_rng(1)
    detector = Touchdown(2e-5)
    assert not any(detector.update(f, 1e-4) for f in rng.normal(0.0, 1e-4, 20000))
    detector = Touchdown(2e-5)
    ramp = np.linspace(0.0, 1e-3, 2001)              # 0.5 uN per sample
    declared = next(i for i, f in enumerate(ramp + rng.normal(0.0, 1e-4, ramp.size))
                    if detector.update(f, 1e-4))
    assert 2e-5 < ramp[declared] < 2e-5 + 3 * 1e-4 / 8 + 64 * 0.5e-6 + 30e-6
    exact = Touchdown(2e-5)
    assert [exact.update(f, 0.0) for f in (1.9e-5, 2e-5, 1.1e-5, 0.9e-5)] == \
        [False, True, True, False]


def test_model_estimator_is_near_its_bound_and_honest():
    scenario = load_scenario("case1-soft-a", ["estimator.method=model", f"tracker.noise={SIGMA}",
                                              f"tracker.angle_noise={ANGLE}"])
    summary = run_scenario(scenario, duration=1.0).summary
    assert summary["crlb_rms_force"] < 15e-6
    assert summary["rms_estimate_error"] < 2.0 * summary["crlb_rms_force"]
    assert summary["coverage_2sigma"] > 0.8
    assert summary["mismatch_flagged"] is False
    # the thesis's estimator at the same noise cannot even hold a force this small
    proposed = run_scenario(scenario.with_changes(estimator={"method": "known_normal"}),
                            duration=1.0).summary
    assert proposed["rms_estimate_error"] > 5 * summary["rms_estimate_error"]


def test_friction_is_flagged_within_half_a_second_of_contact():
    scenario = load_scenario("case1-soft-a", ["estimator.method=model", f"tracker.noise={SIGMA}",
                                              f"tracker.angle_noise={ANGLE}",
                                              "environment.friction=0.1"])
    summary = run_scenario(scenario, duration=0.8).summary
    assert summary["mismatch_flagged"] is True
    assert summary["mismatch_time"] - summary["contact_time"] <= 0.5
