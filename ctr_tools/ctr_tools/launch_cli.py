"""``ctr launch`` and ``scripts/launch.py``: the command line of the bring-up's launcher.

``scripts/launch.py SCENARIO`` and ``ctr launch SCENARIO`` turn the scenario (a shipped name or a
YAML path) into per-node parameter files (:mod:`ctr_bringup.parameters`), start the three nodes in
a ROS domain of their own (:mod:`ctr_bringup.processes`), supervise them and report
(:mod:`ctr_bringup.supervision`), and evaluate the run from the nodes' logs
(:mod:`ctr_bringup.evaluation`).

Modes: ``--realtime`` (default) ticks at the scenario's rate on wall time, with the nodes at real-
time scheduling priority when the system allows it (``--rt-priority``); ``--lockstep`` advances the
simulation only when the controller has answered each tick, which reproduces ``ctr sim run``
exactly."""
from __future__ import annotations

import argparse
import sys

from ctr_bringup.launcher import launch as run_launch
from ctr_bringup.parameters import COMPOSITIONS
from ctr_bringup.supervision import DEFAULT_RT_PRIORITY, MAX_RESTARTS
from ctr_bringup.viewer_foxglove import DEFAULT_ADDRESS, parse_address
from ctr_tools.cli_util import InputError, Parser, add_json_flag, emit, finite_float, output_dir


