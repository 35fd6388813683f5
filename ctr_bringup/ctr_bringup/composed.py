"""Loop nodes composed in one process: the hand-over between them by call, not by a hop.

On this 2-core machine a Python node pays ~100-150 us of CPU for each message it takes (the
middleware's receive thread and the wake-up of the executor), and the loop's critical path is
three hops (simulator -> estimator -> controller -> simulator). Composed, nodes share a process
and each in-process input (``ctr_graph.topics.COMPOSED_INPUTS``) is handed over by call, right
after it went out on its topic for whoever else listens. Every node keeps its own parameters,
topics, services and logs.

``sensing`` (:class:`SensingAndControl`, ``ctr launch --compose``): the estimator and the
controller. Each joint reading is taken once and handed to the controller, then to the estimator
(tip poses go to the estimator alone); the estimate goes to the controller. Two hops remain.

``loop`` (``ctr_bringup.control_loop.ControlLoop``, ``ctr launch --compose loop``): all
three, as ros2_control runs hardware and controllers: the simulator's metronome thread measures,
estimates, controls and applies the setpoint in one pass, with no middleware on the critical
path. Real time only.

``ctr_estimator_controller --ros-args --params-file estimator.yaml --params-file controller.yaml``
and ``ctr_control_loop`` with the three files (``ctr launch`` starts them so).
"""
from __future__ import annotations

from ctr_graph import runtime, topics


class Tee:
    """A publisher whose messages also go to ``deliver`` in this process: after the send, or
    with ``later`` (a composed loop's slack, ``SlackQueue.add``) before it, the send queued to
    ``later(publish, message)`` so that it waits for the slack."""

    def __init__(self, publisher, deliver, later=None):
        self.publisher, self.deliver, self.later = publisher, deliver, later

    def publish(self, data) -> None:
        if self.later is None:
            self.publisher.publish(data)
            self.deliver(data)
        else:
            self.deliver(data)
            self.later(self.publisher.publish, data)

    def __getattr__(self, name):
        return getattr(self.publisher, name)


class Composition:
    """Nodes in one process, spun by one executor (``ctr_graph.runtime.spin``: ``nodes``)."""

    def __init__(self, nodes):
        self.nodes = tuple(nodes)
        self.context = self.nodes[0].context

    @property
    def done(self) -> bool:
        return any(getattr(node, "done", False) for node in self.nodes)

    @property
    def exit_code(self) -> int:
        return max(getattr(node, "exit_code", 0) for node in self.nodes)

    def close(self) -> None:
        for node in reversed(self.nodes):
            node.close()


def both(first, second):
    """One callback that calls ``first``, then ``second``."""
    def call(data):
        first(data)
        second(data)
    return call


class SensingAndControl(Composition):
    """An :class:`EstimatorNode` and a :class:`ControllerNode` wired to each other."""

    NODE_NAME = "estimator+controller"

    def __init__(self, **kwargs):
        from ctr_controller.controller_node import ControllerNode
        from ctr_estimator.estimator_node import EstimatorNode

        estimator = EstimatorNode(**kwargs)
        controller = ControllerNode(subscribe_inputs=False, context=estimator.context,
                                    **{k: v for k, v in kwargs.items() if k != "context"})
        super().__init__((estimator, controller))
        # the controller first: a tick's joint reading must be there when its estimate arrives
        first = {topics.JOINT_STATES: controller.on_joints}
        for subscription in estimator.subscriptions:
            if subscription.topic_name in first:
                subscription.callback = both(first[subscription.topic_name],
                                              subscription.callback)
        estimator.estimate_pub = Tee(estimator.estimate_pub, controller.on_estimate)


def main(args=None):
    return runtime.run_node(SensingAndControl, args)


if __name__ == "__main__":
    raise SystemExit(main())
