"""The simulator node in-process: what it publishes (frames, stamps, units), lockstep and
real-time ticking, setpoint checks, parameter checks."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ctr_bringup.inprocess import parameter_overrides
from ctr_bringup.launcher import node_parameters
from ctr_controller.scenario import load_scenario
from ctr_graph import rowlog, topics, wire
from ctr_graph.errors import GraphInputError
from ctr_interfaces.msg import LoopTiming
from ctr_sim.simulator_node import SimulatorNode
from ctr_sim.validate import InputError

pytestmark = pytest.mark.ros


def sim_parameters(tmp_path, mode="lockstep", **changes):
    """The launcher's simulator parameters for case1-soft-a, standalone (no start gate)."""
    scenario = load_scenario("case1-soft-a")
    values = node_parameters(scenario, "lockstep", 1.0, tmp_path, False)["simulator"]
    values.update(mode=mode, required_subscriptions=[], required_publishers=[])
    values.update(changes)
    return scenario, values


class Probe:
    """A test node listening to everything the simulator publishes; it can send setpoints."""

    def __init__(self, make_node, mode="lockstep"):
        self.node = make_node("sim_probe")
        qos = topics.stream_qos(mode)
        self.got = {name: [] for name in ("joints", "pose", "wrench", "true_pose", "clock",
                                          "shape", "timing")}
        for topic, msg_type, key, profile in (
                (topics.JOINT_STATES, JointState, "joints", qos),
                (topics.TIP_POSE, PoseStamped, "pose", qos),
                (topics.TRUE_WRENCH, WrenchStamped, "wrench", qos),
                (topics.TRUE_TIP_POSE, PoseStamped, "true_pose", qos),
                (topics.CLOCK, Clock, "clock", qos),
                (topics.TUBE_SHAPE, Path, "shape", topics.command_qos()),
                (topics.LOOP_TIMING, LoopTiming, "timing", topics.command_qos())):
            self.node.create_subscription(msg_type, topic, self.got[key].append, profile)
        self.setpoints = self.node.create_publisher(JointState, topics.JOINT_SETPOINT, qos)

    def answer(self, stamp, position, names=("q1", "q2", "q3")):
        msg = JointState(name=list(names), position=list(position))
        msg.header.stamp = stamp
        self.setpoints.publish(msg)


@pytest.fixture
def executor(rclpy_context):
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=rclpy_context)
    yield executor
    executor.shutdown()


def start(rclpy_context, executor, make_node, values, mode="lockstep"):
    probe = Probe(make_node, mode)
    sim = SimulatorNode(context=rclpy_context, parameter_overrides=parameter_overrides(values))
    executor.add_node(sim)
    executor.add_node(probe.node)
    return sim, probe


def test_tick_zero_frames_stamps_units(tmp_path, rclpy_context, executor, make_node,
                                       spin_until):
    scenario, values = sim_parameters(tmp_path)
    sim, probe = start(rclpy_context, executor, make_node, values)
    try:
        assert spin_until(executor, lambda: all(probe.got[k] for k in
                                                ("joints", "pose", "wrench", "true_pose",
                                                 "clock", "shape")), timeout=20)
        joints = probe.got["joints"][0]
        assert list(joints.name) == ["q1", "q2", "q3"]
        assert list(joints.position) == pytest.approx(scenario.initial_joints.tolist(), abs=0)
        assert (joints.header.stamp.sec, joints.header.stamp.nanosec) == (0, 0)
        free = sim.plant.robot.free_tip(*scenario.initial_joints)
        for key in ("pose", "true_pose"):
            pose = probe.got[key][0]
            assert pose.header.frame_id == "world"
            assert (pose.pose.position.x, pose.pose.position.y) == pytest.approx(free[:2],
                                                                                 abs=1e-12)
            assert pose.pose.position.z == 0.0
            q = pose.pose.orientation
            assert (q.x, q.y) == (0.0, 0.0)
            assert 2 * math.atan2(q.z, q.w) == pytest.approx(free[2], abs=1e-12)
        wrench = probe.got["wrench"][0]
        assert wrench.header.frame_id == "world" and wrench.wrench.force.x == 0.0  # free
        shape = probe.got["shape"][0]
        assert shape.header.frame_id == "world"
        first, last = shape.poses[0].pose.position, shape.poses[-1].pose.position
        assert (first.x, first.y) == (0.0, 0.0)          # the entry port
        assert (last.x, last.y) == pytest.approx(free[:2], abs=1e-9)
        assert len(shape.poses) == values["shape_points"] + 1 if "shape_points" in values \
            else len(shape.poses) == 33
    finally:
        sim.close()


