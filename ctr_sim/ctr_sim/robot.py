"""Hybrid robot (rigid shaft pivoting in the entry port + curved tube) and spring wall, Ch. 4.1.1.

Geometry (Fig. 4.1), shared by every package:

* World frame X-Y with its origin at the entry port O, the remote centre of motion.
* The rigid shaft passes through O at angle ``q2`` from +X; its distal end is at distance ``q1``
  from O along the shaft. The tube base frame has its origin there and its x axis along the shaft.
* The tube leaves the shaft tangent to it with exposed arc length ``q3`` (the distal q3 of the
  tube), curving counter-clockwise for positive curvature.
* The environment is a rigid plate on a spring ``k_e``: free surface X = ``wall_x``; frictionless
  one-sided contact. In contact the tip sits on the displaced surface and the force on the tip is
  -k_e (X_tip - wall_x) along X (Eq. 4.1).
"""
import math
from dataclasses import dataclass

import numpy as np

from . import _kernels
from .rod import (
    DEFAULT_STEPS,
    DEFAULT_XTOL,
    MAX_CONTINUATION,
    MAX_ITERATIONS,
    MAX_RK4_STEPS_PER_LOAD,
    integration_grid,
    load_limits,
    required_steps,
)
from .validate import InputError, number

KE_RANGE = (1e-3, 1e9)  # N/m; 5 N/m (soft retina) to 5e6 N/m (hard) sit well inside
#: Insertion q1 accepted, in m: the shaft end within 1 m of the entry port either way.
Q1_RANGE = (-1.0, 1.0)
#: Shaft angle q2 accepted, in rad.
Q2_RANGE = (-2.0 * math.pi, 2.0 * math.pi)


def exposed_steps(tube, exposed, force: float = 0.0, moment: float = 0.0,
                  steps: int = DEFAULT_STEPS) -> int:
    """RK4 steps over the ``exposed`` part of ``tube`` under a tip force (N) and moment (N m).

    The one rule the robot, and anything that must reproduce its numbers (the continuum-inverse
    estimator), uses: ``steps`` scaled to the exposed length, or what
    :func:`ctr_sim.rod.required_steps` asks for the load; for the whole tube it is the rule of
    :func:`ctr_sim.rod.solve_rod`.
    """
    return max(math.ceil(steps * exposed.length / tube.length),
               required_steps(exposed, force, abs(moment) + abs(force) * exposed.length))


def check_geometry(q1, q2, wall_x) -> tuple[float, float, float]:
    """(q1, q2, wall_x) as floats if the robot can stand so, else InputError with the range.

    q1 in ``Q1_RANGE``, q2 in ``Q2_RANGE``, and the wall beyond the entry port and the shaft end
    (wall_x > max(0, q1 cos q2)): the rigid shaft passes through the port to its end, so a wall
    short of either would cut through the shaft, which the point-contact model cannot hold.
    """
    q1 = number(q1, "q1", *Q1_RANGE, unit="m")
    q2 = number(q2, "q2", *Q2_RANGE, unit="rad")
    wall_x = number(wall_x, "wall_x", unit="m")
    shaft_x = max(0.0, q1 * math.cos(q2))
    if not wall_x > shaft_x:
        raise InputError(f"wall_x: expected a wall beyond the entry port and the shaft end, "
                         f"wall_x > {shaft_x:.6g} m (max(0, q1 cos q2)), got {wall_x!r}")
    return q1, q2, wall_x


def base_to_world(q1: float, q2: float, x: float, y: float, theta: float = 0.0) -> tuple:
    """Map a tube-base-frame pose to the world frame."""
    c, s = math.cos(q2), math.sin(q2)
    return (q1 + x) * c - y * s, (q1 + x) * s + y * c, q2 + theta


def world_to_base(joints, tip_world) -> np.ndarray:
    """Tip pose (x, y, theta) in the tube base frame from the world pose (X, Y, theta).

    The inverse of :func:`base_to_world`; what an estimator does with a tracked pose and the
    joint encoders.
    """
    q1, q2 = joints[0], joints[1]
    c, s = math.cos(q2), math.sin(q2)
    x_world, y_world, theta = tip_world[0], tip_world[1], tip_world[2]
    return np.array([c * x_world + s * y_world - q1, -s * x_world + c * y_world, theta - q2])


