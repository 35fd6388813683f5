"""Names, frames and QoS of the ctr node graph, shared by its nodes and tools.

The simulator and the estimator may not import ``ctr_controller``, so everything the three nodes
(and the launcher, the recorder, the tests) must agree on lives here. See the README section
"ROS graph" for the table of topics, types, frames and units.

Time: every stamp is simulation time (s since the start of the run, the plant's clock), in both
modes. The simulator publishes it on ``/clock``; in real-time mode it advances with wall time, in
lockstep mode one tick each time the controller has answered.

QoS: the per-tick streams are best-effort / volatile / keep-last 1 in real-time mode (the newest
sample is the only one worth having, and nothing waits for acknowledgements), and reliable /
transient-local / keep-last ``LOCKSTEP_DEPTH`` in lockstep mode (no tick may be lost, and a reader
that matches late still gets the current tick). A best-effort, volatile reader matches both.
"""

NAMESPACE = "/ctr"

# Per-tick streams (the control rate).
TIP_POSE = "/ctr/tip_pose"                # geometry_msgs/PoseStamped, world: tracked tip
JOINT_STATES = "/ctr/joint_states"        # sensor_msgs/JointState: measured q1, q2, q3
JOINT_SETPOINT = "/ctr/joint_setpoint"    # sensor_msgs/JointState: controller output
TRUE_WRENCH = "/ctr/true_wrench"          # geometry_msgs/WrenchStamped, world: evaluation only
TRUE_TIP_POSE = "/ctr/true_tip_pose"      # geometry_msgs/PoseStamped, world: evaluation only
WRENCH_ESTIMATE = "/ctr/wrench_estimate"  # ctr_interfaces/WrenchEstimate, tube_base: for control
ESTIMATED_WRENCH = "/ctr/estimated_wrench"  # geometry_msgs/WrenchStamped, tube_base
TIP_DEFLECTION = "/ctr/tip_deflection"    # ctr_interfaces/TipDeflection, tube_base
CONTROLLER_STATUS = "/ctr/controller_status"  # ctr_interfaces/ControllerStatus
CLOCK = "/clock"                          # rosgraph_msgs/Clock
# Slower streams.
TUBE_SHAPE = "/ctr/tube_shape"            # nav_msgs/Path, world
LOOP_TIMING = "/ctr/loop_timing"          # ctr_interfaces/LoopTiming, 10 Hz
CONTACT_TIME = "/ctr/contact_time"        # builtin_interfaces/Time, latched: first contact
# Commands.
REFERENCE = "/ctr/reference"              # ctr_interfaces/TaskReference
SET_REFERENCE = "/ctr/set_reference"      # ctr_interfaces/SetReference
SET_ARCHITECTURE = "/ctr/set_architecture"  # ctr_interfaces/SetArchitecture
REZERO = "/ctr/estimator/rezero"          # std_srvs/Trigger

#: Topics that must never reach the estimator or the controller (they carry the true force).
EVALUATION_ONLY = (TRUE_WRENCH, TRUE_TIP_POSE)

WORLD_FRAME = "world"          # origin at the entry port (the remote centre of motion)
SHAFT_FRAME = "shaft"          # at the entry port, x along the shaft (rotated by q2)
TUBE_BASE_FRAME = "tube_base"  # at the shaft end (q1 along the shaft), x along the shaft

JOINT_NAMES = ("q1", "q2", "q3")  # m, rad, m
MODES = ("realtime", "lockstep")
LOCKSTEP_DEPTH = 100

#: Node names (namespace /ctr) and what each subscribes to, for the launcher's start gate.
NODE_NAMES = ("simulator", "estimator", "controller")
SUBSCRIPTIONS = {
    "estimator": (TIP_POSE, JOINT_STATES),
    "controller": (WRENCH_ESTIMATE, TIP_POSE, JOINT_STATES),
    "simulator": (JOINT_SETPOINT,),
}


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


class RowLog:
    """Rows of numbers a node appends every tick, streamed to a file in blocks.

    What the nodes record for the evaluation of a run (the launcher joins the simulator's truth
    with the controller's references afterwards) without a 1 kHz subscriber in the loop. The file
    is one JSON header line (the column names and ``meta``), then float64 rows; a block of
    ``BLOCK`` rows is written at a time, so a node that is killed loses at most the last block.
    Read it back with :func:`read_row_log`.

    Parameters
    ----------
    columns : sequence of str
    path : path or None
        None keeps nothing (the log is off).
    meta : dict, optional
        JSON-ready facts for the reader (e.g. the names behind codes in a column).
    """

    BLOCK = 250

    def __init__(self, columns, path=None, meta=None):
        import json

        import numpy as np

        self.columns = tuple(columns)
        self._block = np.empty((self.BLOCK, len(self.columns)))
        self._rows = 0
        self.count = 0
        self._file = None
        if path:
            self._file = open(path, "wb")
            header = json.dumps({"columns": self.columns, "meta": meta or {}})
            self._file.write(header.encode() + b"\n")
            self._file.flush()

    def add(self, *values):
        if self._file is None:
            return
        self._block[self._rows] = values
        self._rows += 1
        self.count += 1
        if self._rows == self.BLOCK:
            self.flush()

    def flush(self):
        if self._file is not None and self._rows:
            self._file.write(self._block[:self._rows].tobytes())
            self._file.flush()
            self._rows = 0

    def close(self):
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None


