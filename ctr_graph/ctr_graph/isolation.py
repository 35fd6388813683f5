"""A run's nodes act on their own run's messages only (``ctr_graph.topics.run_namespace``).

Joint readings and setpoints carry the run id (``ctr_graph.wire.joint_state_layout``) and are
refused from another run message by message. Poses and estimates carry none, so
:class:`ForeignWatch` looks at who publishes a node's inputs: while a node of another run
publishes on one, the node ignores that input (its callbacks ask :attr:`ForeignWatch.blocked`)
and says so once per topic.
"""
from __future__ import annotations

from . import topics

#: s between two looks at the publishers of the inputs (graph queries, not per message).
WATCH_PERIOD = 0.2


class ForeignWatch:
    """Watches ``inputs`` of ``node`` for publishers of another run; inert outside a run."""

    def __init__(self, node, inputs):
        self.node = node
        self.inputs = tuple(inputs)
        self.namespace = node.get_namespace()
        self.blocked = frozenset()
        self.warned = set()
        self.active = bool(topics.run_of(self.namespace))
        if self.active:
            node.create_timer(WATCH_PERIOD, self.check)

    def check(self) -> frozenset:
        blocked = set()
        for topic in self.inputs:
            strangers = [f"{info.node_namespace.rstrip('/')}/{info.node_name}"
                         for info in self.node.get_publishers_info_by_topic(topic)
                         if topics.is_foreign(info.node_namespace, self.namespace)]
            if strangers:
                blocked.add(topic)
                if topic not in self.warned:
                    self.warned.add(topic)
                    self.node.get_logger().warning(
                        f"{topic} is also published by another run ({', '.join(strangers)}): "
                        "ignoring that input while they are there")
        self.blocked = frozenset(blocked)
        return self.blocked
