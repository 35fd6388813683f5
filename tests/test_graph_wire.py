"""ctr_graph.wire (per-tick messages as CDR templates) and the small graph utilities."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from ctr_graph import cdr, rowlog, runtime, topics, wire
from ctr_interfaces.msg import TipDeflection, WrenchEstimate

RNG = np.random.default_rng(7)


def _values(layout):
    """Random values of the right kinds for a layout's fields."""
    values = []
    for path, packer in zip(layout.fields, layout.structs):
        if packer.format == "<?":
            values.append(bool(RNG.integers(0, 2)))
        elif path.endswith(("sec", "nanosec", "iterations")):
            values.append(int(RNG.integers(0, 10**9)))
        else:
            values.append(float(RNG.normal()))
    return tuple(values)


def _get(msg, path):
    obj = msg
    for name in path.split("."):
        if name.endswith("]"):
            name, index = name[:-1].split("[")
            obj = getattr(obj, name)[int(index)]
        else:
            obj = getattr(obj, name)
    return obj


LAYOUTS = {
    "joint_state": (wire.joint_state_layout, JointState),
    "pose_world": (lambda: wire.planar_pose_layout("world"), PoseStamped),
    "wrench_base": (lambda: wire.planar_wrench_layout("tube_base"), WrenchStamped),
    "clock": (wire.clock_layout, Clock),
    "estimate": (lambda: wire.wrench_estimate_layout("proposed"), WrenchEstimate),
    "deflection": (wire.tip_deflection_layout, TipDeflection),
    # fields in another order than the message's, and a nonzero constant (the frame) between
    "pose_shuffled": (lambda: wire.Layout(
        PoseStamped(header=Header(frame_id="world")),
        ("pose.orientation.w", "header.stamp.nanosec", "pose.position.x", "header.stamp.sec",
         "pose.orientation.z", "pose.position.y")), PoseStamped),
}


def test_neighbouring_fields_pack_as_one_run_and_constants_split_runs():
    runs = [(offset, packer.format) for offset, packer, _, _ in
            LAYOUTS["pose_shuffled"][0]()._runs]
    # the stamp; the frame; x, y, then z = qx = qy = 0 (pad bytes), qz, qw
    assert [fmt for _, fmt in runs] == ["<II", "<dd24xdd"]


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_pack_is_what_rclpy_reads(name):
    factory, msg_type = LAYOUTS[name]
    layout = factory()
    values = _values(layout)
    msg = deserialize_message(layout.pack(*values), msg_type)
    for path, value in zip(layout.fields, values):
        assert _get(msg, path) == value, path


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_unpack_reads_what_rclpy_writes(name):
    """Bytes from rclpy's serializer (its own padding bytes) take the fast path."""
    factory, msg_type = LAYOUTS[name]
    layout = factory()
    values = _values(layout)
    msg = deserialize_message(layout.pack(*values), msg_type)
    again = serialize_message(msg)
    assert layout.unpack(again) == values
    # padding bytes may hold anything
    noisy = bytearray(again)
    for begin, end in _padding(layout):
        noisy[begin:end] = bytes(RNG.integers(0, 256, end - begin, dtype=np.uint8))
    assert layout.unpack(bytes(noisy)) == values


def _padding(layout):
    """Byte ranges that are neither fields nor checked constants."""
    used = np.zeros(layout.size, bool)
    for offset, packer in zip(layout.offsets, layout.structs):
        used[offset:offset + packer.size] = True
    for begin, end, _ in layout.constant:
        used[begin:end] = True
    free = np.flatnonzero(~used)
    return [(int(i), int(i) + 1) for i in free]


def test_padding_is_found_after_strings():
    layout = wire.planar_pose_layout("world")   # "world\0" ends 6 bytes short of 8
    assert len(_padding(layout)) > 0


def test_other_layouts_are_refused_not_misread():
    joints = wire.joint_state_layout()
    other_names = serialize_message(JointState(name=["a", "b", "c"], position=[1.0, 2.0, 3.0]))
    assert joints.unpack(other_names) is None
    four = serialize_message(JointState(name=["q1", "q2", "q3", "q4"], position=[1.0] * 4))
    assert joints.unpack(four) is None
    with_velocity = JointState(name=["q1", "q2", "q3"], position=[1.0, 2.0, 3.0],
                               velocity=[0.0, 0.0, 0.0])
    assert joints.unpack(serialize_message(with_velocity)) is None
    pose = wire.planar_pose_layout("world")
    other_frame = PoseStamped()
    other_frame.header.frame_id = "tube_base"
    assert pose.unpack(serialize_message(other_frame)) is None
    lifted = PoseStamped()
    lifted.header.frame_id = "world"
    lifted.pose.position.z = 1e-3
    assert pose.unpack(serialize_message(lifted)) is None


