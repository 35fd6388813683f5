"""The estimator node: the tip wrench from the tracked tip pose (``ctr_estimator.ForceEstimator``).

For every control tick (``/ctr/joint_states``) it calls ``ForceEstimator.observe`` as the closed
loop of ``ctr sim run`` does: the newest tracked pose (``/ctr/tip_pose``) with the joint reading
of the time that pose was true (the tracker is late), put into the tube base frame, and
``fresh`` when the tracker delivered that pose at this tick. ``ctr launch`` gives it the
scenario's estimator (``estimator_options``: noise model, bandwidth, ``model``'s wall filter) and
the tracker's timing (``ctr_graph.pairing.TrackerSchedule``): a tick on which a frame is due
waits for it; the other ticks re-read the last pose. Each estimate goes out three ways:

- ``/ctr/wrench_estimate`` (ctr_interfaces/WrenchEstimate): wrench, stiffness, deflection, the
  covariance, normal-force sigma, bound and mismatch flag, the pose used and the tick it
  answers, for the controller (stamped with the pose's time; ``tick``: the joint reading's);
- ``/ctr/estimated_wrench`` (geometry_msgs/WrenchStamped, ``tube_base``): force x, y, torque z;
- ``/ctr/tip_deflection`` (ctr_interfaces/TipDeflection, ``tube_base``).

A pose waits until the joint reading of its time has arrived, so the pairing does not depend on
which message the middleware delivers first, and it is read with that reading only
(``ctr_sim.tracker.JointReadings``): a frame whose own reading was lost (a busy machine's
best-effort reader keeps the newest) counts as ``unpaired`` and is treated as a lost frame.
An invalid estimate (a solver that did not converge, an exposed length outside the PRB model) is
not published: it is counted and warned about once.
``/ctr/estimator/rezero`` (std_srvs/Trigger) takes the current deflection as the new zero (a
tare). A deflection method holds no other state (a restarted estimator picks up where the old
one stopped); ``model`` and a ``bandwidth`` filter start over.
"""
import copy
import json
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ctr_graph import diagnostics, runtime, topics, wire
from ctr_graph.isolation import ForeignWatch
from ctr_graph.metronome import run_now
from ctr_graph.pairing import TrackerSchedule
from ctr_interfaces.msg import TipDeflection, WrenchEstimate
from ctr_sim.plant_spec import named_or_mapping
from ctr_sim.robot import world_to_base
from ctr_sim.tracker import JointReadings, Tracker, tracker_model
from ctr_sim.tube import load_tube
from ctr_sim.validate import InputError

from .estimator import METHODS, ForceEstimator
from .model_based import ModelBasedEstimator
from .prb_io import load_prb

TICK_BACKLOG = 256  # ticks waiting for their estimate at most (0.26 s at 1 kHz)
#: s a PRB length cell takes to build before the first one is timed (~0.2 ms here), and the
#: share of the last build's time a prefetch wants before its deadline.
PREFETCH_BUILD_TIME, PREFETCH_MARGIN = 3e-4, 0.5


