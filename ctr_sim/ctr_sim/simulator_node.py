"""The simulator node: the robot, its servos, the wall and the tracker (``ctr_sim.plant``) on ROS.

Each tick it applies the newest joint setpoint through the servo lag and limits, solves the contact
BVP (warm-started), and publishes, in this order, the measurements the controller may use
(``/ctr/joint_states`` every tick; ``/ctr/tip_pose`` when the tracker delivers a sample: noisy,
delayed, stamped with the time the pose was true, a zero quaternion for a position-only tracker; a
lost sample goes out as the last frame again, ``ctr_graph.pairing.TrackerSchedule``), then the
evaluation-only truth (``/ctr/true_wrench``, ``/ctr/true_tip_pose``) and ``/clock``; the tube shape
at ``shape_rate`` and the loop timing at 10 Hz.

Modes (parameter ``mode``): ``realtime``: a metronome thread ticks at ``rate`` on absolute
wall-clock deadlines (no drift; a deadline missed by whole periods skips them and counts them as
missed; it sleeps or spins in between, parameter ``wait``) and applies whatever setpoint arrived
last. ``lockstep``: the next tick happens when the setpoint answering this tick (its stamp is this
tick's) arrives, so a run is deterministic and equals ``ctr sim run``; with no answer in
``lockstep_timeout`` s (wall time) it ticks on, joints held, and says so; ``LOCKSTEP_GIVE_UP`` such
ticks in a row end the run.

The run starts when every count in ``required_subscriptions`` / ``required_publishers``
("topic=count") is met, so no tick goes unheard, and ends (exit code 0) after ``duration`` s of
simulated time (0: never). A malformed setpoint (NaN, wrong joint names or length, outside the
joint limits) is dropped with one warning; the joints stay where they are.
"""
import json
import math
import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ctr_graph import diagnostics, metronome, rowlog, runtime, topics, wire
from ctr_graph.pairing import TrackerSchedule
from ctr_graph.startgate import StartGate
from ctr_interfaces.msg import LoopTiming

from .plant import SimulatedRobot
from .plant_spec import plant_options
from .tracker import tracker_model
from .tube import load_tube

#: Ticks after which an unanswered tick counts as missed.
ANSWER_WINDOW = 50
TIMING_PERIOD = 0.1  # s of wall time between LoopTiming messages
LOCKSTEP_GIVE_UP = 3  # unanswered lockstep ticks in a row: the rest of the graph is gone


