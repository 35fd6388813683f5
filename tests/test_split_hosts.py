"""One graph over two 'computers': the simulator in one network namespace, the estimator and the
controller in another, joined by a veth pair (scripts/launch.py --nodes on each side).

The lockstep run equals ctr sim run, the data crossed the link (UDP only: no shared memory
between the halves), and nothing left the namespaces (no route out; every packet one end sent
the other end received)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ctr_bringup import evaluation
from ctr_bringup.netns import VethNamespaces, unavailable_reason
from ctr_bringup.split_bench import DOMAIN, HALVES, run_split
from ctr_controller.closed_loop import run_scenario
from ctr_controller.scenario import load_scenario

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = "case1-soft-a"
DURATION = 0.25
TICKS = 250
COMPARED = ("max_force_error", "rms_force_error", "max_position_error", "contact_time",
            "max_true_force", "max_estimated_force_error", "steps")


def run_lockstep(namespaces, tmp_path, run_id):
    reports, dirs = run_split(namespaces, tmp_path, "lockstep", DURATION, run_id)
    for side, report in reports.items():
        assert report["run_id"] == run_id and report["domain_id"] == DOMAIN
        assert report["local_nodes"] == HALVES[side].split(",")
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
    report, dirs = run_lockstep(namespaces, tmp_path, "split_test")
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
