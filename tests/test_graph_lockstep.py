"""The whole graph in one process: lockstep reproduces ``ctr sim run``; real time closes the
loop."""

import numpy as np
import pytest

from ctr_bringup.inprocess import InProcessGraph
from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario
from ctr_graph import rowlog, topics
from ctr_graph.pairing import TrackerSchedule
from ctr_sim.tracker import Tracker

pytestmark = [pytest.mark.ros, pytest.mark.integration]

DURATION = 0.3   # s: the approach, first contact at ~0.12 s, and errors counted from ~0.22 s
SUMMARY_KEYS = ("max_force_error", "rms_force_error", "max_position_error",
                "rms_position_error", "max_estimated_force_error", "max_true_force",
                "max_commanded_force", "contact_time", "errors_from")
#: The uncertainty keys of the summary (null in a graph run without the estimate's sigma).
SENSING_KEYS = ("rms_estimate_error", "coverage_2sigma", "crlb_rms_force", "mismatch_flagged")


@pytest.fixture(scope="module")
def offline():
    return run_scenario("case1-soft-a", DURATION)


def test_lockstep_graph_reproduces_ctr_sim_run(tmp_path, rclpy_context, offline):
    graph = InProcessGraph("case1-soft-a", "lockstep", DURATION, tmp_path,
                           context=rclpy_context)
    try:
        assert graph.run(timeout=120), "the lockstep graph did not finish"
    finally:
        graph.close()
    summary = graph.summary()
    assert summary["steps"] == offline.summary["steps"] == 300
    assert summary["saturated"] == offline.summary["saturated"]
    for key in SUMMARY_KEYS:
        # stamps carry whole nanoseconds: the only difference from the offline loop
        assert summary[key] == pytest.approx(offline.summary[key], rel=1e-6, abs=1e-12), key
    truth = rowlog.read_row_log(graph.parameters["simulator"]["truth_log"])
    log = rowlog.read_row_log(graph.parameters["controller"]["status_log"])
    series = offline.timeseries
    assert truth["stamp_ns"] == pytest.approx(series["time_s"] * 1e9, abs=1.0)
    assert truth["true_force"] == pytest.approx(series["true_force_N"], rel=1e-6, abs=1e-12)
    assert truth["true_tip_y"] == pytest.approx(series["position_m"], rel=1e-9, abs=1e-15)
    assert log["estimated_force"] == pytest.approx(series["estimated_force_N"], rel=1e-6,
                                                   abs=1e-12)
    assert log["desired_force"] == pytest.approx(series["desired_force_N"], rel=1e-6,
                                                 abs=1e-12)
    assert log["commanded_force"] == pytest.approx(series["commanded_force_N"], rel=1e-6,
                                                   abs=1e-12)
    assert graph.parameters["simulator"]["mode"] == "lockstep"


#: (overrides, duration s): a tracker slower than the loop, late and noisy (with orientation),
#: and the OCT preset's timing (position only, 200 Hz, 5 ms; 1 um jitter so that the tip
#: touches down in time) with the model-based estimator (its EKF, wall and sigma).
SLOW_TRACKERS = {
    "250Hz-proposed": (["tracker.rate=250", "tracker.latency=0.002", "tracker.noise=1e-9",
                        "tracker.angle_noise=1e-7", "tracker.seed=3"], DURATION),
    "oct-model": (["tracker=oct", "tracker.noise=1e-6", "estimator.method=model"], 0.5),
}


@pytest.mark.parametrize("name", sorted(SLOW_TRACKERS))
def test_lockstep_graph_reproduces_ctr_sim_run_with_a_slow_noisy_tracker(tmp_path,
                                                                          rclpy_context, name):
    """Poses only at the tracker's rate: every tick is still answered once, as in ctr sim run,
    with the estimate's sigma, bound and mismatch flag in the launcher's summary."""
    overrides, duration = SLOW_TRACKERS[name]
    scenario = load_scenario("case1-soft-a", overrides)
    offline = run_scenario(scenario, duration)
    graph = InProcessGraph(scenario, "lockstep", duration, tmp_path, context=rclpy_context)
    try:
        assert graph.run(timeout=300), "the lockstep graph did not finish"
        published = graph.simulator.published
    finally:
        graph.close()
    ticks = int(round(duration * scenario.rate))
    tracker = Tracker(scenario.tracker, 1.0 / scenario.rate)
    assert published[topics.TIP_POSE] == sum(
        TrackerSchedule(tracker.period_ticks, tracker.latency_ticks).due(k) for k in range(ticks))
    assert published[topics.TIP_POSE] < ticks / 3
    summary = graph.summary()
    assert summary["steps"] == offline.summary["steps"] == ticks
    for key in SUMMARY_KEYS + SENSING_KEYS:
        assert offline.summary[key] is not None, key
        assert summary[key] == pytest.approx(offline.summary[key], rel=1e-6, abs=1e-12), key
    log = rowlog.read_row_log(graph.parameters["controller"]["status_log"])
    series = offline.timeseries
    for column, offline_column in (("estimated_force", "estimated_force_N"),
                                   ("commanded_force", "commanded_force_N"),
                                   ("force_sigma", "force_sigma_N")):
        assert log[column] == pytest.approx(series[offline_column], rel=1e-6, abs=1e-12), column
    assert np.any(series["force_sigma_N"] > 0.0)


def test_realtime_graph_closes_the_loop(tmp_path, rclpy_context):
    """At 200 Hz on one executor (timing is the bench's business, not a test's)."""
    graph = InProcessGraph("case1-soft-a", "realtime", 0.5, tmp_path, context=rclpy_context,
                           overrides={"simulator": {"rate": 200.0}})
    try:
        assert graph.run(timeout=60)
        timing = graph.simulator.timing()
    finally:
        graph.close()
    assert timing["ticks"] == 100 and timing["answered"] > 0
    assert timing["latency_p50"] is not None
    summary = graph.summary()
    assert summary["steps"] > 0 and summary["mode"] == "realtime"


def test_lockstep_graph_with_the_spatial_plant_reproduces_ctr_sim_run(tmp_path, rclpy_context):
    """``plant.model: spatial`` (a rotation-joint error, a wall tilted out of the plane) reaches
    the simulator node through its wall parameter: the graph's truth is the spatial plant's."""
    # errors small enough that the start reads no force (a misread one would make the node ramp
    # in from it, which ctr sim run does not)
    overrides = ["plant.model=spatial", "plant.rotation_error=0.0002", "plant.wall_tilt=0.05"]
    scenario = load_scenario("case1-soft-a", overrides)
    duration = 0.2
    offline = run_scenario(scenario, duration)
    planar = run_scenario("case1-soft-a", duration)
    graph = InProcessGraph(scenario, "lockstep", duration, tmp_path, context=rclpy_context)
    try:
        assert graph.run(timeout=300), "the lockstep graph did not finish"
    finally:
        graph.close()
    truth = rowlog.read_row_log(graph.parameters["simulator"]["truth_log"])
    series = offline.timeseries
    assert truth["true_force"] == pytest.approx(series["true_force_N"], rel=1e-6, abs=1e-12)
    # and it is not the planar plant's (the test can tell the two apart)
    assert np.max(np.abs(series["true_force_N"] - planar.timeseries["true_force_N"])) > 5e-7
