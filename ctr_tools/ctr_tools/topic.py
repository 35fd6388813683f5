"""``ctr topic list|info|echo|pub|hz``: what ``ros2 topic`` does, on rclpy alone.

Each handler takes the parsed argparse namespace (see :mod:`ctr_controller.graph_cli`) and returns
an exit code. Ctrl-C ends every command with 0; a topic that does not show up within ``--timeout``
ends it with a message naming the topic and the domain, and exit code 1.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque

from ctr_graph.session import (
    CliSession,
    Tap,
    TopicNotFound,
    flush,
    is_hidden,
    log,
    out,
    stop_signals,
    subscriber_qos,
)
from ctr_graph.topics import UNKNOWN_NODE
from ctr_sim.validate import InputError
from ctr_tools.messages import (
    get_message,
    jsonable,
    message_to_ordereddict,
    pick_field,
    set_message_fields,
    values_to_csv,
    values_to_yaml,
)


def _not_found(err: TopicNotFound, args) -> int:
    if getattr(args, "json", False):
        out(json.dumps({"error": str(err)}))
    print(f"ctr: error: {err}", file=sys.stderr)
    return 1


# ----------------------------------------------------------------------------- list / info
def topic_list(args) -> int:
    with stop_signals() as stop, CliSession("topic_list", args.domain_id) as session:
        stop.wait(args.spin_time)
        topics = {
            name: types
            for name, types in sorted(session.topic_types().items())
            if args.include_hidden_topics or not is_hidden(name)
        }
    if args.json:
        out(json.dumps({"topics": [{"name": n, "types": t} for n, t in topics.items()]}))
    elif args.count_topics:
        out(str(len(topics)))
    else:
        for name, types in topics.items():
            out(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def topic_info(args) -> int:
    with stop_signals() as stop, CliSession("topic_info", args.domain_id) as session:
        topic = session.full_name(args.topic)
        deadline = time.monotonic() + args.spin_time
        while (
            topic not in session.topic_types() and time.monotonic() < deadline and not stop.is_set()
        ):
            stop.wait(0.05)
        stop.wait(
            min(0.3, max(0.0, deadline - time.monotonic()))
        )  # the other endpoints of a seen topic
        node = session.node
        # an endpoint is seen before its participant says which node it belongs to
        while not _endpoints_named(node, topic) and time.monotonic() < deadline \
                and not stop.is_set():
            stop.wait(0.05)
        types = session.topic_types().get(topic)
        if not types:
            return _not_found(
                TopicNotFound(
                    f"unknown topic {topic!r} (ROS_DOMAIN_ID={session.effective_domain_id()})"
                ),
                args,
            )
        pubs, subs = (
            node.get_publishers_info_by_topic(topic),
            node.get_subscriptions_info_by_topic(topic),
        )
    endpoints = {
        "publishers": [_endpoint(i) for i in pubs],
        "subscriptions": [_endpoint(i) for i in subs],
    }
    if args.json:
        out(json.dumps({"topic": topic, "types": types, **endpoints}))
        return 0
    out(f"Type: {', '.join(types)}")
    out(f"Publisher count: {len(pubs)}")
    out(f"Subscription count: {len(subs)}")
    if args.verbose:
        for kind, items in endpoints.items():
            for item in items:
                out(
                    f"\n{kind[:-1].capitalize()}: {item['node']}  "
                    f"reliability={item['reliability']} durability={item['durability']}"
                )
    return 0


def _endpoints_named(node, topic) -> bool:
    """Every publisher and subscription of ``topic`` seen so far has its node's name."""
    return all(info.node_name != UNKNOWN_NODE for info in (
        *node.get_publishers_info_by_topic(topic), *node.get_subscriptions_info_by_topic(topic)))


def _endpoint(info) -> dict:
    ns = info.node_namespace.rstrip("/")
    return {
        "node": f"{ns}/{info.node_name}",
        "type": info.topic_type,
        "reliability": info.qos_profile.reliability.name.lower(),
        "durability": info.qos_profile.durability.name.lower(),
    }


