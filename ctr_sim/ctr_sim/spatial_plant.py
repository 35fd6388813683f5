"""The plant's contact solved with the spatial model: the planar assumptions as a plant option.

The robot of Fig. 4.1 (rigid shaft through the entry port at angle q2 in the world X-Y plane,
tube exposed by q3) put into 3-D with one tube (:mod:`ctr_sim.ctr3d`):

* ``rotation_error``: the tube's rotation joint is off, the tube turned about its own axis by
  this angle, so its precurvature bends it out of the plane;
* ``wall_tilt``: the spring wall's normal is tilted out of the plane about the wall's trace
  in the plane, n = (cos t cos a, cos t sin a, sin t) with a the in-plane ``normal_angle``, so
  the wall meets the robot's plane where the planar model has it.

Each tick solves the frictionless contact f = ke (n . P - d cos t) >= 0 (Eq. 4.1 along the
wall's own normal, the force on the tip -f n) by Newton on f with the tip compliance of the
spatial model, warm-started by the last tick's force and shooting unknowns. The tracker sees
what a planar tracker in the plane would report: the tip projected into the plane and the angle
of the projected tangent. :class:`SpatialWall` has the ``solve`` of :class:`ctr_sim.wall.Wall`,
so :class:`ctr_sim.plant.SimulatedRobot` takes it as its wall.

Frames: the spatial base frame sits at the shaft end with z_s along the shaft, x_s the planar
tube frame's y (the side the tube curves to) and y_s = +Z (world, out of the plane).
"""
import math
from dataclasses import dataclass

import numpy as np

from .ctr3d import MAX_STEP_ANGLE, solve_ctr3d
from .ctr3d_robot import SpatialRobot, SpatialTube
from .robot import KE_RANGE, ContactSolution, world_to_base
from .validate import InputError, number
from .wall import MAX_TILT, Wall

POISSONS_RATIO = 0.33
#: Largest rotation-joint error the plant takes (rad, about 11 deg): the study's errors are
#: degrees; beyond that the "slightly off" planar robot is a different robot.
MAX_ROTATION_ERROR = 0.2
MAX_ITERATIONS = 30
#: Newton on the force stops when its step moves the tip and the wall less than this (m).
POSITION_TOLERANCE = 1e-13
#: RK4 step angle of the plant's spatial solves: a quarter of the model's default, for a tip
#: ~250x more accurate (about 2e-12 m), as :data:`ctr_sim.plant.PLANT_STEPS` does for the planar
#: plant; a 1e-10 m tip error would be ~1 uN through the tube's tip stiffness.
PLANT_STEP_ANGLE = MAX_STEP_ANGLE / 4
PLANT_MODELS = ("planar", "spatial")


def spatial_tube(tube, q3: float) -> SpatialRobot:
    """The exposed part of a planar ``tube`` (constant EI) as a one-tube spatial robot."""
    exposed = tube.exposed(q3)
    if exposed.flexural_rigidity_base != exposed.flexural_rigidity_tip:
        raise InputError("tube: the spatial model takes a tube of constant EI")
    ei = exposed.flexural_rigidity_base
    return SpatialRobot((SpatialTube(exposed.length, 0.0, ei, ei / (1.0 + POISSONS_RATIO),
                                     exposed.radius_base, exposed.radius_tip),), "exposed tube")


def base_rotation(q2: float) -> np.ndarray:
    """Columns: x_s, y_s, z_s of the spatial base frame in the world frame."""
    c, s = math.cos(q2), math.sin(q2)
    return np.array([[-s, 0.0, c], [c, 0.0, s], [0.0, 1.0, 0.0]])


@dataclass
class SpatialContactResult:
    """One spatial contact solve: force (N), world tip (X, Y, Z), world tip rotation."""

    converged: bool
    message: str
    force: float
    tip: np.ndarray
    rotation: np.ndarray
    unknowns: np.ndarray
    shots: int


def solve_spatial(robot: SpatialRobot, q1: float, q2: float, rotation_error: float, normal,
                  surface: float, ke: float, force: float = 0.0,
                  guess=None, step_angle: float = PLANT_STEP_ANGLE) -> SpatialContactResult:
    """Frictionless contact with the spring wall n . P = ``surface`` (world frame).

    ``force`` and ``guess`` (shooting unknowns) are the warm start of Newton on the force; it
    is bounded by :data:`MAX_ITERATIONS` solves and never returns NaN as converged.
    """
    rotation = base_rotation(q2)
    origin = q1 * np.array([math.cos(q2), math.sin(q2), 0.0])
    normal = np.asarray(normal, dtype=float)
    local_normal = rotation.T @ normal
    force, shots = max(0.0, float(force)), 0
    for _ in range(MAX_ITERATIONS):
        wrench = np.concatenate((-force * local_normal, np.zeros(3)))
        solution = solve_ctr3d(robot, [rotation_error], [0.0], wrench, compliance=True,
                               stability=False, guess=guess, step_angle=step_angle)
        shots += solution.shots
        if not solution.converged:
            return _failed(f"spatial contact: {solution.message}", shots)
        guess = solution.unknowns
        tip = origin + rotation @ solution.tip_position
        residual = ke * (normal @ tip - surface) - force
        if force == 0.0 and residual <= 0.0:
            return SpatialContactResult(True, "free: the unloaded tip does not reach the wall",
                                        0.0, tip, rotation @ solution.tip_rotation, guess, shots)
        normal_compliance = local_normal @ solution.compliance[:3, :3] @ local_normal
        step = residual / (ke * normal_compliance + 1.0)
        force = max(0.0, force + step)
        if abs(step) * (normal_compliance + 1.0 / ke) <= POSITION_TOLERANCE:
            return SpatialContactResult(True, "in contact", force, tip,
                                        rotation @ solution.tip_rotation, guess, shots)
    return _failed(f"spatial contact: Newton on the force did not converge in "
                   f"{MAX_ITERATIONS} solves", shots)


