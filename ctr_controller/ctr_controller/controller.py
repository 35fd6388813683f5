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

import numpy as np

from ctr_estimator.touchdown import Touchdown
from ctr_estimator.wrench import inverse_or_none
from ctr_sim.robot import world_to_base
from ctr_sim.tracker import JointReadings
from ctr_sim.validate import InputError, choice, number

from . import safety
from .environment import EnvironmentEstimator
from .kinematics import reachable_y, tip_jacobian, world_compliance, world_force
from .laws import (
    Gains,
    IndirectHybridLaw,
    TaskInputs,
    resultant_compliance,
)
from .laws import architecture as architecture_named
from .steps import ACTIVE_LIMITS, ControlStep, Sensed, as_reference, or_nan
from .trajectory import Reference

WORKING_MODES = {"case1": (0, 1), "case2": (1, 2), "redundant": (0, 1, 2)}
#: Largest condition number of J W^-1 J^T (the square of J's for W = I) before the controller
#: holds rather than command a huge joint motion.
MAX_CONDITION = 1e12
#: z of the touch-down test: a false touch-down per sample at most ~1e-3.
TOUCHDOWN_CONFIDENCE = 3.0
#: The ceiling binds on estimate + 2 sigma: the true force is under it ~98 % of ticks even in
#: the worst case of a force held at the ceiling.
CEILING_CONFIDENCE = 2.0
#: Beyond 1/3 of the retinal limit in sigma, 2 sigma alone would take most of the ceiling: hold.
FORCE_SIGMA_LIMIT = 2.5e-3
#: A wall only pushes: an estimate of it pulling the tip by more than this share of the ceiling
#: (beyond the touch-down test's noise allowance) is an estimator gone wrong: hold.
PULL_LIMIT_SHARE = 0.5