# ----------------------------------------------------------------------------- echo
def topic_echo(args) -> int:
    if args.count is not None and args.count < 1:
        raise InputError(f"-n/--count: {args.count} must be >= 1")
    limit = 1 if args.once else args.count
    # JSON is for programs: whole values, never cut.
    options = {
        "truncate_length": None if args.json else args.truncate_length or None,
        "no_arr": args.no_arr,
        "no_str": args.no_str,
    }
    msg_type = get_message(args.type) if args.type else None

    with stop_signals() as stop, CliSession("topic_echo", args.domain_id) as session:
        topic = session.full_name(args.topic)
        if msg_type is None:
            try:
                types = session.wait_for_topic(topic, args.timeout, stop)
            except TopicNotFound as err:
                return _not_found(err, args)
            if types is None:  # Ctrl-C while waiting
                return 0
            msg_type = get_message(types[0])
        shown = 0

        def show(msg, info):
            nonlocal shown
            if limit is not None and shown >= limit:
                return
            values = pick_field(message_to_ordereddict(msg, **options), args.field)
            out(_format(values, args))
            shown += 1
            if limit is not None and shown >= limit:
                stop.set()

        tap = Tap(session.node)
        tap.add(topic, msg_type, subscriber_qos(session.node, topic, depth=100), show)
        # With the type given the subscription starts at once; the timeout still ends a wait
        # for a topic that nobody publishes.
        deadline = None if not args.timeout else time.monotonic() + args.timeout
        while not stop.is_set():
            if tap.spin_once(0.1):
                flush()
            if deadline is not None and time.monotonic() > deadline:
                if not shown and session.node.count_publishers(topic) == 0:
                    tap.destroy()
                    return _not_found(TopicNotFound(
                        f"topic {topic!r} has no publisher after {args.timeout:g} s "
                        f"(ROS_DOMAIN_ID={session.effective_domain_id()})"), args)
                deadline = None
        tap.destroy()
    flush()
    return 0


def _format(values, args) -> str:
    if args.json:
        return json.dumps(jsonable(values))
    if args.csv:
        return values_to_csv(values)
    return values_to_yaml(values) + "---"


# ----------------------------------------------------------------------------- pub
def topic_pub(args) -> int:
    import yaml

    msg_type = get_message(args.type)
    try:
        values = yaml.safe_load(args.values) if args.values else {}
    except yaml.YAMLError as err:
        raise InputError(f"values: not valid YAML ({err})") from None
    values = {} if values is None else values
    set_message_fields(
        msg_type(), values, now=_zero_time
    )  # bad input fails here, before ROS starts
    if args.rate <= 0:
        raise InputError(f"-r/--rate: {args.rate} must be a positive number of Hz")
    times = 1 if args.once else args.times
    if times is not None and times < 1:
        raise InputError(f"-t/--times: {times} must be >= 1")
    if args.wait_matching_subscriptions is not None and args.wait_matching_subscriptions < 0:
        raise InputError(f"-w/--wait-matching-subscriptions: {args.wait_matching_subscriptions} "
                         "must be >= 0")

    with stop_signals() as stop, CliSession("topic_pub", args.domain_id) as session:
        topic = session.full_name(args.topic)
        publisher = session.node.create_publisher(msg_type, topic, _pub_qos(args))
        waited = _wait_for_readers(session, publisher, topic, args, times, stop)
        if waited is not None:
            return waited
        sent, heard = _publish_loop(session.node, publisher, msg_type, values, args, times, stop)
        # Reliable delivery needs the writer alive until the readers have acknowledged.
        stop.wait(args.keep_alive)
        acknowledged = publisher.wait_for_all_acked(_duration(args.timeout or ACK_WAIT))
        session.node.destroy_publisher(publisher)
    if args.json:
        out(json.dumps({"topic": topic, "type": args.type, "published": sent, "heard": heard,
                        "acknowledged": bool(acknowledged)}))
    flush()
    return _delivery_verdict(topic, sent, heard, acknowledged)


