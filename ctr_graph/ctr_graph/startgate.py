"""The start gate of a run: the first tick goes out only when the graph's links are matched."""
from __future__ import annotations

from . import topics
from .errors import GraphInputError


def parse_requirements(entries, name: str) -> list:
    """``["topic=count", ...]`` (a node parameter called ``name``) as ``[(topic, count)]``."""
    parsed = []
    for entry in entries:
        topic, _, count = entry.partition("=")
        if not topic.startswith("/") or not count.isdigit():
            raise GraphInputError(f"parameter {name}: expected entries 'topic=count' with an "
                                  f"absolute topic and an integer count, got {entry!r}")
        parsed.append((topic, int(count)))
    return parsed


class StartGate:
    """Required subscription and publisher counts per topic, checked against the graph.

    ``own_publishers`` / ``own_subscriptions`` map topics to the node's own endpoints, which know
    exactly what matched them; other topics are counted from the graph. ``isolated`` (a node of
    a run, ``ctr_graph.topics.run_namespace``): only endpoints of the node's own run and tools
    outside ``/ctr`` count, and the gate stays shut while a node of another run publishes on a
    required topic.
    """

    def __init__(self, node, subscriptions, publishers, own_publishers=None,
                 own_subscriptions=None, isolated=False):
        self.node = node
        self.isolated = isolated
        self.subscriptions = parse_requirements(subscriptions, "required_subscriptions")
        self.publishers = parse_requirements(publishers, "required_publishers")
        self.own_publishers = own_publishers or {}
        self.own_subscriptions = own_subscriptions or {}

    def __len__(self) -> int:
        return len(self.subscriptions) + len(self.publishers)

    def waits_for(self, topic: str) -> bool:
        """True when ``topic`` must have a publisher before the run starts."""
        return any(required == topic for required, _ in self.publishers)

    def _count(self, infos) -> int:
        """Endpoints of this run or of a tool; one whose node is not named yet is neither."""
        own = self.node.get_namespace()
        return sum(info.node_name != topics.UNKNOWN_NODE and
                   not topics.is_foreign(info.node_namespace, own) for info in infos)

    def foreign(self, topic: str) -> list:
        """Nodes of another run that publish on ``topic``."""
        own = self.node.get_namespace()
        return [f"{info.node_namespace}/{info.node_name}"
                for info in self.node.get_publishers_info_by_topic(topic)
                if topics.is_foreign(info.node_namespace, own)]

    def missing(self) -> list:
        """What is not matched yet, one text per topic (empty: open)."""
        if self.isolated:
            return self._missing_isolated()
        missing = []
        for topic, count in self.subscriptions:
            own = self.own_publishers.get(topic)
            have = own.get_subscription_count() if own is not None else \
                self.node.count_subscribers(topic)
            if have < count:
                missing.append(f"{topic} subscriptions {have}/{count}")
        for topic, count in self.publishers:
            own = self.own_subscriptions.get(topic)
            have = own.get_publisher_count() if own is not None else \
                self.node.count_publishers(topic)
            if have < count:
                missing.append(f"{topic} publishers {have}/{count}")
        return missing

    def _missing_isolated(self) -> list:
        missing = []
        for topic, count in self.subscriptions:
            have = self._count(self.node.get_subscriptions_info_by_topic(topic))
            if have < count:
                missing.append(f"{topic} subscriptions {have}/{count} of this run")
        for topic, count in self.publishers:
            have = self._count(self.node.get_publishers_info_by_topic(topic))
            if have < count:
                missing.append(f"{topic} publishers {have}/{count} of this run")
            strangers = self.foreign(topic)
            if strangers:
                missing.append(f"{topic} also published by another run: {', '.join(strangers)}")
        return missing
