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

from .errors import GraphInputError

NAMESPACE = "/ctr"
#: A launched run's nodes live in ``/ctr/run_<id>`` (``-r __ns:=...``): the run's identity, which
#: the start gate and the nodes check so that a graph acts only on its own messages.
RUN_PREFIX = "run_"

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
# The viewer's (ctr_bringup.viewer_node): ROS conventions for RViz and any tf listener.
TF = "/tf"                                # tf2_msgs/TFMessage: world->shaft->tube_base->tip
TF_STATIC = "/tf_static"                  # tf2_msgs/TFMessage, latched: world->wall
MARKERS = "/ctr/markers"                  # visualization_msgs/MarkerArray, world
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
TIP_FRAME = "tip"              # at the tracked tip, x along the tip tangent
WALL_FRAME = "wall"            # on the wall's free surface (world X = wall_x), axes as world

JOINT_NAMES = ("q1", "q2", "q3")  # m, rad, m
MODES = ("realtime", "lockstep")
LOCKSTEP_DEPTH = 100
#: Messages a real-time publisher keeps for sending (``publisher_qos``): 0.1 s at 1 kHz, so a
#: sender that stalls that long loses none; its readers keep one.
PUBLISHER_DEPTH = 100

#: The graph's wiring, the one definition the nodes' start gate, the launcher, the recorder and the
#: tests read: what each node (namespace /ctr) publishes and subscribes to.
NODE_NAMES = ("simulator", "estimator", "controller")
PUBLISHES = {
    "simulator": (JOINT_STATES, TIP_POSE, TRUE_WRENCH, TRUE_TIP_POSE, CLOCK, TUBE_SHAPE,
                  LOOP_TIMING),
    "estimator": (WRENCH_ESTIMATE, ESTIMATED_WRENCH, TIP_DEFLECTION),
    "controller": (JOINT_SETPOINT, CONTROLLER_STATUS, CONTACT_TIME),
}
SUBSCRIBES = {
    "simulator": (JOINT_SETPOINT,),
    "estimator": (TIP_POSE, JOINT_STATES),
    "controller": (WRENCH_ESTIMATE, JOINT_STATES, REFERENCE),
}
#: The per-tick streams people watch. Each has a copy on ``/ctr/view/<name>`` (:func:`view_topic`),
#: at most :data:`VIEW_RATE` messages per second of wall time, sent only while someone reads it
#: (``ctr_graph.runtime.Viewed``): a viewer reads the copies, so it neither wakes the 1 kHz
#: evaluation publishers nor adds a reader to the loop's own streams.
VIEWED = (TIP_POSE, TRUE_TIP_POSE, TRUE_WRENCH, CONTROLLER_STATUS, JOINT_STATES)
VIEW_PREFIX = "/ctr/view"
VIEW_RATE = 200.0   # Hz


def view_topic(topic: str) -> str:
    """The copy of a :data:`VIEWED` stream: ``/ctr/tip_pose`` -> ``/ctr/view/tip_pose``."""
    return f"{VIEW_PREFIX}/{topic.rsplit('/', 1)[1]}"


def is_view(topic: str) -> bool:
    return topic.startswith(VIEW_PREFIX + "/")


#: The viewer (Foxglove stream, markers, frames) is no loop node: it reads the view copies
#: best-effort, keep-last 1, and only once the loop's own subscriptions are there, so the start
#: gate (:func:`required_subscriptions`) never counts it and nothing waits for it.
VIEWER_NODE = "ctr_viewer"
VIEWER_SUBSCRIBES = (TUBE_SHAPE,) + tuple(view_topic(topic) for topic in VIEWED)
VIEWER_PUBLISHES = (TF, TF_STATIC, MARKERS)
#: Nodes on simulation time in lockstep mode (they subscribe to /clock there).
SIM_TIME_NODES = ("estimator", "controller")
#: The per-tick answers the simulator waits for before it starts the clock.
LOOP_OUTPUTS = (WRENCH_ESTIMATE, JOINT_SETPOINT, CONTROLLER_STATUS)
#: Every topic of a run: what the nodes publish and what users send in (recorded by --record).
GRAPH_TOPICS = tuple(dict.fromkeys(
    [topic for name in NODE_NAMES for topic in PUBLISHES[name]] + [REFERENCE, "/rosout"]))
