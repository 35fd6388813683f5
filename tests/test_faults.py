"""Faults and bad input on the graph (issue 5, section 5):

- NaN or out-of-range messages are dropped (one warning per node) and change nothing;
- a stale estimate makes the controller hold the last setpoint and resume when it returns;
- killing the estimator or the controller: the simulator holds the joints, the launcher reports
  the death and (with --respawn) restarts it, and the loop resumes without a jump in the
  commanded force; without --respawn the launch ends with exit code 1 naming the node.
"""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from ctr_bringup.inprocess import InProcessGraph
from ctr_bringup.launcher import fresh_domain_id
from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario
from ctr_graph import rowlog, topics, wire
from ctr_interfaces.msg import TaskReference, WrenchEstimate

pytestmark = [pytest.mark.ros, pytest.mark.integration]

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------------ bad messages
class Rogue:
    """Publishes malformed messages on every input of the graph, now and then."""

    def __init__(self, context):
        import rclpy

        self.node = rclpy.create_node("rogue", context=context)
        qos = topics.stream_qos("lockstep")
        self.pubs = {
            "pose": self.node.create_publisher(PoseStamped, topics.TIP_POSE, qos),
            "joints": self.node.create_publisher(JointState, topics.JOINT_STATES, qos),
            "setpoint": self.node.create_publisher(JointState, topics.JOINT_SETPOINT, qos),
            "estimate": self.node.create_publisher(WrenchEstimate, topics.WRENCH_ESTIMATE, qos),
            "reference": self.node.create_publisher(TaskReference, topics.REFERENCE,
                                                    topics.command_qos())}
        self.sent = 0
        self.node.create_timer(0.01, self.send)

    def send(self):
        k = self.sent
        pose = PoseStamped()
        pose.header.frame_id = "world"
        pose.pose.position.x = math.nan
        self.pubs["pose"].publish(pose)
        self.pubs["joints"].publish(JointState(name=["q1", "q2", "q3"],
                                               position=[0.01, math.inf, 0.02]))
        self.pubs["setpoint"].publish(JointState(name=["q1", "q2"] if k % 2 else ["q1", "q2", "q3"],
                                                 position=[0.01, -0.3] if k % 2 else
                                                 [0.01, -0.3, 5.0]))   # short, or q3 out of range
        estimate = WrenchEstimate(method="proposed", force_x=math.nan)
        estimate.header.frame_id = "tube_base"
        self.pubs["estimate"].publish(estimate)
        self.pubs["reference"].publish(TaskReference(desired_force=0.02 if k % 2 else -1.0))
        self.sent += 1


def test_bad_messages_are_dropped_and_change_nothing(tmp_path, rclpy_context, capfd):
    duration = 0.25
    graph = InProcessGraph("case1-soft-a", "lockstep", duration, tmp_path,
                           context=rclpy_context)
    rogue = Rogue(rclpy_context)
    executor = graph.executor()
    executor.add_node(rogue.node)
    try:
        assert graph.run(timeout=120, executor=executor)
        counts = {"simulator": graph.simulator.counts["dropped_setpoints"],
                  "estimator": graph.nodes["estimator"].counts["bad_input"],
                  "controller": graph.nodes["controller"].counts["bad_input"],
                  "references": graph.nodes["controller"].counts["references_refused"]}
    finally:
        graph.close()
        rogue.node.destroy_node()
    assert rogue.sent >= 5
    assert all(count > 0 for count in counts.values()), counts
    offline = run_scenario("case1-soft-a", duration).summary
    summary = graph.summary()
    for key in ("max_force_error", "max_position_error", "rms_force_error", "max_true_force"):
        assert summary[key] == pytest.approx(offline[key], rel=1e-6, abs=1e-12), key
    err = capfd.readouterr().err
    for who, text in (("simulator", "dropped a joint setpoint"), ("estimator", "dropped a"),
                      ("controller", "dropped a")):
        lines = [line for line in err.splitlines() if f"ctr.{who}" in line and text in line]
        assert len(lines) == 1, (who, lines)      # said once, however many came


