"""``ctr rod``, ``ctr contact`` and ``ctr demo``: the mechanics from the command line."""
import math

from ctr_tools.cli_util import add_json_flag, emit, finite_float, output_dir


def register(subparsers):
    rod = subparsers.add_parser(
        "rod", help="solve the tip-loaded rod BVP (Eq. 2.3)",
        description="Solve a tube clamped at its base under a tip force and moment (base frame).")
    rod.add_argument("tube", help="tube YAML file or shipped tube name (e.g. ctr_inner)")
    rod.add_argument("--fx", type=finite_float, default=0.0, help="tip force along x in N")
    rod.add_argument("--fy", type=finite_float, default=0.0, help="tip force along y in N")
    rod.add_argument("--mt", type=finite_float, default=0.0,
                     help="tip moment in N m (CCW positive)")
    rod.add_argument("--points", type=int, default=0,
                     help="also return the shape at this many equally spaced arc lengths")
    rod.add_argument("--steps", type=int, default=None, help="RK4 steps over the tube")
    add_json_flag(rod)
    rod.set_defaults(func=_rod)

    contact = subparsers.add_parser(
        "contact", help="solve the robot pressing on the spring wall (Eq. 4.1-4.3)",
        description="Robot of Fig. 4.1 (shaft through the entry port, curved tube) against a "
                    "frictionless plate X = wall_x on a spring k_e; world frame at the port.")
    contact.add_argument("tube", help="tube YAML file or shipped tube name")
    contact.add_argument("--q1", type=finite_float, required=True,
                         help="insertion: shaft end to port, m")
    contact.add_argument("--q2", type=finite_float, required=True, help="shaft angle from +X, rad")
    contact.add_argument("--q3", type=finite_float, required=True, help="exposed tube length, m")
    contact.add_argument("--wall-x", type=finite_float, required=True,
                         help="wall free surface X, m")
    contact.add_argument("--ke", type=finite_float, required=True, help="wall stiffness, N/m")
    add_json_flag(contact)
    contact.set_defaults(func=_contact)

    demo = subparsers.add_parser(
        "demo", help="solve and plot the Table 2.4 tube under loads and against a wall")
    demo.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    add_json_flag(demo)
    demo.set_defaults(func=_demo)


def _rod(args):
    import numpy as np

    from ctr_sim.rod import DEFAULT_STEPS, solve_rod
    from ctr_sim.tube import load_tube

    tube = load_tube(args.tube)
    s_eval = np.linspace(0.0, tube.length, args.points) if args.points > 1 else None
    solution = solve_rod(tube, args.fx, args.fy, args.mt, s_eval,
                         steps=args.steps or DEFAULT_STEPS)
    converged = bool(solution.converged)
    payload = {"converged": converged, "message": solution.message,
               "iterations": int(solution.iterations)}
    if converged:
        x, y, theta = solution.tip
        payload.update({"tip": {"x": float(x), "y": float(y), "theta": float(theta)},
                        "base_moment": float(solution.base_moment)})
        if s_eval is not None:
            payload["shape"] = {key: getattr(solution, key).tolist()
                                for key in ("s", "x", "y", "theta", "m")}
        text = (f"tip x = {x * 1e3:.6f} mm, y = {y * 1e3:.6f} mm, "
                f"theta = {math.degrees(theta):.6f} deg; base moment = "
                f"{solution.base_moment * 1e3:.6f} mN.m ({solution.iterations} shots)")
    else:
        text = f"did not converge: {solution.message}"
    emit(args, payload, text)
    return 0 if converged else 1


def _contact(args):
    from ctr_sim.robot import Robot
    from ctr_sim.tube import load_tube

    solution = Robot(load_tube(args.tube)).solve_contact(args.q1, args.q2, args.q3, args.wall_x,
                                                         args.ke)
    if solution.converged:
        X, Y, theta = solution.tip
        state = (f"in contact, force = {solution.force * 1e3:.6f} mN"
                 if solution.in_contact else "not in contact")
        text = (f"tip X = {X * 1e3:.6f} mm, Y = {Y * 1e3:.6f} mm, "
                f"theta = {math.degrees(theta):.6f} deg; {state}")
        payload = solution.as_dict()
    else:
        text = f"did not converge: {solution.message}"
        payload = {"converged": False, "message": solution.message,
                   "in_contact": solution.in_contact, "iterations": solution.iterations}
    emit(args, payload, text)
    return 0 if solution.converged else 1


def _demo(args):
    """Mechanics demo: shapes of the Table 2.4 tube under tip loads and pressed on a wall."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from ctr_sim.robot import Robot
    from ctr_sim.rod import solve_rod
    from ctr_sim.tube import inner_tube

    out = output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    tube = inner_tube()
    s = np.linspace(0.0, tube.length, 60)
    angles = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    force = 0.1  # N, the Fig. 2.4 load magnitude
    loaded = solve_rod(tube, force * np.cos(angles), force * np.sin(angles), 0.0, s)
    robot = Robot(tube)
    joints = (0.010, 0.0, tube.length)
    wall_x = robot.free_tip(*joints)[0] - 0.5e-3
    contacts = {ke: robot.solve_contact(*joints, wall_x, ke) for ke in (5.0, 500.0, 5e6)}

    fig, (ax_rod, ax_robot) = plt.subplots(1, 2, figsize=(11, 4.8))
    ax_rod.plot(loaded.x.T * 1e3, loaded.y.T * 1e3, color="tab:blue", lw=0.8)
    unloaded = solve_rod(tube, 0.0, 0.0, 0.0, s)
    ax_rod.plot(unloaded.x * 1e3, unloaded.y * 1e3, "k--", label="no load")
    ax_rod.set(title=f"Table 2.4 tube, {force * 1e3:.0f} mN at 12 angles", xlabel="x (mm)",
               ylabel="y (mm)", aspect="equal")
    ax_rod.legend()
    for ke, solution in contacts.items():
        X, Y = robot.shape(*joints, solution.wrench_base)
        ax_robot.plot(X * 1e3, Y * 1e3,
                      label=f"k_e = {ke:g} N/m: {solution.force * 1e3:.2f} mN")
    ax_robot.plot([0, joints[0] * 1e3], [0, 0], "k", lw=3, label="rigid shaft")
    ax_robot.axvline(wall_x * 1e3, color="grey", ls=":", label="wall (free surface)")
    ax_robot.set(title="Robot pressed on the spring wall (Eq. 4.1-4.3)", xlabel="X (mm)",
                 ylabel="Y (mm)", aspect="equal")
    ax_robot.legend(fontsize=8)
    fig.tight_layout()
    plot = out / "demo_mechanics.png"
    fig.savefig(plot, dpi=120)
    plt.close(fig)
    payload = {"plot": str(plot), "wall_x": wall_x,
               "contacts": {f"{ke:g}": c.as_dict() for ke, c in contacts.items()}}
    lines = [f"wrote {plot}"] + [f"k_e = {ke:>9g} N/m: force {c.force * 1e3:.4f} mN, "
                                 f"wall pushed {c.wall_displacement * 1e6:.3f} um"
                                 for ke, c in contacts.items()]
    emit(args, payload, "\n".join(lines))
