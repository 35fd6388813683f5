"""The controller node: ``ctr_controller.controller.HybridController`` on the graph.

Inputs: ``/ctr/wrench_estimate`` (the estimator's wrench and stiffness, stamped with the tip
pose it was made from), ``/ctr/joint_states`` and ``/ctr/reference``; never the evaluation-only
truth. Outputs:
``/ctr/joint_setpoint`` (stamped with the tick it answers) and ``/ctr/controller_status``.

A control step answers the newest tick T not answered yet once the estimate answering T has
arrived, late when the next tick's joint reading came first (the estimator sends one per tick
with the pose it read, its stamp and whether the tracker delivered it at T; paired by
``WrenchEstimate.tick``, ``ctr_graph.pairing``, never the latest of anything), and calls
``HybridController.step(tick time, joints, tracked tip, estimate, tracked_fresh=fresh,
tracked_joints=the joints the pose was read with)`` with the estimate's uncertainty, bound,
mismatch flag and (``model``) identified wall, exactly as ``ctr_controller.closed_loop``
does; a tick without a new tracker sample is answered as that loop answers it. In lockstep
mode, a tick whose estimate cannot come (no estimator publishes) is answered with a hold at once.

Safety on the graph:

- Stale data: on every joint reading, if the newest estimate's tip pose is older than
  ``stale_timeout`` (in stamps, so tracker latency counts; a lost tracker and a lost estimator
  both age it), the node answers with ``HybridController.hold`` (the joints as read, so the
  servos stop where they are), reports ``stale_input`` and ``phase: hold``, and resumes when it
  is fresh again.
- (Re)start and resume: the first setpoint is the measured joints; when the node starts in
  contact or resumes after a hold, the reference ramps from the present force and tip position to
  the scenario's over ``ramp_time``, so the commanded force does not jump. ``contact_time``
  (given by the launcher when it restarts a controller) keeps the scenario's time base.
- ``/ctr/reference`` and ``/ctr/set_reference`` override the scenario: ``desired_force`` (NaN:
  the scenario's) always, the position fields only with ``header.frame_id: world`` (a position
  needs a frame). A reference outside the limits or, for a position, outside the free tip's
  reachable Y range (``HybridController.reachable_y``) is refused with the reason.
"""
import json
import math
import time

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ctr_estimator.estimator import WrenchEstimate as Estimate
from ctr_graph import diagnostics, rowlog, runtime, topics, wire
from ctr_graph.isolation import ForeignWatch
from ctr_graph.metronome import run_now
from ctr_graph.pairing import TickPairing
from ctr_interfaces.msg import ControllerStatus, TaskReference, WrenchEstimate
from ctr_interfaces.srv import SetArchitecture, SetReference
from ctr_sim.validate import InputError

from .kinematics import world_force
from .laws import ARCHITECTURES
from .retune import TUNABLE, retune
from .scenario import load_scenario
from .shaped_reference import ShapedReference
from .steps import ACTIVE_LIMITS
from .trajectory import Reference

POSE_KEEP = 8  # tip poses kept for matching their estimates (real-time mode)
#: Names behind the status log's coded columns (ctr_graph.rowlog.STATUS_LOG).
PHASES = ("approach", "contact", "hold")
LIMITS = ACTIVE_LIMITS + ("other",)


