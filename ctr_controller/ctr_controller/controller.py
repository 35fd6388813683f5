"""The indirect hybrid force/position controller of Fig. 4.11, one tick at a time.

Per tick (:meth:`HybridController.step`), using only what a real controller has (joint readings
and the tracked tip pose):

1. tip pose in the tube base frame -> force estimate and Cartesian stiffness K at this
   deflection (ctr_estimator: Eq. 3.14 by default, or the continuum inverse);
2. contact state machine: ``approach`` (move toward the wall at the approach speed, tangential
   position held, force loop off) until the estimated normal force reaches the contact
   threshold, then ``contact``; the reference trajectories run on the time since first contact;
3. the task-space law of Eq. (4.5)-(4.10) (:mod:`ctr_controller.laws`) with K_r^-1 = K^-1 +
   K_e^-1, k_e known or estimated online (:mod:`ctr_controller.environment`);
4. safety: tip speed, force ceiling, joint limits; a binding limit freezes the integrators;
5. Eq. (4.11): joint increments by the (weighted pseudo-)inverse of the robot Jacobian in the
   deformed configuration (:mod:`ctr_controller.kinematics`), added to the last setpoint.

Working modes (Ch. 4.5): ``case1`` moves q1, q2 (q3 fixed), ``case2`` moves q2, q3 (q1 fixed;
the estimator's PRB follows the exposed length by Eq. 2.18), ``redundant`` moves all three with
a weighted pseudo-inverse.
"""
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ctr_sim.robot import world_to_base
from ctr_sim.validate import InputError, choice

from .environment import EnvironmentEstimator
from .kinematics import inverse_3x3, tip_jacobian, world_compliance, world_force
from .laws import (
    Gains,
    IndirectHybridLaw,
    TaskInputs,
    resultant_compliance,
    weighted_pseudo_inverse,
)
from .laws import architecture as architecture_named
from .safety import SafetyLimits, clip_joints, limit_force, limit_tip_speed
from .trajectory import Reference

WORKING_MODES = {"case1": (0, 1), "case2": (1, 2), "redundant": (0, 1, 2)}
#: Largest condition number of J W^-1 J^T (the square of J's for W = I) before the controller
#: holds rather than command a huge joint motion.
MAX_CONDITION = 1e12


def working_mode_joints(name):
    """Indices of the joints a working mode moves."""
    return WORKING_MODES[choice(name, "working_mode", WORKING_MODES)]


@dataclass
class ControlStep:
    """What one controller tick decided (SI units).

    Attributes
    ----------
    time : float
    setpoint : ndarray (3,)
        Absolute joint setpoints (q1 m, q2 rad, q3 m).
    estimated_force : float
        Estimated normal force on the wall, N.
    tangential_force : float
        Estimated tangential (world Y) force on the wall, N (ideally 0: frictionless wall).
    force_error : float
        desired - estimated normal force, N.
    position_error : float
        desired - measured tangential position, m.
    in_contact : bool
    phase : str
        ``approach`` | ``contact`` | ``hold``.
    saturated : bool
        True when any limit is active this tick.
    active_limits : list of str
        ``tip_speed``, ``force_ceiling``, ``joint_q1``.. ``joint_q3``, ``singular_jacobian``,
        ``estimate_invalid``, ``bad_input``, ``hold``.
    ke_estimate : float
        Environment stiffness used in K_r, N/m.
    desired_force, desired_position : float
    commanded_force : float
        Normal force the contact model predicts once the joints reach ``setpoint``: <= the
        force ceiling, or, when the estimate is above the ceiling, below the estimate (backing
        off at the tip speed limit).
    task_velocity : ndarray (2,)
        Commanded task velocity (X, Y) after the limits, m/s.
    tip_base : ndarray (3,)
        Tracked tip pose in the base frame that the estimate used.
    estimate : WrenchEstimate or None
    """

    time: float
    setpoint: np.ndarray
    estimated_force: float
    tangential_force: float
    force_error: float
    position_error: float
    in_contact: bool
    phase: str
    saturated: bool
    active_limits: list
    ke_estimate: float
    desired_force: float
    desired_position: float
    commanded_force: float
    task_velocity: np.ndarray
    tip_base: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    estimate: object = None


_REFERENCE_FIELDS = ("desired_force", "desired_force_rate", "desired_position",
                     "desired_velocity")