# ------------------------------------------------------------------------ stale data
def test_stale_estimate_holds_the_joints_then_resumes(tmp_path, rclpy_context):
    """The estimator stops answering (removed from the executor) for 0.3 s of a real-time run."""
    rate = 200.0
    graph = InProcessGraph("case1-soft-a", "realtime", 1.6, tmp_path, context=rclpy_context,
                           overrides={"simulator": {"rate": rate}})
    executor = graph.executor()
    estimator, controller = graph.nodes["estimator"], graph.nodes["controller"]
    sim_time = lambda: graph.simulator.plant.state.time  # noqa: E731
    try:
        assert graph.run(timeout=60, executor=executor, until=lambda: sim_time() >= 0.6)
        executor = graph.executor()
        executor.remove_node(estimator)
        assert graph.run(timeout=60, executor=executor, until=lambda: sim_time() >= 0.9)
        assert controller.holding
        executor = graph.executor()
        assert graph.run(timeout=60, executor=executor)
        assert not controller.holding and controller.counts["holds"] > 0
    finally:
        graph.close()
    truth = rowlog.read_row_log(graph.parameters["simulator"]["truth_log"])
    time_s, phases, log = _phases(graph.parameters["controller"]["status_log"])
    held = [t for t, p in zip(time_s, phases) if p == "hold"]
    assert held and 0.6 <= held[0] <= 0.75 and held[-1] <= 0.95
    # while held, the setpoint does not move and the joints settle where they are
    t = truth["stamp_ns"] * 1e-9
    window = (t >= held[0] + 0.02) & (t <= held[-1])
    for joint in ("q1", "q2"):
        assert np.ptp(truth[f"setpoint_{joint}"][window]) == 0.0
        assert np.ptp(truth[joint][window]) < 1e-9
    # and the loop resumes: contact steps after the hold
    after = [t for t, p in zip(time_s, phases) if t > held[-1]]
    assert len(after) > 0.5 * rate * (1.6 - held[-1] - 0.2)
    assert "contact" in [p for t, p in zip(time_s, phases) if t > held[-1]]


# ------------------------------------------------------------------------ node deaths
class Launch:
    """scripts/launch.py in its own domain, plus a listener for the loop timing."""

    def __init__(self, tmp_path, *extra):
        import rclpy
        from rclpy.context import Context

        from ctr_interfaces.msg import LoopTiming

        self.domain = fresh_domain_id()
        self.run_dir = tmp_path / "run"
        self.stdout = open(tmp_path / "stdout", "w+")
        self.stderr = open(tmp_path / "stderr", "w+")
        self.process = subprocess.Popen(
            [sys.executable, str(ROOT / "scripts" / "launch.py"), "case1-soft-a",
             "--domain-id", str(self.domain), "--run-dir", str(self.run_dir), "--json", *extra],
            stdout=self.stdout, stderr=self.stderr)
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node("fault_watch", context=self.context)
        self.sim_time = -1.0
        self.node.create_subscription(LoopTiming, topics.LOOP_TIMING, self._on_timing,
                                      topics.command_qos())
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_timing(self, msg):
        self.sim_time = wire.from_stamp(msg.header.stamp)

    def wait_sim_time(self, seconds, timeout=90.0):
        """Spin until the run's clock passes ``seconds``; returns the time it read then."""
        deadline = time.monotonic() + timeout
        while self.sim_time < seconds:
            assert self.process.poll() is None, self.log()
            assert time.monotonic() < deadline, f"sim time {self.sim_time}: {self.log()}"
            self.executor.spin_once(timeout_sec=0.05)
        return self.sim_time

    def kill(self, name):
        pid = json.loads((self.run_dir / "pids.json").read_text())[name]
        os.kill(pid, signal.SIGKILL)
        return pid

    def finish(self, timeout=120.0):
        try:
            code = self.process.wait(timeout)
        finally:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
                self.process.wait(30)
            self.executor.shutdown()
            self.node.destroy_node()
            self.context.try_shutdown()
        self.stdout.seek(0)
        text = self.stdout.read()
        return code, (json.loads(text) if text.strip() else None)

    def log(self):
        self.stderr.seek(0)
        return self.stderr.read()[-4000:]


def _first_hold(time_s, phases, after):
    """Times of the first run of consecutive hold steps from ``after`` s on (a loaded machine
    may add short holds of its own, a stalled node's, before or after)."""
    held = []
    for t, phase in zip(time_s, phases):
        if phase == "hold" and t >= after:
            held.append(t)
        elif held:
            break
    return held


def _phases(path):
    """(time s, phase names, columns) of a controller status log."""
    log = rowlog.read_row_log(path)
    return log["stamp_ns"] * 1e-9, list(log["phase"]), log


