"""The text of the Ch. 4 report: derived figures (:func:`summary`, stored in the tables), then
the markdown, whose every number is read from the tables by a :class:`.common.Prose`."""
from .common import Prose

ESTIMATORS = ("proposed", "continuum")
UN, UM = 1e6, 1e6        # N -> uN, m -> um for reading
LATENCY = "latency 2 ms"
POINT_CONTACT = "no noise, point contact"


def _uN(value):
    return "–" if value is None else f"{value * UN:.3g}"


def summary(tables: dict) -> dict:
    """Feedback and estimation-error spreads, and what latency costs against the exact pose."""
    studies = tables["closed_loop_studies"]
    relative = [s["proposed"]["max_estimation_error"] / s["proposed"]["max_true_force"]
                for s in studies]
    out = {"max_feedback_error": max(s["proposed"]["max_estimated_force_error"]
                                     for s in studies),
           "relative_estimation_error": [min(relative), max(relative)],
           "uN_per_nm": tables["force_per_tracked_x"]["proposed"] * 1e-9}
    late = tables["tracker"].get(LATENCY)
    if late is not None:
        exact = studies[0]
        out["latency_cost"] = {m: late[m]["max_force_error"] - exact[m]["max_force_error"]
                               for m in ESTIMATORS}
    return out


def markdown(tables: dict, p: Prose) -> str:
    """The Ch. 4 section."""
    return "\n".join(_studies(tables, p) + _ke_unknown(tables, p) + _architectures(tables, p)
                     + _trackers(tables, p))


def _studies(tables, p):
    s = "settings"
    lines = [
        "## Chapter 4: closed-loop force/position control (Ch. 4.5)", "",
        "Indirect hybrid force/position control (Fig. 4.7/4.11) of the plant of Eq. (4.3): the "
        f"continuum interaction BVP with servo lag "
        f"({p.num(f'{s}/servo_time_constant', 'g', 1e3)} ms), not the PRB model. The controller "
        "sees only joint readings and the tracked tip pose; its force feedback is the estimate "
        f"from the {p.num(f'{s}/prb_dof', 'd')}-DoF variable-length PRB (Eq. 3.14, eta = "
        f"{p.num(f'{s}/eta', 'g')}) or, as the alternative, the continuum inverse. **Errors are "
        "what the tissue feels**: the plant's true contact force and true tip Y against the "
        f"references, counted from {p.num(f'{s}/settle_time', 'g')} s after the controller first "
        "declares contact; the touch-down transient before that is listed separately. The thesis "
        "gives no trajectory parameters; ours (force below "
        f"{p.num(f'{s}/force_ceiling', 'g', 1e3)} mN, tip speed at most "
        f"{p.num(f'{s}/tip_speed', 'g', 1e6)} um/s) are explained in each scenario file "
        "(`ctr_controller/data/scenarios/`). Tracker noise-free and without latency, as the "
        "thesis's simulation." + _duration(tables, p), "",
        "| study | thesis max force / position error | PRB (Eq. 3.14): max force error (uN) "
        "| max position error (um) | continuum: max force error (uN) | max position error (um) "
        "| touch-down force error PRB / continuum (uN) |",
        "|---|---|---|---|---|---|---|"]
    for study in tables["closed_loop_studies"]:
        proposed, continuum = study["proposed"], study["continuum"]
        thesis = (f"{_uN(study['thesis_max_force_error'])} uN / "
                  f"{_uN(study['thesis_max_position_error'])} um"
                  if study["thesis_max_force_error"] is not None else study["thesis_figure"])
        lines.append(f"| {study['study']} | {thesis} | {_uN(proposed['max_force_error'])} | "
                     f"{_uN(proposed['max_position_error'])} | "
                     f"{_uN(continuum['max_force_error'])} | "
                     f"{_uN(continuum['max_position_error'])} | "
                     f"{_uN(proposed['touchdown_max_force_error'])} / "
                     f"{_uN(continuum['touchdown_max_force_error'])} |")
    return lines + [
        "", "With the PRB estimator the true-force error is the estimator's own error: the "
        "controller's feedback error (desired - estimated) stays below "
        f"{p.num('summary/max_feedback_error', '.2f', UN)} uN in every study, while Eq. 3.14 is "
        f"off by {p.num('summary/relative_estimation_error/0', '.2f', 100)}-"
        f"{p.num('summary/relative_estimation_error/1', '.2f', 100)} % of the force in the "
        "loading direction of this geometry. Part of that is the plant, not the PRB: along the "
        "wall normal the estimate sees "
        f"{p.num('force_per_tracked_x/proposed', '.1f', 1e-3)} kN/m (below), so the plant's RK4 "
        "discretisation of the tip pose counts, which is why the plant solves on a grid "
        f"{p.num(f'{s}/plant_grid_factor', 'g')} times finer than the models' "
        f"(`ctr_sim.plant.PLANT_STEPS`). At {p.num(f'{s}/plant_grid_force', 'g', 1e3)} mN on "
        "the first study, Eq. 3.14 is off by "
        f"{p.num('prb_error_plant_grid/plant_grid', '.3g', UN)} uN against the plant's grid and "
        f"{p.num('prb_error_plant_grid/fine_grid', '.3g', UN)} uN against a "
        f"{p.num(f'{s}/fine_steps', 'd')}-step solution. The continuum inverse runs on the "
        "models' grid, not the plant's, so what is left with it is its own discretisation and "
        "the loop's tracking error.", "",
        "Plots: " + ", ".join(f"`{name}`" for name in tables["plots"]), ""]


