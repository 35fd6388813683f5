"""The per-tick messages as CDR bytes: fill a template instead of building Python messages.

At 1 kHz the Python side of rclpy costs more than the work: building and converting a message takes
20-40 us, taking one as a Python object ~50 us more than taking its bytes (measured on this
machine). The graph's per-tick messages have a fixed layout (same frame, same joint names), so a
:class:`Layout` serializes a template once with rclpy, finds where each numeric field sits in the
bytes (by writing distinct sentinel values), and then packs or unpacks only those fields.

Unpacking checks that everything else in the bytes (encapsulation, frame, names, sequence lengths)
equals the template, except the alignment padding, which serializers leave undefined (found once
per layout: the bytes whose change the deserializer does not see); a message that differs (another
frame, other joint names, another length) is not misread: :meth:`Layout.unpack` returns None and
the caller deserializes it the ordinary way (``rclpy.serialization.deserialize_message``)."""
import contextlib
import math
import os
import struct
import sys

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from .topics import JOINT_NAMES, TUBE_BASE_FRAME

_KINDS = {float: "<d", int: "<I", bool: "<?"}
#: Serializations tried to tell a bool's byte from padding that changed with it.
BOOL_TRIES = 8


def _sentinel(kind, i):
    """A value of field ``i`` whose byte pattern occurs nowhere else in the message (None for a
    bool: one byte cannot be told apart, it is found by flipping it)."""
    if kind is bool:
        return None
    return 1234567.0 + 0.001 * (i + 1) if kind is float else 0x5A3C0000 + i