def test_lockstep_waits_for_the_answer(tmp_path, rclpy_context, executor, make_node,
                                       spin_until):
    scenario, values = sim_parameters(tmp_path)
    sim, probe = start(rclpy_context, executor, make_node, values)
    try:
        assert spin_until(executor, lambda: probe.got["joints"], timeout=20)
        spin_until(executor, lambda: False, timeout=0.3)
        assert len(probe.got["joints"]) == 1           # no answer: no tick
        target = scenario.initial_joints + np.array([1e-4, 0.0, 0.0])
        probe.answer(probe.got["joints"][0].header.stamp, target)
        assert spin_until(executor, lambda: len(probe.got["joints"]) == 2, timeout=10)
        tick1 = probe.got["joints"][1]
        assert (tick1.header.stamp.sec, tick1.header.stamp.nanosec) == (0, 1_000_000)
        # first-order servo: the joint moved the fraction 1 - exp(-dt/tau) of the way
        gain = 1.0 - math.exp(-1e-3 / scenario.servo_time_constant)
        assert tick1.position[0] == pytest.approx(scenario.initial_joints[0] + gain * 1e-4,
                                                  rel=1e-12)
        # an answer to another tick is applied but does not advance the lockstep
        probe.answer(probe.got["joints"][0].header.stamp, target)
        spin_until(executor, lambda: False, timeout=0.3)
        assert len(probe.got["joints"]) == 2
    finally:
        sim.close()



def test_a_start_queued_twice_starts_once(tmp_path, rclpy_context, executor, make_node,
                                          spin_until):
    """rclpy's events executor may run a start-timer call queued before the timer was destroyed:
    it must not publish tick 0 again (the tick count would run one ahead of the plant's time and
    no answer would ever advance the lockstep)."""
    _, values = sim_parameters(tmp_path)
    sim, probe = start(rclpy_context, executor, make_node, values)
    try:
        assert spin_until(executor, lambda: probe.got["joints"], timeout=20)
        sim._try_start()         # the queued call
        sim._watchdog()
        spin_until(executor, lambda: False, timeout=0.3)
        assert len(probe.got["joints"]) == 1
        probe.answer(probe.got["joints"][0].header.stamp, probe.got["joints"][0].position)
        assert spin_until(executor, lambda: len(probe.got["joints"]) == 2, timeout=10)
        stamp = probe.got["joints"][1].header.stamp
        probe.answer(stamp, probe.got["joints"][1].position)
        assert spin_until(executor, lambda: len(probe.got["joints"]) == 3, timeout=10)
        assert sim.timing()["late"] == 0
    finally:
        sim.close()


def test_lockstep_ends_the_run_when_the_graph_stops_answering(tmp_path, rclpy_context, executor,
                                                              make_node, spin_until):
    """Ticked on with the joints held after each timeout, a lockstep run whose answers stopped
    would take lockstep_timeout per tick to its end: after LOCKSTEP_GIVE_UP it ends, incomplete."""
    from ctr_sim.simulator_node import LOCKSTEP_GIVE_UP

    _, values = sim_parameters(tmp_path, lockstep_timeout=0.05)
    sim, probe = start(rclpy_context, executor, make_node, values)
    try:
        assert spin_until(executor, lambda: probe.got["joints"], timeout=20)
        probe.answer(probe.got["joints"][0].header.stamp, probe.got["joints"][0].position)
        assert spin_until(executor, lambda: len(probe.got["joints"]) == 2, timeout=10)
        probe.answer(probe.got["joints"][1].header.stamp, probe.got["joints"][1].position)
        assert spin_until(executor, lambda: sim.done, timeout=10)    # then no answer at all
        timing = sim.timing()
        assert timing["lockstep_timeouts"] == LOCKSTEP_GIVE_UP and not sim.completed
        assert len(probe.got["joints"]) == 2 + LOCKSTEP_GIVE_UP    # ticks 0-2, then held ticks
    finally:
        sim.close()

def _run_lockstep(executor, probe, spin_until, ticks):
    """Answer every tick with the joints it reported (hold still) for ``ticks`` ticks."""
    for k in range(ticks):
        assert spin_until(executor, lambda: len(probe.got["joints"]) > k, timeout=10), k
        msg = probe.got["joints"][k]
        probe.answer(msg.header.stamp, msg.position)


