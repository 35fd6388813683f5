"""``ctr topic list|info|echo|pub|hz`` against in-process nodes, each test on its own ROS domain.

The CLI runs as a separate process (as a user's second terminal would); the nodes it talks to run
here. The helpers at the top are shared with tests/test_bag.py.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time

import pytest
import yaml

# Domains 150..232 (the DDS maximum): away from the 1..100 that scripts/test and conftest pick.
DOMAIN_RANGE = (150, 232)


def fresh_domain() -> int:
    return random.randint(*DOMAIN_RANGE)


def cli_env(domain: int) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def ctr(domain: int, *args, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """Run ``ctr ARGS`` to the end in ``domain``."""
    return subprocess.run(
        [sys.executable, "-m", "ctr_tools.cli", *map(str, args)],
        env=cli_env(domain),
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def ctr_process(domain: int, *args) -> subprocess.Popen:
    """Start ``ctr ARGS`` in ``domain``; stdout and stderr are pipes."""
    return subprocess.Popen(
        [sys.executable, "-m", "ctr_tools.cli", *map(str, args)],
        env=cli_env(domain),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )


def finish(proc: subprocess.Popen, timeout: float = 30.0) -> tuple[int, str, str]:
    """Wait for ``proc`` (killing it if it hangs); returns (code, stdout, stderr)."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"ctr did not finish in {timeout} s; stderr: {err}") from None
    return proc.returncode, out, err


class RosNode:
    """An rclpy context on ``domain`` with one node and an executor, for a ``with`` block."""

    def __init__(self, domain: int, name: str, namespace: str = ""):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from ctr_graph.session import fast_discovery_env

        os.environ.update(
            fast_discovery_env()
        )  # effective if this is the process's first participant
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def wait_for_subscribers(self, publishers, timeout: float = 20.0) -> bool:
        deadline = time.monotonic() + timeout
        while any(p.get_subscription_count() == 0 for p in publishers):
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)
        return True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def paced(count: int, rate: float):
    """Yield 0..count-1 at ``rate`` Hz on an absolute schedule (late ticks catch up)."""
    start = time.monotonic()
    for i in range(count):
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        yield i


@contextlib.contextmanager
def publishing(publisher, make_message, rate: float):
    """Publish ``make_message(i)`` at ``rate`` Hz from a thread while the block runs; yields the
    count."""
    stop = threading.Event()
    sent = [0]

    def loop():
        start = time.monotonic()
        while not stop.is_set():
            publisher.publish(make_message(sent[0]))
            sent[0] += 1
            stop.wait(max(0.0, start + sent[0] / rate - time.monotonic()))

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield sent
    finally:
        stop.set()
        thread.join(5.0)


# ============================================================================ tests (no ROS)
def test_fields_from_yaml_nested_and_checked():
    from ctr_sim.validate import InputError
    from ctr_tools.messages import get_message, message_to_ordereddict, set_message_fields

    pose = set_message_fields(
        get_message("geometry_msgs/PoseWithCovarianceStamped")(),
        yaml.safe_load(
            "{header: {frame_id: world, stamp: {sec: 3}}, "
            "pose: {pose: {position: {y: -1.5e-3}}, covariance: "
            + str([0.25] * 36)
            + "}}"
        ),
    )
    values = message_to_ordereddict(pose)
    assert values["header"] == {"stamp": {"sec": 3, "nanosec": 0}, "frame_id": "world"}
    assert values["pose"]["pose"]["position"] == {"x": 0.0, "y": -1.5e-3, "z": 0.0}
    assert values["pose"]["pose"]["orientation"]["w"] == 1.0  # unset: the default stays
    assert values["pose"]["covariance"] == [0.25] * 36
    assert list(values) == ["header", "pose"]

    status_type = get_message("ctr_interfaces/msg/ControllerStatus")
    status = set_message_fields(
        status_type(),
        {"active_limits": ["tip_speed"], "step": 2**64 - 1, "in_contact": True, "force_error": 1},
    )
    assert (list(status.active_limits), status.step, status.in_contact) == (
        ["tip_speed"],
        2**64 - 1,
        True,
    )
    assert isinstance(status.force_error, float)
    bad = [
        ({"stepp": 1}, "stepp: .*no such field"),
        ({"step": -1}, r"step: -1 is out of range for uint64"),
        ({"in_contact": 1}, "in_contact: expected true or false"),
        ({"header": {"stamp": {"sec": "x"}}}, r"header\.stamp\.sec: expected an integer"),
        ({"active_limits": "tip_speed"}, "active_limits: expected a list"),
        ({"force_error": "1 N"}, r"force_error: expected a number \(double\)"),
    ]
    for values, message in bad:
        with pytest.raises(InputError, match=message):
            set_message_fields(status_type(), values)
    with pytest.raises(InputError, match="exactly 36 values"):
        set_message_fields(pose, {"pose": {"covariance": [0.0]}})
    with pytest.raises(InputError, match="no message 'Nope'.*TaskReference"):
        get_message("ctr_interfaces/msg/Nope")


