"""Run the node graph on a scenario: simulator, estimator and controller as separate processes.

``scripts/launch.py SCENARIO`` and ``ctr launch SCENARIO`` turn the scenario (a shipped name or a
YAML path) into per-node parameter files, start the three nodes in a ROS domain of their own
(a fresh one unless ``--domain-id`` is given), forward their logs prefixed with the node name,
and stop them all when the run's duration ends, on Ctrl-C, or when any of them dies (exit code
1, naming the node; with ``--respawn`` a dead estimator or controller is restarted instead and
the loop resumes). ``--record DIR`` records every topic of the graph into a rosbag2 (MCAP)
directory with ``ctr bag record``.

At the end it prints the tracking-error summary of ``ctr sim run`` (from the simulator's log of
the evaluation-only truth joined with the controller's log of its references: nothing listens at
the control rate but the nodes themselves; a killed node loses at most its last 0.25 s), the
loop timing measured by the simulator, and the
messages published (and recorded) per topic; with ``--json`` as one JSON object.

Modes: ``--realtime`` (default) ticks at the scenario's rate on wall time, with the nodes at
real-time scheduling priority when the system allows it (``--rt-priority``); ``--lockstep``
advances the simulation only when the controller has answered each tick, which reproduces
``ctr sim run`` exactly.
"""
import argparse
import math
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ctr_sim import topics
from ctr_sim.cli_util import InputError, add_json_flag, emit

STOP_TIMEOUT = 5.0       # s for a node to exit after SIGINT before SIGTERM / SIGKILL
RECORDER_STOP_TIMEOUT = 30.0
IN_FLIGHT = 0.5          # s for the last messages to arrive after the simulator finished
STARTUP_TIMEOUT = 60.0   # s for the graph to connect and the first tick to arrive
MAX_RESTARTS = 5
DEFAULT_RT_PRIORITY = 20
NODE_EXECUTABLES = {"simulator": ("ctr_simulator", "ctr_sim.simulator_node"),
                    "estimator": ("ctr_estimator", "ctr_estimator.estimator_node"),
                    "controller": ("ctr_controller", "ctr_controller.controller_node")}
#: Every topic the graph publishes (recorded with --record), plus the user's reference.
GRAPH_TOPICS = (topics.JOINT_STATES, topics.TIP_POSE, topics.TRUE_WRENCH, topics.TRUE_TIP_POSE,
                topics.CLOCK, topics.TUBE_SHAPE, topics.LOOP_TIMING, topics.WRENCH_ESTIMATE,
                topics.ESTIMATED_WRENCH, topics.TIP_DEFLECTION, topics.JOINT_SETPOINT,
                topics.CONTROLLER_STATUS, topics.REFERENCE, "/rosout")


def add_arguments(parser):
    """The command line of ``ctr launch`` / ``scripts/launch.py``."""
    parser.add_argument("scenario", help="shipped scenario name (ctr sim list) or YAML path")
    parser.add_argument("--record", metavar="DIR", default=None,
                        help="record every graph topic into this new rosbag2 (MCAP) directory")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated time to run in s (default: the scenario's)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--realtime", dest="mode", action="store_const", const="realtime",
                      help="tick on wall time at the scenario's rate (default)")
    mode.add_argument("--lockstep", dest="mode", action="store_const", const="lockstep",
                      help="tick when the controller has answered: deterministic, = ctr sim run")
    parser.set_defaults(mode="realtime")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="ROS domain (0-232; default: a fresh one, printed at start)")
    parser.add_argument("--respawn", action="store_true",
                        help="restart a dead estimator or controller instead of stopping "
                             f"(at most {MAX_RESTARTS} times each)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P",
                        help="SCHED_FIFO priority of the nodes, 0: normal scheduling (default: "
                             f"{DEFAULT_RT_PRIORITY} in real-time mode when allowed, else 0)")
    parser.add_argument("--run-dir", default=None, metavar="DIR",
                        help="keep the parameter files, node statistics and scenario here "
                             "(default: a temporary directory, removed at the end)")
    add_json_flag(parser)