def test_tracker_latency_and_contact_truth(tmp_path, rclpy_context, executor, make_node,
                                           spin_until):
    scenario = load_scenario("case1-soft-a")
    plant = scenario.make_plant()           # the simulator's robot (its finer grid)
    free = plant.robot.free_tip(*scenario.initial_joints)
    wall_x = free[0] - 5e-5                 # the tip starts pressed 50 um into the wall
    _, values = sim_parameters(tmp_path, wall_x=wall_x, tracker='{"latency": 0.003}')
    sim, probe = start(rclpy_context, executor, make_node, values)
    try:
        _run_lockstep(executor, probe, spin_until, 6)
        assert spin_until(executor, lambda: min(len(probe.got[k]) for k in
                                                ("wrench", "true_pose")) >= 6 and
                          len(probe.got["pose"]) >= 4, timeout=10)
        stamp = lambda m: wire.from_stamp(m.header.stamp)  # noqa: E731
        assert stamp(probe.got["joints"][5]) == pytest.approx(0.005, abs=1e-12)
        # a pose on tick 0 (the resting robot's), none on ticks 1-2, then each tick 3 ticks late
        assert [stamp(m) for m in probe.got["pose"][:4]] == pytest.approx(
            [0.0, 0.0, 0.001, 0.002], abs=1e-12)
        assert stamp(probe.got["true_pose"][5]) == pytest.approx(0.005, abs=1e-12)
        contact = plant.robot.solve_contact(*scenario.initial_joints, wall_x, scenario.ke)
        assert contact.in_contact and contact.force > 0
        wrench = probe.got["wrench"][0].wrench
        assert wrench.force.x == pytest.approx(-contact.force, rel=1e-9)   # wall pushes -X
        assert (wrench.force.y, wrench.force.z, wrench.torque.z) == (0.0, 0.0, 0.0)
        # the tracked pose at 5 ms is the true pose at 2 ms (no noise here)
        tracked, true = probe.got["pose"][3].pose.position, probe.got["true_pose"][2].pose.position
        assert (tracked.x, tracked.y) == (true.x, true.y)
    finally:
        sim.close()


def test_bad_setpoints_are_dropped_with_one_warning(tmp_path, rclpy_context, executor,
                                                    make_node, spin_until, capfd):
    scenario, values = sim_parameters(tmp_path)
    sim, probe = start(rclpy_context, executor, make_node, values)
    try:
        assert spin_until(executor, lambda: probe.got["joints"], timeout=20)
        stamp = probe.got["joints"][0].header.stamp
        q = scenario.initial_joints
        probe.answer(stamp, [q[0], math.nan, q[2]])
        probe.answer(stamp, q, names=("q1", "q2", "q4"))
        probe.answer(stamp, q[:2], names=("q1", "q2"))
        probe.answer(stamp, [q[0], q[1], 0.5])             # q3 beyond the tube / limits
        probe.answer(stamp, [math.inf, q[1], q[2]])
        assert spin_until(executor, lambda: sim.counts["dropped_setpoints"] == 5, timeout=10)
        spin_until(executor, lambda: False, timeout=0.2)
        assert len(probe.got["joints"]) == 1               # none of them answered tick 0
        assert list(sim.setpoint) == pytest.approx(q.tolist(), abs=0)   # joints stay put
    finally:
        sim.close()
    warnings = [line for line in capfd.readouterr().err.splitlines()
                if "dropped a joint setpoint" in line]
    assert len(warnings) == 1, warnings
    assert "non-finite" in warnings[0]


def test_realtime_runs_its_duration_and_reports_timing(tmp_path, rclpy_context, executor,
                                                       make_node, spin_until):
    _, values = sim_parameters(tmp_path, mode="realtime", rate=200.0, duration=0.3)
    sim, probe = start(rclpy_context, executor, make_node, values, mode="realtime")
    try:
        assert spin_until(executor, lambda: sim.done, timeout=20)
        spin_until(executor, lambda: False, timeout=0.1)
    finally:
        timing = sim.timing()
        sim.close()
    assert timing["ticks"] == 60                        # 0.3 s at 200 Hz, then it stops
    assert timing["mode"] == "realtime" and timing["answered"] == 0
    assert 0.0 <= timing["host_steal_s"] < 0.3           # what the hypervisor took meanwhile
    # the clock's 59 passes (tick 0 went out before it started)
    assert 0.0 < timing["pass_p50"] <= timing["pass_p99"] <= timing["pass_max"] + 1e-5
    assert timing["pass_mean"] <= timing["pass_max"] and 0 <= timing["passes_over_period"] < 59
    assert probe.got["timing"] and probe.got["timing"][-1].mode == "realtime"
    stamps = [wire.from_stamp(m.header.stamp) for m in probe.got["joints"]]
    assert stamps == sorted(stamps) and stamps[-1] <= 0.295 + 1e-9
    truth = rowlog.read_row_log(values["truth_log"])
    assert truth["stamp_ns"].size == 60 and np.all(truth["solver_ok"] == 1.0)


