"""The loop composed in one process: simulator, estimator and controller, one real-time pass.

See ``ctr_bringup.composed`` (``loop``). ``ctr_control_loop --ros-args --params-file
simulator.yaml --params-file estimator.yaml --params-file controller.yaml`` (``ctr launch
--compose loop`` starts it so).
"""
from __future__ import annotations

import os
import time

from ctr_graph import runtime, topics
from ctr_graph.errors import GraphInputError
from ctr_graph.metronome import SlackQueue

from .composed import Composition, Tee, both


class ControlLoop(Composition):
    """A :class:`SimulatorNode`, an :class:`EstimatorNode` and a :class:`ControllerNode` wired
    into one real-time pass per tick.

    The simulator's metronome thread runs the pass holding the simulator's lock. The other
    callbacks (references, services, parameters, timers) run on the executor thread; the
    estimator's and the controller's are wrapped to take the same lock, as the simulator's own
    that touch the plant do, so no callback sees a node in the middle of a tick.

    From the first tick on, the nodes' timers run in the slack too (:meth:`_adopt_timers`).
    In the slack after each tick the plant first solves the next tick's contact toward the
    setpoint this pass answered (``SimulatedRobot.prepare``: the pass then only samples it, as
    hardware that moved between ticks; ~60 us in case 1, ~80 us in case 2). Then the estimator
    builds a moving q3's next PRB length cell when the build fits before the next tick
    (``EstimatorNode.prefetch``: a cell left for a tick costs its pass ~0.2 ms). Then what the
    loop does not wait for (the truth, the controller's status and log, the streams for tools,
    the tube shape, and the loop's own messages on their topics, handed over in the pass),
    queued (:class:`~ctr_graph.metronome.SlackQueue`), goes out until the next tick.
    """

    NODE_NAME = "simulator+estimator+controller"

    def __init__(self, **kwargs):
        from ctr_controller.controller_node import ControllerNode
        from ctr_estimator.estimator_node import EstimatorNode
        from ctr_sim.simulator_node import SimulatorNode

        simulator = SimulatorNode(subscribe_inputs=False, **kwargs)
        if simulator.mode != "realtime":
            simulator.destroy_node()
            raise GraphInputError(
                "mode: the composed loop runs in real time only (lockstep: --compose sensing "
                "or separate nodes)")
        rest = dict({k: v for k, v in kwargs.items() if k != "context"},
                    context=simulator.context, subscribe_inputs=False)
        estimator = EstimatorNode(**rest)
        controller = ControllerNode(**rest)
        super().__init__((simulator, estimator, controller))
        for node in (estimator, controller):
            for entity in (*node.subscriptions, *node.timers, *node.services):
                entity.callback = _locked(simulator.lock, entity.callback)
        self.slack = SlackQueue()
        # the controller first: a tick's joint reading must be there when its estimate arrives;
        # the sends (~6 us each) wait for the slack: nobody on the topics is in the pass
        later = self.slack.add
        simulator.joint_pub = Tee(simulator.joint_pub,
                                  both(controller.on_joints, estimator.on_joints), later)
        simulator.pose_pub = Tee(simulator.pose_pub, estimator.on_pose, later)
        estimator.estimate_pub = Tee(estimator.estimate_pub, controller.on_estimate, later)
        controller.setpoint_pub = Tee(controller.setpoint_pub, simulator.on_setpoint, later)
        self.timers_adopted = False
        for node in self.nodes:
            node.after_tick = self.slack.add
        simulator.idle = self._between_ticks

    def _adopt_timers(self):
        """From the first tick on the nodes' timers (diagnostics, the watch for another run's
        publishers, the loop timing) run in the slack: on the executor's thread each call took
        the GIL and the lock from the spinning metronome for ~1 ms of wall time (its own
        ~0.2-0.4 ms, and the GIL's switch interval), often across a deadline."""
        for node in self.nodes:
            for timer in node.timers:
                if not timer.is_canceled():
                    timer.cancel()
                    self.slack.every(timer.timer_period_ns * 1e-9, timer.callback)
        self.timers_adopted = True

    def _between_ticks(self, deadline):
        if not self.timers_adopted:
            self._adopt_timers()
        simulator, estimator = self.nodes[:2]
        if not (simulator.done or simulator.plant.prepared):
            simulator.plant.prepare(simulator.setpoint)     # this pass answered: the next contact
        until = deadline - slack_margin(len(self.slack.calls))
        estimator.prefetch(until)
        self.slack.drain(until)

    def close(self) -> None:
        """Stop the ticks, send what waits in the slack, then close the nodes."""
        simulator = self.nodes[0]
        with simulator.lock:
            simulator.done = True
            if simulator.metronome is not None:
                simulator.metronome.stopped = True
            self.slack.periodic.clear()     # what waits goes out; the timers start no more
            # in slices: the middleware's own thread sends them, and a writer keeps only the
            # last topics.PUBLISHER_DEPTH it has not sent (a call sends one message a topic)
            while self.slack.calls:
                self.slack.drain(most=topics.PUBLISHER_DEPTH // 2)
                time.sleep(CLOSE_PAUSE)
        super().close()


#: s before a deadline at which the slack's queue stops while it keeps up: its longest call, the
#: tube shape, takes ~0.3 ms, longer when the host runs slowly. With 0.1 ms, 11 in-turn pairs of
#: 20 s runs missed 35 cycles (15 behind the slack) against 7 (3) with 0.3 ms.
DRAIN_MARGIN = 3e-4
#: ... and while more than DRAIN_BACKLOG calls wait (~10 ticks of outputs): a host slow enough
#: leaves less slack a tick than the outputs need, and the wide margin would let them grow to the
#: queue's limit, past which each one runs in the pass (likely what made a bench run whose
#: baseline was 1.5x the others' miss 440; the queue was not watched in it).
DRAIN_MARGIN_BEHIND = 1e-4
DRAIN_BACKLOG = 50


def slack_margin(waiting: int) -> float:
    """s before the next tick at which the slack stops, with ``waiting`` calls in its queue."""
    return DRAIN_MARGIN if waiting <= DRAIN_BACKLOG else DRAIN_MARGIN_BEHIND


#: s for the middleware's sender thread after each slice of what the slack held at the end.
CLOSE_PAUSE = 5e-3


def _locked(lock, callback):
    def call(*args):
        with lock:
            return callback(*args)
    return call


#: The middleware sends the loop's messages from a thread of its own (Fast DDS asynchronous
#: publication), so a publish on the real-time thread only hands its message over.
PUBLICATION_MODE = ("RMW_FASTRTPS_PUBLICATION_MODE", "ASYNCHRONOUS")


def main(args=None):
    os.environ.setdefault(*PUBLICATION_MODE)   # before the middleware starts; a user's wins
    return runtime.run_node(ControlLoop, args)


if __name__ == "__main__":
    raise SystemExit(main())
