"""The text of the Ch. 2 report: derived figures first (:func:`summary`, stored in the tables),
then the markdown, whose every number is read from the tables by a :class:`.common.Prose`."""
import numpy as np

from .common import Prose
from .grid import Grid

CATHETER = "2.2"


def _k2_vs_beam(tables, name, tube_length, ei):
    """Our k2 against EI / l with l = S / n (max |relative error| in percent)."""
    return max(abs(row["k"][1] / (ei * int(n) / tube_length) - 1) * 100
               for n, row in tables[name].items())


def _thesis_ratio(tables, name, column):
    """Mean thesis / ours of one k column over the DoFs the thesis tabulates."""
    ratios = [row["thesis"][column] / row["columns"][column]
              for row in tables[name].values() if row["thesis"] is not None]
    return float(np.mean(ratios)) if ratios else None


def _max_abs_diff(tables, name, skip=()):
    return max(abs(d) for n, row in tables[name].items() for i, d in enumerate(row["diff_percent"])
               if d is not None and (int(n), i) not in skip)


def _error_ratio(tables, name, keys):
    """(min, max) of ours / thesis over ``keys`` and the DoFs of the grid."""
    ratios = [o / t for key in keys for o, t in zip(tables[name][key]["ours"],
                                                    tables[name][key]["thesis"]) if t]
    return [float(min(ratios)), float(max(ratios))] if ratios else [None, None]


def summary(tables: dict, grid: Grid) -> dict:
    """The derived figures the text quotes (ratios, spreads), computed from the tables."""
    from .ch2 import CATHETER_LENGTH, THESIS, catheter

    ei = catheter().flexural_rigidity_base
    largest = max(grid.dofs)
    t29 = tables["2.9"][largest]
    out = {
        "catheter_k2_vs_beam_percent": _k2_vs_beam(tables, CATHETER, CATHETER_LENGTH, ei),
        "catheter_thesis_over_ours": _thesis_ratio(tables, CATHETER, 1),
        "ctr_k_max_diff_percent": _max_abs_diff(tables, "2.5"),
        "ctr_position_ratio": _error_ratio(tables, "2.6", ("e_px", "e_py", "e_ptheta")),
        "ctr_force_ratio": _error_ratio(tables, "2.6", ("e_fx", "e_fy", "e_m")),
        "thesis_ctr_efy_drop": THESIS["2.6"]["e_fy"][0] / THESIS["2.6"]["e_fy"][-1],
        "thesis_ctr_efx_drop": THESIS["2.6"]["e_fx"][0] / THESIS["2.6"]["e_fx"][-1],
        "curved_k_max_diff_percent": _max_abs_diff(tables, "2.7", skip={(3, 2)}),
        "nonuniform_kn_over_k1": t29["columns"][2] / t29["columns"][0],
        "nonuniform_thesis_over_ours": _thesis_ratio(tables, "2.9", 0),
    }
    out["catheter_thesis_below_percent"] = (None if out["catheter_thesis_over_ours"] is None
                                            else (1 - out["catheter_thesis_over_ours"]) * 100)
    if 3 in tables["2.7"]:
        out["curved_k3_diff_percent"] = tables["2.7"][3]["diff_percent"][2]
    return out


def markdown(texts: dict, p: Prose, grid: Grid) -> str:
    """The Ch. 2 section; ``texts`` holds the tables rendered as markdown."""
    return "\n".join(["## Chapter 2: PRB modelling (ctr_estimator)", "",
                      "Fits use Algorithm 2 on the batched compiled rod solver; errors are Eq. "
                      "(2.17) in percent. Figures are PNGs next to this report.", ""]
                     + _table_2_1(texts, p) + _catheter(texts, p, grid)
                     + _segments(texts, p, grid) + _ctr(texts, p, grid)
                     + _curved(texts, p, grid) + _nonuniform(texts, p, grid)
                     + _variable(texts, p, grid) + _algorithm1(texts, p))


def _table_2_1(texts, p):
    return ["### Table 2.1 and Fig. 2.4: one load, 100 mN at 156 deg (`fig2_4_shapes.png`)", "",
            texts["2.1"], "",
            f"The thesis numbers (relative errors down to {p.given(1e-7)} and dropping "
            f"{p.num('2.1/thesis_drop_4_to_5', '.0f')}x from {p.given(4)} to {p.given(5)} DoF) "
            "are below the arc-vs-chord gap of any equal-segment PRB whose links have the "
            "segments' arc length, so we read them as tip errors of joints placed on the "
            "continuum curve (third column, solver round-off). With links of arc length (Eq. "
            "2.6, what Tables 2.3/2.6 measure) our error falls as `n^-p` with p = "
            f"{p.num('2.1/arc_error_order', '.2f')}.", ""]