# ------------------------------------------------------------------------------ set-up
def fresh_domain_id(rng=random):
    """A ROS domain in [101, 232] that no local DDS participant uses (its port is free)."""
    candidates = list(range(101, 233))
    rng.shuffle(candidates)
    for domain in candidates:
        port = 7410 + 250 * domain  # Fast DDS / RTPS unicast discovery port of participant 0
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(("0.0.0.0", port))
            except OSError:
                continue
        return domain
    raise InputError("--domain-id: no free ROS domain in [101, 232]; give one")


def rt_priority_allowed(priority):
    """True when this process may switch a thread to SCHED_FIFO at ``priority``."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    result = []

    def probe():  # on a thread of its own: the main thread's policy stays as it is
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            result.append(True)
        except (OSError, ValueError):
            result.append(False)

    thread = threading.Thread(target=probe)
    thread.start()
    thread.join()
    return result[0]


def _dump_yaml(path, data):
    import yaml

    with open(path, "w", encoding="utf-8") as stream:
        yaml.safe_dump(data, stream, sort_keys=False)


def node_parameters(scenario, mode, duration, run_dir, recording, monitored=True):
    """Per-node ROS parameters for ``scenario`` (and the files they point to, in ``run_dir``).

    ``recording``: a recorder subscribes to every topic; ``monitored``: the launcher's monitor
    listens to the loop timing. The simulator starts when all these subscriptions are there.
    Returns {node name: parameter dict}. The simulator gets the plant physics, the estimator the
    PRB file and method, the controller the scenario itself (written out with absolute paths).
    """
    from ctr_estimator.prb_io import save_prb

    run_dir = Path(run_dir)
    tube_file = run_dir / "tube.yaml"
    _dump_yaml(tube_file, scenario.tube.to_dict())
    prb_file = scenario.prb_file
    if prb_file is None:  # fitted on load: save it so both nodes use the same model
        prb_file = run_dir / "prb.yaml"
        save_prb(prb_file, scenario.prb_model(progress=True))
    data = scenario.to_dict()
    data["prb"]["file"] = str(Path(prb_file).resolve())
    scenario_file = run_dir / "scenario.yaml"
    _dump_yaml(scenario_file, data)

    lockstep = mode == "lockstep"
    extra = 1 if recording else 0
    subscriptions = {
        topics.JOINT_STATES: 2 + extra, topics.TIP_POSE: 2 + extra,
        topics.TRUE_WRENCH: extra, topics.TRUE_TIP_POSE: extra,
        topics.CLOCK: extra + (2 if lockstep else 0),   # use_sim_time nodes listen to /clock
        topics.TUBE_SHAPE: extra, topics.LOOP_TIMING: int(monitored) + extra,
        topics.WRENCH_ESTIMATE: 1 + extra, topics.ESTIMATED_WRENCH: extra,
        topics.TIP_DEFLECTION: extra, topics.JOINT_SETPOINT: 1 + extra,
        topics.CONTROLLER_STATUS: extra}
    publishers = {topics.JOINT_SETPOINT: 1, topics.WRENCH_ESTIMATE: 1,
                  topics.CONTROLLER_STATUS: 1}
    limits = [float(v) for v in scenario.joint_limits.ravel()]
    simulator = {
        "tube_file": str(tube_file), "wall_x": float(scenario.wall_x), "ke": float(scenario.ke),
        "initial_joints": [float(v) for v in scenario.initial_joints],
        "servo_time_constant": float(scenario.servo_time_constant), "joint_limits": limits,
        "tracker_noise": float(scenario.tracker_noise),
        "tracker_angle_noise": float(scenario.tracker_angle_noise),
        "tracker_latency": float(scenario.tracker_latency), "seed": int(scenario.seed),
        "rate": float(scenario.rate), "mode": mode, "duration": float(duration),
        "required_subscriptions": [f"{t}={n}" for t, n in subscriptions.items() if n > 0],
        "required_publishers": [f"{t}={n}" for t, n in publishers.items()],
        "stats_file": str(run_dir / "simulator.json"),
        "truth_log": str(run_dir / "truth.log")}
    estimator = {
        "prb_file": str(Path(prb_file).resolve()), "method": scenario.estimator_method,
        "eta": float(scenario.eta), "mode": mode,
        "warmup_q3": float(scenario.initial_joints[2]), "use_sim_time": lockstep,
        "stats_file": str(run_dir / "estimator.json")}
    controller = {
        "scenario": str(scenario_file), "mode": mode,
        "stale_timeout": 0.05 + float(scenario.tracker_latency), "use_sim_time": lockstep,
        "stats_file": str(run_dir / "controller.json"),
        "status_log": str(run_dir / "controller.0.log")}
    return {"simulator": simulator, "estimator": estimator, "controller": controller}


def write_parameter_files(parameters, run_dir):
    """One ROS params YAML per node; returns {node: path}."""
    paths = {}
    for name, values in parameters.items():
        path = Path(run_dir) / f"{name}.params.yaml"
        _dump_yaml(path, {f"{topics.NAMESPACE}/{name}": {"ros__parameters": values}})
        paths[name] = path
    return paths


def node_command(name, params_file, extra_parameters=()):
    """argv that starts node ``name`` with its parameter file (the venv's console script)."""
    script, module = NODE_EXECUTABLES[name]
    executable = Path(sys.executable).parent / script
    argv = [str(executable)] if executable.exists() else [sys.executable, "-m", module]
    argv += ["--ros-args", "--params-file", str(params_file)]
    for key, value in extra_parameters:
        argv += ["-p", f"{key}:={value}"]
    return argv


# ------------------------------------------------------------------------------ processes
class Output:
    """Serialised log lines on stderr, each prefixed with the process it came from."""

    def __init__(self):
        self.lock = threading.Lock()

    def line(self, who, text):
        with self.lock:
            print(f"[{who}] {text}", file=sys.stderr, flush=True)

    def forward(self, who, stream):
        def pump():
            for raw in iter(stream.readline, b""):
                self.line(who, raw.decode(errors="replace").rstrip())
            stream.close()
        thread = threading.Thread(target=pump, daemon=True, name=f"log-{who}")
        thread.start()
        return thread


class Process:
    """One child process of the launch (a node or the recorder)."""

    def __init__(self, name, argv, env, output):
        self.name, self.argv, self.env, self.output = name, argv, env, output
        self.popen = None
        self.restarts = 0
        self.stopping = False
        self.log_thread = None

    def start(self, argv=None):
        self.stopping = False
        self.popen = subprocess.Popen(argv or self.argv, env=self.env, stdin=subprocess.DEVNULL,
                                      stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      start_new_session=True)  # Ctrl-C reaches the launcher only
        self.log_thread = self.output.forward(self.name, self.popen.stdout)

    def poll(self):
        return None if self.popen is None else self.popen.poll()

    def stop(self, timeout=STOP_TIMEOUT):
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
        self.stopping = True
        if self.popen is None:
            return None
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0),
                          (signal.SIGKILL, 5.0)):
            if self.popen.poll() is not None:
                break
            try:
                self.popen.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(wait)
            except subprocess.TimeoutExpired:
                if sig != signal.SIGKILL:
                    self.output.line("launch", f"{self.name} did not stop on {sig.name}")
        if self.log_thread is not None:
            self.log_thread.join(2.0)
        return self.popen.returncode


