"""``ctr bag record|info|plot``: complete bags at 1 kHz, custom types read back, the tracking plot.

The recorder runs as a process (as ``scripts/launch.py --record`` or a second terminal would run
it) against publishers in this process, each test on its own ROS domain.
"""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from test_topic_cli import RosNode, ctr, ctr_process, finish, fresh_domain, paced, publishing


def _read_back(bag):
    """{topic: [(receive time ns, message)]} read with rosbags alone (types from the bag)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = {}
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, stamp, raw in reader.messages():
            out.setdefault(conn.topic, []).append((stamp, reader.deserialize(raw, conn.msgtype)))
    return out


def _wait_for(predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


# ============================================================================ record + info
@pytest.mark.ros
@pytest.mark.integration
def test_record_is_complete_at_1khz_with_custom_types(tmp_path):
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    from ctr_interfaces.msg import ControllerStatus

    domain, bag, count = fresh_domain(), tmp_path / "run", 1000
    recorder = ctr_process(domain, "bag", "record", "-o", bag, "-a", "--json")
    with RosNode(domain, "ctr_test_graph") as ros:
        # Created after the recorder started: it has to discover them while recording.
        pose_pub = ros.node.create_publisher(PoseStamped, "/ctr_test/tip_pose", 10)
        status_pub = ros.node.create_publisher(ControllerStatus, "/ctr_test/controller_status", 10)
        lossy_pub = ros.node.create_publisher(
            String,
            "/ctr_test/chatter",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
        )
        assert ros.wait_for_subscribers([pose_pub, status_pub, lossy_pub]), (
            "the recorder never subscribed"
        )
        graph_hash = str(
            ros.node.get_publishers_info_by_topic("/ctr_test/controller_status")[0].topic_type_hash
        )
        sent_at = time.time_ns()
        for i in paced(count, rate=1000.0):
            pose = PoseStamped()
            pose.header.stamp.sec, pose.header.stamp.nanosec = 7, i
            pose.header.frame_id = "world"
            pose.pose.position.y = i * 1e-6
            pose_pub.publish(pose)
            status_pub.publish(
                ControllerStatus(
                    architecture="partial_hybrid",
                    estimated_force=i * 1e-5,
                    position_error=-i * 1e-7,
                    in_contact=i % 2 == 1,
                    active_limits=["force_ceiling", "joint_q3"][: i % 3],
                    step=2**63 + i,
                    missed_cycles=i,
                )
            )
            if i % 10 == 0:
                lossy_pub.publish(String(data=f"tick {i}"))
        sent_until = time.time_ns()
        time.sleep(0.5)  # settle: let the last messages arrive before the stop
        recorder.send_signal(signal.SIGINT)
        code, out, err = finish(recorder, timeout=20)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["topics"]["/ctr_test/tip_pose"]["count"] == count
    assert summary["topics"]["/ctr_test/controller_status"]["count"] == count

    info = ctr(domain, "bag", "info", bag, "--json")
    assert info.returncode == 0, info.stderr
    info = json.loads(info.stdout)
    topics = {t["name"]: t for t in info["topics"]}
    assert info["storage"] == "mcap" and info["files"] == ["run.mcap"]
    assert topics["/ctr_test/tip_pose"]["count"] == count
    assert topics["/ctr_test/controller_status"]["count"] == count
    assert topics["/ctr_test/controller_status"]["type"] == "ctr_interfaces/msg/ControllerStatus"
    assert (
        0.9 * count / 10 <= topics["/ctr_test/chatter"]["count"] <= count / 10
    )  # best effort: matched
    assert 0.9 <= info["duration_s"] <= (sent_until - sent_at) * 1e-9 + 0.1
    assert sent_at <= info["start_s"] * 1e9 and info["end_s"] * 1e9 <= sent_until + 0.5e9

    # Read back with rosbags alone, the custom type from the definition stored in the bag.
    back = _read_back(bag)
    poses, statuses = back["/ctr_test/tip_pose"], back["/ctr_test/controller_status"]
    assert [m.header.stamp.nanosec for _, m in poses] == list(range(count))  # all, in order
    assert all(
        m.pose.position.y == i * 1e-6 and m.header.frame_id == "world"
        for i, (_, m) in enumerate(poses)
    )
    for i, (_, m) in enumerate(statuses):
        assert (m.architecture, m.estimated_force, m.position_error) == (
            "partial_hybrid",
            i * 1e-5,
            -i * 1e-7,
        )
        assert (m.in_contact, list(m.active_limits)) == (
            i % 2 == 1,
            ["force_ceiling", "joint_q3"][: i % 3],
        )
        assert (m.step, m.missed_cycles) == (2**63 + i, i)
    stamps = [t for t, _ in poses]
    assert stamps == sorted(stamps) and sent_at <= stamps[0] and stamps[-1] <= sent_until + 0.5e9
    assert back["/ctr_test/chatter"][0][1].data.startswith("tick ")

    import yaml

    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    by_name = {
        t["topic_metadata"]["name"]: t["topic_metadata"]
        for t in metadata["topics_with_message_count"]
    }
    assert by_name["/ctr_test/controller_status"]["type_description_hash"] == graph_hash
    assert (
        "reliability: 2" in by_name["/ctr_test/chatter"]["offered_qos_profiles"]
    )  # best effort offered


@pytest.mark.ros
@pytest.mark.integration
def test_record_selected_topics_until_duration_and_sigterm(tmp_path):
    from std_msgs.msg import Float64

    domain = fresh_domain()
    timed = ctr_process(
        domain, "bag", "record", "/ctr_test/wanted", "-o", tmp_path / "timed", "--duration", "4",
        "--json",
    )
    # ros2 bag record's names: -e includes by regex, -x excludes
    terminated = ctr_process(
        domain, "bag", "record", "-o", tmp_path / "terminated", "-e", "^/ctr_test/", "-x", "other"
    )
    with RosNode(domain, "ctr_test_graph") as ros:
        wanted = ros.node.create_publisher(Float64, "/ctr_test/wanted", 10)
        other = ros.node.create_publisher(Float64, "/ctr_test/other", 10)
        with (
            publishing(wanted, lambda i: Float64(data=float(i)), rate=100.0),
            publishing(other, lambda i: Float64(data=-1.0), rate=100.0),
        ):
            assert ros.wait_for_subscribers([wanted])
            started = time.monotonic()
            code, out, err = finish(timed, timeout=20)
            stopped_after = time.monotonic() - started
            terminated.send_signal(signal.SIGTERM)
            term = finish(terminated, timeout=20)
    assert code == 0, err
    assert (
        stopped_after < 4.0 + 1.0
    )  # --duration counts from the recorder's start, before the match
    summary = json.loads(out)
    assert list(summary["topics"]) == ["/ctr_test/wanted"]
    values = [m.data for _, m in _read_back(tmp_path / "timed")["/ctr_test/wanted"]]
    assert len(values) > 50 and values == [
        float(v) for v in range(int(values[0]), int(values[0]) + len(values))
    ]
    assert term[0] == 0, term[2]
    recorded = _read_back(tmp_path / "terminated")
    assert set(recorded) == {"/ctr_test/wanted"}  # not /rosout, /parameter_events, other


def test_record_and_info_refuse_bad_input(tmp_path):
    existing = tmp_path / "exists"
    existing.mkdir()
    done = ctr(fresh_domain(), "bag", "record", "-o", existing, "-a", timeout=30)
    assert done.returncode == 2 and "exists already" in done.stderr
    done = ctr(fresh_domain(), "bag", "record", "-o", tmp_path / "new", timeout=30)
    assert done.returncode == 2 and "-a" in done.stderr
    done = ctr(fresh_domain(), "bag", "record", "-o", tmp_path / "new", "-e", "(", timeout=30)
    assert done.returncode == 2 and "-e/--regex: '(' is not a regular expression" in done.stderr
    done = ctr(fresh_domain(), "bag", "record", "/a", "-x", "b", timeout=30)
    assert done.returncode == 2 and "leave topics out of -a or -e" in done.stderr
    done = ctr(fresh_domain(), "bag", "info", existing, "--json", timeout=30)
    assert done.returncode == 2 and "no metadata.yaml" in json.loads(done.stdout)["error"]


def test_custom_types_described_like_rosidl():
    """Definitions registered from .msg files and from the classes hash like rosidl's own."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from ctr_tools.messages import get_message
    from ctr_tools.typestore import BagTypes, _share_dirs, msg_text_from_class

    share = next(d for d in _share_dirs("ctr_interfaces") if d.is_dir())
    names = sorted(p.stem for p in (share / "msg").glob("*.msg"))
    assert {"ControllerStatus", "TaskReference", "TipDeflection"} <= set(names)
    types = BagTypes()
    for name in names:
        type_name = f"ctr_interfaces/msg/{name}"
        rosidl_hash = json.loads((share / "msg" / f"{name}.json").read_text())["type_hashes"][0][
            "hash_string"
        ]
        assert types.definition(type_name)[1] == rosidl_hash
        from_class = get_typestore(Stores.ROS2_JAZZY)
        from_class.register(
            get_types_from_msg(msg_text_from_class(get_message(type_name)), type_name)
        )
        assert from_class.hash_rihs01(type_name) == rosidl_hash


