"""``ctr topic ...`` and ``ctr bag ...``: inspect and record the node graph.

The ``ros2`` CLI and rosbag2 are not installable from the ROS wheels; ``ctr topic`` and ``ctr bag``
give their everyday commands (one module per verb: :mod:`ctr_tools.topic`, :mod:`ctr_tools.bag`,
:mod:`ctr_tools.record`, :mod:`ctr_tools.reindex`, :mod:`ctr_tools.plot`). Heavy modules
(rclpy, rosbags, matplotlib) are imported inside the handlers so ``ctr --help`` stays fast.
"""

import importlib

from ctr_graph import topics
from ctr_tools.cli_util import add_json_flag, finite_float

# Fast DDS (Jazzy wheels) here: a new participant sees an existing one's topics after 0-2.5 s
# (measured; it often waits for the periodic announcement). There is no ros2 daemon to ask instead.
DISCOVERY_TIME = 3.0


def register(subparsers):
    _register_topic(subparsers)
    _register_bag(subparsers)


# ----------------------------------------------------------------------------- topic
def _add_domain(parser):
    parser.add_argument(
        "--domain-id",
        type=int,
        default=None,
        metavar="ID",
        help="ROS domain (0-232; default: $ROS_DOMAIN_ID, else 0)",
    )


def _add_timeout(parser, what):
    parser.add_argument(
        "--timeout",
        type=finite_float,
        default=10.0,
        metavar="S",
        help=f"give up with exit code 1 when {what} within S s (0: wait for ever; "
        "default %(default)g)",
    )


def _handler(module, name):
    def call(args):
        return getattr(importlib.import_module(f"ctr_tools.{module}"), name)(args)

    return call


def _register_topic(subparsers):
    topic = subparsers.add_parser(
        "topic",
        help="list, echo, publish and measure topics of a running graph",
        description="ros2 topic, for this project: list, info, echo, pub, hz.",
    )
    commands = topic.add_subparsers(dest="topic_command", required=True, metavar="COMMAND")
    for register_verb in (_topic_list, _topic_info, _topic_echo, _topic_pub, _topic_hz):
        register_verb(commands)


def _topic_list(commands):
    p = commands.add_parser("list", help="topics on the graph")
    p.add_argument("-t", "--show-types", action="store_true", help="show each topic's type")
    p.add_argument(
        "-c", "--count-topics", action="store_true", help="print only the number of topics"
    )
    p.add_argument(
        "--include-hidden-topics", action="store_true", help="also topics with a '_' token"
    )
    p.add_argument(
        "--spin-time",
        type=finite_float,
        default=DISCOVERY_TIME,
        metavar="S",
        help="discovery time before listing (default %(default)g s)",
    )
    _add_domain(p)
    add_json_flag(p)
    p.set_defaults(func=_handler("topic", "topic_list"))


def _topic_info(commands):
    p = commands.add_parser("info", help="type, publishers and subscriptions of a topic")
    p.add_argument("topic")
    p.add_argument("-v", "--verbose", action="store_true", help="list the endpoints and their QoS")
    p.add_argument(
        "--spin-time",
        type=finite_float,
        default=DISCOVERY_TIME,
        metavar="S",
        help="time to wait for the topic to be discovered (default %(default)g s)",
    )
    _add_domain(p)
    add_json_flag(p)
    p.set_defaults(func=_handler("topic", "topic_info"))


def _topic_echo(commands):
    p = commands.add_parser(
        "echo",
        help="print the messages on a topic",
        description="Print each message as YAML, separated by '---' (or CSV / "
        "JSON lines). The type comes from the graph unless given.",
    )
    p.add_argument("topic")
    p.add_argument("type", nargs="?", help="message type pkg/msg/Name (default: from the graph)")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument(
        "-n", "--count", type=int, default=None, metavar="N", help="exit after N messages"
    )
    p.add_argument(
        "--field", default=None, metavar="PATH", help="print only this field, e.g. header.stamp"
    )
    form = p.add_mutually_exclusive_group()
    form.add_argument("--csv", action="store_true", help="one comma-separated line per message")
    form.add_argument("--json", action="store_true", help="one JSON object per line per message")
    p.add_argument("--no-arr", action="store_true", help="show arrays as their length only")
    p.add_argument("--no-str", action="store_true", help="show strings as their length only")
    p.add_argument(
        "--truncate-length",
        type=int,
        default=128,
        metavar="N",
        help="cut strings and arrays after N items (0: never; default %(default)s)",
    )
    _add_timeout(p, "the topic has no publisher and no message came")
    _add_domain(p)
    p.set_defaults(func=_handler("topic", "topic_echo"))


