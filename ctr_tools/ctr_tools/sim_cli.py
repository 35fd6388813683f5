"""``ctr sim run``, ``ctr sim list`` and ``ctr reproduce`` (registered by ctr_controller.cli)."""
from ctr_estimator.estimator import ALL_METHODS
from ctr_tools.cli_util import InputError, add_json_flag, emit, finite_float, output_dir


def register(subparsers):
    sim = subparsers.add_parser(
        "sim", help="closed-loop force/position control without ROS (Ch. 4.5)",
        description="Run the indirect hybrid force/position controller against the simulated "
                    "robot (continuum contact BVP, servos, tracker) without ROS.")
    commands = sim.add_subparsers(dest="sim_command", required=True, metavar="SUBCOMMAND")

    run = commands.add_parser(
        "run", help="run a scenario; write CSV, plot and summary",
        description="Run a scenario (shipped name or YAML path) and write DIR/NAME.csv (time "
                    "series), DIR/NAME.png (Fig. 4.12-style plot) and DIR/NAME.json (summary). "
                    "Errors are true plant force/position against the references, counted "
                    "from evaluation.settle_time after the first contact.")
    run.add_argument("scenario", help="shipped scenario name (see `ctr sim list`) or YAML path")
    run.add_argument("--out", required=True, help="output directory")
    run.add_argument("--duration", type=finite_float, default=None,
                     help="simulated time in s (default: the scenario's)")
    run.add_argument("--estimator", choices=ALL_METHODS, default=None,
                     help="override the scenario's force estimator")
    run.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                     help="override a scenario field by its dotted key, e.g. --set "
                          "tracker.noise=1e-6 --set estimator.method=model (repeatable; "
                          "checked as the file is)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_json_flag(run)
    run.set_defaults(func=_run)

    listing = commands.add_parser("list", help="list the shipped scenarios")
    add_json_flag(listing)
    listing.set_defaults(func=_list)

    reproduce = subparsers.add_parser(
        "reproduce", help="reproduce the thesis tables and figures (Ch. 2-4) into a report",
        description="Regenerate the thesis results side by side with the thesis values: "
                    "writes DIR/report.md, DIR/tables.json and the PNGs.")
    reproduce.add_argument("--out", required=True, help="output directory")
    reproduce.add_argument("--only", choices=("estimator", "controller", "tracker"),
                           action="append",
                           default=None, help="only this part (repeatable)")
    add_json_flag(reproduce)
    reproduce.set_defaults(func=_reproduce)


def _run(args):
    import json

    from ctr_controller.closed_loop import plot, run_scenario, write_csv

    if args.duration is not None and not args.duration > 0.0:
        raise InputError(f"--duration: expected a time > 0 in s, got {args.duration!r}")
    out = output_dir(args.out, "--out")
    from ctr_controller.scenario import load_scenario

    scenario = load_scenario(args.scenario, args.set)
    result = run_scenario(scenario, duration=args.duration,
                          progress=not args.no_progress, estimator_method=args.estimator)
    out.mkdir(parents=True, exist_ok=True)
    name = result.scenario.name
    csv_path, png_path, json_path = (out / f"{name}.{ext}" for ext in ("csv", "png", "json"))
    write_csv(result, csv_path)
    plot(result, png_path)
    summary = dict(result.summary, csv=str(csv_path), plot=str(png_path))
    json_path.write_text(json.dumps(_jsonable(summary), indent=1) + "\n")
    emit(args, _jsonable(summary), _human(summary))


def _jsonable(summary):
    """NaN-free copy (the emitter refuses NaN): undefined numbers become null."""
    import math

    return {key: (None if isinstance(value, float) and not math.isfinite(value) else value)
            for key, value in summary.items()}


def _human(s):
    def micro(value, unit):
        return "n/a" if value is None else f"{value * 1e6:.3f} {unit}"

    lines = [f"{s['scenario']}: {s['architecture']}, {s['working_mode']}, estimator "
             f"{s['estimator']}, k_e = {s['ke_true']:g} N/m, {s['duration']:g} s at "
             f"{s['rate']:g} Hz ({s['steps_per_s']:.0f} ticks/s)"]
    if s["contact_time"] is None:
        lines.append("  no contact: the tip never reached the wall")
    else:
        lines += [
            f"  contact at {s['contact_time']:.3f} s; errors from {s['errors_from']:.3f} s",
            f"  force error (true):      max {micro(s['max_force_error'], 'uN')}, "
            f"rms {micro(s['rms_force_error'], 'uN')}",
            f"  force error (estimated): max {micro(s['max_estimated_force_error'], 'uN')}",
            f"  position error:          max {micro(s['max_position_error'], 'um')}, "
            f"rms {micro(s['rms_position_error'], 'um')}",
            f"  touch-down:              max {micro(s['touchdown_max_force_error'], 'uN')}, "
            f"{micro(s['touchdown_max_position_error'], 'um')}",
            f"  max true force {s['max_true_force'] * 1e3:.4f} mN; k_e used at the end "
            f"{s['ke_final_estimate']:.4g} N/m"]
    limits = ", ".join(f"{k} ({v} ticks)" for k, v in s["saturation_ticks"].items()) or "none"
    lines += [f"  limits that bound: {limits}", f"  wrote {s['csv']}, {s['plot']}"]
    return "\n".join(lines)


def _list(args):
    from ctr_controller.scenario import load_scenario, shipped_scenarios

    names = shipped_scenarios()
    descriptions = {name: load_scenario(name).description for name in names}
    emit(args, {"scenarios": [{"name": n, "description": d} for n, d in descriptions.items()]},
         "\n".join(f"{n:26s} {d}" for n, d in descriptions.items()))


def _reproduce(args):
    from ctr_tools.reproduce import assemble

    parts = tuple(args.only) if args.only else ("estimator", "controller", "tracker")
    result = assemble(args.out, parts=parts, progress=True)
    emit(args, {"report": result["report"], "tables": result["tables_path"],
                "skipped": result["skipped"]},
         f"wrote {result['report']} and {result['tables_path']}" +
         "".join(f"\n  skipped: {note}" for note in result["skipped"]))
