"""Ch. 2 of the thesis, PRB modelling: Tables 2.1-2.10, Fig. 2.4, 2.7-2.11, Algorithm 1 vs 2.

``run(out_dir, grid)`` fits the models, writes the PNGs, builds the tables and then the text,
whose numbers all come from the tables (:class:`.common.Prose`).
"""
import math

import numpy as np

from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import continuum_joint_angles, fit_prb
from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube, inner_tube

from . import ch2_studies, ch2_text
from .common import Prose, Section, diff, progress_bar, pyplot, relative_diff, save, table
from .grid import FULL, Grid

ERROR_KEYS = ("e_px", "e_py", "e_ptheta", "e_fx", "e_fy", "e_m")
CATHETER_LENGTH = 0.050                  # m, Ch. 2.4.1
LONGER_CATHETER = 0.060                  # m, the length the thesis's Table 2.2 fits
CATHETER_FORCE = 4e-3                    # N, signed magnitudes in [-4, 4] mN
CATHETER_MOMENT = 250e-6                 # N m
TABLE21_FORCE = 0.1                      # N, Table 2.1 / Fig. 2.4
TABLE21_ANGLE = 156.0                    # deg
CTR_FORCE = 7.5e-3                       # N, Ch. 2.4.2
CTR_MOMENT = 200e-6                      # N m

#: What the thesis printed (Tables 2.1-2.3, 2.5-2.10), by DoF or error key.
THESIS = {
    "2.1": {3: 0.2952e-4, 4: 0.0508e-4, 5: 0.0006e-4, 30: 0.0001e-4},
    "2.2": {3: (0.0019, 0.0009), 4: (0.0024, 0.0011), 10: (0.0059, 0.0029),
            15: (0.0087, 0.0043), 20: (0.0116, 0.0057)},
    "2.3": {"e_px": (0.2081, 0.1242, 0.0189, 0.0079, 0.0041),
            "e_py": (0.2956, 0.1834, 0.0266, 0.0112, 0.0058),
            "e_ptheta": (6.9509, 5.3135, 1.8691, 1.08647, 0.6990),
            "e_fx": (0.2683, 0.2006, 0.0772, 0.0512, 0.0382),
            "e_fy": (0.0168, 0.0129, 0.0018, 0.0008, 0.0005),
            "e_m": (0.3738, 0.2515, 0.0410, 0.0188, 0.0106)},
    "2.5": {3: (0.0205, 0.0099), 4: (0.0271, 0.0132), 10: (0.0666, 0.0329),
            15: (0.0995, 0.0493), 20: (0.1323, 0.0658)},
    "2.6": {"e_px": (0.3897, 0.2183, 0.0337, 0.0142, 0.0074),
            "e_py": (0.2137, 0.1197, 0.0185, 0.0078, 0.0040),
            "e_ptheta": (0.5353, 0.3919, 0.1357, 0.0791, 0.0508),
            "e_fx": (0.1373, 0.1019, 0.0400, 0.0265, 0.0199),
            "e_fy": (0.0168, 0.0096, 0.0016, 0.0007, 0.0004),
            "e_m": (0.5948, 0.3428, 0.0569, 0.0255, 0.0144)},
    "2.7": {3: (0.0205, 0.0099, 0.0130), 4: (0.0270, 0.0132), 10: (0.0665, 0.0329),
            15: (0.0993, 0.0493), 20: (0.1319, 0.0658)},
    "2.8": {"e_px": (5.9569, 0.3590, 0.0584, 0.0247, 0.0129),
            "e_py": (0.9082, 1.1030, 0.1697, 0.0714, 0.0371),
            "e_ptheta": (0.8184, 0.3919, 0.1357, 0.0791, 0.0508),
            "e_fx": (0.1868, 0.1001, 0.0403, 0.0269, 0.0202),
            "e_fy": (0.0420, 0.0199, 0.0030, 0.0013, 0.0007),
            "e_m": (2.0934, 0.7897, 0.1158, 0.0505, 0.0281)},
    "2.9": {3: (0.0063, 0.0028, 0.0022), 4: (0.0086, 0.0040, 0.0028),
            10: (0.0224, 0.0109, 0.0063), 15: (0.0339, 0.0166, 0.0092),
            20: (0.0454, 0.0224, 0.0120)},   # k1, k2, k_n
    "2.10": {"e_px": (0.0051, 0.0028, 0.0004, 0.0002, 0.0001),
             "e_py": (0.1112, 0.0633, 0.0099, 0.0042, 0.0022),
             "e_ptheta": (3.1931, 2.4242, 0.8994, 0.5328, 0.3452),
             "e_fx": (0.0827, 0.0635, 0.0317, 0.0261, 0.0238),
             "e_fy": (0.0144, 0.0139, 0.0169, 0.0178, 0.0183),
             "e_m": (0.3195, 0.2203, 0.3410, 0.3847, 0.4071)},
}
THESIS_DOFS = (3, 4, 10, 15, 20)          # the columns of the thesis's error tables