@pytest.mark.slow
def test_killed_estimator_is_reported_respawned_and_rejoins(tmp_path):
    launch = Launch(tmp_path, "--respawn", "--duration", "12")  # a respawn takes seconds
    killed_after = launch.wait_sim_time(1.0)
    launch.kill("estimator")
    code, report = launch.finish()
    assert code == 0, launch.log()
    assert [d["node"] for d in report["deaths"]] == ["estimator"]
    assert report["deaths"][0]["exit_code"] == -signal.SIGKILL
    assert report["nodes"]["estimator"]["restarts"] == 1
    assert "node 'estimator' died" in launch.log() and "restarting 'estimator'" in launch.log()
    assert report["completed"]
    time_s, phases, log = _phases(launch.run_dir / "controller.0.log")
    held = _first_hold(time_s, phases, killed_after)
    assert held, "the controller did not hold while the estimator was dead"
    resumed = [t for t, p in zip(time_s, phases) if t > held[-1] and p == "contact"]
    assert resumed, "the loop did not resume after the restart"
    truth = rowlog.read_row_log(launch.run_dir / "truth.log")
    t = truth["stamp_ns"] * 1e-9
    window = (t >= held[0] + 0.01) & (t <= held[-1])
    assert np.ptp(truth["setpoint_q1"][window]) == 0.0      # the simulator holds the joints
    assert np.ptp(truth["q1"][window]) < 1e-9
    _no_force_jump(log, time_s, held[-1], report["contact_time"])


@pytest.mark.slow
def test_killed_controller_is_respawned_and_ramps_in(tmp_path):
    launch = Launch(tmp_path, "--respawn", "--duration", "14")  # a respawn takes seconds
    launch.wait_sim_time(1.5)
    launch.kill("controller")
    code, report = launch.finish()
    assert code == 0, launch.log()
    assert [d["node"] for d in report["deaths"]] == ["controller"]
    assert report["nodes"]["controller"]["restarts"] == 1 and report["completed"]
    # the killed controller's log holds its ticks up to its last block
    before_t, _, _ = _phases(launch.run_dir / "controller.0.log")
    assert 1.0 < before_t[-1] <= report["deaths"][0]["at_sim_time"] + 0.1
    after_t, after_phases, after = _phases(launch.run_dir / "controller.1.log")
    died = report["deaths"][0]["at_sim_time"]
    assert after_t[0] > died
    truth = rowlog.read_row_log(launch.run_dir / "truth.log")
    t = truth["stamp_ns"] * 1e-9
    gap = (t > died + 0.1) & (t < after_t[0])
    assert gap.sum() > 100
    assert np.ptp(truth["setpoint_q1"][gap]) == 0.0         # no controller: joints held
    assert np.ptp(truth["q1"][gap]) < 1e-9
    # the new controller starts from the force it finds and ramps to the scenario's reference
    force_then = np.interp(after_t[0], t, truth["true_force"])
    assert after["desired_force"][0] == pytest.approx(after["estimated_force"][0], rel=1e-6)
    assert after["commanded_force"][0] == pytest.approx(force_then, rel=0.05, abs=2e-5)
    assert "started in contact" in launch.log()
    _no_force_jump(after, after_t, after_t[0] - 1e-9, report["contact_time"])
    # it kept the scenario's time base (the first contact of the run, from the launcher): past
    # the ramp the reference is the scenario's trajectory where it would have been

    contact_time = report["contact_time"]
    assert contact_time < 0.5 < died
    ramped = after_t > after_t[0] + 0.25
    expected = [load_scenario("case1-soft-a").reference(t - contact_time).desired_force
                for t in after_t[ramped][:50]]
    assert after["desired_force"][ramped][:50] == pytest.approx(expected, rel=1e-9)


def _no_force_jump(log, time_s, since, contact_time):
    """After ``since``, the commanded force closes the gap the outage opened gradually: no tick
    moves it by more than the tip speed limit allows on this wall (plus a margin), or by more
    than 5 % of that gap (the reference keeps moving while the loop holds, by ~0.5 mN over
    the outages here; a jump would cover it in one tick). Real-time runs see tick-to-tick
    estimation noise of ~10 uN right after a restart, which the 5 % allows."""

    scenario = load_scenario("case1-soft-a")
    mask = (time_s > since) & (time_s < since + 0.3)
    commanded = log["commanded_force"][mask]
    steps = np.abs(np.diff(commanded))
    # the scenario's reference where the loop resumes, against the force it resumes from
    gap = abs(scenario.reference(time_s[mask][0] - contact_time).desired_force - commanded[0])
    limit = max(scenario.safety.tip_speed * 1e-3 * scenario.ke * 3 + 1e-6, 0.05 * gap)
    assert steps.size > 10 and steps.max() < limit, (steps.max(), limit, gap)


