"""The viewer's ROS side for RViz and tf listeners: ``/ctr/markers``, ``/tf`` and ``/tf_static``.

Markers (namespace ``ctr``, frame ``world``, ids fixed so each part replaces itself): the tube
(LINE_STRIP), the shaft (CYLINDER), the wall (CUBE), the tracked tip (SPHERE) and the estimated
and true force arrows (ARROW, ``force_scale`` m per N, from the tip along world +X when the tip
pushes the wall). Frames: ``world -> shaft -> tube_base -> tip`` on ``/tf`` and ``world -> wall``
on ``/tf_static`` (see :mod:`ctr_bringup.viewer_scene`).
"""
from __future__ import annotations

from ctr_graph import topics

from . import viewer_scene as vs

MARKER_NAMESPACE = "ctr"
#: Marker ids of the parts.
MARKER_IDS = {"tube": 0, "shaft": 1, "wall": 2, "tip": 3, "estimated_force": 4, "true_force": 5}


def tf_qos_static():
    """/tf_static's QoS as tf2 has it: reliable, transient-local, depth 1."""
    return topics.latched_qos()


def tf_qos():
    """/tf's QoS as tf2's broadcaster has it: reliable, volatile, depth 100."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _stamp(seconds):
    from builtin_interfaces.msg import Time

    from ctr_graph import wire

    sec, nanosec = wire.split_time(max(seconds or 0.0, 0.0))
    return Time(sec=sec, nanosec=nanosec)


def tf_message(chain, stamp_s):
    """A tf2_msgs/TFMessage of the :class:`~ctr_bringup.viewer_scene.Frame` list ``chain``."""
    from geometry_msgs.msg import Quaternion, TransformStamped, Vector3

    from tf2_msgs.msg import TFMessage

    stamp = _stamp(stamp_s)
    transforms = []
    for frame in chain:
        item = TransformStamped()
        item.header.stamp = stamp
        item.header.frame_id = frame.parent
        item.child_frame_id = frame.child
        x, y, z = (float(v) for v in frame.translation)
        item.transform.translation = Vector3(x=x, y=y, z=z)
        qx, qy, qz, qw = vs.yaw_quaternion(frame.yaw)
        item.transform.rotation = Quaternion(x=qx, y=qy, z=qz, w=qw)
        transforms.append(item)
    return TFMessage(transforms=transforms)


def _marker(kind, name, stamp, position=(0.0, 0.0, 0.0), quaternion=(0.0, 0.0, 0.0, 1.0),
            scale=(1.0, 1.0, 1.0), color=None):
    from geometry_msgs.msg import Point, Quaternion, Vector3
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker

    marker = Marker(type=kind, action=Marker.ADD, ns=MARKER_NAMESPACE, id=MARKER_IDS[name])
    marker.header.frame_id = topics.WORLD_FRAME
    marker.header.stamp = stamp
    x, y, z = (float(v) for v in position)
    marker.pose.position = Point(x=x, y=y, z=z)
    qx, qy, qz, qw = quaternion
    marker.pose.orientation = Quaternion(x=qx, y=qy, z=qz, w=qw)
    marker.scale = Vector3(x=float(scale[0]), y=float(scale[1]), z=float(scale[2]))
    r, g, b, a = vs.COLORS[color or name]
    marker.color = ColorRGBA(r=r, g=g, b=b, a=a)
    return marker


def marker_array(parts: vs.Scene, stamp_s):
    """visualization_msgs/MarkerArray of the scene ``parts``."""
    import math

    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker, MarkerArray

    stamp = _stamp(stamp_s)
    markers = [_marker(Marker.CUBE, "wall", stamp, parts.wall_center, scale=parts.wall_size)]
    if parts.tube is not None:
        tube = _marker(Marker.LINE_STRIP, "tube", stamp, scale=(vs.TUBE_WIDTH, 0.0, 0.0))
        tube.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in parts.tube]
        markers.append(tube)
    if parts.shaft is not None:
        start, end = parts.shaft
        yaw = math.atan2(end[1] - start[1], end[0] - start[0])
        middle = tuple((s + e) / 2.0 for s, e in zip(start, end))
        length = math.dist(start, end)
        markers.append(_marker(Marker.CYLINDER, "shaft", stamp, middle,
                               vs.z_to_direction_quaternion(yaw),
                               (vs.SHAFT_DIAMETER, vs.SHAFT_DIAMETER, length)))
    if parts.tip is not None:
        markers.append(_marker(Marker.SPHERE, "tip", stamp, parts.tip,
                               scale=(vs.TIP_SIZE,) * 3))
    for arrow in parts.arrows:
        if arrow.name not in MARKER_IDS:
            continue
        marker = _marker(Marker.ARROW, arrow.name, stamp,
                         scale=(vs.ARROW_DIAMETER, 2.5 * vs.ARROW_DIAMETER,
                                min(arrow.length / 3.0, 4.0 * vs.ARROW_DIAMETER)))
        marker.points = [Point(x=float(v[0]), y=float(v[1]), z=float(v[2]))
                         for v in (arrow.start, arrow.end)]
        markers.append(marker)
    return MarkerArray(markers=markers)