class EstimatorNode(Node):
    """Force estimation on the graph; see the module docstring. ``kwargs`` go to ``Node``."""

    NODE_NAME = "estimator"

    def __init__(self, subscribe_inputs=True, **kwargs):
        """``subscribe_inputs`` False: joint states and tip poses come by call (``on_joints``,
        ``on_pose``) from a simulator in the same process (``ctr_bringup.control_loop``).
        ``kwargs`` go to ``Node``."""
        super().__init__(self.NODE_NAME, namespace=topics.NAMESPACE, **kwargs)
        declare = lambda *a, **k: runtime.declare(self, *a, **k)  # noqa: E731
        prb_file = declare("prb_file", "", "PRB model YAML (ctr prb fit -o)")
        if not prb_file:
            raise InputError("parameter prb_file: required (a PRB model YAML, ctr prb fit -o)")
        self.method = declare("method", "proposed", "estimation method",
                              choices=METHODS + ("model",))
        eta = declare("eta", 0.5, "tuning variable of Eq. (3.6)", low=-10.0, high=10.0)
        self.mode = declare("mode", "realtime", "time mode", choices=topics.MODES)
        warmup_q3 = declare("warmup_q3", 0.0, "exposed length to prepare at start, 0: none",
                            low=0.0, high=1.0, unit="m")
        self.stats_file = declare("stats_file", "", "write run statistics (JSON) here on exit")
        self._build_estimator(declare, prb_file, eta)
        if warmup_q3 > 0.0 and self.method != "model":  # caches and kernels before tick 0
            self.estimator.estimate(self.estimator.unloaded_tip(warmup_q3), warmup_q3)
            while self.estimator.prefetch(warmup_q3):   # and the length cells next to it
                pass

        self.joints = JointReadings(1.0 / self.rate)
        self.ticks = deque(maxlen=TICK_BACKLOG)     # (stamp, stamp s, joints) to estimate
        self.poses = deque(maxlen=1 if self.mode == "realtime" else topics.LOCKSTEP_DEPTH)
        self.pose = None                            # the last frame taken: (s, stamp, pose)
        self.last_estimate = None
        self.offset = np.zeros(3)                   # deflection taken as zero (rezero)
        self.last_deflection = None
        self.counts = {"poses": 0, "unpaired": 0, "estimates": 0, "invalid": 0, "bad_input": 0,
                       "foreign": 0}
        self.foreign = ForeignWatch(self, (topics.TIP_POSE,))
        self.bad_input = runtime.BadInputGuard(self, self.counts)
        self.busy = 0.0                             # s spent estimating

        stream, out = topics.stream_qos(self.mode), topics.publisher_qos(self.mode)
        self.estimate_pub = runtime.Sender(self.create_publisher(WrenchEstimate,
                                                                  topics.WRENCH_ESTIMATE, out))
        always = self.mode == "lockstep"   # readers there need the whole history
        self.wrench_pub = runtime.ListenedPublisher(
            self.create_publisher(WrenchStamped, topics.ESTIMATED_WRENCH, out), always)
        self.deflection_pub = runtime.ListenedPublisher(
            self.create_publisher(TipDeflection, topics.TIP_DEFLECTION, out), always)
        self.after_tick = run_now   # the two streams for tools: ControlLoop queues them
        # per-tick messages as CDR bytes (ctr_graph.wire), both ways
        if subscribe_inputs:
            self.create_subscription(JointState, topics.JOINT_STATES, self.on_joints, stream,
                                     raw=True)
            self.create_subscription(PoseStamped, topics.TIP_POSE, self.on_pose, stream,
                                     raw=True)
        self.create_service(Trigger, "~/rezero", self.on_rezero)
        self.joint_wire = wire.joint_state_layout(topics.run_of(self.get_namespace()))
        self.pose_wire = wire.planar_pose_layout(topics.WORLD_FRAME)
        self.estimate_wire = wire.wrench_estimate_layout(self.method)
        self.wrench_wire = wire.planar_wrench_layout(topics.TUBE_BASE_FRAME)
        self.deflection_wire = wire.tip_deflection_layout()
        self.diagnostics = diagnostics.NodeDiagnostics(self, lambda: diagnostics.Snapshot(
            "running" if self.counts["poses"] else "waiting for tip poses",
            self.counts["estimates"], None, {"dropped_inputs": self.counts["bad_input"],
                                             "invalid_estimates": self.counts["invalid"],
                                             "unpaired_frames": self.counts["unpaired"]},
            diagnostics.force_std(self.last_estimate)))
        self.cpu_at_start = time.process_time()
        self.get_logger().info(f"{self.method} estimator (eta = {eta:g}) on {prb_file}, "
                               f"{self.mode}")

    def _build_estimator(self, declare, prb_file, eta):
        """The estimator (``estimator_options``: the scenario's, as ``ctr launch`` writes them)
        and the tracker's timing (``tracker``, ``rate``)."""
        options = declare("estimator_options", "{}", "JSON keyword arguments of the estimator "
                          "(ForceEstimator, or ModelBasedEstimator for method model)")
        tracker = declare("tracker", "", "the tracker (ctr_sim.tracker): a preset name or JSON "
                          "mapping of its fields; empty: a sample every tick, no latency")
        self.rate = declare("rate", 1000.0, "control tick rate", low=1.0, high=10000.0,
                            unit="Hz")
        tube_file = declare("tube_file", "", "the model's tube (method model)")
        try:
            options = json.loads(options)
        except ValueError as err:
            raise InputError(f"parameter estimator_options: not JSON ({err})") from None
        if self.method == "model":
            if not tube_file:
                raise InputError("parameter tube_file: required for method model")
            self.estimator = ModelBasedEstimator(load_tube(tube_file), **options)
        else:
            self.estimator = ForceEstimator(load_prb(prb_file), method=self.method, eta=eta,
                                            **options)
        every = declare("bound_every", 1, "compute the Cramer-Rao bound every this many ticks, "
                        "the last one between (real time: it costs an RK4 shot, as much as the "
                        "estimate; lockstep: every tick)", low=1, high=100000)
        if every > 1 and self.mode == "realtime" and hasattr(self.estimator, "bound"):
            # the estimate as it is now: the filter after the bound rebinds its fields
            self.estimator.bound = EveryNth(self.estimator.bound, every, lambda call, estimate,
                                            *rest: self.after_tick(call, copy.copy(estimate),
                                                                   *rest))
        model = tracker_model(named_or_mapping(tracker, "tracker"))
        schedule = Tracker(model, 1.0 / self.rate)
        self.schedule = TrackerSchedule(schedule.period_ticks, schedule.latency_ticks,
                                        model.dropout > 0.0)
        self.position_only = model.position_only

    # -- inputs ---------------------------------------------------------------------------------
    def on_joints(self, data):
        decoded = self.bad_input.decode("a joint state", wire.decode_joint_state,
                                        self.joint_wire, data)
        if decoded is None:
            return
        sec, nanosec, values = decoded
        seconds = wire.stamp_seconds(sec, nanosec)
        newest = self.joints.newest
        if newest is not None and seconds < newest[0]:  # time went back: a new run
            self.joints.clear()
            self.ticks.clear()
            self.poses.clear()
            self.pose = self.last_estimate = None
        self.joints.add(seconds, values)
        self.ticks.append(((sec, nanosec), seconds, values))
        self._process()

    def on_pose(self, data):
        if self.foreign.blocked:   # another run's simulator publishes poses too
            self.counts["foreign"] += 1
            return
        decoded = self.bad_input.decode("a tip pose", wire.decode_planar_pose,
                                        self.pose_wire, data, topics.WORLD_FRAME,
                                        self.position_only)
        if decoded is None:
            return
        sec, nanosec, x, y, theta = decoded
        self.counts["poses"] += 1
        self.poses.append((wire.stamp_seconds(sec, nanosec), (sec, nanosec), (x, y, theta)))
        self._process()

    def _process(self):
        """Estimate every waiting tick whose frame (if one is due) and its joints are here.

        In real time a tick whose frame has not come when the next tick's joints arrive re-reads
        the last pose (the frame is late or lost); in lockstep it waits (nothing else comes)."""
        while self.ticks:
            stamp, seconds, joints = self.ticks[0]
            fresh = False
            index = 0 if self.rate is None else int(round(seconds * self.rate))
            if self.schedule.due(index):
                frame = self._take_frame()
                if frame is None and (self.mode == "lockstep" or len(self.ticks) == 1):
                    return
                if frame is not None and self.joints.at(frame[0]) is None:
                    self.counts["unpaired"] += 1   # read as a lost frame
                    frame = None
                if frame is not None:
                    fresh = self.schedule.fresh(frame, self.pose)
                    self.pose = frame
            self.ticks.popleft()
            if self.pose is None:
                continue        # no pose yet: nothing to estimate from
            paired = self.joints.at(self.pose[0])
            if paired is not None:
                self._estimate(stamp, joints, paired, fresh)

    def _take_frame(self):
        """The next tracker frame whose joint reading has arrived, or None."""
        newest = self.joints.newest
        if not self.poses or newest[0] < self.poses[0][0] - 1e-9:
            return None
        if self.mode == "realtime":     # only the newest frame matters
            frame = self.poses[-1]
            self.poses.clear()
            return frame
        return self.poses.popleft()

    # -- the estimate ---------------------------------------------------------------------------
    def _estimate(self, tick, joints, paired, fresh):
        started = time.perf_counter()
        _, stamp, tip_world = self.pose
        tip_base = world_to_base(paired, np.array(tip_world)) - self.offset
        try:
            estimate = self.estimator.observe(joints, paired, tip_base, fresh,
                                              warm_start=self.last_estimate)
        except InputError as err:  # e.g. q3 outside the PRB model's lengths
            self.counts["invalid"] += 1
            self.get_logger().warning(f"no estimate: {err} (said once)", once=True)
            return
        self.last_deflection = estimate.deflection + self.offset
        if not estimate.valid:
            self.counts["invalid"] += 1
            self.get_logger().warning(f"no estimate: {estimate.message} (said once)", once=True)
            return
        self.last_estimate = estimate
        fx, fy, torque = np.asarray(estimate.wrench, dtype=float).tolist()
        dx, dy, dtheta = np.asarray(estimate.deflection, dtype=float).tolist()
        paired = np.asarray(paired, dtype=float).tolist()
        self.estimate_pub.publish(self.estimate_wire.message(   # the controller's input first
            *stamp, fx, fy, torque, *np.ravel(estimate.stiffness).tolist(), dx, dy, dtheta,
            *paired, int(estimate.iterations), *tick, bool(fresh), *tip_world,
            *uncertainty_values(estimate, paired[1])))
        self.after_tick(self._publish_for_tools, stamp, (fx, fy, torque), (dx, dy, dtheta))
        self.counts["estimates"] += 1
        self.busy += time.perf_counter() - started

    def _publish_for_tools(self, stamp, wrench, deflection):
        self.wrench_pub.publish(self.wrench_wire.pack(*stamp, *wrench))
        self.deflection_pub.publish(self.deflection_wire.pack(*stamp, *deflection))

    def prefetch(self, until: float) -> bool:
        """What the estimator can build ahead for the newest q3 (``ForceEstimator.prefetch``),
        when a build (as long as the last one) ends before ``until`` (``time.perf_counter``):
        the composed loop runs it in the slack of its ticks. False when nothing was built."""
        prefetch = getattr(self.estimator, "prefetch", None)
        newest = self.joints.newest
        build_time = getattr(self.estimator, "build_time", None) or PREFETCH_BUILD_TIME
        if prefetch is None or newest is None or \
                time.perf_counter() + PREFETCH_MARGIN * build_time > until:
            return False
        try:
            return prefetch(float(newest[1][2]))
        except InputError:      # q3 outside the model's lengths: the estimate says so
            return False

    def on_rezero(self, request, response):
        if self.last_deflection is None:
            response.success = False
            response.message = "no tip pose estimated yet: nothing to take as zero"
            return response
        self.offset = np.array(self.last_deflection)
        self.last_estimate = None
        response.success = True
        response.message = (f"deflection ({self.offset[0] * 1e6:.3f} um, "
                            f"{self.offset[1] * 1e6:.3f} um, {self.offset[2]:.6f} rad) is the new "
                            "zero")
        self.get_logger().info(f"re-zeroed: {response.message}")
        return response

    def close(self):
        """Write the statistics file (if asked) and destroy the node."""
        if self.stats_file:
            published = self.counts["estimates"]
            stats = {"node": self.NODE_NAME,
                     "cpu_time_running_s": time.process_time() - self.cpu_at_start,
                     "counts": self.counts,
                     "published": {topics.WRENCH_ESTIMATE: published,
                                   topics.ESTIMATED_WRENCH: self.wrench_pub.count,
                                   topics.TIP_DEFLECTION: self.deflection_pub.count},
                     "busy_per_estimate": self.busy / published if published else None}
            with open(self.stats_file, "w", encoding="utf-8") as stream:
                json.dump(stats, stream, indent=1)
        self.destroy_node()


