"""The plant's environment when it is not the thesis's wall: moving, tilted, with friction.

The thesis's wall (Eq. 4.1) is a frictionless plate X = X_w on a spring k_e. :class:`Wall`
adds what a real retina does and a controller's model does not know:

* ``motion``: the free surface moves, X_w(t) = X_w + A sin(2 pi f t) (breathing, pulse);
* ``normal_angle``: the plate is tilted by alpha, its outward normal (toward the robot) at
  alpha from -X; it passes through (X_w, Y0), Y0 the unloaded tip's Y at the start;
* ``friction``: Coulomb friction mu along the surface, opposing the tip's sliding velocity
  (regularised over :data:`SLIP_SPEED` so that a tip at rest feels no chattering force).

A tilt is solved exactly by the robot's frictionless contact BVP in a world frame rotated by
-alpha (the robot pivots about the world origin, so rotating the world is rotating q2); the
friction needs a tip force off the normal and is solved by :func:`_friction_contact`, Newton on
(m0, F) with the exact tangents of one RK4 shot.
"""
import math
from dataclasses import dataclass

import numpy as np

from . import _kernels
from .robot import MAX_ITERATIONS, ContactSolution, Robot, base_to_world
from .validate import number

#: Sliding speed (m/s) over which Coulomb friction ramps to mu F: 1 um/s, well below the
#: 100-500 um/s of a peel, so the sliding tip sees the full mu F.
SLIP_SPEED = 1e-6
MAX_FRICTION = 1.0
MAX_TILT = 0.5          # rad


@dataclass(frozen=True)
class Wall:
    """Wall position, stiffness and what the thesis's model leaves out (SI units)."""

    wall_x: float
    ke: float
    friction: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    normal_angle: float = 0.0
    reference_y: float = 0.0

    def __post_init__(self):
        number(self.friction, "environment.friction", 0.0, MAX_FRICTION)
        number(self.amplitude, "environment.motion.amplitude", 0.0, 1e-3, unit="m")
        number(self.frequency, "environment.motion.frequency", 0.0, 100.0, unit="Hz")
        number(self.normal_angle, "environment.normal_angle", -MAX_TILT, MAX_TILT, unit="rad")

    @property
    def is_plain(self) -> bool:
        """The thesis's wall: still, untilted, frictionless."""
        return self.friction == 0.0 and self.amplitude == 0.0 and self.normal_angle == 0.0

    def surface(self, time: float) -> float:
        """Distance of the free surface from the origin along the normal at ``time``, m."""
        alpha = self.normal_angle
        offset = self.amplitude * math.sin(2.0 * math.pi * self.frequency * time)
        return math.cos(alpha) * self.wall_x + math.sin(alpha) * self.reference_y + offset

    def solve(self, robot: Robot, joints, time: float, warm_start=None,
              slip_velocity: float = 0.0) -> ContactSolution:
        """The contact of ``robot`` at ``joints`` with this wall at ``time`` (world frame)."""
        q1, q2, q3 = (float(v) for v in joints)
        alpha = self.normal_angle
        if self.is_plain:
            return robot.solve_contact(q1, q2, q3, self.wall_x, self.ke, warm_start=warm_start)
        rotated = _rotate(warm_start, -alpha)
        if self.friction > 0.0 and abs(slip_velocity) > 0.0:
            tangential = -self.friction * math.tanh(slip_velocity / SLIP_SPEED)
            solution = _friction_contact(robot, q1, q2 - alpha, q3, self.surface(time),
                                         self.ke, tangential, rotated)
        else:
            solution = robot.solve_contact(q1, q2 - alpha, q3, self.surface(time), self.ke,
                                           warm_start=rotated)
        return _rotate(solution, alpha)


def _rotate(solution, angle):
    """A ContactSolution with its world tip rotated by ``angle`` (base-frame data unchanged)."""
    if solution is None or not solution.converged:
        return solution
    x, y, theta = solution.tip
    c, s = math.cos(angle), math.sin(angle)
    return ContactSolution(solution.converged, solution.message, solution.in_contact,
                           solution.force, (c * x - s * y, s * x + c * y, theta + angle),
                           solution.tip_base, solution.wrench_base, solution.base_moment,
                           solution.iterations, solution.wall_displacement)


def _friction_contact(robot, q1, q2, q3, wall_x, ke, tangential, warm_start, xtol=1e-13):
    """Contact on the plate X = wall_x whose force on the tip is F (-1, tangential) (world).

    Newton on (m0, F): tip moment zero and X_tip = wall_x + F / ke, as the robot's BVP but
    with the friction's share of the force in the tip load.
    """
    exposed, _, params, free = robot.exposed(q3)
    free_world = base_to_world(q1, q2, free[1], free[2], free[0])
    if free_world[0] <= wall_x:
        return robot.solve_contact(q1, q2, q3, wall_x, ke)
    start = robot.solve_contact(q1, q2, q3, wall_x, ke, warm_start=warm_start)
    if not start.converged or not start.in_contact:
        return start
    c, s = math.cos(q2), math.sin(q2)
    # base-frame tip force per newton of normal force: world (-1, tangential) rotated by -q2
    direction = np.array([-c + s * tangential, s + c * tangential])
    columns = np.array([[1.0, 0.0, 0.0], [0.0, direction[0], direction[1]]])
    m0, force = start.base_moment, start.force
    grid = robot.grid(exposed, force)
    scale = exposed.length ** 2 / params[1]
    for shots in range(1, MAX_ITERATIONS + 1):
        tip = _kernels.shoot(grid, params, m0, force * direction[0], force * direction[1],
                             columns, 2, np.empty((0, _kernels.STATE)))
        residual = np.array([tip[3] * scale,
                             (q1 + tip[1]) * c - tip[2] * s - wall_x - force / ke])
        jacobian = np.array([[tip[7] * scale, tip[11] * scale],
                             [tip[5] * c - tip[6] * s, tip[9] * c - tip[10] * s - 1.0 / ke]])
        try:
            step = np.linalg.solve(jacobian, -residual)
        except np.linalg.LinAlgError:
            return _not_converged("friction contact: singular Newton system", shots)
        m0, force = m0 + step[0], force + step[1]
        if abs(step[1]) / ke + abs(step[0]) * abs(tip[5]) <= xtol:
            break
    else:
        return _not_converged("friction contact did not converge", shots)
    if not (math.isfinite(m0) and math.isfinite(force)):
        return _not_converged("friction contact: non-finite Newton step", shots)
    if force <= 0.0:
        return start
    fx, fy = force * direction
    world = base_to_world(q1, q2, tip[1], tip[2], tip[0])
    return ContactSolution(True, "in contact (sliding, Coulomb friction)", True, float(force),
                           world, (tip[1], tip[2], tip[0]), (fx, fy, 0.0), float(m0), shots,
                           float(force) / ke)


def _not_converged(message, shots):
    """A friction contact that failed: flagged, its numbers NaN (the plant holds its state)."""
    return ContactSolution(False, message, True, math.nan, (math.nan,) * 3, (math.nan,) * 3,
                           (math.nan,) * 3, math.nan, shots, math.nan)
