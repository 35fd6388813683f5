"""``ctr prb fit`` and ``ctr prb estimate``: fit a PRB model to a tube, estimate tip wrenches."""
import argparse

from ctr_tools.cli_util import InputError, add_json_flag, emit, finite_float, output_file


def register(subparsers):
    prb = subparsers.add_parser("prb", help="pseudo-rigid-body model: fit it, estimate forces",
                                description="Pseudo-rigid-body model of a tube (Ch. 2) and "
                                            "force estimation from tip deflection (Ch. 3).")
    commands = prb.add_subparsers(dest="prb_command", required=True, metavar="SUBCOMMAND")

    fit = commands.add_parser(
        "fit", help="fit an n-DoF PRB model (Algorithm 2)",
        description="Fit joint stiffnesses by Algorithm 2 over a grid of tip loads and write the "
                    "model (with the tube) to YAML. Loads: --forces F0:F1:NF (N, magnitudes), "
                    "--angles NA (directions on [0, 2 pi)), --moments M0:M1:NM (N m).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    fit.add_argument("tube", help="tube YAML file or shipped tube name (e.g. ctr_inner)")
    fit.add_argument("--dof", type=int, required=True, help="PRB degrees of freedom n >= 1")
    fit.add_argument("--forces", default="0:0.0075:11", help="force magnitudes START:STOP:COUNT, N")
    fit.add_argument("--angles", default="20", help="number of force directions on [0, 2 pi)")
    fit.add_argument("--moments", default="0:0.0002:31", help="tip moments START:STOP:COUNT, N m")
    fit.add_argument("--lengths", default=None,
                     help="exposed lengths L0:L1:NL (m): fit a variable-length model with the "
                          "power law k = kappa q3^-sigma (Eq. 2.18)")
    fit.add_argument("--segments", default=None,
                     help="comma-separated segment lengths in m (sum = tube length); "
                          "default equal segments")
    fit.add_argument("--tip-joint", action="store_true",
                     help="make the last joint an elastic tip joint (dof - 1 links): the better "
                          "PRB of the reproduction, much closer under tip moments")
    fit.add_argument("-o", "--output", required=True, help="model YAML to write")
    add_json_flag(fit)
    fit.set_defaults(func=_fit)

    estimate = commands.add_parser(
        "estimate", help="tip wrench from a tip deflection",
        description="Tip wrench (fx, fy, m) in the tube base frame from the tip deflection "
                    "(measured tip pose minus the unloaded tip pose, base frame).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    estimate.add_argument("model", help="model YAML written by 'ctr prb fit -o'")
    estimate.add_argument("--dx", type=finite_float, default=None, help="tip deflection along x, m")
    estimate.add_argument("--dy", type=finite_float, default=None, help="tip deflection along y, m")
    estimate.add_argument("--dtheta", type=finite_float, default=None, help="tip rotation, rad")
    estimate.add_argument("--deflections", default=None,
                          help="CSV with header dx,dy,dtheta: one deflection a row")
    estimate.add_argument("--q3", type=finite_float, default=None,
                          help="exposed length in m (default: the model's length, or the top "
                               "of a variable-length model's range)")
    estimate.add_argument("--method", default="proposed",
                          choices=("proposed", "constant", "prb_statics", "continuum"))
    estimate.add_argument("--eta", type=finite_float, default=0.5,
                          help="tuning variable of Eq. (3.6)")
    estimate.add_argument("--point-contact", action="store_true",
                          help="the load is a contact force with m = 0: fit (fx, fy) only")
    add_json_flag(estimate)
    estimate.set_defaults(func=_estimate)


def _fit(args):
    import numpy as np

    from ctr_estimator.loads import LoadGrid, parse_range
    from ctr_estimator.prb import fit_prb, fit_variable_length
    from ctr_estimator.prb_io import save_prb
    from ctr_sim.tube import load_tube

    output = output_file(args.output, "-o/--output", (".yaml", ".yml"))  # before the fit
    tube = load_tube(args.tube)
    loads = LoadGrid.from_spec(args.forces, args.angles, args.moments)
    info = {"loads": loads.describe(), "forces": args.forces, "angles": int(args.angles),
            "moments": args.moments}
    if args.lengths is not None:
        if args.segments is not None:
            raise InputError("--segments: not available with --lengths (variable-length models "
                             "use equal segments q3/n)")
        lengths = parse_range(args.lengths, "lengths")
        model = fit_variable_length(tube, args.dof, lengths, loads, progress=not args.json,
                                    tip_joint=args.tip_joint)
        stiffness = model.stiffness_at(model.length_range[1])
        errors = model.samples["errors"][-1]
        info["errors_at_longest"] = errors
        payload = {"k": stiffness.tolist(), "errors": errors,
                   "power_law": {"k1": {"kappa": model.k1_law.kappa, "sigma": model.k1_law.sigma},
                                 "k2": {"kappa": model.k2_law.kappa, "sigma": model.k2_law.sigma}},
                   "length_range": list(model.length_range), "loads": loads.size,
                   "output": args.output}
        text = (f"{args.dof}-DoF variable-length PRB over q3 in [{model.length_range[0]:g}, "
                f"{model.length_range[1]:g}] m, {loads.describe()}\n"
                f"  k1 = {model.k1_law.kappa:.6g} q3^-{model.k1_law.sigma:.6g} N m/rad\n"
                f"  k2 = {model.k2_law.kappa:.6g} q3^-{model.k2_law.sigma:.6g} N m/rad\n"
                f"  errors at q3 = {model.length_range[1]:g} m (Eq. 2.17, %): "
                + ", ".join(f"{k} {v:.4f}" for k, v in errors.items()) + f"\n  wrote {args.output}")
    else:
        segments = None
        if args.segments is not None:
            try:
                segments = np.array([float(v) for v in args.segments.split(",")])
            except ValueError:
                raise InputError(f"segments: expected comma-separated lengths in m, got "
                                 f"{args.segments!r}") from None
        fit = fit_prb(tube, args.dof, loads, segments, progress=not args.json,
                      tip_joint=args.tip_joint)
        model = fit.model
        errors = fit.errors
        info.update({"errors": errors, "seconds": fit.seconds, "dropped_loads": fit.dropped})
        payload = {"k": model.stiffness.tolist(), "errors": errors, "loads": int(loads.size),
                   "dropped_loads": fit.dropped, "seconds": fit.seconds, "output": args.output}
        text = (f"{args.dof}-DoF PRB of {tube.name or args.tube}, {loads.describe()} "
                f"({fit.seconds:.2f} s)\n  k = " + ", ".join(f"{v:.5g}" for v in model.stiffness)
                + " N m/rad\n  errors (Eq. 2.17, %): "
                + ", ".join(f"{k} {v:.4f}" for k, v in errors.items())
                + f"\n  {fit.message}\n  wrote {args.output}")
    output.parent.mkdir(parents=True, exist_ok=True)
    save_prb(output, model, info)
    emit(args, payload, text)


def _read_deflections(path):
    import csv

    import numpy as np

    with open(path, newline="", encoding="utf-8") as stream:
        reader = csv.DictReader(stream)
        header = [name.strip() for name in (reader.fieldnames or [])]
        if header[:3] != ["dx", "dy", "dtheta"] or len(header) != 3:
            raise InputError(f"deflections: expected the header 'dx,dy,dtheta' in {path}, got "
                             f"{','.join(header)!r}")
        rows = []
        for line, row in enumerate(reader, start=2):
            try:
                rows.append([float(row[key]) for key in reader.fieldnames])
            except (TypeError, ValueError):
                raise InputError(f"deflections: line {line} of {path}: expected three numbers "
                                 f"(m, m, rad)") from None
    if not rows:
        raise InputError(f"deflections: {path} has no rows")
    return np.array(rows)


def _estimate(args):
    import numpy as np

    from ctr_estimator.estimator import ForceEstimator
    from ctr_estimator.prb import VariableLengthPRB

    single = [args.dx, args.dy, args.dtheta]
    if args.deflections is None:
        if any(v is None for v in single):
            raise InputError("--dx, --dy, --dtheta: give all three (m, m, rad), or "
                             "--deflections FILE.csv")
        deflections = np.array([single], dtype=float)
    elif any(v is not None for v in single):
        raise InputError("--deflections: give either a CSV file or --dx/--dy/--dtheta, not both")
    else:
        deflections = _read_deflections(args.deflections)
    from ctr_estimator.prb_io import load_prb

    estimator = ForceEstimator(load_prb(args.model), method=args.method, eta=args.eta,
                               point_contact=args.point_contact)
    model = estimator.model
    q3 = args.q3
    if q3 is None:
        q3 = model.length_range[1] if isinstance(model, VariableLengthPRB) else model.length
    unloaded = estimator.unloaded_tip(q3)
    results, previous = [], None
    for deflection in deflections:
        result = estimator.estimate(unloaded + deflection, q3, warm_start=previous)
        previous = result if result.valid else previous
        results.append(result)

    def entry(result):
        if result.valid:
            return {"fx": float(result.wrench[0]), "fy": float(result.wrench[1]),
                    "m": float(result.wrench[2])}
        return {"fx": None, "fy": None, "m": None, "valid": False, "message": result.message}

    if args.deflections is None:
        result = results[0]
        if not result.valid:
            raise InputError(f"estimate failed: {result.message}")
        emit(args, entry(result),
             f"fx = {result.wrench[0] * 1e3:.6g} mN, fy = {result.wrench[1] * 1e3:.6g} mN, "
             f"m = {result.wrench[2] * 1e6:.6g} mN.mm  ({args.method}, q3 = {q3:g} m)")
        return 0
    lines = ["fx_N,fy_N,m_Nm"] + [
        ",".join(f"{v:.9g}" for v in r.wrench) if r.valid else f"nan,nan,nan  # {r.message}"
        for r in results]
    emit(args, {"estimates": [entry(r) for r in results]}, "\n".join(lines))
    return 0 if all(r.valid for r in results) else 1
