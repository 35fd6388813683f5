"""ctr_graph.diagnostics: the grading of a period (OK / WARN / ERROR at the named thresholds) and
the DiagnosticArray on /diagnostics, read back with ctr topic echo."""
import json
import subprocess
import sys
import threading

import pytest

from ctr_graph import diagnostics as d
from ctr_graph.diagnostics import ERROR, OK, WARN, Snapshot, assess


def period(cycles=1000, rate=1000.0, state="running", **current):
    counters = current.pop("counters", {})
    before = Snapshot("running", 0, rate, dict.fromkeys(counters, 0))
    return assess(before, Snapshot(state, cycles, rate, counters, **current), 1.0)


def test_a_nominal_period_is_ok_and_reports_its_figures():
    level, reasons, figures = period(counters={"missed": 0, "dropped_inputs": 0})
    assert (level, reasons) == (OK, [])
    assert figures["rate_hz"] == 1000.0 and figures["missed_last_period"] == 0
    assert figures["safety_limits"] == "none"


@pytest.mark.parametrize("kwargs, level, text", [
    ({"cycles": 970}, WARN, "loop rate"),                   # 97%: below RATE_WARN only
    ({"cycles": int(1000 * d.RATE_ERROR) - 1}, ERROR, "loop rate"),
    ({"cycles": 0}, ERROR, "no cycle"),
    ({"counters": {"missed": 3}}, WARN, "3 missed"),
    ({"counters": {"missed": 11}}, ERROR, "11 missed"),           # > 1% of 1000
    ({"counters": {"late": 40}}, WARN, "40 late"),
    ({"counters": {"dropped_inputs": 1}}, WARN, "1 dropped inputs"),
    ({"counters": {"invalid_estimates": 101}}, ERROR, "invalid estimates"),
    ({"counters": {"holds": 10}}, WARN, "10 holds"),
    ({"counters": {"holds": 2000}}, ERROR, "holds"),
    ({"force_std": 2e-3}, WARN, "force uncertainty 2 mN"),
    ({"force_std": 6e-3}, ERROR, "force uncertainty"),
    ({"limits": ("tip_speed",)}, WARN, "tip_speed"),
    ({"limits": ("tip_speed", "force_ceiling")}, ERROR, "force_ceiling"),
])
def test_levels_at_the_thresholds(kwargs, level, text):
    got, reasons, _ = period(**kwargs)
    assert got == level and text in reasons[0], reasons


def test_no_rate_is_asked_of_a_node_that_waits():
    level, _, _ = period(cycles=0, state="waiting for the graph")
    assert level == OK
    assert d.force_std(None) is None
    assert d.force_std(type("E", (), {"covariance": [[4e-6, 0], [0, 1e-6]]})()) == \
        pytest.approx(2e-3)


@pytest.mark.ros
def test_ctr_topic_echo_reads_the_diagnostics(make_node, rclpy_context):
    from rclpy.executors import SingleThreadedExecutor

    node = make_node("diagnosed")      # on the session's domain, which the echo inherits
    calls = []

    def snapshot():      # 200 cycles and one missed cycle per period
        calls.append(None)
        return Snapshot("running", 200 * len(calls), None, {"missed": len(calls)})

    publisher = d.NodeDiagnostics(node, snapshot, period=0.2)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    stop = threading.Event()
    thread = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05)
                                              for _ in iter(stop.is_set, True)], daemon=True)
    thread.start()
    try:
        run = subprocess.run([sys.executable, "-m", "ctr_tools.cli", "topic", "echo",
                              "/diagnostics", "--once", "--json", "--timeout", "30"],
                             capture_output=True, text=True, timeout=90)
    finally:
        stop.set()
        thread.join(5)
        executor.shutdown()
    assert run.returncode == 0, run.stderr[-2000:]
    status, = json.loads(run.stdout.splitlines()[0])["status"]
    assert status["name"] == "/diagnosed" and status["hardware_id"] == "ctr"
    values = {v["key"]: v["value"] for v in status["values"]}
    assert int(values["missed"]) > 1 and values["missed_last_period"] == "1"
    assert values["state"] == "running" and int(values["cycles"]) > 200
    assert status["message"] == "1 missed" and publisher.published > 0