def read_row_log(path):
    """(``{column: ndarray}``, meta) of a :class:`RowLog` file (a torn last row is dropped)."""
    import json

    import numpy as np

    with open(path, "rb") as stream:
        header = json.loads(stream.readline())
        data = stream.read()
    width = len(header["columns"])
    rows = np.frombuffer(data[:len(data) // (8 * width) * 8 * width]).reshape(-1, width)
    return {name: rows[:, i].copy() for i, name in enumerate(header["columns"])}, header["meta"]


def check_mode(mode):
    """``mode`` if it is one of :data:`MODES`; else a ValueError naming the choices."""
    if mode not in MODES:
        raise ValueError(f"mode: expected one of {' | '.join(MODES)}, got {mode!r}")
    return mode


def stream_qos(mode):
    """QoS of the per-tick streams in ``mode`` (publishers and the nodes' own subscriptions)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if check_mode(mode) == "realtime":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def latched_qos():
    """QoS of values published once (``/ctr/contact_time``): reliable, transient-local, depth 1."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def command_qos():
    """QoS of commands (``/ctr/reference``) and slow streams: reliable, volatile, depth 10.

    Matches ``ctr topic pub`` (reliable, transient-local) and any reliable publisher.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def to_stamp(seconds, stamp):
    """Write ``seconds`` (>= 0) into a builtin_interfaces/Time ``stamp``; returns it."""
    nanoseconds = int(round(seconds * 1e9))
    stamp.sec, stamp.nanosec = divmod(nanoseconds, 1_000_000_000)
    return stamp


def from_stamp(stamp):
    """Seconds of a builtin_interfaces/Time."""
    return stamp.sec + stamp.nanosec * 1e-9


def declare(node, name, default, description, *, low=None, high=None, unit="", choices=None,
            length=None):
    """Declare a read-only parameter with a descriptor and range; return its checked value.

    ``default`` may be an ``rclpy.Parameter.Type`` for an array that is empty unless given.
    ``low``/``high`` bound a number (and each element of a number array, checked here since rclpy
    checks scalars only); ``choices`` lists the allowed strings; ``length`` fixes an array's
    length (``None``: any, ``(0, 3)``: empty or 3). Raises InputError naming the parameter.
    """
    import math

    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import ParameterException

    from .validate import InputError

    expected = description
    if low is not None or high is not None:
        expected += f" [{low if low is not None else '-inf'}, {high if high is not None else 'inf'}]"
    if unit:
        expected += f" {unit}"
    if choices:
        expected += f" ({' | '.join(choices)})"
    descriptor = ParameterDescriptor(description=expected, read_only=True)
    if isinstance(default, float) and low is not None and high is not None:
        descriptor.floating_point_range = [FloatingPointRange(from_value=float(low),
                                                              to_value=float(high), step=0.0)]
    elif isinstance(default, int) and not isinstance(default, bool) and low is not None \
            and high is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(low), to_value=int(high), step=0)]
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except ParameterException as err:
        raise InputError(f"parameter {name}: expected {expected} ({err})") from None
    if value is None:  # an array declared by type (rclpy.Parameter.Type), not given
        return []
    is_array = not isinstance(value, (str, bool, int, float))
    values = list(value) if is_array else [value]
    if length is not None and len(values) not in (length if isinstance(length, tuple)
                                                  else (length,)):
        raise InputError(f"parameter {name}: expected {length} values ({expected}), got "
                         f"{len(values)}")
    if choices is not None and value not in choices:
        raise InputError(f"parameter {name}: expected one of {' | '.join(choices)}, got {value!r}")
    if low is not None or high is not None:
        for item in values:
            if not (math.isfinite(item) and (low is None or item >= low) and
                    (high is None or item <= high)):
                raise InputError(f"parameter {name}: expected {expected}, got {value!r}")
    return values if is_array else value


def spin(node):
    """Spin ``node`` until shutdown (or its ``done`` flag) with the lightest executor available.

    rclpy's EventsExecutor dispatches a callback in ~70 us against ~200 us for the
    SingleThreadedExecutor (measured on this machine). Its ``spin()`` busy-waits and starves
    timers in this rclpy (7.1.6), so it is driven with ``spin_once`` instead.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    try:
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor(context=node.context)
    except ImportError:  # an rclpy without it
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while rclpy.ok(context=node.context) and not getattr(node, "done", False):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()


def set_realtime_priority():
    """SCHED_FIFO at ``$CTR_RT_PRIORITY`` (unset or 0: leave the scheduling alone).

    Called before ``rclpy.init`` so that the middleware's threads, created after, inherit it.
    Returns the priority set (0 when none), or raises InputError when the system refuses.
    """
    import os

    from .validate import InputError

    text = os.environ.get("CTR_RT_PRIORITY", "0")
    try:
        priority = int(text)
    except ValueError:
        raise InputError(f"CTR_RT_PRIORITY: expected an integer 0-99, got {text!r}") from None
    if priority <= 0:
        return 0
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as err:
        raise InputError(f"CTR_RT_PRIORITY={priority}: SCHED_FIFO refused ({err})") from None
    return priority


def run_node(factory, args=None):
    """The body of each node's ``main()``: init, build, spin, clean shutdown; returns the exit code.

    A bad parameter or file ends the node with one line naming it (exit code 2).
    """
    import gc
    import sys

    import rclpy

    from .validate import InputError

    name = getattr(factory, "NODE_NAME", "node")
    try:
        set_realtime_priority()
    except InputError as err:
        print(f"[{name}] error: {err}", file=sys.stderr)
        return 2
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        # what exists now (modules, models, caches) is never garbage: keep the collector's
        # pauses out of the ticks
        gc.collect()
        gc.freeze()
        spin(node)
        return getattr(node, "exit_code", 0)
    except (InputError, FileNotFoundError) as err:
        print(f"[{name}] error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:   # Ctrl-C while the node was being built
        return 0
    finally:
        if node is not None:
            node.close()
        rclpy.try_shutdown()
