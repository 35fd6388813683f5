"""The controller node in-process: its setpoints are HybridController's, it never listens to the
truth, it holds on stale data and resumes, and it takes reference overrides and architecture
switches."""

import dataclasses
import math

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from ctr_bringup.inprocess import parameter_overrides
from ctr_bringup.launcher import node_parameters
from ctr_controller.controller_node import ControllerNode
from ctr_controller.scenario import load_scenario
from ctr_graph import topics, wire
from ctr_graph.errors import GraphInputError
from ctr_interfaces.msg import ControllerStatus, TaskReference, WrenchEstimate
from ctr_interfaces.srv import SetArchitecture, SetReference
from ctr_sim.robot import world_to_base
from ctr_sim.validate import InputError

pytestmark = pytest.mark.ros

SCENARIO = load_scenario("case1-soft-a")


class Feed:
    """Plays the simulator and the estimator for the controller node, tick by tick."""

    def __init__(self, make_node, mode):
        self.node = make_node("controller_probe")
        qos = topics.stream_qos(mode)
        self.joints_pub = self.node.create_publisher(JointState, topics.JOINT_STATES, qos)
        self.estimate_pub = self.node.create_publisher(WrenchEstimate, topics.WRENCH_ESTIMATE,
                                                       qos)
        self.reference_pub = self.node.create_publisher(TaskReference, topics.REFERENCE,
                                                        topics.command_qos())
        self.setpoints, self.statuses = [], []
        self.node.create_subscription(JointState, topics.JOINT_SETPOINT, self.setpoints.append,
                                      qos)
        self.node.create_subscription(ControllerStatus, topics.CONTROLLER_STATUS,
                                      self.statuses.append, qos)
        self.set_reference = self.node.create_client(SetReference, topics.SET_REFERENCE)
        self.set_architecture = self.node.create_client(SetArchitecture,
                                                        topics.SET_ARCHITECTURE)
        self.plant = SCENARIO.make_plant()
        self.estimator = SCENARIO.make_estimator()
        self.readings = {}      # stamp ns -> the joints published then

    def publish_joints(self, time, joints):
        self.readings[round(time * 1e9)] = [float(v) for v in joints]
        msg = JointState(name=list(topics.JOINT_NAMES), position=[float(v) for v in joints])
        wire.to_stamp(time, msg.header.stamp)
        self.joints_pub.publish(msg)

    def publish_measurement(self, state, with_estimate=True):
        """The plant state's joints and the estimate of its tracked pose; returns the estimate."""
        self.publish_joints(state.time, state.joints)
        return self.publish_estimate(state, publish=with_estimate)

    def publish_estimate(self, state, publish=True):
        """The estimate of the plant state's tracked pose (its joints published before)."""
        estimate = self.estimator.estimate(world_to_base(state.joints, state.tracked_tip),
                                           state.joints[2])
        if publish:
            msg = WrenchEstimate(method=estimate.method, iterations=estimate.iterations)
            msg.q1, msg.q2, msg.q3 = self.readings[round(state.tracked_time * 1e9)]
            msg.header.frame_id = "tube_base"
            wire.to_stamp(state.tracked_time, msg.header.stamp)
            msg.force_x, msg.force_y, msg.torque_z = (float(v) for v in estimate.wrench)
            msg.stiffness = [float(v) for v in estimate.stiffness.ravel()]
            msg.dx, msg.dy, msg.dtheta = (float(v) for v in estimate.deflection)
            wire.to_stamp(state.time, msg.tick)      # the tick this estimate answers
            msg.fresh = bool(state.tracked_fresh)
            msg.tip_x, msg.tip_y, msg.tip_theta = (float(v) for v in state.tracked_tip)
            msg.covariance = [float(v) for v in estimate.covariance.ravel()]
            msg.force_sigma = estimate.normal_force_sigma(float(state.joints[1]))
            msg.force_bound = -1.0
            self.estimate_pub.publish(msg)
        return estimate