def _catheter(texts, p, grid):
    thesis_k2 = [row["thesis"][1] for row in p.tables["2.2"].values() if row["thesis"]]
    longer = ", ".join(p.num(f"2.2_longer/{n}", ".4f") for n in grid.dofs)
    below = p.tables["summary"]["catheter_thesis_below_percent"]
    comparison = ("The thesis tabulates none of these DoFs." if below is None else
                  f"The thesis values are on average "
                  f"{p.num('summary/catheter_thesis_below_percent', '.0f')} % lower, close to "
                  f"`EI/l` for a {p.given(60)} mm catheter: fitting S = {p.given(60)} mm gives "
                  f"k2 = {longer} for n = {', '.join(p.given(n) for n in grid.dofs)} (thesis "
                  f"{', '.join(p.given(k) for k in thesis_k2)}), so the thesis seems to have "
                  f"fitted a longer catheter than the {p.given(50)} mm it states.")
    return ["### Tables 2.2-2.3: straight catheter (Ch. 2.4.1)", "",
            f"Readings: S = {p.given(50)} mm, EI = {p.given(350)} MPa x {p.given(4.91e-2)} mm^4, "
            f"and {p.given(np.prod(grid.catheter_loads))} loads as "
            f"{p.given(grid.catheter_loads[0])} signed force magnitudes in [{p.given(-4)}, "
            f"{p.given(4)}] mN x {p.given(grid.catheter_loads[1])} directions on "
            f"[{p.given(0)}, pi) x "
            f"{p.given(grid.catheter_loads[2])} moments in [{p.given(-250)}, {p.given(250)}] "
            f"mN.mm (the thesis's {p.given(3410)} loads). e_theta is normalised by the "
            "largest `|theta_t|` "
            "of the set, since a straight tube has `theta_t^0 = 0`.", "", *texts["2.2"], "",
            f"Our k2 is `EI/l` (Hencky: `k1 = 2 EI/l`) to "
            f"{p.num('summary/catheter_k2_vs_beam_percent', '.2f')} %. {comparison} The large "
            "e_fx is physics, not a bug: fx is along the straight catheter and bends it only "
            "through the other loads, so it is barely observable from joint deflections.", ""]


def _segments(texts, p, grid):
    data = p.tables["2.7-2.10_segments"]
    falls = all(c < 0 for c in data["k_vs_length_correlation"])
    correlations = ", ".join(p.num(f"2.7-2.10_segments/k_vs_length_correlation/{i}", ".2f")
                             for i in range(3))
    best = "/".join(p.num(f"2.7-2.10_segments/best_ptheta_lengths_mm/{i}", ".1f")
                    for i in range(3))
    return ["### Fig. 2.7-2.10: 3-DoF catheter models over segment-length combinations", "",
            f"Reading: l_i are multiples of S/{p.given(grid.segment_units)} with at most "
            f"{p.given(grid.segment_max_units)} units and `l1 + l2 + l3 = S` "
            f"({p.num('2.7-2.10_segments/count', 'd')} combinations; the thesis's "
            f"{p.given(82)} with "
            "the full grid). Plots: `fig2_8_stiffness.png`, `fig2_9_position_errors.png`, "
            "`fig2_10_force_errors.png`. Best combination per error:", "", texts["segments"], "",
            f"Correlation of k_i with l_i: {correlations} "
            + ("(each k_i falls as its segment grows, as in the thesis)" if falls else
               "(not every k_i falls as its segment grows, unlike the thesis)")
            + f"; the tip-angle error is smallest at l1/l2/l3 = {best} mm.", ""]


def _ctr(texts, p, grid):
    return ["### Tables 2.5-2.6: CTR inner tube (Table 2.4)", "", *texts["2.5"], "",
            f"Stiffnesses agree to {p.num('summary/ctr_k_max_diff_percent', '.2f')} %; our "
            f"position errors are {p.num('summary/ctr_position_ratio/0', '.2f')}-"
            f"{p.num('summary/ctr_position_ratio/1', '.2f')}x the thesis's (the residual is "
            "the arc-vs-chord link error, sensitive to the exact grid). The force errors do "
            f"not agree: ours are {p.num('summary/ctr_force_ratio/0', '.3g')}-"
            f"{p.num('summary/ctr_force_ratio/1', '.3g')}x the thesis's. Ours are what "
            "`(J^T)^+ K dphi` gives for these fitted k (Eq. 2.17 read literally); the thesis's "
            f"e_fy falls {p.num('summary/thesis_ctr_efy_drop', '.0f')}x from n = {p.given(3)} "
            f"to {p.given(20)} while its e_fx falls {p.num('summary/thesis_ctr_efx_drop', '.1f')}"
            "x, below what a few-DoF model can give from joint deflections, and we could not "
            "find a reading that reproduces them.", ""]