@pytest.mark.slow
def test_a_death_ends_the_launch_without_respawn(tmp_path):
    launch = Launch(tmp_path, "--duration", "30")
    launch.wait_sim_time(0.5)
    launch.kill("controller")
    code, report = launch.finish(timeout=60)
    assert code == 1
    assert "node 'controller' died (exit code -9)" in launch.log()
    assert [d["node"] for d in report["deaths"]] == ["controller"]
    assert not report["completed"]
    assert report["nodes"]["simulator"]["exit_code"] == 0     # stopped cleanly
    assert report["nodes"]["estimator"]["exit_code"] == 0


# ------------------------------------------------------------------------ isolation, orphans
def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return status.exists() and "State:\tZ" not in status.read_text()


@pytest.mark.slow
def test_a_second_graph_on_the_domain_is_refused_and_the_first_runs_on(tmp_path):
    """Two launches on one domain would drive each other's robot: the second refuses to start,
    naming the domain, and the first run stays under its force ceiling."""
    (tmp_path / "first").mkdir()
    first = Launch(tmp_path / "first", "--duration", "60")
    first.wait_sim_time(0.3)
    second = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "launch.py"), "case1-hard", "--duration", "1",
         "--domain-id", str(first.domain), "--json"],
        capture_output=True, text=True, timeout=120)
    assert second.returncode == 2, second.stderr[-2000:]
    assert f"ROS_DOMAIN_ID={first.domain} already has a ctr graph" in second.stderr
    assert "Traceback" not in second.stderr
    assert first.process.poll() is None, "the first graph did not run on"
    first.process.send_signal(signal.SIGINT)
    code, report = first.finish()
    assert code == 0 and report["deaths"] == [], first.log()
    assert report["max_true_force"] <= load_scenario("case1-soft-a").safety.force_ceiling


@pytest.mark.slow
def test_killing_the_launcher_ends_its_nodes_and_closes_the_bag(tmp_path):
    bag = tmp_path / "bag"
    launch = Launch(tmp_path, "--duration", "60", "--record", str(bag))
    launch.wait_sim_time(0.5)
    pids = json.loads((launch.run_dir / "pids.json").read_text())
    assert set(pids) == {"simulator", "estimator", "controller", "recorder"}
    launch.process.kill()                                   # SIGKILL: no clean-up of its own
    launch.process.wait(10)
    deadline = time.monotonic() + 30
    while any(_alive(pid) for pid in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [name for name, pid in pids.items() if _alive(pid)] == []
    assert (bag / "metadata.yaml").exists(), "the recorder did not close its bag"
    launch.finish(timeout=5)


def test_the_summary_says_how_long_the_clocks_passes_took():
    """The human summary of a real-time run reads the passes from the timing; lockstep has
    none (ctr_graph.metronome.NO_PASSES) and no such line."""
    from ctr_graph.metronome import NO_PASSES
    from ctr_tools.launch_cli import _human

    timing = {"rate": 999.9, "rate_requested": 1000.0, "latency_p50": 2.5e-4,
              "latency_p99": 4.05e-4, "latency_max": 1.2e-3, "missed_cycles": 3, "late": 0,
              "host_steal_s": 0.02, "pass_mean": 3.8e-4, "pass_p50": 3.65e-4,
              "pass_p99": 7.15e-4, "pass_max": 2.48e-3, "passes_over_period": 17,
              "missed_waiting": 2, "missed_in_slack": 1, "missed_stalled": 2}
    report = {"scenario": "case2-soft", "mode": "realtime", "domain_id": 7, "completed": True,
              "timing": timing, "rate_ok": True, "topics": {}, "deaths": []}
    lines = _human(report).splitlines()
    assert "  passes of the real-time clock: p50 365 us, p99 715 us, max 2.48 ms; 17 longer " \
        "than the period; 2 cycles missed while it waited, 1 behind its slack, 2 lost while the " \
        "host or interrupts held its CPU" in lines
    lockstep = _human({**report, "mode": "lockstep", "timing": {**timing, **NO_PASSES}})
    assert "passes of the real-time clock" not in lockstep


def test_rate_ok_says_when_a_run_missed_its_rate():
    from ctr_bringup.supervision import rate_ok

    timing = {"ticks": 20000, "rate": 1000.0, "rate_requested": 1000.0, "missed_cycles": 0,
              "lockstep_timeouts": 0}
    assert rate_ok(timing, "realtime") is True
    assert rate_ok({**timing, "rate": 880.0}, "realtime") is False      # two graphs at once
    assert rate_ok({**timing, "missed_cycles": 5571}, "realtime") is False
    assert rate_ok({**timing, "lockstep_timeouts": 1}, "lockstep") is False
    assert rate_ok(None, "realtime") is None