def test_decoders_name_the_problem():
    joints = wire.joint_state_layout()
    with pytest.raises(wire.BadMessage, match="joint names"):
        wire.decode_joint_state(joints, serialize_message(
            JointState(name=["x"], position=[0.0])))
    with pytest.raises(wire.BadMessage, match="non-finite"):
        wire.decode_joint_state(joints, joints.pack(0, 0, 0.01, math.nan, 0.02))
    sec, nanosec, values = wire.decode_joint_state(
        joints, serialize_message(JointState(name=["q1", "q2", "q3"], position=[1.0, 2.0, 3.0])))
    assert values.tolist() == [1.0, 2.0, 3.0]
    pose = wire.planar_pose_layout("world")
    with pytest.raises(wire.BadMessage, match="frame"):
        msg = PoseStamped()
        msg.header.frame_id = "map"
        wire.decode_planar_pose(pose, serialize_message(msg), "world")
    theta = 0.7
    qz, qw = wire.planar_orientation(theta)
    assert wire.decode_planar_pose(pose, pose.pack(1, 2, 0.3, -0.4, qz, qw),
                                         "world")[4] == pytest.approx(theta, abs=1e-15)


def test_path_layout_packs_a_path():
    layout = wire.planar_path_layout("world", 5)
    values = [3, 4]
    for i in range(5):
        values += [3, 4, 0.1 * i, -0.2 * i, 0.0, 1.0]
    msg = deserialize_message(layout.pack(*values), Path)
    assert msg.header.frame_id == "world" and len(msg.poses) == 5
    assert msg.poses[4].pose.position.x == pytest.approx(0.4)
    assert msg.poses[4].header.frame_id == "world" and msg.poses[4].header.stamp.sec == 3
    with pytest.raises(TypeError):
        layout.unpack(layout.pack(*values))


def test_split_time_and_stamps():
    assert wire.split_time(0.0) == (0, 0)
    assert wire.split_time(1.000000001) == (1, 1)
    assert wire.split_time(2.9999999996) == (3, 0)
    stamp = wire.to_stamp(12.345678901, Clock().clock)
    assert (stamp.sec, stamp.nanosec) == (12, 345678901)
    assert wire.from_stamp(stamp) == pytest.approx(12.345678901, abs=1e-12)


def test_latency_histogram_percentiles():
    samples = RNG.gamma(4.0, 2.5e-4, 20000)
    histogram = runtime.LatencyHistogram()
    for value in samples:
        histogram.add(value)
    for q in (50, 99):
        assert histogram.percentile(q) == pytest.approx(np.percentile(samples, q),
                                                        abs=runtime.LatencyHistogram.BIN)
    assert histogram.max == samples.max() and histogram.count == samples.size
    assert runtime.LatencyHistogram().percentile(50) is None
    # on a bin edge the count is exact; between edges, from the next edge on
    for edge in (1e-3, 2.5e-3):
        assert histogram.count_over(edge) == (samples >= edge).sum()
    assert histogram.count_over(1.205e-3) == (samples >= 1.21e-3).sum()
    assert histogram.count_over(1.0) == 0 and histogram.count_over(0.0) == samples.size


def test_row_log_streams_blocks(tmp_path):
    path = tmp_path / "log"
    schema = rowlog.LogSchema(("stamp_ns", "a", "phase", "limits"), coded=("phase",),
                              flags=("limits",))
    names = {"phase": ["approach", "contact"], "limits": ["tip_speed", "hold", "other"]}
    log = rowlog.RowLog(schema, path, names)
    for i in range(rowlog.RowLog.BLOCK + 11):
        log.add(stamp_ns=i * 1_000_000, a=2.0 * i, phase=("approach", "contact")[i % 2],
                limits=("hold", "unknown") if i == 3 else ())
    # a node killed now has written its full blocks
    data = rowlog.read_row_log(path)
    assert data["stamp_ns"].tolist() == [i * 1_000_000 for i in range(rowlog.RowLog.BLOCK)]
    log.close()
    data = rowlog.read_row_log(path)
    assert data["stamp_ns"].size == rowlog.RowLog.BLOCK + 11 and data["a"][-1] == 2.0 * 260
    assert list(data["phase"][:3]) == ["approach", "contact", "approach"]
    assert data["limits"][3] == ("hold", "other") and data["limits"][4] == ()
    with open(path, "ab") as stream:    # a row torn by a kill is dropped, not misread
        stream.write(b"\x00" * 5)
    assert rowlog.read_row_log(path)["a"].size == rowlog.RowLog.BLOCK + 11
    off = rowlog.RowLog(rowlog.LogSchema(("a",)))
    off.add(a=1.0)
    off.close()
    assert off.count == 0
    with pytest.raises(ValueError, match="names"):
        rowlog.RowLog(schema, None)


