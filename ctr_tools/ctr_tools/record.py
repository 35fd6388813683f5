"""``ctr bag record``: a running graph's topics into a rosbag2 directory (MCAP), nothing re-encoded.

:class:`Recorder` subscribes raw (the CDR bytes as they came off the wire), with a QoS that matches
each topic's publishers (best-effort publishers included) and a deep reader queue, so a 1 kHz topic
loses nothing while the loop writes; it stamps each message with its reception time (from the
middleware, ns since the epoch, as rosbag2 does by default). It polls the graph for new topics
while recording. :meth:`Recorder.close` takes every message still queued, then writes the bag's
index and ``metadata.yaml`` (rosbags' ``Writer``), so a stop on Ctrl-C, SIGTERM or ``--duration``
leaves a complete bag.
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path
from typing import Callable, Iterable

from rclpy.qos import ReliabilityPolicy

from ctr_graph import runtime, topics
from ctr_graph.session import CliSession, Tap, is_hidden, log, stop_signals, subscriber_qos
from ctr_tools.cli_util import InputError, emit
from ctr_tools.messages import get_message
from ctr_tools.typestore import BagTypes

GRAPH_POLL_PERIOD = 0.1  # s between looks for new topics (a look costs ~20 us)
PAUSE = 0.005  # s after each drain: fewer wake-ups, same messages (the reader queue holds them)
CLOSE_GRACE = 0.5  # s at most spent taking late messages when closing
BAG_VERSION = 8  # rosbag2 metadata version that Jazzy's rosbag2 reads


class Recorder:
    """Record topics of the graph that ``node`` sees into a new rosbag2 directory.

    Parameters
    ----------
    node : rclpy.node.Node
        Any node (its context must stay up until :meth:`close`); subscriptions are added to it.
    path : str or Path
        Bag directory to create; must not exist.
    topics : iterable of str, optional
        Full topic names to record as they appear. With neither ``topics`` nor ``regex``, every
        topic with a publisher is recorded (``ros2 bag record -a``).
    regex : str, optional
        Also record the topics that match this regular expression (``-e``).
    exclude : str, optional
        Regular expression of topics to leave out of the ``regex`` / all selection (``-x``).
    exclude_topics : iterable of str
        Topics to leave out of the ``regex`` / all selection (``--exclude-topics``).
    include_hidden : bool
        In the ``regex`` / all selection, also hidden topics (a name token starting with ``_``).
    storage : {"mcap", "sqlite3"}
    queue_depth : int
        Reader queue per topic (messages): what may pile up between two wake-ups of the loop.
    on_event : callable(str), optional
        Receives one line per notable event (subscribed, skipped); default: stderr.
    """

    def __init__(
        self,
        node,
        path,
        *,
        topics: Iterable[str] | None = None,
        regex: str | None = None,
        exclude: str | None = None,
        exclude_topics: Iterable[str] = (),
        include_hidden: bool = False,
        storage: str = "mcap",
        queue_depth: int = 10000,
        on_event: Callable[[str], None] | None = None,
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer

        if queue_depth < 1:
            raise InputError(f"queue_depth: {queue_depth} must be >= 1")
        self._include = _regex(regex, "-e/--regex")
        self._exclude = _regex(exclude, "-x/--exclude-regex")
        self._excluded = set(exclude_topics)
        self.path = Path(path)
        if self.path.exists():
            raise InputError(f"bag directory {str(self.path)!r} exists already; give a new one")
        self.node = node
        self.topics = None if topics is None else list(dict.fromkeys(topics))
        self.include_hidden = include_hidden
        self.queue_depth = queue_depth
        self._event = on_event or (lambda text: log("bag record", text))
        self._types = BagTypes()
        self._tap = Tap(node)
        self._skipped: set[str] = set()
        self.subscribed: dict[str, str] = {}  # topic -> type
        self._publishers: dict[str, int] = {}  # topic -> publisher count last seen
        self._reliable: dict[str, bool] = {}  # topic -> subscribed reliable
        self.counts: dict[str, int] = {}
        self._writer = Writer(
            self.path,
            version=BAG_VERSION,
            storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3,
        )
        self._writer.open()
        self.started = time.monotonic()
        self.closed = False

    # ------------------------------------------------------------------ graph
    def _wanted(self, topic: str) -> bool:
        if self.topics is not None and topic in self.topics:
            return True
        if self.topics is not None and self._include is None:
            return False  # the listed topics only
        if self._include is not None and not self._include.search(topic):
            return False
        if topic in self._excluded or (is_hidden(topic) and not self.include_hidden):
            return False
        if topics.is_view(topic):   # copies of recorded streams: only when listed
            return False
        return not (self._exclude and self._exclude.search(topic))

    def poll_graph(self) -> list[str]:
        """Subscribe to the wanted topics that have appeared since the last call; returns them."""
        new = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscribed:
                self._check_new_publishers(topic)
                continue
            if topic in self._skipped or not self._wanted(topic):
                continue
            if self.node.count_publishers(topic) == 0:
                continue  # nothing to record yet; a publisher's QoS decides the subscription's
            if len(types) > 1:
                self._event(f"{topic} has several types {types}; recording {types[0]}")
            try:
                self._subscribe(topic, types[0])
            except InputError as err:  # type not installed here: say so once, record the rest
                self._skipped.add(topic)
                self._event(f"skipping {topic}: {err}")
                continue
            new.append(topic)
        return new

    def _subscribe(self, topic: str, type_name: str) -> None:
        msg_type = get_message(type_name)
        offered = self.node.get_publishers_info_by_topic(topic)
        msgdef, digest = self._types.definition(type_name)
        graph_hash = str(offered[0].topic_type_hash) if offered else "INVALID"
        connection = self._writer.add_connection(
            topic,
            type_name,
            msgdef=msgdef,
            rihs01=graph_hash if graph_hash.startswith("RIHS01_") else digest,
            offered_qos_profiles=[_bag_qos(info.qos_profile) for info in offered],
        )
        write = self._writer.write
        self.counts[topic] = 0
        counts = self.counts

        def record(data, info, connection=connection, topic=topic):
            write(connection, info["received_timestamp"] or time.time_ns(), data)
            counts[topic] += 1

        qos = subscriber_qos(self.node, topic, depth=self.queue_depth)
        self._tap.add(topic, msg_type, qos, record, raw=True)
        self.subscribed[topic] = type_name
        self._publishers[topic] = len(offered)
        self._reliable[topic] = qos.reliability == ReliabilityPolicy.RELIABLE
        self._event(f"subscribed to {topic} [{type_name}]")

    def _check_new_publishers(self, topic: str) -> None:
        """Warn when a best-effort publisher joins a topic recorded reliable: it cannot match."""
        count = self.node.count_publishers(topic)
        if count == self._publishers[topic]:
            return
        self._publishers[topic] = count
        if self._reliable[topic] and any(
            info.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
            for info in self.node.get_publishers_info_by_topic(topic)
        ):
            self._event(
                f"a best-effort publisher joined {topic}, which is recorded reliable: its "
                "messages are not recorded (start the recorder after it to get them)"
            )
            self._reliable[topic] = False  # said once

    # ------------------------------------------------------------------ loop
    def run(self, stop: threading.Event, duration: float | None = None) -> None:
        """Record until ``stop`` is set or ``duration`` s have passed since the recorder opened."""
        next_poll = time.monotonic()
        deadline = None if duration is None else self.started + duration
        while not stop.is_set():
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                break
            if now >= next_poll:
                self.poll_graph()
                next_poll = now + GRAPH_POLL_PERIOD
            timeout = min(0.1, next_poll - now, *(() if deadline is None else (deadline - now,)))
            if self._tap.spin_once(max(timeout, 0.0)):
                time.sleep(PAUSE)

    def close(self) -> dict:
        """Take what is still queued, write index and metadata.yaml; returns the summary."""
        if self.closed:
            return self.summary()
        end = time.monotonic() + CLOSE_GRACE
        time.sleep(0.05)  # the last messages may still be on their way
        while self._tap.drain() and time.monotonic() < end:
            time.sleep(0.02)  # late messages still arriving: take them too, within the grace time
        self._tap.destroy()
        self._writer.close()
        self.closed = True
        self.stopped = time.monotonic()
        for topic in self.topics or ():
            if topic not in self.subscribed and topic not in self._skipped:
                self._event(f"{topic} never had a publisher: not in the bag")
        return self.summary()

    def summary(self) -> dict:
        elapsed = (self.stopped if self.closed else time.monotonic()) - self.started
        return {
            "path": str(self.path),
            "recorded_s": elapsed,
            "messages": sum(self.counts.values()),
            "topics": {t: {"type": self.subscribed[t], "count": n} for t, n in self.counts.items()},
            "skipped": sorted(self._skipped),
        }


def _regex(pattern: str | None, field: str):
    try:
        return re.compile(pattern) if pattern else None
    except re.error as err:
        raise InputError(f"{field}: {pattern!r} is not a regular expression ({err})") from None


def _bag_qos(profile):
    """rclpy QoSProfile -> rosbags Qos (the enums share rmw's numbering)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    def span(duration):
        sec, nsec = divmod(duration.nanoseconds, 1_000_000_000)
        return QosTime(sec, nsec)

    return Qos(
        QosHistory(profile.history.value),
        profile.depth,
        QosReliability(profile.reliability.value),
        QosDurability(profile.durability.value),
        span(profile.deadline),
        span(profile.lifespan),
        QosLiveliness(profile.liveliness.value),
        span(profile.liveliness_lease_duration),
        profile.avoid_ros_namespace_conventions,
    )


def default_bag_name(now=None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, the directory ``ros2 bag record`` makes without ``-o``."""
    import datetime

    return f"rosbag2_{(now or datetime.datetime.now()):%Y_%m_%d-%H_%M_%S}"


def _check_selection(args) -> None:
    if not (args.topics or args.all or args.regex):
        raise InputError("topics: give the TOPICs to record, -e REGEX, or -a to record all")
    if args.all and (args.topics or args.regex):
        raise InputError("-a/--all: records every topic; give it without TOPICs or -e")
    if (args.exclude_regex or args.exclude_topics) and not (args.all or args.regex):
        raise InputError("-x/--exclude-regex, --exclude-topics: leave topics out of -a or -e")
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration: {args.duration} must be > 0 s")


def bag_record(args) -> int:
    _check_selection(args)
    output = args.output or default_bag_name()
    runtime.check_priority(args.rt_priority, on_this_system=True)     # before the bag exists
    with stop_signals() as stop, CliSession("bag_record", args.domain_id) as session:
        recorder = Recorder(
            session.node,
            output,
            topics=[session.full_name(t) for t in args.topics] if args.topics else None,
            regex=args.regex,
            exclude=args.exclude_regex,
            exclude_topics=[session.full_name(t) for t in args.exclude_topics],
            include_hidden=args.include_hidden_topics,
            storage=args.storage,
            queue_depth=args.queue_depth,
        )
        # built at normal scheduling, then every thread (ctr_graph.runtime.run_node's reasons)
        runtime.freeze_heap()
        runtime.set_realtime_priority(args.rt_priority, every_thread=True)
        log(
            "bag record",
            f"recording into {output} (ROS_DOMAIN_ID={session.effective_domain_id()}); "
            "Ctrl-C stops",
        )
        try:
            recorder.run(stop, args.duration)
        finally:
            summary = recorder.close()
    lines = [
        f"recorded {summary['messages']} messages on {len(summary['topics'])} topics in "
        f"{summary['recorded_s']:.1f} s into {summary['path']}"
    ]
    lines += [f"  {t}: {v['count']} [{v['type']}]" for t, v in summary["topics"].items()]
    emit(args, summary, "\n".join(lines))
    return 0