class EveryNth:
    """A call made every ``n``-th time, its last result returned in between.

    ``defer(call, *args)`` makes the call: at once by default, so the n-th time returns its own
    result; a node's ``after_tick`` in a composed loop, whose slack makes it after the tick (a
    Cramer-Rao bound costs an RK4 shot, ~0.2 ms, that the pass does not wait for), so the
    result serves from the next time on.
    """

    def __init__(self, call, n, defer=run_now):
        self.call, self.n, self.defer, self.count, self.last = call, int(n), defer, 0, None

    def __call__(self, *args):
        if self.count % self.n == 0:
            self.defer(self._update, *args)
        self.count += 1
        return self.last

    def _update(self, *args):
        self.last = self.call(*args)


def uncertainty_values(estimate, q2):
    """The WrenchEstimate fields after the pose (ctr_graph.wire.WRENCH_ESTIMATE_FIELDS) of an
    estimate at shaft angle ``q2``: covariance, sigma, bound (-1: none), mismatch, model state."""
    bound = -1.0 if estimate.bound is None else float(estimate.bound)
    model = estimate.tip_world is not None and estimate.wall is not None
    tip, wall = (estimate.tip_world, estimate.wall) if model else ((0.0,) * 3, (0.0, 0.0))
    return (*np.ravel(np.asarray(estimate.covariance, dtype=float)).tolist(),
            estimate.normal_force_sigma(q2), bound, bool(estimate.mismatch), model,
            *(float(v) for v in tip), *(float(v) for v in wall))


def main(args=None):
    return runtime.run_node(EstimatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
