"""The rclpy side of the CLI tools: a hidden node, topic discovery, matched QoS, a drain loop.

What a ``ros2 topic`` user expects, rebuilt on rclpy:

- :class:`CliSession` puts a hidden node (``_ctr_...``; it publishes no ``/rosout``) in an rclpy
  context of its own, on the environment's ``ROS_DOMAIN_ID`` unless a domain id is given.
- :func:`stop_signals` turns Ctrl-C and SIGTERM into a flag that the loops poll, so every command
  ends cleanly (exit code 0) and a recorder can still take what is queued before it closes.
- :func:`subscriber_qos` matches the publishers on a topic, like ros2cli and rosbag2 do: reliable
  only if every publisher is, transient-local only if every publisher is.
- :class:`Tap` takes *every* queued message of every ready subscription per wake-up, straight from
  the subscription handles. rclpy's executors dispatch one message per wait through coroutine
  machinery, which at 8 topics x 1 kHz saturates a core on its own (measured ~6x the CPU time of
  this loop); the DDS reader queue (``depth``) buffers between wake-ups, so pausing a few ms per
  wake-up costs no messages and halves the CPU time again.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from typing import Callable

from .errors import GraphInputError

MAX_DOMAIN_ID = 232  # the largest ROS_DOMAIN_ID the default DDS port mapping allows

# Fast DDS (2.14, the Jazzy wheels) answers a newcomer only at its next periodic announcement,
# every 3 s by default (measured here: a subscription started next to a running publisher is
# matched after 0-3 s, in steps of the publisher's 3 s period). Announcing every 0.25 s makes
# discovery take <= ~0.3 s. It helps whenever the participant that was there first has it: the
# CLI when it starts before the graph (bag record, echo with a type), the nodes when they export
# the same FASTRTPS_DEFAULT_PROFILES_FILE (see fast_discovery_env).
FAST_DISCOVERY_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ctr_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def fast_discovery_env(environ=None) -> dict:
    """``{"FASTRTPS_DEFAULT_PROFILES_FILE": path}`` of the fast-discovery profile, or ``{}`` when
    the environment already names a profile or picks another middleware than Fast DDS."""
    import hashlib
    import tempfile
    from pathlib import Path

    environ = os.environ if environ is None else environ
    if any(environ.get(name) for name in PROFILE_VARIABLES):
        return {}
    if environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return {}
    digest = hashlib.sha256(FAST_DISCOVERY_PROFILE.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / f"ctr-fastdds-{digest}.xml"
    if not path.is_file():
        partial = path.with_suffix(f".{os.getpid()}.tmp")
        partial.write_text(FAST_DISCOVERY_PROFILE)
        partial.replace(path)  # atomic: concurrent CLIs never read half a file
    return {"FASTRTPS_DEFAULT_PROFILES_FILE": str(path)}


def check_domain_id(domain_id: int | None) -> int | None:
    if domain_id is not None and not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise GraphInputError(f"--domain-id: {domain_id} is out of range [0, {MAX_DOMAIN_ID}]")
    return domain_id


class CliSession:
    """An rclpy context with one hidden node, for the duration of a ``with`` block.

    Parameters
    ----------
    purpose : str
        Part of the node name (``_ctr_<purpose>_<pid>``).
    domain_id : int, optional
        ROS domain; default: ``ROS_DOMAIN_ID`` of the environment (0 when unset).
    """

    def __init__(self, purpose: str, domain_id: int | None = None):
        self.purpose = purpose
        self.domain_id = check_domain_id(domain_id)
        self.context = None
        self.node = None

    def __enter__(self) -> "CliSession":
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        os.environ.update(fast_discovery_env())  # read by Fast DDS when the participant is made
        self.context = Context()
        # rclpy's own handlers would shut the context down on Ctrl-C, before queued messages
        # are taken.
        rclpy.init(
            context=self.context,
            domain_id=self.domain_id,
            signal_handler_options=SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node(
            f"_ctr_{self.purpose}_{os.getpid()}",
            context=self.context,
            enable_rosout=False,
            start_parameter_services=False,
        )
        return self

    def __exit__(self, *exc):
        if self.node is not None:
            self.node.destroy_node()
        self.context.try_shutdown()
        return False

    def full_name(self, topic: str) -> str:
        """``topic`` expanded against the node's namespace and validated (``chatter`` ->
        ``/chatter``)."""
        return full_topic_name(self.node, topic)

    def topic_types(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def wait_for_topic(
        self, topic: str, timeout: float | None, stop: threading.Event
    ) -> list[str] | None:
        """Types of ``topic`` once it has a publisher; None if stopped.

        Raises
        ------
        GraphInputError
            When no publisher shows up within ``timeout`` s (``None`` or 0: wait for ever).
        """
        deadline = None if not timeout else time.monotonic() + timeout
        while not stop.is_set():
            if self.node.count_publishers(topic) > 0:
                types = self.topic_types().get(topic)
                if types:
                    return types
            if deadline is not None and time.monotonic() > deadline:
                known = sorted(t for t in self.topic_types() if not is_hidden(t))
                raise TopicNotFound(
                    f"topic {topic!r} has no publisher after {timeout:g} s "
                    f"(ROS_DOMAIN_ID={self.effective_domain_id()}; topics: "
                    f"{', '.join(known) or 'none'})"
                )
            stop.wait(0.05)
        return None

    def effective_domain_id(self) -> int:
        return self.context.get_domain_id()


class TopicNotFound(GraphInputError):
    """The topic asked for did not appear on the graph in time."""


def full_topic_name(node, topic: str) -> str:
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.expand_topic_name import expand_topic_name
    from rclpy.validate_full_topic_name import validate_full_topic_name

    try:
        name = expand_topic_name(topic, node.get_name(), node.get_namespace())
        validate_full_topic_name(name)
    except (InvalidTopicNameException, ValueError) as err:
        raise GraphInputError(f"topic {topic!r}: not a valid topic name ({err})") from None
    return name


def is_hidden(topic: str) -> bool:
    return any(token.startswith("_") for token in topic.split("/"))


@contextlib.contextmanager
def stop_signals():
    """An Event set by SIGINT (Ctrl-C) or SIGTERM while the block runs (main thread only)."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}

    def handler(signum, frame):
        stop.set()

    for sig in previous:
        signal.signal(sig, handler)
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def subscriber_qos(node, topic: str, depth: int, *, latched: bool = True):
    """QoS that matches every publisher on ``topic`` (reliable/transient-local only if all are).

    ``latched=False`` always asks for volatile durability: no history from before the subscription.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = (
        latched
        and bool(offered)
        and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Tap:
    """Subscriptions drained together: each wake-up takes every queued message of each.

    ``callback(message, info)`` gets the message (``bytes`` with ``raw=True``) and rmw's message
    info (``received_timestamp``, ``source_timestamp`` in ns since the epoch,
    ``publication_sequence_number``).
    """

    def __init__(self, node):
        self.node = node
        self._entries: list[tuple[object, Callable]] = []
        self._wait_set = None

    def add(self, topic: str, msg_type: type, qos, callback: Callable, *, raw: bool = False):
        subscription = self.node.create_subscription(msg_type, topic, _unused, qos, raw=raw)
        self._entries.append((subscription, callback))
        self._wait_set = None  # sized for the subscriptions it holds: rebuilt on next wait
        return subscription

    def __len__(self):
        return len(self._entries)

    def spin_once(self, timeout_sec: float) -> int:
        """Wait up to ``timeout_sec`` for any message, then take all queued ones; returns the
        count."""
        if not self._entries:
            time.sleep(timeout_sec)
            return 0
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(
                len(self._entries), 0, 0, 0, 0, 0, self.node.context.handle
            )
        wait_set = self._wait_set
        wait_set.clear_entities()
        for subscription, _ in self._entries:
            wait_set.add_subscription(subscription.handle)
        wait_set.wait(int(timeout_sec * 1e9))
        return self.drain()

    def drain(self) -> int:
        """Take every message queued now on every subscription, without waiting."""
        taken = 0
        for subscription, callback in self._entries:
            with subscription.handle:
                take = subscription.handle.take_message
                msg_type, raw = subscription.msg_type, subscription.raw
                while (item := take(msg_type, raw)) is not None:
                    callback(*item)
                    taken += 1
        return taken

    def destroy(self):
        for subscription, _ in self._entries:
            self.node.destroy_subscription(subscription)
        self._entries.clear()
        self._wait_set = None


def _unused(_msg):  # messages are taken by Tap, never dispatched by an executor
    raise AssertionError("Tap subscriptions are not meant to be spun by an executor")


def out(text: str = "", stream=None) -> None:
    """Print ``text``; a closed pipe (``ctr topic echo ... | head``) ends the command quietly."""
    stream = stream or sys.stdout
    try:
        stream.write(text + "\n")
    except BrokenPipeError:
        _quiet_broken_pipe()


def flush(stream=None) -> None:
    try:
        (stream or sys.stdout).flush()
    except BrokenPipeError:
        _quiet_broken_pipe()


def _quiet_broken_pipe():
    # Point stdout at devnull so the interpreter's final flush does not complain, then stop.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    raise SystemExit(0)


def log(purpose: str, text: str) -> None:
    """A status line on stderr (stdout stays for data and JSON)."""
    print(f"[ctr {purpose}] {text}", file=sys.stderr, flush=True)
