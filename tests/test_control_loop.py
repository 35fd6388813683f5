"""ctr_bringup.control_loop: what waits in the loop's slack reaches a recorder at the end."""
import subprocess
import sys
import time

import pytest

from ctr_bringup.control_loop import PUBLICATION_MODE, ControlLoop
from ctr_bringup.parameters import node_parameters, write_parameter_files
from ctr_controller.scenario import load_scenario
from ctr_graph import topics

pytestmark = pytest.mark.ros

#: More than a writer keeps unsent (topics.PUBLISHER_DEPTH): all of them at once would lose some.
WAITING = 10 * topics.PUBLISHER_DEPTH

#: A reader in a process of its own (in this one, the middleware delivers directly) that keeps
#: every /clock message and prints the seconds of each as one JSON list.
LISTENER = """
import json, sys, time, rclpy
from rclpy.qos import HistoryPolicy
from rosgraph_msgs.msg import Clock
from ctr_graph import topics
rclpy.init()
node = rclpy.create_node("slack_listener")
qos = topics.stream_qos("realtime")
qos.history, qos.depth = HistoryPolicy.KEEP_LAST, 100000
got = []
node.create_subscription(Clock, topics.CLOCK, lambda msg: got.append(msg.clock.sec), qos)
print("ready", flush=True)
deadline = time.monotonic() + 30.0
while len(got) < int(sys.argv[1]) and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
end = time.monotonic() + 0.5       # and whatever else comes
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print(json.dumps(got), flush=True)
"""


def test_what_waits_in_the_slack_at_the_end_all_goes_out(tmp_path, monkeypatch):
    """A slow stretch can leave up to SlackQueue.limit outputs waiting when the run ends; close
    sends every one of them to a reader in another process before the writers go."""
    import rclpy
    from rclpy.context import Context

    monkeypatch.setenv(*PUBLICATION_MODE)      # the loop's process publishes so (main())
    parameters = node_parameters(load_scenario("case1-soft-a"), "realtime", 1.0, tmp_path,
                                 False, composition="loop")
    parameters["simulator"].update(required_subscriptions=[], required_publishers=[])
    files = write_parameter_files(parameters, tmp_path)
    listener = subprocess.Popen([sys.executable, "-c", LISTENER, str(WAITING)],
                                stdout=subprocess.PIPE, text=True)
    context = Context()
    rclpy.init(context=context)
    try:
        assert listener.stdout.readline().strip() == "ready"
        loop = ControlLoop(context=context, cli_args=["--ros-args", *(
            arg for path in files.values() for arg in ("--params-file", str(path)))])
        simulator = loop.nodes[0]
        deadline = time.monotonic() + 20.0
        while simulator.clock_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert simulator.clock_pub.get_subscription_count() == 1
        time.sleep(0.5)     # matched both ways
        for second in range(WAITING):
            loop.slack.add(simulator.clock_pub.publish, simulator.clock_wire.pack(second, 0))
        loop.close()
        received, _ = listener.communicate(timeout=60)
    finally:
        listener.kill()
        context.try_shutdown()
    assert [int(v) for v in received.strip()[1:-1].split(",")] == list(range(WAITING))