def _failed(message, shots):
    return SpatialContactResult(False, message, math.nan, np.full(3, math.nan),
                                np.full((3, 3), math.nan), np.full(3, math.nan), shots)


@dataclass
class SpatialContactSolution(ContactSolution):
    """A :class:`ctr_sim.robot.ContactSolution` of the spatial plant (in-plane data projected).

    ``tip_3d`` is the world tip (X, Y, Z) in m, ``unknowns`` the shooting unknowns (the next
    tick's warm start).
    """

    tip_3d: tuple = (math.nan,) * 3
    unknowns: tuple = ()


@dataclass(frozen=True)
class SpatialWall:
    """A plant wall whose contact the spatial model solves (see the module docstring).

    Parameters
    ----------
    wall : ctr_sim.wall.Wall
        The in-plane wall (position, stiffness, in-plane tilt, motion); frictionless.
    rotation_error : float
        The tube's rotation-joint error in rad.
    wall_tilt : float
        Tilt of the wall's normal out of the plane in rad.
    """

    wall: Wall
    rotation_error: float = 0.0
    wall_tilt: float = 0.0

    def __post_init__(self):
        number(self.rotation_error, "plant.rotation_error", -MAX_ROTATION_ERROR,
               MAX_ROTATION_ERROR, unit="rad")
        number(self.wall_tilt, "plant.wall_tilt", -MAX_TILT, MAX_TILT, unit="rad")
        number(self.wall.ke, "environment.ke", *KE_RANGE, unit="N/m")
        if self.wall.friction != 0.0:
            raise InputError("plant.model: spatial takes a frictionless wall; expected "
                             "environment.friction: 0")
        object.__setattr__(self, "_robots", {})

    wall_x = property(lambda self: self.wall.wall_x)
    ke = property(lambda self: self.wall.ke)
    normal_angle = property(lambda self: self.wall.normal_angle)

    def normal(self) -> np.ndarray:
        """The wall's unit normal (world), pointing away from the robot."""
        a, t = self.wall.normal_angle, self.wall_tilt
        return np.array([math.cos(t) * math.cos(a), math.cos(t) * math.sin(a), math.sin(t)])

    def _robot(self, tube, q3):
        robots = self._robots
        key = (id(tube), float(q3))
        if key not in robots:
            robots.clear()  # one exposed length at a time, as ctr_sim.robot.Robot caches it
            robots[key] = spatial_tube(tube, q3)
        return robots[key]

    def solve(self, robot, joints, time: float, warm_start=None,
              slip_velocity: float = 0.0) -> SpatialContactSolution:
        """The contact of the planar ``robot``'s tube at ``joints`` with this wall at ``time``.

        ``slip_velocity`` is ignored (no friction); ``warm_start`` is the last tick's solution.
        """
        q1, q2, q3 = (float(v) for v in joints)
        ke = self.wall.ke
        force, guess = 0.0, None
        if isinstance(warm_start, SpatialContactSolution) and warm_start.converged:
            force, guess = warm_start.force, np.array(warm_start.unknowns)
        result = solve_spatial(self._robot(robot.tube, q3), q1, q2, self.rotation_error,
                               self.normal(), math.cos(self.wall_tilt) * self.wall.surface(time),
                               ke, force, guess)
        if not result.converged:
            nan3 = (math.nan,) * 3
            return SpatialContactSolution(False, result.message, True, math.nan, nan3, nan3,
                                          nan3, math.nan, result.shots, math.nan)
        return self._projected(result, q1, q2, ke)

    def _projected(self, result, q1, q2, ke):
        """What the planar model's ContactSolution holds, from the spatial solution."""
        tangent = result.rotation[:, 2]
        heading = math.atan2(tangent[1], tangent[0])
        theta = q2 + math.remainder(heading - q2, 2.0 * math.pi)
        tip = (float(result.tip[0]), float(result.tip[1]), theta)
        c, s = math.cos(q2), math.sin(q2)
        load = -result.force * self.normal()
        wrench_base = (c * load[0] + s * load[1], -s * load[0] + c * load[1], 0.0)
        # m(0) about the out-of-plane axis y_s: the planar base moment (sign of the planar BVP)
        base_moment = float(result.unknowns[1])
        return SpatialContactSolution(
            True, result.message, result.force > 0.0, result.force, tip,
            tuple(world_to_base((q1, q2), tip)), wrench_base, base_moment, result.shots,
            result.force / ke, tuple(result.tip), tuple(result.unknowns))


def plant_wall(wall: Wall, model: str = "planar", rotation_error: float = 0.0,
               wall_tilt: float = 0.0):
    """The plant's wall: ``wall`` itself (planar) or a :class:`SpatialWall` around it."""
    if model == "planar":
        if rotation_error != 0.0 or wall_tilt != 0.0:
            raise InputError("plant.model: rotation_error and wall_tilt need model: spatial")
        return wall
    if model != "spatial":
        raise InputError(f"plant.model: expected one of {PLANT_MODELS}, got {model!r}")
    return SpatialWall(wall, rotation_error, wall_tilt)
