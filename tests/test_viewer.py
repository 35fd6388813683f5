"""The live view: a run launched with ``--foxglove`` and ``--record``, and a WebSocket client.

The client speaks the Foxglove WebSocket protocol itself (``websockets``, loopback only): the
channels are advertised with schemas, subscribing yields messages at the stated rates (never above
them), and the values it receives are the run's (the simulator's truth log and the controller's
status log, row by row at the same stamps). The recorded bag carries a schema for every topic.
Plus the pure parts: geometry against ``ctr_sim.robot``, the force band, the layout file.
"""
import json
import math
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ctr_bringup import viewer_foxglove as vf
from ctr_bringup import viewer_scene as vs
from ctr_graph.rowlog import read_row_log

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "ctr_bringup" / "config" / "foxglove_layout.json"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
SCENARIO, DURATION = "case1-soft-a", 5.0    # s of simulated time (real time)
WINDOW = 2.0                               # s of wall time the rates are counted over
SCENE_RATE, PLOT_RATE = 50.0, 200.0
#: Rate bounds on a shared 2-core machine: never above the limit (+10 % for the window's edges),
#: and at least this share of it (the viewer runs niced, below everything else).
ABOVE, BELOW = 1.1, 0.3
MESSAGE_DATA = 0x01


def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


# ------------------------------------------------------------------------------ pure parts
def test_frames_compose_to_the_tracked_tip():
    from ctr_sim.robot import base_to_world

    state = vs.ViewState(joints=(0.012, -0.3, 0.02), tip=(0.0285, -0.0031, -0.21))
    chain = {f.child: f for f in vs.frames(state)}
    assert [f.parent for f in vs.frames(state)] == ["world", "shaft", "tube_base"]
    tip = chain["tip"]
    x, y, theta = base_to_world(0.012, -0.3, tip.translation[0], tip.translation[1], tip.yaw)
    assert (x, y, theta) == pytest.approx(state.tip, abs=1e-15)
    assert chain["shaft"].yaw == -0.3 and chain["tube_base"].translation == (0.012, 0.0, 0.0)


@pytest.mark.parametrize("yaw", [-2.0, -0.3, 0.0, 1.1])
def test_cylinder_axis_lies_along_the_shaft(yaw):
    x, y, z, w = vs.z_to_direction_quaternion(yaw)
    # third column of the rotation matrix: where +z goes
    axis = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    assert axis == pytest.approx((math.cos(yaw), math.sin(yaw), 0.0), abs=1e-12)


def test_force_band_is_the_sigma_the_controller_used():
    status = {"estimated_force": 1e-3, "force_sigma": 2e-5}
    row = vs.force_row(vs.ViewState(status=status))
    assert (row["std"], row["estimated_low"], row["estimated_high"]) == pytest.approx(
        (2e-5, 1e-3 - 2e-5, 1e-3 + 2e-5))
    # no band while the sigma is unbounded (a tare learning) or unknown
    for sigma in (math.inf, math.nan, None):
        row = vs.force_row(vs.ViewState(status={**status, "force_sigma": sigma}))
        assert row["std"] is None and "estimated_low" not in row
    assert "estimated_low" not in vs.force_row(vs.ViewState())


def test_address_option():
    assert vf.parse_address("9000") == ("127.0.0.1", 9000)
    assert vf.parse_address("0.0.0.0:9001") == ("0.0.0.0", 9001)
    for bad in ("", "x", "70000", "host:"):
        with pytest.raises(ValueError, match="PORT"):
            vf.parse_address(bad)


def test_layout_shows_only_channels_the_viewer_serves():
    layout = json.loads(LAYOUT.read_text())
    channels = {vf.SCENE, vf.FRAMES, vf.TIP, *vf.JSON_SCHEMAS}
    used = set()
    for panel_id, config in layout["configById"].items():
        for entry in config.get("paths", []):
            topic, _, field = entry["value"].partition(".")
            used.add(topic)
            assert field in vf.JSON_SCHEMAS[topic]["properties"], (panel_id, entry)
        used.update(t for t, v in config.get("topics", {}).items() if v.get("visible"))
    assert used <= channels and {vf.SCENE, vf.FORCE_PLOT, vf.POSITION_PLOT} <= used
    panels = json.dumps(layout["layout"])
    assert all(panel_id in panels for panel_id in layout["configById"])


