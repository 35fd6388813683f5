"""Run the node graph on a scenario: simulator, estimator and controller as separate processes.

``scripts/launch.py SCENARIO`` and ``ctr launch SCENARIO`` (the command:
:mod:`ctr_tools.launch_cli`) turn the scenario (a shipped name or a YAML path) into per-node
parameter files (:mod:`ctr_bringup.parameters`), start the three nodes in a ROS domain of their own
(:mod:`ctr_bringup.processes`), supervise them and report (:mod:`ctr_bringup.supervision`), and
evaluate the run from the nodes' logs (:mod:`ctr_bringup.evaluation`).

Modes: ``--realtime`` (default) ticks at the scenario's rate on wall time, with the nodes at real-
time scheduling priority when the system allows it (``--rt-priority``); ``--lockstep`` advances the
simulation only when the controller has answered each tick, which reproduces ``ctr sim run``
exactly."""
from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

from ctr_sim.validate import InputError

from .parameters import fresh_domain_id, node_parameters  # noqa: F401  (the bring-up's API)
from .processes import Output
from .supervision import Launch


def launch(args, recorded_counts=None) -> tuple:
    """Run the graph as ``args`` say (``ctr launch``'s options); returns (exit code, report).

    ``recorded_counts``: see :meth:`ctr_bringup.supervision.Launch.report`.
    """
    from ctr_controller.scenario import load_scenario

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration: expected a time > 0 in s, got {args.duration!r}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise InputError(f"--domain-id: expected an integer in [0, 232], got {args.domain_id}")
    if args.record is not None and Path(args.record).exists():
        raise InputError(f"--record: {args.record!r} exists; give a new directory")
    if args.rt_priority is not None and not 0 <= args.rt_priority <= 99:
        raise InputError(f"--rt-priority: expected 0 (off) to 99, got {args.rt_priority}")
    scenario = load_scenario(args.scenario)
    output = Output()
    temporary = None
    if args.run_dir is None:
        temporary = tempfile.TemporaryDirectory(prefix="ctr-launch-")
        run_dir = Path(temporary.name)
    else:
        run_dir = Path(args.run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
    try:
        try:
            run = Launch(args, scenario, run_dir, output)
        except KeyboardInterrupt:   # Ctrl-C while preparing: nothing runs yet
            print("ctr launch: interrupted", file=sys.stderr)
            return 130, None
        code = run.run()
        report = run.report(recorded_counts)
    finally:
        if temporary is not None:
            temporary.cleanup()
    return code, report