#: s to wait for reliable readers to acknowledge when --timeout is 0 (wait for ever otherwise)
ACK_WAIT = 10.0


def _pub_qos(args):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=args.qos_depth,
        reliability=ReliabilityPolicy[args.qos_reliability.upper()],
        durability=DurabilityPolicy[args.qos_durability.upper()],
    )


def _duration(seconds):
    from rclpy.duration import Duration

    return Duration(nanoseconds=int(seconds * 1e9))


def consumers(topic: str) -> list[str]:
    """Full names of the graph's nodes that subscribe to ``topic`` (ctr_graph.topics wiring)."""
    from ctr_graph import topics

    return [f"{topics.NAMESPACE}/{node}" for node, subscribed in topics.SUBSCRIBES.items()
            if topic in subscribed]


def _readers_ready(node, publisher, topic, wanted, nodes) -> tuple[bool, str]:
    """Whether the readers to wait for are matched, and what is still missing."""
    matched = publisher.get_subscription_count()
    if wanted is not None:
        return matched >= wanted, f"{matched} of {wanted} matching subscription(s)"
    readers = node.get_subscriptions_info_by_topic(topic)
    present = {f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in readers}
    missing = [name for name in nodes if name not in present]
    discovered = len(readers)
    ready = not missing and matched >= discovered
    state = (f"no subscription of {', '.join(missing)} (the node(s) that consume it)" if missing
             else f"{matched} of {discovered} subscription(s) matched")
    return ready, state


def _wait_for_readers(session, publisher, topic, args, times, stop):
    """Wait as ``-w`` says, else for the consumers the wiring names; an exit code on timeout."""
    wanted, nodes = args.wait_matching_subscriptions, consumers(topic)
    if wanted is None and not nodes:
        wanted = 1 if times is not None else 0  # ros2 topic pub: one reader for a bounded count
    if wanted == 0:
        return None
    what = ", ".join(nodes) if wanted is None else f"{wanted} matching subscription(s)"
    log("topic pub", f"waiting for {what} on {topic}")
    deadline = None if not args.timeout else time.monotonic() + args.timeout
    while not stop.is_set():
        ready, state = _readers_ready(session.node, publisher, topic, wanted, nodes)
        if ready:
            return None
        if deadline is not None and time.monotonic() > deadline:
            return _not_found(TopicNotFound(
                f"topic {topic!r}: {state} after {args.timeout:g} s "
                f"(ROS_DOMAIN_ID={session.effective_domain_id()}; -w N waits for N instead)"),
                args)
        stop.wait(0.05)
    return 0


def _publish_loop(node, publisher, msg_type, values, args, times, stop) -> tuple[int, int]:
    """Publish at ``args.rate``; returns (messages sent, messages sent with a reader matched)."""
    if not args.json:
        out("publisher: beginning loop")

    def now():
        return node.get_clock().now().to_msg()

    restamp = _mentions_now(values)
    msg = set_message_fields(msg_type(), values, now=now)
    period = 1.0 / args.rate
    next_time = time.monotonic()
    sent = heard = 0
    while not stop.is_set():
        if restamp and sent:
            msg = set_message_fields(msg_type(), values, now=now)
        publisher.publish(msg)
        sent += 1
        heard += publisher.get_subscription_count() > 0
        if args.print and sent % args.print == 0 and not args.json:
            out(f"publishing #{sent}: {msg!r}\n")
            flush()
        if times is not None and sent >= times:
            break
        next_time += period
        stop.wait(max(0.0, next_time - time.monotonic()))
    return sent, heard


