"""The viewer's Foxglove WebSocket server: its channels, their schemas and what goes on each.

Channels (``foxglove-sdk``; the 3-D ones in Foxglove's own protobuf schemas, the plots in JSON with
a JSON schema, so a client can read every channel from its advertisement):

- ``/scene`` (foxglove.SceneUpdate, scene rate): the tube (line strip), the shaft (cylinder),
  the wall (cube), the tracked and true tip (spheres), desired / true / estimated force arrows;
- ``/tf`` (foxglove.FrameTransforms, scene rate): world -> shaft -> tube_base -> tip, and wall;
- ``/tip`` (foxglove.PoseInFrame, scene rate): the tracked tip pose in world;
- ``/status`` (ctr.Status, JSON, scene rate): phase, working mode, contact, safety state;
- ``/plot/force`` (ctr.Force, JSON, plot rate): desired, true and estimated normal force (N),
  and the 1-sigma band of the estimate the controller used (its status's force_sigma);
- ``/plot/position`` (ctr.Position, JSON, plot rate): tangential tip position and error (m);
- ``/plot/joints`` (ctr.Joints, JSON, plot rate): q1 (m), q2 (rad), q3 (m).

Each message's log time is the wall clock when it was sent; the JSON rows carry the simulation
time of the values in ``t`` (s).
"""
from __future__ import annotations

from . import viewer_scene as vs

SCENE = "/scene"
FRAMES = "/tf"
TIP = "/tip"
STATUS = "/status"
FORCE_PLOT = "/plot/force"
POSITION_PLOT = "/plot/position"
JOINTS_PLOT = "/plot/joints"

_NUMBER = {"type": ["number", "null"]}
_TEXT = {"type": ["string", "null"]}
_FLAG = {"type": ["boolean", "null"]}


def _schema(title, properties):
    return {"title": title, "type": "object", "properties": properties}


#: JSON schemas of the JSON channels (SI units; ``t`` in s of simulation time).
JSON_SCHEMAS = {
    FORCE_PLOT: _schema("ctr.Force", {k: _NUMBER for k in (
        "t", "desired", "true", "estimated", "t_true", "std", "estimated_low",
        "estimated_high")}),
    POSITION_PLOT: _schema("ctr.Position", {k: _NUMBER for k in (
        "t", "measured", "true", "t_status", "desired", "error")}),
    JOINTS_PLOT: _schema("ctr.Joints", {k: _NUMBER for k in ("t", "q1", "q2", "q3")}),
    STATUS: _schema("ctr.Status", {
        "t": _NUMBER, "phase": _TEXT, "working_mode": _TEXT, "architecture": _TEXT,
        "in_contact": _FLAG, "saturated": _FLAG, "stale_input": _FLAG, "safety": _TEXT,
        "active_limits": {"type": "array", "items": {"type": "string"}}}),
}


class FoxgloveStream:
    """A Foxglove WebSocket server on ``host:port`` and the viewer's channels on it."""

    def __init__(self, host: str, port: int, name: str = "ctr"):
        import foxglove
        from foxglove.channels import (
            FrameTransformsChannel,
            PoseInFrameChannel,
            SceneUpdateChannel,
        )

        self.server = foxglove.start_server(name=name, host=host, port=port)
        self.scene = SceneUpdateChannel(SCENE)
        self.frames = FrameTransformsChannel(FRAMES)
        self.tip = PoseInFrameChannel(TIP)
        self.json = {topic: foxglove.Channel(topic, schema=schema, message_encoding="json")
                     for topic, schema in JSON_SCHEMAS.items()}
        self.sent = {topic: 0 for topic in (SCENE, FRAMES, TIP, *JSON_SCHEMAS)}

    @property
    def port(self) -> int:
        return self.server.port

    def send_plots(self, state: vs.ViewState, new: set) -> None:
        """The plot rows whose sources changed (``new``: stream names of :class:`ViewState`)."""
        if new & {"status", "true_force"}:
            self._json(FORCE_PLOT, vs.force_row(state))
        if new & {"tip", "true_tip", "status"}:
            self._json(POSITION_PLOT, vs.position_row(state))
        if "joints" in new:
            self._json(JOINTS_PLOT, vs.joints_row(state))

    def send_scene(self, state: vs.ViewState, wall_x: float, force_scale: float) -> None:
        """Scene, frames, tip pose and status of ``state``."""
        from foxglove.messages import FrameTransforms, SceneUpdate

        parts = vs.scene(state, wall_x, force_scale)
        self.scene.log(SceneUpdate(entities=_entities(parts)))
        self.sent[SCENE] += 1
        chain = vs.frames(state) + vs.static_frames(wall_x)
        self.frames.log(FrameTransforms(transforms=[_transform(f) for f in chain]))
        self.sent[FRAMES] += 1
        if state.tip is not None:
            self._tip(state.tip)
        if state.status is not None:
            self._json(STATUS, vs.status_row(state))

    def _json(self, topic, row):
        self.json[topic].log(row)
        self.sent[topic] += 1

    def _tip(self, tip):
        from foxglove.messages import PoseInFrame

        x, y, theta = tip
        self.tip.log(PoseInFrame(frame_id=vs.topics.WORLD_FRAME,
                                 pose=_pose((x, y, 0.0), vs.yaw_quaternion(theta))))
        self.sent[TIP] += 1

    def close(self) -> None:
        self.server.stop()


