"""Benchmark: the real-time loop with the viewer off and on (collected by ``scripts/bench``).

The same real-time launch (``ctr launch``, SCHED_FIFO when allowed) runs alternately without and
with ``--foxglove``, a WebSocket client subscribed to every channel in the runs with the viewer
(so the viewer really encodes and sends), ``PAIRS`` times each; the figures are the medians over
the runs of each kind: loop rate, latency p99, missed cycles, and their on/off ratios (1.0: the
viewer does not touch the loop), the rates at which the client received the scene and the
force plot, and the viewer's CPU time per wall-clock second. The viewer runs niced, below the
loop: on a machine busy with other work the received rates fall, the loop's figures must not.
"""
import json
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

SCENARIO = "case1-soft-a"
PAIRS = 2
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class _Watcher(threading.Thread):
    """A Foxglove client: subscribes to every channel, keeps arrival times per topic."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.port, self.arrivals, self.stop = port, {}, threading.Event()

    def run(self):
        from websockets.sync.client import connect

        while not self.stop.is_set():
            try:
                with connect(f"ws://127.0.0.1:{self.port}", subprotocols=SUBPROTOCOLS,
                             open_timeout=2) as ws:
                    self._watch(ws)
                return
            except OSError:
                time.sleep(0.2)

    def _watch(self, ws):
        from websockets.exceptions import ConnectionClosed

        channels = {}
        while not self.stop.is_set():
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:   # the run ended
                return
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    new = [c for c in message["channels"] if c["id"] not in channels]
                    channels.update({c["id"]: c["topic"] for c in new})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in new]}))
            elif frame[0] == 1:
                (sub,) = struct.unpack_from("<I", frame, 1)
                self.arrivals.setdefault(channels[sub], []).append(time.monotonic())

    def rate(self, topic):
        """Messages per s over the middle half of the arrivals of ``topic`` (0: none)."""
        times = np.array(self.arrivals.get(topic, ()))
        if times.size < 8:
            return 0.0
        middle = times[times.size // 4: 3 * times.size // 4]
        return (middle.size - 1) / (middle[-1] - middle[0])


def _free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _launch(duration, run_dir, viewer):
    from ctr_bringup.parameters import fresh_domain_id

    argv = [sys.executable, "-m", "ctr_tools.launch_cli", SCENARIO, "--realtime",
            "--duration", str(duration), "--json", "--domain-id", str(fresh_domain_id()),
            "--run-dir", str(run_dir)]
    watcher = None
    if viewer:
        port = _free_port()
        argv += ["--foxglove", str(port)]
        watcher = _Watcher(port)
        watcher.start()
    try:
        run = subprocess.run(argv, capture_output=True, text=True, timeout=120 + 20 * duration)
    finally:
        if watcher is not None:
            watcher.stop.set()
            watcher.join(5)
    if run.returncode != 0:
        raise RuntimeError(f"ctr launch failed ({run.returncode}): {run.stderr[-2000:]}")
    return json.loads(run.stdout)["timing"], watcher


def run(quick=False):
    """Figures of the viewer-on/off comparison (SI units in the names)."""
    from ctr_bringup import viewer_foxglove as vf

    duration = 3.0 if quick else 10.0
    figures = {"graph_viewer_duration_s": duration, "graph_viewer_pairs": PAIRS}
    kinds = {"off": [], "on": []}
    received = {vf.SCENE: [], vf.FORCE_PLOT: []}
    cpu = []
    with tempfile.TemporaryDirectory(prefix="ctr-viewer-bench-") as tmp:
        for k in range(PAIRS):
            for kind in ("off", "on"):
                timing, watcher = _launch(duration, Path(tmp) / f"{kind}{k}", kind == "on")
                kinds[kind].append(timing)
                if watcher is not None:
                    for topic in received:
                        received[topic].append(watcher.rate(topic))
                    stats = json.loads((Path(tmp) / f"on{k}" / "viewer.json").read_text())
                    cpu.append(stats["cpu_time_s"] / stats["wall_time_s"])
    for kind, timings in kinds.items():
        figures[f"graph_viewer_{kind}_rate_hz"] = float(np.median([t["rate"] for t in timings]))
        figures[f"graph_viewer_{kind}_latency_p99_ms"] = \
            float(np.median([t["latency_p99"] for t in timings])) * 1e3
        figures[f"graph_viewer_{kind}_missed_cycles"] = \
            float(np.median([t["missed_cycles"] for t in timings]))
    for name in ("rate_hz", "latency_p99_ms"):
        figures[f"graph_viewer_on_over_off_{name}"] = \
            figures[f"graph_viewer_on_{name}"] / figures[f"graph_viewer_off_{name}"]
    figures["graph_viewer_scene_received_hz"] = float(np.median(received[vf.SCENE]))
    figures["graph_viewer_force_plot_received_hz"] = float(np.median(received[vf.FORCE_PLOT]))
    figures["graph_viewer_cpu_share"] = float(np.median(cpu))   # of one core, while it ran
    return figures


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