class SimulatorNode(Node):
    """The simulated robot and tracker; see the module docstring. ``kwargs`` go to ``Node``."""

    NODE_NAME = "simulator"

    def __init__(self, subscribe_inputs=True, **kwargs):
        """``subscribe_inputs`` False: setpoints come by call (``ctr_bringup.control_loop``)."""
        super().__init__(self.NODE_NAME, namespace=topics.NAMESPACE, **kwargs)
        self.exit_code = 0
        self.done = False           # stop spinning (the duration was reached, or closing)
        self.completed = False      # the duration was reached
        self._declare_parameters()
        self.dt = 1.0 / self.rate
        self.plant = SimulatedRobot(
            self.tube, self.wall_x, self.ke, self.initial_joints,
            servo_time_constant=self.servo_time_constant, joint_limits=self.joint_limits,
            tracker=tracker_model(self.tracker), dt=self.dt, wall=self.wall)
        self._setpoint_range = [(lo, hi, lo - 1e-9 * max(1, abs(lo)), hi + 1e-9 * max(1, abs(hi)))
                                for lo, hi in self.plant.limits.tolist()]   # a rounding margin
        tracker = self.plant.tracker
        self.schedule = TrackerSchedule(tracker.period_ticks, tracker.latency_ticks,
                                        tracker.model.dropout > 0.0)
        self.setpoint = self.plant.setpoint.copy()
        self.total_ticks = int(round(self.duration * self.rate)) if self.duration > 0 else None
        stream, out = topics.stream_qos(self.mode), topics.publisher_qos(self.mode)
        self.joint_pub = runtime.Viewed(self, JointState, topics.JOINT_STATES, out)
        self.pose_pub = runtime.Viewed(self, PoseStamped, topics.TIP_POSE, out)
        always = self.mode == "lockstep"   # readers there need the whole history
        self.wrench_pub = runtime.Viewed(self, WrenchStamped, topics.TRUE_WRENCH, out, always)
        self.true_pose_pub = runtime.Viewed(self, PoseStamped, topics.TRUE_TIP_POSE, out, always)
        self.clock_pub = runtime.ListenedPublisher(
            self.create_publisher(Clock, topics.CLOCK, out), always)
        self.shape_pub = self.create_publisher(Path, topics.TUBE_SHAPE, topics.command_qos())
        self.timing_pub = self.create_publisher(LoopTiming, topics.LOOP_TIMING,
                                                topics.command_qos())
        self.setpoint_sub = None if not subscribe_inputs else self.create_subscription(
            JointState, topics.JOINT_SETPOINT, self.on_setpoint, stream, raw=True)
        # per-tick messages go out as CDR bytes (ctr_graph.wire): a fraction of rclpy's cost
        self.run_id = topics.run_of(self.get_namespace())
        self.joint_wire = wire.joint_state_layout(self.run_id)
        self.pose_wire = wire.planar_pose_layout(topics.WORLD_FRAME)
        self.wrench_wire = wire.planar_wrench_layout(topics.WORLD_FRAME)
        self.clock_wire = wire.clock_layout()
        self.shape_wire = wire.planar_path_layout(topics.WORLD_FRAME, self.shape_points + 1)
        self.tick = -1                  # index of the last published tick
        self.started_wall = self.steal_at_start = None
        self.outstanding = {}           # tick -> wall time its measurements went out
        self.latencies = runtime.LatencyHistogram()   # one per answered tick
        self.window = []                # latencies since the last LoopTiming
        self.unanswered = []            # the first 1000 ticks never answered, for diagnosis
        self.slow_published = {topics.TUBE_SHAPE: 0, topics.LOOP_TIMING: 0}
        self.repeats = 0                # start-up repeats of tick 0's measurements
        self.poses_sent = 0
        self._last_publish_wall = None
        self.advanced_by_answer = 0     # lockstep: the last tick an answer advanced from
        self.counts = {"missed_unanswered": 0, "late": 0,
                       "dropped_setpoints": 0, "setpoints": 0, "lockstep_timeouts": 0}
        self._timing_mark = (None, 0)
        self._shape_every = max(1, int(round(self.rate / self.shape_rate))) \
            if self.shape_rate > 0 else None
        self.truth = rowlog.RowLog(rowlog.TRUTH_LOG, self.truth_file)
        self._warm_up()
        self.tick_timer = None
        # the metronome thread and the callbacks share the plant; an answer may come by call
        # within a tick, and the outputs nobody waits for may go after it (ControlLoop)
        self.lock = threading.RLock()
        self.metronome = self.idle = None
        self.after_tick = metronome.run_now
        self.awaiting_first_answer = False
        self.start_timer = self.create_timer(0.02, self._try_start)
        self.gate = StartGate(
            self, self.required_subscriptions, self.required_publishers, isolated=bool(self.run_id),
            own_publishers={topics.JOINT_STATES: self.joint_pub, topics.TIP_POSE: self.pose_pub,
                            topics.TRUE_WRENCH: self.wrench_pub,
                            topics.TRUE_TIP_POSE: self.true_pose_pub, topics.CLOCK: self.clock_pub},
            own_subscriptions={topics.JOINT_SETPOINT: self.setpoint_sub}
            if subscribe_inputs else {})
        self.diagnostics = diagnostics.NodeDiagnostics(self, lambda: diagnostics.Snapshot(
            "running" if self.start_timer is None and not self.awaiting_first_answer else
            "waiting for the graph", self.tick + 1, self.rate if self.mode == "realtime" else None,
            {"missed": self._missed(), "late": self.counts["late"],
             "dropped_inputs": self.counts["dropped_setpoints"]},
            values={"latency_p99_ms": 1e3 * (self.latencies.percentile(99) or math.nan)}))
        self.cpu_at_start = time.process_time()
        self.get_logger().info(
            f"{self.mode} at {self.rate:g} Hz, wall_x = {self.wall_x:.6g} m, "
            f"k_e = {self.ke:g} N/m, joints {np.round(self.initial_joints, 6).tolist()}; "
            f"waiting for {len(self.gate)} graph connections")

    # -- parameters -----------------------------------------------------------------------------
    def _declare_parameters(self):
        declare = lambda *a, **k: runtime.declare(self, *a, **k)  # noqa: E731
        tube_file = declare("tube_file", "ctr_inner",
                            "shipped tube name or tube YAML path (ctr_sim.tube)")
        self.tube = load_tube(tube_file)
        self.wall_x = declare("wall_x", 0.03, "world X of the wall's free surface", low=-1.0,
                              high=1.0, unit="m")
        self.ke = declare("ke", 5.0, "wall stiffness", low=1e-3, high=1e9, unit="N/m")
        self.initial_joints = np.array(declare(
            "initial_joints", [0.01, 0.0, self.tube.length], "initial q1 (m), q2 (rad), q3 (m)",
            length=3))
        self.servo_time_constant = declare("servo_time_constant", 0.0,
                                           "first-order lag of each joint servo", low=0.0,
                                           high=1.0, unit="s")
        limits = declare("joint_limits", Parameter.Type.DOUBLE_ARRAY,
                         "hard stops [q1_min, q1_max, q2_min, q2_max, q3_min, q3_max] (m, rad, "
                         "m); empty: unbounded q1, |q2| <= pi, 0 < q3 <= tube length",
                         length=(0, 6))
        self.joint_limits = np.reshape(limits, (3, 2)) if limits else None
        self.tracker, self.wall = plant_options(declare(
            "tracker", "", "the tracker (ctr_sim.tracker): a preset name or JSON mapping of its "
            "fields (noise, angle_noise, rate, latency, dropout, outliers, seed); empty: ideal"),
            declare("wall", "", "JSON mapping of the wall's other fields and the plant's model "
                                   "(ctr_sim.plant_spec.plant_options: friction, amplitude, "
                                   "..., model: spatial); empty: a still plate"),
            self.wall_x, self.ke)
        self.rate = declare("rate", 1000.0, "tick rate", low=1.0, high=10000.0, unit="Hz")
        self.mode = declare("mode", "realtime", "time mode", choices=topics.MODES)
        self.wait = declare("wait", "sleep", "realtime: how the metronome waits for a tick "
                            "(ctr_graph.metronome; spin keeps a CPU busy)",
                            choices=metronome.Metronome.WAITS)
        self.duration = declare("duration", 0.0, "simulated time to run, 0: until stopped",
                                low=0.0, high=1e6, unit="s")
        self.lockstep_timeout = declare("lockstep_timeout", 10.0,
                                        "lockstep: wall time to wait for an answer before "
                                        "ticking on (the run is then not deterministic)",
                                        low=0.01, high=3600.0, unit="s")
        self.shape_rate = declare("shape_rate", 30.0, "tube shape rate, 0: off", low=0.0,
                                  high=1000.0, unit="Hz")
        self.shape_points = declare("shape_points", 32, "stations along the tube shape", low=2,
                                    high=1000)
        self.required_subscriptions = declare(
            "required_subscriptions", Parameter.Type.STRING_ARRAY,
            "start when each topic has this many subscriptions ('topic=count')")
        self.required_publishers = declare(
            "required_publishers", Parameter.Type.STRING_ARRAY,
            "start when each topic has this many publishers ('topic=count')")
        self.stats_file = declare("stats_file", "", "write run statistics (JSON) here on exit")
        self.truth_file = declare("truth_log", "", "log the true force, tip, joints and setpoint "
                                  "per tick here (ctr_graph.rowlog.TRUTH_LOG), for the evaluation")

    def _warm_up(self):
        """Run once what would stall the first touch and reports (kernels loading)."""
        joints, robot = self.plant.state.joints, self.plant.robot
        robot.solve_contact(*joints, robot.free_tip(*joints)[0] - 1e-6, self.ke)
        if self._shape_every is not None:
            robot.shape(*joints, (-1e-4, 0.0, 0.0), self.shape_points)
        LoopTiming(latency_p50=float(np.percentile(np.zeros(2), [50, 99])[0]))

    # -- start ----------------------------------------------------------------------------------
    def _try_start(self):
        # a call the events executor queued before the timer was destroyed must not start again
        if self.start_timer is None or self.gate.missing():
            return
        self.destroy_timer(self.start_timer)
        self.start_timer = None
        self.started_wall = time.perf_counter()
        self._timing_mark = (self.started_wall, 0)
        # Tick 0 is answered before the clock starts: then every node is up and spinning and
        # every link matched, and no real-time tick goes unheard while they start. The answer
        # may come within the publish (a controller in this process).
        awaiting = self.awaiting_first_answer = self.gate.waits_for(topics.JOINT_SETPOINT)
        self.get_logger().info("graph connected" + (": waiting for the answer to tick 0"
                                                    if awaiting else ""))
        self.tick_timer = self.create_timer(min(0.05, self.lockstep_timeout / 4), self._watchdog)
        self.create_timer(TIMING_PERIOD, self._publish_timing)
        self._publish_tick()
        if not awaiting:
            self._start_clock()

    def _start_clock(self):
        self.awaiting_first_answer = False
        self.started_wall = time.perf_counter()
        self.steal_at_start = runtime.host_steal_seconds()
        self._timing_mark = (self.started_wall, self.tick)
        self.get_logger().info(f"running ({self.mode})")
        if self.mode == "realtime":
            self.destroy_timer(self.tick_timer)
            self.tick_timer = None
            self.metronome = metronome.Metronome(self.dt, self._advance, self.lock,
                                                 self.started_wall, self.wait, self.idle)

    # -- ticks ----------------------------------------------------------------------------------
    def _watchdog(self):
        if self.tick_timer is not None:     # else a call queued before the real-time clock
            with self.lock:
                self._watchdog_locked()

    def _watchdog_locked(self):
        waited = time.perf_counter() - self._last_publish_wall
        if self.awaiting_first_answer and self.mode == "realtime" and waited > 0.1:
            # best effort: tick 0 (or its estimate, or the answer) may have gone out before a
            # link was matched; say it again (the controller answers a repeat idempotently)
            self._publish_measurement()
            self.repeats += 1
        if self.done or waited < self.lockstep_timeout:
            return
        if self.awaiting_first_answer:
            self.get_logger().warning(f"no answer to tick 0 within {self.lockstep_timeout:g} s;"
                                      " starting anyway")
            self._start_clock()
            return
        self.counts["lockstep_timeouts"] += 1
        if self.tick - self.advanced_by_answer >= LOCKSTEP_GIVE_UP:
            self.get_logger().error(f"lockstep: {LOCKSTEP_GIVE_UP} ticks in a row unanswered "
                                    "(the rest of the graph is gone): ending the run, incomplete")
            self.done = True
            return
        self.get_logger().warning(
            f"lockstep: no setpoint answered tick {self.tick} within {self.lockstep_timeout:g} s;"
            " ticking on with the joints held: this run is no longer deterministic")
        self._advance()

    def _advance(self):
        """Step the plant toward the current setpoint and publish the new tick."""
        if self.total_ticks is not None and self.tick + 1 >= self.total_ticks:
            self._finish()
            return
        self.plant.step(self.setpoint)
        self._publish_tick()

    def _publish_tick(self):
        state = self.plant.state
        self.tick += 1
        sec, nanosec = wire.split_time(state.time)
        x, y, theta = state.tracked_tip
        frame = state.tracked_fresh or self.schedule.due(self.tick)
        self.measurement = (self.joint_wire.message(sec, nanosec, *state.joints),
                            self.pose_wire.message(*wire.split_time(state.tracked_time), x, y,
                                                *wire.planar_orientation(theta))
                            if frame else None)
        now = time.perf_counter()
        self._last_publish_wall = now
        self.outstanding[self.tick] = now
        self._publish_measurement()
        # evaluation only, after the measurements: the loop does not wait for these
        self.after_tick(self._publish_truth, state, self.plant.setpoint, sec, nanosec)
        if self._shape_every is not None and self.tick % self._shape_every == 0:
            self.after_tick(self._publish_shape, state)
        self._expire(self.tick - ANSWER_WINDOW)
        if not state.solver_ok:
            self.get_logger().warning(f"t = {state.time:.4f} s: contact BVP did not converge; "
                                      "holding the last good state (said once)", once=True)

    def _publish_truth(self, state, setpoint, sec, nanosec):
        self.wrench_pub.publish(self.wrench_wire.pack(sec, nanosec, -float(state.force), 0.0,
                                                      0.0))  # the wall pushes the tip to -X
        x, y, theta = state.tip
        self.true_pose_pub.publish(self.pose_wire.pack(sec, nanosec, x, y,
                                                       *wire.planar_orientation(theta)))
        self.clock_pub.publish(self.clock_wire.pack(sec, nanosec))
        q1, q2, q3 = state.joints
        setpoint_q1, setpoint_q2, setpoint_q3 = setpoint
        self.truth.add(stamp_ns=wire.stamp_ns(sec, nanosec), true_force=state.force,
                       true_tip_x=x, true_tip_y=y, plant_in_contact=state.in_contact,
                       solver_ok=state.solver_ok, q1=q1, q2=q2, q3=q3, setpoint_q1=setpoint_q1,
                       setpoint_q2=setpoint_q2, setpoint_q3=setpoint_q3)

    def _publish_measurement(self):
        self.joint_pub.publish(self.measurement[0])
        if self.measurement[1] is not None:
            self.pose_pub.publish(self.measurement[1])
            self.poses_sent += 1

    def _expire(self, before):
        for tick in [t for t in self.outstanding if t < before]:
            del self.outstanding[tick]
            self.counts["missed_unanswered"] += 1
            if len(self.unanswered) < 1000:
                self.unanswered.append(tick)

    def _publish_shape(self, state):
        x, y, heading = self.plant.shape(state, self.shape_points)
        sec, nanosec = wire.split_time(state.time)
        values = [sec, nanosec]
        for xi, yi, qz, qw in zip(x.tolist(), y.tolist(), np.sin(0.5 * heading).tolist(),
                                  np.cos(0.5 * heading).tolist()):
            values += (sec, nanosec, xi, yi, qz, qw)
        self.shape_pub.publish(self.shape_wire.pack(*values))
        self.slow_published[topics.TUBE_SHAPE] += 1

    # -- setpoints ------------------------------------------------------------------------------
    def _checked_setpoint(self, data):
        """(answered tick, joint setpoint) of setpoint bytes; BadMessage when unusable."""
        sec, nanosec, values = wire.decode_joint_state(self.joint_wire, data)
        for name, value, (low, high, least, most) in zip(topics.JOINT_NAMES, values.tolist(),
                                                         self._setpoint_range):
            if not least <= value <= most:
                raise wire.BadMessage(f"{name} = {value!r} outside the joint limits "
                                      f"[{low!r}, {high!r}]")
        return int(round(wire.stamp_seconds(sec, nanosec) * self.rate)), values

    def on_setpoint(self, data):
        with self.lock:
            try:
                answered, setpoint = self._checked_setpoint(data)
            except wire.BadMessage as problem:
                self.counts["dropped_setpoints"] += 1
                self.get_logger().warning(f"dropped a joint setpoint: {problem}; the joints stay "
                                          "where they are (said once)", once=True)
                return
            self.counts["setpoints"] += 1
            self.setpoint = setpoint
            sent = self.outstanding.pop(answered, None)
            if self.awaiting_first_answer:
                if answered == 0:   # the start-up handshake, not a latency sample
                    self._start_clock()
                    if self.mode == "lockstep":
                        self._advance()
                return
            if sent is not None:
                latency = time.perf_counter() - sent
                self.latencies.add(latency)
                self.window.append(latency)
                if answered < self.tick:
                    self.counts["late"] += 1
            if self.mode == "lockstep" and answered == self.tick and self.started_wall is not None:
                self.advanced_by_answer = self.tick
                self._advance()

    # -- timing and end -------------------------------------------------------------------------
    def timing(self):
        """Counts and latency statistics of the run so far (SI units), and the CPU time the
        hypervisor took from this machine meanwhile (``host_steal_s``)."""
        latencies, steal = self.latencies, runtime.host_steal_seconds()
        elapsed = (self._last_publish_wall - self.started_wall) if self.tick > 0 else 0.0
        return {"mode": self.mode, "rate_requested": self.rate, "ticks": self.tick + 1,
                "rate": self.tick / elapsed if elapsed > 0 else None,
                "latency_p50": latencies.percentile(50), "latency_p99": latencies.percentile(99),
                "latency_max": latencies.max if latencies.count else None,
                "answered": latencies.count, "missed_cycles": self._missed(), **self.counts,
                **(self.metronome.statistics() if self.metronome else metronome.NO_PASSES),
                "missed_overrun": getattr(self.metronome, "overruns", 0),
                "host_steal_s": None if None in (steal, self.steal_at_start) else
                steal - self.steal_at_start}

    def _missed(self):   # ticks never answered, and periods the simulator itself was late for
        return self.counts["missed_unanswered"] + getattr(self.metronome, "overruns", 0)

    def _publish_timing(self):
        with self.lock:
            now = time.perf_counter()
            mark_wall, mark_tick = self._timing_mark
            self._timing_mark = (now, self.tick)
            window, self.window = np.array(self.window), []
            msg = LoopTiming(mode=self.mode, ticks=self.tick + 1,
                             missed_cycles=self._missed(), late_cycles=self.counts["late"],
                             dropped_setpoints=self.counts["dropped_setpoints"])
            wire.to_stamp(self.plant.state.time, msg.header.stamp)
            msg.rate = (self.tick - mark_tick) / (now - mark_wall) if now > mark_wall else 0.0
            if window.size:
                msg.latency_p50, msg.latency_p99 = map(float, np.percentile(window, [50, 99]))
                msg.latency_max = float(window.max())
            else:
                msg.latency_p50 = msg.latency_p99 = msg.latency_max = math.nan
            self.timing_pub.publish(msg)
            self.slow_published[topics.LOOP_TIMING] += 1

    def _finish(self):
        if self.done:
            return
        self.done = self.completed = True
        if self.metronome is not None:
            self.metronome.stopped = True   # it may be the caller: stopped, joined on close
        self.get_logger().info(f"duration reached: {self.tick + 1} ticks, t = "
                               f"{self.plant.state.time:.6g} s")

    @property
    def published(self):
        """Messages published so far, per topic."""
        return {topics.JOINT_STATES: self.tick + 1 + self.repeats,
                topics.TIP_POSE: self.poses_sent, topics.TRUE_WRENCH: self.wrench_pub.count,
                topics.TRUE_TIP_POSE: self.true_pose_pub.count, topics.CLOCK: self.clock_pub.count,
                **self.slow_published}

    def close(self):
        """Stop ticking, write the statistics and logs (if asked) and destroy the node."""
        self.done = True
        if self.metronome is not None:
            self.metronome.stop()
        if self.stats_file:
            stats = {"node": self.NODE_NAME,
                     "cpu_time_running_s": time.process_time() - self.cpu_at_start,
                     "published": self.published,
                     "timing": self.timing() if self.started_wall is not None else None,
                     "completed": self.completed, "unanswered_ticks": self.unanswered}
            with open(self.stats_file, "w", encoding="utf-8") as stream:
                json.dump(stats, stream, indent=1)
        self.truth.close()
        self.destroy_node()


def main(args=None):
    return runtime.run_node(SimulatorNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
