"""Benchmark of the ROS node graph (``scripts/bench`` collects :func:`run`).

- The real-time graph as ``ctr launch`` runs it (three processes, 1 kHz, SCHED_FIFO when
  allowed) for 20 s (3 s with ``quick``): rate, loop latency (a tick's measurements out -> the
  setpoint answering it back at the simulator), missed and late cycles, and the CPU time each
  node spends per tick.
- The baseline, measured here in this process: the same per-tick work without ROS (plant,
  estimate and control law, as ``ctr sim run`` does it) -> how much of the nodes' CPU time is
  the middleware's; and the same work called by a 1 kHz metronome that sleeps or spins between
  calls -> what an idle CPU costs the call after it (``graph_compute_sleep_over_spin_ratio``).
- What one middleware hop costs: a ping-pong between two processes with the graph's QoS and
  message (latency of one hop; CPU time of one publish plus one take, executor included).
- The same loop with the estimator and the controller composed in one process (``--compose``).
- Case 2 (``case2-soft``: q3 moves) the same way, with the recorder on: rate, p99, missed.
- The loop composed in one process (``--compose loop``), case 1 and case 2 for 60 s each (3 s
  with ``quick``) with the recorder on: rate, p50/p99/max latency, missed cycles, the loop
  process's CPU time per tick (its metronome spins: a whole CPU), the mean time of one pass
  and that over the baseline measured around it (the code's cost, whatever the host's speed),
  the passes' p99 and maximum and how many took longer than the period, and whether the bag
  got every message.
- What this host itself costs a loop of that mean pass: the loop's spinning 1 kHz metronome,
  at the loop's priority, calling the same pure-Python arithmetic every tick for as long as
  the composed case-2 pass took on average (60 s; 3 s with ``quick``): its missed cycles
  against the loop's tell the host's share from the share of the pass's own spread.
- The lockstep graph: ticks per second of wall time, and how closely it reproduces
  ``ctr sim run`` (relative difference of the max force error).
"""
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = "case1-soft-a"


#: Case 2 (q3 moves, the estimator follows the exposed length), recorded as a user would.
CASE2_SCENARIO = "case2-soft"


def _launch(mode, duration, run_dir, scenario=SCENARIO, *extra):
    from ctr_bringup.parameters import fresh_domain_id

    argv = [sys.executable, "-m", "ctr_tools.launch_cli", scenario, f"--{mode}",
            "--duration", str(duration), "--json", "--domain-id", str(fresh_domain_id()),
            "--run-dir", str(run_dir), *extra]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=120 + 20 * duration)
    if run.returncode != 0:
        raise RuntimeError(f"ctr launch failed ({run.returncode}): {run.stderr[-2000:]}")
    return json.loads(run.stdout)


def _node_cpu(run_dir, ticks):
    figures = {}
    for name in ("simulator", "estimator", "controller"):
        stats = json.loads((Path(run_dir) / f"{name}.json").read_text())
        figures[f"graph_cpu_{name}_us_per_tick"] = stats["cpu_time_running_s"] / ticks * 1e6
    return figures


def _composed_figures(timing, run_dir):
    """The loop with the estimator and the controller in one process (``--compose``)."""
    stats = {name: json.loads((Path(run_dir) / f"{name}.json").read_text())
             for name in ("simulator", "estimator")}   # the composed process's CPU is in both
    ticks = timing["ticks"]
    return {"graph_composed_rate_hz": timing["rate"],
            "graph_composed_latency_p50_ms": timing["latency_p50"] * 1e3,
            "graph_composed_latency_p99_ms": timing["latency_p99"] * 1e3,
            "graph_composed_missed_cycles": timing["missed_cycles"],
            "graph_composed_cpu_us_per_tick": sum(
                s["cpu_time_running_s"] for s in stats.values()) / ticks * 1e6}


#: s of each composed-loop run: the real-time goal is 0 missed cycles over a minute, recorded.
LOOP_DURATION = 60.0