def working_mode_joints(name):
    """Indices of the joints a working mode moves."""
    return WORKING_MODES[choice(name, "working_mode", WORKING_MODES)]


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
    touchdown_confidence : float
        z of the touch-down test (:class:`ctr_estimator.touchdown.Touchdown`).
    ceiling_confidence : float
        The force ceiling applies to estimate + this many sigma (the upper confidence bound),
        so that the true force stays under it when sensing is poor.
    force_sigma_limit : float
        Hold (no motion, reported as ``uncertain``) while the estimate's sigma exceeds this, N.
    guard : ctr_controller.safety.GuardChannel, optional
        A second force reading for the ceiling, from the tracked tip's deflection.
    """

    def __init__(self, estimator, reference, gains, *, architecture="hybrid",
                 working_mode="case1", rate=1000.0, joint_limits, limits=safety.SafetyLimits(),
                 ke, ke_known=True, contact_threshold=2e-5, approach_speed=2e-4,
                 joint_weights=None, tube=None, touchdown_confidence=TOUCHDOWN_CONFIDENCE,
                 ceiling_confidence=CEILING_CONFIDENCE, force_sigma_limit=FORCE_SIGMA_LIMIT,
                 guard=None):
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
        self.touchdown = Touchdown(contact_threshold, touchdown_confidence)
        self.ceiling_confidence = number(ceiling_confidence, "ceiling_confidence", 0.0, 10.0)
        self.force_sigma_limit = number(force_sigma_limit, "force_sigma_limit", 0.0,
                                        low_open=True, unit="N")
        self.approach_speed = approach_speed
        self.joint_weights = np.ones(3) if joint_weights is None else \
            np.asarray(joint_weights, dtype=float)
        if self.joint_weights.shape != (3,) or np.any(self.joint_weights <= 0.0):
            raise InputError("joint_weights: expected three numbers > 0")
        # the per-tick pseudo-inverse's columns as indices (a numpy fancy index costs ~1.5 us)
        self._active_columns = self.active.tolist()
        self._active_weights = self.joint_weights[self.active]
        self.override = None
        self.guard = guard
        self._reachable = None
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
        self.touchdown.reset()
        if hasattr(self.estimator, "reset"):
            self.estimator.reset()
        self.joint_readings = JointReadings(self.nominal_dt)
        self._guard_margin = math.inf

    def set_architecture(self, name):
        """Switch architecture at run time (bumpless: X references restart at the tip)."""
        arch = architecture_named(name)
        self.law.set_architecture(arch, 0.0 if self._last_tip_world is None
                                  else self._last_tip_world[0])

    def set_reference_override(self, reference):
        """Track ``reference`` (a Reference, a mapping of its fields, or None = the scenario's)."""
        reference = as_reference(reference)
        if reference is not None and reference.desired_force > self.limits.force_ceiling:
            raise InputError(f"desired_force: expected <= the force ceiling "
                             f"({self.limits.force_ceiling!r} N), got {reference.desired_force!r}")
        if reference is not None:
            low, high = self.reachable_y()
            if not low <= reference.desired_position <= high:
                raise InputError(f"desired_position: expected inside the reachable workspace "
                                 f"[{low:.6g}, {high:.6g}] m (world Y), got "
                                 f"{reference.desired_position!r}")
        self.override = reference

    def reachable_y(self):
        """World-Y range of the unloaded tip over the moving joints' limits (cached), m."""
        if self._reachable is None:
            self._reachable = reachable_y(self.tube, self.joint_limits, self.active,
                                          self.setpoint)
        return self._reachable

    def hold(self, reason="hold", time=None, joints=None):
        """Freeze: stop the joints, integrators untouched (stale, bad or implausible data).

        With ``joints`` (this tick's readings) the servos are sent the joints they read, so
        they stop where they are: a hold is called for what the sensing cannot vouch for
        (often a contact it misread), and the servo lag toward the last setpoint would carry
        the tip on into it. Without (no readings to trust) the last setpoint again. Resuming
        with :meth:`step` continues from the setpoint held, so the commanded force does not
        jump. ``reason`` is one of :data:`~ctr_controller.steps.ACTIVE_LIMITS`.
        """
        if reason not in ACTIVE_LIMITS:
            raise ValueError(f"reason: expected one of {', '.join(ACTIVE_LIMITS)}, got "
                             f"{reason!r}")
        if joints is not None:
            self.setpoint, _ = safety.clip_joints(np.asarray(joints, dtype=float),
                                                  self.joint_limits)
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
            estimate=last.estimate if last else None,
            force_sigma=last.force_sigma if last else 0.0,
            force_bound=last.force_bound if last else math.nan,
            mismatch=reason == "mismatch" or bool(last and last.mismatch))
        return step

    # -- helpers --------------------------------------------------------------------------------
    def estimate(self, tip_base, q3):
        """The estimator's wrench for a base-frame tip pose, warm-started from the last one."""
        return self.estimator.estimate(tip_base, q3, warm_start=self.last_estimate)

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
             tracked_time=None, tracked_fresh=True, tracked_joints=None):
        """One control tick; returns a :class:`ControlStep` whose ``setpoint`` goes to the servos.

        Parameters
        ----------
        time : float
            Current time in s.
        joints : array_like (3,)
            Joint readings.
        tracked_tip_world : array_like (3,)
            Tracked tip pose (X, Y, theta) in the world frame (theta NaN: position-only).
        estimate : WrenchEstimate, optional
            Precomputed by an estimator node from the same inputs; computed here when None.
        reference : Reference or mapping, optional
            This tick's reference; else the override, else the scenario trajectories.
        tracked_time : float, optional
            Time at which the tracked pose was true; the joints of that tick are then paired
            with it for the estimate (tracker latency). A tick not stepped has no reading:
            its pose is held (``unpaired``), never read with another tick's joints.
        tracked_fresh : bool
            The tracker delivered this pose at this tick (False between its samples).
        tracked_joints : array_like (3,), optional
            The joint reading the estimator read the pose with (it comes with ``estimate``):
            paired instead of looking ``tracked_time`` up.
        """
        sensed = self._sense(time, joints, tracked_tip_world, estimate, tracked_time,
                             tracked_fresh, tracked_joints)
        if isinstance(sensed, ControlStep):
            return sensed
        self._update_phase(time, sensed.tip_world[0], sensed.normal_force, sensed.sigma,
                           tracked_fresh)
        in_contact = self.phase == "contact"
        self._update_environment(sensed, in_contact)
        active_limits = []
        override = self.override if reference is None else as_reference(reference)
        value, rate = self._reference(time, sensed.dt, override)
        desired_force, desired_force_rate = value.desired_force, rate.desired_force_rate
        if desired_force > self.limits.estimate_limit:
            desired_force, desired_force_rate = self.limits.estimate_limit, 0.0
            active_limits.append("force_ceiling")
        compliance = resultant_compliance(world_compliance(sensed.paired[1],
                                                           sensed.compliance_base),
                                          self.environment.compliance)
        normal_reference = self.environment.surface_position(desired_force) \
            if self.environment.started else sensed.tip_world[0]
        command = self.law.command(TaskInputs(
            force=sensed.on_wall, position=sensed.tip_world[:2], desired_force=desired_force,
            desired_force_rate=desired_force_rate, desired_position=value.desired_position,
            desired_velocity=rate.desired_velocity, normal_reference=normal_reference,
            compliance=compliance, dt=sensed.dt), force_active=in_contact)
        velocity = command.velocity
        if not in_contact:
            velocity = velocity + np.array([self.approach_speed, 0.0])
        return self._joint_command(time, sensed, velocity, compliance, active_limits, command,
                                   value, desired_force)

    def _sense(self, time, joints, tracked_tip_world, estimate, tracked_time, tracked_fresh,
               tracked_joints):
        """The estimate of this tick and what the law needs of it, or a hold ControlStep."""
        joints = np.asarray(joints, dtype=float)
        tracked = np.asarray(tracked_tip_world, dtype=float)
        if joints.shape != (3,) or tracked.shape != (3,) or \
                not math.isfinite(joints.sum() + tracked[:2].sum() + time):
            return self.hold("bad_input", time if math.isfinite(time) else None)
        dt = self.nominal_dt if self.last_time is None or time <= self.last_time else \
            min(time - self.last_time, 10.0 * self.nominal_dt)
        self.joint_readings.add(time, joints)
        if tracked_joints is not None:
            paired = np.asarray(tracked_joints, dtype=float)
        else:
            paired = joints if tracked_time is None else self.joint_readings.at(tracked_time)
        if paired is None:      # that tick was not read: the pose cannot be read
            self.last_time = time
            return self.hold("unpaired", time, joints)
        tip_base = world_to_base(paired, tracked)
        if estimate is None:
            estimate = self.estimator.observe(joints, paired, tip_base, tracked_fresh,
                                              warm_start=self.last_estimate)
        if not (estimate.valid and math.isfinite(estimate.wrench.sum() +
                                                 estimate.stiffness.sum())):
            return self.hold("estimate_invalid", time, joints)
        compliance_base = inverse_or_none(estimate.stiffness)
        if compliance_base is None:
            return self.hold("estimate_invalid", time, joints)
        sigma = estimate.normal_force_sigma(paired[1])
        # in contact the estimate itself must be good enough; before it, the touch-down test's
        # resolution (its longest window) must be, or the wall would be found too late
        resolution = sigma if self.phase == "contact" else \
            self.touchdown.confidence * sigma / math.sqrt(self.touchdown.max_window)
        if not resolution <= self.force_sigma_limit:
            self.last_time = time
            return self.hold("uncertain", time, joints)
        if estimate.mismatch:       # the estimator's model does not explain the data: stop
            self.last_time = time
            return self.hold("mismatch", time, joints)
        on_wall = -world_force(paired[1], estimate.wrench)          # force of the tip on the wall
        if on_wall[0] < -(PULL_LIMIT_SHARE * self.limits.force_ceiling +
                          self.touchdown.confidence * sigma):
            self.last_time = time
            return self.hold("implausible", time, joints)
        tip_world = tracked if estimate.tip_world is None else estimate.tip_world
        self.last_time = time
        self.last_estimate = estimate
        self._last_tip_world = tip_world
        if self.guard is not None:
            self._guard_margin = self.guard.margin(tip_base, paired[2], paired[1])
        return Sensed(dt, joints, paired, tip_base, tip_world, estimate, compliance_base,
                       on_wall, float(on_wall[0]), sigma)

    def _update_environment(self, sensed, in_contact):
        """The wall model of K_r: the estimator's identified wall, else RLS on (tip X, force)."""
        if sensed.estimate.wall is not None:
            self.environment.assign(*sensed.estimate.wall)
        elif in_contact:
            self.environment.update(sensed.tip_world[0], sensed.normal_force)

    def _joint_command(self, time, sensed, velocity, compliance, active_limits, command, value,
                       desired_force):
        """Safety limits, then Eq. (4.11): the joint setpoint of this tick."""
        dt, estimate = sensed.dt, sensed.estimate
        jacobian = tip_jacobian(self.tube, sensed.joints, sensed.tip_base, estimate.wrench,
                                sensed.compliance_base)[:2]
        # free-tip motion the servos still owe the last setpoint (lag; latency of the pose)
        pending = (jacobian @ (self.setpoint - sensed.paired)).tolist()
        # safety: speed, then the force ceiling on the upper confidence bound, then the joints
        command_bound = False
        velocity, bound = safety.limit_tip_speed(velocity, self.limits.tip_speed)
        if bound:
            active_limits.append("tip_speed")
            command_bound = True
        if self.phase == "contact":
            upper_force = sensed.normal_force + self.ceiling_confidence * sensed.sigma
        else:       # approach: the touch-down window's mean is the better reading of the force
            upper_force = self.touchdown.mean + self.ceiling_confidence * \
                self.touchdown.mean_sigma
        ceiling = self.limits.estimate_limit
        # the second channel binds instead when it is nearer its own ceiling
        upper_force = max(upper_force, ceiling - self._guard_margin)
        # a tip in contact with a rough wall may be stuck; one in free space is not
        gains = safety.wall_force_gains(compliance, self.limits.wall_friction,
                                        stuck=self.phase == "contact")
        velocity, bound, commanded = safety.limit_force(velocity, upper_force, gains, ceiling,
                                                        dt, pending, self.limits.tip_speed)
        if bound:
            if "force_ceiling" not in active_limits:
                active_limits.append("force_ceiling")
            command_bound = True
        setpoint, joint_bound, condition = safety.increment_within_limits(       # Eq. (4.11)
            jacobian, velocity, dt, self.setpoint, self._active_columns, self._active_weights,
            self.joint_limits, MAX_CONDITION)
        if not condition < MAX_CONDITION:
            self.law.commit(dt, integrate=False)
            return self.hold("singular_jacobian", time, sensed.joints)
        if joint_bound:
            active_limits += joint_bound
            command_bound = True
            setpoint, commanded = safety.keep_partial_move(
                jacobian, self.setpoint, setpoint, upper_force, gains, ceiling, dt, pending)
        commanded -= upper_force - sensed.normal_force    # the estimate's, not the bound's
        self.law.commit(dt, integrate=not command_bound)
        self.setpoint = setpoint
        step = ControlStep(
            time=float(time), setpoint=setpoint.copy(), estimated_force=sensed.normal_force,
            tangential_force=float(sensed.on_wall[1]),
            force_error=float(desired_force - sensed.normal_force),
            position_error=float(command.position_error[1]),
            in_contact=self.phase == "contact", phase=self.phase,
            saturated=bool(active_limits), active_limits=active_limits,
            ke_estimate=self.environment.stiffness, desired_force=float(desired_force),
            desired_position=float(value.desired_position), commanded_force=float(commanded),
            task_velocity=velocity, tip_base=sensed.tip_base, estimate=estimate,
            force_sigma=sensed.sigma, force_bound=or_nan(estimate.bound),
            mismatch=bool(estimate.mismatch))
        self.last_step = step
        return step

    def _update_phase(self, time, tip_x, normal_force, sigma, fresh):
        """Touch-down and lift-off on the confidence bounds of the estimate (touchdown)."""
        in_contact = self.touchdown.update(normal_force, sigma, fresh)
        if self.phase == "approach" and in_contact:
            self.phase = "contact"
            if self.contact_time is None:
                self.contact_time = time
            self.law.start_contact(tip_x)
        elif self.phase == "contact" and not in_contact:
            self.phase = "approach"