# -- tubes and load sets of Ch. 2.4 ---------------------------------------------------------------
def catheter(length: float = CATHETER_LENGTH, tip_ratio: float = 1.0) -> Tube:
    """Ch. 2.4.1: E = 350 MPa, I = 4.91e-2 mm^4, straight; EI(S) = tip_ratio EI(0) (Ch. 2.4.4)."""
    ei = 350e6 * 4.91e-2 * 1e-12
    return Tube(length, ei, ei * tip_ratio, None, None, f"catheter {length * 1e3:g} mm")


def catheter_loads(grid: Grid = FULL) -> LoadGrid:
    """Signed magnitudes in [-4, 4] mN x directions on [0, pi) x moments in [-250, 250] mN.mm
    (our reading of '3410 loading combinations within the above range': 11 x 10 x 31)."""
    forces, angles, moments = grid.catheter_loads
    return LoadGrid.from_spec((-CATHETER_FORCE, CATHETER_FORCE, forces), angles,
                              (-CATHETER_MOMENT, CATHETER_MOMENT, moments), angle_span=math.pi)


def ctr_loads(grid: Grid = FULL) -> LoadGrid:
    """Ch. 2.4.2: f in [0, 7.5] mN x directions on [0, 2 pi) x m in [0, 200] mN.mm (6820)."""
    forces, angles, moments = grid.ctr_loads
    return LoadGrid.from_spec((0.0, CTR_FORCE, forces), angles, (0.0, CTR_MOMENT, moments))


def variable_curvature_tube() -> Tube:
    """Ch. 2.4.3: radius of curvature linear from 27 mm (base) to 9 mm (tip)."""
    ei = inner_tube().flexural_rigidity_base
    return Tube(0.027, ei, ei, 0.027, 0.009, "variable curvature")


# -- Tables 2.1-2.10 ------------------------------------------------------------------------------
def stiffness_and_error_tables(tube, loads, names, k_columns, grid, progress):
    """Fit every DoF of ``grid``; returns (fits, k table, error table, k json, error json)."""
    table_k, table_e = names
    fits = {dof: fit_prb(tube, dof, loads) for dof in
            progress_bar(grid.dofs, progress, desc=f"fits {table_k}", unit="model", leave=False)}
    k_rows, k_json = [], {}
    for dof, fit in fits.items():
        k = fit.model.stiffness
        thesis = THESIS[table_k].get(dof)
        ours = [k[0], k[1]] + ([k[-1]] if len(k_columns) > 2 else [])
        if table_k == "2.7" and dof == 3:
            ours = [k[0], k[1], k[2]]
        row, diffs = [str(dof)], []
        for i, value in enumerate(ours):
            reference = thesis[i] if thesis is not None and i < len(thesis) else None
            row += [reference, value, diff(value, reference)]
            diffs.append(relative_diff(value, reference))
        k_rows.append(row)
        k_json[dof] = {"k": k.tolist(), "columns": [float(v) for v in ours], "thesis": thesis,
                       "diff_percent": diffs}
    header = ["DoF"] + [f"{c} {w}" for c in k_columns for w in ("thesis", "ours", "diff")]
    e_rows, e_json = [], {}
    for key in ERROR_KEYS:
        row = [key]
        for dof in grid.dofs:
            row += [_thesis_error(table_e, key, dof), fits[dof].errors[key]]
        e_rows.append(row)
        e_json[key] = {"thesis": [_thesis_error(table_e, key, d) for d in grid.dofs],
                       "ours": [fits[d].errors[key] for d in grid.dofs]}
    e_header = ["error (%)"] + [f"n={d} {w}" for d in grid.dofs for w in ("thesis", "ours")]
    return fits, table(header, k_rows), table(e_header, e_rows), k_json, e_json


def _thesis_error(name, key, dof):
    return THESIS[name][key][THESIS_DOFS.index(dof)] if dof in THESIS_DOFS else None


