"""The text of the Ch. 3 report (Table 3.1, Fig. 3.1-3.5): derived figures first
(:func:`summary`, stored in the tables), then the markdown from a :class:`.common.Prose`."""
import numpy as np

from .common import Prose

COMPARED = ("constant", "enhanced")
READING_NAMES = {"wrench_3x3": "`3 x 3`", "force_2x2": "`2 x 2` force"}


def summary(tables: dict) -> dict:
    """Which reading of Table 3.1 is closer to the thesis, and the enhanced-constant gaps."""
    t31 = tables["3.1"]
    distance = {reading: float(np.mean([abs(o - t) / t * 100 for key in COMPARED
                                        for o, t in zip(t31[key][reading], t31[key]["thesis"])]))
                for reading in READING_NAMES}
    closer = min(distance, key=distance.get)

    def gap(key, reading):
        return [e - c for e, c in zip(t31[key][reading], t31["constant"][reading])]

    thesis_gap = [e - c for e, c in zip(t31["enhanced"]["thesis"], t31["constant"]["thesis"])]
    gaps = {"thesis": thesis_gap, "loaded_jacobian": gap("enhanced", closer),
            "rest_jacobian": gap("enhanced_rest_jacobian", closer)}
    gap_error = {name: float(np.abs(np.subtract(gaps[name], thesis_gap)).sum())
                 for name in ("loaded_jacobian", "rest_jacobian")}
    return {"distance_percent": distance, "closer_reading": closer, "gaps": gaps,
            "closer_jacobian": min(gap_error, key=gap_error.get),
            "constant_3x3_over_thesis": t31["constant"]["wrench_3x3"][0]
            / t31["constant"]["thesis"][0]}


def markdown(texts: dict, p: Prose) -> str:
    """The Ch. 3 section up to Fig. 3.5; ``texts`` holds the rendered tables."""
    settings = "settings"
    return "\n".join([
        "## Chapter 3: intrinsic force sensing (ctr_estimator)", "",
        f"### Table 3.1: MAE of force estimation, {p.num(f'{settings}/dof', 'd')}-DoF PRB, "
        f"{p.num(f'{settings}/loads', 'd')} loads", "",
        f"Reading: {p.num(f'{settings}/magnitudes', 'd')} magnitudes 0..{p.given(10)} mN x "
        f"{p.num(f'{settings}/directions', 'd')} directions, no moment (the thesis's "
        f"{p.given(2020)}); MAE in % of the largest |fx| and |fy|. Plots: "
        "`fig3_1_force_estimates_4dof.png` and `fig3_2_force_estimates_20dof.png` "
        f"({p.num(f'{settings}/figure_loads', 'd')} loads: {p.given(0)}, {p.given(5)}, "
        f"{p.given(10)} mN x directions, our reading of '{p.given(120)} loading cases'), "
        "`fig3_3_force_errors.png`.",
        "", "Two readings of the constant and enhanced stiffness: **`3 x 3`** = the wrench "
        "stiffness `(J^T)^+ K J^+` with the full three-row Jacobian acting on (dx, dy, dtheta); "
        "**`2 x 2` force** = pure tip forces, the two-row position Jacobian and the `2 x 2` force "
        "block acting on the tip position (dx, dy) only (`force_only=True` in "
        "`ctr_estimator.stiffness`).", "", texts["3.1"], "", _readings(p), "", _proposed(p), "",
        "### Fig. 3.4: eta sweep (`fig3_4_eta_sweep.png`)", "", texts["eta"], "", _eta(p), "",
        "### Fig. 3.5: shape from tip deflection (`fig3_5_joint_deflections.png`)", "",
        "Eq. (3.11) joint deflections against the PRB's own (Algorithm 2) for "
        f"{p.num(f'{settings}/figure_loads', 'd')} loads: MAE "
        f"{p.num('ik/mae_percent_of_max', '.2f')} % of the largest joint deflection.", ""])


def _readings(p):
    s = p.tables["summary"]
    closer = s["closer_reading"]
    other = next(r for r in READING_NAMES if r != closer)
    jacobian = s["closer_jacobian"]
    gap_key = "rest_jacobian" if jacobian == "rest_jacobian" else "loaded_jacobian"
    other_key = "loaded_jacobian" if gap_key == "rest_jacobian" else "rest_jacobian"
    where = {"rest_jacobian": "J^+ of the unloaded pose with K_g of the loaded one",
             "loaded_jacobian": "J^+ of the loaded pose"}
    return (f"The thesis seems to use the **{READING_NAMES[closer]}** reading: its constant "
            f"and enhanced rows are on average {p.num(f'summary/distance_percent/{closer}', '.1f')}"
            f" % (relative) from ours in that reading, against "
            f"{p.num(f'summary/distance_percent/{other}', '.0f')} % in the "
            f"{READING_NAMES[other]} one (whose constant fx is "
            f"{p.num('summary/constant_3x3_over_thesis', '.2f')}x the thesis's). Its "
            f"enhanced-minus-constant gap ({p.num('summary/gaps/thesis/0', '+.2f')} / "
            f"{p.num('summary/gaps/thesis/1', '+.2f')} points) is matched by the enhanced "
            f"stiffness with {where[gap_key]} ({p.num(f'summary/gaps/{gap_key}/0', '+.2f')} / "
            f"{p.num(f'summary/gaps/{gap_key}/1', '+.2f')}), not with {where[other_key]} "
            f"({p.num(f'summary/gaps/{other_key}/0', '+.2f')} / "
            f"{p.num(f'summary/gaps/{other_key}/1', '+.2f')}).")


def _proposed(p):
    return ("The proposed model gives "
            f"{p.num('3.1/proposed/wrench_3x3/0', '.2f')} / "
            f"{p.num('3.1/proposed/wrench_3x3/1', '.2f')} % against the thesis's "
            f"{p.given(1.277, '.2f')} / {p.given(0.873, '.2f')} %. The continuum inverse gives "
            f"{p.num('3.1/continuum/wrench_3x3/0', '.2g')} / "
            f"{p.num('3.1/continuum/wrench_3x3/1', '.2g')} % (exact to the solver tolerance; "
            f"{p.num('3.1/continuum/seconds_per_estimate', '.0f', 1e6)} us per estimate here, "
            f"{p.num('3.1/continuum/failures', 'd')} failures).")


def _eta(p):
    eta = p.tables["eta_sweep"]
    shape = ("inside the swept range" if eta["interior"] else "at the edge of the swept range")
    return (f"Our optimum is at eta = {p.num('eta_sweep/best', '.3f')} ({shape}), with "
            f"{p.num('eta_sweep/best_fx', '.3f')} / {p.num('eta_sweep/best_fy', '.3f')} % "
            f"there; the thesis's optimum is at {p.given(0.494, '.3f')} with "
            f"{p.given(0.2866, '.3f')} / {p.given(0.6197, '.3f')} %.")