# ------------------------------------------------------------------------------ monitoring
class Monitor:
    """The launcher's own hidden node: loop timing (10 Hz) and the first contact (latched).

    Nothing at the control rate: the evaluation comes from the nodes' logs after the run
    (:func:`evaluation_series`), so the launcher adds no load to the loop.
    """

    def __init__(self, domain_id):
        from builtin_interfaces.msg import Time

        from ctr_interfaces.msg import LoopTiming

        from .ros_tools.graph import CliSession, Tap

        self.session = CliSession("launch", domain_id).__enter__()
        self.node = self.session.node
        self.contact_time = None
        self.last_tick = None
        self.last_timing = None
        self.tap = Tap(self.node)
        self.tap.add(topics.LOOP_TIMING, LoopTiming, topics.command_qos(), self._on_timing)
        self.tap.add(topics.CONTACT_TIME, Time, topics.latched_qos(), self._on_contact)
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True, name="monitor")
        self.thread.start()

    def _on_timing(self, msg, _info):
        self.last_timing = msg
        self.last_tick = topics.from_stamp(msg.header.stamp)

    def _on_contact(self, msg, _info):
        if self.contact_time is None:
            self.contact_time = topics.from_stamp(msg)

    def _spin(self):
        while not self.stop_event.is_set():
            self.tap.spin_once(0.05)

    def close(self):
        self.stop_event.set()
        self.thread.join(2.0)
        self.session.__exit__(None, None, None)


