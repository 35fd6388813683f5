"""``ctr study tracker``: the force-control-with-a-real-tracker study on its own."""
from ctr_tools.cli_util import InputError, add_json_flag, emit, finite_float, output_dir


def register(subparsers):
    study = subparsers.add_parser(
        "study", help="studies beyond the thesis (tracker noise, bounds, robustness)",
        description="Studies beyond the thesis's set-up.")
    commands = study.add_subparsers(dest="study_command", required=True, metavar="STUDY")
    tracker = commands.add_parser(
        "tracker", help="RMS force error against tracker noise, bounds, presets, robustness",
        description="Run the closed loop for tracker noise from 0 to 100 um with each "
                    "estimator on case1-soft-a, case1-hard and case2-soft, the tracker presets "
                    "and the model != reality cases; write DIR/tracker_study.md, "
                    "DIR/tracker_study.json and DIR/tracker_study.png.")
    tracker.add_argument("--out", required=True, help="output directory")
    tracker.add_argument("--duration", type=finite_float, default=None,
                         help="simulated seconds per run (default: the study's)")
    tracker.add_argument("--workers", type=int, default=None,
                         help="worker processes (default: the study's, 2)")
    tracker.add_argument("--quick", action="store_true",
                         help="the small grid of the tests (one scenario, two noise levels)")
    tracker.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(tracker)
    tracker.set_defaults(func=_tracker)
    planar = commands.add_parser(
        "planar", help="the planar estimator and controller against a spatial plant",
        description="Run case1-soft-a and case1-hard with the planar estimator and controller "
                    "against the spatial plant (rotation joint off by 0, 1, 2, 5 deg; a wall "
                    "tilted out of the plane); write DIR/planar_study.md and "
                    "DIR/planar_study.json.")
    planar.add_argument("--out", required=True, help="output directory")
    planar.add_argument("--duration", type=finite_float, default=None,
                        help="simulated seconds per run (default: the study's, 3)")
    planar.add_argument("--quick", action="store_true",
                        help="the small grid of the tests (one scenario, 0 and 1 deg)")
    planar.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(planar)
    planar.set_defaults(func=_planar)


def _tracker(args):
    import json
    from dataclasses import replace

    from ctr_tools.reproduce import study_tracker
    from ctr_tools.reproduce.common import json_safe

    size = study_tracker.QUICK if args.quick else study_tracker.FULL
    if args.duration is not None:
        if not 0.0 < args.duration <= 3600.0:
            raise InputError(f"--duration: expected a time in (0, 3600] s, got "
                             f"{args.duration!r}")
        size = replace(size, duration=args.duration)
    if args.workers is not None:
        if not 1 <= args.workers <= 64:
            raise InputError(f"--workers: expected an integer in [1, 64], got {args.workers}")
        size = replace(size, workers=args.workers)
    out = output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    tables = study_tracker.run_study(out, size, progress=not args.no_progress)
    text, _ = study_tracker.markdown(tables)
    (out / "tracker_study.md").write_text(text)
    (out / "tracker_study.json").write_text(json.dumps(json_safe(tables), indent=1) + "\n")
    emit(args, {"markdown": str(out / "tracker_study.md"),
                "tables": str(out / "tracker_study.json"),
                "plot": str(out / tables["plot"]),
                "max_true_force": tables["max_true_force"]},
         f"wrote {out / 'tracker_study.md'}, {out / 'tracker_study.json'} and "
         f"{out / tables['plot']}")


def _planar(args):
    import json
    from dataclasses import replace

    from ctr_tools.reproduce import study_planar
    from ctr_tools.reproduce.common import json_safe

    size = study_planar.QUICK if args.quick else study_planar.FULL
    if args.duration is not None:
        if not 0.0 < args.duration <= 3600.0:
            raise InputError(f"--duration: expected a time in (0, 3600] s, got "
                             f"{args.duration!r}")
        size = replace(size, duration=args.duration)
    out = output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    tables = study_planar.run_study(size, progress=not args.no_progress)
    (out / "planar_study.md").write_text(study_planar.markdown(tables))
    (out / "planar_study.json").write_text(json.dumps(json_safe(tables), indent=1) + "\n")
    emit(args, {"markdown": str(out / "planar_study.md"),
                "tables": str(out / "planar_study.json")},
         f"wrote {out / 'planar_study.md'} and {out / 'planar_study.json'}")