def _topic_pub(commands):
    p = commands.add_parser(
        "pub",
        help="publish a message given as YAML",
        description="Publish TYPE on TOPIC with fields from a YAML mapping, e.g. "
        "ctr topic pub /ctr/reference ctr_interfaces/msg/TaskReference "
        "'{desired_force: 0.01, header: auto}'. Unset fields keep "
        "their defaults; 'auto' stamps a Header and 'now' a Time. On a topic of the graph it "
        "waits for the nodes that consume it (ctr_graph.topics), and it says when a message "
        "reached no subscription (exit code 1).",
    )
    p.add_argument("topic")
    p.add_argument("type", help="message type pkg/msg/Name")
    p.add_argument(
        "values", nargs="?", default="{}", help="YAML mapping of field values (default {})"
    )
    count = p.add_mutually_exclusive_group()
    count.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    count.add_argument(
        "-t", "--times", type=int, default=None, metavar="N", help="publish N messages, exit"
    )
    p.add_argument(
        "-r",
        "--rate",
        type=finite_float,
        default=1.0,
        metavar="HZ",
        help="publishing rate (default %(default)g Hz)",
    )
    p.add_argument(
        "-p",
        "--print",
        type=int,
        default=1,
        metavar="N",
        help="print every N-th message published (0: none; default %(default)s)",
    )
    p.add_argument(
        "-w",
        "--wait-matching-subscriptions",
        type=int,
        default=None,
        metavar="N",
        help="wait for N matching subscriptions first (default: on a graph topic, the nodes "
        "that consume it; else 1 with --once/--times, 0 otherwise)",
    )
    p.add_argument(
        "--keep-alive",
        type=finite_float,
        default=0.1,
        metavar="S",
        help="stay up at least S s after the last message so reliable delivery completes "
        "(default %(default)g)",
    )
    p.add_argument("--qos-reliability", choices=("reliable", "best_effort"), default="reliable")
    p.add_argument(
        "--qos-durability",
        choices=("transient_local", "volatile"),
        default="transient_local",
        help="transient_local (default) matches volatile and latched readers alike",
    )
    p.add_argument(
        "--qos-depth", type=int, default=1, metavar="N", help="history depth (default 1)"
    )
    _add_timeout(p, "the subscriptions to wait for do not match")
    _add_domain(p)
    add_json_flag(p)
    p.set_defaults(func=_handler("topic", "topic_pub"))


def _topic_hz(commands):
    p = commands.add_parser(
        "hz",
        help="rate of a topic",
        description="Average rate and min/max/std dev of the period over the "
        "last --window messages, printed every second.",
    )
    p.add_argument("topic")
    p.add_argument(
        "-w",
        "--window",
        type=int,
        default=10000,
        metavar="N",
        help="messages in the statistics window (default %(default)s)",
    )
    p.add_argument(
        "-n",
        "--duration",
        type=finite_float,
        default=None,
        metavar="S",
        help="measure for S seconds, then exit (default: until Ctrl-C)",
    )
    _add_timeout(p, "the topic has no publisher")
    _add_domain(p)
    add_json_flag(p)
    p.set_defaults(func=_handler("topic", "topic_hz"))


# ----------------------------------------------------------------------------- bag
def _register_bag(subparsers):
    bag = subparsers.add_parser(
        "bag",
        help="record, inspect, reindex and plot rosbag2 (MCAP) bags",
        description="ros2 bag, for this project: record, info, reindex, plot.",
    )
    commands = bag.add_subparsers(dest="bag_command", required=True, metavar="COMMAND")
    for register_verb in (_bag_record, _bag_info, _bag_reindex, _bag_plot):
        register_verb(commands)


