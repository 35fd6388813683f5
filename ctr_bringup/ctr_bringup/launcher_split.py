"""One graph over two computers: which nodes a launch runs here, and the run's identity.

``scripts/launch.py SCENARIO --nodes simulator --domain-id N --run-id ID`` on the robot's
computer and ``--nodes estimator,controller --domain-id N --run-id ID`` on the workstation form
one graph: the same domain, the same run identity (every node runs in the run's namespace,
``ctr_graph.topics.run_namespace``), discovery across the subnet
(``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, the default of a split launch) or to named peers
(``ROS_STATIC_PEERS``). The half without the simulator ends
when the simulator has ticked and left the graph. README "Across machines" lists the firewall
ports (:func:`rtps_ports`).
"""
from __future__ import annotations

import re
import secrets

from ctr_graph import topics
from ctr_sim.validate import InputError

from .parameters import DISCOVERY_PORT_BASE, DOMAIN_PORT_GAIN

RUN_ID = re.compile(r"[A-Za-z0-9_]{1,64}")   # a token of a ROS namespace
#: RTPS port offsets (DDS-RTPS 2.x, sec. 9.6.1.1): d0 multicast discovery, d1 unicast discovery
#: (+ PARTICIPANT_GAIN per participant), d2 multicast user data, d3 unicast user data.
DISCOVERY_MULTICAST_OFFSET, DISCOVERY_UNICAST_OFFSET = 0, 10
USER_MULTICAST_OFFSET, USER_UNICAST_OFFSET = 1, 11
PARTICIPANT_GAIN = 2


def local_nodes(text: str | None) -> tuple:
    """The nodes of ``--nodes`` (comma list; None or empty: all three), in the graph's order."""
    if not text:
        return topics.NODE_NAMES
    names = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in names if name not in topics.NODE_NAMES]
    if unknown or not names:
        raise InputError(f"--nodes: expected a comma list of {', '.join(topics.NODE_NAMES)}, "
                         f"got {text!r}")
    return tuple(name for name in topics.NODE_NAMES if name in names)


def run_identity(run_id: str | None, split: bool) -> str:
    """``--run-id`` checked (letters, digits, '_'; at most 64); a fresh one when not given,
    except for a split graph, whose halves must be given the same."""
    if run_id is None:
        if split:
            raise InputError("--run-id: required with --nodes (the same on every computer)")
        return secrets.token_hex(6)
    if not RUN_ID.fullmatch(run_id):
        raise InputError(f"--run-id: expected 1-64 letters, digits or '_', got {run_id!r}")
    return run_id


def rtps_ports(domain: int, participants: int) -> dict:
    """UDP ports the graph's DDS participants of one computer may use on ``domain``:
    {"multicast": [discovery, user data], "unicast": [port, ...]} (open them in a firewall)."""
    base = DISCOVERY_PORT_BASE + DOMAIN_PORT_GAIN * domain
    unicast = []
    for participant in range(participants):
        offset = PARTICIPANT_GAIN * participant
        unicast += [base + DISCOVERY_UNICAST_OFFSET + offset, base + USER_UNICAST_OFFSET + offset]
    return {"multicast": [base + DISCOVERY_MULTICAST_OFFSET, base + USER_MULTICAST_OFFSET],
            "unicast": unicast}
