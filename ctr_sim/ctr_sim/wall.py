"""The plant's environment when it is not the thesis's wall: moving, tilted, with friction.

The thesis's wall (Eq. 4.1) is a frictionless plate X = X_w on a spring k_e. :class:`Wall`
adds what a real retina does and a controller's model does not know:

* ``motion``: the free surface moves, X_w(t) = X_w + A sin(2 pi f t) (breathing, pulse);
* ``normal_angle``: the plate is tilted by alpha, its outward normal (toward the robot) at
  alpha from -X; it passes through (X_w, Y0), Y0 the unloaded tip's Y at the start;
* ``friction``: Coulomb friction mu along the surface. A tip that touched the wall last tick
  sticks where it was while the force stays in the Coulomb cone |F_t| <= mu F_n, and slides
  along the cone's edge, the friction opposing the slide, once the stuck force leaves it
  (:func:`_coulomb_contact`, the stick-then-slip return mapping of quasi-static friction).

Deciding stick or slip from the force of this tick rather than from the last tick's slip
velocity matters when the tip pushes into the wall nearly along its stiff axis: there the tube's
cross-compliance C_nt is many times its normal one, and a friction force of fixed ratio t against
the slide changes the normal compliance to 1/k_e + C_nn - t C_nt, which vanishes for |t| well
below mu. Such a slide is self-locking (no solution with F_n > 0), and near it a solve that
imposed the slide finds a normal force far off the last tick's, from ticks whose joints are at
rest. The stuck solve's system is the tube's compliance plus the wall's, positive definite, so
it has one answer continuous in the joints, and at rest it is the last tick's.

A tilt is solved exactly by the robot's frictionless contact BVP in a world frame rotated by
-alpha (the robot pivots about the world origin, so rotating the world is rotating q2); the
friction needs a tip force off the normal and is solved by :func:`_shoot_contact`, Newton on
(m0, F_n) or (m0, F_n, F_t) with the exact tangents of one RK4 shot.
"""
import math
from dataclasses import dataclass

import numpy as np

from . import _kernels
from .robot import MAX_ITERATIONS, ContactSolution, Robot, base_to_world
from .validate import number

#: Sliding speed (m/s) over which the friction of a tip given as sliding ramps to mu F: 1 um/s,
#: well below the 100-500 um/s of a peel, so the sliding tip sees the full mu F.
SLIP_SPEED = 1e-6
MAX_FRICTION = 1.0
MAX_TILT = 0.5          # rad
#: Times the RK4 grid may follow the contact force (ctr_sim.robot.exposed_steps) in one solve.
MAX_REGRIDS = 3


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
        """The contact of ``robot`` at ``joints`` with this wall at ``time`` (world frame).

        Parameters
        ----------
        warm_start : ContactSolution, optional
            The last tick's contact. With friction it is also the contact's state: a tip that
            was in contact sticks where that solution left it, or slides from there
            (:func:`_coulomb_contact`).
        slip_velocity : float
            Without an in-contact ``warm_start``: the speed (m/s, along the surface) of a tip
            known to be sliding, which feels mu F tanh(v / SLIP_SPEED) against it; 0 touches
            down without friction.
        """
        q1, q2, q3 = (float(v) for v in joints)
        alpha = self.normal_angle
        if self.is_plain:
            return robot.solve_contact(q1, q2, q3, self.wall_x, self.ke, warm_start=warm_start)
        rotated = _rotate(warm_start, -alpha)
        plate = (q1, q2 - alpha, q3, self.surface(time), self.ke)
        if self.friction > 0.0 and _touching(rotated):
            solution = _coulomb_contact(robot, *plate, self.friction, rotated)
        elif self.friction > 0.0 and slip_velocity != 0.0:
            tangential = -self.friction * math.tanh(slip_velocity / SLIP_SPEED)
            solution = _friction_contact(robot, *plate, tangential, rotated)
        else:
            solution = robot.solve_contact(*plate, warm_start=rotated)
        return _rotate(solution, alpha)