class ControllerNode(Node):
    """Hybrid force/position control on the graph; see the module docstring."""

    NODE_NAME = "controller"

    def __init__(self, subscribe_inputs=True, **kwargs):
        """``subscribe_inputs`` False: the loop's inputs come by call (``on_joints``,
        ``on_estimate``) from an estimator in the same process
        (``ctr_bringup.composed``), not from the graph. ``kwargs`` go to ``Node``."""
        super().__init__(self.NODE_NAME, namespace=topics.NAMESPACE, **kwargs)
        declare = lambda *a, **k: runtime.declare(self, *a, **k)  # noqa: E731
        scenario_name = declare("scenario", "", "scenario YAML path or shipped name")
        if not scenario_name:
            raise InputError("parameter scenario: required (a scenario YAML or shipped name)")
        self.mode = declare("mode", "realtime", "time mode", choices=topics.MODES)
        self.stale_timeout = declare("stale_timeout", 0.05,
                                     "hold when the estimate's tip pose is older than this",
                                     low=1e-4, high=10.0, unit="s",
                                     on_change=lambda v: setattr(self, "stale_timeout", v))
        self.ramp_time = declare("ramp_time", 0.2, "ramp-in after a (re)start or a hold",
                                 low=1e-3, high=100.0, unit="s",
                                 on_change=lambda v: setattr(self, "ramp_time", v))
        contact_time = declare("contact_time", -1.0, "scenario time of the first contact when "
                               "resuming a run, -1: not known", low=-1.0, high=1e6, unit="s")
        self.stats_file = declare("stats_file", "", "write run statistics (JSON) here on exit")
        status_file = declare("status_log", "", "log the references and estimates per tick "
                              "here (ctr_graph.rowlog.STATUS_LOG), for the evaluation of the run")

        self.scenario = load_scenario(scenario_name)
        self.controller = self.scenario.make_controller(self.scenario.make_estimator())
        self.reference = ShapedReference(self.controller.reference)
        self.controller.reference = self.reference
        self.resume_contact_time = contact_time if contact_time >= 0.0 else None
        self.rate = self.scenario.rate

        self.joints = None          # (stamp s, ndarray (3,), arrival perf_counter)
        self.newest_estimate = -math.inf    # stamp: the time its tip pose was true
        # an estimate carries the tick it answers: paired exactly (no latency window)
        self.pairing = TickPairing(0.0, keep=POSE_KEEP if self.mode == "realtime" else
                                   topics.LOCKSTEP_DEPTH)
        self.last_answer = -math.inf
        self.last_setpoint = None   # the last answer, as sent
        self.started = False
        self.holding = False
        self.counts = {"steps": 0, "holds": 0, "missed": 0, "bad_input": 0,
                       "references": 0, "references_refused": 0}
        self.bad_input = runtime.BadInputGuard(self, self.counts)
        self.foreign = ForeignWatch(self, (topics.WRENCH_ESTIMATE, topics.TIP_POSE))
        self.latencies = runtime.LatencyHistogram()   # joint reading in -> setpoint out
        self.log = rowlog.RowLog(rowlog.STATUS_LOG, status_file,
                                 names={"phase": PHASES, "limits": LIMITS,
                                        "architecture": ARCHITECTURES})

        stream, out = topics.stream_qos(self.mode), topics.publisher_qos(self.mode)
        self.setpoint_pub = runtime.Sender(self.create_publisher(JointState, topics.JOINT_SETPOINT,
                                                                  out))
        self.status_pub = runtime.Viewed(self, ControllerStatus, topics.CONTROLLER_STATUS, out,
                                         always=self.mode == "lockstep")
        # per-tick messages as CDR bytes (ctr_graph.wire), both ways
        self.estimate_sub = None
        if subscribe_inputs:
            self.estimate_sub = self.create_subscription(
                WrenchEstimate, topics.WRENCH_ESTIMATE, self.on_estimate, stream, raw=True)
            self.create_subscription(JointState, topics.JOINT_STATES, self.on_joints, stream,
                                     raw=True)
        self.joint_wire = wire.joint_state_layout(topics.run_of(self.get_namespace()))
        self.estimate_wire = wire.wrench_estimate_layout(
            self.scenario.estimator_method)
        self.create_subscription(TaskReference, topics.REFERENCE, self.on_reference,
                                 topics.command_qos())
        self.contact_pub = self.create_publisher(Time, topics.CONTACT_TIME, topics.latched_qos())
        self.create_service(SetReference, topics.SET_REFERENCE, self.on_set_reference)
        self.create_service(SetArchitecture, topics.SET_ARCHITECTURE, self.on_set_architecture)
        self.status_msg = ControllerStatus(working_mode=self.controller.working_mode)
        self.after_tick = run_now   # the status and the log: ControlLoop queues them
        self.status_msg.header.frame_id = topics.WORLD_FRAME
        self._declare_live_parameters(declare)
        status = self.status_msg
        self.diagnostics = diagnostics.NodeDiagnostics(self, lambda: diagnostics.Snapshot(
            "running" if self.counts["steps"] else "waiting for the loop's inputs",
            self.counts["steps"] + self.counts["holds"],
            self.rate if self.mode == "realtime" else None,
            {k: self.counts[k] for k in ("missed", "holds")} |
            {"dropped_inputs": self.counts["bad_input"]}, None, tuple(status.active_limits),
            {"phase": status.phase or "-", "architecture": self.controller.architecture}))
        self.cpu_at_start = time.process_time()
        self.get_logger().info(
            f"{self.scenario.name}: {self.controller.architecture}, "
            f"{self.controller.working_mode} at {self.rate:g} Hz, {self.mode}; stale after "
            f"{self.stale_timeout * 1e3:g} ms")

    # -- inputs ---------------------------------------------------------------------------------
    def on_joints(self, data):
        decoded = self.bad_input.decode("a joint state", wire.decode_joint_state,
                                        self.joint_wire, data)
        if decoded is None:
            return
        sec, nanosec, values = decoded
        seconds = wire.stamp_seconds(sec, nanosec)
        self.joints = (seconds, values, time.perf_counter())
        self.pairing.add_joints(wire.stamp_ns(sec, nanosec), self.joints)
        if not self.started:
            self.controller.reset(values)   # the first setpoint is where the joints are
            self.controller.contact_time = self.resume_contact_time
            self.started = True
        elif seconds > self.last_answer and (self._estimator_gone() or self.foreign.blocked or (
                self.counts["steps"] and seconds - self.newest_estimate > self.stale_timeout)):
            self._hold(seconds)
            return
        self._try_step()

    def on_estimate(self, data):
        values = self.estimate_wire.unpack(data)
        if values is None:   # another layout (e.g. another method's name): the slow way
            from rclpy.serialization import deserialize_message

            values = wire.wrench_estimate_values(deserialize_message(bytes(data),
                                                                         WrenchEstimate))
        decoded = estimate_of(values, self.scenario.estimator_method)
        if decoded is None:
            self.bad_input.drop("a non-finite wrench estimate")
            return
        self.newest_estimate = max(self.newest_estimate, decoded[1])    # its pose's time
        self.pairing.add_estimate(wire.stamp_ns(values[_TICK], values[_TICK + 1]), decoded)
        self._try_step()

    # -- the step -------------------------------------------------------------------------------
    def _estimator_gone(self):
        """In lockstep, a tick whose estimate cannot come (no estimator) is held at once rather
        than after the simulator's lockstep timeout."""
        return self.mode == "lockstep" and self.started and self.estimate_sub is not None and \
            self.estimate_sub.get_publisher_count() == 0

    def _try_step(self):
        """Answer the newest tick whose estimate is here (once; never an older one after)."""
        if not self.started:
            return
        if self.pairing.take_repeat():   # a start-up repeat: same answer
            self.setpoint_pub.publish(self.last_setpoint)
            return
        match = self.pairing.match()
        if match is None:
            return
        _, (tick, joints, arrival), _, (estimate, _, pose, fresh, paired) = match
        if self.holding or self.counts["steps"] == 0:
            self._ramp_in(tick, joints, pose, estimate)
        had_contact = self.controller.contact_time is not None
        step = self.controller.step(tick, joints, pose, estimate=estimate, tracked_fresh=fresh,
                                    tracked_joints=paired)
        self.counts["steps"] += 1
        if not had_contact and self.controller.contact_time is not None:
            sec, nanosec = wire.split_time(self.controller.contact_time)
            self.contact_pub.publish(Time(sec=sec, nanosec=nanosec))
        self._publish(step, tick, arrival, stale=False)

    def _ramp_in(self, tick, joints, tip, estimate):
        """Start a ramp from the present force and position (after a (re)start or a hold)."""
        force = float(-world_force(joints[1], estimate.wrench)[0])
        how = "resumed after a hold" if self.holding else "started"
        self.holding = False
        # in contact only when noise cannot explain the force (the touch-down test's z)
        doubt = self.controller.touchdown.confidence * estimate.normal_force_sigma(joints[1])
        if force - doubt < self.controller.contact_threshold:
            self.get_logger().info(f"t = {tick:.4f} s: {how}, not in contact")
            return      # before contact the approach phase holds the reference anyway
        contact_time = self.controller.contact_time
        tau0 = 0.0 if contact_time is None else tick - contact_time
        self.reference.ramp = (tau0, self.ramp_time, force, float(tip[1]))
        self.get_logger().info(f"t = {tick:.4f} s: {how} in contact ({force * 1e3:.4g} mN): "
                               f"ramping in over {self.ramp_time:g} s")

    def _hold(self, tick):
        if not self.holding:
            self.holding = True
            self.get_logger().warning(
                f"t = {tick:.4f} s: the newest estimate's tip pose is "
                f"{1e3 * (tick - self.newest_estimate):.1f} ms old (timeout "
                f"{self.stale_timeout * 1e3:g} ms): holding the joints where they are")
        self.counts["holds"] += 1
        self.pairing.mark_answered(wire.stamp_ns(*wire.split_time(tick)))
        self._publish(self.controller.hold("stale_input", tick, self.joints[1]), tick,
                      self.joints[2], stale=True)

    def _publish(self, step, tick, arrival, stale):
        if self.last_answer > -math.inf:
            skipped = int(round((tick - self.last_answer) * self.rate)) - 1
            if skipped > 0:
                self.counts["missed"] += skipped
        self.last_answer = tick
        sec, nanosec = wire.split_time(tick)
        self.last_setpoint = self.joint_wire.message(sec, nanosec, *step.setpoint)
        self.setpoint_pub.publish(self.last_setpoint)
        latency = time.perf_counter() - arrival
        self.latencies.add(latency)
        # what the loop does not wait for (ctr_bringup.control_loop: after the tick)
        if self.status_pub.listened():
            self.after_tick(self._publish_status, step, sec, nanosec, stale, latency,
                            self.counts["missed"], self.counts["steps"],
                            self.controller.architecture)
        self.after_tick(self._log, step, sec, nanosec, self.controller.architecture)

    def _log(self, step, sec, nanosec, architecture):
        self.log.add(stamp_ns=wire.stamp_ns(sec, nanosec), desired_force=step.desired_force,
                     estimated_force=step.estimated_force, commanded_force=step.commanded_force,
                     desired_position=step.desired_position, phase=step.phase,
                     limits=step.active_limits, ke_estimate=step.ke_estimate,
                     architecture=architecture, force_sigma=step.force_sigma,
                     force_bound=step.force_bound, mismatch=step.mismatch)

    def _publish_status(self, step, sec, nanosec, stale, latency, missed, steps, architecture):
        status = self.status_msg
        status.header.stamp.sec, status.header.stamp.nanosec = sec, nanosec
        status.architecture = architecture
        status.phase = step.phase
        status.estimated_force = step.estimated_force
        status.force_error = step.force_error
        status.position_error = step.position_error
        status.desired_force = step.desired_force
        status.desired_position = step.desired_position
        status.commanded_force = step.commanded_force
        status.environment_stiffness_estimate = float(step.ke_estimate)
        status.force_sigma, status.force_bound = float(step.force_sigma), float(step.force_bound)
        status.mismatch = bool(step.mismatch)
        status.in_contact = bool(step.in_contact)
        status.saturated = bool(step.saturated)
        status.active_limits = list(step.active_limits)
        status.stale_input = stale
        status.loop_latency = latency
        status.missed_cycles, status.step = missed, steps
        self.status_pub.publish(status)

    # -- commands -------------------------------------------------------------------------------
    def _apply_reference(self, msg):
        """Apply a TaskReference (see the module docstring); returns (accepted, message)."""
        ceiling = self.controller.limits.force_ceiling
        frame = msg.header.frame_id
        try:
            if frame not in ("", topics.WORLD_FRAME):
                raise InputError(f"header.frame_id: expected '{topics.WORLD_FRAME}' (with a "
                                 f"position) or empty (force only), got {frame!r}")
            force = None
            if not math.isnan(msg.desired_force):
                checked = Reference.checked(msg.desired_force, msg.desired_force_rate, 0.0, 0.0)
                if checked.desired_force > ceiling:
                    raise InputError(f"desired_force: expected <= the force ceiling "
                                     f"({ceiling!r} N), got {checked.desired_force!r}")
                force = (checked.desired_force, checked.desired_force_rate)
            position = None
            if frame == topics.WORLD_FRAME and not math.isnan(msg.desired_position):
                checked = Reference.checked(0.0, 0.0, msg.desired_position, msg.desired_velocity)
                low, high = self.controller.reachable_y()
                if not low <= checked.desired_position <= high:
                    raise InputError(f"desired_position: expected inside the reachable "
                                     f"workspace [{low:.6g}, {high:.6g}] m (world Y), got "
                                     f"{checked.desired_position!r}")
                position = (checked.desired_position, checked.desired_velocity)
        except InputError as err:
            self.counts["references_refused"] += 1
            return False, f"reference refused: {err}"
        self.reference.force, self.reference.position = force, position
        self.counts["references"] += 1
        what = []
        if force is not None:
            what.append(f"force {force[0] * 1e3:.4g} mN")
        if position is not None:
            what.append(f"position Y {position[0] * 1e3:.6g} mm")
        text = ("tracking " + " and ".join(what) + (", the rest from the scenario"
                                                    if len(what) < 2 else "")
                if what else "tracking the scenario's reference again")
        self.get_logger().info(text)
        return True, text

    def on_reference(self, msg):
        accepted, text = self._apply_reference(msg)
        if not accepted:
            self.get_logger().warning(f"/ctr/reference: {text}")

    def on_set_reference(self, request, response):
        response.accepted, response.message = self._apply_reference(request.reference)
        return response

    def _declare_live_parameters(self, declare):
        """The gains (bumpless: ctr_controller.retune) and the force reference, changeable while
        running (``ros2 param set``); they start from the scenario's."""
        law = self.controller.law
        for name in TUNABLE:
            retune(law, **{name: declare(
                f"gains.{name}", float(getattr(law.gains, name)), f"gain {name} of Eq. (4.7)-"
                "(4.8), the scenario's unless given", low=0.0, high=1e9,
                on_change=lambda value, name=name: retune(law, **{name: value}))})
        self._set_reference_force(declare(
            "reference_force", -1.0, "desired normal force instead of the scenario's, ramped in "
            "over ramp_time; < 0: the scenario's", low=-1.0, high=1.0, unit="N",
            on_change=self._set_reference_force))

    def _set_reference_force(self, value):
        """Track ``value`` N (< 0: the scenario's), ramping from the reference of the last step."""
        ceiling = self.controller.limits.force_ceiling
        if value > ceiling:
            raise InputError(f"parameter reference_force: expected <= the force ceiling "
                             f"({ceiling!r} N), got {value!r}")
        contact_time, status = self.controller.contact_time, self.status_msg
        if contact_time is not None and self.counts["steps"]:
            tau = wire.stamp_seconds(status.header.stamp.sec, status.header.stamp.nanosec) - \
                contact_time
            self.reference.ramp = (tau, self.ramp_time, status.desired_force,
                                   status.desired_position)
        self.reference.force = (value, 0.0) if value >= 0.0 else None

    def on_set_architecture(self, request, response):
        try:
            self.controller.set_architecture(request.architecture)
        except InputError as err:
            response.accepted, response.message = False, str(err)
            return response
        response.accepted = True
        response.message = f"architecture {self.controller.architecture}"
        self.get_logger().info(response.message)
        return response

    def close(self):
        """Write the statistics file (if asked) and destroy the node."""
        if self.stats_file:
            published = self.counts["steps"] + self.counts["holds"]
            stats = {"node": self.NODE_NAME,
                     "cpu_time_running_s": time.process_time() - self.cpu_at_start,
                     "counts": self.counts,
                     "published": {topics.JOINT_SETPOINT: published,
                                   topics.CONTROLLER_STATUS: self.status_pub.count},
                     "contact_time": self.controller.contact_time,
                     "latency_p50": self.latencies.percentile(50),
                     "latency_p99": self.latencies.percentile(99)}
            with open(self.stats_file, "w", encoding="utf-8") as stream:
                json.dump(stats, stream, indent=1)
        self.log.close()
        self.destroy_node()