# ============================================================================ plot
# Two generations of ControllerStatus, so the plot is tested against both, whatever is installed.
STATUS_ERRORS_ONLY = (
    "std_msgs/Header header\nstring architecture\nstring working_mode\nfloat64 estimated_force\n"
    "float64 force_error\nfloat64 position_error\nbool in_contact\nstring[] active_limits\n"
)
STATUS_WITH_DESIRED = (
    "std_msgs/Header header\nstring architecture\nfloat64 estimated_force\nfloat64 force_error\n"
    "float64 position_error\nfloat64 desired_force\nfloat64 desired_position\n"
    "float64 commanded_force\n"
    "bool in_contact\nstring[] active_limits\n"
)


GAP_OFFSET = 40e-6  # m: what the statuses in a gap ask for beyond the others


def _synthetic_run(path, variant, settle_time, rate=1000.0, duration=2.0, contact_at=0.1,
                   gap=None):
    """A bag as the graph records it, with known errors: force 5 uN sin(7t), position 2 um cos(3t).

    Stamps are simulation time from 0, receive times jitter. Variants:
    ``errors``: the status reports errors only (desired = estimated + force_error, tracked +
    position_error); ``desired_fields``: the status type carries desired_force/desired_position
    and its error fields are wrong on purpose; ``true_pose``: the tracked tip is 30 um off the true
    one (/ctr/true_tip_pose), and the actual position must be the true one.
    ``gap=(start, stop)``: the truth topics miss the ticks in [start, stop) (a recording that
    started late or lost them), while the statuses there ask for a position 40 um away: a builder
    that bridges the gap with the last truth reports ~40 um.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_types_from_msg

    from ctr_tools.typestore import BagTypes

    store = BagTypes()
    status_type = "ctr_interfaces/msg/ControllerStatus"
    definition = STATUS_WITH_DESIRED if variant == "desired_fields" else STATUS_ERRORS_ONLY
    store.store.register(get_types_from_msg(definition, status_type))
    ts, T = store.store, store.store.types
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    topics = {
        "/ctr/controller_status": status_type,
        "/ctr/true_wrench": "geometry_msgs/msg/WrenchStamped",
        "/ctr/tip_pose": "geometry_msgs/msg/PoseStamped",
    }
    if variant == "true_pose":
        topics["/ctr/true_tip_pose"] = "geometry_msgs/msg/PoseStamped"
    conns = {
        topic: writer.add_connection(topic, kind, typestore=ts) for topic, kind in topics.items()
    }
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)

    def pose(header, y):
        return T["geometry_msgs/msg/PoseStamped"](
            header=header,
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=1e-3, y=y, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )

    for k in range(int(duration * rate)):
        t = k / rate
        sec, nanosec = divmod(k * int(1e9 / rate), 1_000_000_000)
        header = T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec), frame_id="world"
        )
        desired_force = 3e-3 * (1 - math.exp(-t / 0.5))
        true_force = desired_force - 5e-6 * math.sin(7 * t)
        estimated = true_force + 1e-6
        desired_y = 1e-4 * math.cos(2 * math.pi * t / 4)
        y = desired_y - 2e-6 * math.cos(3 * t)
        in_gap = gap is not None and gap[0] <= t < gap[1]
        if in_gap:
            desired_y += GAP_OFFSET
        tracked_y = y + 3e-5 if variant == "true_pose" else y
        common = dict(
            header=header,
            architecture="hybrid",
            estimated_force=estimated,
            in_contact=t >= contact_at - 1e-12,
        )
        if variant == "desired_fields":
            status = T[status_type](
                **common,
                desired_force=desired_force,
                desired_position=desired_y,
                commanded_force=desired_force + 1e-4,
                force_error=0.0,
                position_error=0.0,
                active_limits=["tip_speed"] if 500 <= k < 510 else [],
            )
        else:
            status = T[status_type](
                **common,
                working_mode="contact",
                force_error=desired_force - estimated,
                position_error=desired_y - tracked_y,
                active_limits=[],
            )
        messages = {
            "/ctr/controller_status": status,
            "/ctr/tip_pose": pose(header, tracked_y),
            "/ctr/true_wrench": T["geometry_msgs/msg/WrenchStamped"](
                header=header,
                wrench=T["geometry_msgs/msg/Wrench"](
                    force=T["geometry_msgs/msg/Vector3"](x=-true_force, y=0.0, z=0.0), torque=zero
                ),
            ),
            "/ctr/true_tip_pose": pose(header, y),
        }
        received = 1_800_000_000 * 10**9 + int(t * 1e9) + 300_000 + (k % 7) * 10_000
        for topic, conn in conns.items():
            if in_gap and topic != "/ctr/controller_status":
                continue
            writer.write(conn, received, ts.serialize_cdr(messages[topic], conn.msgtype))
    writer.close()

    time_s = np.arange(int(duration * rate)) / rate
    paired = np.ones(time_s.size, bool) if gap is None else (time_s < gap[0]) | (time_s >= gap[1])
    counted = (time_s >= contact_at + settle_time - 1e-9) & paired
    touchdown = (time_s >= contact_at - 1e-9) & ~counted & paired
    force_error = 5e-6 * np.sin(7 * time_s)
    position_error = 2e-6 * np.cos(3 * time_s)
    expected = {
        "max_force_error": np.abs(force_error[counted]).max(),
        "rms_force_error": np.sqrt(np.mean(force_error[counted] ** 2)),
        "max_position_error": np.abs(position_error[counted]).max(),
        "rms_position_error": np.sqrt(np.mean(position_error[counted] ** 2)),
        "max_estimation_error": 1e-6,
        "contact_time": contact_at,
        "errors_from": contact_at + settle_time,
        "max_true_force": np.max((3e-3 * (1 - np.exp(-time_s / 0.5)) - force_error)[paired]),
        "contact_lost_ticks": 0,
    }
    if touchdown.any():
        expected["touchdown_max_force_error"] = np.abs(force_error[touchdown]).max()
    return expected


@pytest.mark.parametrize(
    "variant, settle",
    [
        ("errors", ["--settle-time", "0"]),
        ("desired_fields", []),
        ("true_pose", ["--scenario", "case1-soft-a"]),
    ],
)
def test_plot_tracking_errors_from_a_bag(tmp_path, variant, settle):
    from ctr_controller.scenario import load_scenario

    settle_time = {"--settle-time": 0.0, "--scenario": None}.get(settle[0] if settle else None, 0.1)
    if settle_time is None:
        settle_time = load_scenario("case1-soft-a").settle_time
    bag = tmp_path / "run"
    expected = _synthetic_run(bag, variant, settle_time)
    plot = tmp_path / "fig" / "tracking.png"
    done = ctr(fresh_domain(), "bag", "plot", bag, "-o", plot, "--json", *settle, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["settle_time"] == settle_time
    for key, value in expected.items():
        assert result[key] == pytest.approx(value, rel=1e-6, abs=1e-12), key
    if variant == "desired_fields":
        assert result["saturation_ticks"] == {"tip_speed": 10}
        assert result["max_commanded_force"] == pytest.approx(
            3e-3 * (1 - math.exp(-1.999 / 0.5)) + 1e-4
        )
    else:  # the older status has no commanded force
        assert result["saturated"] is False and result["max_commanded_force"] is None
    sources = result["sources"]
    assert sources["time"] == "header stamps" and sources["start_time_s"] == 0.0
    assert ("desired_force" in sources["desired"]) == (variant == "desired_fields")
    assert sources["actual_position"].startswith(
        "/ctr/true_tip_pose" if variant == "true_pose" else "/ctr/tip_pose"
    )
    assert result["samples"] == 2000 and result["duration"] == pytest.approx(1.999)
    assert plot.stat().st_size > 20_000 and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_names_the_missing_topic(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "partial"
    writer = Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    writer.add_connection(
        "/ctr/true_wrench",
        "geometry_msgs/msg/WrenchStamped",
        typestore=get_typestore(Stores.ROS2_JAZZY),
    )
    writer.close()
    done = ctr(fresh_domain(), "bag", "plot", bag, timeout=60)
    assert done.returncode == 2
    assert "no status messages on /ctr/controller_status" in done.stderr


def test_record_at_realtime_priority(tmp_path):
    done = ctr(
        fresh_domain(), "bag", "record", "-o", tmp_path / "bad", "-a", "--rt-priority", "100",
        timeout=30,
    )
    assert done.returncode == 2
    assert "--rt-priority: expected 0 (normal scheduling) or 1-99, got 100" in done.stderr
    from ctr_graph.runtime import realtime_priority_allowed

    if not realtime_priority_allowed(1):
        pytest.skip("this system refuses SCHED_FIFO")
    import os

    recorder = ctr_process(
        fresh_domain(),
        "bag",
        "record",
        "-o",
        tmp_path / "rt",
        "-a",
        "--rt-priority",
        "5",
        "--duration",
        "3",
        "--json",
    )
    try:
        assert _wait_for(
            lambda: (
                recorder.poll() is not None or os.sched_getscheduler(recorder.pid) == os.SCHED_FIFO
            ),
            timeout=20,
        )
        assert os.sched_getparam(recorder.pid).sched_priority == 5
    finally:
        code, out, err = finish(recorder, timeout=20)
    assert code == 0, err
    assert (
        json.loads(out)["path"] == str(tmp_path / "rt")
        and (tmp_path / "rt" / "metadata.yaml").is_file()
    )


# ============================================================================ gaps, damage, reindex
def test_plot_does_not_bridge_a_gap(tmp_path):
    """A recording without the truth for 0.35 s: only the ticks with both count, and the error is
    the one of those ticks (a builder holding the last truth over the gap reports ~40 um)."""
    from ctr_tools.plot import tracking_series

    bag, gap = tmp_path / "gappy", (0.8, 1.15)
    expected = _synthetic_run(bag, "desired_fields", 0.1, gap=gap)
    done = ctr(fresh_domain(), "bag", "plot", bag, "--json", timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    for key in ("max_position_error", "rms_position_error", "max_force_error", "max_true_force"):
        assert result[key] == pytest.approx(expected[key], rel=1e-6, abs=1e-12), key
    assert result["max_position_error"] < GAP_OFFSET / 10
    assert result["samples"] == 2000 - 350
    evaluation, _ = tracking_series(bag)
    t = evaluation.series["time_s"]
    assert not np.any((t >= gap[0]) & (t < gap[1]))
    assert np.max(np.diff(t)) == pytest.approx(gap[1] - gap[0] + 1e-3)  # the gap stays a gap


def _first_message_length_at(data: bytes) -> int:
    """Offset of the length field of the first message record inside the first chunk."""
    import struct

    at = 8  # magic
    while data[at] != 0x06:
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    body = at + 9
    compression = struct.unpack_from("<I", data, body + 28)[0]
    inner = body + 32 + compression + 8
    while data[inner] != 0x05:
        inner += 9 + struct.unpack_from("<Q", data, inner + 1)[0]
    return inner + 1


def _damage(bag: Path, how: str) -> None:
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    metadata = bag / "metadata.yaml"
    if how == "truncated":
        mcap.write_bytes(data[: len(data) * 6 // 10])
    elif how == "empty":
        mcap.write_bytes(b"")
    elif how == "bit_flipped":
        data[_first_message_length_at(bytes(data)) + 5] ^= 0x10  # one bit of a record length
        mcap.write_bytes(bytes(data))
    elif how == "flipped_strings":
        for at in range(1000, len(data) - 100, 4096):  # a bit in every 4 KiB of data
            data[at] ^= 0x80
        mcap.write_bytes(bytes(data))
    elif how == "binary_metadata":
        metadata.write_bytes(b"\x00\xff\xfe" * 10)
    elif how == "list_metadata":
        metadata.write_text("- rosbag2_bagfile_information\n")
    elif how == "missing_file":
        metadata.write_text(metadata.read_text().replace(mcap.name, "gone.mcap"))
    elif how == "no_metadata":
        metadata.unlink()


@pytest.mark.parametrize("how, fragment", [
    ("truncated", "truncated or corrupt"),
    ("empty", "truncated or corrupt"),
    ("bit_flipped", "truncated or corrupt"),
    ("flipped_strings", "damaged"),
    ("binary_metadata", "metadata.yaml is not rosbag2 metadata"),
    ("list_metadata", "metadata.yaml is not rosbag2 metadata"),
    ("missing_file", "names gone.mcap, which is missing"),
    ("no_metadata", "ctr bag reindex"),
])
def test_damaged_bags_are_one_line_errors(tmp_path, how, fragment):
    bag = tmp_path / "run"
    _synthetic_run(bag, "desired_fields", 0.1, duration=0.5)
    _damage(bag, how)
    for command in ("info", "plot"):
        done = ctr(fresh_domain(), "bag", command, bag, timeout=120)
        assert done.returncode == 2, (command, done.stdout, done.stderr)
        assert "Traceback" not in done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "bag " in lines[0] and fragment in lines[0], (command, lines)
    assert not (bag / "tracking.png").exists()


def test_reindex_rebuilds_a_bag_without_metadata(tmp_path):
    bag = tmp_path / "run"
    _synthetic_run(bag, "desired_fields", 0.1, duration=0.5)
    before = ctr(fresh_domain(), "bag", "plot", bag, "-o", tmp_path / "a.png", "--json")
    assert before.returncode == 0, before.stderr
    (bag / "metadata.yaml").unlink()
    done = ctr(fresh_domain(), "bag", "reindex", bag, "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["complete"] is True and summary["messages"] == 3 * 500
    import yaml

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 8 and meta["relative_file_paths"] == ["run.mcap"]
    assert (bag / "run.mcap.orig").is_file()
    after = ctr(fresh_domain(), "bag", "plot", bag, "-o", tmp_path / "b.png", "--json")
    assert after.returncode == 0, after.stderr
    drop = ("plot",)
    assert {k: v for k, v in json.loads(after.stdout).items() if k not in drop} == {
        k: v for k, v in json.loads(before.stdout).items() if k not in drop
    }


@pytest.mark.ros
@pytest.mark.integration
def test_reindex_recovers_a_killed_recording(tmp_path):
    """SIGKILL the recorder mid-run (no index, no metadata): reindex recovers every message the
    file holds whole, in order, and the bag reads again."""
    from std_msgs.msg import String

    domain, bag = fresh_domain(), tmp_path / "killed"
    recorder = ctr_process(domain, "bag", "record", "-o", bag, "/ctr_test/bulk")
    padding = "x" * 20_000  # 4 MB/s: rosbags writes a 1 MiB chunk every ~0.25 s
    with RosNode(domain, "ctr_test_graph") as ros:
        pub = ros.node.create_publisher(String, "/ctr_test/bulk", 100)
        assert ros.wait_for_subscribers([pub])
        for i in paced(600, rate=200.0):
            pub.publish(String(data=f"{i}:{padding}"))
        time.sleep(0.5)
        recorder.send_signal(signal.SIGKILL)
        finish(recorder, timeout=20)
    info = ctr(domain, "bag", "info", bag)
    assert info.returncode == 2 and "ctr bag reindex" in info.stderr
    done = ctr(domain, "bag", "reindex", bag, "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["complete"] is False and 100 <= summary["messages"] <= 600
    info = ctr(domain, "bag", "info", bag, "--json")
    assert info.returncode == 0, info.stderr
    assert json.loads(info.stdout)["messages"] == summary["messages"]
    numbers = [int(m.data.split(":")[0]) for _, m in _read_back(bag)["/ctr_test/bulk"]]
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))


def test_the_recorder_freezes_its_heap_once_built_and_before_its_priority(tmp_path, monkeypatch):
    """A collection of the oldest generation of the recorder's heap took up to 70 ms and
    stopped its receiving for as long: a gap in a bag of the composed loop. Once the recorder
    is built, and before it takes its real-time priority, what exists is frozen and the cyclic
    collector off (``ctr_graph.runtime.freeze_heap``; a recording leaves no more cycles the
    longer it runs: 1 614 unreachable objects at the end of a 10 s and of a 40 s run)."""
    from ctr_graph import runtime
    from ctr_tools import record
    from ctr_tools.cli import build_parser

    calls = []
    built = record.Recorder.__init__

    def recorder(self, *args, **kwargs):
        built(self, *args, **kwargs)
        calls.append("built")

    monkeypatch.setattr(record.Recorder, "__init__", recorder)
    monkeypatch.setattr(runtime, "freeze_heap", lambda: calls.append("frozen"))
    monkeypatch.setattr(runtime, "set_realtime_priority",
                        lambda *args, **kwargs: calls.append("priority"))
    args = build_parser().parse_args(["bag", "record", "-o", str(tmp_path / "bag"), "-a",
                                      "--duration", "0.2", "--domain-id", str(fresh_domain())])
    assert record.bag_record(args) == 0
    assert calls == ["built", "frozen", "priority"]
    assert (tmp_path / "bag" / "metadata.yaml").is_file()
