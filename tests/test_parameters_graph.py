"""The nodes the ROS way: each started on its own from its parameter file alone
(``ctr_simulator --ros-args --params-file ctr_bringup/config/simulator.yaml``, ...), they form a
graph that runs (seen on /diagnostics); a safe parameter set while running takes effect, an
unsafe one is refused with the reason."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ctr_bringup.parameters import CONFIG_DIR, fresh_domain_id

pytestmark = [pytest.mark.ros, pytest.mark.integration, pytest.mark.slow]

BIN = Path(sys.executable).parent
NODES = ("simulator", "estimator", "controller")
FORCE = 2.0e-3       # N, the reference set at run time (the scenario's starts at 0.5 mN)


@pytest.fixture
def graph():
    """The three nodes, one process each, on a fresh domain; yields (domain, processes)."""
    domain = fresh_domain_id()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    processes = {name: subprocess.Popen(
        [str(BIN / f"ctr_{name}"), "--ros-args", "--params-file", str(CONFIG_DIR / f"{name}.yaml")],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for name in NODES}
    try:
        yield domain, processes
    finally:
        for process in processes.values():
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in processes.values():
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(5)


def _call(node, executor, service_type, name, request, timeout=10.0):
    client = node.create_client(service_type, name)
    deadline = time.monotonic() + timeout
    while not client.service_is_ready() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    future = client.call_async(request)
    while not future.done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert future.done(), f"no answer from {name}"
    return future.result()


def _set(node, executor, target, name, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    result, = _call(node, executor, SetParameters, f"{target}/set_parameters", request).results
    return result


def test_nodes_from_their_config_files_run_and_take_safe_changes(graph):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from ctr_graph import topics
    from ctr_interfaces.msg import ControllerStatus

    domain, processes = graph
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node("parameters_test", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        states, status = {}, []
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda msg: states.update(
            {s.name: {v.key: v.value for v in s.values} for s in msg.status}), 10)
        node.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS, status.append,
                                 topics.stream_qos("realtime"))

        def running():
            return all(states.get(f"/ctr/{name}", {}).get("state") == "running" and
                       int(states[f"/ctr/{name}"]["cycles"]) > 0 for name in NODES)

        deadline = time.monotonic() + 60
        while not running() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            for name, process in processes.items():
                assert process.poll() is None, (name, process.stderr.read()[-2000:])
        assert running(), states
        # safe: the force reference (ramped in) and a gain (bumpless)
        result = _set(node, executor, "/ctr/controller", "reference_force", FORCE)
        assert result.successful, result.reason
        assert _set(node, executor, "/ctr/controller", "gains.force_kp", 80.0).successful
        status.clear()
        deadline = time.monotonic() + 10
        while not (status and status[-1].desired_force == pytest.approx(FORCE, abs=1e-9)) \
                and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert status and status[-1].desired_force == pytest.approx(FORCE, abs=1e-9)
        # unsafe: refused with the reason, and the node runs on
        result = _set(node, executor, "/ctr/simulator", "rate", 500.0)
        assert not result.successful and "fixed while the node runs" in result.reason
        result = _set(node, executor, "/ctr/controller", "reference_force", 0.5)
        assert not result.successful and "force ceiling" in result.reason
        result = _set(node, executor, "/ctr/controller", "mode", "lockstep")
        assert not result.successful and "time base" in result.reason
        assert all(process.poll() is None for process in processes.values())
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()