def read_status_logs(status_files):
    """The controller's status log rows by tick (later incarnations and statuses win):
    {stamp ns: (desired force, estimated force, commanded force, desired position, phase,
    active limits, k_e estimate, architecture)}."""
    rows = {}
    for path in status_files:
        if not Path(path).exists():
            continue
        log, meta = topics.read_row_log(path)
        phases, limits, architectures = meta["phases"], meta["limits"], meta["architectures"]
        for i, stamp in enumerate(log["stamp_ns"].astype("int64")):
            bits = int(log["limits"][i])
            rows[int(stamp)] = (log["desired_force"][i], log["estimated_force"][i],
                                log["commanded_force"][i], log["desired_position"][i],
                                phases[int(log["phase"][i])],
                                [name for k, name in enumerate(limits) if bits >> k & 1],
                                log["ke_estimate"][i], architectures[int(log["architecture"][i])])
    return rows


def evaluation_series(truth_file, status_files, contact_time=None):
    """Time series (``closed_loop.COLUMNS`` names) on the ticks that have both the simulator's
    truth and a controller status, with the active limits per row.

    ``contact_time``: the first contact as the controller announced it (``/ctr/contact_time``);
    default: the first status in contact in the logs (wrong when the first controller was
    killed before its log was written). Returns (series, limits, contact_time, architecture,
    final k_e estimate), or None without data.
    """
    import numpy as np

    if not Path(truth_file).exists():
        return None
    truth, _ = topics.read_row_log(truth_file)
    rows = read_status_logs(status_files)
    index = {int(stamp): i for i, stamp in enumerate(truth["stamp_ns"].astype(np.int64))}
    keys = sorted(k for k in rows if k in index)
    if not keys:
        return None
    at = np.array([index[k] for k in keys])
    column = lambda i: np.array([rows[k][i] for k in keys], dtype=float)  # noqa: E731
    series = {"time_s": np.array(keys, dtype=float) * 1e-9, "desired_force_N": column(0),
              "true_force_N": truth["true_force"][at], "estimated_force_N": column(1),
              "commanded_force_N": column(2), "desired_position_m": column(3),
              "position_m": truth["true_tip_y"][at],
              "plant_in_contact": truth["plant_in_contact"][at]}
    if contact_time is None:
        contact = [k for k in keys if rows[k][4] == "contact"]
        contact_time = contact[0] * 1e-9 if contact else None
    last = rows[keys[-1]]
    return series, [rows[k][5] for k in keys], contact_time, last[7], last[6]


