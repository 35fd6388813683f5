"""The estimator and the controller composed in one process: sensing and control without a hop.

On a 2-core machine the real-time loop is bound by the middleware's CPU time: each message a
Python node takes or sends costs ~100 us, and the loop's critical path is three hops (simulator
-> estimator -> controller -> simulator). Composed, the two nodes share one executor and one
set of subscriptions: each joint reading is taken once and handed to the controller, then to
the estimator (tip poses go to the estimator alone), and the estimate the estimator publishes is
handed to the controller directly (it still goes out on ``/ctr/wrench_estimate`` for whoever
listens). The loop is then two hops; every node keeps its own parameters, topics, services and logs.

``ctr_estimator_controller --ros-args --params-file estimator.yaml --params-file controller.yaml``
(``ctr launch --compose`` starts it so).
"""
from __future__ import annotations

from ctr_graph import runtime, topics


class Tee:
    """A publisher whose messages also go to ``deliver`` in this process (after the send)."""

    def __init__(self, publisher, deliver):
        self.publisher, self.deliver = publisher, deliver

    def publish(self, data) -> None:
        self.publisher.publish(data)
        self.deliver(data)

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()


class SensingAndControl:
    """An :class:`EstimatorNode` and a :class:`ControllerNode` wired to each other."""

    NODE_NAME = "estimator+controller"

    def __init__(self, **kwargs):
        from ctr_controller.controller_node import ControllerNode
        from ctr_estimator.estimator_node import EstimatorNode

        self.estimator = EstimatorNode(**kwargs)
        self.controller = ControllerNode(subscribe_inputs=False, context=self.estimator.context,
                                         **{k: v for k, v in kwargs.items() if k != "context"})
        self.nodes = (self.estimator, self.controller)
        self.context = self.estimator.context
        # the controller first: a tick's joint reading must be there when its estimate arrives
        first = {topics.JOINT_STATES: self.controller.on_joints}
        for subscription in self.estimator.subscriptions:
            if subscription.topic_name in first:
                subscription.callback = _both(first[subscription.topic_name],
                                              subscription.callback)
        self.estimator.estimate_pub = Tee(self.estimator.estimate_pub,
                                          self.controller.on_estimate)

    @property
    def done(self) -> bool:
        return any(getattr(node, "done", False) for node in self.nodes)

    @property
    def exit_code(self) -> int:
        return max(getattr(node, "exit_code", 0) for node in self.nodes)

    def close(self) -> None:
        for node in reversed(self.nodes):
            node.close()


def _both(first, second):
    def call(data):
        first(data)
        second(data)
    return call


def main(args=None):
    return runtime.run_node(SensingAndControl, args)


if __name__ == "__main__":
    raise SystemExit(main())
