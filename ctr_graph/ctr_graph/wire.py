"""The per-tick messages as CDR bytes: fill a template instead of building Python messages.

At 1 kHz the Python side of rclpy costs more than the work: building and converting a message takes
20-40 us, taking one as a Python object ~50 us more than taking its bytes (measured on this
machine). The graph's per-tick messages have a fixed layout (same frame, same joint names), so each
has a :class:`~ctr_graph.cdr.Layout` (here), which packs and unpacks only its numeric fields and
refuses (None) bytes of another shape, which the decoders here then read the ordinary way."""
import math

import numpy as np
from rclpy.serialization import deserialize_message

from .cdr import Layout, resolve_field
from .topics import JOINT_NAMES, TUBE_BASE_FRAME


def split_time(seconds):
    """(sec, nanosec) of a time in s (>= 0), rounded to the nanosecond."""
    return divmod(int(round(seconds * 1e9)), 1_000_000_000)


def to_stamp(seconds, stamp):
    """Write ``seconds`` (>= 0) into a builtin_interfaces/Time ``stamp``; returns it."""
    stamp.sec, stamp.nanosec = split_time(seconds)
    return stamp


def from_stamp(stamp):
    """Seconds of a builtin_interfaces/Time."""
    return stamp_seconds(stamp.sec, stamp.nanosec)


def stamp_seconds(sec: int, nanosec: int) -> float:
    """Seconds of a (sec, nanosec) stamp."""
    return sec + nanosec * 1e-9


def stamp_ns(sec: int, nanosec: int) -> int:
    """Nanoseconds of a (sec, nanosec) stamp: the key that pairs messages of one tick."""
    return sec * 1_000_000_000 + nanosec


STAMP = ("header.stamp.sec", "header.stamp.nanosec")


def joint_state_layout(run_id: str = ""):
    """sensor_msgs/JointState with names q1, q2, q3: (sec, nanosec, q1, q2, q3).

    JointState has no frame, so ``header.frame_id`` carries the run id: a reading or setpoint of
    another run differs from the template and is refused by :func:`decode_joint_state`.
    """
    from sensor_msgs.msg import JointState

    msg = JointState(name=list(JOINT_NAMES), position=[0.0] * 3)
    msg.header.frame_id = run_id
    return Layout(msg, STAMP + ("position[0]", "position[1]", "position[2]"))


def planar_pose_layout(frame_id):
    """geometry_msgs/PoseStamped in ``frame_id``, z = 0, rotation about z only:
    (sec, nanosec, x, y, qz, qw)."""
    from geometry_msgs.msg import PoseStamped

    msg = PoseStamped()
    msg.header.frame_id = frame_id
    return Layout(msg, STAMP + ("pose.position.x", "pose.position.y", "pose.orientation.z",
                                "pose.orientation.w"))


def planar_wrench_layout(frame_id):
    """geometry_msgs/WrenchStamped in ``frame_id``, force in the plane and moment about z:
    (sec, nanosec, fx, fy, mz)."""
    from geometry_msgs.msg import WrenchStamped

    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    return Layout(msg, STAMP + ("wrench.force.x", "wrench.force.y", "wrench.torque.z"))


def clock_layout():
    """rosgraph_msgs/Clock: (sec, nanosec)."""
    from rosgraph_msgs.msg import Clock

    return Layout(Clock(), ("clock.sec", "clock.nanosec"))


#: The fields of :func:`wrench_estimate_layout`, in pack/unpack order.
WRENCH_ESTIMATE_FIELDS = STAMP + (
    "force_x", "force_y", "torque_z", *(f"stiffness[{i}]" for i in range(9)), "dx", "dy",
    "dtheta", "q1", "q2", "q3", "iterations", "tick.sec", "tick.nanosec", "fresh", "tip_x", "tip_y",
    "tip_theta", *(f"covariance[{i}]" for i in range(9)), "force_sigma", "force_bound",
    "mismatch", "model_state", "model_tip_x", "model_tip_y", "model_tip_theta", "wall_x",
    "wall_compliance")


def wrench_estimate_layout(method):
    """ctr_interfaces/WrenchEstimate of ``method`` in tube_base: the values of
    :data:`WRENCH_ESTIMATE_FIELDS` (sec, nanosec, fx, fy, mz, k00..k22, dx, dy, dtheta, q1, q2,
    q3, iterations, tick sec, tick nanosec, fresh, tip x, y, theta, covariance 00..22, force sigma,
    force bound, mismatch, model state, model tip x, y, theta, wall x, wall compliance)."""
    from ctr_interfaces.msg import WrenchEstimate

    msg = WrenchEstimate(method=method)
    msg.header.frame_id = TUBE_BASE_FRAME
    return Layout(msg, WRENCH_ESTIMATE_FIELDS)


