"""The viewer's ROS side: /tf, /tf_static and /ctr/markers from streams this test publishes.

A standalone ``ctr_viewer`` (no Foxglove server) next to fake loop streams (their ``/ctr/view/``
copies, which the viewer reads): it must stay off the graph until the loop's own subscriptions
are there, then
publish the frames world -> shaft -> tube_base -> tip that compose to the tracked tip pose,
world -> wall at the wall, and the markers at the published geometry; ``ctr topic list`` shows
the three topics with their types.
"""
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from ctr_bringup import viewer_ros, viewer_scene
from ctr_graph import topics
from ctr_interfaces.msg import WrenchEstimate
from ctr_sim.robot import base_to_world
from tf2_msgs.msg import TFMessage

VENV_BIN = Path(sys.executable).parent
WALL_X = 0.0291
JOINTS = (0.011, -0.3, 0.02)
TIP = (0.0288, -0.0042, -0.35)     # world X, Y (m), theta (rad)
TRUE_FORCE = 2.5e-3                # N, tip on the wall
SHAPE = [(0.011 * math.cos(-0.3) + 0.001 * k, -0.0034 - 0.0001 * k, 0.0) for k in range(8)]


def _spin_until(executor, condition, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not condition():
        executor.spin_once(timeout_sec=0.05)
    return condition()


@pytest.fixture(scope="module")
def graph():
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("fake_loop", namespace="/ctr", context=context)
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    viewer = subprocess.Popen(
        [str(VENV_BIN / "ctr_viewer"), "--ros-args", "-p", "foxglove:=false",
         "-p", f"wall_x:={WALL_X}", "-p", "marker_rate:=50.0"],
        env=dict(os.environ, ROS_DOMAIN_ID=str(domain)), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    try:
        yield {"node": node, "executor": executor, "viewer": viewer, "domain": domain}
    finally:
        viewer.send_signal(2)
        try:
            viewer.wait(10)
        except subprocess.TimeoutExpired:
            viewer.kill()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def _publishers(node):
    qos = topics.stream_qos("realtime")
    view = topics.view_topic
    return {name: node.create_publisher(kind, topic, qos) for name, kind, topic in (
        ("joints", JointState, view(topics.JOINT_STATES)), ("tip", PoseStamped,
                                                             view(topics.TIP_POSE)),
        ("wrench", WrenchStamped, view(topics.TRUE_WRENCH)),
        ("shape", PathMsg, topics.TUBE_SHAPE))}


def _messages(stamp):
    joints = JointState(name=list(topics.JOINT_NAMES), position=list(JOINTS))
    tip = PoseStamped()
    tip.pose.position.x, tip.pose.position.y = TIP[0], TIP[1]
    tip.pose.orientation.z, tip.pose.orientation.w = math.sin(TIP[2] / 2), math.cos(TIP[2] / 2)
    wrench = WrenchStamped()
    wrench.wrench.force.x = -TRUE_FORCE
    shape = PathMsg()
    for x, y, z in SHAPE:
        pose = PoseStamped()
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = x, y, z
        shape.poses.append(pose)
    messages = {"joints": joints, "tip": tip, "wrench": wrench, "shape": shape}
    for msg in messages.values():
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, stamp
        msg.header.frame_id = topics.WORLD_FRAME
    return messages


@pytest.fixture(scope="module")
def received(graph):
    node, executor = graph["node"], graph["executor"]
    got = {"tf": [], "static": [], "markers": []}
    node.create_subscription(TFMessage, topics.TF, got["tf"].append, viewer_ros.tf_qos())
    node.create_subscription(TFMessage, topics.TF_STATIC, got["static"].append,
                             viewer_ros.tf_qos_static())
    node.create_subscription(MarkerArray, topics.MARKERS, got["markers"].append,
                             topics.command_qos())
    assert _spin_until(executor, lambda: node.count_publishers(topics.MARKERS) > 0, 60), \
        "the viewer did not come up"
    publishers = _publishers(node)
    time.sleep(1.0)   # the viewer polls every 0.1 s: it would have subscribed by now
    waited = node.count_subscribers(topics.view_topic(topics.TIP_POSE))
    # the loop's own subscriptions (estimator, controller) appear: now it may view
    required = topics.required_subscriptions("realtime", False, True)
    loop_subs = [node.create_subscription(kind, topic, lambda _m: None, topics.stream_qos(
        "realtime")) for topic, kind in ((topics.TIP_POSE, PoseStamped),
                                         (topics.JOINT_STATES, JointState),
                                         (topics.WRENCH_ESTIMATE, WrenchEstimate))
        for _ in range(required[topic])]
    assert _spin_until(executor, lambda: node.count_subscribers(
        topics.view_topic(topics.TIP_POSE)) > 0, 10)
    deadline = time.monotonic() + 1.5
    while time.monotonic() < deadline:
        for name, msg in _messages(500_000).items():
            publishers[name].publish(msg)
        executor.spin_once(timeout_sec=0.01)
    _spin_until(executor, lambda: got["tf"] and got["markers"] and got["static"], 5)
    return {**got, "waited_subscriptions": waited, "loop_subs": loop_subs}


def test_viewer_waits_for_the_loops_subscriptions(received):
    assert received["waited_subscriptions"] == 0


def test_static_frame_is_the_wall(received):
    (transform,) = received["static"][-1].transforms
    assert (transform.header.frame_id, transform.child_frame_id) == ("world", "wall")
    assert transform.transform.translation.x == WALL_X


def test_frames_compose_to_the_tracked_tip(received):
    chain = {t.child_frame_id: t for t in received["tf"][-1].transforms}
    assert {c: t.header.frame_id for c, t in chain.items()} == {
        "shaft": "world", "tube_base": "shaft", "tip": "tube_base"}
    yaw = {c: 2 * math.atan2(t.transform.rotation.z, t.transform.rotation.w)
           for c, t in chain.items()}
    assert yaw["shaft"] == pytest.approx(JOINTS[1], abs=1e-12)
    assert chain["tube_base"].transform.translation.x == pytest.approx(JOINTS[0], abs=1e-15)
    tip = chain["tip"].transform.translation
    world = base_to_world(JOINTS[0], JOINTS[1], tip.x, tip.y, yaw["tip"])
    assert world == pytest.approx(TIP, abs=1e-12)
    assert (chain["tip"].header.stamp.sec, chain["tip"].header.stamp.nanosec) == (1, 500_000)


def test_markers_are_the_published_geometry(received):
    markers = {m.id: m for m in received["markers"][-1].markers}
    ids = viewer_ros.MARKER_IDS
    tube = markers[ids["tube"]]
    assert tube.type == Marker.LINE_STRIP and tube.header.frame_id == "world"
    assert [(p.x, p.y, p.z) for p in tube.points] == SHAPE
    wall = markers[ids["wall"]]
    assert wall.type == Marker.CUBE
    assert wall.pose.position.x == pytest.approx(WALL_X + viewer_scene.WALL_THICKNESS / 2)
    shaft = markers[ids["shaft"]]
    assert shaft.type == Marker.CYLINDER
    assert shaft.scale.z == pytest.approx(viewer_scene.SHAFT_BEHIND + JOINTS[0])
    arrow = markers[ids["true_force"]]
    assert arrow.type == Marker.ARROW
    start, end = arrow.points
    assert (start.x, start.y) == pytest.approx(TIP[:2])
    assert end.x - start.x == pytest.approx(TRUE_FORCE * viewer_scene.FORCE_SCALE)
    assert markers[ids["tip"]].pose.position.x == TIP[0]


def test_topic_list_shows_frames_and_markers(graph, received):
    listing = subprocess.run(
        [str(VENV_BIN / "ctr"), "topic", "list", "-t", "--json", "--spin-time", "2",
         "--domain-id", str(graph["domain"])], capture_output=True, text=True, timeout=60)
    assert listing.returncode == 0, listing.stderr
    text = listing.stdout
    for topic, kind in ((topics.TF, "tf2_msgs/msg/TFMessage"),
                        (topics.TF_STATIC, "tf2_msgs/msg/TFMessage"),
                        (topics.MARKERS, "visualization_msgs/msg/MarkerArray")):
        assert topic in text and kind in text, text
    json.loads(text)
