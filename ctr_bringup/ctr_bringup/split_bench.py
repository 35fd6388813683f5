"""Benchmark of the graph split over two computers (``scripts/bench`` collects :func:`run`).

The simulator runs in one network namespace, the estimator and the controller in another,
joined by a veth pair (:mod:`ctr_bringup.netns`), each half started by ``scripts/launch.py
--nodes`` with UDP as the only transport: the real-time loop at 1 kHz for 20 s (3 s with
``quick``) across the link. Figures: the loop rate, the p99 latency (a tick's measurements out
-> the setpoint answering it back at the simulator, across the link twice), missed cycles.
Needs root; without it the figures are None and ``graph_split_hosts_skipped`` says why.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from .netns import VethNamespaces, unavailable_reason

SCENARIO = "case1-soft-a"
ROOT = Path(__file__).resolve().parents[2]
DOMAIN = 42               # any: the namespaces see no other participant
#: The two halves: the robot's computer (namespace 0) and the workstation (namespace 1).
HALVES = ("simulator", "estimator,controller")


def split_env(scratch) -> dict:
    """A half's environment: discovery over the subnet, UDP only (Fast DDS would otherwise use
    shared memory between the processes of one kernel and bypass the link)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_DOMAIN_ID=str(DOMAIN),
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4", TMPDIR=str(scratch))
    env.pop("ROS_STATIC_PEERS", None)
    return env


def run_split(namespaces, scratch, mode, duration, run_id, scenario=SCENARIO):
    """Both halves at once, half i in namespace i; returns ({side: report}, {side: run dir}).

    Raises RuntimeError with the failing half's log tail when one exits non-zero.
    """
    scratch = Path(scratch)
    processes, dirs = {}, {}
    for side, nodes in enumerate(HALVES):
        dirs[side] = scratch / f"{mode}-{side}"
        argv = [sys.executable, str(ROOT / "scripts" / "launch.py"), scenario, f"--{mode}",
                "--duration", str(duration), "--json", "--nodes", nodes, "--domain-id",
                str(DOMAIN), "--run-id", run_id, "--run-dir", str(dirs[side])]
        processes[side] = subprocess.Popen(namespaces.command(side, argv), env=split_env(scratch),
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                           text=True)
    outputs = {}
    try:
        for side, process in processes.items():
            outputs[side] = process.communicate(timeout=240 + 2 * duration)
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait(10)
    for side, process in processes.items():
        if process.returncode != 0:
            raise RuntimeError(f"--nodes {HALVES[side]} failed ({process.returncode}): "
                               f"{outputs[side][1][-3000:]}")
    return {side: json.loads(out) for side, (out, _err) in outputs.items()}, dirs


def run(quick=False):
    """Figures of the split-hosts benchmark (SI units in the names)."""
    keys = ("graph_split_hosts_rate_hz", "graph_split_hosts_latency_p99_ms",
            "graph_split_hosts_missed_cycles")
    reason = unavailable_reason()
    if reason:
        return {**dict.fromkeys(keys), "graph_split_hosts_skipped": reason}
    duration = 3.0 if quick else 20.0
    with tempfile.TemporaryDirectory(prefix="ctr-split-bench-") as scratch, \
            VethNamespaces() as namespaces:
        reports, _dirs = run_split(namespaces, scratch, "realtime", duration, "split_bench")
    timing = reports[0]["timing"]
    return {"graph_split_hosts_rate_hz": timing["rate"],
            "graph_split_hosts_latency_p50_ms": timing["latency_p50"] * 1e3,
            "graph_split_hosts_latency_p99_ms": timing["latency_p99"] * 1e3,
            "graph_split_hosts_latency_max_ms": timing["latency_max"] * 1e3,
            "graph_split_hosts_missed_cycles": timing["missed_cycles"],
            "graph_split_hosts_late_cycles": timing["late"],
            "graph_split_hosts_ticks": timing["ticks"],
            "graph_split_hosts_duration_s": duration,
            "graph_split_hosts_rt_priority": reports[0]["rt_priority"]}


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