def wrench_estimate_values(msg):
    """The :data:`WRENCH_ESTIMATE_FIELDS` values of a deserialized WrenchEstimate (any method)."""
    values = []
    for path in WRENCH_ESTIMATE_FIELDS:
        parent, key = resolve_field(msg, path)
        values.append(parent[key] if isinstance(key, int) else getattr(parent, key))
    return tuple(values)


def tip_deflection_layout():
    """ctr_interfaces/TipDeflection in tube_base: (sec, nanosec, dx, dy, dtheta)."""
    from ctr_interfaces.msg import TipDeflection

    msg = TipDeflection()
    msg.header.frame_id = TUBE_BASE_FRAME
    return Layout(msg, STAMP + ("dx", "dy", "dtheta"))


class BadMessage(ValueError):
    """A message that cannot be used; the text says why."""


def decode_joint_state(layout, data):
    """(sec, nanosec, ndarray [q1, q2, q3]) of JointState bytes; BadMessage when unusable."""
    values = layout.unpack(data)
    if values is None:  # not our layout: read it the slow way and say what is wrong
        from sensor_msgs.msg import JointState

        msg = deserialize_message(bytes(data), JointState)
        run_id = layout.frame_id
        if msg.header.frame_id != run_id:
            raise BadMessage(f"a joint message of another run (header.frame_id "
                             f"{msg.header.frame_id!r}, this run's is {run_id!r})")
        if list(msg.name) != list(JOINT_NAMES) or len(msg.position) != 3:
            raise BadMessage(f"joint names {list(msg.name)} with {len(msg.position)} positions"
                             f" (expected {list(JOINT_NAMES)} and 3 positions)")
        values = (msg.header.stamp.sec, msg.header.stamp.nanosec, *msg.position)
    joints = np.array(values[2:])
    if not (math.isfinite(joints[0]) and math.isfinite(joints[1]) and math.isfinite(joints[2])):
        raise BadMessage(f"non-finite joint positions {joints.tolist()}")
    return values[0], values[1], joints


def decode_planar_pose(layout, data, frame_id, position_only=False):
    """(sec, nanosec, x, y, theta) of PoseStamped bytes of a planar pose in ``frame_id``.

    ``position_only``: a zero quaternion means "no orientation measured" (theta NaN), as the
    simulator sends the pose of a position-only tracker (:func:`planar_orientation`)."""
    values = layout.unpack(data)
    if values is None:
        from geometry_msgs.msg import PoseStamped

        msg = deserialize_message(bytes(data), PoseStamped)
        p, q = msg.pose.position, msg.pose.orientation
        if msg.header.frame_id != frame_id:
            raise BadMessage(f"frame {msg.header.frame_id!r} (expected {frame_id!r})")
        if p.z != 0.0 or q.x != 0.0 or q.y != 0.0:
            raise BadMessage(f"a pose out of the plane (z = {p.z!r}, orientation x, y = "
                             f"{q.x!r}, {q.y!r}; expected 0)")
        values = (msg.header.stamp.sec, msg.header.stamp.nanosec, p.x, p.y, q.z, q.w)
    sec, nanosec, x, y, qz, qw = values
    if qz == 0.0 and qw == 0.0:
        if not position_only:
            raise BadMessage("a pose without orientation (zero quaternion) where the tracker "
                             "measures the angle")
        if not (math.isfinite(x) and math.isfinite(y)):
            raise BadMessage(f"a non-finite position (x, y) = ({x!r}, {y!r})")
        return sec, nanosec, x, y, math.nan
    theta = 2.0 * math.atan2(qz, qw)
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
        raise BadMessage(f"a non-finite pose (x, y, theta) = ({x!r}, {y!r}, {theta!r})")
    return sec, nanosec, x, y, theta


def planar_orientation(theta):
    """(qz, qw) of a rotation by ``theta`` about z; (0, 0), not a rotation, for theta NaN (a
    position-only tracker measured no orientation)."""
    if math.isnan(theta):
        return 0.0, 0.0
    return math.sin(0.5 * theta), math.cos(0.5 * theta)


def planar_path_layout(frame_id, points):
    """nav_msgs/Path of ``points`` planar poses in ``frame_id``, each stamped like the path:
    (sec, nanosec, then per pose sec, nanosec, x, y, qz, qw). For packing only."""
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path

    msg = Path()
    msg.header.frame_id = frame_id
    fields = list(STAMP)
    for i in range(points):
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        msg.poses.append(pose)
        fields += [f"poses[{i}].header.stamp.sec", f"poses[{i}].header.stamp.nanosec",
                   f"poses[{i}].pose.position.x", f"poses[{i}].pose.position.y",
                   f"poses[{i}].pose.orientation.z", f"poses[{i}].pose.orientation.w"]
    return Layout(msg, fields, readable=False)
