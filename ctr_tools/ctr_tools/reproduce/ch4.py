"""Reproduction of the closed-loop studies of Ch. 4.5 for ``ctr reproduce`` / scripts/reproduce.

:func:`run` runs the five shipped studies with both estimators (the thesis's PRB estimator,
Eq. 3.14, and the continuum inverse), and, beyond the thesis: k_e unknown (online estimate from
a guess 10x off either way), the four architectures on the first study, and a realistic tracker
(noise and latency). It writes one Fig. 4.12-style PNG per study and returns the markdown
section and the tables.
"""
from pathlib import Path

from .closed_loop import plot, run_scenario
from .scenario import STUDIES, load_scenario

#: Thesis maxima (Ch. 4.5.1): (force N, position m); None where it gives no number.
THESIS = {
    "case1-soft-a": (5e-6, 2e-6, "Fig. 4.12"),
    "case1-soft-b": (12e-6, 0.2e-6, "Fig. 4.13"),
    "case1-hard": (None, None, "Fig. 4.14: 'micron-scale tracking'"),
    "case2-soft": (None, None, "Fig. 4.15: 'satisfactory tracking'"),
    "case2-harder": (None, None, "Fig. 4.16: 'satisfactory tracking'"),
}
ESTIMATORS = ("proposed", "continuum")
KEYS = ("max_force_error", "max_position_error", "rms_force_error", "rms_position_error",
        "max_estimated_force_error", "max_estimation_error", "touchdown_max_force_error",
        "touchdown_max_position_error", "max_true_force", "contact_time", "errors_from",
        "saturated", "saturation_ticks", "ke_final_estimate", "steps_per_s")
ARCHITECTURE_STUDY = "case1-soft-a"
#: Tracker cases on case1-soft-a: (label, noise in m, latency in s, point-contact estimate);
#: angle noise = noise / q3.
TRACKERS = (("latency 2 ms", 0.0, 2e-3, False), ("noise 1 nm", 1e-9, 0.0, False),
            ("noise 10 nm", 1e-8, 0.0, False), ("noise 100 nm", 1e-7, 0.0, False),
            ("no noise, point contact", 0.0, 0.0, True),
            ("noise 10 nm, point contact", 1e-8, 0.0, True),
            ("noise 100 nm, point contact", 1e-7, 0.0, True))


def _uN(value):
    return "–" if value is None else f"{value * 1e6:.3g}"


def _um(value):
    return "–" if value is None else f"{value * 1e6:.3g}"


def _row(summary):
    return {key: summary[key] for key in KEYS}


def _runs(progress):
    """(label, scenario, estimator, png name or None) of every run in the report."""
    plan = [(f"{name} / {method}", load_scenario(name), method,
             f"closed_loop_{name}_{method}.png") for name in STUDIES for method in ESTIMATORS]
    unknown = load_scenario("case1-soft-ke-guess-10x")
    for guess in (50.0, 0.5):
        plan.append((f"ke_guess {guess:g}", unknown.with_changes(controller={"ke_guess": guess}),
                     "proposed", f"closed_loop_ke_guess_{guess:g}.png"))
    base = load_scenario(ARCHITECTURE_STUDY)
    for arch in ("hybrid", "partial_hybrid", "parallel", "external_loop"):
        plan.append((f"architecture {arch}",
                     base.with_changes(controller={"architecture": arch}), "proposed", None))
    for label, noise, latency, point_contact in TRACKERS:
        tracker = {"noise": noise, "angle_noise": noise / base.initial_joints[2],
                   "latency": latency, "seed": 1}
        scenario = base.with_changes(tracker=tracker,
                                     estimator={"point_contact": point_contact})
        for method in ESTIMATORS:
            plan.append((f"tracker {label} / {method}", scenario, method, None))
    return plan


