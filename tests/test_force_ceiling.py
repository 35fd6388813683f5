"""The force ceiling holds whatever the input, and --set overrides are checked as files are."""
import numpy as np
import pytest

from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import Scenario, apply_overrides, load_scenario
from ctr_sim.validate import InputError


@pytest.mark.parametrize("sets, message", [
    (["safety.force_ceiling=7.5e3"], "safety.force_ceiling: .*above_retinal_limit"),
    (["safety.force_ceiling=0.0076"], "safety.force_ceiling"),
    (["safety.above_retinal_limit=true", "safety.force_ceiling=7.5e3"], "safety.force_ceiling"),
    (["environment.wall_gap=-0.01"], "environment.wall_gap: .*inside the wall"),
    (["environment.wall_gap=0"], "environment.wall_gap"),
    (["tracker.noise=abc"], "tracker.noise"),
    (["estimator.method=magic"], "estimator.method"),
    (["nosuch.key=1"], "unknown section"),
    (["tracker.noise"], "KEY=VALUE"),
])
def test_bad_inputs_are_refused_with_the_field(sets, message):
    with pytest.raises(InputError, match=message):
        load_scenario("case1-soft-a", sets)


def test_a_ceiling_above_the_retinal_limit_needs_the_named_opt_in():
    scenario = load_scenario("case1-soft-a", ["safety.above_retinal_limit=true",
                                              "safety.force_ceiling=0.02"])
    assert scenario.safety.force_ceiling == 0.02


def test_a_start_inside_the_wall_is_refused_by_position_too():
    scenario = load_scenario("case1-soft-a")
    data = dict(scenario.to_dict(), environment={"wall_x": scenario.wall_x - 1e-4, "ke": 5.0})
    with pytest.raises(InputError, match="environment.wall_x: .*inside the wall"):
        Scenario(data)


def test_overrides_reach_nested_fields_and_presets():
    data = {"tracker": "oct", "estimator": {"method": "proposed"}}
    out = apply_overrides(data, ["tracker.seed=3", "estimator.method=model", "duration=2",
                                 "environment.motion.amplitude=1e-5"])
    assert out["tracker"] == {"preset": "oct", "seed": 3}
    assert out["estimator"]["method"] == "model" and out["duration"] == 2
    assert out["environment"]["motion"]["amplitude"] == 1e-5
    assert data["tracker"] == "oct"                          # the input is not changed
    scenario = load_scenario("case1-soft-a", ["tracker=em", "tracker.seed=7"])
    assert scenario.tracker.seed == 7 and scenario.tracker.noise == 230e-6


def test_references_outside_the_workspace_are_refused_with_the_range():
    scenario = load_scenario("case1-soft-a")
    controller = scenario.make_controller(scenario.make_estimator())
    low, high = controller.reachable_y()
    assert low < scenario.free_tip()[1] < high
    with pytest.raises(InputError, match=r"desired_position: expected inside the reachable "
                                         r"workspace \["):
        controller.set_reference_override({"desired_force": 1e-3, "desired_force_rate": 0.0,
                                           "desired_position": 1.0, "desired_velocity": 0.0})
    controller.set_reference_override({"desired_force": 1e-3, "desired_force_rate": 0.0,
                                       "desired_position": float(np.mean([low, high])),
                                       "desired_velocity": 0.0})


def test_every_summary_says_whether_the_ceiling_held():
    scenario = load_scenario("case1-hard", ["safety.force_ceiling=5e-4"])
    summary = run_scenario(scenario, duration=0.6).summary
    bound = 5e-4 + scenario.ke * scenario.safety.tip_speed / scenario.rate
    assert summary["max_true_force_bound"] == pytest.approx(bound)
    assert summary["force_ceiling_held"] is True
    assert 0.9 * 5e-4 < summary["max_true_force"] <= bound