@contextlib.contextmanager
def _native_stderr_silenced():
    """File descriptor 2 to /dev/null for the block (C code prints there, not to sys.stderr)."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def _resolve(msg, path):
    """(parent object, attribute or index) of a dotted path like ``pose.position.x`` or
    ``position[2]``."""
    *parents, last = path.split(".")
    obj = msg
    for name in parents:
        if name.endswith("]"):
            name, index = name[:-1].split("[")
            obj = getattr(obj, name)[int(index)]
        else:
            obj = getattr(obj, name)
    if last.endswith("]"):
        name, index = last[:-1].split("[")
        return getattr(obj, name), int(index)
    return obj, last


def _set(msg, path, value):
    parent, key = _resolve(msg, path)
    if isinstance(key, int):
        parent[key] = value
    else:
        setattr(parent, key, value)


class Layout:
    """Pack/unpack the numeric ``fields`` of messages shaped like ``template``.

    Parameters
    ----------
    template : message
        A message with the constant parts (frame, names, sequence lengths) set.
    fields : sequence of str
        Dotted paths of float64, int32, uint32 or bool fields (``header.stamp.sec`` is int32 but
        holds non-negative times here and is packed as unsigned), in the order of pack/unpack
        values.
    readable : bool
        False for a layout only ever packed: skips finding the padding, which :meth:`unpack`
        needs (costly for big messages).
    """

    def __init__(self, template, fields, readable=True):
        self.msg_type = type(template)
        self.frame_id = getattr(getattr(template, "header", None), "frame_id", None)
        self.fields = tuple(fields)
        kinds = []
        for i, path in enumerate(self.fields):
            parent, key = _resolve(template, path)
            current = parent[key] if isinstance(key, int) else getattr(parent, key)
            kind = bool if isinstance(current, bool) else \
                float if isinstance(current, float) else int
            kinds.append(kind)
            # distinct values whose 4/8-byte patterns occur nowhere else in the message
            _set(template, path, False if kind is bool else _sentinel(kind, i))
        data = serialize_message(template)
        self.offsets = [self._locate(template, data, path, kind, _sentinel(kind, i))
                        for i, (path, kind) in enumerate(zip(self.fields, kinds))]
        self.structs = [struct.Struct(_KINDS[kind]) for kind in kinds]
        for path, kind in zip(self.fields, kinds):
            _set(template, path, kind(0))
        data = bytearray(serialize_message(template))
        self.size = len(data)
        fields = set()
        for offset, packer in zip(self.offsets, self.structs):
            fields.update(range(offset, offset + packer.size))
        padding = set()
        if readable:
            with _native_stderr_silenced():  # the C deserializer prints on corrupted lengths
                padding = self._padding(data, [i for i in range(self.size) if i not in fields],
                                        template)
        for i in padding:
            data[i] = 0
        meaningful = [i for i in range(self.size) if i not in fields and i not in padding]
        self.template = bytes(data)
        # runs of bytes that must equal the template for the fast unpack to apply
        self.constant = []
        for i in meaningful:
            if self.constant and self.constant[-1][1] == i:
                self.constant[-1][1] = i + 1
            else:
                self.constant.append([i, i + 1])
        self.constant = [(begin, end, self.template[begin:end]) for begin, end in self.constant]
        self.readable = readable
        self._buffer = bytearray(self.template)
        self._runs, self._by_offset, self._by_field = self._merged_runs()

    def _merged_runs(self):
        """Fields next to each other as one Struct each (pad bytes for the zero bytes between),
        so a message packs and unpacks in a few calls instead of one per field.

        Returns ``(((offset, Struct, first, stop), ...), by_offset, by_field)``: values
        ``first:stop`` of the fields sorted by offset go to ``offset``; ``by_offset`` puts values
        in ``fields`` order into that order and ``by_field`` back (both None when the two orders
        are the same).
        """
        order = sorted(range(len(self.fields)), key=self.offsets.__getitem__)
        runs = []
        for position, index in enumerate(order):
            offset, code = self.offsets[index], self.structs[index].format[1:]
            if runs:
                _, codes, end, _ = runs[-1]
                gap = self.template[end:offset]
                if offset >= end and not any(gap):  # packing writes pad bytes as zeros
                    codes.append(f"{len(gap)}x{code}" if gap else code)
                    runs[-1][2] = offset + self.structs[index].size
                    continue
            runs.append([offset, [code], offset + self.structs[index].size, position])
        stops = [run[3] for run in runs[1:]] + [len(order)]
        merged = tuple((start, struct.Struct("<" + "".join(codes)), first, stop)
                       for (start, codes, _, first), stop in zip(runs, stops))
        if order == list(range(len(order))):
            return merged, None, None
        return merged, tuple(order), tuple(order.index(i) for i in range(len(order)))

    def _locate(self, template, data, path, kind, sentinel):
        """Byte offset of field ``path`` in ``data`` (the template serialized with sentinels)."""
        if kind is bool:
            # the one byte that is 0 unset and 1 set; the padding is undefined and may change
            # between two serializations, so until one byte is left, again with fresh ones
            candidates = None
            for _ in range(BOOL_TRIES):
                unset = serialize_message(template)
                _set(template, path, True)
                flipped = serialize_message(template)
                _set(template, path, False)
                found = {i for i, (a, b) in enumerate(zip(unset, flipped)) if (a, b) == (0, 1)}
                candidates = found if candidates is None else candidates & found
                if len(flipped) != len(unset) or len(candidates) <= 1:
                    break
            offset = min(candidates) if len(candidates) == 1 and len(flipped) == len(data) \
                else -1
        else:
            pattern = struct.pack(_KINDS[kind], sentinel)
            offset = data.find(pattern)
            if data.find(pattern, offset + 1) >= 0:
                offset = -1
        if offset < 0:
            raise ValueError(f"{self.msg_type.__name__}.{path}: cannot locate it in the "
                             "serialized template")
        return offset

    def _padding(self, data, candidates, reference):
        """The bytes among ``candidates`` that the deserializer ignores (alignment padding).

        Flips a group of bytes at once and splits it only when the message changes, so a
        message of n bytes takes O(runs log n) deserializations, not n.
        """
        padding = set()

        def unchanged(group):
            mutated = bytearray(data)
            for i in group:
                mutated[i] ^= 0xFF
            try:
                return deserialize_message(bytes(mutated), self.msg_type) == reference
            except Exception:  # a corrupted length: these bytes matter
                return False

        def probe(group):
            if unchanged(group):
                padding.update(group)
            elif len(group) > 1:
                probe(group[:len(group) // 2])
                probe(group[len(group) // 2:])

        runs, run = [], []
        for i in candidates:
            if run and i != run[-1] + 1:
                runs.append(run)
                run = []
            run.append(i)
        if run:
            runs.append(run)
        for run in runs:
            probe(run)
        return padding

    def pack(self, *values):
        """CDR bytes of the template with ``values`` in ``fields`` order."""
        if self._by_offset is not None:
            values = [values[i] for i in self._by_offset]
        buffer = self._buffer
        for offset, packer, first, stop in self._runs:
            packer.pack_into(buffer, offset, *values[first:stop])
        return bytes(buffer)

    def unpack(self, data):
        """The field values of ``data`` (a tuple), or None when its layout is not the template's."""
        if not self.readable:
            raise TypeError(f"this {self.msg_type.__name__} layout is for packing only")
        if len(data) != self.size:
            return None
        for begin, end, expected in self.constant:
            if data[begin:end] != expected:
                return None
        values = ()
        for offset, packer, _, _ in self._runs:
            values += packer.unpack_from(data, offset)
        return values if self._by_field is None else tuple(values[i] for i in self._by_field)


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
        parent, key = _resolve(msg, path)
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

        msg = deserialize_message(data, JointState)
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

        msg = deserialize_message(data, PoseStamped)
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
