"""ctr_interfaces: the generated types, their fields, serialization and transport."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import pytest
from rclpy.serialization import deserialize_message, serialize_message

from ctr_interfaces.msg import ControllerStatus, TaskReference, TipDeflection
from ctr_interfaces.srv import SetArchitecture, SetReference

# Expected field name -> ROS type, as rosidl reports them.
EXPECTED_FIELDS = {
    TaskReference: {
        "header": "std_msgs/Header",
        "desired_force": "double",
        "desired_force_rate": "double",
        "desired_position": "double",
        "desired_velocity": "double",
    },
    ControllerStatus: {
        "header": "std_msgs/Header",
        "architecture": "string",
        "working_mode": "string",
        "phase": "string",
        "estimated_force": "double",
        "force_error": "double",
        "position_error": "double",
        "desired_force": "double",
        "desired_position": "double",
        "commanded_force": "double",
        "environment_stiffness_estimate": "double",
        "force_sigma": "double",
        "force_bound": "double",
        "mismatch": "boolean",
        "in_contact": "boolean",
        "saturated": "boolean",
        "active_limits": "sequence<string>",
        "stale_input": "boolean",
        "loop_latency": "double",
        "missed_cycles": "uint64",
        "step": "uint64",
    },
    TipDeflection: {
        "header": "std_msgs/Header",
        "dx": "double",
        "dy": "double",
        "dtheta": "double",
    },
    SetReference.Request: {"reference": "ctr_interfaces/TaskReference"},
    SetReference.Response: {"accepted": "boolean", "message": "string"},
    SetArchitecture.Request: {"architecture": "string"},
    SetArchitecture.Response: {"accepted": "boolean", "message": "string"},
}


def _stamp(msg, sec=12, nanosec=345_678_901, frame="tube_base"):
    msg.header.stamp.sec = sec
    msg.header.stamp.nanosec = nanosec
    msg.header.frame_id = frame
    return msg


def _samples():
    yield _stamp(
        TaskReference(
            desired_force=0.0125,
            desired_force_rate=-0.003,
            desired_position=-1.5e-3,
            desired_velocity=2.0e-4,
        )
    )
    yield _stamp(
        ControllerStatus(
            architecture="partial_hybrid",
            working_mode="contact",
            estimated_force=0.0119,
            force_error=6e-4,
            position_error=-3.25e-5,
            environment_stiffness_estimate=123.5,
            in_contact=True,
            saturated=True,
            active_limits=["force_ceiling", "tip_speed", "joint_q3"],
            stale_input=True,
            loop_latency=0.0021,
            missed_cycles=7,
            step=2**63 + 5,  # uses the full uint64 range
        ),
        frame="world",
    )
    yield _stamp(TipDeflection(dx=1.25e-4, dy=-2.5e-3, dtheta=math.radians(-3.0)))


def _as_dict(msg):
    """Plain nested values of a message, for comparison."""
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            value = _as_dict(value)
        elif not isinstance(value, (str, bytes, bool, int, float)):
            value = list(value)
        out[name] = value
    return out


@pytest.mark.parametrize("cls", list(EXPECTED_FIELDS), ids=lambda c: c.__qualname__)
def test_fields_and_types(cls):
    assert cls.get_fields_and_field_types() == EXPECTED_FIELDS[cls]


@pytest.mark.parametrize("msg", list(_samples()), ids=lambda m: type(m).__name__)
def test_serialization_round_trip(msg):
    data = serialize_message(msg)
    assert isinstance(data, bytes) and len(data) > 0
    back = deserialize_message(data, type(msg))
    assert back == msg
    assert _as_dict(back) == _as_dict(msg)
    # Non-default values really went through (not just defaults on both sides).
    assert _as_dict(back) != _as_dict(type(msg)())


def test_round_trip_of_service_parts():
    req = SetReference.Request(reference=next(iter(_samples())))
    back = deserialize_message(serialize_message(req), SetReference.Request)
    assert back.reference == req.reference
    assert back.reference.desired_force == pytest.approx(0.0125, abs=0)

    resp = SetArchitecture.Response(accepted=False, message="unknown architecture 'x'")
    back = deserialize_message(serialize_message(resp), SetArchitecture.Response)
    assert (back.accepted, back.message) == (False, "unknown architecture 'x'")


def test_defaults_and_type_checks():
    ref = TaskReference()
    assert (ref.desired_force, ref.desired_force_rate, ref.desired_position,
            ref.desired_velocity) == (0.0, 0.0, 0.0, 0.0)
    status = ControllerStatus()
    assert list(status.active_limits) == [] and status.step == 0 and status.in_contact is False
    # Field checks are off by default in Jazzy (ROS_PYTHON_CHECK_FIELDS); ask for them.
    with pytest.raises(AssertionError):
        ControllerStatus(step=-1, check_fields=True)  # uint64
    with pytest.raises(AssertionError):
        TaskReference(desired_force="1 N", check_fields=True)


def test_interface_type_names():
    assert TaskReference.__module__.startswith("ctr_interfaces.msg")
    assert SetReference.Request.__module__.startswith("ctr_interfaces.srv")
    for srv in (SetReference, SetArchitecture):
        assert hasattr(srv, "Request") and hasattr(srv, "Response")


@pytest.mark.ros
def test_pub_sub_in_process(make_node, rclpy_context, spin_until):
    from rclpy.executors import SingleThreadedExecutor

    pub_node = make_node("ctr_test_pub")
    sub_node = make_node("ctr_test_sub")
    received = []
    sub_node.create_subscription(TaskReference, "ctr_test/reference", received.append, 10)
    pub = pub_node.create_publisher(TaskReference, "ctr_test/reference", 10)

    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(pub_node)
    executor.add_node(sub_node)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, timeout=10.0)
        sent = next(iter(_samples()))

        def got_it():
            if not received:
                pub.publish(sent)
            return bool(received)

        assert spin_until(executor, got_it, timeout=10.0), "no TaskReference delivered"
    finally:
        executor.shutdown()
    assert received[0] == sent


@pytest.mark.ros
def test_service_call_in_process(make_node, rclpy_context, spin_until):
    from rclpy.executors import SingleThreadedExecutor

    server = make_node("ctr_test_server")
    client_node = make_node("ctr_test_client")

    def handle(request, response):
        response.accepted = request.architecture in {"hybrid", "partial_hybrid", "parallel",
                                                     "external_loop"}
        response.message = "ok" if response.accepted else \
            f"unknown architecture {request.architecture!r}"
        return response

    server.create_service(SetArchitecture, "ctr_test/set_architecture", handle)
    client = client_node.create_client(SetArchitecture, "ctr_test/set_architecture")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(server)
    executor.add_node(client_node)
    try:
        assert spin_until(executor, client.service_is_ready, timeout=10.0)
        good = client.call_async(SetArchitecture.Request(architecture="parallel"))
        bad = client.call_async(SetArchitecture.Request(architecture="nonsense"))
        assert spin_until(executor, lambda: good.done() and bad.done(), timeout=10.0)
    finally:
        executor.shutdown()
    assert good.result().accepted is True
    assert bad.result().accepted is False and "nonsense" in bad.result().message


CHILD_PUBLISHER = textwrap.dedent(
    """
    import sys, time
    import rclpy
    from ctr_interfaces.msg import TipDeflection
    rclpy.init()
    node = rclpy.create_node("ctr_test_child_pub")
    pub = node.create_publisher(TipDeflection, "ctr_test/deflection", 10)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        msg = TipDeflection(dx=1e-4, dy=-2e-3, dtheta=0.05)
        msg.header.frame_id = "tube_base"
        pub.publish(msg)
        if sys.stdin.readline() == "":  # parent closed stdin: done
            break
    node.destroy_node()
    rclpy.shutdown()
    """
)


def _clean_env(**extra):
    env = {"HOME": os.environ.get("HOME", "/root"), "PATH": "/usr/bin:/bin"}
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        if key in os.environ:
            env[key] = os.environ[key]
    env.update(extra)
    return env


def test_loads_from_clean_environment():
    """The venv's python loads ctr_interfaces with no setup.bash and no variables."""
    code = (
        "import rclpy\n"
        "from ctr_interfaces.msg import TaskReference\n"
        "rclpy.init(); n = rclpy.create_node('ctr_test_clean_env')\n"
        "n.create_publisher(TaskReference, 'ctr_test/clean', 10)\n"
        "print('ok')\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=_clean_env(), capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


@pytest.mark.ros
@pytest.mark.integration
def test_delivery_between_processes(make_node, rclpy_context, spin_until):
    """A child process publishes TipDeflection; this process receives it over DDS."""
    from rclpy.executors import SingleThreadedExecutor

    node = make_node("ctr_test_parent_sub")
    received = []
    node.create_subscription(TipDeflection, "ctr_test/deflection", received.append, 10)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)

    child = subprocess.Popen(
        [sys.executable, "-c", CHILD_PUBLISHER],
        env=_clean_env(),
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:

        def got_it():
            if child.poll() is not None:
                return True
            if not received:
                child.stdin.write("\n")  # ask for one more message
                child.stdin.flush()
            return bool(received)

        spin_until(executor, got_it, timeout=20.0)
    finally:
        executor.shutdown()
        try:
            _, err = child.communicate(timeout=20)  # closes stdin: the child stops
        except subprocess.TimeoutExpired:
            child.kill()
            _, err = child.communicate()
    assert received, f"nothing received from the child process (rc={child.returncode}): {err}"
    msg = received[0]
    assert (msg.dx, msg.dy, msg.dtheta, msg.header.frame_id) == (1e-4, -2e-3, 0.05, "tube_base")
    assert child.returncode == 0, err