def _loop_figures(name, scenario, duration, tmp, quick):
    """The loop composed in one process (``--compose loop``), recorded, as ``graph_loop_*``;
    with the back-to-back baseline measured right before and right after it (this host's speed
    drifts within minutes: the scenario's plant, estimate and control law back to back) and the
    mean pass over that baseline."""
    ticks = 300 if quick else 2000
    before = _compute_baseline(ticks, scenario)
    report = _launch("realtime", duration, tmp / f"loop-{name}", scenario, "--compose", "loop",
                     "--record", str(tmp / f"loop-{name}-bag"))
    baseline = 0.5 * (before + _compute_baseline(ticks, scenario))
    timing = report["timing"]
    stats = json.loads((tmp / f"loop-{name}" / "simulator.json").read_text())
    per_tick = [entry for entry in report["topics"].values() if entry["published"] is not None]
    prefix = f"graph_loop_{name}_"
    return {prefix + "rate_hz": timing["rate"],
            prefix + "latency_p50_ms": timing["latency_p50"] * 1e3,
            prefix + "latency_p99_ms": timing["latency_p99"] * 1e3,
            prefix + "latency_max_ms": timing["latency_max"] * 1e3,
            prefix + "missed_cycles": timing["missed_cycles"],
            prefix + "late_cycles": timing["late"],
            prefix + "ticks": timing["ticks"],
            prefix + "cpu_us_per_tick": stats["cpu_time_running_s"] / timing["ticks"] * 1e6,
            prefix + "pass_us": timing["pass_mean"] * 1e6,
            prefix + "pass_p99_us": timing["pass_p99"] * 1e6,
            prefix + "pass_max_ms": timing["pass_max"] * 1e3,
            prefix + "passes_over_period": timing["passes_over_period"],
            prefix + "missed_waiting": timing["missed_waiting"],
            prefix + "missed_in_slack": timing["missed_in_slack"],
            prefix + "missed_stalled": timing["missed_stalled"],
            prefix + "baseline_us": baseline,
            prefix + "pass_over_baseline": timing["pass_mean"] * 1e6 / baseline,
            prefix + "host_steal_ms": None if timing["host_steal_s"] is None else
            timing["host_steal_s"] * 1e3,
            prefix + "messages_not_recorded": sum(entry["published"] - (entry["recorded"] or 0)
                                                  for entry in per_tick)}


def _loop_step(name=SCENARIO):
    """One tick of plant + estimator + controller of scenario ``name`` in this process (no
    ROS), as a call."""
    from ctr_controller.scenario import load_scenario
    from ctr_sim.robot import world_to_base

    scenario = load_scenario(name)
    plant, estimator = scenario.make_plant(), scenario.make_estimator()
    controller = scenario.make_controller(scenario.make_estimator())

    def step():
        state = plant.state
        tip_base = world_to_base(state.joints, state.tracked_tip)
        estimate = estimator.estimate(tip_base, state.joints[2])
        plant.step(controller.step(state.time, state.joints, state.tracked_tip,
                                   estimate=estimate, tracked_time=state.tracked_time).setpoint)
    return step


def _compute_baseline(ticks, scenario=SCENARIO):
    """CPU time per tick of plant + estimator + controller, back to back."""
    step = _loop_step(scenario)
    for k in range(ticks + 100):
        if k == 100:
            started = time.process_time()
        step()
    return (time.process_time() - started) / ticks * 1e6


def _paced_compute(ticks, blocks=10):
    """Mean wall time in us of the same tick called by a 1 kHz metronome
    (``ctr_graph.metronome``) that sleeps, and one that spins, between calls: what an idle CPU
    costs the call after it. The two take turns in ``blocks`` blocks of ``ticks / blocks``
    calls, so that a host whose speed drifts slows both alike."""
    import threading

    from ctr_graph.metronome import Metronome

    step = _loop_step()
    for _ in range(100):
        step()
    busy = {"sleep": 0.0, "spin": 0.0}
    for _ in range(blocks):
        for wait in busy:
            done = threading.Event()
            calls = [0]

            def tick():
                step()
                calls[0] += 1
                if calls[0] == ticks // blocks:
                    done.set()

            metronome = Metronome(1e-3, tick, threading.Lock(), time.perf_counter(), wait)
            done.wait(60.0)
            metronome.stop()
            busy[wait] += metronome.mean_call / blocks
    return {wait: mean * 1e6 for wait, mean in busy.items()}