#: The compositions of loop nodes in one process (``ctr launch --compose NAME``,
#: ``ctr_bringup.composed``) and what each node there gets in-process, not from the graph:
#: ``sensing`` the estimator and the controller (the estimator takes the joint states and
#: hands them on); ``loop`` all three, one real-time thread from measurement to setpoint.
COMPOSED_INPUTS = {
    "sensing": {"controller": (JOINT_STATES, WRENCH_ESTIMATE)},
    "loop": {"simulator": (JOINT_SETPOINT,), "estimator": (TIP_POSE, JOINT_STATES),
             "controller": (JOINT_STATES, WRENCH_ESTIMATE)}}
#: Slow topics the launcher's monitor listens to.
MONITORED = (LOOP_TIMING, CONTACT_TIME)


def run_namespace(run_id: str) -> str:
    """The node namespace of run ``run_id`` ("" : no run identity, plain ``/ctr``)."""
    if not run_id:
        return NAMESPACE
    if not run_id.replace("_", "").isalnum():
        raise GraphInputError(f"run id: expected letters, digits or '_', got {run_id!r}")
    return f"{NAMESPACE}/{RUN_PREFIX}{run_id}"


def run_of(namespace: str) -> str:
    """The run id of a node namespace ("" for ``/ctr`` and anything else)."""
    prefix = f"{NAMESPACE}/{RUN_PREFIX}"
    return namespace[len(prefix):] if namespace.startswith(prefix) else ""


#: rmw's node name of an endpoint whose participant has not said (yet) which node it belongs to.
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def is_foreign(namespace: str, own_namespace: str) -> bool:
    """True for a ctr node of another run (or of no run) than ``own_namespace``'s.

    Tools (recorders, ``ctr topic``, viewers) live outside ``/ctr`` and are never foreign.
    """
    ctr = namespace == NAMESPACE or namespace.startswith(NAMESPACE + "/")
    return ctr and namespace != own_namespace


def required_subscriptions(mode: str, recording: bool, monitored: bool,
                           composition: str | None = None) -> dict:
    """{topic: subscriptions} that must be matched before a run starts, from the wiring.

    ``recording``: a recorder subscribes to every published topic; ``monitored``: the launcher
    listens to :data:`MONITORED`; ``composition``: nodes share a process and take
    :data:`COMPOSED_INPUTS` from each other there, not from the graph.
    """
    in_process = COMPOSED_INPUTS[composition] if composition else {}
    counts = {topic: 0 for name in NODE_NAMES for topic in PUBLISHES[name]}
    for name in NODE_NAMES:
        for topic in SUBSCRIBES[name]:
            if topic in counts and topic not in in_process.get(name, ()):
                counts[topic] += 1
    if check_mode(mode) == "lockstep":
        counts[CLOCK] += len(SIM_TIME_NODES)
    for topic in counts:
        counts[topic] += int(recording) + int(monitored and topic in MONITORED)
    return {topic: n for topic, n in counts.items() if n > 0 and topic != CONTACT_TIME}


def check_mode(mode):
    """``mode`` if it is one of :data:`MODES`; else an GraphInputError naming the choices."""
    if mode not in MODES:
        raise GraphInputError(f"mode: expected one of {' | '.join(MODES)}, got {mode!r}")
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


def publisher_qos(mode):
    """QoS of the nodes' per-tick publishers: :func:`stream_qos`, but in real time the writer
    keeps the last :data:`PUBLISHER_DEPTH` messages, so a middleware that sends them from its
    own thread (``ctr_bringup.control_loop``) never drops one it has not sent yet."""
    qos = stream_qos(mode)
    qos.depth = max(qos.depth, PUBLISHER_DEPTH)
    return qos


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