@pytest.fixture
def setup(tmp_path, rclpy_context, make_node, spin_until, request):
    from rclpy.executors import SingleThreadedExecutor

    mode = getattr(request, "param", "lockstep")
    values = node_parameters(SCENARIO, mode, 1.0, tmp_path, False)["controller"]
    values["stale_timeout"] = 0.02
    node = ControllerNode(context=rclpy_context, parameter_overrides=parameter_overrides(values))
    feed = Feed(make_node, mode)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    executor.add_node(feed.node)
    assert spin_until(executor, lambda: feed.estimate_pub.get_subscription_count() > 0 and
                      feed.joints_pub.get_subscription_count() > 0 and
                      feed.node.count_publishers(topics.JOINT_SETPOINT) > 0, timeout=20)
    yield node, feed, executor
    executor.shutdown()
    node.close()


def test_setpoints_are_the_hybrid_controllers(setup, spin_until):
    node, feed, executor = setup
    reference = SCENARIO.make_controller(SCENARIO.make_estimator())
    state = feed.plant.state
    for k in range(150):                            # through first contact (~0.12 s)
        estimate = feed.publish_measurement(state)
        assert spin_until(executor, lambda: len(feed.setpoints) > k, timeout=10), k
        expected = reference.step(state.time, state.joints, state.tracked_tip,
                                  estimate=estimate, tracked_time=state.tracked_time)
        got = feed.setpoints[k]
        assert wire.from_stamp(got.header.stamp) == pytest.approx(state.time, abs=1e-9)
        assert list(got.name) == ["q1", "q2", "q3"]
        assert list(got.position) == pytest.approx(expected.setpoint.tolist(), rel=1e-9,
                                                   abs=1e-15), k
        state = feed.plant.step(np.array(got.position))
    assert spin_until(executor, lambda: len(feed.statuses) == 150, timeout=10)
    last = feed.statuses[-1]
    assert last.phase == "contact" and last.in_contact and not last.stale_input
    assert last.desired_force == pytest.approx(expected.desired_force, rel=1e-9)
    assert last.estimated_force == pytest.approx(expected.estimated_force, rel=1e-9)
    assert last.desired_position == pytest.approx(expected.desired_position, rel=1e-12)
    assert last.architecture == "hybrid" and last.working_mode == "case1"
    assert last.step == 150 and last.missed_cycles == 0
    assert [s.phase for s in feed.statuses[:5]] == ["approach"] * 5


def test_a_controller_one_tick_behind_answers_every_tick(setup, spin_until):
    """Each estimate comes after the next tick's joint reading (a stalled or slow controller):
    every tick is still answered, late, with its own joints, and nothing is held."""
    node, feed, executor = setup
    state = feed.plant.state
    feed.publish_joints(state.time, state.joints)
    assert spin_until(executor, lambda: node.started, timeout=10)
    setpoint = np.array(state.joints)
    for k in range(30):
        following = feed.plant.step(setpoint)          # the servos follow the newest setpoint
        feed.publish_joints(following.time, following.joints)
        assert spin_until(executor, lambda: node.joints[0] == pytest.approx(following.time),
                          timeout=10), k
        feed.publish_estimate(state)
        assert spin_until(executor, lambda: len(feed.setpoints) > k, timeout=10), k
        assert wire.from_stamp(feed.setpoints[k].header.stamp) == pytest.approx(state.time)
        setpoint, state = np.array(feed.setpoints[k].position), following
    assert spin_until(executor, lambda: len(feed.statuses) == 30, timeout=10)
    assert not any(s.stale_input for s in feed.statuses) and node.counts["holds"] == 0


def test_never_listens_to_the_truth(setup):
    node, _, _ = setup
    listened = {sub.topic_name for sub in node.subscriptions}
    assert listened.isdisjoint(topics.EVALUATION_ONLY)
    assert {topics.WRENCH_ESTIMATE, topics.JOINT_STATES,
            topics.REFERENCE} <= listened