def _as_reference(reference):
    """A checked Reference from a Reference, a mapping or any object with its four fields."""
    if reference is None:
        return None
    if isinstance(reference, dict):
        unknown = set(reference) - set(_REFERENCE_FIELDS)
        missing = set(_REFERENCE_FIELDS) - set(reference)
        if unknown or missing:
            raise InputError(f"reference: expected the fields {', '.join(_REFERENCE_FIELDS)}"
                             f" (missing {sorted(missing)}, unknown {sorted(unknown)})")
        return Reference.checked(*(reference[name] for name in _REFERENCE_FIELDS))
    try:
        values = [getattr(reference, name) for name in _REFERENCE_FIELDS]
    except AttributeError as err:
        raise InputError(f"reference: {err}") from None
    return Reference.checked(*values)


class HybridController:
    """Indirect hybrid force/position controller (Fig. 4.7/4.11) with the four architectures.

    Parameters
    ----------
    estimator : ctr_estimator.estimator.ForceEstimator
        Gives the wrench and the stiffness K from the tracked tip pose (base frame) and q3.
    reference : callable
        tau -> :class:`~ctr_controller.trajectory.Reference` (tau = time since first contact),
        e.g. :class:`~ctr_controller.trajectory.ReferenceTrajectories`.
    gains : Gains
    architecture : str
        ``hybrid`` | ``partial_hybrid`` | ``parallel`` | ``external_loop``.
    working_mode : str
        ``case1`` | ``case2`` | ``redundant``.
    rate : float
        Control rate in Hz (the tick used when the time step cannot be measured).
    joint_limits : array_like (3, 2)
    limits : SafetyLimits
    ke : float
        Environment stiffness in N/m: known when ``ke_known``, else the initial guess of the
        online estimate.
    ke_known : bool
    contact_threshold : float
        Estimated normal force (N) at which contact is declared; it is left below half of it.
    approach_speed : float
        Speed toward the wall before contact, m/s.
    joint_weights : array_like (3,), optional
        Weights of the pseudo-inverse (redundant mode), default 1.
    tube : ctr_sim.tube.Tube, optional
        Default ``estimator.tube``.
    """

    def __init__(self, estimator, reference, gains, *, architecture="hybrid",
                 working_mode="case1", rate=1000.0, joint_limits, limits=SafetyLimits(),
                 ke, ke_known=True, contact_threshold=2e-5, approach_speed=2e-4,
                 joint_weights=None, tube=None):
        if not isinstance(gains, Gains):
            raise InputError("gains: expected a ctr_controller.laws.Gains")
        if not (math.isfinite(rate) and rate > 0.0):
            raise InputError(f"rate: expected a control rate > 0 in Hz, got {rate!r}")
        for name, value in (("contact_threshold", contact_threshold),
                            ("approach_speed", approach_speed)):
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"{name}: expected a finite number > 0, got {value!r}")
        if approach_speed > limits.tip_speed:
            raise InputError(f"approach_speed: expected <= safety.tip_speed "
                             f"({limits.tip_speed!r} m/s), got {approach_speed!r}")
        if contact_threshold >= limits.force_ceiling:
            raise InputError(f"contact_threshold: expected < safety.force_ceiling "
                             f"({limits.force_ceiling!r} N), got {contact_threshold!r}")
        self.estimator = estimator
        self.tube = estimator.tube if tube is None else tube
        self.reference = reference
        self.law = IndirectHybridLaw(gains, architecture_named(architecture))
        self.working_mode = working_mode
        self.active = np.array(working_mode_joints(working_mode))
        self.nominal_dt = 1.0 / rate
        self.joint_limits = np.array(joint_limits, dtype=float)
        if self.joint_limits.shape != (3, 2):
            raise InputError("joint_limits: expected [[q1_min, q1_max], [q2_min, q2_max], "
                             "[q3_min, q3_max]]")
        self.limits = limits
        self.environment = EnvironmentEstimator(ke, known=ke_known)
        self.contact_threshold = contact_threshold
        self.approach_speed = approach_speed
        self.joint_weights = np.ones(3) if joint_weights is None else \
            np.asarray(joint_weights, dtype=float)
        if self.joint_weights.shape != (3,) or np.any(self.joint_weights <= 0.0):
            raise InputError("joint_weights: expected three numbers > 0")
        self.override = None
        self.reset(np.clip(np.zeros(3), self.joint_limits[:, 0], self.joint_limits[:, 1]))

    # -- state ----------------------------------------------------------------------------------
    @property
    def architecture(self):
        return self.law.architecture.name

    def reset(self, joints):
        """Start over from the joint position ``joints``: approach phase, integrators zero."""
        joints = np.asarray(joints, dtype=float)
        if joints.shape != (3,) or not np.all(np.isfinite(joints)):
            raise InputError("joints: expected three finite numbers (q1 m, q2 rad, q3 m)")
        self.setpoint = np.clip(joints, self.joint_limits[:, 0], self.joint_limits[:, 1])
        self.phase = "approach"
        self.contact_time = None
        self.last_time = None
        self.last_estimate = None
        self.last_step = None
        self._last_tip_world = None
        self.law.reset()
        self.environment.reset()
        self._joint_history = deque(maxlen=256)

    def set_architecture(self, name):
        """Switch architecture at run time (bumpless: X references restart at the tip)."""
        arch = architecture_named(name)
        self.law.set_architecture(arch, 0.0 if self._last_tip_world is None
                                  else self._last_tip_world[0])

    def set_reference_override(self, reference):
        """Track ``reference`` (a Reference, a mapping of its fields, or None = the scenario's)."""
        reference = _as_reference(reference)
        if reference is not None and reference.desired_force > self.limits.force_ceiling:
            raise InputError(f"desired_force: expected <= the force ceiling "
                             f"({self.limits.force_ceiling!r} N), got {reference.desired_force!r}")
        self.override = reference

    def hold(self, reason="hold", time=None):
        """Freeze: the last setpoint again, integrators untouched (stale or bad data).

        No new motion is commanded; the servos settle on the setpoint already sent (at most
        the servo lag's worth of travel, tip speed x time constant: 0.5 um at 500 um/s and
        1 ms). Resuming with :meth:`step` continues from it, so the commanded force does not
        jump.
        """
        last = self.last_step
        step = ControlStep(
            time=float(time if time is not None else (last.time if last else 0.0)),
            setpoint=self.setpoint.copy(),
            estimated_force=last.estimated_force if last else 0.0,
            tangential_force=last.tangential_force if last else 0.0,
            force_error=last.force_error if last else 0.0,
            position_error=last.position_error if last else 0.0,
            in_contact=self.phase == "contact", phase="hold", saturated=True,
            active_limits=[reason], ke_estimate=self.environment.stiffness,
            desired_force=last.desired_force if last else 0.0,
            desired_position=last.desired_position if last else 0.0,
            commanded_force=last.estimated_force if last else 0.0,
            task_velocity=np.zeros(2),
            tip_base=last.tip_base if last else np.full(3, np.nan),
            estimate=last.estimate if last else None)
        return step

    # -- helpers --------------------------------------------------------------------------------
    def estimate(self, tip_base, q3):
        """The estimator's wrench for a base-frame tip pose, warm-started from the last one."""
        return self.estimator.estimate(tip_base, q3, warm_start=self.last_estimate)

    def _joints_at(self, time):
        """Joint reading at (the last tick not after) ``time``, for a delayed tip pose."""
        for stamp, joints in reversed(self._joint_history):
            if stamp <= time + 1e-9:
                return joints
        return self._joint_history[0][1]

    def _reference(self, time, dt, override):
        """(value sample, rate sample): rates at mid-tick make the feed-forward 2nd-order exact."""
        if override is not None:
            return override, override
        if self.contact_time is None:
            start = self.reference(0.0)
            held = Reference(start.desired_force, 0.0, start.desired_position, 0.0)
            return held, held
        tau = time - self.contact_time
        return self.reference(tau), self.reference(tau + 0.5 * dt)

    # -- the tick -------------------------------------------------------------------------------
    def step(self, time, joints, tracked_tip_world, estimate=None, reference=None,
             tracked_time=None):
        """One control tick; returns a :class:`ControlStep` whose ``setpoint`` goes to the servos.

        Parameters
        ----------
        time : float
            Current time in s.
        joints : array_like (3,)
            Joint readings.
        tracked_tip_world : array_like (3,)
            Tracked tip pose (X, Y, theta) in the world frame.
        estimate : WrenchEstimate, optional
            Precomputed by an estimator node from the same inputs; computed here when None.
        reference : Reference or mapping, optional
            This tick's reference; else the override, else the scenario trajectories.
        tracked_time : float, optional
            Time at which the tracked pose was true; the joints of that tick are then paired
            with it for the estimate (tracker latency).
        """
        joints = np.asarray(joints, dtype=float)
        tip_world = np.asarray(tracked_tip_world, dtype=float)
        if joints.shape != (3,) or tip_world.shape != (3,) or \
                not math.isfinite(joints.sum() + tip_world.sum() + time):
            return self.hold("bad_input", time if math.isfinite(time) else None)
        dt = self.nominal_dt if self.last_time is None or time <= self.last_time else \
            min(time - self.last_time, 10.0 * self.nominal_dt)
        self._joint_history.append((time, joints))
        paired = joints if tracked_time is None else self._joints_at(tracked_time)
        tip_base = world_to_base(paired, tip_world)
        if estimate is None:
            estimate = self.estimate(tip_base, paired[2])
        if not (estimate.valid and math.isfinite(estimate.wrench.sum() +
                                                 estimate.stiffness.sum())):
            return self.hold("estimate_invalid", time)
        self.last_time = time
        self.last_estimate = estimate
        self._last_tip_world = tip_world

        compliance_base = inverse_3x3(estimate.stiffness)
        if compliance_base is None:
            return self.hold("estimate_invalid", time)
        on_wall = -world_force(paired[1], estimate.wrench)          # force of the tip on the wall
        normal_force = float(on_wall[0])
        self._update_phase(time, tip_world[0], normal_force)
        in_contact = self.phase == "contact"
        if in_contact:
            self.environment.update(tip_world[0], normal_force)

        active_limits = []
        override = self.override if reference is None else _as_reference(reference)
        value, rate = self._reference(time, dt, override)
        desired_force, desired_force_rate = value.desired_force, rate.desired_force_rate
        if desired_force > self.limits.force_ceiling:
            desired_force, desired_force_rate = self.limits.force_ceiling, 0.0
            active_limits.append("force_ceiling")
        compliance = resultant_compliance(world_compliance(paired[1], compliance_base),
                                          self.environment.compliance)
        normal_reference = self.environment.surface_position(desired_force) \
            if self.environment.started else tip_world[0]
        command = self.law.command(TaskInputs(
            force=on_wall, position=tip_world[:2], desired_force=desired_force,
            desired_force_rate=desired_force_rate, desired_position=value.desired_position,
            desired_velocity=rate.desired_velocity, normal_reference=normal_reference,
            compliance=compliance, dt=dt), force_active=in_contact)
        velocity = command.velocity
        if not in_contact:
            velocity = velocity + np.array([self.approach_speed, 0.0])

        jacobian = tip_jacobian(self.tube, joints, tip_base, estimate.wrench,
                                compliance_base)[:2]
        # free-tip motion the servos still owe the last setpoint (lag; latency of the pose)
        pending = jacobian @ (self.setpoint - paired)

        # safety: speed, then the force ceiling (it must hold), then the joints
        command_bound = False
        velocity, bound = limit_tip_speed(velocity, self.limits.tip_speed)
        if bound:
            active_limits.append("tip_speed")
            command_bound = True
        velocity, bound, commanded = limit_force(velocity, normal_force, compliance[0, 0],
                                                 self.limits.force_ceiling, dt, pending[0],
                                                 self.limits.tip_speed)
        if bound:
            if "force_ceiling" not in active_limits:
                active_limits.append("force_ceiling")
            command_bound = True

        inverse, condition = weighted_pseudo_inverse(jacobian[:, self.active],
                                                     self.joint_weights[self.active])
        if not condition < MAX_CONDITION:
            self.law.commit(dt, integrate=False)
            return self.hold("singular_jacobian", time)
        increment = inverse @ velocity * dt                                # Eq. (4.11)
        setpoint = self.setpoint.copy()
        setpoint[self.active] += increment
        setpoint, joint_bound = clip_joints(setpoint, self.joint_limits)
        if joint_bound:
            active_limits += joint_bound
            command_bound = True
        self.law.commit(dt, integrate=not command_bound)
        self.setpoint = setpoint

        step = ControlStep(
            time=float(time), setpoint=setpoint.copy(), estimated_force=normal_force,
            tangential_force=float(on_wall[1]),
            force_error=float(desired_force - normal_force),
            position_error=float(command.position_error[1]), in_contact=in_contact,
            phase=self.phase, saturated=bool(active_limits), active_limits=active_limits,
            ke_estimate=self.environment.stiffness, desired_force=float(desired_force),
            desired_position=float(value.desired_position), commanded_force=float(commanded),
            task_velocity=velocity, tip_base=tip_base, estimate=estimate)
        self.last_step = step
        return step

    def _update_phase(self, time, tip_x, normal_force):
        if self.phase == "approach" and normal_force >= self.contact_threshold:
            self.phase = "contact"
            if self.contact_time is None:
                self.contact_time = time
            self.law.start_contact(tip_x)
        elif self.phase == "contact" and normal_force < 0.5 * self.contact_threshold:
            self.phase = "approach"
