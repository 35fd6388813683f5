"""Scenario files: the shipped ones load, bad ones fail naming the field; trajectories."""
import copy
import math

import numpy as np
import pytest
import yaml

from ctr_controller.scenario import (
    SCENARIO_DIR,
    STUDIES,
    Scenario,
    load_scenario,
    shipped_scenarios,
)
from ctr_controller.trajectory import Constant, Cosine, Exponential, Ramp, trajectory_from_dict
from ctr_sim.robot import Robot
from ctr_sim.validate import InputError


@pytest.fixture(scope="module")
def base_data():
    with open(SCENARIO_DIR / "case1-soft-a.yaml", encoding="utf-8") as stream:
        data = yaml.safe_load(stream)
    return data   # its prb.file names a shipped model: the copy loads from anywhere


def changed(data, path, value):
    """A deep copy of ``data`` with the dotted ``path`` set (value None deletes it)."""
    data = copy.deepcopy(data)
    *parents, key = path.split(".")
    node = data
    for name in parents:
        node = node[name]
    if value is None:
        del node[key]
    else:
        node[key] = value
    return data


def test_shipped_studies_are_there_and_load():
    names = shipped_scenarios()
    assert set(STUDIES) | {"case1-soft-ke-guess-10x"} <= set(names)
    for name in names:
        scenario = load_scenario(name)
        assert scenario.name == name
        assert scenario.reference.force.start <= scenario.safety.force_ceiling


@pytest.mark.parametrize("name", STUDIES)
def test_study_parameters_match_the_thesis_setup(name):
    scenario = load_scenario(name)
    expected_ke = {"case1-soft-a": 5.0, "case1-soft-b": 5.0, "case1-hard": 5e6,
                   "case2-soft": 5.0, "case2-harder": 500.0}[name]
    assert scenario.ke == expected_ke
    assert scenario.working_mode == name.split("-")[0]
    assert scenario.prb_dof == 30 and scenario.architecture == "hybrid"
    assert scenario.estimator_method == "proposed" and scenario.ke_guess is None
    # references a membrane peel would use: force below 7.5 mN ...
    times = np.linspace(0.0, scenario.duration, 2001)
    refs = [scenario.reference(t) for t in times]
    assert max(r.desired_force for r in refs) < 7.5e-3
    # ... and a tangential speed within 100-500 um/s at its peak
    peak = max(abs(r.desired_velocity) for r in refs)
    assert 100e-6 <= peak <= 500e-6
    # the tip starts free, short of the wall
    assert scenario.free_tip()[0] < scenario.wall_x
    kinds = (type(scenario.reference.force), type(scenario.reference.position))
    assert kinds == ((Cosine, Exponential) if name == "case1-soft-b" else
                     (Exponential, Cosine))


def test_wall_gap_places_the_wall_ahead_of_the_unloaded_tip(base_data):
    scenario = Scenario(base_data)
    free = Robot(scenario.tube).free_tip(*scenario.initial_joints)
    assert scenario.wall_x == pytest.approx(free[0] + 2e-5, abs=1e-15)
    assert scenario.reference.position_origin == pytest.approx(free[1])


def test_to_dict_round_trips(base_data):
    scenario = Scenario(base_data)
    again = Scenario(scenario.to_dict())
    for name in ("wall_x", "ke", "rate", "duration", "architecture", "working_mode",
                 "servo_time_constant", "settle_time", "contact_threshold", "prb_file"):
        assert getattr(again, name) == getattr(scenario, name)
    assert again.tube == scenario.tube and again.gains == scenario.gains
    assert again.reference == scenario.reference and again.safety == scenario.safety
    np.testing.assert_array_equal(again.joint_limits, scenario.joint_limits)
    assert yaml.safe_load(yaml.safe_dump(scenario.to_dict())) == scenario.to_dict()