@pytest.mark.parametrize("setup", ["realtime"], indirect=True)
@pytest.mark.parametrize("lost", ["estimator", "tracker"])
def test_stale_data_holds_then_resumes(setup, spin_until, lost):
    node, feed, executor = setup
    state = feed.plant.state
    for k in range(20):
        feed.publish_measurement(state)
        assert spin_until(executor, lambda: len(feed.setpoints) > k, timeout=10)
        state = feed.plant.step(np.array(feed.setpoints[-1].position))
    # joint readings keep coming; no estimate comes (the estimator is lost), or estimates of the
    # last pose the tracker delivered (it is lost: the estimator re-reads that pose)
    frozen = state
    start = len(feed.setpoints)
    for k in range(40):
        if lost == "estimator":
            feed.publish_measurement(state, with_estimate=False)
        else:
            feed.publish_measurement(dataclasses.replace(
                state, tracked_tip=frozen.tracked_tip, tracked_time=frozen.tracked_time,
                tracked_fresh=False))
        spin_until(executor, lambda: False, timeout=0.005)
        state = feed.plant.step(np.array(feed.setpoints[-1].position))
    assert spin_until(executor, lambda: node.holding, timeout=10)
    holds = [s for s in feed.statuses[start:] if s.stale_input]
    assert holds and all(s.phase == "hold" and "stale_input" in s.active_limits for s in holds)
    first_hold = next(s for s in feed.statuses[start:] if s.stale_input).header.stamp
    hold_time = wire.from_stamp(first_hold)
    if lost == "estimator":     # no estimate, no step: the hold begins where the loss did
        assert hold_time == pytest.approx(wire.from_stamp(feed.setpoints[start].header.stamp))
    # the hold sends the joints as read, so the servos stop there: no motion from then on
    during = [list(s.position) for s in feed.setpoints
              if wire.from_stamp(s.header.stamp) >= hold_time]
    assert len(during) > 10 and all(p == during[0] for p in during)
    assert during[0] == pytest.approx(feed.readings[wire.stamp_ns(first_hold.sec,
                                                                  first_hold.nanosec)],
                                      abs=1e-15)
    if lost == "tracker":   # steps ran up to the hold: the servos had not reached the last one
        before = [list(s.position) for s in feed.setpoints
                  if wire.from_stamp(s.header.stamp) < hold_time][-1]
        assert during[0] != pytest.approx(before, abs=1e-12)
    # data returns: the loop resumes
    before = node.counts["steps"]
    for k in range(5):
        feed.publish_measurement(state)
        assert spin_until(executor, lambda: node.counts["steps"] > before + k, timeout=10)
        state = feed.plant.step(np.array(feed.setpoints[-1].position))
    assert not node.holding and not feed.statuses[-1].stale_input
    assert feed.statuses[-1].phase in ("approach", "contact")


def _call(client, request, executor, spin_until):
    assert client.wait_for_service(timeout_sec=10)
    future = client.call_async(request)
    assert spin_until(executor, future.done, timeout=10)
    return future.result()


def _step(feed, executor, spin_until, state):
    count = len(feed.statuses)
    feed.publish_measurement(state)
    assert spin_until(executor, lambda: len(feed.statuses) > count, timeout=10)
    return feed.statuses[-1], feed.plant.step(np.array(feed.setpoints[-1].position))


