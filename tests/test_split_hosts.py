"""One graph over two 'computers': the simulator in one network namespace, the estimator and the
controller in another, joined by a veth pair (scripts/launch.py --nodes on each side).

The lockstep run equals ctr sim run, the data crossed the link (UDP only: no shared memory
between the halves), and nothing left the namespaces (no route out; every packet one end sent
the other end received)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ctr_bringup import evaluation
from ctr_bringup.netns import VethNamespaces, unavailable_reason
from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "case1-soft-a"
DURATION = 0.25
TICKS = 250
DOMAIN = 42             # any: the namespaces see no other participant
COMPARED = ("max_force_error", "rms_force_error", "max_position_error", "contact_time",
            "max_true_force", "max_estimated_force_error", "steps")


def split_env(tmp_path):
    """Each half's environment: discovery over the subnet, UDP only (Fast DDS would otherwise
    use shared memory between processes of one kernel and bypass the link)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_DOMAIN_ID=str(DOMAIN),
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4", TMPDIR=str(tmp_path))
    env.pop("ROS_STATIC_PEERS", None)
    return env


def run_split(namespaces, tmp_path, mode, duration, run_id):
    """Both halves at once; returns (simulator side's report, run dirs)."""
    env = split_env(tmp_path)
    halves = {0: "simulator", 1: "estimator,controller"}
    processes, dirs = {}, {}
    for side, nodes in halves.items():
        dirs[side] = tmp_path / f"{mode}-{side}"
        argv = [sys.executable, str(ROOT / "scripts" / "launch.py"), SCENARIO, f"--{mode}",
                "--duration", str(duration), "--json", "--nodes", nodes, "--domain-id",
                str(DOMAIN), "--run-id", run_id, "--run-dir", str(dirs[side])]
        processes[side] = subprocess.Popen(namespaces.command(side, argv), env=env,
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                           text=True)
    outputs = {}
    try:
        for side, process in processes.items():
            outputs[side] = process.communicate(timeout=240)
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.kill()
                process.wait(10)
    for side, process in processes.items():
        assert process.returncode == 0, (halves[side], outputs[side][1][-3000:])
    reports = {side: json.loads(out) for side, (out, _err) in outputs.items()}
    for side, report in reports.items():
        assert report["run_id"] == run_id and report["domain_id"] == DOMAIN
        assert report["local_nodes"] == halves[side].split(",")
    return reports[0], dirs


@pytest.fixture
def namespaces():
    reason = unavailable_reason()
    if reason:
        pytest.skip(f"split-hosts test {reason}")
    with VethNamespaces() as pair:
        yield pair


def test_split_graph_over_a_veth_link_equals_ctr_sim_run(namespaces, tmp_path):
    before = [namespaces.counters(side) for side in (0, 1)]
    report, dirs = run_split(namespaces, tmp_path, "lockstep", DURATION, "split-test")
    assert report["completed"]
    timing = report["timing"]
    assert timing["ticks"] == TICKS and timing["missed_cycles"] == 0
    assert timing["lockstep_timeouts"] == 0
    # the run's result, from the simulator's truth (side 0) and the controller's log (side 1)
    controller = json.loads((dirs[1] / "controller.json").read_text())
    joined = evaluation.from_logs(dirs[0] / "truth.log", [dirs[1] / "controller.0.log"],
                                  controller["contact_time"])
    split = evaluation.summary(joined, load_scenario(SCENARIO), mode="lockstep",
                               duration=DURATION)
    offline = run_scenario(SCENARIO, DURATION).summary
    assert offline["max_force_error"] is not None
    for key in COMPARED:
        assert split[key] == pytest.approx(offline[key], rel=1e-6, abs=1e-12), key
    # the data went over the link: each side received at least one packet per tick
    after = [namespaces.counters(side) for side in (0, 1)]
    received = [after[side]["rx_packets"] - before[side]["rx_packets"] for side in (0, 1)]
    assert min(received) >= TICKS, received
    # nothing left: the only device is the link, no route leads elsewhere, and what one end sent
    # the other end received
    for side in (0, 1):
        assert set(namespaces.devices(side)) == {"lo", namespaces.links[side]}
        assert "default" not in namespaces.routes(side)
    assert after[0]["tx_packets"] == after[1]["rx_packets"]
    assert after[1]["tx_packets"] == after[0]["rx_packets"]


def test_a_split_launch_needs_the_domain_and_the_run_id():
    base = [sys.executable, str(ROOT / "scripts" / "launch.py"), SCENARIO, "--nodes",
            "simulator"]
    for extra, named in (([], "--domain-id"), (["--domain-id", "7"], "--run-id"),
                         (["--domain-id", "7", "--run-id", "a b"], "--run-id")):
        run = subprocess.run(base + extra, capture_output=True, text=True, timeout=120)
        assert run.returncode == 2 and named in run.stderr, run.stderr[-2000:]
    run = subprocess.run(base[:-1] + ["simulator,viewer"], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 2 and "--nodes" in run.stderr
