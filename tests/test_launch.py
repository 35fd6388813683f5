"""scripts/launch.py as separate processes: a short lockstep run with a recording, checked
against ctr sim run, with a complete bag (every message published is in it)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ctr_bringup.launcher import fresh_domain_id
from ctr_controller.closed_loop import run_scenario

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
DURATION = 0.25
PER_TICK = ("/ctr/joint_states", "/ctr/tip_pose", "/ctr/true_wrench", "/ctr/true_tip_pose",
            "/clock", "/ctr/wrench_estimate", "/ctr/estimated_wrench", "/ctr/tip_deflection",
            "/ctr/joint_setpoint", "/ctr/controller_status")
#: The tracking summary's keys (ctr_controller.evaluation.tracking_summary).
TRACKING_KEYS = ("contact_time", "errors_from", "saturated", "saturation_ticks", "max_true_force",
                 "max_commanded_force", "max_force_error", "max_position_error", "rms_force_error",
                 "rms_position_error", "max_estimated_force_error", "rms_estimated_force_error",
                 "max_estimation_error", "contact_lost_ticks", "touchdown_max_force_error",
                 "touchdown_max_position_error", "coverage_2sigma", "crlb_rms_force")


def test_launch_lockstep_records_and_reproduces(tmp_path):
    bag = tmp_path / "bag"
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "launch.py"), "case1-soft-a", "--lockstep",
         "--duration", str(DURATION), "--json", "--record", str(bag),
         "--domain-id", str(fresh_domain_id()), "--run-dir", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout)
    offline = run_scenario("case1-soft-a", DURATION).summary
    assert report["completed"] and report["mode"] == "lockstep"
    assert report["steps"] == offline["steps"] == 250
    for key in ("max_force_error", "rms_force_error", "max_position_error", "contact_time",
                "max_true_force", "max_estimated_force_error"):
        assert report[key] == pytest.approx(offline[key], rel=1e-6, abs=1e-12), key
    assert {name: node["exit_code"] for name, node in report["nodes"].items()} == \
        {"simulator": 0, "estimator": 0, "controller": 0}
    assert report["deaths"] == []
    timing = report["timing"]
    assert timing["ticks"] == 250 and timing["missed_cycles"] == 0
    # the bag holds every message the nodes published
    topics = report["topics"]
    for name in PER_TICK:
        assert topics[name]["published"] == 250, name
        assert topics[name]["recorded"] == topics[name]["published"], name
    for name in ("/ctr/tube_shape", "/ctr/loop_timing"):
        assert topics[name]["recorded"] == topics[name]["published"] > 0, name
    assert (bag / "metadata.yaml").exists()
    # logs came through, prefixed with the node names
    for name in ("simulator", "estimator", "controller", "launch"):
        assert f"[{name}]" in run.stderr
    # one summary: the launcher's, `ctr bag plot`'s of its bag and `ctr sim run`'s agree
    ctr = [sys.executable, "-m", "ctr_tools.cli"]
    plotted = subprocess.run([*ctr, "bag", "plot", str(bag), "--scenario", "case1-soft-a",
                              "-o", str(tmp_path / "plot.png"), "--json"],
                             capture_output=True, text=True, timeout=120)
    assert plotted.returncode == 0, plotted.stderr[-3000:]
    simulated = subprocess.run([*ctr, "sim", "run", "case1-soft-a", "--duration", str(DURATION),
                                "--out", str(tmp_path / "sim"), "--json"],
                               capture_output=True, text=True, timeout=120)
    assert simulated.returncode == 0, simulated.stderr[-3000:]
    summaries = {"launch": report, "bag plot": json.loads(plotted.stdout),
                 "sim run": json.loads(simulated.stdout)}
    assert summaries["launch"]["max_force_error"] is not None
    for key in TRACKING_KEYS:
        values = {who: summary[key] for who, summary in summaries.items()}
        reference = values["sim run"]
        for who, value in values.items():
            if isinstance(reference, float):
                assert value == pytest.approx(reference, rel=1e-6, abs=1e-12), (key, who, values)
            else:
                assert value == reference, (key, who, values)


def test_launch_refuses_bad_arguments(tmp_path):
    launch = [sys.executable, str(ROOT / "scripts" / "launch.py")]
    for extra, field in ((["no-such-scenario"], "scenario"),
                         (["case1-soft-a", "--duration", "-1"], "--duration"),
                         (["case1-soft-a", "--domain-id", "999"], "--domain-id"),
                         (["case1-soft-a", "--record", str(tmp_path)], "--record"),
                         (["case1-soft-a", "--lockstep", "--compose", "loop"], "--compose")):
        run = subprocess.run(launch + extra, capture_output=True, text=True, timeout=60)
        assert run.returncode == 2, run.stderr
        assert field in run.stderr and run.stderr.count("\n") == 1, run.stderr


def test_composed_estimator_and_controller_reproduce_ctr_sim_run(tmp_path):
    """--compose: one process for sensing and control, the estimate handed over in-process;
    lockstep still equals ctr sim run."""
    duration = 0.3
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "launch.py"), "case1-soft-a", "--lockstep",
         "--compose", "--duration", str(duration), "--json",
         "--domain-id", str(fresh_domain_id()), "--run-dir", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout)
    offline = run_scenario("case1-soft-a", duration).summary
    assert set(report["nodes"]) == {"simulator", "estimator+controller"}
    assert report["steps"] == offline["steps"] and report["deaths"] == []
    for key in ("max_force_error", "contact_time", "max_true_force", "rms_position_error"):
        assert report[key] == pytest.approx(offline[key], rel=1e-6, abs=1e-12), key
    assert "[estimator+controller]" in run.stderr


def test_the_composed_loop_answers_every_tick_in_it_and_equals_ctr_sim_run(tmp_path):
    """--compose loop: simulator, estimator and controller in one process, one pass per tick
    in real time. No tick waits for the middleware, so each is answered before the next and the
    run equals ctr sim run (the simulated robot steps per tick, whatever the wall clock did);
    the recorder still gets every message."""
    duration = 1.0
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "launch.py"), "case1-soft-a", "--realtime",
         "--compose", "loop", "--duration", str(duration), "--json", "--record",
         str(tmp_path / "bag"), "--domain-id", str(fresh_domain_id()),
         "--run-dir", str(tmp_path / "run")],
        capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout)
    assert set(report["nodes"]) == {"simulator+estimator+controller"}
    assert report["completed"] and report["deaths"] == []
    timing = report["timing"]
    assert timing["ticks"] == 1000 and timing["setpoints"] == 1000
    assert timing["missed_unanswered"] == 0 and timing["late"] == 0
    assert 0.0 < timing["pass_p50"] <= timing["pass_p99"] <= timing["pass_max"] + 1e-5
    assert 0 <= timing["passes_over_period"] < 1000
    offline = run_scenario("case1-soft-a", duration).summary
    assert report["steps"] == offline["steps"]
    for key in ("max_force_error", "rms_force_error", "contact_time", "max_true_force",
                "max_position_error"):
        assert report[key] == pytest.approx(offline[key], rel=1e-6, abs=1e-12), key
    for name in PER_TICK:
        assert report["topics"][name]["recorded"] == report["topics"][name]["published"] == \
            1000, name


def test_launch_with_a_slow_noisy_tracker_reports_the_uncertainty(tmp_path):
    """--set a 250 Hz, late, noisy tracker: lockstep still equals ctr sim run, and the
    summary's uncertainty keys are numbers (from the controller's status log), the same."""
    from ctr_controller.scenario import load_scenario

    overrides = ["tracker.rate=250", "tracker.latency=0.002", "tracker.noise=1e-9",
                 "tracker.angle_noise=1e-7", "tracker.seed=3"]
    duration = 0.3
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "launch.py"), "case1-soft-a", "--lockstep",
         "--duration", str(duration), "--json", "--domain-id", str(fresh_domain_id()),
         "--run-dir", str(tmp_path / "run"), *(a for o in overrides for a in ("--set", o))],
        capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads(run.stdout)
    offline = run_scenario(load_scenario("case1-soft-a", overrides), duration).summary
    assert report["steps"] == offline["steps"] == 300 and report["deaths"] == []
    assert report["topics"]["/ctr/tip_pose"]["published"] == 1 + 75   # tick 0, then 250 Hz
    for key in ("max_force_error", "contact_time", "rms_estimate_error", "coverage_2sigma",
                "crlb_rms_force", "mismatch_flagged"):
        assert offline[key] is not None, key
        assert report[key] == pytest.approx(offline[key], rel=1e-6, abs=1e-12), key