def test_reference_overrides_and_architecture(setup, spin_until):
    node, feed, executor = setup
    state = feed.plant.state
    status, state = _step(feed, executor, spin_until, state)
    scenario_position = status.desired_position
    # force only (no frame): the position stays the scenario's
    feed.reference_pub.publish(TaskReference(desired_force=0.004))
    assert spin_until(executor, lambda: node.counts["references"] == 1, timeout=10)
    status, state = _step(feed, executor, spin_until, state)
    assert status.desired_force == 0.004 and status.desired_position == scenario_position
    # with the world frame the position counts too
    reference = TaskReference(desired_force=0.002, desired_position=scenario_position + 5e-5)
    reference.header.frame_id = "world"
    result = _call(feed.set_reference, SetReference.Request(reference=reference), executor,
                   spin_until)
    assert result.accepted, result.message
    status, state = _step(feed, executor, spin_until, state)
    assert (status.desired_force, status.desired_position) == (0.002,
                                                               scenario_position + 5e-5)
    # refused: above the force ceiling, negative, a frame that is not the world
    for bad, field in ((TaskReference(desired_force=0.01), "force ceiling"),
                       (TaskReference(desired_force=-1e-3), "desired_force"),
                       (TaskReference(desired_force=1e-3, desired_force_rate=math.inf),
                        "desired_force_rate")):
        result = _call(feed.set_reference, SetReference.Request(reference=bad), executor,
                       spin_until)
        assert not result.accepted and field in result.message
    low, high = node.controller.reachable_y()     # the free tip's Y over the joint limits
    outside = TaskReference(desired_force=1e-3, desired_position=high + 1e-3)
    outside.header.frame_id = "world"
    result = _call(feed.set_reference, SetReference.Request(reference=outside), executor,
                   spin_until)
    assert not result.accepted and "reachable workspace" in result.message
    other = TaskReference(desired_force=1e-3)
    other.header.frame_id = "tube_base"
    result = _call(feed.set_reference, SetReference.Request(reference=other), executor,
                   spin_until)
    assert not result.accepted and "frame_id" in result.message
    status, state = _step(feed, executor, spin_until, state)
    assert status.desired_force == 0.002           # the refused ones changed nothing
    # NaN force and no frame: back to the scenario
    feed.reference_pub.publish(TaskReference(desired_force=math.nan))
    assert spin_until(executor, lambda: node.counts["references"] == 3, timeout=10)
    status, state = _step(feed, executor, spin_until, state)
    assert status.desired_force == SCENARIO.reference(0.0).desired_force
    assert status.desired_position == scenario_position
    # architecture switch
    result = _call(feed.set_architecture, SetArchitecture.Request(architecture="parallel"),
                   executor, spin_until)
    assert result.accepted
    status, state = _step(feed, executor, spin_until, state)
    assert status.architecture == "parallel"
    result = _call(feed.set_architecture, SetArchitecture.Request(architecture="nonsense"),
                   executor, spin_until)
    assert not result.accepted and "nonsense" in result.message


def test_bad_parameters_name_the_field(tmp_path, rclpy_context):
    values = node_parameters(SCENARIO, "lockstep", 1.0, tmp_path, False)["controller"]
    for change, field in (({"scenario": ""}, "scenario"),
                          ({"scenario": "no-such-scenario"}, "scenario"),
                          ({"stale_timeout": 0.0}, "stale_timeout")):
        with pytest.raises((InputError, GraphInputError), match=field):
            ControllerNode(context=rclpy_context,
                           parameter_overrides=parameter_overrides({**values, **change}))


@pytest.mark.parametrize("setup", ["realtime"], indirect=True)
def test_a_repeated_tick_gets_the_same_answer(setup, spin_until):
    """The simulator repeats tick 0 at start-up until it is answered: no second step."""
    node, feed, executor = setup
    state = feed.plant.state
    for repeat in range(3):
        feed.publish_measurement(state)
        assert spin_until(executor, lambda: len(feed.setpoints) > repeat, timeout=10)
    assert node.counts["steps"] == 1
    assert [list(s.position) for s in feed.setpoints] == [list(feed.setpoints[0].position)] * 3
    state = feed.plant.step(np.array(feed.setpoints[0].position))
    feed.publish_measurement(state)                 # the next tick is a new step
    assert spin_until(executor, lambda: node.counts["steps"] == 2, timeout=10)