def _touching(solution) -> bool:
    """A converged contact with the tip on the wall: a point the tip can stick to."""
    return (solution is not None and solution.converged and solution.in_contact and
            solution.force > 0.0)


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


def plate_force(solution) -> tuple[float, float]:
    """(normal, tangential) force of the wall on the tip in the plate's frame, N.

    The normal force pushes along -X, the tangential one along +Y, of the frame in which the
    plate is X = const (``solution`` in that frame: for a tilted wall, rotated by -alpha).
    """
    fx, fy, _ = solution.wrench_base
    q2 = solution.tip[2] - solution.tip_base[2]
    c, s = math.cos(q2), math.sin(q2)
    return -(c * fx - s * fy), s * fx + c * fy


def _coulomb_contact(robot, q1, q2, q3, wall_x, ke, mu, previous):
    """Stick-or-slip contact on the plate X = wall_x, ``previous`` the last tick's contact.

    First the tip stuck at the Y of ``previous``: (m0, F_n, F_t) with zero tip moment, the tip
    on the displaced plate and at that Y. Inside the cone that is the answer; outside, the tip
    slides with F_t = mu F_n sign(F_t of the stuck solve) (the friction resists the way the
    stuck force says the tip would go). A slide with no F_n > 0 is self-locking: the tip stays
    stuck.
    """
    start = robot.solve_contact(q1, q2, q3, wall_x, ke, warm_start=previous)
    if not start.converged or not start.in_contact:
        return start
    normal, tangential = plate_force(previous)
    stuck = _shoot_contact(robot, q1, q2, q3, wall_x, ke,
                           (previous.base_moment, normal, tangential), anchor=previous.tip[1])
    if not stuck.converged:
        return stuck
    normal, tangential = plate_force(stuck)
    if normal > 0.0 and abs(tangential) <= mu * normal:
        return stuck
    slide = _shoot_contact(robot, q1, q2, q3, wall_x, ke,
                           (stuck.base_moment, max(normal, start.force)),
                           ratio=math.copysign(mu, tangential))
    if not slide.converged or slide.force > 0.0:
        return slide
    return stuck if normal > 0.0 else start


def _friction_contact(robot, q1, q2, q3, wall_x, ke, tangential, warm_start):
    """Contact on the plate X = wall_x whose force on the tip is F (-1, tangential) (world).

    Newton on (m0, F): tip moment zero and X_tip = wall_x + F / ke, as the robot's BVP but
    with the friction's share of the force in the tip load.
    """
    start = robot.solve_contact(q1, q2, q3, wall_x, ke, warm_start=warm_start)
    if not start.converged or not start.in_contact:
        return start
    solution = _shoot_contact(robot, q1, q2, q3, wall_x, ke, (start.base_moment, start.force),
                              ratio=tangential)
    if solution.converged and solution.force <= 0.0:
        return start
    return solution


def _basis(q2, ratio, anchor):
    """Rows d(m0, fx, fy)/d(unknown): (m0, F_n) sliding at F_t = ratio F_n, or (m0, F_n, F_t)
    stuck (``anchor`` given); the plate-frame force (-F_n, F_t) turned into the base frame."""
    c, s = math.cos(q2), math.sin(q2)
    normal, tangent = np.array([-c, s]), np.array([s, c])
    if anchor is None:
        return np.array([[1.0, 0.0, 0.0], [0.0, *(normal + ratio * tangent)]])
    return np.array([[1.0, 0.0, 0.0], [0.0, *normal], [0.0, *tangent]])


