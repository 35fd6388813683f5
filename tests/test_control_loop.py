"""ctr_bringup.control_loop: the loop's own messages are handed over in the pass and sent in its
slack; what waits in the slack reaches a recorder at the end."""
import subprocess
import sys
import time

import pytest

from ctr_bringup.composed import Tee
from ctr_bringup.control_loop import (
    DRAIN_BACKLOG,
    DRAIN_MARGIN,
    DRAIN_MARGIN_BEHIND,
    PUBLICATION_MODE,
    ControlLoop,
    slack_margin,
)
from ctr_bringup.parameters import node_parameters, write_parameter_files
from ctr_controller.scenario import load_scenario
from ctr_graph import topics
from ctr_graph.metronome import SlackQueue

pytestmark = pytest.mark.ros

#: More than a writer keeps unsent (topics.PUBLISHER_DEPTH): all of them at once would lose some.
WAITING = 10 * topics.PUBLISHER_DEPTH

#: A reader in a process of its own (in this one, the middleware delivers directly) that keeps
#: every /clock message and prints the seconds of each as one JSON list.
LISTENER = """
import json, sys, time, rclpy
from rclpy.qos import HistoryPolicy
from rosgraph_msgs.msg import Clock
from ctr_bringup.composed import Tee
from ctr_graph import topics
from ctr_graph.metronome import SlackQueue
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


class _Publisher:
    def __init__(self, events):
        self.events = events

    def publish(self, data):
        self.events.append(("sent", data))


def test_a_loop_link_hands_over_in_the_pass_and_sends_in_the_slack():
    """A send costs the pass ~6 us: with ``later`` a Tee hands its message over at once and
    queues the send, which goes out, in order, when the slack drains; without it (the sensing
    composition) the send comes first."""
    events, slack = [], SlackQueue()
    tee = Tee(_Publisher(events), lambda data: events.append(("delivered", data)), slack.add)
    tee.publish(b"tick 1")
    tee.publish(b"tick 2")
    assert events == [("delivered", b"tick 1"), ("delivered", b"tick 2")]
    slack.drain()
    assert events[2:] == [("sent", b"tick 1"), ("sent", b"tick 2")]
    events.clear()
    Tee(_Publisher(events), lambda data: events.append(("delivered", data))).publish(b"x")
    assert events == [("sent", b"x"), ("delivered", b"x")]


def test_the_slack_stops_earlier_while_it_keeps_up_and_later_while_its_outputs_fall_behind():
    """A wide margin before the next tick while the queue keeps up; a narrow one once a backlog
    builds (a slow host), so the outputs catch up before the queue's limit runs them in the
    pass. A host that leaves less slack per tick than the outputs need for a while: the queue
    stays bounded near the backlog, and shrinks once the host is quick again."""
    assert slack_margin(0) == slack_margin(DRAIN_BACKLOG) == DRAIN_MARGIN
    assert slack_margin(DRAIN_BACKLOG + 1) == DRAIN_MARGIN_BEHIND < DRAIN_MARGIN
    period, output, outputs_per_tick = 1e-3, 5e-5, 5     # 250 us of outputs a tick
    waiting, most_waiting = 0, 0
    for tick in range(4000):
        busy = 5.5e-4 if tick < 2000 else 3e-4          # a slow stretch, then a quick host
        waiting += outputs_per_tick
        slack = period - busy - slack_margin(waiting)
        waiting -= min(waiting, max(0, int(slack / output)))
        most_waiting = max(most_waiting, waiting)
        if tick == 1999:
            behind = waiting
    assert abs(behind - DRAIN_BACKLOG) <= 2 * outputs_per_tick      # held near it
    assert most_waiting < SlackQueue.LIMIT / 100 and waiting == 0
    # with the wide margin alone the same stretch would have grown it by a call a tick
    assert (period - 5.5e-4 - DRAIN_MARGIN) / output < outputs_per_tick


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


def test_once_the_loop_ticks_the_nodes_timers_are_called_from_its_slack(tmp_path, monkeypatch):
    """On the executor's thread a timer's call took the GIL and the lock from the spinning
    metronome (~1 ms a call, often across a deadline): once the loop ticks, every timer of the
    three nodes is cancelled there and called on the metronome's thread, between ticks. The
    plant's next contact is solved there too: the passes' steps find it prepared."""
    import threading

    import rclpy
    from rclpy.context import Context

    from ctr_graph import runtime
    from ctr_sim.plant import SimulatedRobot
    from ctr_sim.simulator_node import TIMING_PERIOD, SimulatorNode

    threads, found_prepared = [], []
    publish_timing, plant_step = SimulatorNode._publish_timing, SimulatedRobot.step

    def recorded(self):
        threads.append(threading.current_thread().name)
        publish_timing(self)

    def step(self, setpoint):
        found_prepared.append(self.prepared)
        return plant_step(self, setpoint)

    monkeypatch.setattr(SimulatorNode, "_publish_timing", recorded)
    monkeypatch.setattr(SimulatedRobot, "step", step)
    parameters = node_parameters(load_scenario("case1-soft-a"), "realtime", 3.0, tmp_path,
                                 False, composition="loop")
    parameters["simulator"].update(required_subscriptions=[], required_publishers=[])
    files = write_parameter_files(parameters, tmp_path)
    context = Context()
    rclpy.init(context=context)
    try:
        loop = ControlLoop(context=context, cli_args=["--ros-args", *(
            arg for path in files.values() for arg in ("--params-file", str(path)))])
        simulator, estimator, controller = loop.nodes
        links = (simulator.joint_pub, simulator.pose_pub, estimator.estimate_pub,
                 controller.setpoint_pub)
        assert all(link.later == loop.slack.add for link in links)    # sent in the slack
        spinner = threading.Thread(target=runtime.spin, args=(loop,), daemon=True)
        spinner.start()
        deadline = time.monotonic() + 20.0
        while not loop.timers_adopted and time.monotonic() < deadline:
            time.sleep(0.01)
        timers = [timer for node in loop.nodes for timer in node.timers]
        assert loop.timers_adopted and timers and all(timer.is_canceled() for timer in timers)
        assert sorted(period for _, period, _ in loop.slack.periodic) == \
            pytest.approx(sorted(timer.timer_period_ns * 1e-9 for timer in timers))
        time.sleep(0.2)     # a call the executor had queued before the cancel has run
        adopted_at = len(threads)
        time.sleep(1.0)
        after = threads[adopted_at:]    # close() sends what still waits from this thread
        spinner.join(timeout=10.0)
        assert simulator.done
        loop.close()
    finally:
        context.try_shutdown()
    assert len(after) >= 0.8 / TIMING_PERIOD and set(after) == {"metronome"}, after
    # the first pass comes before any slack; a slow stretch may leave a few unprepared
    assert len(found_prepared) > 1000 and sum(found_prepared) >= 0.95 * len(found_prepared)
