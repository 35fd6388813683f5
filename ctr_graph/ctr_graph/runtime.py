"""What every ctr node runs on: parameters with ranges, real-time priority, the executor,
the bad-input policy and the loop statistics."""
import contextlib
import gc
import math
import os
import threading
import time

from .cdr import Packed
from .errors import GraphInputError
from .wire import BadMessage


def check_priority(priority: int, what: str = "--rt-priority",
                   on_this_system: bool = False) -> int:
    """``priority`` if it is 0 (normal scheduling) or 1-99, and with ``on_this_system`` one this
    process may set (:func:`realtime_priority_allowed`); else GraphInputError naming ``what``."""
    if not 0 <= priority <= 99:
        raise GraphInputError(f"{what}: expected 0 (normal scheduling) or 1-99, got {priority}")
    if on_this_system and priority and not realtime_priority_allowed(priority):
        raise GraphInputError(f"{what}: this system does not allow SCHED_FIFO priority "
                              f"{priority} (run with 0)")
    return priority


def set_realtime_priority(priority: int, what: str = "--rt-priority",
                          every_thread: bool = False) -> int:
    """Run this thread (and the threads it starts later) at SCHED_FIFO; with ``every_thread``,
    every thread of this process too (the middleware's).

    ``priority`` 0 leaves the scheduling alone; else 1-99. A process builds its node at normal
    scheduling and then moves all its threads (:func:`run_node`): the 1.1-1.3 s of CPU of the
    build counted against the kernel's real-time budget of its CPU (``sched_rt_runtime_us``,
    950 ms a second), and a spinning clock that started right after on that CPU was stopped
    for the rest of that second (20-60 ms: the misses of a run's first second, measured).
    Returns the priority set; raises GraphInputError naming ``what`` when it is out of range
    or the system refuses.
    """
    if not check_priority(priority, what):
        return 0
    threads = [0]
    if every_thread and os.path.isdir("/proc/self/task"):
        threads = [int(thread) for thread in os.listdir("/proc/self/task")]
    try:
        for thread in threads:
            with contextlib.suppress(ProcessLookupError):   # a thread that ended meanwhile
                os.sched_setscheduler(thread, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError, ValueError) as err:
        raise GraphInputError(f"{what}={priority}: SCHED_FIFO refused ({err})") from None
    return priority


def priority_from_environment() -> int:
    """``$CTR_RT_PRIORITY`` (how the launcher passes it on), checked (:func:`check_priority`)."""
    text = os.environ.get("CTR_RT_PRIORITY", "0")
    try:
        priority = int(text)
    except ValueError:
        raise GraphInputError(f"CTR_RT_PRIORITY: expected an integer 0-99, got {text!r}") from None
    return check_priority(max(priority, 0), "CTR_RT_PRIORITY")


def realtime_priority_allowed(priority: int) -> bool:
    """True when this process may switch a thread to SCHED_FIFO at ``priority``."""
    if not hasattr(os, "sched_setscheduler"):
        return False
    result = []

    def probe():  # on a thread of its own: the main thread's policy stays as it is
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            result.append(True)
        except (OSError, ValueError):
            result.append(False)

    thread = threading.Thread(target=probe)
    thread.start()
    thread.join()
    return result[0]