def tracking_summary(evaluation, scenario, mode, duration):
    """The ``ctr sim run`` summary of an :func:`evaluation_series` (None without data)."""
    from .closed_loop import summarize

    if evaluation is None:
        return None
    series, limits, contact_time, architecture, ke_final = evaluation
    summary = summarize(series, limits, contact_time, scenario.settle_time)
    summary.update({
        "scenario": scenario.name, "architecture": architecture,
        "working_mode": scenario.working_mode, "estimator": scenario.estimator_method,
        "ke_true": scenario.ke, "ke_known": scenario.ke_guess is None,
        "ke_initial": scenario.ke if scenario.ke_guess is None else scenario.ke_guess,
        "ke_final_estimate": float(ke_final), "duration": duration, "rate": scenario.rate,
        "steps": int(series["time_s"].size), "mode": mode})
    return summary


# ------------------------------------------------------------------------------ the launch
class Launch:
    """The processes of one run and the policy that ends it."""

    def __init__(self, args, scenario, run_dir, output):
        self.args, self.scenario, self.run_dir, self.output = args, scenario, Path(run_dir), output
        self.duration = scenario.duration if args.duration is None else float(args.duration)
        self.domain_id = args.domain_id if args.domain_id is not None else fresh_domain_id()
        priority = args.rt_priority
        if priority is None:
            priority = DEFAULT_RT_PRIORITY if args.mode == "realtime" and \
                rt_priority_allowed(DEFAULT_RT_PRIORITY) else 0
        elif priority > 0 and not rt_priority_allowed(priority):
            raise InputError(f"--rt-priority: this system does not allow SCHED_FIFO priority "
                             f"{priority} (run with 0)")
        self.rt_priority = priority
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id), PYTHONUNBUFFERED="1",
                        RCUTILS_COLORIZED_OUTPUT="0",
                        RCUTILS_CONSOLE_OUTPUT_FORMAT="[{severity}] [{time}] {message}",
                        CTR_RT_PRIORITY=str(priority))
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        parameters = node_parameters(scenario, args.mode, self.duration, run_dir,
                                     args.record is not None)
        self.stats_files = {name: [Path(p["stats_file"])] for name, p in parameters.items()}
        self.truth_file = Path(parameters["simulator"]["truth_log"])
        self.status_files = [Path(parameters["controller"]["status_log"])]
        files = write_parameter_files(parameters, run_dir)
        self.nodes = {name: Process(name, node_command(name, files[name]), self.env, output)
                      for name in topics.NODE_NAMES}
        self.recorder = None
        if args.record is not None:
            argv = [str(Path(sys.executable).parent / "ctr"), "bag", "record", args.record,
                    *GRAPH_TOPICS, "--domain-id", str(self.domain_id)]
            if priority > 0:   # below the nodes, above everything else: it must keep up
                argv += ["--rt-priority", str(max(1, priority - 10))]
            recorder_env = dict(self.env, CTR_RT_PRIORITY="0")
            self.recorder = Process("recorder", argv, recorder_env, output)
        self.monitor = None
        self.deaths = []
        self.interrupted = False

    def say(self, text):
        self.output.line("launch", text)

    def run(self):
        """Start, supervise, stop; returns the exit code."""
        started = time.monotonic()
        self.monitor = Monitor(self.domain_id)
        previous = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT,
                                                                          signal.SIGTERM)}
        code = 0
        try:
            if self.recorder is not None:
                self.recorder.start()
            for process in self.nodes.values():
                process.start()
            self._write_pids()
            self.say(f"ROS_DOMAIN_ID={self.domain_id}: {self.scenario.name}, {self.args.mode}, "
                     f"{self.duration:g} s; SCHED_FIFO priority {self.rt_priority or 'off'}; "
                     f"inspect with: ctr topic list --domain-id {self.domain_id}")
            code = self._supervise(started)
        finally:
            self._stop_all()
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.monitor.close()
        self.wall_time = time.monotonic() - started
        return code

    def _write_pids(self):
        """run_dir/pids.json: {process name: pid} of what runs now (for tools and tests)."""
        import json

        processes = [*self.nodes.values(), self.recorder]
        pids = {p.name: p.popen.pid for p in processes if p is not None and p.popen is not None}
        (self.run_dir / "pids.json").write_text(json.dumps(pids))

    def _on_signal(self, signum, _frame):
        self.interrupted = True

    def _supervise(self, started):
        simulator = self.nodes["simulator"]
        while True:
            if self.interrupted:
                self.say("stopping (signal)")
                return 0
            if self.monitor.last_tick is None and time.monotonic() - started > STARTUP_TIMEOUT:
                self.say(f"no tick from the simulator within {STARTUP_TIMEOUT:g} s: the graph "
                         "did not connect")
                return 1
            code = simulator.poll()
            if code == 0:
                time.sleep(IN_FLIGHT)     # the last status and truth are still on their way
                self.say(f"run complete: {self.duration:g} s simulated")
                return 0
            for process in [*self.nodes.values(), self.recorder]:
                if process is None or process.poll() is None:
                    continue
                code = process.poll()
                self.deaths.append({"node": process.name, "exit_code": code,
                                    "at_sim_time": self.monitor.last_tick})
                self.say(f"node '{process.name}' died (exit code {code})")
                if self.args.respawn and process.name in ("estimator", "controller") and \
                        process.restarts < MAX_RESTARTS:
                    self._respawn(process)
                    continue
                return 1
            time.sleep(0.05)

    def _respawn(self, process):
        process.restarts += 1
        stats = self.run_dir / f"{process.name}.{process.restarts}.json"
        self.stats_files[process.name].append(stats)
        extra = [("stats_file", str(stats))]
        if process.name == "controller":
            status = self.run_dir / f"controller.{process.restarts}.log"
            self.status_files.append(status)
            extra.append(("status_log", str(status)))
            if self.monitor.contact_time is not None:
                extra.append(("contact_time", repr(self.monitor.contact_time)))
        argv = node_command(process.name, self.run_dir / f"{process.name}.params.yaml", extra)
        self.say(f"restarting '{process.name}' ({process.restarts}/{MAX_RESTARTS})")
        process.start(argv)
        self._write_pids()

    def _stop_all(self):
        for name in ("simulator", "controller", "estimator"):
            self.nodes[name].stop()
        if self.recorder is not None:
            time.sleep(0.1)
            self.recorder.stop(RECORDER_STOP_TIMEOUT)

    # -- the report -----------------------------------------------------------------------------
    def node_stats(self):
        import json

        stats = {}
        for name, paths in self.stats_files.items():
            stats[name] = []
            for path in paths:   # one per incarnation; a killed one left none
                try:
                    stats[name].append(json.loads(path.read_text()))
                except (OSError, ValueError):
                    pass
        return stats

    def report(self):
        """The summary object: ``ctr sim run``'s keys plus timing, topics, nodes."""
        stats = self.node_stats()
        evaluation = evaluation_series(self.truth_file, self.status_files,
                                       self.monitor.contact_time)
        summary = tracking_summary(evaluation, self.scenario, self.args.mode, self.duration) \
            or {"scenario": self.scenario.name, "mode": self.args.mode}
        published = {}
        for entries in stats.values():
            for entry in entries:
                for topic, count in entry.get("published", {}).items():
                    published[topic] = published.get(topic, 0) + count
        recorded = {}
        if self.args.record is not None:
            from .ros_tools.bag import bag_summary
            try:
                recorded = {t["name"]: t["count"] for t in bag_summary(self.args.record)["topics"]}
            except (InputError, OSError) as err:
                self.say(f"cannot read the bag {self.args.record}: {err}")
        names = sorted(set(published) | set(recorded))
        topic_table = {name: {"published": published.get(name),
                              "recorded": recorded.get(name) if self.args.record else None}
                       for name in names}
        simulator = stats["simulator"][0] if stats["simulator"] else {}
        timing = simulator.get("timing")
        summary.update({
            "domain_id": self.domain_id, "rt_priority": self.rt_priority,
            "wall_time_s": self.wall_time, "timing": timing,
            "completed": bool(simulator.get("completed")),
            "topics": topic_table, "bag": self.args.record,
            "nodes": {name: {"exit_code": p.popen.returncode if p.popen else None,
                             "restarts": p.restarts} for name, p in self.nodes.items()},
            "deaths": self.deaths,
            "controller": [entry.get("counts") for entry in stats["controller"]],
            "estimator": [entry.get("counts") for entry in stats["estimator"]]})
        return summary


