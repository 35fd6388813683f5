"""One launched run: its processes, the launcher's monitor node, the policy that ends the run,
and its report."""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from ctr_graph import runtime, topics, wire
from ctr_graph.session import fast_discovery_env
from ctr_sim.validate import InputError

from . import evaluation
from .launcher_split import local_nodes, run_identity
from .parameters import (
    COMPOSITIONS,
    composed_process,
    fresh_domain_id,
    node_command,
    node_parameters,
    write_parameter_files,
)
from .processes import Process

RECORDER_STOP_TIMEOUT = 30.0


IN_FLIGHT = 0.5          # s for the last messages to arrive after the simulator finished


STARTUP_TIMEOUT = 60.0   # s for the graph to connect and the first tick to arrive


MAX_RESTARTS = 5


DEFAULT_RT_PRIORITY = 20
#: s a launch looks for another graph on its domain before it starts (the graph's participants
#: announce every 0.25 s with the fast-discovery profile: seen within ~0.3 s on an idle machine).
DISCOVERY_WAIT = 2.0
#: A real-time run keeps its rate when it ticks at >= RATE_OK_FRACTION of the asked rate and
#: misses at most MISSED_OK_FRACTION of its ticks (``rate_ok`` in the report).
RATE_OK_FRACTION = 0.99
MISSED_OK_FRACTION = 1e-3


# ------------------------------------------------------------------------------ monitoring
class Monitor:
    """The launcher's own hidden node: loop timing (10 Hz) and the first contact (latched).

    Nothing at the control rate: the evaluation comes from the nodes' logs after the run
    (:mod:`ctr_bringup.evaluation`), so the launcher adds no load to the loop.
    """

    def __init__(self, domain_id):
        from builtin_interfaces.msg import Time

        from ctr_graph.session import CliSession, Tap
        from ctr_interfaces.msg import LoopTiming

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
        self.last_tick = wire.from_stamp(msg.header.stamp)

    def _on_contact(self, msg, _info):
        if self.contact_time is None:
            self.contact_time = wire.from_stamp(msg)

    def _spin(self):
        while not self.stop_event.is_set():
            self.tap.spin_once(0.05)

    def other_graphs(self, own_namespace: str, wait: float) -> list:
        """Nodes of another ctr run on the domain, looked for during ``wait`` s of discovery."""
        deadline = time.monotonic() + wait
        while True:
            others = sorted(f"{namespace.rstrip('/')}/{name}"
                            for name, namespace in self.node.get_node_names_and_namespaces()
                            if topics.is_foreign(namespace, own_namespace))
            if others or time.monotonic() > deadline:
                return others
            time.sleep(0.05)

    def close(self):
        self.stop_event.set()
        self.thread.join(2.0)
        self.session.__exit__(None, None, None)