@dataclass
class ContactSolution:
    """Interaction of the robot with the spring wall.

    Attributes
    ----------
    converged : bool
    message : str
    in_contact : bool
    force : float
        Normal contact force on the tip in N (>= 0); the world wrench is (-force, 0, 0).
    tip : tuple of float
        World tip pose (X, Y, theta).
    tip_base : tuple of float
        Tip pose (x, y, theta) in the tube base frame.
    wrench_base : tuple of float
        Tip wrench (fx, fy, m) in the tube base frame, in N and N m.
    base_moment : float
        m(0) in N m.
    iterations : int
        RK4 shots spent.
    wall_displacement : float
        How far the wall is pushed, force / k_e, in m.
    """

    converged: bool
    message: str
    in_contact: bool
    force: float
    tip: tuple
    tip_base: tuple
    wrench_base: tuple
    base_moment: float
    iterations: int
    wall_displacement: float

    def as_dict(self) -> dict:
        return {"tip": dict(zip(("X", "Y", "theta"), self.tip)),
                "tip_base": dict(zip(("x", "y", "theta"), self.tip_base)),
                "force": self.force, "wrench_base": dict(zip(("fx", "fy", "m"),
                                                              self.wrench_base)),
                "in_contact": self.in_contact, "converged": self.converged,
                "base_moment": self.base_moment, "iterations": self.iterations,
                "wall_displacement": self.wall_displacement, "message": self.message}