def _curved(texts, p, grid):
    lines = ["### Tables 2.7-2.8: radius of curvature linear from 27 mm (base) to 9 mm (tip)",
             "", *texts["2.7"], "",
             f"Here the third column is k3 for n = {p.given(3)} and k_n otherwise. Our "
             "stiffnesses agree with the thesis to "
             f"{p.num('summary/curved_k_max_diff_percent', '.2f')} % "
             f"(including the two-valued k for n >= {p.given(4)})"]
    if "curved_k3_diff_percent" in p.tables["summary"]:
        e_px = p.tables["2.8"]["e_px"]["ours"][grid.dofs.index(3)]
        lines[-1] += (f", except k3 of the 3-DoF model "
                      f"({p.num('summary/curved_k3_diff_percent', '+.1f')} %); the thesis's e_px "
                      f"= {p.given(5.9569, '.2f')} % for n = {p.given(3)} against our "
                      f"{p.num(f'2.8/e_px/ours/{grid.dofs.index(3)}', '.2f')} % "
                      + ("makes its 3-DoF row look like an outlier of its own solver."
                         if e_px < 5.9569 / 2 else "is close to ours."))
    else:
        lines[-1] += "."
    return lines + [""]


def _nonuniform(texts, p, grid):
    from .ch2 import THESIS

    largest = max(grid.dofs)
    thesis = THESIS["2.9"].get(largest)
    profile = (f"thesis {p.given(thesis[2] / thesis[0], '.3f')}, " if thesis else "")
    ratio = p.tables["summary"]["nonuniform_thesis_over_ours"]
    scale = ("" if ratio is None else
             f" The thesis's scale is {p.num('summary/nonuniform_thesis_over_ours', '.1f')}x "
             "ours, not the catheter-length reading of Table 2.2 (which gives "
             f"{p.num('summary/catheter_thesis_over_ours', '.2f')}x): the thesis must have used "
             "a different EI for this case, which it does not state.")
    return ["### Tables 2.9-2.10: catheter with EI(s) = EI (1 - s / 2S)", "", *texts["2.9"], "",
            f"Profile k_n / k_1: {profile}ours "
            f"{p.num('summary/nonuniform_kn_over_k1', '.3f')} at n = {p.given(largest)}."
            + scale, ""]


def _variable(texts, p, grid):
    n = p.given(grid.variable_dof)
    return [f"### Fig. 2.11 and Eq. (2.18): {n}-DoF variable-length model, q3 in "
            f"[{p.given(5)}, {p.given(27)}] mm", "", texts["fig2_11"], "",
            f"For a uniform tube the power law is exact with sigma = {p.given(1)} "
            "(`k = c EI n / q3`): "
            f"fitted sigma {p.num('fig2_11/k1/1', '.4f')} (k1) and "
            f"{p.num('fig2_11/k2/1', '.4f')} (k2), kappa / Hencky's `2 EI n` and `EI n` = "
            f"{p.num('fig2_11/kappa_over_hencky/k1', '.4f')} and "
            f"{p.num('fig2_11/kappa_over_hencky/k2', '.4f')}; the k2 law deviates from the "
            f"fitted k2 by at most {p.num('fig2_11/k2_law_worst_deviation_percent', '.3f')} %.",
            ""]


def _algorithm1(texts, p):
    data = p.tables["algorithm1"]
    lower = data["mean_error"]["algorithm1"] < data["mean_error"]["algorithm2"]
    stopped = data["algorithm1"]["evaluations"] >= data["budget"]
    return [f"### Algorithm 1 vs Algorithm 2 (3-DoF, inner tube, "
            f"{p.num('algorithm1/loads', 'd')} loads)", "", texts["algorithm1"], "",
            "Algorithm 1 solves for l, k and all joint angles (`n (N + 2)` unknowns) by least "
            "squares of both objectives (sparse finite-difference Jacobian). On its own "
            "training loads its mean Eq. (2.17) error is "
            f"{p.num('algorithm1/mean_error/algorithm1', '.3g')} % against Algorithm 2's "
            f"{p.num('algorithm1/mean_error/algorithm2', '.3g')} % "
            + ("(lower, because the joint angles of every load are free parameters)"
               if lower else "(not lower, despite its free joint angles)")
            + f", but its k1 is {p.num('algorithm1/k1_over_hencky', '.3g')}x `2 EI/l1`; it "
            + (f"stopped at its budget of {p.num('algorithm1/budget', 'd')} evaluations "
               "with an answer that depends on the start" if stopped else
               f"converged after {p.num('algorithm1/algorithm1/evaluations', 'd')} evaluations")
            + f", it costs {p.num('algorithm1/time_ratio', '.0f')}x the time of Algorithm 2, "
            "and its angles say nothing about a new load.", ""]