def _delivery_verdict(topic, sent, heard, acknowledged) -> int:
    """Say when messages reached nobody; exit code 1 when none reached anyone."""
    if sent and not heard:
        print(f"ctr: error: nobody received the {sent} message(s) on {topic}: no subscription "
              "matched", file=sys.stderr)
        return 1
    if heard < sent:
        log("topic pub", f"{sent - heard} of {sent} message(s) on {topic} went out with no "
            "subscription matched: nobody received them")
    if not acknowledged:
        log("topic pub", f"not every reader of {topic} acknowledged the messages in time")
    return 0


def _zero_time():
    from builtin_interfaces.msg import Time

    return Time()


def _mentions_now(values) -> bool:
    if isinstance(values, dict):
        return any(_mentions_now(v) for v in values.values())
    if isinstance(values, list):
        return any(_mentions_now(v) for v in values)
    return values in ("now", "auto")


# ----------------------------------------------------------------------------- hz
class RateWindow:
    """Arrival times of the last ``size`` messages and the statistics ``ros2 topic hz`` prints."""

    def __init__(self, size: int):
        self.times = deque(maxlen=size)
        self.total = 0

    def add(self, t_ns: int) -> None:
        self.times.append(t_ns)
        self.total += 1

    def stats(self) -> dict | None:
        """Average rate (Hz) and min/max/std of the periods (s) over the window; None with fewer
        than 2 messages."""
        if len(self.times) < 2:
            return None
        t = [x * 1e-9 for x in self.times]
        periods = [b - a for a, b in zip(t, t[1:])]
        mean = (t[-1] - t[0]) / len(periods)
        std = math.sqrt(sum((p - mean) ** 2 for p in periods) / len(periods))
        return {
            "rate_hz": 1.0 / mean if mean > 0 else math.inf,
            "min_period_s": min(periods),
            "max_period_s": max(periods),
            "std_period_s": std,
            "window": len(self.times),
        }


def topic_hz(args) -> int:
    if args.window < 2:
        raise InputError(f"-w/--window: {args.window} must be >= 2 messages")
    if args.duration is not None and args.duration <= 0:
        raise InputError(f"-n/--duration: {args.duration} must be > 0 s")
    window = RateWindow(args.window)
    with stop_signals() as stop, CliSession("topic_hz", args.domain_id) as session:
        topic = session.full_name(args.topic)
        try:
            types = session.wait_for_topic(topic, args.timeout, stop)
        except TopicNotFound as err:
            return _not_found(err, args)
        if types is None:
            return 0
        msg_type = get_message(types[0])
        tap = Tap(session.node)
        # Reception times stamped by the middleware, not by this loop: batching adds no jitter.
        # Volatile: a latched publisher's history would arrive in a burst and skew the periods.
        tap.add(
            topic,
            msg_type,
            subscriber_qos(session.node, topic, depth=1000, latched=False),
            lambda _data, info: window.add(info["received_timestamp"] or time.time_ns()),
            raw=True,
        )
        start = time.monotonic()
        next_report = start + 1.0
        last_total = 0
        while not stop.is_set():
            tap.spin_once(0.05)
            now = time.monotonic()
            if args.duration is not None and now - start >= args.duration:
                break
            if now >= next_report:
                next_report += 1.0
                if not args.json:
                    stats = window.stats()
                    if window.total == last_total or stats is None:
                        out("no new messages")
                    else:
                        out(_hz_text(stats))
                    flush()
                last_total = window.total
        tap.destroy()
    stats = window.stats()
    if args.json:
        out(json.dumps({"topic": topic, "messages": window.total, **(stats or {})}))
    if stats is None and args.duration is not None:
        print(
            f"ctr: error: fewer than 2 messages on {topic} in {args.duration:g} s", file=sys.stderr
        )
        return 1
    return 0


def _hz_text(stats: dict) -> str:
    return (
        f"average rate: {stats['rate_hz']:.3f}\n"
        f"\tmin: {stats['min_period_s']:.3f}s max: {stats['max_period_s']:.3f}s "
        f"std dev: {stats['std_period_s']:.5f}s window: {stats['window']}"
    )
