"""The simulator's start gate counts its own run only and stays shut while another run publishes
the setpoints it waits for (ctr_graph.startgate)."""
import pytest
from sensor_msgs.msg import JointState

from ctr_graph import topics
from ctr_graph.startgate import StartGate

pytestmark = pytest.mark.ros


def test_gate_counts_its_own_run_and_refuses_another(rclpy_context, make_node, spin_until):
    from rclpy.executors import SingleThreadedExecutor

    own = make_node("simulator", namespace=topics.run_namespace("a1"))
    other = make_node("controller", namespace=topics.run_namespace("b2"))
    mine = make_node("controller", namespace=topics.run_namespace("a1"))
    gate = StartGate(own, [], [f"{topics.JOINT_SETPOINT}=1"], isolated=True)
    executor = SingleThreadedExecutor(context=rclpy_context)
    for node in (own, other, mine):
        executor.add_node(node)
    foreign = other.create_publisher(JointState, topics.JOINT_SETPOINT, 10)
    assert spin_until(executor, lambda: any("another run" in m for m in gate.missing()),
                      timeout=10)
    assert f"{topics.JOINT_SETPOINT} publishers 0/1 of this run" in gate.missing()
    mine.create_publisher(JointState, topics.JOINT_SETPOINT, 10)
    assert spin_until(executor, lambda: gate.missing() == [
        f"{topics.JOINT_SETPOINT} also published by another run: /ctr/run_b2/controller"],
        timeout=10)
    other.destroy_publisher(foreign)
    assert spin_until(executor, lambda: gate.missing() == [], timeout=10)


def test_an_endpoint_whose_node_is_not_named_yet_does_not_open_the_gate():
    """rmw sees an endpoint before its participant names the node (_NODE_NAME_UNKNOWN_, in no
    namespace): it might be another run's, so it counts for neither side until it is named."""
    from types import SimpleNamespace

    endpoint = SimpleNamespace(node_name="_NODE_NAME_UNKNOWN_",
                               node_namespace="_NODE_NAMESPACE_UNKNOWN_")
    node = SimpleNamespace(get_namespace=lambda: topics.run_namespace("a1"),
                           get_publishers_info_by_topic=lambda topic: [endpoint])
    gate = StartGate(node, [], [f"{topics.JOINT_SETPOINT}=1"], isolated=True)
    assert gate.missing() == [f"{topics.JOINT_SETPOINT} publishers 0/1 of this run"]
    endpoint.node_name, endpoint.node_namespace = "controller", topics.run_namespace("a1")
    assert gate.missing() == []