def test_auto_header_and_now_stamp():
    from builtin_interfaces.msg import Time

    from ctr_tools.messages import get_message, set_message_fields

    def now():
        return Time(sec=42, nanosec=7)

    ref = set_message_fields(
        get_message("ctr_interfaces/TaskReference")(), {"header": "auto"}, now=now
    )
    assert (ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id) == (42, 7, "")
    ref = set_message_fields(
        get_message("ctr_interfaces/TaskReference")(),
        {"header": {"stamp": "now", "frame_id": "world"}},
        now=now,
    )
    assert (ref.header.stamp.sec, ref.header.frame_id) == (42, "world")


def test_rate_window_matches_numpy():
    import numpy as np

    from ctr_tools.topic import RateWindow

    rng = np.random.default_rng(3)
    arrivals = np.cumsum(rng.uniform(0.004, 0.016, 400))  # s
    window = RateWindow(300)
    for t in arrivals:
        window.add(int(round(t * 1e9)))
    periods = np.diff(arrivals[-300:])
    stats = window.stats()
    assert stats["window"] == 300 and window.total == 400
    assert stats["rate_hz"] == pytest.approx(1.0 / periods.mean(), rel=1e-6)
    assert stats["min_period_s"] == pytest.approx(periods.min(), abs=2e-9)
    assert stats["max_period_s"] == pytest.approx(periods.max(), abs=2e-9)
    assert stats["std_period_s"] == pytest.approx(periods.std(), rel=1e-4)
    assert RateWindow(10).stats() is None


def test_pub_bad_input_is_refused_before_ros_starts():
    done = ctr(
        fresh_domain(),
        "topic",
        "pub",
        "/x",
        "ctr_interfaces/msg/TaskReference",
        "{desired_forse: 1}",
        "--once",
        timeout=30,
    )
    assert done.returncode == 2
    assert "desired_forse" in done.stderr and "desired_force" in done.stderr
    done = ctr(fresh_domain(), "topic", "pub", "/x", "ctr_interfaces/msg/Nope", "{}", timeout=30)
    assert done.returncode == 2 and "Nope" in done.stderr


# ============================================================================ tests against a graph
def _status(i):
    from ctr_interfaces.msg import ControllerStatus

    msg = ControllerStatus(
        architecture="hybrid",
        working_mode="contact",
        estimated_force=1e-3 + i * 1e-6,
        force_error=-2.5e-6,
        in_contact=True,
        active_limits=["tip_speed"],
        step=i,
    )
    msg.header.frame_id = "world"
    msg.header.stamp.sec = 100 + i
    return msg


@pytest.mark.ros
@pytest.mark.integration
def test_list_info_and_echo():
    from ctr_interfaces.msg import ControllerStatus

    domain = fresh_domain()
    with RosNode(domain, "ctr_test_topic_talker") as ros:
        publisher = ros.node.create_publisher(ControllerStatus, "/ctr_test/status", 10)
        with publishing(publisher, _status, rate=20.0):
            # 5 s: this process's participant may announce itself only every 3 s (see graph.py).
            listing = ctr_process(domain, "topic", "list", "-t", "--spin-time", "5")
            info = ctr_process(
                domain, "topic", "info", "/ctr_test/status", "--json", "--spin-time", "5"
            )
            echo = ctr_process(
                domain, "topic", "echo", "ctr_test/status", "-n", "2"
            )  # relative name
            listed, info_out, echoed = finish(listing), finish(info), finish(echo)
    assert listed[0] == 0, listed[2]
    assert "/ctr_test/status [ctr_interfaces/msg/ControllerStatus]" in listed[1].splitlines()
    assert info_out[0] == 0, info_out[2]
    info_json = json.loads(info_out[1])
    assert info_json["types"] == ["ctr_interfaces/msg/ControllerStatus"]
    assert [p["node"] for p in info_json["publishers"]] == ["/ctr_test_topic_talker"]
    assert echoed[0] == 0, echoed[2]
    docs = [d for d in echoed[1].split("---\n") if d.strip()]
    assert len(docs) == 2
    first, second = (yaml.safe_load(d) for d in docs)
    assert list(first) == list(ControllerStatus.get_fields_and_field_types())
    assert second["step"] == first["step"] + 1  # consecutive messages, none dropped
    expected = _status(first["step"])
    assert first["estimated_force"] == expected.estimated_force
    assert first["header"] == {
        "stamp": {"sec": 100 + first["step"], "nanosec": 0},
        "frame_id": "world",
    }
    assert first["active_limits"] == ["tip_speed"] and first["in_contact"] is True