# ------------------------------------------------------------------------------ a live run
class Client(threading.Thread):
    """Connects (retrying while the viewer starts), subscribes to every channel, keeps each
    message's (arrival time, payload)."""

    def __init__(self, port, deadline):
        super().__init__(daemon=True)
        self.port, self.deadline = port, deadline
        self.subprotocol, self.channels, self.messages = None, {}, {}
        self.stop = threading.Event()
        self.error = None

    def run(self):
        from websockets.sync.client import connect

        while time.monotonic() < self.deadline and not self.stop.is_set():
            try:
                with connect(f"ws://127.0.0.1:{self.port}", subprotocols=SUBPROTOCOLS,
                             open_timeout=2) as ws:
                    self._session(ws)
                return
            except OSError:
                time.sleep(0.2)
            except Exception as err:  # noqa: BLE001  (reported by the test)
                self.error = err
                return

    def _session(self, ws):
        from websockets.exceptions import ConnectionClosed

        self.subprotocol = ws.subprotocol
        subscribed = False
        while not self.stop.is_set():
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:
                return
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    self.channels.update({c["id"]: c for c in message["channels"]})
                if len(self.channels) >= 7 and not subscribed:
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": cid, "channelId": cid} for cid in self.channels]}))
                    subscribed = True
            elif frame[0] == MESSAGE_DATA:
                sub, _ = struct.unpack_from("<IQ", frame, 1)
                topic = self.channels[sub]["topic"]
                self.messages.setdefault(topic, []).append((time.monotonic(), frame[13:]))


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viewer")
    port = free_port()
    run_dir, bag = tmp / "run", tmp / "bag"
    argv = [sys.executable, "-m", "ctr_tools.launch_cli", SCENARIO, "--duration", str(DURATION),
            "--rt-priority", "0", "--foxglove", str(port), "--record", str(bag),
            "--run-dir", str(run_dir), "--json"]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    launch = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
    client = Client(port, time.monotonic() + 120)
    client.start()
    try:
        out, err = launch.communicate(timeout=180)
    finally:
        client.stop.set()
        client.join(5)
        if launch.poll() is None:
            launch.kill()
    assert launch.returncode == 0, err[-3000:]
    assert client.error is None, client.error
    return {"client": client, "report": json.loads(out), "run_dir": run_dir, "bag": bag,
            "stderr": err}


def test_channels_are_advertised_with_schemas(live):
    client = live["client"]
    assert client.subprotocol in SUBPROTOCOLS
    by_topic = {c["topic"]: c for c in client.channels.values()}
    assert set(by_topic) == {vf.SCENE, vf.FRAMES, vf.TIP, *vf.JSON_SCHEMAS}
    for topic in (vf.SCENE, vf.FRAMES, vf.TIP):
        channel = by_topic[topic]
        assert channel["encoding"] == "protobuf" and channel["schemaName"].startswith("foxglove.")
        assert channel["schema"]          # a FileDescriptorSet (base64)
    for topic, schema in vf.JSON_SCHEMAS.items():
        channel = by_topic[topic]
        assert channel["encoding"] == "json" and channel["schemaName"] == schema["title"]
        assert json.loads(channel["schema"])["properties"] == schema["properties"]


def _busiest_window(arrivals, width=WINDOW):
    """Messages per s in the ``width`` s window that starts at the median arrival's left."""
    times = np.array(arrivals)
    start = np.median(times) - width / 2
    return np.count_nonzero((times >= start) & (times < start + width)) / width


@pytest.mark.parametrize("topic, limit", [(vf.SCENE, SCENE_RATE), (vf.FRAMES, SCENE_RATE),
                                          (vf.FORCE_PLOT, PLOT_RATE),
                                          (vf.JOINTS_PLOT, PLOT_RATE)])
def test_messages_come_at_the_stated_rates(live, topic, limit):
    arrivals = [t for t, _ in live["client"].messages.get(topic, [])]
    assert len(arrivals) > 10, topic
    rate = _busiest_window(arrivals)
    assert BELOW * limit <= rate <= ABOVE * limit, (topic, rate)


def _rows(live, topic):
    return [json.loads(payload) for _, payload in live["client"].messages[topic]]


def _at(log, stamp_s):
    index = np.searchsorted(log["stamp_ns"], round(stamp_s * 1e9))
    assert index < len(log["stamp_ns"]) and log["stamp_ns"][index] == round(stamp_s * 1e9)
    return index