@contextlib.contextmanager
def _at_priority(priority):
    """This thread (and the threads it starts) at SCHED_FIFO ``priority`` (0: as it is)."""
    from ctr_graph import runtime

    runtime.set_realtime_priority(priority)
    try:
        yield
    finally:
        if priority:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def _fixed_work(pass_seconds, duration, priority):
    """(missed cycles, of which stalled, mean call s) of a spinning 1 kHz metronome whose calls
    all do the same pure-Python arithmetic, ``pass_seconds`` long, for ``duration`` s at
    ``priority``: what this host leaves of a period's work that never changes."""
    import threading
    import timeit

    from ctr_graph.metronome import Metronome

    def work(count):
        total = 0.0
        for i in range(count):
            total += i * 0.5
        return total

    probe = 100_000
    work(probe)     # the interpreter specialises the loop first
    per_iteration = min(timeit.repeat(lambda: work(probe), number=1, repeat=5)) / probe
    count = max(1, int(pass_seconds / per_iteration))
    with _at_priority(priority):
        metronome = Metronome(1e-3, lambda: work(count), threading.Lock(), time.perf_counter(),
                              "spin")
        time.sleep(duration)
        metronome.stop()
    return metronome.overruns, metronome.missed_stalled, metronome.mean_call


_PONG = """
import os, sys, rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from ctr_graph import runtime, topics, wire
priority = int(sys.argv[1])
runtime.set_realtime_priority(priority)
rclpy.init()
node = rclpy.create_node("bench_pong")
qos = topics.stream_qos("realtime")
pub = node.create_publisher(JointState, "/bench/pong", qos)
node.create_subscription(JointState, "/bench/ping", pub.publish, qos, raw=True)
executor = EventsExecutor()
executor.add_node(node)
while rclpy.ok():
    executor.spin_once(timeout_sec=0.1)
"""