@pytest.mark.ros
def test_echo_json_once_with_type_given_and_unknown_topic():
    from std_msgs.msg import Float64MultiArray

    domain = fresh_domain()
    missing = ctr_process(domain, "topic", "echo", "/ctr_test/nobody", "--timeout", "1")
    with RosNode(domain, "ctr_test_topic_talker") as ros:
        publisher = ros.node.create_publisher(Float64MultiArray, "/ctr_test/array", 10)
        echo = ctr_process(
            domain,
            "topic",
            "echo",
            "/ctr_test/array",
            "std_msgs/msg/Float64MultiArray",
            "--once",
            "--json",
            "--field",
            "data",
        )
        with publishing(
            publisher, lambda i: Float64MultiArray(data=[0.5, -1.0, float(i)]), rate=20.0
        ):
            code, out, err = finish(echo)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 1 and json.loads(lines[0])[:2] == [0.5, -1.0]
    code, out, err = finish(missing)
    assert code == 1
    assert (
        "'/ctr_test/nobody' has no publisher after 1 s" in err and f"ROS_DOMAIN_ID={domain}" in err
    )


@pytest.mark.ros
@pytest.mark.integration
def test_pub_delivers_task_references():
    from ctr_interfaces.msg import TaskReference

    domain = fresh_domain()
    with RosNode(domain, "ctr_test_listener") as ros:
        received = []
        ros.node.create_subscription(TaskReference, "/ctr/reference", received.append, 10)
        started = time.time()
        pub = ctr_process(
            domain,
            "topic",
            "pub",
            "/ctr/reference",
            "ctr_interfaces/msg/TaskReference",
            "{desired_force: 0.0125, desired_position: -1.5e-3, "
            "header: {frame_id: world, stamp: now}}",
            "-t",
            "3",
            "-r",
            "20",
            "-w",
            "1",  # ros2's option: this listener is not the controller the wiring names
        )
        assert ros.spin_until(lambda: len(received) >= 3 or pub.poll() is not None, timeout=30)
        ros.spin_until(lambda: pub.poll() is not None, timeout=10)
        ros.spin_until(lambda: False, timeout=0.3)  # nothing more may arrive
        code, out, err = finish(pub)
    assert code == 0, err
    assert len(received) == 3
    for msg in received:
        assert (msg.desired_force, msg.desired_position, msg.desired_velocity) == (
            0.0125,
            -1.5e-3,
            0.0,
        )
        assert msg.header.frame_id == "world"
        assert started - 1 <= msg.header.stamp.sec <= time.time() + 1  # 'now' is the current time
    assert out.startswith("publisher: beginning loop") and out.count("publishing #") == 3


@pytest.mark.ros
def test_echo_with_a_type_ends_at_its_timeout():
    started = time.monotonic()
    echo = ctr_process(fresh_domain(), "topic", "echo", "/nope", "std_msgs/msg/String",
                       "--timeout", "1")
    code, out, err = finish(echo, timeout=30)
    assert code == 1 and out == ""
    assert "'/nope' has no publisher after 1 s" in err and "Traceback" not in err
    assert time.monotonic() - started < 15  # ~1 s plus the start of Python and ROS


@pytest.mark.ros
@pytest.mark.integration
def test_pub_waits_for_the_node_that_consumes_the_topic():
    """A recorder matches at once, the controller (the wiring's consumer of /ctr/reference)
    only 2 s later with a volatile subscription: --once must reach the controller."""
    from ctr_graph import topics
    from ctr_interfaces.msg import TaskReference

    domain = fresh_domain()
    with RosNode(domain, "ctr_test_recorder") as recorder:
        recorded = []
        recorder.node.create_subscription(
            TaskReference, topics.REFERENCE, recorded.append, topics.command_qos()
        )
        pub = ctr_process(domain, "topic", "pub", "--once", topics.REFERENCE,
                          "ctr_interfaces/msg/TaskReference", "{desired_force: 0.004}",
                          "--timeout", "30")
        recorder.spin_until(lambda: False, timeout=2.0)
        with RosNode(domain, "controller", namespace=topics.NAMESPACE) as controller:
            received = []
            controller.node.create_subscription(
                TaskReference, topics.REFERENCE, received.append, topics.command_qos()
            )
            assert controller.spin_until(lambda: received or pub.poll() is not None, timeout=30)
            controller.spin_until(lambda: pub.poll() is not None, timeout=10)
            code, out, err = finish(pub)
    assert code == 0, err
    assert [m.desired_force for m in received] == [0.004]
    assert "waiting for /ctr/controller on /ctr/reference" in err