def _foxglove_address(text):
    try:
        return parse_address(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The command line of ``ctr launch`` / ``scripts/launch.py``."""
    parser.add_argument("scenario", help="shipped scenario name (ctr sim list) or YAML path")
    parser.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                        help="override a scenario field by its dotted key, e.g. --set "
                             "tracker.noise=1e-6 (repeatable; checked as the file is)")
    parser.add_argument("--record", metavar="DIR", default=None,
                        help="record every graph topic into this new rosbag2 (MCAP) directory")
    parser.add_argument("--foxglove", nargs="?", const="%s:%d" % DEFAULT_ADDRESS, default=None,
                        type=_foxglove_address, metavar="[HOST:]PORT",
                        help="watch the run live: serve it to Foxglove on this address (default "
                             "%s:%d; layout: ctr_bringup/config/foxglove_layout.json) and publish "
                             "/ctr/markers, /tf, /tf_static" % DEFAULT_ADDRESS)
    parser.add_argument("--duration", type=finite_float, default=None, metavar="S",
                        help="simulated time to run in s (default: the scenario's)")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--realtime", dest="mode", action="store_const", const="realtime",
                      help="tick on wall time at the scenario's rate (default)")
    mode.add_argument("--lockstep", dest="mode", action="store_const", const="lockstep",
                      help="tick when the controller has answered: deterministic, = ctr sim run")
    parser.set_defaults(mode="realtime")
    parser.add_argument("--domain-id", type=int, default=None, metavar="N",
                        help="ROS domain (0-232; default: a fresh one, printed at start)")
    parser.add_argument("--nodes", default=None, metavar="LIST",
                        help="run only these nodes here (comma list of simulator, estimator, "
                             "controller; default: all), the others on another computer with "
                             "the same --domain-id and --run-id (README 'Across machines')")
    parser.add_argument("--run-id", default=None, metavar="ID",
                        help="identity of the run, given to every node (default: a fresh one; "
                             "required with --nodes)")
    parser.add_argument("--compose", nargs="?", const="sensing", choices=tuple(COMPOSITIONS),
                        default=None, metavar="{" + ",".join(COMPOSITIONS) + "}",
                        help="nodes in one process, their inputs handed over by call (a death "
                             "ends the run): 'sensing' (the default) the estimator and the "
                             "controller, one hop less; 'loop' all three, one real-time pass per "
                             "tick with no middleware in the loop (real time only)")
    parser.add_argument("--respawn", action="store_true",
                        help="restart a dead estimator or controller instead of stopping "
                             f"(at most {MAX_RESTARTS} times each)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="P",
                        help="SCHED_FIFO priority of the nodes, 0: normal scheduling (default: "
                             f"{DEFAULT_RT_PRIORITY} in real-time mode when allowed, else 0)")
    parser.add_argument("--run-dir", default=None, metavar="DIR",
                        help="keep the parameter files, node statistics and scenario here "
                             "(default: a temporary directory, removed at the end)")
    add_json_flag(parser)


def _human(report):
    def micro(value, unit):
        return "n/a" if value is None else f"{value * 1e6:.3f} {unit}"

    lines = [f"{report['scenario']} on the ROS graph ({report['mode']}, domain "
             f"{report['domain_id']}): {'complete' if report['completed'] else 'stopped early'}"]
    if report.get("max_force_error") is not None:
        lines += [f"  errors from t = {report['errors_from']:.3f} s (first contact "
                  f"{report['contact_time']:.3f} s + settle):",
                  f"    force    max {micro(report['max_force_error'], 'uN')}, rms "
                  f"{micro(report['rms_force_error'], 'uN')}   (true force vs desired)",
                  f"    position max {micro(report['max_position_error'], 'um')}, rms "
                  f"{micro(report['rms_position_error'], 'um')}",
                  f"    feedback max {micro(report['max_estimated_force_error'], 'uN')}"
                  "   (estimated force vs desired)"]
    elif "steps" in report:
        lines.append("  no tracking errors: no contact after the settle time")
    timing = report.get("timing")
    if timing and timing.get("latency_p50") is not None:
        lines.append(f"  loop: {timing['rate']:.1f} Hz (asked {timing['rate_requested']:g}), "
                     f"latency p50 {timing['latency_p50'] * 1e3:.3f} ms, p99 "
                     f"{timing['latency_p99'] * 1e3:.3f} ms, max {timing['latency_max'] * 1e3:.3f}"
                     f" ms; missed cycles {timing['missed_cycles']}, late {timing['late']}"
                     + ("" if timing.get("host_steal_s") is None else
                        f"; CPU the hypervisor took meanwhile {timing['host_steal_s'] * 1e3:.0f}"
                        " ms"))
    if timing and timing.get("pass_p50") is not None:
        lines.append(f"  passes of the real-time clock: p50 {timing['pass_p50'] * 1e6:.0f} us, p99 "
                     f"{timing['pass_p99'] * 1e6:.0f} us, max {timing['pass_max'] * 1e3:.2f} ms;"
                     f" {timing['passes_over_period']} longer than the period; "
                     f"{timing['missed_waiting']} cycles missed while it waited, "
                     f"{timing['missed_in_slack']} behind its slack, "
                     f"{timing['missed_stalled']} lost while the host or interrupts held its CPU")
    if report.get("rate_ok") is False and report["mode"] == "realtime":
        lines.append("  rate_ok: false: the loop did not keep its rate (rate or missed cycles "
                     "above the limits): its figures are not those of a 1 kHz loop")
    if timing and timing.get("lockstep_timeouts"):
        lines.append(f"  lockstep: {timing['lockstep_timeouts']} ticks advanced without an answer:"
                     " this run is not deterministic")
    lines.append("  topic                          published   recorded")
    for name, entry in report["topics"].items():
        if entry["published"] is None and entry["recorded"] is None:
            continue
        recorded = "-" if entry["recorded"] is None else entry["recorded"]
        published = "-" if entry["published"] is None else entry["published"]
        lines.append(f"  {name:30s} {published:>9}   {recorded:>8}")
    for death in report["deaths"]:
        lines.append(f"  node {death['node']} died (exit code {death['exit_code']})")
    return "\n".join(lines)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "launch", help="run the node graph on a scenario (simulator, estimator, controller)",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    parser.set_defaults(func=launch)


def recorded_counts(bag) -> dict:
    """{topic: messages} read back from the bag ``bag``."""
    from ctr_tools.bag import bag_summary

    return {t["name"]: t["count"] for t in bag_summary(bag)["topics"]}


#: Command-line options that set a node parameter: a range error names the option.
OPTION_OF_PARAMETER = {"duration": "--duration"}


class _DryDeclarations:
    """Stands in for a node while its ``_declare_parameters`` runs, before any node starts: each
    parameter takes the value the launch would give it, and :func:`ctr_graph.runtime.declare`
    checks it against the node's own declared range, as it will when the node starts."""

    def __init__(self, values: dict):
        self._values = values

    def add_on_set_parameters_callback(self, callback) -> None:
        """Nothing changes while checking."""

    def declare_parameter(self, name, default, descriptor):
        from types import SimpleNamespace

        from rclpy.parameter import Parameter

        unset = None if isinstance(default, Parameter.Type) else default
        return SimpleNamespace(value=self._values.get(name, unset))


def _node_classes() -> dict:
    """{node name: node class} of the nodes whose parameters can be checked without ROS."""
    from ctr_sim.simulator_node import SimulatorNode

    return {"simulator": SimulatorNode}


def _check_paths(args) -> None:
    from pathlib import Path

    if args.run_dir is not None:
        output_dir(args.run_dir, "--run-dir")
    if args.record is not None and Path(args.record).exists():
        raise InputError(f"--record: {args.record!r} exists; give a new directory")
    if args.record is not None:
        output_dir(args.record, "--record")


def check_launch(args) -> argparse.Namespace:
    """Check everything the launch is given before any node starts: the options, the paths, the
    scenario and the parameters every node would get (against the ranges the nodes declare).

    Returns ``args`` with the scenario loaded (so the run uses what was checked)."""
    import tempfile

    from ctr_bringup.parameters import node_parameters
    from ctr_controller.scenario import load_scenario
    from ctr_graph.errors import GraphInputError

    _check_paths(args)
    if args.duration is not None and not args.duration > 0:
        raise InputError(f"--duration: expected a time > 0 in s, got {args.duration:g}")
    scenario = load_scenario(args.scenario, getattr(args, "set", None))
    duration = scenario.duration if args.duration is None else args.duration
    with tempfile.TemporaryDirectory(prefix="ctr-launch-check-") as scratch:
        parameters = node_parameters(scenario, args.mode, duration, scratch,
                                     args.record is not None)
        for node, cls in _node_classes().items():
            try:
                cls._declare_parameters(_DryDeclarations(parameters[node]))
            except GraphInputError as err:
                name = str(err).split(":", 1)[0].removeprefix("parameter ")
                option = OPTION_OF_PARAMETER.get(name)
                prefix = f"{option}: " if option else ""
                raise InputError(f"{prefix}{node} {err}") from None
    return argparse.Namespace(**{**vars(args), "scenario": scenario})


def launch(args) -> int:
    """The ``ctr launch`` handler: check, run, print the report (``--json``: one object)."""
    code, report = run_launch(check_launch(args), recorded_counts)
    if report is not None:
        emit(args, report, _human(report))
    return code


def main(argv=None):
    """``scripts/launch.py``."""
    from ctr_tools.cli_util import run

    parser = Parser(prog="launch.py", description=__doc__,
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(parser)
    return run(launch, parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