class Robot:
    """The shaft-and-tube robot of Fig. 4.1; caches integration grids by exposed length.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
        The whole tube; ``q3`` exposes its distal part.
    steps : int
        RK4 steps over the full tube length (the exposed part gets proportionally fewer).
    xtol : float
        Tip accuracy of the Newton iterations in m.
    """

    def __init__(self, tube, steps: int = DEFAULT_STEPS, xtol: float = DEFAULT_XTOL):
        self.tube = tube
        self.steps = steps
        self.xtol = xtol
        self._cached_q3 = None
        self._cache = None
        self._max_force = math.inf  # the load limit of the cached exposed tube (N)
        #: The force of the last converged contact: the first grid of a solve without a warm
        #: start (so a solve whose answer is dropped puts it back: SimulatedRobot.prepare).
        self.last_force = 0.0

    def grid(self, exposed, force: float) -> np.ndarray:
        """RK4 grid of the exposed tube under a tip force (cached by ctr_sim.rod)."""
        return integration_grid(exposed.length, None,
                                exposed_steps(self.tube, exposed, force, 0.0, self.steps))[0]

    def exposed(self, q3: float) -> tuple:
        """(tube, unloaded grid, params, free tip state) for exposed length q3, cached for the
        last q3."""
        if q3 != self._cached_q3:
            exposed = self._cut(q3)
            grid = self.grid(exposed, 0.0)
            params = exposed.kernel_parameters()
            free = _kernels.shoot(grid, params, 0.0, 0.0, 0.0, np.zeros((0, 3)), 0,
                                  np.empty((0, 4)))
            self._cached_q3 = float(q3)
            self._cache = (exposed, grid, params, free)
            self._max_force = load_limits(exposed)[0]
        return self._cache

    def _cut(self, q3):
        return self.tube.exposed(number(q3, "q3", 0.0, self.tube.length, low_open=True,
                                        unit="m (the tube length)"))

    def free_tip(self, q1: float, q2: float, q3: float) -> tuple:
        """World tip pose of the unloaded robot (no wall)."""
        _, _, _, free = self.exposed(q3)
        return base_to_world(q1, q2, free[1], free[2], free[0])

    def solve_contact(self, q1: float, q2: float, q3: float, wall_x: float, ke: float,
                      warm_start=None) -> ContactSolution:
        """Solve the interaction BVP (Eq. 4.1-4.3) for joints (q1, q2, q3) and wall (X_w, k_e).

        ``warm_start`` is a previous :class:`ContactSolution` (e.g. the last tick at 1 kHz);
        it only changes the starting point of Newton, never the answer. Geometry that cannot be
        is refused (:func:`check_geometry`); a contact force beyond the tube's load limit
        (:func:`ctr_sim.rod.load_limits`) or past the work budget comes back not converged.
        """
        q1, q2, wall_x = check_geometry(q1, q2, wall_x)
        ke = number(ke, "ke", *KE_RANGE, unit="N/m")
        exposed, grid, params, free = self.exposed(q3)
        free_world = base_to_world(q1, q2, free[1], free[2], free[0])
        if free_world[0] <= wall_x:
            return ContactSolution(True, "free: the unloaded tip does not reach the wall", False,
                                   0.0, free_world, (free[1], free[2], free[0]),
                                   (0.0, 0.0, 0.0), 0.0, 1, 0.0)
        m0, force, grid_force = 0.0, 0.0, self.last_force
        if warm_start is not None and warm_start.in_contact and warm_start.converged:
            m0, force = warm_start.base_moment, warm_start.force
            grid_force = force
        max_force = self._max_force
        grid = self.grid(exposed, min(grid_force, max_force))
        shots, budget, message = 0, MAX_RK4_STEPS_PER_LOAD, "contact BVP did not converge"
        for _ in range(3):
            m0, force, ok, used, tip = _kernels.solve_contact_one(
                grid, params, q1, q2, wall_x, ke, m0, force, self.xtol, MAX_ITERATIONS,
                MAX_CONTINUATION, free_world[0], max(1, budget // (grid.size - 1)))
            shots += used
            budget -= used * (grid.size - 1)
            if not ok:
                if budget <= 0:
                    message += f" (work budget of {MAX_RK4_STEPS_PER_LOAD:g} RK4 steps spent)"
                break
            if not abs(force) <= max_force:
                ok = False
                message = (f"contact BVP: the wall force {force:.6g} N exceeds the tube's load "
                           f"limit {max_force:.6g} N (ctr_sim.rod.MAX_FORCE_NUMBER)")
                break
            needed = self.grid(exposed, force)
            if needed is grid:
                break
            grid = needed  # the grid follows the force (exposed_steps): solve again on it
        if not ok or force < 0.0:
            return ContactSolution(False, message, True, math.nan,
                                   (math.nan,) * 3, (math.nan,) * 3, (math.nan,) * 3, math.nan,
                                   int(shots), math.nan)
        self.last_force = force
        fx, fy = -force * math.cos(q2), force * math.sin(q2)
        world = base_to_world(q1, q2, tip[1], tip[2], tip[0])
        return ContactSolution(True, "in contact", True, force, world,
                               (tip[1], tip[2], tip[0]), (fx, fy, 0.0), m0, int(shots),
                               force / ke)

    def shape(self, q1: float, q2: float, q3: float, wrench_base=(0.0, 0.0, 0.0),
              points: int = 32, base_moment=None) -> tuple[np.ndarray, np.ndarray]:
        """World (X, Y) of the shaft end and ``points`` stations along the loaded tube.

        ``base_moment``: m(0) of a solution under this tip force (a :class:`ContactSolution`'s
        ``base_moment``, no tip moment): the shape is then one RK4 shot from it on a uniform
        grid through the stations (~30 us) instead of the rod solved again, and the cache of
        the last q3 is left as it is (the shape of an older tick, sent between ticks).
        """
        from .rod import solve_rod

        if base_moment is None:
            exposed, grid, _, _ = self.exposed(q3)
            sol = solve_rod(exposed, *wrench_base, s_eval=np.linspace(0.0, exposed.length,
                                                                      points),
                            steps=grid.size - 1)
            x, y = sol.x, sol.y
        else:
            exposed = self._cache[0] if q3 == self._cached_q3 else self._cut(q3)
            fx, fy = float(wrench_base[0]), float(wrench_base[1])
            needed = self.grid(exposed, math.hypot(fx, fy)).size - 1
            per_station = -(-needed // (points - 1))
            nodes = integration_grid(exposed.length, None, per_station * (points - 1))[0]
            path = np.empty((nodes.size, 4))      # theta, x, y, m at every node
            _kernels.shoot(nodes, exposed.kernel_parameters(), float(base_moment), fx, fy,
                           np.zeros((0, 3)), 0, path)
            x, y = path[::per_station, 1], path[::per_station, 2]
        c, sn = math.cos(q2), math.sin(q2)
        return (q1 + x) * c - y * sn, (q1 + x) * sn + y * c