def plant_grid_effect(scenario, force=3e-3, fine_steps=1024):
    """PRB (Eq. 3.14) normal-force error at ``force`` on the plant's RK4 grid and on a fine one.

    The estimator's stiffness along the wall normal is ~15 kN/m, so a tenth of a nanometre of
    plant discretisation error in the tip pose is over a micro-newton of apparent estimation
    error. Returns {"plant_grid": N, "fine_grid": N} (absolute normal-force errors).
    """
    import numpy as np

    from ctr_sim.plant import PLANT_STEPS
    from ctr_sim.robot import Robot

    joints = scenario.initial_joints
    estimator = scenario.make_estimator("proposed")
    c, s = np.cos(joints[1]), np.sin(joints[1])
    errors = {}
    for label, robot in (("plant_grid", Robot(scenario.tube, steps=PLANT_STEPS)),
                         ("fine_grid", Robot(scenario.tube, steps=fine_steps))):
        wall_x = robot.free_tip(*joints)[0] - force * (1e-3 + 1.0 / scenario.ke)
        contact = robot.solve_contact(*joints, wall_x, scenario.ke)
        fx, fy = estimator.estimate(np.array(contact.tip_base), joints[2]).wrench[:2]
        errors[label] = abs(-(c * fx - s * fy) - contact.force)
    return errors


def noise_sensitivity(scenario, method):
    """d(estimated normal force)/d(tracked tip X) near 2 mN of contact, N/m (|value|)."""
    import numpy as np

    from ctr_sim.robot import Robot

    joints = scenario.initial_joints
    robot = Robot(scenario.tube)
    wall_x = robot.free_tip(*joints)[0] - 2e-3 * (1e-3 + 1.0 / scenario.ke)
    contact = robot.solve_contact(*joints, wall_x, scenario.ke)
    estimator = scenario.make_estimator(method)
    c, s = np.cos(joints[1]), np.sin(joints[1])

    def normal_force(dx_world):
        pose = np.array(contact.tip_base) + np.array([c * dx_world, -s * dx_world, 0.0])
        fx, fy = estimator.estimate(pose, joints[2]).wrench[:2]
        return -(c * fx - s * fy)

    return abs(normal_force(1e-9) - normal_force(-1e-9)) / 2e-9