def test_pub_says_when_nobody_received_it():
    done = ctr(fresh_domain(), "topic", "pub", "-w", "0", "--once", "/ctr_test/nobody",
               "std_msgs/msg/String", "{data: hello}", timeout=60)
    assert done.returncode == 1
    assert "nobody received the 1 message(s) on /ctr_test/nobody" in done.stderr


@pytest.mark.ros
@pytest.mark.integration
def test_hz_reports_the_publishing_rate_and_ctrl_c_exits_cleanly():
    from std_msgs.msg import Header

    domain = fresh_domain()
    with RosNode(domain, "ctr_test_metronome") as ros:
        publisher = ros.node.create_publisher(Header, "/ctr_test/tick", 10)
        with publishing(publisher, lambda i: Header(frame_id=str(i)), rate=50.0) as sent:
            measured = ctr_process(domain, "topic", "hz", "/ctr_test/tick", "-n", "4", "--json")
            watching = ctr_process(domain, "topic", "hz", "/ctr_test/tick")
            code, out, err = finish(measured)
            sent_by_then = sent[0]
            time.sleep(0.5)
            watching.send_signal(signal.SIGINT)
            ctrl_c = finish(watching, timeout=10)
    assert code == 0, err
    stats = json.loads(out)
    assert stats["rate_hz"] == pytest.approx(50.0, rel=0.2), stats
    assert 0 < stats["min_period_s"] <= 1 / stats["rate_hz"] <= stats["max_period_s"], stats
    assert 0 <= stats["std_period_s"] <= stats["max_period_s"] - stats["min_period_s"], stats
    assert 50 <= stats["messages"] <= sent_by_then, (stats, sent_by_then)
    assert ctrl_c[0] == 0, ctrl_c[2]
    assert "average rate:" in ctrl_c[1] and "window:" in ctrl_c[1], ctrl_c


def test_fast_discovery_profile_only_where_nothing_else_is_chosen():
    import xml.etree.ElementTree as ET

    from ctr_graph.session import fast_discovery_env

    env = fast_discovery_env({"RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"})
    root = ET.parse(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).getroot()
    period = root.find(".//{*}leaseAnnouncement")
    assert float(period.find("{*}sec").text) + float(period.find("{*}nanosec").text) * 1e-9 == 0.25
    assert fast_discovery_env({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}) == {}
    assert fast_discovery_env({"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}) == {}
    assert fast_discovery_env({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}) == {}


def test_topic_info_waits_for_the_names_of_the_nodes_behind_the_endpoints(monkeypatch, capsys):
    """An endpoint is discovered before its participant says which node it belongs to (rmw
    names it _NODE_NAME_UNKNOWN_): info waits within --spin-time until every node is named."""
    import argparse
    from types import SimpleNamespace

    from ctr_tools import topic as topic_cli

    qos = SimpleNamespace(reliability=SimpleNamespace(name="RELIABLE"),
                          durability=SimpleNamespace(name="VOLATILE"))

    def publisher(name, namespace):
        return SimpleNamespace(node_name=name, node_namespace=namespace, qos_profile=qos,
                               topic_type="ctr_interfaces/msg/ControllerStatus")

    class Node:
        asked = 0

        def get_publishers_info_by_topic(self, topic):
            Node.asked += 1
            return [publisher("_NODE_NAME_UNKNOWN_", "_NODE_NAMESPACE_UNKNOWN_") if
                    Node.asked <= 3 else publisher("talker", "/")]

        def get_subscriptions_info_by_topic(self, topic):
            return []

    class Session:
        node = Node()

        def __init__(self, purpose, domain_id):
            pass

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def full_name(self, name):
            return name

        def topic_types(self):
            return {"/ctr_test/status": ["ctr_interfaces/msg/ControllerStatus"]}

    monkeypatch.setattr(topic_cli, "CliSession", Session)
    args = argparse.Namespace(topic="/ctr_test/status", spin_time=5.0, json=True, verbose=False,
                              domain_id=None)
    assert topic_cli.topic_info(args) == 0
    shown = json.loads(capsys.readouterr().out)
    assert [p["node"] for p in shown["publishers"]] == ["/talker"] and Node.asked >= 4
