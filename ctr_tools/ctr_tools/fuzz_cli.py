"""``ctr fuzz``: random valid and invalid scenarios through the ``ctr sim run`` machinery."""
from ctr_tools.cli_util import InputError, add_json_flag, emit, finite_float, output_file


def register(subparsers):
    fuzz = subparsers.add_parser(
        "fuzz", help="random scenarios through ctr sim run; count crashes, NaN, overshoots",
        description="Run random valid scenarios (tubes, k_e 1-1e7 N/m, trajectories, gains, "
                    "tracker noise, joint limits) and random invalid ones through the "
                    "scenario reader and the closed loop, each under a time budget, and count "
                    "crashes, nan, over_ceiling, unbounded and invalid_accepted (definitions: "
                    "ctr_tools/ctr_tools/fuzz.py). Exit 1 when any is not zero. "
                    "--replay SEED reruns one case and prints its scenario.")
    fuzz.add_argument("--runs", type=int, default=100, help="number of cases (default 100)")
    fuzz.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    fuzz.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    fuzz.add_argument("--replay", type=int, default=None, metavar="SEED",
                      help="run the one case of this case seed (as listed in failures)")
    fuzz.add_argument("--save", default=None, metavar="FILE",
                      help="with --replay: write the case's scenario file (YAML) here")
    fuzz.add_argument("--load-budget", type=finite_float, default=20.0, metavar="S",
                      help="CPU time for reading a scenario and its PRB model (default 20 s)")
    fuzz.add_argument("--tick-budget", type=finite_float, default=0.01, metavar="S",
                      help="mean CPU time per tick of a run (default 0.01 s)")
    fuzz.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_json_flag(fuzz)
    fuzz.set_defaults(func=_fuzz)


def _fuzz(args):
    from ctr_tools.fuzz import COUNTERS, Budget, FuzzError

    for name in ("load_budget", "tick_budget"):
        if not getattr(args, name) > 0.0:
            raise InputError(f"--{name.replace('_', '-')}: expected a time > 0 in s, got "
                             f"{getattr(args, name)!r}")
    if args.jobs < 1:
        raise InputError(f"--jobs: expected an integer >= 1, got {args.jobs!r}")
    if args.save is not None and args.replay is None:
        raise InputError("--save: only with --replay SEED")
    budget = Budget(load_s=args.load_budget, tick_s=args.tick_budget)
    try:
        if args.replay is not None:
            return _replay(args, budget)
        from ctr_tools.fuzz import fuzz

        report = fuzz(args.runs, args.seed, jobs=args.jobs, budget=budget,
                      progress=not args.no_progress)
    except FuzzError as err:
        raise SystemExit(f"ctr fuzz: error: {err}") from None
    emit(args, _finite_or_null(report), _human(report))
    return 1 if any(report[name] for name in COUNTERS) else 0


def _replay(args, budget):
    import yaml

    from ctr_tools.fuzz import printable, replay
    from ctr_tools.fuzz_cases import make_case, scenario_bytes

    if args.replay < 0:
        raise InputError(f"--replay: expected a case seed >= 0, got {args.replay!r}")
    if args.save is not None:
        case = make_case(args.replay)
        if case.file == "directory":
            raise InputError("--save: this case's scenario is a directory, not a file")
        output_file(args.save, "--save").write_bytes(scenario_bytes(case))
    case, outcome = replay(args.replay, budget)
    payload = {"case": printable(case.to_dict()), "outcome": _finite_or_null(outcome)}
    text = yaml.safe_dump(printable(case.to_dict()), sort_keys=False) + \
        f"outcome: {outcome['reason'] or 'ok'}" + \
        (f"\nrejected: {outcome['rejected']}" if outcome["rejected"] else "")
    emit(args, payload, text)
    return 1 if outcome["classes"] else 0


def _finite_or_null(obj):
    import math

    if isinstance(obj, dict):
        return {k: _finite_or_null(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite_or_null(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _human(report):
    from ctr_tools.fuzz import COUNTERS

    lines = [f"{report['runs']} cases ({report['valid_runs']} valid, {report['invalid_runs']} "
             f"invalid) in {report['elapsed_s']:.0f} s: " +
             ", ".join(f"{name} {report[name]}" for name in COUNTERS),
             f"  valid runs that touched the wall {report['contact_runs']}, where the ceiling "
             f"bound {report['ceiling_active_runs']}; valid cases refused "
             f"{report['valid_rejected']}"]
    lines += [f"  seed {f['seed']}: {f['label']}: {f['reason']}" for f in report["failures"]]
    return "\n".join(lines)