def _duration(tables, p):
    if tables["settings"]["duration"] is None:
        return ""
    return (f" Runs cut to {p.num('settings/duration', 'g')} s (a reduced grid), so the "
            "errors below are not those of the full studies.")


def _ke_unknown(tables, p):
    factors = " and ".join(p.num(f"settings/ke_guess_factors/{i}", "g")
                           for i in range(len(tables["settings"]["ke_guess_factors"])))
    lines = ["### Beyond the thesis: k_e unknown (online estimate)", "",
             f"The controller not knowing k_e = {p.num('settings/ke', 'g')} N/m: it starts from "
             f"a guess {factors} times the true one and estimates the wall compliance online "
             "(recursive least squares on the estimated force against the tracked tip X).", "",
             "| initial guess (N/m) | final estimate (N/m) | max force error (uN) | max position "
             "error (um) | touch-down force error (uN) | limits that bound (ticks) |",
             "|---|---|---|---|---|---|"]
    for guess, row in tables["ke_unknown"].items():
        lines.append(f"| {guess} | {row['ke_final_estimate']:.4g} | "
                     f"{_uN(row['max_force_error'])} | {_uN(row['max_position_error'])} | "
                     f"{_uN(row['touchdown_max_force_error'])} | "
                     f"{row['saturation_ticks'] or 'none'} |")
    return lines + [""]


def _architectures(tables, p):
    lines = ["### The four architectures (first study, PRB estimator)", "",
             "| architecture | max force error (uN) | max position error (um) | rms force error "
             "(uN) | rms position error (um) |", "|---|---|---|---|---|"]
    for arch, row in tables["architectures"].items():
        lines.append(f"| {arch} | {_uN(row['max_force_error'])} | "
                     f"{_uN(row['max_position_error'])} | {_uN(row['rms_force_error'])} | "
                     f"{_uN(row['rms_position_error'])} |")
    return lines + [
        "", "Partial hybrid and external loop add a proportional position loop along the normal; "
        "the force loop prevails (it alone integrates there). Parallel also closes the force "
        "loop on the estimated tangential force (desired zero): on a frictionless wall that "
        "force is only estimation error, which moves the tip tangentially against the position "
        "loop (proportional only in parallel, as in the thesis's PI-force/PD-position recipe).",
        ""]


def _trackers(tables, p):
    lines = ["### Tracker latency and noise (first study)", "",
             "The thesis's simulation feeds the exact tip pose back. A real tracker is late and "
             "noisy; here the pose is delayed (the controller pairs it with the joint readings "
             "of its time stamp) or noisy (X, Y standard deviation as given, angle noise = that "
             "/ q3).", "",
             "| tracker | first contact (s) | PRB: max / rms force error (uN) | max position "
             "error (um) | continuum: max / rms force error (uN) | max position error (um) |",
             "|---|---|---|---|---|---|"]
    for label, row in tables["tracker"].items():
        proposed, continuum = row["proposed"], row["continuum"]
        lines.append(f"| {label} | {proposed['contact_time']:.3f} | "
                     f"{_uN(proposed['max_force_error'])} / {_uN(proposed['rms_force_error'])} "
                     f"| {_uN(proposed['max_position_error'])} | "
                     f"{_uN(continuum['max_force_error'])} / {_uN(continuum['rms_force_error'])}"
                     f" | {_uN(continuum['max_position_error'])} |")
    lines.append("")
    if "latency_cost" in p.tables["summary"]:
        lines += [
            f"With the pose paired with its joints, {p.given(2)} ms of latency costs "
            f"{p.num('summary/latency_cost/proposed', '.1f', UN)} uN (PRB) / "
            f"{p.num('summary/latency_cost/continuum', '.1f', UN)} uN (continuum) of force and "
            f"{p.num(f'tracker/{LATENCY}/proposed/max_position_error', '.2f', UM)} um of "
            "position error (noise-free first contact at "
            f"{p.num('closed_loop_studies/0/proposed/contact_time', '.3f')} s).", ""]
    lines += [
        "Noise costs far more: both estimators use the full tip pose (x, y, theta), and with the "
        "tip angle held the tube is stiff along the wall normal: "
        f"{p.num('force_per_tracked_x/proposed', '.1f', 1e-3)} kN/m (PRB) and "
        f"{p.num('force_per_tracked_x/continuum', '.1f', 1e-3)} kN/m (continuum) of estimated "
        f"normal force per metre of tracked X, i.e. about "
        f"{p.num('summary/uN_per_nm', '.0f', UN)} uN per nanometre. The soft-wall force loop "
        "turns that into commanded motion and the contact threshold is crossed by noise. The "
        "point-contact estimate (a contact carries no moment: fit (fx, fy) with `m = 0` to the "
        "noise-weighted deflection, ctr_estimator's option, `estimator: {point_contact: true}` "
        "in a scenario) helps, but the micro-newton figures of the thesis still need a "
        "nanometre-class tracker, or a lower force-loop bandwidth.", ""]
    if POINT_CONTACT in tables["tracker"]:
        worse = (tables["tracker"][POINT_CONTACT]["proposed"]["max_force_error"]
                 > tables["closed_loop_studies"][0]["proposed"]["max_force_error"])
        lines += [
            f"Noise-free, the point-contact PRB estimate is {'worse' if worse else 'better'} ("
            f"{p.num(f'tracker/{POINT_CONTACT}/proposed/max_force_error', '.3g', UN)} uN "
            f"against {p.num('closed_loop_studies/0/proposed/max_force_error', '.3g', UN)} uN)"
            + (": the moment Eq. 3.14 would assign absorbs part of its model error."
               if worse else "."), ""]
    return lines
