"""The estimator node in-process: its estimate is ForceEstimator's, paired with the joints of the
pose's time; bad input dropped; re-zero."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ctr_bringup.inprocess import parameter_overrides
from ctr_bringup.launcher import node_parameters
from ctr_controller.scenario import load_scenario
from ctr_estimator.estimator_node import EstimatorNode, EveryNth
from ctr_graph import topics, wire
from ctr_graph.errors import GraphInputError
from ctr_interfaces.msg import TipDeflection, WrenchEstimate
from ctr_sim.robot import world_to_base
from ctr_sim.validate import InputError

pytestmark = pytest.mark.ros

SCENARIO = load_scenario("case1-soft-a")


def estimator_parameters(tmp_path, **changes):
    values = node_parameters(SCENARIO, "lockstep", 1.0, tmp_path, False)["estimator"]
    values.update(changes)
    return values


def pressed_tip(joints, depth=5e-5):
    """World tip pose of the robot pressed ``depth`` into a wall (the plant's contact BVP)."""
    robot = SCENARIO.make_plant().robot
    free_x = robot.free_tip(*joints)[0]
    contact = robot.solve_contact(*joints, free_x - depth, SCENARIO.ke)
    assert contact.in_contact and contact.force > 0
    return np.array(contact.tip)


class Probe:
    def __init__(self, make_node):
        self.node = make_node("estimator_probe")
        qos = topics.stream_qos("lockstep")
        self.joints = self.node.create_publisher(JointState, topics.JOINT_STATES, qos)
        self.poses = self.node.create_publisher(PoseStamped, topics.TIP_POSE, qos)
        self.estimates, self.wrenches, self.deflections = [], [], []
        self.node.create_subscription(WrenchEstimate, topics.WRENCH_ESTIMATE,
                                      self.estimates.append, qos)
        self.node.create_subscription(WrenchStamped, topics.ESTIMATED_WRENCH,
                                      self.wrenches.append, qos)
        self.node.create_subscription(TipDeflection, topics.TIP_DEFLECTION,
                                      self.deflections.append, qos)
        self.rezero = self.node.create_client(Trigger, topics.REZERO)

    def send_joints(self, time, joints, names=("q1", "q2", "q3")):
        msg = JointState(name=list(names), position=[float(v) for v in joints])
        wire.to_stamp(time, msg.header.stamp)
        self.joints.publish(msg)

    def send_pose(self, time, tip, frame="world"):
        msg = PoseStamped()
        msg.header.frame_id = frame
        wire.to_stamp(time, msg.header.stamp)
        msg.pose.position.x, msg.pose.position.y = float(tip[0]), float(tip[1])
        msg.pose.orientation.z, msg.pose.orientation.w = wire.planar_orientation(tip[2])
        self.poses.publish(msg)


@pytest.fixture
def graph(tmp_path, rclpy_context, make_node, spin_until):
    from rclpy.executors import SingleThreadedExecutor

    node = EstimatorNode(context=rclpy_context,
                         parameter_overrides=parameter_overrides(estimator_parameters(tmp_path)))
    probe = Probe(make_node)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(probe.node)
    assert spin_until(executor, lambda: probe.poses.get_subscription_count() > 0 and
                      probe.joints.get_subscription_count() > 0 and
                      probe.node.count_publishers(topics.WRENCH_ESTIMATE) > 0, timeout=20)
    yield node, probe, executor
    executor.shutdown()
    node.close()


def test_estimate_is_the_force_estimators(graph, spin_until):
    node, probe, executor = graph
    joints = SCENARIO.initial_joints
    tip = pressed_tip(joints)
    probe.send_joints(0.25, joints)
    probe.send_pose(0.25, tip)
    assert spin_until(executor, lambda: probe.estimates and probe.wrenches and
                      probe.deflections, timeout=10)
    expected = SCENARIO.make_estimator().estimate(world_to_base(joints, tip), joints[2])
    assert expected.valid and np.linalg.norm(expected.wrench[:2]) > 1e-5
    msg = probe.estimates[0]
    assert msg.header.frame_id == "tube_base" and msg.method == SCENARIO.estimator_method
    assert wire.from_stamp(msg.header.stamp) == pytest.approx(0.25, abs=1e-12)
    assert [msg.force_x, msg.force_y, msg.torque_z] == pytest.approx(expected.wrench.tolist(),
                                                                     rel=1e-12, abs=1e-18)
    assert np.reshape(msg.stiffness, (3, 3)) == pytest.approx(expected.stiffness, rel=1e-12)
    assert [msg.dx, msg.dy, msg.dtheta] == pytest.approx(expected.deflection.tolist(), rel=1e-9,
                                                         abs=1e-15)
    assert msg.q3 == joints[2]
    wrench = probe.wrenches[0]
    assert wrench.header.frame_id == "tube_base"
    assert (wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.torque.z) == \
        (msg.force_x, msg.force_y, msg.torque_z)
    deflection = probe.deflections[0]
    assert deflection.header.frame_id == "tube_base"
    assert (deflection.dx, deflection.dy, deflection.dtheta) == (msg.dx, msg.dy, msg.dtheta)


def test_a_late_pose_is_paired_with_the_joints_of_its_time(graph, spin_until):
    node, probe, executor = graph
    base = SCENARIO.initial_joints
    readings = [base + np.array([1e-5 * k, 0.0, 0.0]) for k in range(4)]
    for k, joints in enumerate(readings):
        probe.send_joints(1e-3 * k, joints)
    assert spin_until(executor, lambda: len(node.joints.readings) == 4, timeout=10)
    tip = pressed_tip(readings[1])
    probe.send_pose(1e-3, tip)              # the tracker is two ticks late
    assert spin_until(executor, lambda: probe.estimates, timeout=10)
    estimator = SCENARIO.make_estimator()
    right = estimator.estimate(world_to_base(readings[1], tip), base[2])
    wrong = estimator.estimate(world_to_base(readings[3], tip), base[2])
    got = probe.estimates[0]
    assert got.dx == pytest.approx(right.deflection[0], rel=1e-9)
    assert abs(got.dx - wrong.deflection[0]) > 1e-6
    # a pose ahead of every joint reading waits for the joints of its tick
    probe.send_pose(5e-3, pressed_tip(base))
    spin_until(executor, lambda: len(probe.estimates) > 1, timeout=0.5)
    assert len(probe.estimates) == 1
    probe.send_joints(5e-3, base)
    assert spin_until(executor, lambda: len(probe.estimates) == 2, timeout=10)
    assert wire.from_stamp(probe.estimates[1].header.stamp) == pytest.approx(5e-3)


def test_a_pose_whose_joint_reading_was_lost_is_not_read_with_another(graph, spin_until):
    """Read with a neighbouring tick's joints, a pose in contact is off by their motion through
    the shaft's lever: it is counted unpaired and read as a lost frame."""
    node, probe, executor = graph
    base = SCENARIO.initial_joints
    readings = {k: base + np.array([1e-5 * k, 1e-4 * k, 0.0]) for k in (0, 1, 3)}
    for k, joints in readings.items():       # the reading of tick 2 was lost
        probe.send_joints(1e-3 * k, joints)
    assert spin_until(executor, lambda: len(node.joints.readings) == 3, timeout=10)
    probe.send_pose(2e-3, pressed_tip(base + np.array([2e-5, 2e-4, 0.0])))
    assert spin_until(executor, lambda: node.counts["unpaired"] == 1, timeout=10)
    spin_until(executor, lambda: probe.estimates, timeout=0.3)
    assert probe.estimates == []
    tip = pressed_tip(readings[3])
    probe.send_pose(3e-3, tip)
    assert spin_until(executor, lambda: probe.estimates, timeout=10)
    right = SCENARIO.make_estimator().estimate(world_to_base(readings[3], tip), base[2])
    assert wire.from_stamp(probe.estimates[0].header.stamp) == pytest.approx(3e-3)
    assert probe.estimates[0].dx == pytest.approx(right.deflection[0], rel=1e-9)


def test_bad_input_never_reaches_the_output(graph, spin_until, capfd):
    node, probe, executor = graph
    joints = SCENARIO.initial_joints
    tip = pressed_tip(joints)
    probe.send_joints(0.1, [joints[0], math.nan, joints[2]])
    probe.send_joints(0.1, joints, names=("a", "b", "c"))
    probe.send_joints(0.1, joints)
    probe.send_pose(0.1, [tip[0], math.nan, tip[2]])
    probe.send_pose(0.1, tip, frame="tube_base")
    assert spin_until(executor, lambda: node.counts["bad_input"] == 4, timeout=10)
    spin_until(executor, lambda: False, timeout=0.2)
    assert probe.estimates == []
    probe.send_pose(0.1, tip)
    assert spin_until(executor, lambda: probe.estimates, timeout=10)
    values = [probe.estimates[0].force_x, probe.estimates[0].force_y, *probe.estimates[0].stiffness]
    assert np.all(np.isfinite(values))
    warnings = [line for line in capfd.readouterr().err.splitlines() if "dropped" in line]
    assert len(warnings) == 1, warnings      # said once


def test_rezero_takes_the_present_deflection_as_zero(graph, spin_until):
    node, probe, executor = graph

    def call():
        assert probe.rezero.wait_for_service(timeout_sec=10)
        future = probe.rezero.call_async(Trigger.Request())
        assert spin_until(executor, future.done, timeout=10)
        return future.result()

    assert call().success is False          # nothing estimated yet
    joints = SCENARIO.initial_joints
    tip = pressed_tip(joints, depth=2e-5)
    probe.send_joints(0.0, joints)
    probe.send_pose(0.0, tip)
    assert spin_until(executor, lambda: probe.estimates, timeout=10)
    assert abs(probe.estimates[0].force_x) > 1e-6
    result = call()
    assert result.success and "new zero" in result.message
    probe.send_joints(1e-3, joints)
    probe.send_pose(1e-3, tip)
    assert spin_until(executor, lambda: len(probe.estimates) == 2, timeout=10)
    after = probe.estimates[1]
    assert abs(after.force_x) < 1e-12 and abs(after.force_y) < 1e-12
    assert abs(after.dx) < 1e-15 and abs(after.dy) < 1e-15


@pytest.mark.parametrize("change, field", [({"prb_file": ""}, "prb_file"),
                                           ({"method": "magic"}, "method"),
                                           ({"eta": 50.0}, "eta")])
def test_bad_parameters_name_the_field(tmp_path, rclpy_context, change, field):
    with pytest.raises((InputError, GraphInputError), match=field):
        EstimatorNode(context=rclpy_context, parameter_overrides=parameter_overrides(
            estimator_parameters(tmp_path, **change)))


def test_a_prefetch_builds_only_when_a_build_fits_before_its_deadline(graph, spin_until):
    """The composed loop's slack asks for the next PRB length cell with the time it has left:
    a build as long as the last one, less its margin, must end before then."""
    import time

    from ctr_estimator import estimator_node

    node, probe, executor = graph
    joints = SCENARIO.initial_joints.copy()
    joints[2] -= 3 * node.estimator.cells.resolution   # the start's neighbours are built
    probe.send_joints(0.0, joints)
    assert spin_until(executor, lambda: node.joints.newest is not None, timeout=10)
    cells = len(node.estimator.cells.entries)
    assert node.prefetch(time.perf_counter() - 1.0) is False       # no time left
    assert len(node.estimator.cells.entries) == cells
    assert node.prefetch(time.perf_counter() + 10.0) is True        # time for one build
    assert len(node.estimator.cells.entries) == cells + 1
    assert 0.0 < node.estimator.build_time < 1.0
    node.estimator.cells.build_time = 5.0 / estimator_node.PREFETCH_MARGIN   # a 5 s build
    assert node.prefetch(time.perf_counter() + 4.0) is False
    assert len(node.estimator.cells.entries) == cells + 1
    assert node.prefetch(time.perf_counter() + 6.0) is True         # the other neighbour


def test_an_every_nth_call_deferred_to_the_slack_serves_from_the_next_call_on():
    def call(k):
        return 10 * k

    at_once = EveryNth(call, 3)
    assert [at_once(k) for k in range(7)] == [0, 0, 0, 30, 30, 30, 60]
    waiting, results = [], []
    deferred = EveryNth(call, 3, lambda deferred_call, *args: waiting.append((deferred_call,
                                                                               args)))
    for k in range(7):
        results.append(deferred(k))
        for deferred_call, args in waiting:      # the slack after the tick
            deferred_call(*args)
        waiting.clear()
    assert results == [None, 0, 0, 0, 30, 30, 30]


def test_a_variable_length_estimator_starts_with_the_cells_next_to_its_first_q3(tmp_path,
                                                                               rclpy_context):
    """The first real-time pass read between the start q3's cell and a neighbour the warm-up
    had not built (a ~1 ms pass, cold): both neighbours are built before tick 0."""
    scenario = load_scenario("case2-soft")
    values = node_parameters(scenario, "realtime", 1.0, tmp_path, False)["estimator"]
    node = EstimatorNode(context=rclpy_context, parameter_overrides=parameter_overrides(values))
    try:
        cells = node.estimator.cells
        start = values["warmup_q3"]
        assert cells.gridded and start == scenario.initial_joints[2]
        wanted = {cells.cell(start + step * cells.resolution) for step in (-1, 0, 1)}
        assert wanted <= set(cells.entries) and len(wanted) == 3
    finally:
        node.destroy_node()
