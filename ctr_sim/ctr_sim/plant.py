"""The simulated hardware: joint servos, the interaction BVP and a tracker (Fig. 4.11).

This is the plant both the offline closed loop (``ctr sim run``) and the simulator node step, so
the two produce the same numbers. The controller sees only what a real one would: joint encoder
readings and the tracked tip pose (delayed and noisy); the true contact force is for evaluation.
"""
import math
from dataclasses import dataclass

import numpy as np

from .robot import Robot
from .tracker import Tracker, TrackerModel
from .validate import InputError, number
from .wall import Wall

#: RK4 steps over the whole tube for the simulated hardware: four times the solver's default, so
#: the plant's tip is ~250x more accurate than a model run at the default (well below 1e-10 m).
#: Estimating micro-newtons through a ~15 kN/m tip stiffness needs that (ctr reproduce shows it).
PLANT_STEPS = 64


@dataclass
class PlantState:
    """What the plant holds after a tick.

    Attributes
    ----------
    time : float
        Simulated time in s.
    joints : ndarray, shape (3,)
        Actual joint positions (q1 m, q2 rad, q3 m), as the encoders read them.
    tip : ndarray, shape (3,)
        True world tip pose (X, Y, theta).
    tracked_tip : ndarray, shape (3,)
        The tracker's reading: the true pose ``latency`` ago plus noise (theta NaN for a
        position-only tracker); between samples the last delivered one.
    tracked_time : float
        Time at which the tracked pose was true (the stamp a tracker would give).
    tracked_fresh : bool
        The tracker delivered this sample at this tick (False between samples, after a loss).
    force : float
        True normal contact force in N (evaluation only).
    in_contact : bool
    solver_ok : bool
        False when this tick's contact BVP failed; the plant then kept the last good state.
    contact : ctr_sim.robot.ContactSolution
    """

    time: float
    joints: np.ndarray
    tip: np.ndarray
    tracked_tip: np.ndarray
    tracked_time: float
    force: float
    in_contact: bool
    solver_ok: bool
    contact: object
    tracked_fresh: bool = True


def _limits(joint_limits, tube_length):
    default = ((-math.inf, math.inf), (-math.pi, math.pi), (1e-4 * tube_length, tube_length))
    limits = np.array(default if joint_limits is None else joint_limits, dtype=float)
    if limits.shape != (3, 2) or np.any(limits[:, 0] > limits[:, 1]):
        raise InputError("joint_limits: expected [[q1_min, q1_max], [q2_min, q2_max], "
                         "[q3_min, q3_max]] with min <= max")
    if limits[2, 0] <= 0.0 or limits[2, 1] > tube_length:
        raise InputError(f"joint_limits.q3: expected 0 < q3_min <= q3_max <= tube length "
                         f"({tube_length!r} m)")
    return limits