def _bag_record(commands):
    p = commands.add_parser(
        "record",
        help="record topics into a rosbag2 directory",
        description="Record the raw CDR messages of TOPICS (or those matching -e, or all with "
        "-a) into a new rosbag2 directory (MCAP storage), with receive time stamps. Options "
        "are named as in ros2 bag record (Jazzy). New topics are picked up while recording. "
        "Stops on Ctrl-C, SIGTERM or --duration, taking every queued message before it closes "
        "the bag.",
    )
    p.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record")
    p.add_argument(
        "-o",
        "--output",
        default=None,
        metavar="DIR",
        help="bag directory to create, must not exist (default rosbag2_YYYY_MM_DD-HH_MM_SS)",
    )
    p.add_argument("-a", "--all", action="store_true",
                   help="record every topic with a publisher (not the /ctr/view/ copies)")
    p.add_argument(
        "-e", "--regex", default=None, metavar="REGEX", help="also record topics matching REGEX"
    )
    p.add_argument(
        "-x",
        "--exclude-regex",
        default=None,
        metavar="REGEX",
        help="leave out topics matching REGEX (with -a or -e)",
    )
    p.add_argument(
        "--exclude-topics",
        nargs="+",
        default=(),
        metavar="TOPIC",
        help="leave out these topics (with -a or -e)",
    )
    p.add_argument(
        "--include-hidden-topics", action="store_true", help="with -a or -e: hidden topics too"
    )
    # No -d: in ros2 bag record it splits the bag; here the recording stops.
    p.add_argument(
        "--duration", type=finite_float, default=None, metavar="S", help="stop after S s"
    )
    p.add_argument(
        "-s",
        "--storage",
        choices=("mcap", "sqlite3"),
        default="mcap",
        help="storage plugin (default %(default)s)",
    )
    p.add_argument(
        "--queue-depth",
        type=int,
        default=10000,
        metavar="N",
        help="reader queue per topic, messages (default %(default)s: 10 s at 1 kHz)",
    )
    p.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="P",
        help="SCHED_FIFO priority 1-99 (0: normal, the default); next to real-time "
        "nodes give it one below theirs, or best-effort messages get lost",
    )
    _add_domain(p)
    add_json_flag(p)
    p.set_defaults(func=_handler("record", "bag_record"))


def _bag_info(commands):
    p = commands.add_parser(
        "info",
        help="duration, time span and message counts of a bag",
        description="What ros2 bag info shows; every message is read and decoded, so a damaged "
        "bag is reported as such.",
    )
    p.add_argument("bag", metavar="DIR")
    add_json_flag(p)
    p.set_defaults(func=_handler("bag", "bag_info"))


def _bag_reindex(commands):
    p = commands.add_parser(
        "reindex",
        help="rebuild a bag whose recorder was killed (no metadata.yaml)",
        description="Read the messages the MCAP file holds whole, write them into a complete "
        "MCAP file with a new metadata.yaml (rosbag2 version 8), keep the original as "
        "NAME.mcap.orig.",
    )
    p.add_argument("bag", metavar="DIR")
    add_json_flag(p)
    p.set_defaults(func=_handler("reindex", "bag_reindex"))


def _bag_plot(commands):
    p = commands.add_parser(
        "plot",
        help="the Fig. 4.12 tracking plot and tracking-error summary of a bag",
        description="Desired vs actual normal force and tangential tip position, "
        "and their errors, vs time, from a recorded run. Only control cycles with a status "
        "and the truth of the same tick count; a gap in the recording is not bridged.",
    )
    p.add_argument("bag", metavar="DIR")
    p.add_argument(
        "-o",
        "--output",
        default=None,
        metavar="FILE.png",
        help="plot file (default DIR/tracking.png)",
    )
    p.add_argument("--status-topic", default=topics.CONTROLLER_STATUS)
    p.add_argument("--wrench-topic", default=topics.TRUE_WRENCH, help="true contact wrench (world)")
    p.add_argument(
        "--pose-topic", default=topics.TIP_POSE, help="tracked tip (default %(default)s)"
    )
    p.add_argument(
        "--true-pose-topic",
        default=topics.TRUE_TIP_POSE,
        help="true tip, the actual position when recorded (default %(default)s)",
    )
    settle = p.add_mutually_exclusive_group()
    settle.add_argument(
        "--scenario",
        default=None,
        metavar="NAME",
        help="take the settle time from this scenario (shipped name or YAML path)",
    )
    settle.add_argument(
        "--settle-time",
        type=finite_float,
        default=None,
        metavar="S",
        help="errors count from S s after the first contact (default 0.1)",
    )
    add_json_flag(p)
    p.set_defaults(func=_handler("plot", "bag_plot"))