def test_qos_profiles():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    realtime, lockstep = topics.stream_qos("realtime"), topics.stream_qos("lockstep")
    assert realtime.reliability == ReliabilityPolicy.BEST_EFFORT and realtime.depth == 1
    assert lockstep.reliability == ReliabilityPolicy.RELIABLE
    assert lockstep.durability == DurabilityPolicy.TRANSIENT_LOCAL
    with pytest.raises(ValueError, match="realtime"):
        topics.stream_qos("fast")


def test_joint_messages_of_another_run_are_refused():
    ours, theirs = wire.joint_state_layout("a1"), wire.joint_state_layout("b2")
    sec, nanosec, values = wire.decode_joint_state(ours, ours.pack(1, 5, 0.01, -0.3, 0.02))
    assert (sec, nanosec) == (1, 5) and values.tolist() == [0.01, -0.3, 0.02]
    with pytest.raises(wire.BadMessage, match="another run"):
        wire.decode_joint_state(ours, theirs.pack(1, 5, 0.01, -0.3, 0.02))


def test_run_namespaces_and_who_is_foreign():
    assert topics.run_namespace("") == "/ctr"
    assert topics.run_namespace("ab12") == "/ctr/run_ab12"
    assert topics.run_of("/ctr/run_ab12") == "ab12"
    with pytest.raises(ValueError, match="run id"):
        topics.run_namespace("a-b")
    own = topics.run_namespace("ab12")
    assert topics.is_foreign("/ctr/run_cd34", own) and topics.is_foreign("/ctr", own)
    assert not topics.is_foreign(own, own) and not topics.is_foreign("/", own)


def test_estimate_fields_read_the_slow_way_equal_the_fast_way():
    """A WrenchEstimate of another method's name goes the ordinary way: same values."""
    fast = wire.wrench_estimate_layout("proposed")
    values = _values(fast)
    msg = deserialize_message(fast.pack(*values), WrenchEstimate)
    msg.method = "model"
    other = serialize_message(msg)
    assert fast.unpack(other) is None
    assert wire.wrench_estimate_values(deserialize_message(other, WrenchEstimate)) == values
    assert "covariance[8]" in fast.fields and "mismatch" in fast.fields


def test_a_position_only_pose_keeps_no_orientation():
    layout = wire.planar_pose_layout("world")
    data = layout.pack(1, 2, 0.01, -0.002, *wire.planar_orientation(math.nan))
    msg = deserialize_message(data, PoseStamped)
    assert (msg.pose.orientation.z, msg.pose.orientation.w) == (0.0, 0.0)
    sec, nanosec, x, y, theta = wire.decode_planar_pose(layout, data, "world",
                                                       position_only=True)
    assert (sec, nanosec, x, y) == (1, 2, 0.01, -0.002) and math.isnan(theta)
    with pytest.raises(wire.BadMessage, match="zero quaternion"):   # not from a full pose tracker
        wire.decode_planar_pose(layout, data, "world")


def test_tracker_schedule_is_the_trackers():
    """The ticks with a frame are the ticks ctr_sim's tracker delivers a sample on."""
    from ctr_graph.pairing import TrackerSchedule
    from ctr_sim.tracker import Tracker, TrackerModel

    for rate, latency in ((None, 0.0), (250.0, 0.0), (200.0, 0.005), (60.0, 0.02)):
        tracker = Tracker(TrackerModel(rate=rate, latency=latency), 1e-3)
        schedule = TrackerSchedule(tracker.period_ticks, tracker.latency_ticks)
        delivered = [tracker.observe(1e-3 * k, np.zeros(3)).fresh for k in range(200)]
        assert delivered == [schedule.due(k) for k in range(200)], (rate, latency)
    lossy = TrackerSchedule(5, 2, lossy=True)
    frame = (0.001, (0.01, 0.0, 0.1))
    assert lossy.fresh(frame, None) and not lossy.fresh(frame, frame)
    assert TrackerSchedule(5, 2).fresh(frame, frame)   # lossless: every frame is new
    with pytest.raises(ValueError, match="period_ticks"):
        TrackerSchedule(0)