def run(out_dir, progress=True):
    """Run the closed-loop studies; PNGs into ``out_dir``; returns {"markdown", "tables"}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = _runs(progress)
    iterator = plan
    if progress:
        from tqdm import tqdm
        iterator = tqdm(plan, desc="closed-loop studies (Ch. 4.5)", unit="run")
    results = {}
    for label, scenario, method, png in iterator:
        result = run_scenario(scenario, estimator_method=method)
        if png:
            plot(result, out / png)
        results[label] = (result.summary, png)

    studies = []
    for name in STUDIES:
        force, position, figure = THESIS[name]
        studies.append({"study": name, "thesis_figure": figure,
                        "thesis_max_force_error": force, "thesis_max_position_error": position,
                        **{method: _row(results[f"{name} / {method}"][0])
                           for method in ESTIMATORS}})
    tables = {
        "closed_loop_studies": studies,
        "ke_unknown": {f"{g:g}": _row(results[f"ke_guess {g:g}"][0]) for g in (50.0, 0.5)},
        "architectures": {arch: _row(results[f"architecture {arch}"][0]) for arch in
                          ("hybrid", "partial_hybrid", "parallel", "external_loop")},
        "tracker": {label: {"noise": noise, "latency": latency, "point_contact": point,
                            **{m: _row(results[f"tracker {label} / {m}"][0])
                               for m in ESTIMATORS}}
                    for label, noise, latency, point in TRACKERS},
        "prb_error_plant_grid": plant_grid_effect(load_scenario(ARCHITECTURE_STUDY)),
        "force_per_tracked_x": {m: noise_sensitivity(load_scenario(ARCHITECTURE_STUDY), m)
                                for m in ESTIMATORS},
    }
    return {"markdown": _markdown(tables, results), "tables": tables}


def _markdown(tables, results):
    lines = [
        "## Closed-loop force/position control (Ch. 4.5)",
        "",
        "Indirect hybrid force/position control (Fig. 4.7/4.11) of the plant of Eq. (4.3): the "
        "continuum interaction BVP with servo lag (1 ms), not the PRB model. The controller "
        "sees only joint readings and the tracked tip pose; its force feedback is the estimate "
        "from the 30-DoF variable-length PRB (Eq. 3.14, eta = 0.5) or, as the alternative, the "
        "continuum inverse. **Errors are what the tissue feels**: the plant's true contact force "
        "and true tip Y against the references, counted from 0.1 s after the controller first "
        "declares contact (five time constants of the 50 rad/s loops); the touch-down transient "
        "before that is listed separately. The thesis gives no trajectory parameters; ours "
        "(force below 7.5 mN, tip speed 100-500 um/s) are explained in each scenario file "
        "(`ctr_controller/data/scenarios/`). Tracker noise-free and without latency, as the "
        "thesis's simulation.",
        "",
        "| study | thesis max force / position error | PRB (Eq. 3.14): max force error (uN) "
        "| max position error (um) | continuum: max force error (uN) | max position error (um) "
        "| touch-down force error PRB / continuum (uN) |",
        "|---|---|---|---|---|---|---|",
    ]
    for study in tables["closed_loop_studies"]:
        proposed, continuum = study["proposed"], study["continuum"]
        thesis = (f"{_uN(study['thesis_max_force_error'])} uN / "
                  f"{_um(study['thesis_max_position_error'])} um"
                  if study["thesis_max_force_error"] is not None else study["thesis_figure"])
        lines.append(
            f"| {study['study']} | {thesis} | {_uN(proposed['max_force_error'])} | "
            f"{_um(proposed['max_position_error'])} | {_uN(continuum['max_force_error'])} | "
            f"{_um(continuum['max_position_error'])} | "
            f"{_uN(proposed['touchdown_max_force_error'])} / "
            f"{_uN(continuum['touchdown_max_force_error'])} |")
    studies = tables["closed_loop_studies"]
    feedback = max(s["proposed"]["max_estimated_force_error"] for s in studies)
    relative = [s["proposed"]["max_estimation_error"] / s["proposed"]["max_true_force"]
                for s in studies]
    lines += [
        "",
        "With the PRB estimator the true-force error is the estimator's own error: the "
        f"controller's feedback error (desired - estimated) stays below {feedback * 1e6:.2f} uN "
        "in every study, while Eq. 3.14 is off by "
        f"{min(relative) * 100:.2f}-{max(relative) * 100:.2f} % of the force in the loading "
        "direction of this geometry (tip tangent 25 deg from the wall normal; in other "
        "directions Eq. 3.14 is off by up to ~1 %, Table 3.1). Part of that is the plant, not "
        "the PRB: along the wall normal the estimate sees ~15 kN/m (below), so the plant's RK4 "
        "discretisation of the tip pose counts, which is why the plant solves on a grid four "
        "times finer than the models' (ctr_sim.plant.PLANT_STEPS). At "
        "3 mN on case1-soft-a, Eq. 3.14 is off by "
        f"{_uN(tables['prb_error_plant_grid']['plant_grid'])} uN against the plant's grid and "
        f"{_uN(tables['prb_error_plant_grid']['fine_grid'])} uN against a 1024-step solution. "
        "The continuum inverse runs on the models' grid, not the plant's, so what is left with "
        "it is its own discretisation (a tenth of a nanometre, about 2 uN at 15 kN/m) and the "
        "loop's tracking error. On the stiffer walls the "
        "touch-down (approach speed meeting the wall through the servo lag) is the largest "
        "error of the run.",
        "",
        "Plots: " + ", ".join(f"`{results[f'{s} / {m}'][1]}`" for s in STUDIES
                              for m in ESTIMATORS),
        "",
        "### Beyond the thesis: k_e unknown (online estimate)",
        "",
        "case1-soft-a with the controller not knowing k_e = 5 N/m: it starts from a guess 10x "
        "off and estimates the wall compliance online (recursive least squares on the estimated "
        "force against the tracked tip X).",
        "",
        "| initial guess (N/m) | final estimate (N/m) | max force error (uN) | max position error "
        "(um) | touch-down force error (uN) | limits that bound (ticks) |",
        "|---|---|---|---|---|---|",
    ]
    for guess, row in tables["ke_unknown"].items():
        lines.append(f"| {guess} | {row['ke_final_estimate']:.4g} | "
                     f"{_uN(row['max_force_error'])} | {_um(row['max_position_error'])} | "
                     f"{_uN(row['touchdown_max_force_error'])} | "
                     f"{row['saturation_ticks'] or 'none'} |")
    lines += [
        "",
        "### The four architectures (case1-soft-a, PRB estimator)",
        "",
        "| architecture | max force error (uN) | max position error (um) | rms force error (uN) "
        "| rms position error (um) |",
        "|---|---|---|---|---|",
    ]
    for arch, row in tables["architectures"].items():
        lines.append(f"| {arch} | {_uN(row['max_force_error'])} | "
                     f"{_um(row['max_position_error'])} | {_uN(row['rms_force_error'])} | "
                     f"{_um(row['rms_position_error'])} |")
    lines += [
        "",
        "Partial hybrid and external loop add a proportional position loop along the normal; "
        "the force loop prevails (it alone integrates there). Parallel also closes the force "
        "loop on the estimated tangential force (desired 0): on a frictionless wall that force "
        "is only estimation error, which moves the tip tangentially against the position loop "
        "(proportional only in parallel, as in the thesis's PI-force/PD-position recipe).",
        "",
        "### Tracker latency and noise (case1-soft-a)",
        "",
        "The thesis's simulation feeds the exact tip pose back. A real tracker is late and "
        "noisy; here the pose is delayed (the controller pairs it with the joint readings of "
        "its time stamp) or noisy (X, Y standard deviation as given, angle noise = that / q3).",
        "",
        "| tracker | first contact (s) | PRB: max / rms force error (uN) | max position error "
        "(um) | continuum: max / rms force error (uN) | max position error (um) |",
        "|---|---|---|---|---|---|",
    ]
    for label, row in tables["tracker"].items():
        proposed, continuum = row["proposed"], row["continuum"]
        lines.append(f"| {label} | {proposed['contact_time']:.3f} | "
                     f"{_uN(proposed['max_force_error'])} / "
                     f"{_uN(proposed['rms_force_error'])} | {_um(proposed['max_position_error'])}"
                     f" | {_uN(continuum['max_force_error'])} / "
                     f"{_uN(continuum['rms_force_error'])} | "
                     f"{_um(continuum['max_position_error'])} |")
    sensitivity = tables["force_per_tracked_x"]
    late = tables["tracker"]["latency 2 ms"]
    exact = tables["closed_loop_studies"][0]
    lines += [
        "",
        "With the pose paired with its joints, 2 ms of latency costs "
        f"{(late['proposed']['max_force_error'] - exact['proposed']['max_force_error']) * 1e6:.1f}"
        f" uN (PRB) / {(late['continuum']['max_force_error'] - exact['continuum']['max_force_error']) * 1e6:.1f}"
        f" uN (continuum) of force and {late['proposed']['max_position_error'] * 1e6:.2f} um of "
        f"position error (noise-free first contact at {exact['proposed']['contact_time']:.3f} s"
        "). Noise costs far more: both "
        "estimators use the full tip pose (x, y, theta), and with the tip angle held the tube "
        f"is stiff along the wall normal: {sensitivity['proposed'] / 1e3:.1f} kN/m (PRB) and "
        f"{sensitivity['continuum'] / 1e3:.1f} kN/m (continuum) of estimated normal force per "
        "metre of tracked X, i.e. about "
        f"{sensitivity['proposed'] * 1e-9 * 1e6:.0f} uN per nanometre. The soft-wall force loop "
        "(K_r^-1 ~ 0.2 m/N) turns that into commanded motion and the contact threshold is "
        "crossed by noise. The point-contact estimate (a contact carries no moment: fit "
        "(fx, fy) with m = 0 to the noise-weighted deflection, ctr_estimator's option, "
        "`estimator: {point_contact: true}` in a scenario) buys about a factor of ten in "
        "tracker noise, but the micro-newton figures of the thesis still need a "
        "nanometre-class tracker, or a lower force-loop bandwidth than the 50 rad/s used here. "
        f"Noise-free, the point-contact PRB estimate is worse ("
        f"{_uN(tables['tracker']['no noise, point contact']['proposed']['max_force_error'])} uN"
        " against "
        f"{_uN(exact['proposed']['max_force_error'])} uN): the moment Eq. 3.14 would assign "
        "absorbs part of its model error.",
        ""]
    return "\n".join(lines)
