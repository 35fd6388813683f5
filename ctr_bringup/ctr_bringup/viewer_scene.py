"""What the live view shows, computed from the newest messages: frames, scene parts, plot rows.

Pure Python (no rclpy, no message packages, no Foxglove): :mod:`ctr_bringup.viewer_node` fills a
:class:`ViewState` from the graph's topics, and the Foxglove stream (:mod:`ctr_bringup.
viewer_foxglove`) and the ROS markers and frames (:mod:`ctr_bringup.viewer_ros`) both draw from
the same :func:`frames`, :func:`scene` and the plot rows here.

Geometry (``ctr_sim.robot``): the shaft passes through the entry port O (the world origin) at
angle ``q2`` from +X; the tube base is at ``q1`` along it; the tube leaves the base along the
shaft's x axis; the wall is the plane world X = ``wall_x``. Every quantity is in SI units; the
force arrows are drawn ``force_scale`` m long per N.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ctr_graph import topics

SHAFT_BEHIND = 0.02        # m of shaft drawn behind the entry port
SHAFT_DIAMETER = 1.0e-3    # m
TUBE_WIDTH = 3.0e-4        # m, line width of the tube
TIP_SIZE = 6.0e-4          # m, diameter of the tip sphere
WALL_THICKNESS = 1.0e-3    # m
WALL_SIZE = (0.04, 0.02)   # m, the wall's extent along world Y and Z
FORCE_SCALE = 2.0          # m of arrow per N of force (3 mN -> 6 mm)
ARROW_DIAMETER = 2.0e-4    # m, arrow shaft
ARROW_OFFSET_Z = 8.0e-4    # m between the desired, true and estimated arrows

#: Colours (r, g, b, a) of the scene parts, the same in Foxglove and RViz.
COLORS = {"tube": (0.95, 0.6, 0.1, 1.0), "shaft": (0.55, 0.55, 0.6, 1.0),
          "wall": (0.3, 0.5, 0.9, 0.35), "tip": (0.9, 0.1, 0.1, 1.0),
          "true_tip": (0.1, 0.8, 0.2, 1.0), "desired_force": (0.6, 0.6, 0.6, 1.0),
          "true_force": (0.1, 0.8, 0.2, 1.0), "estimated_force": (0.9, 0.1, 0.1, 1.0)}


@dataclass
class Frame:
    """A transform: ``child`` at ``translation`` (m) in ``parent``, turned by ``yaw`` (rad)
    about z."""

    parent: str
    child: str
    translation: tuple
    yaw: float = 0.0


@dataclass
class Arrow:
    """A force arrow from ``start`` along world +X (the tip pushing the wall) for a positive
    ``force``, ``force * scale`` m long."""

    name: str
    start: tuple
    force: float
    scale: float

    @property
    def length(self) -> float:
        return abs(self.force) * self.scale

    @property
    def end(self) -> tuple:
        return (self.start[0] + self.force * self.scale, self.start[1], self.start[2])


@dataclass
class Scene:
    """The parts of the 3-D view in the world frame (m); None where nothing is known yet."""

    tube: np.ndarray | None          # (n, 3) stations along the tube
    shaft: tuple | None              # (start, end) of the shaft's axis
    wall_center: tuple
    wall_size: tuple
    tip: tuple | None                # tracked tip position
    true_tip: tuple | None
    arrows: list = field(default_factory=list)


@dataclass
class ViewState:
    """The newest value of each stream the viewer reads (SI units, stamps in s of sim time).

    ``new`` names the streams updated since the last :meth:`take_new`.
    """

    joints: tuple | None = None            # q1 m, q2 rad, q3 m
    joints_stamp: float | None = None
    tip: tuple | None = None               # tracked tip: world X, Y (m), theta (rad)
    tip_stamp: float | None = None
    true_tip: tuple | None = None
    true_force: float | None = None        # normal force of the tip on the wall, N
    true_force_stamp: float | None = None
    status: dict | None = None             # ControllerStatus fields
    status_stamp: float | None = None
    tube: np.ndarray | None = None         # (n, 3) world points of /ctr/tube_shape
    new: set = field(default_factory=set)

    def take_new(self) -> set:
        """The names updated since the last call (and forget them)."""
        new, self.new = self.new, set()
        return new


def yaw_quaternion(yaw: float) -> tuple:
    """(x, y, z, w) of a turn by ``yaw`` rad about z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def z_to_direction_quaternion(yaw: float) -> tuple:
    """(x, y, z, w) turning +z onto the in-plane direction (cos yaw, sin yaw, 0): a cylinder's
    axis (Foxglove and RViz cylinders stand along z) laid along the shaft."""
    half = math.sqrt(0.5)
    # a quarter turn about z x d = (-sin, cos, 0), then the angle is exact for every yaw
    return (-math.sin(yaw) * half, math.cos(yaw) * half, 0.0, half)