@pytest.mark.parametrize("path, value, field", [
    ("controller.architecture", "impedance", "controller.architecture"),
    ("controller.working_mode", "case3", "controller.working_mode"),
    ("controller.rate", 0.0, "controller.rate"),
    ("controller.ke_guess", -5.0, "controller.ke_guess"),
    ("controller.approach_speed", 1e-3, "controller.approach_speed"),
    ("controller.speed", 1.0, "controller: unknown field"),
    ("environment.ke", "soft", "environment.ke"),
    ("environment.ke", 0.0, "environment.ke"),
    ("environment.wall_x", 0.03, "environment: give exactly one"),
    ("environment.wall_gap", None, "environment: give exactly one"),
    ("prb.dof", 0, "prb.dof"),
    ("prb.dof", None, "prb.dof"),
    ("prb.file", "nowhere.yaml", "prb.file"),
    ("prb.lengths", [0.02, 0.01, 5], "prb.lengths"),
    ("estimator.method", "kalman", "estimator.method"),
    ("estimator.point_contact", "yes", "estimator.point_contact"),
    ("gains.force", {"kp": 1.0}, "gains.force.ki"),
    ("gains.position.ki", -1.0, "gains.position.ki"),
    ("gains.force.kq", 1.0, "gains.force: unknown field"),
    ("reference.force", {"type": "sawtooth"}, "reference.force.type"),
    ("reference.force", {"type": "ramp", "start": 0.0, "final": 1e-3}, "reference.force.duration"),
    ("reference.position", {"type": "cosine", "start": 0, "amplitude": 1e-4, "period": 0},
     "reference.position.period"),
    ("reference.position", {"type": "constant", "value": 0.0, "rate": 1.0},
     "reference.position: unknown key"),
    ("joints.initial", [0.01, -0.3], "joints.initial"),
    ("joints.initial", [0.05, -0.3, 0.02], "joints.initial[0]"),
    ("joints.limits", [[0, 0.02], [-1, 0.5], [0.0, 0.027]], "joints.limits.q3"),
    ("joints.servo_time_constant", -0.1, "joints.servo_time_constant"),
    ("safety.force_ceiling", -1.0, "safety.force_ceiling"),
    ("tracker.noise", -1e-6, "tracker.noise"),
    ("tracker.seed", 1.5, "tracker.seed"),
    ("duration", 0.0, "duration"),
    ("duration", None, "duration"),
    ("tube", "no_such_tube", "tube"),
    ("evaluation.settle_time", -1.0, "evaluation.settle_time"),
    ("colour", "blue", "unknown section"),
])
def test_bad_fields_are_named(base_data, path, value, field):
    data = base_data
    if path.startswith("evaluation") and "evaluation" not in data:
        data = changed(data, "evaluation", {})
    if path == "colour":
        data = changed(data, "colour", value)
    else:
        data = changed(data, path, value)
    with pytest.raises(InputError) as error:
        Scenario(data).prb_model()
    assert field in str(error.value)


def test_q3_range_must_fit_the_prb_model(base_data):
    data = changed(base_data, "controller.working_mode", "case2")
    data = changed(data, "joints.limits", [[0.0, 0.02], [-1.0, 0.5], [0.005, 0.027]])
    with pytest.raises(InputError, match="joints.limits.q3.*PRB model's range"):
        Scenario(data).prb_model()


def test_load_scenario_by_name_path_and_errors(tmp_path, base_data):
    path = tmp_path / "mine.yaml"
    path.write_text(yaml.safe_dump(changed(base_data, "name", None)))
    assert load_scenario(path).name == "mine"
    with pytest.raises(InputError, match="no shipped scenario"):
        load_scenario("case9")
    path.write_text("environment: [unbalanced")
    with pytest.raises(InputError, match="not valid YAML"):
        load_scenario(path)
    path.write_text(yaml.safe_dump(changed(base_data, "environment.ke", -1)))
    with pytest.raises(InputError, match="mine.yaml: environment.ke"):
        load_scenario(path)


@pytest.mark.parametrize("data, trajectory", [
    ({"type": "constant", "value": 2e-3}, Constant(2e-3)),
    ({"type": "ramp", "start": 0.0, "final": 2e-3, "duration": 4.0}, Ramp(0.0, 2e-3, 4.0)),
    ({"type": "exponential", "start": 2e-5, "final": 3e-3, "time_constant": 2.5},
     Exponential(2e-5, 3e-3, 2.5)),
    ({"type": "cosine", "start": 0.0, "amplitude": 1e-4, "period": 4.0},
     Cosine(0.0, 1e-4, 4.0)),
])
def test_trajectories_values_and_rates(data, trajectory):
    built = trajectory_from_dict(data, "reference.force")
    assert built == trajectory
    start = data.get("start", data.get("value"))
    assert built(0.0) == (start, 0.0) and built(-1.0) == (start, 0.0)
    for tau in (0.3, 1.7, 3.9):
        h = 1e-6
        numeric = (built(tau + h)[0] - built(tau - h)[0]) / (2 * h)
        assert built(tau)[1] == pytest.approx(numeric, rel=1e-6, abs=1e-12)
    final = {"constant": 2e-3, "ramp": 2e-3, "exponential": 3e-3}.get(data["type"])
    if final is not None:
        assert built(1e3)[0] == pytest.approx(final)
    else:
        assert built(2.0)[0] == pytest.approx(2e-4) and built(4.0)[0] == pytest.approx(0.0)
    assert math.isfinite(built(10.0)[1])


def test_point_contact_estimator_uses_the_tracker_noise(base_data):
    scenario = Scenario(base_data)
    assert scenario.point_contact is False and scenario.make_estimator().point_contact is False
    noisy = Scenario(changed(changed(base_data, "estimator.point_contact", True), "tracker",
                             {"noise": 1e-8, "angle_noise": 5e-7}))
    estimator = noisy.make_estimator("continuum")
    assert estimator.point_contact and estimator.method == "continuum"
    q3 = noisy.initial_joints[2]
    pose = estimator.unloaded_tip(q3) + np.array([-2e-6, -8e-6, 3e-4])
    assert estimator.estimate(pose, q3).wrench[2] == 0.0          # no moment at a contact
    assert noisy.make_estimator("continuum", point_contact=False).estimate(pose, q3).wrench[2] \
        != 0.0