def host_steal_seconds(stat_path: str = "/proc/stat"):
    """CPU time the hypervisor has taken from this virtual machine's CPUs since boot (the
    ``steal`` column of ``/proc/stat``), s; None where the kernel does not tell. A loop whose
    CPU is taken away for a few ms misses ticks whatever its code does."""
    try:
        with open(stat_path, encoding="ascii") as stream:
            fields = stream.readline().split()
        return int(fields[8]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


#: Why a parameter without an ``on_change`` is refused at run time, for the common names; others
#: get :data:`FIXED_DEFAULT`.
FIXED_BECAUSE = {
    "mode": "the time base and every stream's QoS are chosen at start",
    "rate": "the tick period, the stamps and the plant's time step follow it",
    "tube_file": "the plant is built from the tube at start",
    "prb_file": "the estimator's model is built at start",
    "method": "the estimator (and its message layout) is built at start",
    "scenario": "the controller, its limits and its time base are built from it at start",
    "duration": "the run's end is fixed at start",
    "seed": "the noise stream is seeded at start",
}
FIXED_DEFAULT = "the node is built from it at start"


def _expected(description, low, high, unit, choices):
    expected = description
    if low is not None or high is not None:
        expected += (f" [{low if low is not None else '-inf'}, "
                     f"{high if high is not None else 'inf'}]")
    if unit:
        expected += f" {unit}"
    if choices:
        expected += f" ({' | '.join(choices)})"
    return expected


def _checked(name, value, expected, low, high, choices, length):
    """``value`` (a list for an array) if it fits; else GraphInputError naming ``name``."""
    if value is None:  # an array declared by type (rclpy.Parameter.Type), not given
        return []
    is_array = not isinstance(value, (str, bool, int, float))
    values = list(value) if is_array else [value]
    if length is not None and len(values) not in (length if isinstance(length, tuple)
                                                  else (length,)):
        raise GraphInputError(f"parameter {name}: expected {length} values ({expected}), got "
                              f"{len(values)}")
    if choices is not None and value not in choices:
        raise GraphInputError(f"parameter {name}: expected one of {' | '.join(choices)}, "
                              f"got {value!r}")
    if low is not None or high is not None:
        for item in values:
            if not (math.isfinite(item) and (low is None or item >= low) and
                    (high is None or item <= high)):
                raise GraphInputError(f"parameter {name}: expected {expected}, got {value!r}")
    return values if is_array else value


class LiveParameters:
    """A node's run-time parameter changes: applied where the node said how, else refused.

    Installed by the first :func:`declare` (``node.add_on_set_parameters_callback``). A change
    is checked like the start value; then the parameter's ``on_change(value)`` applies it (it
    may refuse by raising ``ValueError`` with the reason). A parameter without ``on_change`` is
    refused with the reason it is fixed (:data:`FIXED_BECAUSE`). Callbacks run on the node's
    executor thread, between its other callbacks.
    """

    def __init__(self, node):
        self.node = node
        self.entries = {}       # name -> (check(value) -> value, on_change or None)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        changes = []
        for parameter in parameters:
            entry = self.entries.get(parameter.name)
            if entry is None:   # being declared now
                continue
            check, on_change = entry
            if on_change is None:
                reason = FIXED_BECAUSE.get(parameter.name, FIXED_DEFAULT)
                return SetParametersResult(
                    successful=False, reason=f"parameter {parameter.name}: fixed while the node "
                    f"runs ({reason}); restart the node with the new value")
            try:
                changes.append((on_change, check(parameter.value)))
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        for on_change, value in changes:
            try:
                on_change(value)
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        if changes:
            self.node.get_logger().info("set " + ", ".join(
                f"{p.name} = {p.value!r}" for p in parameters if p.name in self.entries))
        return SetParametersResult(successful=True)


def declare(node, name, default, description, *, low=None, high=None, unit="", choices=None,
            length=None, on_change=None):
    """Declare a parameter with a descriptor and range; return its checked value.

    ``default`` may be an ``rclpy.Parameter.Type`` for an array that is empty unless given.
    ``low``/``high`` bound a number (and each element of a number array, checked here since rclpy
    checks scalars only); ``choices`` lists the allowed strings; ``length`` fixes an array's
    length (``None``: any, ``(0, 3)``: empty or 3). Raises GraphInputError naming the parameter.
    ``on_change(value)``: the parameter may change while the node runs, and this applies it
    (:class:`LiveParameters`); without it the parameter is fixed, and a change is refused with
    the reason.
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import ParameterException

    expected = _expected(description, low, high, unit, choices)
    live = getattr(node, "_ctr_live_parameters", None)
    if live is None:
        live = node._ctr_live_parameters = LiveParameters(node)
    descriptor = ParameterDescriptor(description=expected)
    if on_change is None:
        descriptor.additional_constraints = (
            f"fixed while the node runs: {FIXED_BECAUSE.get(name, FIXED_DEFAULT)}")
    if isinstance(default, float) and low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                              to_value=float(high), step=0.0)]
    elif isinstance(default, int) and not isinstance(default, bool) and low is not None \
            and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except ParameterException as err:
        raise GraphInputError(f"parameter {name}: expected {expected} ({err})") from None

    def check(candidate):
        return _checked(name, candidate, expected, low, high, choices, length)

    value = check(value)
    live.entries[name] = (check, on_change)
    return value


def spin(node):
    """Spin ``node`` (or the ``nodes`` of a group) until shutdown (or its ``done`` flag) with
    the lightest executor available.

    rclpy's EventsExecutor dispatches a callback in ~70 us (SingleThreadedExecutor ~200 us) and
    blocks a real-time thread on the GIL less (composed loop, 3 x 60 s: in 0 of 4 overruns, against
    10 of 12). Its ``spin()`` busy-waits and starves timers in rclpy 7.1.6: ``spin_once`` drives it.
    """
    from rclpy.executors import ExternalShutdownException

    try:
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor(context=node.context)
    except ImportError:  # an rclpy without it
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=node.context)
    for member in getattr(node, "nodes", (node,)):   # a group of nodes in one process
        executor.add_node(member)
    try:
        # spin_once raises ExternalShutdownException once the context is shut down: no
        # rclpy.ok() per callback (a lock and ~15 us, at several callbacks per tick)
        while not getattr(node, "done", False):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def freeze_heap() -> None:
    """What exists now is never garbage, and no cyclic collector while a real-time process runs:
    its passes took 1-2 ms and 20-70 ms in the 1 kHz loop and stopped the recorder's receiving
    for as long (a gap in the bag); a run leaves almost no cycles (``scripts/soak``)."""
    gc.collect()
    gc.freeze()
    gc.disable()


def run_node(factory, args=None):
    """The body of each node's ``main()``: init, build, spin, clean shutdown; returns the exit code.

    A bad parameter or file ends the node with one line naming it (exit code 2).
    """
    import sys

    import rclpy

    name = getattr(factory, "NODE_NAME", "node")
    try:
        priority = priority_from_environment()
    except GraphInputError as err:
        print(f"[{name}] error: {err}", file=sys.stderr)
        return 2
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        freeze_heap()
        set_realtime_priority(priority, "CTR_RT_PRIORITY", every_thread=True)   # built: now
        spin(node)
        return getattr(node, "exit_code", 0)
    except (ValueError, OSError) as err:  # bad input (GraphInputError, the numerics' InputError)
        print(f"[{name}] error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # Ctrl-C while the node was being built
        return 0
    finally:
        if node is not None:
            node.close()
        rclpy.try_shutdown()


class LatencyHistogram:
    """Latencies in 10 us bins up to 100 ms (bounded memory for runs of any length).

    Percentiles are bin centres (+-5 us); the maximum is exact.
    """

    BIN = 1e-5
    BINS = 10_000

    def __init__(self):
        import numpy as np

        self.counts = np.zeros(self.BINS, dtype=np.int64)
        self.count = 0
        self.max = 0.0

    def add(self, seconds):
        self.counts[min(int(seconds / self.BIN), self.BINS - 1)] += 1
        self.count += 1
        if seconds > self.max:
            self.max = seconds

    def percentile(self, q):
        """The q-th percentile in s (None when empty)."""
        import numpy as np

        if not self.count:
            return None
        index = int(np.searchsorted(np.cumsum(self.counts), q / 100.0 * self.count))
        return (min(index, self.BINS - 1) + 0.5) * self.BIN

    def count_over(self, seconds):
        """How many took ``seconds`` or longer (to the bin: those in the bins from the first
        edge at or past ``seconds`` on)."""
        return int(self.counts[min(math.ceil(seconds / self.BIN - 1e-9), self.BINS):].sum())


class BadInputGuard:
    """The nodes' policy for a bad message: drop it, count it, warn once, keep running.

    ``decode(what, decoder, *args)`` returns the decoded values, or None for a dropped message;
    ``drop(what)`` drops one the caller found bad itself.
    """

    def __init__(self, node, counts, key="bad_input"):
        self.node = node
        self.counts = counts
        self.key = key

    def drop(self, what):
        self.counts[self.key] += 1
        self.node.get_logger().warning(f"dropped {what} (said once)", once=True)

    def decode(self, what, decoder, *args):
        try:
            return decoder(*args)
        except BadMessage as problem:
            self.drop(f"{what}: {problem}")
            return None


class Sender:
    """An rclpy publisher that sends CDR bytes (``ctr_graph.wire``) straight to the middleware.

    ``Publisher.publish`` checks the message's type and takes the handle's use count on every
    call: ~2 us of a 1 kHz pass per message. The nodes destroy their publishers only after their
    last publish (the metronome stopped). Messages of other types go through ``publish``.
    """

    def __init__(self, publisher):
        self.publisher = publisher
        self._send = publisher.handle.publish_raw

    def publish(self, message) -> None:
        kind = type(message)
        if kind is bytes:
            self._send(message)
        elif kind is Packed:
            self._send(message.layout.pack(*message.values))
        else:
            self.publisher.publish(message)

    def __getattr__(self, name):
        return getattr(self.publisher, name)


class ListenedPublisher:
    """A publisher of a topic that may have no reader: it publishes only while one listens.

    The evaluation-only truth, ``/clock`` in real time and the per-tick topics for people cost
    one serialization and one send each per tick; nobody reading them, they cost nothing. The
    subscription count is looked up every ``LISTEN_CHECK`` s. ``always`` (lockstep mode: its
    transient-local history must be complete for a reader that comes late) publishes every
    message. ``count`` is the number of messages published.
    """

    LISTEN_CHECK = 0.05

    def __init__(self, publisher, always: bool = False):
        self.publisher = Sender(publisher)
        self.always = always
        self.count = 0
        self._listened = always
        self._checked = -float("inf")

    def listened(self) -> bool:
        if not self.always:
            now = time.monotonic()
            if now - self._checked > self.LISTEN_CHECK:
                self._listened = self.publisher.get_subscription_count() > 0
                self._checked = now
        return self._listened

    def publish(self, message) -> None:
        if self.listened():
            self.publisher.publish(message)
            self.count += 1

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()


class Viewed:
    """The publisher of a :data:`~ctr_graph.topics.VIEWED` stream (a :class:`ListenedPublisher`
    when ``always`` is given) that also sends its messages to the stream's decimated copy
    (:func:`~ctr_graph.topics.view_topic`): at most :data:`~ctr_graph.topics.VIEW_RATE` per
    second of wall time, and only while someone reads the copy. Everything else (``count``,
    ``get_subscription_count``) is the stream publisher's.
    """

    def __init__(self, node, msg_type, topic, qos, always=None):
        from .topics import VIEW_RATE, stream_qos, view_topic

        publisher = node.create_publisher(msg_type, topic, qos)
        self.publisher = Sender(publisher) if always is None else \
            ListenedPublisher(publisher, always)
        self.view = ListenedPublisher(node.create_publisher(msg_type, view_topic(topic),
                                                            stream_qos("realtime")))
        self.view_period = 1.0 / VIEW_RATE
        self._next_view = 0.0

    def publish(self, message) -> None:
        self.publisher.publish(message)
        now = time.monotonic()
        if now >= self._next_view:      # the copy itself sends only while listened to
            self._next_view = now + self.view_period
            self.view.publish(message)

    def __getattr__(self, name):
        return getattr(self.publisher, name)