def _human(report):
    def micro(value, unit):
        return "n/a" if value is None else f"{value * 1e6:.3f} {unit}"

    lines = [f"{report['scenario']} on the ROS graph ({report['mode']}, domain "
             f"{report['domain_id']}): {'complete' if report['completed'] else 'stopped early'}"]
    if report.get("max_force_error") is not None:
        lines += [f"  errors from t = {report['errors_from']:.3f} s (first contact "
                  f"{report['contact_time']:.3f} s + settle):",
                  f"    force    max {micro(report['max_force_error'], 'uN')}, rms "
                  f"{micro(report['rms_force_error'], 'uN')}   (true force vs desired)",
                  f"    position max {micro(report['max_position_error'], 'um')}, rms "
                  f"{micro(report['rms_position_error'], 'um')}",
                  f"    feedback max {micro(report['max_estimated_force_error'], 'uN')}"
                  "   (estimated force vs desired)"]
    elif "steps" in report:
        lines.append("  no tracking errors: no contact after the settle time")
    timing = report.get("timing")
    if timing and timing.get("latency_p50") is not None:
        lines.append(f"  loop: {timing['rate']:.1f} Hz (asked {timing['rate_requested']:g}), "
                     f"latency p50 {timing['latency_p50'] * 1e3:.3f} ms, p99 "
                     f"{timing['latency_p99'] * 1e3:.3f} ms, max {timing['latency_max'] * 1e3:.3f}"
                     f" ms; missed cycles {timing['missed_cycles']}, late {timing['late']}")
    if timing and timing.get("lockstep_timeouts"):
        lines.append(f"  lockstep: {timing['lockstep_timeouts']} ticks advanced without an answer:"
                     " this run is not deterministic")
    lines.append("  topic                          published   recorded")
    for name, entry in report["topics"].items():
        if entry["published"] is None and entry["recorded"] is None:
            continue
        recorded = "-" if entry["recorded"] is None else entry["recorded"]
        published = "-" if entry["published"] is None else entry["published"]
        lines.append(f"  {name:30s} {published:>9}   {recorded:>8}")
    for death in report["deaths"]:
        lines.append(f"  node {death['node']} died (exit code {death['exit_code']})")
    return "\n".join(lines)