def table_2_1(out_dir, grid):
    """One load, 100 mN at 156 deg: tip error of the PRB models and the Fig. 2.4 shapes."""
    tube = inner_tube()
    angle = math.radians(TABLE21_ANGLE)
    wrench = TABLE21_FORCE * np.array([math.cos(angle), math.sin(angle), 0.0])
    loads = ctr_loads(grid)
    rows, data = [], {}
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    shape = solve_rod(tube, *wrench, s_eval=np.linspace(0, tube.length, 200), steps=512)
    ax.plot(shape.x * 1e3, shape.y * 1e3, "k-", lw=3, label="continuum", alpha=0.5)
    unloaded = solve_rod(tube, s_eval=np.linspace(0, tube.length, 200))
    ax.plot(unloaded.x * 1e3, unloaded.y * 1e3, "k:", label="no load")
    for dof in grid.shape_dofs:
        model = fit_prb(tube, dof, loads).model
        phi, tip, _ = continuum_joint_angles(tube, model.segment_lengths, wrench[None], steps=512)
        arc = float(np.mean(np.abs(model.tip_pose(phi[0])[:2] - tip[0, :2])) / tube.length * 100)
        knots = np.concatenate([[0], np.cumsum(model.segment_lengths)])
        on_curve = solve_rod(tube, *wrench, s_eval=knots, steps=512)
        chord = float(np.mean(np.abs([on_curve.x[-1] - tip[0, 0], on_curve.y[-1] - tip[0, 1]]))
                      / tube.length * 100)
        data[dof] = {"links_arc_length": arc, "joints_on_curve": chord}
        rows.append([str(dof), THESIS["2.1"].get(dof), arc, chord])
        joints = model.joint_positions(phi[0])
        ax.plot(joints[:, 0] * 1e3, joints[:, 1] * 1e3, "o-", ms=3, lw=1, label=f"{dof}-DoF")
    ax.set(xlabel="x (mm)", ylabel="y (mm)", aspect="equal",
           title="Fig. 2.4: 100 mN at 156 deg, continuum vs PRB")
    ax.legend()
    save(fig, out_dir, "fig2_4_shapes.png")
    dofs = np.array(grid.shape_dofs, dtype=float)
    arcs = np.array([data[d]["links_arc_length"] for d in grid.shape_dofs])
    data["arc_error_order"] = float(-np.polyfit(np.log(dofs), np.log(arcs), 1)[0])
    data["thesis_drop_4_to_5"] = THESIS["2.1"][4] / THESIS["2.1"][5]
    text = table(["DoF", "thesis MAE (%)", "ours, links = arc length (Eq. 2.6)",
                  "ours, joints on the curve"], rows)
    return text, data


def run(out_dir, grid: Grid = FULL, progress: bool = True) -> Section:
    """Regenerate the Ch. 2 tables and figures into ``out_dir``."""
    tables = {}
    text21, tables["2.1"] = table_2_1(out_dir, grid)
    cat, loads = catheter(), catheter_loads(grid)
    t22 = stiffness_and_error_tables(cat, loads, ("2.2", "2.3"), ("k1", "k2..n"), grid, progress)
    tables["2.2"], tables["2.3"] = t22[3], t22[4]
    tables["2.2_longer"] = {n: float(fit_prb(catheter(LONGER_CATHETER), n, loads).model
                                     .stiffness[1]) for n in grid.dofs}
    segments_text, tables["2.7-2.10_segments"] = ch2_studies.segment_study(
        cat, loads, out_dir, grid, progress)
    t25 = stiffness_and_error_tables(inner_tube(), ctr_loads(grid), ("2.5", "2.6"),
                                     ("k1", "k2..n"), grid, progress)
    tables["2.5"], tables["2.6"] = t25[3], t25[4]
    t27 = stiffness_and_error_tables(variable_curvature_tube(), ctr_loads(grid), ("2.7", "2.8"),
                                     ("k1", "k2", "k3"), grid, progress)
    tables["2.7"], tables["2.8"] = t27[3], t27[4]
    t29 = stiffness_and_error_tables(catheter(tip_ratio=0.5), loads, ("2.9", "2.10"),
                                     ("k1", "k2", "k_n"), grid, progress)
    tables["2.9"], tables["2.10"] = t29[3], t29[4]
    variable_text, tables["fig2_11"] = ch2_studies.variable_length(out_dir, grid, progress)
    algorithm_text, tables["algorithm1"] = ch2_studies.algorithm1_vs_2(grid)
    tables["summary"] = ch2_text.summary(tables, grid)
    prose = Prose(tables)
    texts = {"2.1": text21, "2.2": t22[1:3], "segments": segments_text, "2.5": t25[1:3],
             "2.7": t27[1:3], "2.9": t29[1:3], "fig2_11": variable_text,
             "algorithm1": algorithm_text}
    return Section(ch2_text.markdown(texts, prose, grid), tables, prose)