def test_an_answer_within_the_publish_starts_the_clock_at_once(tmp_path, rclpy_context,
                                                               executor, spin_until):
    """A controller in the same process (ctr_bringup.control_loop) answers tick 0 inside the
    publish of its joint reading: the clock starts then, with no start-up repeat, and every
    tick is answered within itself (none late)."""
    from ctr_bringup.composed import Tee

    _, values = sim_parameters(tmp_path, mode="realtime", rate=200.0, duration=0.2,
                               required_publishers=[f"{topics.JOINT_SETPOINT}=1"])
    sim = SimulatorNode(subscribe_inputs=False, context=rclpy_context,
                        parameter_overrides=parameter_overrides(values))
    setpoints = sim.create_publisher(JointState, topics.JOINT_SETPOINT,
                                     topics.stream_qos("realtime"))   # the gate counts it

    def answer(data):
        sec, nanosec, position = wire.decode_joint_state(sim.joint_wire, data)
        sim.on_setpoint(sim.joint_wire.pack(sec, nanosec, *position))

    sim.joint_pub = Tee(sim.joint_pub, answer)
    executor.add_node(sim)
    try:
        assert spin_until(executor, lambda: sim.done, timeout=20)
        timing = sim.timing()
    finally:
        sim.destroy_publisher(setpoints)
        sim.close()
    assert sim.repeats == 0 and timing["ticks"] == 40
    assert timing["answered"] == 39 and timing["late"] == 0 and timing["missed_unanswered"] == 0


@pytest.mark.parametrize("wait", ["sleep", "spin"])
def test_outputs_queued_for_the_slack_go_out_between_ticks_in_order(tmp_path, rclpy_context,
                                                                    executor, make_node,
                                                                    spin_until, wait):
    """With ``after_tick`` a queue the metronome drains after each tick (ctr_bringup.
    control_loop), the truth, ``/clock`` and the tube shape wait for the slack: every one goes
    out, in tick order, and the truth log has every tick."""
    from ctr_graph.metronome import SlackQueue

    _, values = sim_parameters(tmp_path, mode="realtime", rate=200.0, duration=0.3,
                               wait=wait, shape_rate=50.0)
    sim, probe = start(rclpy_context, executor, make_node, values, mode="realtime")
    slack, drained = SlackQueue(), []
    sim.after_tick = slack.add
    sim.idle = lambda deadline: (drained.append(len(slack.calls)), slack.drain(deadline))
    try:
        assert spin_until(executor, lambda: sim.done, timeout=20)
        spin_until(executor, lambda: False, timeout=0.2)
        published = sim.published
    finally:
        sim.close()
    assert max(drained) >= 1 and not slack.calls        # queued, then sent in the slack
    assert published[topics.TUBE_SHAPE] == 15            # ticks 0, 4, ..., 56 of 60
    assert published[topics.CLOCK] == published[topics.TRUE_WRENCH] == 60
    stamps = [wire.from_stamp(m.clock) for m in probe.got["clock"]]   # a reader keeping 1
    assert stamps and stamps == sorted(stamps)
    assert rowlog.read_row_log(values["truth_log"])["stamp_ns"].size == 60


@pytest.mark.parametrize("change, field", [
    ({"ke": -1.0}, "ke"),
    ({"mode": "fast"}, "mode"),
    ({"joint_limits": [0.0, 1.0]}, "joint_limits"),
    ({"initial_joints": [0.01, 0.0]}, "initial_joints"),
    ({"tube_file": "no_such_tube"}, "tube"),
    ({"required_publishers": ["joint_setpoint"]}, "required_publishers"),
])
def test_bad_parameters_name_the_field(tmp_path, rclpy_context, change, field):
    _, values = sim_parameters(tmp_path, **change)
    with pytest.raises((InputError, GraphInputError, FileNotFoundError), match=field):
        SimulatorNode(context=rclpy_context, parameter_overrides=parameter_overrides(values))