def launch(args):
    """Run the graph as ``args`` say (see :func:`add_arguments`); returns the exit code."""
    from .scenario import load_scenario

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration: expected a time > 0 in s, got {args.duration!r}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise InputError(f"--domain-id: expected an integer in [0, 232], got {args.domain_id}")
    if args.record is not None and Path(args.record).exists():
        raise InputError(f"--record: {args.record!r} exists; give a new directory")
    if args.rt_priority is not None and not 0 <= args.rt_priority <= 99:
        raise InputError(f"--rt-priority: expected 0 (off) to 99, got {args.rt_priority}")
    scenario = load_scenario(args.scenario)
    output = Output()
    temporary = None
    if args.run_dir is None:
        temporary = tempfile.TemporaryDirectory(prefix="ctr-launch-")
        run_dir = Path(temporary.name)
    else:
        run_dir = Path(args.run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
    try:
        try:
            run = Launch(args, scenario, run_dir, output)
        except KeyboardInterrupt:   # Ctrl-C while preparing: nothing runs yet
            print("ctr launch: interrupted", file=sys.stderr)
            return 130
        code = run.run()
        report = run.report()
    finally:
        if temporary is not None:
            temporary.cleanup()
    emit(args, report, _human(report))
    return code


def main(argv=None):
    """``scripts/launch.py``."""
    from ctr_sim.cli_util import run

    parser = argparse.ArgumentParser(prog="launch.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(launch, parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