@pytest.mark.parametrize("setup", ["realtime"], indirect=True)
def test_a_delayed_joint_reading_is_never_paired_with_another_ticks_estimate(setup, spin_until):
    """The race of a busy machine: tick T+1's joints arrive before tick T's pose and estimate.
    Tick T's estimate answers tick T (late), never T+1; T+1 is answered once, with its own
    inputs."""
    node, feed, executor = setup
    reference = SCENARIO.make_controller(SCENARIO.make_estimator())
    state = feed.plant.state
    for k in range(3):                               # a few ordinary ticks first
        estimate = feed.publish_measurement(state)
        assert spin_until(executor, lambda: len(feed.setpoints) > k, timeout=10)
        reference.step(state.time, state.joints, state.tracked_tip, estimate=estimate,
                       tracked_time=state.tracked_time)
        state = feed.plant.step(np.array(feed.setpoints[-1].position))
    late, state_next = state, feed.plant.step(np.array(feed.setpoints[-1].position))
    feed.publish_joints(state_next.time, state_next.joints)          # T+1's joints first
    spin_until(executor, lambda: False, timeout=0.2)
    estimate = feed.publish_measurement(late, with_estimate=True)   # then T's, late
    assert spin_until(executor, lambda: len(feed.setpoints) == 4, timeout=10)
    spin_until(executor, lambda: False, timeout=0.3)
    assert len(feed.setpoints) == 4, "tick T's estimate answered another tick"
    assert wire.from_stamp(feed.setpoints[-1].header.stamp) == pytest.approx(late.time,
                                                                              abs=1e-9)
    reference.step(late.time, late.joints, late.tracked_tip, estimate=estimate,
                   tracked_time=late.tracked_time)
    estimate = feed.publish_measurement(state_next)                  # T+1's own estimate
    assert spin_until(executor, lambda: len(feed.setpoints) == 5, timeout=10)
    spin_until(executor, lambda: False, timeout=0.2)
    stamps = [wire.from_stamp(s.header.stamp) for s in feed.setpoints]
    assert stamps[-1] == pytest.approx(state_next.time, abs=1e-9)
    assert len(set(stamps)) == len(stamps) == 5                      # each tick answered once
    expected = reference.step(state_next.time, state_next.joints, state_next.tracked_tip,
                              estimate=estimate, tracked_time=state_next.tracked_time)
    assert list(feed.setpoints[-1].position) == pytest.approx(expected.setpoint.tolist(),
                                                              rel=1e-9, abs=1e-15)


def test_every_limit_a_tick_can_report_is_named_in_the_status_log(tmp_path):
    """The status log stores each of the controller's limits and hold reasons by its own name,
    none as ``other``."""
    from ctr_controller import controller_node
    from ctr_controller.steps import ACTIVE_LIMITS
    from ctr_graph import rowlog

    controller = SCENARIO.make_controller(SCENARIO.make_estimator())
    names = {"phase": controller_node.PHASES, "limits": controller_node.LIMITS,
             "architecture": ("hybrid",)}
    log = rowlog.RowLog(rowlog.STATUS_LOG, tmp_path / "status.log", names)
    for k, reason in enumerate(ACTIVE_LIMITS):
        log.add(stamp_ns=k, desired_force=0.0, estimated_force=0.0, commanded_force=0.0,
                desired_position=0.0, phase="hold", limits=[reason], ke_estimate=0.0,
                architecture="hybrid", force_sigma=0.0, force_bound=0.0, mismatch=False)
    log.add(stamp_ns=len(ACTIVE_LIMITS), desired_force=0.0, estimated_force=0.0,
            commanded_force=0.0, desired_position=0.0, phase="hold",
            limits=controller.hold("unpaired").active_limits, ke_estimate=0.0,
            architecture="hybrid", force_sigma=0.0, force_bound=0.0, mismatch=False)
    log.close()
    read = rowlog.read_row_log(tmp_path / "status.log")["limits"]
    assert [tuple(limits) for limits in read] == [(r,) for r in ACTIVE_LIMITS] + [("unpaired",)]
    with pytest.raises(ValueError, match=r"reason: expected one of tip_speed, .*, got 'nap'"):
        controller.hold("nap")