_SPIN_AND_REPORT_GC = """
import gc, sys
from rclpy.node import Node
from ctr_graph import runtime

class Probe(Node):
    NODE_NAME = "gc_probe"
    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.done = False
        self.create_timer(0.01, self.check)
    def check(self):
        print("enabled" if gc.isenabled() else "disabled", "frozen", gc.get_freeze_count() > 0)
        self.done = True
    def close(self):
        self.destroy_node()

sys.exit(runtime.run_node(Probe))
"""


def test_a_node_spins_with_the_cyclic_collector_off_and_its_start_frozen():
    """run_node: the collector's passes (1-2 ms, 20-60 ms in a 1 kHz loop) never run in ticks."""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", _SPIN_AND_REPORT_GC], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.split() == ["disabled", "frozen", "True"]


def test_real_time_publishers_keep_what_they_have_not_sent_and_readers_only_the_newest():
    from rclpy.qos import HistoryPolicy

    realtime = topics.publisher_qos("realtime")
    assert realtime.history == HistoryPolicy.KEEP_LAST and realtime.depth == \
        topics.PUBLISHER_DEPTH >= 100    # 0.1 s of a 1 kHz stream
    assert topics.stream_qos("realtime").depth == 1
    assert topics.publisher_qos("lockstep").depth == topics.stream_qos("lockstep").depth


def test_a_bool_is_found_when_the_padding_changes_between_serializations(monkeypatch):
    """Serializers leave the alignment padding undefined: it may differ between the two
    serializations that tell a flag's byte (once seen, after other tests, for
    WrenchEstimate.fresh). The layout finds the same offsets when every padding byte is new
    in each serialization."""
    import random

    reference = wire.wrench_estimate_layout("proposed")
    fields = {i for offset, packer in zip(reference.offsets, reference.structs)
              for i in range(offset, offset + packer.size)}
    constant = {i for begin, end, _ in reference.constant for i in range(begin, end)}
    padding = sorted(set(range(reference.size)) - fields - constant)
    assert padding
    noise = random.Random(0)
    serialize = cdr.serialize_message

    def with_new_padding(msg):
        data = bytearray(serialize(msg))
        if len(data) == reference.size:
            for i in padding:
                data[i] = noise.randrange(256)
        return bytes(data)

    monkeypatch.setattr(cdr, "serialize_message", with_new_padding)
    assert wire.wrench_estimate_layout("proposed").offsets == reference.offsets


def test_the_hosts_steal_is_the_steal_column_of_proc_stat_in_seconds(tmp_path):
    import os

    stat = tmp_path / "stat"
    stat.write_text("cpu  5297737 243009 338613 5131350 13435 0 46743 162512 0 0\n"
                    "cpu0 2662106 122549 169882 2546419 9093 0 22630 81108 0 0\n")
    assert runtime.host_steal_seconds(str(stat)) == 162512 / os.sysconf("SC_CLK_TCK")
    stat.write_text("cpu  1 2 3\n")
    assert runtime.host_steal_seconds(str(stat)) is None      # a kernel that does not tell
    assert runtime.host_steal_seconds(str(tmp_path / "none")) is None
    assert runtime.host_steal_seconds() >= 0.0               # this machine's


def test_a_packed_message_is_read_as_its_values_by_a_like_layout_and_sent_as_its_bytes(
        monkeypatch):
    """cdr.Packed: a composed loop's hand-over is neither packed nor unpacked in the pass; a
    layout of another template (another run) reads its bytes, and refuses them; a Sender sends
    the bytes a pack gives."""
    from types import SimpleNamespace

    layout = wire.joint_state_layout("run-a")
    message = layout.message(3, 4, 0.01, -0.3, 0.02)
    expected = layout.pack(3, 4, 0.01, -0.3, 0.02)
    packs = []
    pack = cdr.Layout.pack
    monkeypatch.setattr(cdr.Layout, "pack", lambda self, *v: packs.append(v) or pack(self, *v))
    assert wire.joint_state_layout("run-a").unpack(message) is message.values and not packs
    assert wire.decode_joint_state(wire.joint_state_layout("run-a"), message)[2].tolist() == \
        [0.01, -0.3, 0.02] and not packs
    assert wire.joint_state_layout("run-b").unpack(message) is None and len(packs) == 1
    with pytest.raises(wire.BadMessage, match="another run"):
        wire.decode_joint_state(wire.joint_state_layout("run-b"), message)
    sent = []
    runtime.Sender(SimpleNamespace(handle=SimpleNamespace(publish_raw=sent.append))).publish(
        message)
    assert sent == [expected] and bytes(message) == expected