#: Fields of a WrenchEstimate that must be finite, as for HybridController.step (angles may be
#: NaN: a position-only tracker; a NaN sigma is the controller's "uncertain" hold).
FINITE_FIELDS = ("force_x", "force_y", "torque_z", *(f"stiffness[{i}]" for i in range(9)),
                 "q1", "q2", "q3", "tip_x", "tip_y")


_AT = {name: i for i, name in enumerate(wire.WRENCH_ESTIMATE_FIELDS)}
_FINITE = np.array([_AT[name] for name in FINITE_FIELDS])


def _span(first, count):
    return slice(_AT[first], _AT[first] + count)


_WRENCH, _STIFFNESS, _DEFLECTION = _span("force_x", 3), _span("stiffness[0]", 9), _span("dx", 3)
_COVARIANCE, _TIP, _PAIRED = _span("covariance[0]", 9), _span("tip_x", 3), _span("q1", 3)
_MODEL_TIP = _span("model_tip_x", 3)
_TICK = _AT["tick.sec"]


def estimate_of(values, method):
    """(Estimate, pose time s, tracked pose, fresh, the joints the pose was read with) of
    WrenchEstimate values (``ctr_graph.wire.WRENCH_ESTIMATE_FIELDS``), or None when a number is
    not finite."""
    numbers = np.array(values, dtype=float)   # one array, the fields as slices of it
    if not np.isfinite(numbers[_FINITE]).all():
        return None
    model, bound = values[_AT["model_state"]], numbers[_AT["force_bound"]]
    estimate = Estimate(
        numbers[_WRENCH], numbers[_STIFFNESS].reshape(3, 3), numbers[_DEFLECTION], True, "",
        method, int(values[_AT["iterations"]]), covariance=numbers[_COVARIANCE].reshape(3, 3),
        normal_sigma=float(numbers[_AT["force_sigma"]]),
        bound=None if bound < 0.0 else float(bound), mismatch=bool(values[_AT["mismatch"]]),
        tip_world=numbers[_MODEL_TIP] if model else None,
        wall=(float(numbers[_AT["wall_x"]]), float(numbers[_AT["wall_compliance"]]))
        if model else None)
    pose_time = wire.stamp_seconds(values[_AT["header.stamp.sec"]],
                                   values[_AT["header.stamp.nanosec"]])
    return estimate, pose_time, numbers[_TIP], bool(values[_AT["fresh"]]), numbers[_PAIRED]


def main(args=None):
    return runtime.run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
