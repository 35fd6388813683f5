"""Ch. 4 of the thesis, closed-loop control: the studies of Ch. 4.5 and beyond.

:func:`run` runs the shipped studies with both estimators (the thesis's PRB estimator, Eq. 3.14,
and the continuum inverse), and, beyond the thesis: k_e unknown (online estimate from a guess
off either way), the four architectures on the first study, and a realistic tracker (noise and
latency). It writes one Fig. 4.12-style PNG per study, the tables, and then the text from them.
"""
from pathlib import Path

from ctr_controller.closed_loop import plot, run_scenario
from ctr_controller.scenario import load_scenario

from . import ch4_text
from .common import Prose, Section, progress_bar
from .grid import FULL, Grid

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
KE_UNKNOWN_SCENARIO = "case1-soft-ke-guess-10x"
KE_GUESSES = (50.0, 0.5)               # N/m, 10x off the true 5 N/m either way
ARCHITECTURES = ("hybrid", "partial_hybrid", "parallel", "external_loop")
PLANT_GRID_FORCE = 3e-3                # N
FINE_STEPS = 1024
#: Tracker cases on case1-soft-a: (label, noise in m, latency in s, point-contact estimate);
#: angle noise = noise / q3.
TRACKERS = (("latency 2 ms", 0.0, 2e-3, False), ("noise 1 nm", 1e-9, 0.0, False),
            ("noise 10 nm", 1e-8, 0.0, False), ("noise 100 nm", 1e-7, 0.0, False),
            ("no noise, point contact", 0.0, 0.0, True),
            ("noise 10 nm, point contact", 1e-8, 0.0, True),
            ("noise 100 nm, point contact", 1e-7, 0.0, True))


def _row(summary):
    return {key: summary[key] for key in KEYS}


def trackers(grid: Grid) -> tuple:
    """The tracker cases of ``grid``."""
    return tuple(t for t in TRACKERS if grid.trackers is None or t[0] in grid.trackers)


def _runs(grid):
    """(label, scenario, estimator, png name or None) of every run in the report."""
    plan = [(f"{name} / {method}", load_scenario(name), method,
             f"closed_loop_{name}_{method}.png") for name in grid.studies for method in ESTIMATORS]
    unknown = load_scenario(KE_UNKNOWN_SCENARIO)
    for guess in KE_GUESSES:
        plan.append((f"ke_guess {guess:g}", unknown.with_changes(controller={"ke_guess": guess}),
                     "proposed", f"closed_loop_ke_guess_{guess:g}.png"))
    base = load_scenario(ARCHITECTURE_STUDY)
    for arch in ARCHITECTURES:
        plan.append((f"architecture {arch}",
                     base.with_changes(controller={"architecture": arch}), "proposed", None))
    for label, noise, latency, point_contact in trackers(grid):
        tracker = {"noise": noise, "angle_noise": noise / base.initial_joints[2],
                   "latency": latency, "seed": 1}
        scenario = base.with_changes(tracker=tracker,
                                     estimator={"point_contact": point_contact})
        for method in ESTIMATORS:
            plan.append((f"tracker {label} / {method}", scenario, method, None))
    return plan


def plant_grid_effect(scenario, force: float = PLANT_GRID_FORCE,
                      fine_steps: int = FINE_STEPS) -> dict:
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


def noise_sensitivity(scenario, method: str) -> float:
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


def settings(grid: Grid) -> dict:
    """The set-up figures the text quotes, read from the scenario of the first study."""
    from ctr_sim.plant import PLANT_STEPS
    from ctr_sim.rod import DEFAULT_STEPS

    base = load_scenario(ARCHITECTURE_STUDY)
    return {"servo_time_constant": base.servo_time_constant, "settle_time": base.settle_time,
            "prb_dof": base.prb_dof, "eta": base.eta, "ke": base.ke,
            "force_ceiling": base.safety.force_ceiling, "tip_speed": base.safety.tip_speed,
            "ke_guess_factors": [g / base.ke for g in KE_GUESSES],
            "plant_grid_factor": PLANT_STEPS / DEFAULT_STEPS, "plant_grid_force": PLANT_GRID_FORCE,
            "fine_steps": FINE_STEPS, "duration": grid.duration}


def run(out_dir, grid: Grid = FULL, progress: bool = True) -> Section:
    """Run the closed-loop studies; PNGs into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for label, scenario, method, png in progress_bar(
            _runs(grid), progress, desc="closed-loop studies (Ch. 4.5)", unit="run"):
        result = run_scenario(scenario, duration=grid.duration, estimator_method=method)
        if png:
            plot(result, out / png)
        results[label] = (_row(result.summary), png)
    studies = []
    for name in grid.studies:
        force, position, figure = THESIS[name]
        studies.append({"study": name, "thesis_figure": figure,
                        "thesis_max_force_error": force, "thesis_max_position_error": position,
                        **{method: results[f"{name} / {method}"][0] for method in ESTIMATORS}})
    base = load_scenario(ARCHITECTURE_STUDY)
    tables = {
        "settings": settings(grid),
        "closed_loop_studies": studies,
        "ke_unknown": {f"{g:g}": results[f"ke_guess {g:g}"][0] for g in KE_GUESSES},
        "architectures": {arch: results[f"architecture {arch}"][0] for arch in ARCHITECTURES},
        "tracker": {label: {"noise": noise, "latency": latency, "point_contact": point,
                            **{m: results[f"tracker {label} / {m}"][0] for m in ESTIMATORS}}
                    for label, noise, latency, point in trackers(grid)},
        "prb_error_plant_grid": plant_grid_effect(base, PLANT_GRID_FORCE, FINE_STEPS),
        "force_per_tracked_x": {m: noise_sensitivity(base, m) for m in ESTIMATORS},
        "plots": [results[f"{s} / {m}"][1] for s in grid.studies for m in ESTIMATORS],
    }
    tables["summary"] = ch4_text.summary(tables)
    prose = Prose(tables)
    return Section(ch4_text.markdown(tables, prose), tables, prose)
