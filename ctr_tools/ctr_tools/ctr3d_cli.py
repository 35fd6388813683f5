"""``ctr ctr3d``: the spatial multi-tube CTR from the command line.

Lists are comma-separated (``--alpha 0,3.14 --beta -0.02,-2e-3``); a list that starts with a
minus sign may follow its flag with a space.
"""
import math
import re

from ctr_sim.validate import InputError
from ctr_tools.cli_util import add_json_flag, emit

#: Lets ``--beta -2e-3,0`` through as a value (argparse takes only plain negative numbers).
_NUMBER_LIST = re.compile(r"^-[\d.]")
DEFAULT_PLOT_POINTS = 120


def register(subparsers):
    parser = subparsers.add_parser(
        "ctr3d", help="solve the spatial multi-tube CTR under a tip wrench",
        description="Concentric tubes (innermost first) turned by alpha and translated by beta at "
                    "the base, under a tip wrench in the base frame (backbone along +z, alpha = 0 "
                    "bends toward +x).")
    parser._negative_number_matcher = _NUMBER_LIST
    parser.add_argument("robot", help="robot YAML file or shipped robot name (e.g. two_tube)")
    parser.add_argument("--alpha", required=True,
                        help="base rotation of each tube about z, rad: A1,A2,..")
    parser.add_argument("--beta", required=True,
                        help="arc length of each tube's proximal end, m, in (-length, 0]: B1,B2,..")
    parser.add_argument("--wrench", default="0,0,0,0,0,0",
                        help="tip force and moment in the base frame, N and N m: FX,FY,FZ,MX,MY,MZ")
    parser.add_argument("--points", type=int, default=0,
                        help="also return the backbone at this many equally spaced arc lengths")
    parser.add_argument("--plot", default=None, help="write a 3-D plot of the shape to this PNG")
    parser.add_argument("--steps", type=int, default=None, help="least RK4 steps over the robot")
    add_json_flag(parser)
    parser.set_defaults(func=_ctr3d)


def numbers(text, field, count, unit):
    """``count`` comma-separated finite numbers; the error names ``field``."""
    try:
        values = [float(item) for item in text.split(",")]
    except ValueError:
        raise InputError(f"{field}: expected {count} comma-separated numbers ({unit}), got "
                         f"{text!r}") from None
    if len(values) != count:
        raise InputError(f"{field}: expected {count} comma-separated numbers ({unit}), got "
                         f"{len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{field}: expected finite numbers ({unit}), got {text!r}")
    return values


def _payload(solution, with_shape):
    payload = {"converged": solution.converged, "message": solution.message,
               "shots": solution.shots, "continuation": solution.continuation}
    if not solution.converged:
        return payload
    payload.update({
        "tip": {"position": solution.tip_position.tolist(),
                "quaternion": solution.tip_quaternion.tolist()},
        "base_wrench": solution.base_wrench.tolist(), "twist": solution.twist.tolist(),
        "stable": bool(solution.stable), "stability": solution.stability.as_dict()})
    payload["stability"]["dupont_lambda"] = float(payload["stability"]["dupont_lambda"])
    payload["stability"]["past_bifurcation"] = bool(payload["stability"]["past_bifurcation"])
    if with_shape:
        payload["shape"] = {"s": solution.s.tolist(), "position": solution.positions.tolist(),
                            "tubes": solution.sections.tolist()}
    return payload


def _text(solution):
    if not solution.converged:
        return f"did not converge: {solution.message}"
    x, y, z = solution.tip_position * 1e3
    twist = ", ".join(f"{math.degrees(t):.4f}" for t in solution.twist)
    branch = solution.stability
    return (f"tip = ({x:.6f}, {y:.6f}, {z:.6f}) mm, quaternion (w, x, y, z) = "
            f"({', '.join(f'{q:.8f}' for q in solution.tip_quaternion)}); twist = [{twist}] "
            f"deg; {branch.branch} branch (Dupont lambda = {branch.dupont_lambda:.3f}, "
            f"critical pi/2); {solution.shots} shots")


def _ctr3d(args):
    import numpy as np

    from ctr_sim.ctr3d import DEFAULT_STEPS, solve_ctr3d
    from ctr_sim.ctr3d_robot import load_robot

    robot = load_robot(args.robot)
    n = len(robot.tubes)
    alpha = numbers(args.alpha, "--alpha", n, "rad, one per tube")
    beta = numbers(args.beta, "--beta", n, "m, one per tube")
    wrench = numbers(args.wrench, "--wrench", 6, "FX,FY,FZ in N, MX,MY,MZ in N m")
    if args.points < 0 or args.points == 1:
        raise InputError(f"--points: expected 0 or an integer >= 2, got {args.points}")
    if args.steps is not None and args.steps < 4:
        raise InputError(f"--steps: expected an integer >= 4, got {args.steps}")
    points = args.points or (DEFAULT_PLOT_POINTS if args.plot else 0)
    ends = [b + t.length for b, t in zip(beta, robot.tubes)]
    s_eval = np.linspace(0.0, max(ends), points) if points else None
    solution = solve_ctr3d(robot, alpha, beta, wrench, s_eval=s_eval,
                           steps=args.steps or DEFAULT_STEPS)
    payload = _payload(solution, args.points > 0)
    if solution.converged and args.plot:
        payload["plot"] = plot_shape(solution, robot, args.plot)
    emit(args, payload, _text(solution))
    return 0 if solution.converged else 1


def plot_shape(solution, robot, path):
    """3-D backbone coloured by the number of tubes in each section; returns the path."""
    from pathlib import Path

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig = plt.figure(figsize=(6.4, 6.0))
    ax = fig.add_subplot(projection="3d")
    xyz = solution.positions * 1e3
    colours = plt.get_cmap("viridis")(np.linspace(0.1, 0.9, len(robot.tubes)))
    for count in range(len(robot.tubes), 0, -1):
        # a segment belongs to the section of its distal point (a tube counts to its end)
        mask = solution.sections[1:] == count
        for i in np.flatnonzero(mask):
            ax.plot(*xyz[i:i + 2].T, color=colours[count - 1], lw=1.0 + 1.5 * count,
                    label=f"{count} tube{'s' if count > 1 else ''}" if i == mask.argmax() else None)
    ax.scatter(*xyz[-1], color="tab:red", s=20, label="tip")
    span = max(np.ptp(xyz, axis=0).max(), 1e-3) / 2
    centre = (xyz.max(axis=0) + xyz.min(axis=0)) / 2
    ax.set(xlim=(centre[0] - span, centre[0] + span), ylim=(centre[1] - span, centre[1] + span),
           zlim=(centre[2] - span, centre[2] + span), xlabel="x (mm)", ylabel="y (mm)",
           zlabel="z (mm)", title=robot.name or "ctr3d")
    ax.legend(fontsize=8)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return str(out)