def frames(state: ViewState) -> list:
    """world -> shaft -> tube_base -> tip from the measured joints and the tracked tip."""
    if state.joints is None:
        return []
    q1, q2, _ = state.joints
    chain = [Frame(topics.WORLD_FRAME, topics.SHAFT_FRAME, (0.0, 0.0, 0.0), q2),
             Frame(topics.SHAFT_FRAME, topics.TUBE_BASE_FRAME, (q1, 0.0, 0.0))]
    if state.tip is not None:
        from ctr_sim.robot import world_to_base

        x, y, theta = world_to_base(state.joints, state.tip)
        chain.append(Frame(topics.TUBE_BASE_FRAME, topics.TIP_FRAME, (float(x), float(y), 0.0),
                           float(theta)))
    return chain


def static_frames(wall_x: float) -> list:
    """world -> wall (the wall's free surface, x its normal into the wall): on /tf_static."""
    return [Frame(topics.WORLD_FRAME, topics.WALL_FRAME, (wall_x, 0.0, 0.0))]


def scene(state: ViewState, wall_x: float, force_scale: float = FORCE_SCALE) -> Scene:
    """The 3-D parts for ``state`` with the wall at world X = ``wall_x``."""
    shaft = None
    if state.joints is not None:
        q1, q2 = state.joints[0], state.joints[1]
        direction = (math.cos(q2), math.sin(q2), 0.0)
        shaft = (tuple(-SHAFT_BEHIND * d for d in direction), tuple(q1 * d for d in direction))
    tip = None if state.tip is None else (state.tip[0], state.tip[1], 0.0)
    true_tip = None if state.true_tip is None else (state.true_tip[0], state.true_tip[1], 0.0)
    arrows = []
    if tip is not None:
        forces = force_row(state)
        for k, name in enumerate(("desired", "true", "estimated")):
            if forces.get(name) is not None:
                start = (tip[0], tip[1], (k - 1) * ARROW_OFFSET_Z)
                arrows.append(Arrow(f"{name}_force", start, forces[name], force_scale))
    return Scene(tube=state.tube, shaft=shaft,
                 wall_center=(wall_x + WALL_THICKNESS / 2.0, 0.0, 0.0),
                 wall_size=(WALL_THICKNESS, *WALL_SIZE), tip=tip, true_tip=true_tip,
                 arrows=arrows)


def force_row(state: ViewState) -> dict:
    """Desired, true and estimated normal force (N) with the 1-sigma band of the estimate the
    controller used this tick (``ControllerStatus.force_sigma``; none while it is not finite)."""
    status = state.status or {}
    row = {"t": state.status_stamp, "desired": status.get("desired_force"),
           "estimated": status.get("estimated_force"), "true": state.true_force,
           "t_true": state.true_force_stamp, "std": None}
    std = status.get("force_sigma")
    if row["estimated"] is not None and std is not None and math.isfinite(std):
        row.update(std=std, estimated_low=row["estimated"] - std,
                   estimated_high=row["estimated"] + std)
    return row


def position_row(state: ViewState) -> dict:
    """Tangential (world Y) tip position, m: desired, tracked, true, and the controller's error."""
    status = state.status or {}
    return {"t": state.tip_stamp, "measured": None if state.tip is None else state.tip[1],
            "true": None if state.true_tip is None else state.true_tip[1],
            "t_status": state.status_stamp, "desired": status.get("desired_position"),
            "error": status.get("position_error")}


def joints_row(state: ViewState) -> dict:
    """Measured joints: q1 (m), q2 (rad), q3 (m)."""
    values = state.joints or (None, None, None)
    return {"t": state.joints_stamp, **dict(zip(topics.JOINT_NAMES, values))}


def safety_text(status: dict) -> str:
    """One word or phrase for the safety state: ok, stale input, or the binding limits."""
    if status.get("stale_input"):
        return "stale input"
    limits = list(status.get("active_limits") or ())
    if limits:
        return "limited: " + ", ".join(limits)
    return "saturated" if status.get("saturated") else "ok"


def status_row(state: ViewState) -> dict:
    """Controller phase, working mode, architecture, contact and the safety state."""
    status = state.status or {}
    keys = ("phase", "working_mode", "architecture", "in_contact", "saturated", "stale_input")
    row = {"t": state.status_stamp, **{k: status.get(k) for k in keys}}
    row["active_limits"] = list(status.get("active_limits") or ())
    row["safety"] = safety_text(status) if status else None
    return row