def _hop(rounds, priority):
    """(one-way latency p50 s, CPU s per round on the ping side: one publish, one take)."""
    import numpy as np
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    from ctr_bringup.parameters import fresh_domain_id
    from ctr_graph import topics, wire

    domain = fresh_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    pong = subprocess.Popen([sys.executable, "-c", _PONG, str(priority)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        with _at_priority(priority):
            node = rclpy.create_node("bench_ping", context=context)
            qos = topics.stream_qos("realtime")
            pub = node.create_publisher(JointState, "/bench/ping", qos)
            answered = []
            node.create_subscription(JointState, "/bench/pong", answered.append, qos, raw=True)
            executor = EventsExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + 30
            while (pub.get_subscription_count() == 0 or node.count_publishers("/bench/pong") == 0) \
                    and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            payload = wire.joint_state_layout().pack(0, 0, 0.01, -0.3, 0.02)
            trips = []
            cpu = time.process_time()
            for _ in range(rounds):
                before, sent = len(answered), time.perf_counter()
                pub.publish(payload)
                while len(answered) == before and time.perf_counter() - sent < 0.05:
                    executor.spin_once(timeout_sec=0.01)
                if len(answered) > before:
                    trips.append(time.perf_counter() - sent)
                time.sleep(5e-4)
            cpu = (time.process_time() - cpu) / rounds
            executor.shutdown()
            node.destroy_node()
    finally:
        context.try_shutdown()
        pong.terminate()
        pong.wait(10)
    # one hop = half a round trip; the ping side publishes one and takes one message per round
    return float(np.percentile(trips, 50)) / 2, cpu


def run(quick=False):
    """Figures of the graph benchmark (SI units in the names)."""
    from ctr_bringup.supervision import DEFAULT_RT_PRIORITY
    from ctr_graph.runtime import realtime_priority_allowed

    duration = 3.0 if quick else 20.0
    priority = DEFAULT_RT_PRIORITY if realtime_priority_allowed(DEFAULT_RT_PRIORITY) else 0
    figures = {}
    with tempfile.TemporaryDirectory(prefix="ctr-graph-bench-") as tmp:
        report = _launch("realtime", duration, Path(tmp) / "realtime")
        timing = report["timing"]
        figures.update({
            "graph_rate_hz": timing["rate"],
            "graph_latency_p50_ms": timing["latency_p50"] * 1e3,
            "graph_latency_p99_ms": timing["latency_p99"] * 1e3,
            "graph_latency_max_ms": timing["latency_max"] * 1e3,
            "graph_missed_cycles": timing["missed_cycles"],
            "graph_missed_unanswered": timing["missed_unanswered"],
            "graph_missed_overrun": timing["missed_overrun"],
            "graph_late_cycles": timing["late"],
            "graph_ticks": timing["ticks"], "graph_duration_s": duration,
            "graph_rt_priority": report["rt_priority"],
            "graph_max_force_error_N": report.get("max_force_error"),
            "graph_max_position_error_m": report.get("max_position_error")})
        figures.update(_node_cpu(Path(tmp) / "realtime", timing["ticks"]))
        composed = _launch("realtime", duration, Path(tmp) / "composed", SCENARIO, "--compose")
        figures.update(_composed_figures(composed["timing"], Path(tmp) / "composed"))
        case2 = _launch("realtime", duration, Path(tmp) / "case2", CASE2_SCENARIO,
                        "--record", str(Path(tmp) / "case2-bag"))["timing"]
        figures.update({"graph_case2_rate_hz": case2["rate"],
                        "graph_case2_latency_p99_ms": case2["latency_p99"] * 1e3,
                        "graph_case2_missed_cycles": case2["missed_cycles"]})
        for name, scenario in (("case1", SCENARIO), ("case2", CASE2_SCENARIO)):
            figures.update(_loop_figures(name, scenario, 3.0 if quick else LOOP_DURATION,
                                         Path(tmp), quick))
        # right after the loop it is set against: the host's speed drifts within minutes
        missed, stalled, mean_call = _fixed_work(figures["graph_loop_case2_pass_us"] * 1e-6,
                                                 3.0 if quick else LOOP_DURATION, priority)
        figures["graph_fixed_work_missed_cycles"] = missed
        figures["graph_fixed_work_missed_stalled"] = stalled
        figures["graph_fixed_work_pass_us"] = mean_call * 1e6
        lockstep_duration = 0.3 if quick else 0.6   # past first contact + settle
        started = time.perf_counter()
        lockstep = _launch("lockstep", lockstep_duration, Path(tmp) / "lockstep")
        lockstep_timing = lockstep["timing"]
    from ctr_controller.closed_loop import run_scenario

    offline = run_scenario(SCENARIO, lockstep_duration).summary
    figures["graph_lockstep_rate_hz"] = lockstep_timing["rate"]
    figures["graph_lockstep_timeouts"] = lockstep_timing["lockstep_timeouts"]
    figures["graph_lockstep_wall_s"] = time.perf_counter() - started
    figures["graph_lockstep_max_force_error_rel_diff"] = \
        abs(lockstep["max_force_error"] - offline["max_force_error"]) / offline["max_force_error"]
    baseline = _compute_baseline(300 if quick else 2000)
    figures["graph_compute_baseline_us_per_tick"] = baseline
    for wait, mean in _paced_compute(600 if quick else 6000).items():
        figures[f"graph_compute_after_{wait}_us_per_tick"] = mean
    figures["graph_compute_sleep_over_spin_ratio"] = \
        figures["graph_compute_after_sleep_us_per_tick"] / \
        figures["graph_compute_after_spin_us_per_tick"]
    total = sum(figures[f"graph_cpu_{n}_us_per_tick"]
                for n in ("simulator", "estimator", "controller"))
    figures["graph_cpu_total_us_per_tick"] = total
    figures["graph_cpu_over_compute_ratio"] = total / baseline
    hop, cpu = _hop(300 if quick else 2000, priority)
    figures["graph_dds_hop_latency_us"] = hop * 1e6
    figures["graph_dds_cpu_per_publish_and_take_us"] = cpu * 1e6
    return figures


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