# ------------------------------------------------------------------------------ the launch
class Launch:
    """The processes of one run and the policy that ends it."""

    def __init__(self, args, scenario, run_dir, output):
        self.args, self.scenario, self.run_dir, self.output = args, scenario, Path(run_dir), output
        self.duration = scenario.duration if args.duration is None else float(args.duration)
        self.local = local_nodes(getattr(args, "nodes", None))
        split = len(self.local) < len(topics.NODE_NAMES)
        if split and args.domain_id is None:
            raise InputError("--domain-id: required with --nodes (the same on every computer)")
        self.run_id = run_identity(getattr(args, "run_id", None), split)
        self.domain_id = args.domain_id if args.domain_id is not None else fresh_domain_id()
        priority = args.rt_priority
        if priority is None:
            priority = DEFAULT_RT_PRIORITY if args.mode == "realtime" and \
                runtime.realtime_priority_allowed(DEFAULT_RT_PRIORITY) else 0
        else:
            runtime.check_priority(priority, on_this_system=True)
        self.rt_priority = priority
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id), PYTHONUNBUFFERED="1",
                        RCUTILS_COLORIZED_OUTPUT="0",
                        RCUTILS_CONSOLE_OUTPUT_FORMAT="[{severity}] [{time}] {message}",
                        CTR_RT_PRIORITY=str(priority))
        # every participant of the graph announces itself every 0.25 s, so that a launch finds
        # another graph on its domain within DISCOVERY_WAIT
        self.env.update(fast_discovery_env(self.env))
        self.env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET" if split else "LOCALHOST")
        composition = getattr(args, "compose", None)
        composed = COMPOSITIONS[composition] if composition else ()
        if not set(composed) <= set(self.local):
            raise InputError(f"--compose {composition}: needs the nodes {', '.join(composed)} "
                             f"here (--nodes {','.join(self.local)})")
        if composition == "loop" and args.mode != "realtime":
            raise InputError("--compose loop: real time only (with --lockstep: --compose "
                             "sensing, or separate nodes)")
        parameters = node_parameters(scenario, args.mode, self.duration, run_dir,
                                     args.record is not None, composition=composition)
        self.stats_files = {name: [Path(p["stats_file"])] for name, p in parameters.items()}
        self.truth_file = Path(parameters["simulator"]["truth_log"])
        self.status_files = [Path(parameters["controller"]["status_log"])]
        files = write_parameter_files(parameters, run_dir, self.run_id)
        self.nodes = {name: Process(name, node_command(name, files[name], run_id=self.run_id),
                                    self.env, output)
                      for name in self.local if name not in composed}
        if composed:
            name = composed_process(composition)
            self.nodes[name] = Process(name, node_command(
                name, [files[n] for n in composed], run_id=self.run_id), self.env, output)
        self.recorder = None
        if args.record is not None:
            argv = [str(Path(sys.executable).parent / "ctr"), "bag", "record", "-o", args.record,
                    *topics.GRAPH_TOPICS, "--domain-id", str(self.domain_id)]
            if priority > 0:   # below the nodes, above everything else: it must keep up
                argv += ["--rt-priority", str(max(1, priority - 10))]
            recorder_env = dict(self.env, CTR_RT_PRIORITY="0")
            self.recorder = Process("recorder", argv, recorder_env, output)
        self.viewer = None
        if getattr(args, "foxglove", None) is not None:   # off the loop: normal priority, niced
            from .viewer_foxglove import viewer_command

            argv = viewer_command(args.foxglove, scenario.wall_x, args.mode,
                                  args.record is not None, self.run_dir / "viewer.json")
            self.viewer = Process("viewer", argv, dict(self.env, CTR_RT_PRIORITY="0"), output)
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
            others = self.monitor.other_graphs(topics.run_namespace(self.run_id), DISCOVERY_WAIT)
            if others:
                raise InputError(f"--domain-id: ROS_DOMAIN_ID={self.domain_id} already has a ctr "
                                 f"graph ({', '.join(others[:6])}): give another domain or stop "
                                 "that graph; two graphs on one domain would drive each other")
            if self.recorder is not None:
                self.recorder.start()
            if self.viewer is not None:
                self.viewer.start()
            for process in self.nodes.values():
                process.start()
            self._write_pids()
            self.say(f"ROS_DOMAIN_ID={self.domain_id}, run {self.run_id}, nodes "
                     f"{','.join(self.local)}: {self.scenario.name}, {self.args.mode}, "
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
        processes = [*self.nodes.values(), self.recorder, self.viewer]
        pids = {p.name: p.popen.pid for p in processes if p is not None and p.popen is not None}
        (self.run_dir / "pids.json").write_text(json.dumps(pids))

    def _on_signal(self, signum, _frame):
        self.interrupted = True

    def _supervise(self, started):
        simulator = self.nodes.get("simulator") or self.nodes.get(composed_process("loop"))
        while True:
            if self.interrupted:
                self.say("stopping (signal)")
                return 0
            if self.monitor.last_tick is None and time.monotonic() - started > STARTUP_TIMEOUT:
                self.say(f"no tick from the simulator within {STARTUP_TIMEOUT:g} s: the graph "
                         "did not connect")
                return 1
            code = simulator.poll() if simulator is not None else \
                (0 if self._remote_simulator_left() else None)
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

    def _remote_simulator_left(self):
        """True once the simulator of a split graph (on another computer) ticked and left."""
        return self.monitor.last_tick is not None and \
            self.monitor.node.count_publishers(topics.JOINT_STATES) == 0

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
                extra.append(("contact_time", float(self.monitor.contact_time)))
        # a second file for this incarnation: a node-specific file entry outranks `-p` overrides
        again = write_parameter_files({process.name: dict(extra)}, self.run_dir, self.run_id,
                                      suffix=f".{process.restarts}")[process.name]
        argv = node_command(process.name, [self.run_dir / f"{process.name}.params.yaml", again],
                            run_id=self.run_id)
        self.say(f"restarting '{process.name}' ({process.restarts}/{MAX_RESTARTS})")
        process.start(argv)
        self._write_pids()

    def _stop_all(self):
        # the simulator first (nothing ticks into a graph going away), the estimator last
        order = ("simulator", "controller", "estimator")
        for process in sorted(self.nodes.values(),
                              key=lambda p: min(map(order.index, p.name.split("+")))):
            process.stop()
        if self.recorder is not None:
            time.sleep(0.1)
            self.recorder.stop(RECORDER_STOP_TIMEOUT)
        if self.viewer is not None:
            self.viewer.stop()

    # -- the report -----------------------------------------------------------------------------
    def node_stats(self):
        stats = {}
        for name, paths in self.stats_files.items():
            stats[name] = []
            for path in paths:   # one per incarnation; a killed one left none
                try:
                    stats[name].append(json.loads(path.read_text()))
                except (OSError, ValueError):
                    pass
        return stats

    def report(self, recorded_counts=None):
        """The summary object: ``ctr sim run``'s keys plus timing, topics, nodes.

        ``recorded_counts``: a function of the bag's path giving {topic: messages recorded}.
        """
        stats = self.node_stats()
        run = evaluation.from_logs(self.truth_file, self.status_files, self.monitor.contact_time)
        summary = evaluation.summary(run, self.scenario, mode=self.args.mode,
                                     duration=self.duration) \
            or {"scenario": self.scenario.name, "mode": self.args.mode}
        published = {}
        for entries in stats.values():
            for entry in entries:
                for topic, count in entry.get("published", {}).items():
                    published[topic] = published.get(topic, 0) + count
        recorded = {}
        if self.args.record is not None and recorded_counts is not None:
            try:
                recorded = recorded_counts(self.args.record)
            except (InputError, OSError) as err:
                self.say(f"cannot read the bag {self.args.record}: {err}")
        names = sorted(set(published) | set(recorded))
        topic_table = {name: {"published": published.get(name),
                              "recorded": recorded.get(name) if self.args.record else None}
                       for name in names}
        simulator = stats["simulator"][0] if stats["simulator"] else {}
        timing = simulator.get("timing")
        summary.update({
            "rate_ok": rate_ok(timing, self.args.mode),
            "domain_id": self.domain_id, "run_id": self.run_id, "local_nodes": list(self.local),
            "rt_priority": self.rt_priority,
            "wall_time_s": self.wall_time, "timing": timing,
            "completed": bool(simulator.get("completed")),
            "topics": topic_table, "bag": self.args.record,
            "nodes": {name: {"exit_code": p.popen.returncode if p.popen else None,
                             "restarts": p.restarts} for name, p in self.nodes.items()},
            "deaths": self.deaths,
            "controller": [entry.get("counts") for entry in stats["controller"]],
            "estimator": [entry.get("counts") for entry in stats["estimator"]]})
        return summary


def rate_ok(timing: dict | None, mode: str) -> bool | None:
    """True when a run kept its rate (real time) or stayed deterministic (lockstep: no tick
    advanced without its answer); None without timing."""
    if not timing or not timing.get("ticks"):
        return None
    if mode == "lockstep":
        return timing.get("lockstep_timeouts", 0) == 0
    rate = timing.get("rate") or 0.0
    return rate >= RATE_OK_FRACTION * timing["rate_requested"] and \
        timing["missed_cycles"] <= MISSED_OK_FRACTION * timing["ticks"]