def test_values_are_the_runs(live):
    truth = read_row_log(live["run_dir"] / "truth.log")
    status = read_row_log(live["run_dir"] / "controller.0.log")
    forces = [r for r in _rows(live, vf.FORCE_PLOT) if r["t_true"] is not None and r["t"]]
    assert len(forces) > 50
    for row in forces:
        assert row["true"] == truth["true_force"][_at(truth, row["t_true"])]
        k = _at(status, row["t"])
        assert row["desired"] == status["desired_force"][k]
        assert row["estimated"] == status["estimated_force"][k]
        # the band is the sigma of the estimate the controller used at that tick
        assert row["std"] == status["force_sigma"][k]
    joints = [r for r in _rows(live, vf.JOINTS_PLOT) if r["t"] is not None]
    for row in joints:
        k = _at(truth, row["t"])
        assert [row["q1"], row["q2"], row["q3"]] == pytest.approx(
            [truth["q1"][k], truth["q2"][k], truth["q3"][k]], abs=1e-15)
    phases = [r for r in _rows(live, vf.STATUS) if r["t"]]
    for row in phases:
        assert row["phase"] == status["phase"][_at(status, row["t"])]
        assert row["safety"] in ("ok", "stale input", "saturated") or \
            row["safety"].startswith("limited: ")
    assert len(phases) > 20 and "contact" in {r["phase"] for r in phases}


def test_scene_carries_the_robot(live):
    _, payload = live["client"].messages[vf.SCENE][-1]
    for entity in (b"tube", b"shaft", b"wall", b"tip", b"true_tip", b"desired_force",
                   b"true_force", b"estimated_force"):
        assert entity in payload
    # the wall's centre, a double in the cube's pose
    wall_x = 0.029070868002701852     # case1-soft-a
    assert struct.pack("<d", wall_x + vs.WALL_THICKNESS / 2) in payload


def test_loop_is_unaffected_and_viewer_stopped_cleanly(live):
    report = live["report"]
    assert report["completed"] and report["timing"]["ticks"] >= DURATION * 1000 * 0.99
    assert "[viewer]" in live["stderr"] and "viewing" in live["stderr"]
    sent = json.loads((live["run_dir"] / "viewer.json").read_text())["sent"]
    assert sent[vf.SCENE] > 0 and sent[vf.FORCE_PLOT] > sent[vf.SCENE]


# ------------------------------------------------------------------------------ the bag
def mcap_records(path):
    """{opcode: [record bytes]} of an MCAP file, read by the spec (magic, then op u8, len u64)."""
    data = Path(path).read_bytes()
    magic = b"\x89MCAP0\r\n"
    assert data.startswith(magic) and data.endswith(magic)
    records, at = {}, len(magic)
    while at < len(data) - len(magic):
        op, length = struct.unpack_from("<BQ", data, at)
        records.setdefault(op, []).append(data[at + 9:at + 9 + length])
        at += 9 + length
    return records


def _string(record, at):
    (length,) = struct.unpack_from("<I", record, at)
    return record[at + 4:at + 4 + length].decode(), at + 4 + length


def test_bag_carries_a_schema_for_every_topic(live):
    from ctr_graph import topics

    (mcap,) = sorted(Path(live["bag"]).glob("*.mcap"))
    records = mcap_records(mcap)
    schemas = {}
    for record in records.get(0x03, []):            # Schema: id u16, name, encoding, data
        (schema_id,) = struct.unpack_from("<H", record)
        name, at = _string(record, 2)
        encoding, at = _string(record, at)
        (size,) = struct.unpack_from("<I", record, at)
        schemas[schema_id] = (name, encoding, record[at + 4:at + 4 + size])
    channels = {}
    for record in records.get(0x04, []):            # Channel: id u16, schema id u16, topic
        _, schema_id = struct.unpack_from("<HH", record)
        topic, _ = _string(record, 4)
        channels[topic] = schema_id
    assert set(topics.GRAPH_TOPICS) - {"/ctr/reference"} <= set(channels)
    for topic, schema_id in channels.items():
        name, encoding, text = schemas[schema_id]
        assert encoding == "ros2msg" and "/msg/" in name and text, topic
    name, _, text = schemas[channels[topics.WRENCH_ESTIMATE]]
    assert name == "ctr_interfaces/msg/WrenchEstimate" and b"float64[9] stiffness" in text