def _vector(values):
    from foxglove.messages import Vector3

    return Vector3(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def _pose(position, quaternion=(0.0, 0.0, 0.0, 1.0)):
    from foxglove.messages import Pose, Quaternion

    x, y, z, w = quaternion
    return Pose(position=_vector(position), orientation=Quaternion(x=x, y=y, z=z, w=w))


def _color(name):
    from foxglove.messages import Color

    r, g, b, a = vs.COLORS[name]
    return Color(r=r, g=g, b=b, a=a)


def _transform(frame: vs.Frame):
    from foxglove.messages import FrameTransform, Quaternion

    x, y, z, w = vs.yaw_quaternion(frame.yaw)
    return FrameTransform(parent_frame_id=frame.parent, child_frame_id=frame.child,
                          translation=_vector(frame.translation),
                          rotation=Quaternion(x=x, y=y, z=z, w=w))


def _entities(parts: vs.Scene) -> list:
    """One SceneEntity per part (ids: tube, shaft, wall, tip, true_tip, <name>_force)."""
    from foxglove.messages import (
        ArrowPrimitive,
        CubePrimitive,
        CylinderPrimitive,
        LinePrimitive,
        Point3,
        SceneEntity,
        SpherePrimitive,
    )

    world = vs.topics.WORLD_FRAME
    entities = [SceneEntity(frame_id=world, id="wall", cubes=[CubePrimitive(
        pose=_pose(parts.wall_center), size=_vector(parts.wall_size), color=_color("wall"))])]
    if parts.tube is not None:
        points = [Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in parts.tube]
        entities.append(SceneEntity(frame_id=world, id="tube", lines=[LinePrimitive(
            thickness=vs.TUBE_WIDTH, points=points, color=_color("tube"))]))
    if parts.shaft is not None:
        (start, end), yaw = parts.shaft, _shaft_yaw(parts.shaft)
        length = sum((e - s) ** 2 for s, e in zip(start, end)) ** 0.5
        middle = tuple((s + e) / 2.0 for s, e in zip(start, end))
        entities.append(SceneEntity(frame_id=world, id="shaft", cylinders=[CylinderPrimitive(
            pose=_pose(middle, vs.z_to_direction_quaternion(yaw)),
            size=_vector((vs.SHAFT_DIAMETER, vs.SHAFT_DIAMETER, length)), bottom_scale=1.0,
            top_scale=1.0, color=_color("shaft"))]))
    for name, position in (("tip", parts.tip), ("true_tip", parts.true_tip)):
        if position is not None:
            entities.append(SceneEntity(frame_id=world, id=name, spheres=[SpherePrimitive(
                pose=_pose(position), size=_vector((vs.TIP_SIZE,) * 3), color=_color(name))]))
    for arrow in parts.arrows:
        turn = (0.0, 0.0, 0.0, 1.0) if arrow.force >= 0.0 else (0.0, 0.0, 1.0, 0.0)
        head = min(arrow.length / 3.0, 4.0 * vs.ARROW_DIAMETER)
        entities.append(SceneEntity(frame_id=world, id=arrow.name, arrows=[ArrowPrimitive(
            pose=_pose(arrow.start, turn), shaft_length=max(arrow.length - head, 0.0),
            shaft_diameter=vs.ARROW_DIAMETER, head_length=head,
            head_diameter=2.5 * vs.ARROW_DIAMETER, color=_color(arrow.name))]))
    return entities


def _shaft_yaw(shaft) -> float:
    import math

    (x0, y0, _), (x1, y1, _) = shaft
    return math.atan2(y1 - y0, x1 - x0)


# ------------------------------------------------------------------------------ the launcher's side
DEFAULT_ADDRESS = ("127.0.0.1", 8765)


def parse_address(text: str) -> tuple:
    """``PORT`` or ``HOST:PORT`` (``--foxglove``) as (host, port); ValueError naming the range."""
    host, _, port = text.rpartition(":")
    host = host or DEFAULT_ADDRESS[0]
    if not port.isdigit() or not 0 <= int(port) <= 65535 or not host:
        raise ValueError(f"expected PORT (0-65535) or HOST:PORT, got {text!r}")
    return host, int(port)


def viewer_command(address: tuple, wall_x: float, mode: str, recording: bool,
                   stats_file=None) -> list:
    """argv that starts the viewer node (the venv's ``ctr_viewer``) for a launched run."""
    import sys
    from pathlib import Path

    executable = Path(sys.executable).parent / "ctr_viewer"
    argv = [str(executable)] if executable.exists() else \
        [sys.executable, "-m", "ctr_bringup.viewer_node"]
    host, port = address
    parameters = {"host": host, "port": port, "wall_x": repr(float(wall_x)), "mode": mode,
                  "recording": str(bool(recording)).lower()}
    if stats_file is not None:
        parameters["stats_file"] = str(stats_file)
    argv.append("--ros-args")
    for key, value in parameters.items():
        argv += ["-p", f"{key}:={value}"]
    return argv