class SimulatedRobot:
    """Robot + wall + tracker, advanced in fixed ticks.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
    wall_x, ke : float
        Wall free surface X (m) and spring stiffness (N/m).
    joints : array_like, shape (3,)
        Initial joint positions (q1, q2, q3).
    servo_time_constant : float
        First-order lag of each joint servo in s (0 = the setpoint is reached in one tick).
    joint_limits : array_like, shape (3, 2), optional
        Hard stops; setpoints beyond them are clipped.
    tracker : ctr_sim.tracker.TrackerModel, optional
        Noise, rate, latency, dropouts, outliers and seed of the tracker
        (:mod:`ctr_sim.tracker`); when None, ``tracker_noise``, ``tracker_angle_noise``,
        ``tracker_latency`` and ``seed`` give a tracker sampling every tick.
    tracker_noise, tracker_angle_noise, tracker_latency, seed
        Shorthand for ``TrackerModel(noise, angle_noise, None, latency, seed=seed)``.
    dt : float
        Tick length in s.
    steps : int
        Least RK4 steps over the whole tube of the contact solve (the hardware's resolution).
    wall : ctr_sim.wall.Wall, optional
        A moving, tilted or rough wall (default: the plate ``wall_x`` on the spring ``ke``), or
        a :class:`ctr_sim.spatial_plant.SpatialWall`: the contact solved with the spatial
        model (rotation-joint error, wall tilted out of the plane), the tip projected into
        the plane.
    refuse_initial_contact : bool
        Raise InputError when the tip starts pressed into the wall (a scenario's start must be
        in free space: the force there is not controlled).
    """

    def __init__(self, tube, wall_x, ke, joints, *, servo_time_constant=0.0, joint_limits=None,
                 tracker=None, tracker_noise=0.0, tracker_angle_noise=0.0, tracker_latency=0.0,
                 dt=1e-3, seed=0, steps=PLANT_STEPS, wall=None, refuse_initial_contact=False):
        servo_time_constant = number(servo_time_constant, "servo_time_constant", 0.0, unit="s")
        dt = number(dt, "dt", 0.0, low_open=True, unit="s")
        if tracker is None:
            tracker = TrackerModel(
                noise=number(tracker_noise, "tracker_noise", 0.0, unit="m"),
                angle_noise=number(tracker_angle_noise, "tracker_angle_noise", 0.0, unit="rad"),
                latency=number(tracker_latency, "tracker_latency", 0.0, unit="s"), seed=seed)
        self.robot = Robot(tube, steps=steps)
        self.wall = Wall(float(wall_x), float(ke)) if wall is None else wall
        self.wall_x = self.wall.wall_x
        self.ke = self.wall.ke
        self.dt = dt
        self.limits = _limits(joint_limits, tube.length)
        self.servo_gain = 1.0 if servo_time_constant == 0.0 else \
            1.0 - math.exp(-dt / servo_time_constant)
        self.tracker = Tracker(tracker, dt)
        self.latency_ticks = self.tracker.latency_ticks
        joints = np.array(joints, dtype=float)
        if joints.shape != (3,) or not np.all(np.isfinite(joints)):
            raise InputError("joints: expected three finite numbers (q1 m, q2 rad, q3 m)")
        self.setpoint = self.clip(joints)
        self._prepared = None     # (state it was solved from, setpoint bytes, contact, memory)
        self.state = self._solve(0.0, self.setpoint.copy(), None)
        if not self.state.solver_ok:
            raise InputError("joints: the contact BVP does not converge at the initial joints")
        if refuse_initial_contact and self.state.in_contact and self.state.force > 0.0:
            raise InputError(f"environment: the tip starts inside the wall (true force "
                             f"{self.state.force * 1e3:.4g} mN at joints.initial); expected a "
                             f"start in free space (environment.wall_gap > 0)")

    def clip(self, joints):
        """Joint positions clipped to the hard stops."""
        # np.clip took 2.7 us a call against 1.3 us (timeit): the step clips every tick
        return np.minimum(np.maximum(np.asarray(joints, dtype=float), self.limits[:, 0]),
                          self.limits[:, 1])

    def _solve(self, time, joints, previous, contact=None):
        # the last contact is also the friction's state: where the tip sticks (ctr_sim.wall)
        if contact is None:
            contact = self.wall.solve(self.robot, joints, time,
                                      warm_start=None if previous is None else previous.contact)
        if not contact.converged:
            if previous is None:
                return PlantState(time, joints, np.full(3, np.nan), np.full(3, np.nan), time,
                                  math.nan, False, False, contact, False)
            # keep the last physically consistent state rather than move to an unknown one
            held = PlantState(time, previous.joints, previous.tip, previous.tracked_tip,
                              previous.tracked_time, previous.force, previous.in_contact, False,
                              previous.contact, False)
            return held
        tip = np.array(contact.tip)
        sample = self.tracker.observe(time, tip)
        return PlantState(time, joints, tip, sample.pose, sample.time, contact.force,
                          contact.in_contact, True, contact, sample.fresh)

    def _toward(self, setpoint):
        """(clipped setpoint, the joints one tick toward it); InputError unless three finite
        numbers."""
        setpoint = np.asarray(setpoint, dtype=float)
        if setpoint.shape != (3,) or not np.isfinite(setpoint).all():
            raise InputError("setpoint: expected three finite numbers (q1 m, q2 rad, q3 m)")
        setpoint = self.clip(setpoint)
        return setpoint, self.state.joints + self.servo_gain * (setpoint - self.state.joints)

    def prepare(self, setpoint) -> None:
        """Solve the contact of the next tick toward ``setpoint`` now, between ticks, as the
        hardware moves between its samples: the next :meth:`step` toward the same setpoint
        takes it instead of solving (same numbers), one toward another solves as before.

        The tracker is not sampled here (its noise is drawn in :meth:`step`), so a preparation
        that is not taken changes nothing.
        """
        setpoint, joints = self._toward(setpoint)
        # the memory before the first of this tick's preparations: what a discarded one restores
        memory = self._prepared[3] if self.prepared else self.robot.last_force
        contact = self.wall.solve(self.robot, joints, self.state.time + self.dt,
                                  warm_start=self.state.contact)
        self._prepared = (self.state, setpoint.tobytes(), contact, memory)

    @property
    def prepared(self) -> bool:
        """The next tick's contact is solved (:meth:`prepare`) and not yet taken."""
        return self._prepared is not None and self._prepared[0] is self.state

    def step(self, setpoint):
        """Advance one tick toward the joint ``setpoint`` and return the new :class:`PlantState`.

        A setpoint that is not three finite numbers raises InputError and changes nothing.
        """
        setpoint, joints = self._toward(setpoint)
        contact = None
        if self.prepared:
            _, prepared_for, prepared, memory = self._prepared
            if prepared_for == setpoint.tobytes():
                contact = prepared
            else:   # solved toward another setpoint: as if it had not been
                self.robot.last_force = memory
        self._prepared = None
        self.setpoint = setpoint
        self.state = self._solve(self.state.time + self.dt, joints, self.state, contact)
        return self.state

    def shape(self, state: PlantState, points: int):
        """World (X, Y, heading) from the entry port along the shaft and ``points`` stations of
        the loaded tube of ``state``; the last heading is the tip's."""
        x, y = self.robot.shape(*state.joints, state.contact.wrench_base, points,
                                base_moment=state.contact.base_moment)
        x, y = np.concatenate(([0.0], x)), np.concatenate(([0.0], y))
        return x, y, np.append(np.arctan2(np.diff(y), np.diff(x)), state.tip[2])
