"""The closed loop and `ctr sim run`: the shipped scenarios from the command line, k_e unknown."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ctr_controller.closed_loop import run_scenario
from ctr_controller.evaluation import COLUMNS, tracking_summary
from ctr_controller.scenario import STUDIES, load_scenario
from ctr_tools.cli import main

SUMMARY_KEYS = {"max_force_error", "max_position_error", "rms_force_error",
                "rms_position_error", "max_true_force", "max_estimated_force_error",
                "saturated", "contact_time", "errors_from", "touchdown_max_force_error"}


@pytest.mark.parametrize("name", STUDIES + ("case1-soft-ke-guess-10x",))
def test_shipped_scenarios_run_from_the_command_line(name, tmp_path, capsys):
    duration = 0.45
    code = main(["sim", "run", name, "--out", str(tmp_path), "--duration", str(duration),
                 "--json", "--no-progress"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == name and summary["steps"] == int(duration * 1000)
    assert summary["contact_time"] is not None and summary["contact_time"] < 0.25
    assert summary["errors_from"] == pytest.approx(summary["contact_time"] + 0.1)
    assert summary["solver_failures"] == 0 and summary["contact_lost_ticks"] == 0
    # short runs, but already within the thesis's numbers after touch-down
    assert summary["max_force_error"] < 12e-6
    assert summary["max_position_error"] < 0.2e-6
    assert summary["max_true_force"] < 7.5e-3
    csv = np.genfromtxt(tmp_path / f"{name}.csv", delimiter=",", names=True)
    assert csv.dtype.names == COLUMNS and len(csv) == summary["steps"]
    assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    assert json.loads((tmp_path / f"{name}.json").read_text())["scenario"] == name


def test_ctr_sim_run_entry_point_and_bad_input(tmp_path):
    ctr = Path(sys.executable).with_name("ctr")
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([str(ctr), "sim", "run", "case1-soft-a", "--out", str(tmp_path),
                           "--duration", "0.25"], capture_output=True, text=True, env=env,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert "force error (true)" in done.stdout and "case1-soft-a" in done.stdout
    bad = subprocess.run([str(ctr), "sim", "run", "no-such-scenario", "--out", str(tmp_path),
                          "--json"], capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2
    assert "no shipped scenario" in json.loads(bad.stdout)["error"]
    bad = subprocess.run([str(ctr), "sim", "run", "case1-soft-a", "--out", str(tmp_path),
                          "--duration", "-1"], capture_output=True, text=True, env=env,
                         timeout=120)
    assert bad.returncode == 2 and "--duration" in bad.stderr


def test_ctr_sim_list(capsys):
    assert main(["sim", "list", "--json"]) == 0
    names = [s["name"] for s in json.loads(capsys.readouterr().out)["scenarios"]]
    assert set(STUDIES) <= set(names)


@pytest.mark.parametrize("guess", [50.0, 0.5])
def test_tracking_holds_when_ke_is_ten_times_off(guess):
    """True k_e = 5 N/m, the controller starts from 50 or 0.5 N/m and estimates it online."""
    scenario = load_scenario("case1-soft-ke-guess-10x").with_changes(
        controller={"ke_guess": guess})
    result = run_scenario(scenario, duration=1.2)
    summary = result.summary
    assert summary["ke_known"] is False and summary["ke_initial"] == guess
    assert summary["ke_final_estimate"] == pytest.approx(5.0, rel=0.02)
    assert summary["max_force_error"] < 5e-6
    assert summary["max_position_error"] < 0.1e-6
    # and the estimate got there early: at the end of the settling window it is within 5 %
    series = result.timeseries
    settled = np.searchsorted(series["time_s"], summary["errors_from"])
    assert series["ke_estimate_N_per_m"][settled] == pytest.approx(5.0, rel=0.05)
    assert series["ke_estimate_N_per_m"][0] == guess


def test_the_loop_order_is_measure_step_plant():
    """run_scenario = (state -> controller.step -> plant.step) repeated; reproduce it by hand."""
    scenario = load_scenario("case2-soft")
    result = run_scenario(scenario, duration=0.2)
    plant = scenario.make_plant()
    controller = scenario.make_controller(scenario.make_estimator())
    state = plant.state
    setpoints = []
    for _ in range(200):
        step = controller.step(state.time, state.joints, state.tracked_tip,
                               tracked_time=state.tracked_time)
        setpoints.append(step.setpoint)
        state = plant.step(step.setpoint)
    series = result.timeseries
    np.testing.assert_array_equal(
        np.column_stack([series[f"setpoint_{c}"] for c in ("q1_m", "q2_rad", "q3_m")]),
        np.array(setpoints))


def test_summary_counts_errors_only_after_touchdown():
    time = np.arange(10) * 0.1
    series = {name: np.zeros(10) for name in COLUMNS}
    series["time_s"] = time
    series["desired_force_N"][:] = 1e-3
    series["true_force_N"][:] = 1e-3
    series["true_force_N"][3] = 0.5e-3          # touch-down transient at 0.3 s
    series["true_force_N"][8] = 0.9e-3          # a real error later
    series["plant_in_contact"][:] = 1
    summary = tracking_summary(series, [[]] * 10, contact_time=0.2, settle_time=0.15)
    assert summary["errors_from"] == pytest.approx(0.35)
    assert summary["max_force_error"] == pytest.approx(0.1e-3)
    assert summary["touchdown_max_force_error"] == pytest.approx(0.5e-3)
    assert summary["rms_force_error"] == pytest.approx(np.sqrt(0.1e-3**2 / 6))
    assert tracking_summary(series, [[]] * 10, contact_time=None)["max_force_error"] is None


def test_redundant_mode_tracks_and_the_weights_share_the_motion():
    """All three joints with W^-1 J^T (J W^-1 J^T)^-1: a costly q3 barely moves."""
    base = load_scenario("case1-soft-a")
    moved = {}
    for q3_weight in (1.0, 100.0):
        scenario = base.with_changes(controller={"working_mode": "redundant",
                                                 "joint_weights": [1.0, 1e-4, q3_weight]})
        result = run_scenario(scenario, duration=0.8)
        assert result.summary["max_force_error"] < 5e-6
        assert result.summary["max_position_error"] < 0.05e-6
        q3 = result.timeseries["q3_m"]
        moved[q3_weight] = abs(q3[-1] - q3[0])
    assert moved[1.0] > 1e-5
    assert moved[100.0] < 0.05 * moved[1.0]
