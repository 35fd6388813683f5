"""The viewer node (``ctr_viewer``): the running graph live in Foxglove and RViz.

A tool like the recorder (node ``/ctr_viewer``, outside the runs' ``/ctr``), not a loop node.

It reads the graph's streams (:data:`ctr_graph.topics.VIEWER_SUBSCRIBES`: the tube shape and the
200 Hz copies of the per-tick streams on ``/ctr/view/``) best-effort, keep-last 1, and serves
them, rate-limited, on a Foxglove WebSocket server (:mod:`ctr_bringup.viewer_foxglove`: the 3-D
scene at ``scene_rate``, the plots at ``plot_rate``), and on ROS as ``/ctr/markers``,
``/tf`` and ``/tf_static`` (:mod:`ctr_bringup.viewer_ros`).

Off the 1 kHz critical path: it is a process of its own at low priority (``nice``), nothing in the
loop waits for it, and it subscribes only once the loop's own subscriptions are on the graph
(what :func:`ctr_graph.topics.required_subscriptions` asks for, given ``mode`` and
``recording``), so the simulator's start gate never counts it. It takes the newest sample of each
stream once per plot period straight from the DDS reader (keep-last 1): the 1 kHz streams cost it
at most ``plot_rate`` takes per topic, not one callback per message; reading the copies, it
wakes none of the 1 kHz publishers that send only while someone listens (the evaluation truth,
the controller status) and adds no reader to the loop's own streams.

Run it on its own next to a running graph::

    .venv/bin/ctr_viewer --ros-args -p port:=8765 -p wall_x:=0.02907

or let the launcher start it: ``scripts/launch.py SCENARIO --foxglove [PORT]``.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ctr_graph import runtime, topics, wire
from ctr_graph.session import Tap
from ctr_interfaces.msg import ControllerStatus
from tf2_msgs.msg import TFMessage

from . import viewer_ros, viewer_scene
from .viewer_foxglove import FoxgloveStream

NODE_NAME = topics.VIEWER_NODE
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: Added to the process's nice value: below the loop nodes and the recorder.
NICENESS = 10
GRAPH_POLL = 0.1      # s between looks at the graph while waiting for the loop's subscriptions
STATUS_FIELDS = ("architecture", "working_mode", "phase", "estimated_force", "force_error",
                 "position_error", "desired_force", "desired_position", "force_sigma",
                 "in_contact", "saturated", "stale_input")


class Viewer(Node):
    """Reads the streams into a :class:`~ctr_bringup.viewer_scene.ViewState`, sends it on."""

    NODE_NAME = NODE_NAME

    def __init__(self):
        super().__init__(NODE_NAME, start_parameter_services=False)
        self._declare_parameters()
        self.state = viewer_scene.ViewState()
        self.stream = FoxgloveStream(self.host, self.port) if self.foxglove else None
        self.marker_pub = self.create_publisher(MarkerArray, topics.MARKERS, topics.command_qos())
        self.tf_pub = self.create_publisher(TFMessage, topics.TF, viewer_ros.tf_qos())
        self.tf_static_pub = self.create_publisher(TFMessage, topics.TF_STATIC,
                                                   viewer_ros.tf_qos_static())
        self.tf_static_pub.publish(viewer_ros.tf_message(viewer_scene.static_frames(self.wall_x),
                                                         0.0))
        self.started = time.perf_counter()
        self.tap = Tap(self)
        self.counts = {"bad_input": 0, "markers": 0}
        self.guard = runtime.BadInputGuard(self, self.counts)
        self.required = {t: n for t, n in topics.required_subscriptions(
            self.mode, self.recording, monitored=True).items()
            if t in topics.VIEWED + (topics.TUBE_SHAPE,)}
        where = f"ws://{self.host}:{self.stream.port}" if self.stream else "no Foxglove server"
        self.get_logger().info(f"{where}; scene {self.scene_rate:g} Hz, plots "
                               f"{self.plot_rate:g} Hz, markers {self.marker_rate:g} Hz")

    def _declare_parameters(self):
        declare = lambda *a, **k: runtime.declare(self, *a, **k)  # noqa: E731
        self.foxglove = declare("foxglove", True, "serve the Foxglove WebSocket protocol")
        self.host = declare("host", DEFAULT_HOST, "address the Foxglove server listens on")
        self.port = declare("port", DEFAULT_PORT, "TCP port of the Foxglove server, 0: any free",
                            low=0, high=65535)
        self.scene_rate = declare("scene_rate", 50.0, "rate of the 3-D scene and frames",
                                  low=0.1, high=200.0, unit="Hz")
        self.plot_rate = declare("plot_rate", 200.0, "rate of the plot channels", low=1.0,
                                 high=1000.0, unit="Hz")
        self.marker_rate = declare("marker_rate", 20.0, "rate of /ctr/markers and /tf",
                                   low=0.1, high=200.0, unit="Hz")
        self.wall_x = declare("wall_x", 0.03, "world X of the wall's free surface", low=-1.0,
                              high=1.0, unit="m")
        self.force_scale = declare("force_scale", viewer_scene.FORCE_SCALE,
                                   "length of the force arrows", low=1e-6, high=1e6, unit="m/N")
        self.mode = declare("mode", "realtime", "the graph's time mode", choices=topics.MODES)
        self.recording = declare("recording", False, "a recorder is part of the run (its "
                                 "subscriptions are waited for too)")
        self.stats_file = declare("stats_file", "", "write what was sent (JSON) here on exit")

    # -- subscribing ----------------------------------------------------------------------------
    def loop_subscribed(self) -> bool:
        """True once every subscription the start gate asks for is on the graph."""
        return all(self.count_subscribers(t) >= n for t, n in self.required.items())

    def subscribe(self):
        qos = topics.stream_qos("realtime")   # best-effort, volatile, keep-last 1
        add = self.tap.add
        add(topics.TUBE_SHAPE, Path, qos, self._on_shape)
        add(topics.view_topic(topics.TIP_POSE), PoseStamped, qos, self._on_tip)
        add(topics.view_topic(topics.TRUE_TIP_POSE), PoseStamped, qos, self._on_true_tip)
        add(topics.view_topic(topics.TRUE_WRENCH), WrenchStamped, qos, self._on_true_wrench)
        add(topics.view_topic(topics.CONTROLLER_STATUS), ControllerStatus, qos, self._on_status)
        add(topics.view_topic(topics.JOINT_STATES), JointState, qos, self._on_joints)
        self.get_logger().info("the loop's subscriptions are there: viewing")

    def _finite(self, what, values):
        if all(np.isfinite(values)):
            return True
        self.guard.drop(f"{what}: not finite")
        return False

    def _on_shape(self, msg, _info):
        points = np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z)
                           for p in msg.poses])
        if points.size and self._finite("tube shape", points.ravel()):
            self.state.tube = points
            self.state.new.add("tube")

    def _pose(self, msg):
        orientation = msg.pose.orientation
        theta = 2.0 * np.arctan2(orientation.z, orientation.w)
        return (msg.pose.position.x, msg.pose.position.y, float(theta))

    def _on_tip(self, msg, _info):
        pose = self._pose(msg)
        if self._finite("tip pose", pose):
            self.state.tip, self.state.tip_stamp = pose, wire.from_stamp(msg.header.stamp)
            self.state.new.add("tip")

    def _on_true_tip(self, msg, _info):
        pose = self._pose(msg)
        if self._finite("true tip pose", pose):
            self.state.true_tip = pose
            self.state.new.add("true_tip")

    def _on_true_wrench(self, msg, _info):
        force = -msg.wrench.force.x       # the wall pushes the tip to -X
        if self._finite("true wrench", (force,)):
            self.state.true_force = float(force)
            self.state.true_force_stamp = wire.from_stamp(msg.header.stamp)
            self.state.new.add("true_force")

    def _on_status(self, msg, _info):
        status = {name: getattr(msg, name) for name in STATUS_FIELDS}
        status["active_limits"] = list(msg.active_limits)
        self.state.status, self.state.status_stamp = status, wire.from_stamp(msg.header.stamp)
        self.state.new.add("status")

    def _on_joints(self, msg, _info):
        positions = tuple(float(v) for v in msg.position)
        if len(positions) != len(topics.JOINT_NAMES):
            self.guard.drop(f"joint states: expected {len(topics.JOINT_NAMES)} positions")
            return
        if not self._finite("joint states", positions):
            return
        self.state.joints, self.state.joints_stamp = positions, wire.from_stamp(msg.header.stamp)
        self.state.new.add("joints")

    # -- sending --------------------------------------------------------------------------------
    def run(self):
        """Until shutdown: take the newest samples each plot period and send what is due."""
        plot_period, now = 1.0 / self.plot_rate, time.perf_counter()
        due = {"scene": now, "markers": now, "graph": now}
        changed = {"scene": set(), "markers": set()}
        deadline = now
        subscribed = False
        while rclpy.ok(context=self.context):
            now = time.perf_counter()
            if not subscribed and now >= due["graph"]:
                due["graph"] = now + GRAPH_POLL
                if self.loop_subscribed():
                    self.subscribe()
                    subscribed = True
            if subscribed:
                self.tap.drain()
            new = self.state.take_new()
            for name in changed:
                changed[name] |= new
            if self.stream is not None and new:
                self.stream.send_plots(self.state, new)
            if changed["scene"] and now >= due["scene"]:
                due["scene"] = now + 1.0 / self.scene_rate
                changed["scene"] = set()
                if self.stream is not None:
                    self.stream.send_scene(self.state, self.wall_x, self.force_scale)
            if changed["markers"] and now >= due["markers"]:
                due["markers"] = now + 1.0 / self.marker_rate
                changed["markers"] = set()
                self._publish_ros()
            deadline = max(deadline + plot_period, now)
            time.sleep(max(deadline - time.perf_counter(), 0.0))

    def _publish_ros(self):
        stamp = self.state.tip_stamp or self.state.joints_stamp
        chain = viewer_scene.frames(self.state)
        if chain:
            self.tf_pub.publish(viewer_ros.tf_message(chain, stamp))
        parts = viewer_scene.scene(self.state, self.wall_x, self.force_scale)
        self.marker_pub.publish(viewer_ros.marker_array(parts, stamp))
        self.counts["markers"] += 1

    def close(self):
        if self.stats_file:
            sent = dict(self.stream.sent) if self.stream is not None else {}
            with open(self.stats_file, "w", encoding="utf-8") as out:
                json.dump({"sent": sent, "counts": self.counts,
                           "cpu_time_s": time.process_time(),
                           "wall_time_s": time.perf_counter() - self.started}, out)
        if self.stream is not None:
            self.stream.close()
        self.destroy_node()


def main(args=None):
    """``ctr_viewer``: build the viewer at low priority and run it until Ctrl-C / SIGTERM."""
    import sys

    try:
        os.nice(NICENESS)
    except OSError:   # cannot be lowered (a sandbox): run as it is
        pass
    rclpy.init(args=args)
    node = None
    try:
        node = Viewer()
        node.run()
        return 0
    except (ValueError, OSError, RuntimeError) as err:  # bad parameter, port in use
        print(f"[{NODE_NAME}] error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 0
    finally:
        if node is not None:
            node.close()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