def _shoot_contact(robot, q1, q2, q3, wall_x, ke, guess, ratio=0.0, anchor=None):
    """Newton on the tip-loaded tube: tip moment zero, X_tip = wall_x + F_n / ke and, when
    ``anchor`` is given, Y_tip = anchor (stuck; unknowns m0, F_n, F_t), else F_t = ratio F_n
    (sliding; unknowns m0, F_n). ``guess`` holds the unknowns' start values; the RK4 grid
    follows the force as the robot's own contact solve does."""
    exposed, _, params, _ = robot.exposed(q3)
    basis = _basis(q2, ratio, anchor)
    plate = _Plate(q1, q2, wall_x, ke, anchor, exposed.length ** 2 / params[1])
    unknowns, tip, shots, grid = np.array(guess, dtype=float), None, 0, None
    for _ in range(MAX_REGRIDS):
        load = unknowns @ basis
        needed = robot.grid(exposed, math.hypot(load[1], load[2]))
        if needed is grid:
            break
        grid = needed
        unknowns, tip, used, failure = _newton(grid, params, basis, plate, unknowns)
        shots += used
        if failure:
            return _not_converged(failure, shots)
    _, fx, fy = unknowns @ basis
    how = "sliding" if anchor is None else "sticking"
    world = base_to_world(q1, q2, tip[1], tip[2], tip[0])
    return ContactSolution(True, f"in contact ({how}, Coulomb friction)", True,
                           float(unknowns[1]), world, (tip[1], tip[2], tip[0]),
                           (float(fx), float(fy), 0.0), float(unknowns[0]), shots,
                           float(unknowns[1]) / ke)


@dataclass(frozen=True)
class _Plate:
    """The conditions of :func:`_newton`: joints q1, q2, the plate X = wall_x on its spring ke,
    the stick point's Y (None: sliding) and the tip-moment scale S^2 / EI (to metres)."""

    q1: float
    q2: float
    wall_x: float
    ke: float
    anchor: float | None
    moment_scale: float

    def residual(self, tip, tangents, normal_force):
        """(residuals in m, their Jacobian in the unknowns) of one shot."""
        c, s = math.cos(self.q2), math.sin(self.q2)
        x = self.q1 + tip[1]
        residual = [tip[3] * self.moment_scale, x * c - tip[2] * s - self.wall_x -
                    normal_force / self.ke]
        jacobian = [tangents[:, 3] * self.moment_scale, tangents[:, 1] * c - tangents[:, 2] * s]
        jacobian[1][1] -= 1.0 / self.ke
        if self.anchor is not None:
            residual.append(x * s + tip[2] * c - self.anchor)
            jacobian.append(tangents[:, 1] * s + tangents[:, 2] * c)
        return np.array(residual), np.array(jacobian)


def _newton(grid, params, basis, plate, unknowns, xtol=1e-13):
    """Newton on one grid: (unknowns, tip state, shots, None or why it failed)."""
    count = len(basis)
    tip = None
    for shots in range(1, MAX_ITERATIONS + 1):
        tip = _kernels.shoot(grid, params, *(unknowns @ basis), basis, count,
                             np.empty((0, _kernels.STATE)))
        tangents = tip[_kernels.STATE:_kernels.STATE * (count + 1)].reshape(count,
                                                                            _kernels.STATE)
        residual, jacobian = plate.residual(tip, tangents, unknowns[1])
        try:
            step = np.linalg.solve(jacobian, -residual)
        except np.linalg.LinAlgError:
            return unknowns, tip, shots, "friction contact: singular Newton system"
        unknowns = unknowns + step
        if not np.all(np.isfinite(unknowns)):
            return unknowns, tip, shots, "friction contact: non-finite Newton step"
        # the step's size as a tip displacement, m
        if np.max(np.abs(jacobian[1:]) @ np.abs(step)) <= xtol:
            return unknowns, tip, shots, None
    return unknowns, tip, MAX_ITERATIONS, "friction contact did not converge"


def _not_converged(message, shots):
    """A friction contact that failed: flagged, its numbers NaN (the plant holds its state)."""
    return ContactSolution(False, message, True, math.nan, (math.nan,) * 3, (math.nan,) * 3,
                           (math.nan,) * 3, math.nan, shots, math.nan)
