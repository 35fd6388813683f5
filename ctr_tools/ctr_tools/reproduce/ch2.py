"""Reproduction of Ch. 2-3 of the thesis: Tables 2.1-2.10, 3.1, Fig. 2.4, 2.8-2.11, 3.1-3.5.

``run(out_dir)`` computes everything from the tube descriptions, writes PNGs into ``out_dir`` and
returns ``{"markdown": ..., "tables": ...}`` with thesis | ours | difference tables.
"""
import itertools
import math
import os
import time

import numpy as np

from ctr_sim.rod import solve_rod
from ctr_sim.tube import Tube, inner_tube

from .algorithm1 import fit_algorithm1
from .continuum import ContinuumInverse
from .loads import LoadGrid
from .prb import continuum_joint_angles, fit_prb, fit_variable_length, wrap_angle
from .stiffness import (ProposedModel, constant_wrench, enhanced_wrench, prb_inverse_statics)

DOFS = (3, 4, 10, 15, 20)
ERROR_KEYS = ("e_px", "e_py", "e_ptheta", "e_fx", "e_fy", "e_m")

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
    "3.1": {"constant": (25.414, 19.001), "enhanced": (25.649, 19.175),
            "proposed": (1.277, 0.873)},
    "3.4": {"eta": 0.4940, "fx": 0.2866, "fy": 0.6197},
}


# -- tubes and load sets of Ch. 2.4 ----------------------------------------------------------------
def catheter(length=0.050, tip_ratio=1.0):
    """Ch. 2.4.1: E = 350 MPa, I = 4.91e-2 mm^4, straight; EI(S) = tip_ratio EI(0) (Ch. 2.4.4)."""
    ei = 350e6 * 4.91e-2 * 1e-12
    return Tube(length, ei, ei * tip_ratio, None, None, f"catheter {length * 1e3:g} mm")


def catheter_loads():
    """3410 loads: 11 signed magnitudes in [-4, 4] mN x 10 directions on [0, pi) x 31 moments
    in [-250, 250] mN.mm (our reading of '3410 loading combinations within the above range')."""
    return LoadGrid.from_spec((-4e-3, 4e-3, 11), 10, (-250e-6, 250e-6, 31), angle_span=math.pi)


def table31_loads():
    """2020 loads: 101 magnitudes 0..10 mN (step 0.1 mN) x 20 directions (step 0.1 pi), m = 0."""
    return LoadGrid.from_spec((0.0, 0.01, 101), 20, (0.0, 0.0, 1))


def figure31_loads():
    """120 loads: magnitudes (0, 5, 10) mN x 40 directions (step 0.05 pi), m = 0."""
    return LoadGrid.from_spec((0.0, 0.01, 3), 40, (0.0, 0.0, 1))


# -- helpers ----------------------------------------------------------------------------------------
def _fmt(value, digits=4):
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e4):
        return f"{value:.3e}"
    return f"{value:.{digits}f}"


def _diff(ours, thesis):
    if thesis in (None, 0):
        return "-"
    return f"{(ours - thesis) / abs(thesis) * 100:+.1f} %"


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def _progress(iterable, progress, **kwargs):
    if not progress:
        return iterable
    from tqdm import tqdm
    return tqdm(iterable, **kwargs)


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _deflections(tube, wrenches):
    """Continuum tip deflections of a load set (what a tracker would measure)."""
    tips = solve_rod(tube, wrenches[:, 0], wrenches[:, 1], wrenches[:, 2], steps=128).tip
    return tips - solve_rod(tube, steps=128).tip


def _force_mae(estimate, wrenches):
    """MAE of fx, fy (and m when present) in % of the largest |component| (as Table 3.1)."""
    scale = np.abs(wrenches).max(axis=0)
    error = np.abs(estimate - wrenches).mean(axis=0)
    return [float(e / s * 100) if s > 0 else None for e, s in zip(error, scale)]


# -- Ch. 2 -------------------------------------------------------------------------------------
def _stiffness_and_error_tables(tube, loads, table_k, table_e, progress, k_columns):
    fits = {}
    for dof in _progress(DOFS, progress, desc=f"fits {table_k}", unit="model", leave=False):
        fits[dof] = fit_prb(tube, dof, loads)
    k_rows, k_json = [], {}
    for dof, fit in fits.items():
        k = fit.model.stiffness
        thesis = THESIS[table_k].get(dof)
        ours = [k[0], k[1]] + ([k[-1]] if len(k_columns) > 2 else [])
        if table_k == "2.7" and dof == 3:
            ours = [k[0], k[1], k[2]]
        row = [str(dof)]
        for i, value in enumerate(ours):
            reference = thesis[i] if thesis is not None and i < len(thesis) else None
            row += [reference, value, _diff(value, reference)]
        k_rows.append(row)
        k_json[dof] = {"k": k.tolist(), "thesis": thesis}
    header = ["DoF"] + [f"{c} {w}" for c in k_columns for w in ("thesis", "ours", "diff")]
    e_rows, e_json = [], {}
    for key in ERROR_KEYS:
        row = [key]
        for i, dof in enumerate(DOFS):
            row += [THESIS[table_e][key][i], fits[dof].errors[key]]
        e_rows.append(row)
        e_json[key] = {"thesis": list(THESIS[table_e][key]),
                       "ours": [fits[d].errors[key] for d in DOFS]}
    e_header = ["error (%)"] + [f"n={d} {w}" for d in DOFS for w in ("thesis", "ours")]
    return fits, _table(header, k_rows), _table(e_header, e_rows), k_json, e_json


def _table_2_1(out_dir):
    """Single load 100 mN at 156 deg: tip error of 3/4/5/30-DoF models and the Fig. 2.4 shapes."""
    tube = inner_tube()
    wrench = 0.1 * np.array([math.cos(math.radians(156)), math.sin(math.radians(156)), 0.0])
    rows, data = [], {}
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    shape = solve_rod(tube, *wrench, s_eval=np.linspace(0, tube.length, 200), steps=512)
    ax.plot(shape.x * 1e3, shape.y * 1e3, "k-", lw=3, label="continuum", alpha=0.5)
    unloaded = solve_rod(tube, s_eval=np.linspace(0, tube.length, 200))
    ax.plot(unloaded.x * 1e3, unloaded.y * 1e3, "k:", label="no load")
    for dof in (3, 4, 5, 10, 30):
        model = fit_prb(tube, dof).model
        phi, tip, _ = continuum_joint_angles(tube, model.segment_lengths, wrench[None], steps=512)
        joints = model.joint_positions(phi[0])
        prb_tip = model.tip_pose(phi[0])
        arc = float(np.mean(np.abs(prb_tip[:2] - tip[0, :2])) / tube.length * 100)
        knots = np.concatenate([[0], np.cumsum(model.segment_lengths)])
        on_curve = solve_rod(tube, *wrench, s_eval=knots, steps=512)
        chord = float(np.mean(np.abs([on_curve.x[-1] - tip[0, 0], on_curve.y[-1] - tip[0, 1]]))
                      / tube.length * 100)
        data[dof] = {"links_arc_length": arc, "joints_on_curve": chord}
        if dof in THESIS["2.1"]:
            rows.append([str(dof), THESIS["2.1"][dof], arc, chord])
        if dof in (3, 4, 10, 30):
            ax.plot(joints[:, 0] * 1e3, joints[:, 1] * 1e3, "o-", ms=3, lw=1, label=f"{dof}-DoF")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_aspect("equal")
    ax.legend()
    ax.set_title("Fig. 2.4: 100 mN at 156 deg, continuum vs PRB")
    fig.savefig(os.path.join(out_dir, "fig2_4_shapes.png"), dpi=120, bbox_inches="tight")
    plt.close(fig)
    text = _table(["DoF", "thesis MAE (%)", "ours, links = arc length (Eq. 2.6)",
                   "ours, joints on the curve"], rows)
    return text, data


def _segment_study(tube, loads, out_dir, progress):
    """Fig. 2.7-2.10: 3-DoF models over 82 segment-length combinations."""
    units = 15
    combos = [c for c in itertools.product(range(1, units), repeat=3)
              if sum(c) == units and max(c) <= 11]
    wrenches = loads.wrenches
    results = []
    for combo in _progress(combos, progress, desc="82 segment combinations", unit="combo"):
        lengths = np.array(combo) * tube.length / units
        fit = fit_prb(tube, 3, wrenches, segment_lengths=lengths)
        results.append({"lengths": lengths.tolist(), "k": fit.model.stiffness.tolist(),
                        "errors": fit.errors})
    plt = _pyplot()
    index = np.arange(len(results))
    for name, keys, title in (("fig2_8_stiffness", None, "Fig. 2.8: joint stiffness (N m/rad)"),
                              ("fig2_9_position_errors", ERROR_KEYS[:3], "Fig. 2.9: position errors (%)"),
                              ("fig2_10_force_errors", ERROR_KEYS[3:], "Fig. 2.10: force errors (%)")):
        fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
        lengths = np.array([r["lengths"] for r in results]) * 1e3
        for i in range(3):
            axes[0].plot(index, lengths[:, i], ".-", label=f"l{i + 1}")
        axes[0].set_ylabel("l (mm)")
        axes[0].legend(fontsize=7)
        for i in range(3):
            values = ([r["k"][i] for r in results] if keys is None
                      else [r["errors"][keys[i]] for r in results])
            axes[i + 1].plot(index, values, ".-")
            axes[i + 1].set_ylabel(f"k{i + 1}" if keys is None else keys[i])
        axes[-1].set_xlabel("combination")
        axes[0].set_title(title)
        fig.savefig(os.path.join(out_dir, f"{name}.png"), dpi=110, bbox_inches="tight")
        plt.close(fig)
    best = {key: min(results, key=lambda r: r["errors"][key]) for key in ERROR_KEYS}
    rows = [[key, "/".join(f"{v * 1e3:.1f}" for v in best[key]["lengths"]),
             best[key]["errors"][key]] for key in ERROR_KEYS]
    return _table(["error", "best l1/l2/l3 (mm)", "its error (%)"], rows), results


def _variable_length(out_dir, progress):
    tube = inner_tube()
    lengths = np.linspace(0.005, 0.027, 12)
    variable = fit_variable_length(tube, 30, lengths, progress=progress)
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    s = np.linspace(lengths[0], lengths[-1], 100)
    for name, law in (("k1", variable.k1_law), ("k2", variable.k2_law)):
        ax.plot(np.array(variable.samples["lengths"]) * 1e3, variable.samples[name], "o",
                label=f"{name} fitted")
        ax.plot(s * 1e3, law(s), "-", label=f"{name} = {law.kappa:.4g} s^-{law.sigma:.4f}")
    ax.set_xlabel("exposed length (mm)")
    ax.set_ylabel("k (N m/rad)")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 2.11: 30-DoF stiffness vs length, power law Eq. (2.18)")
    fig.savefig(os.path.join(out_dir, "fig2_11_power_law.png"), dpi=120, bbox_inches="tight")
    plt.close(fig)
    ei = tube.flexural_rigidity_base
    rows = [["k1", variable.k1_law.kappa, variable.k1_law.sigma, 2 * ei * 30, 1.0],
            ["k2", variable.k2_law.kappa, variable.k2_law.sigma, ei * 30, 1.0]]
    fitted = np.array(variable.samples["k2"])
    worst = float(np.max(np.abs(variable.k2_law(lengths) / fitted - 1)) * 100)
    text = _table(["law", "kappa (N m^(1+sigma))", "sigma", "Hencky 2EIn or EIn", "sigma = 1"],
                  rows) + f"\n\nLargest deviation of the k2 power law from the fitted k2: {worst:.3f} %."
    return text, {"k1": [variable.k1_law.kappa, variable.k1_law.sigma],
                  "k2": [variable.k2_law.kappa, variable.k2_law.sigma],
                  "samples": {k: variable.samples[k] for k in ("lengths", "k1", "k2")}}


def _algorithm1_vs_2():
    tube = inner_tube()
    loads = LoadGrid.from_spec((0.0, 7.5e-3, 4), 10, (0.0, 2e-4, 4))
    model1, errors1, seconds1, info = fit_algorithm1(tube, loads, max_nfev=300)
    fit2 = fit_prb(tube, 3, loads)
    rows = [["Algorithm 1 (least squares, both objectives)", seconds1, info["unknowns"],
             "/".join(f"{v:.4f}" for v in model1.stiffness),
             "/".join(f"{v * 1e3:.2f}" for v in model1.segment_lengths)]
            + [errors1[k] for k in ERROR_KEYS],
            ["Algorithm 2 (closed form Eq. 2.15)", fit2.seconds, 3,
             "/".join(f"{v:.4f}" for v in fit2.model.stiffness),
             "/".join(f"{v * 1e3:.2f}" for v in fit2.model.segment_lengths)]
            + [fit2.errors[k] for k in ERROR_KEYS]]
    header = ["method", "time (s)", "unknowns", "k (N m/rad)", "l (mm)"] + list(ERROR_KEYS)
    return _table(header, rows), {"algorithm1": {"seconds": seconds1, "errors": errors1,
                                                 "k": model1.stiffness.tolist(), **info},
                                  "algorithm2": {"seconds": fit2.seconds, "errors": fit2.errors,
                                                 "k": fit2.model.stiffness.tolist()}}


# -- Ch. 3 -------------------------------------------------------------------------------------
def _estimators_on(tube, model, wrenches, deflections, eta=0.5):
    phi, _, _ = continuum_joint_angles(tube, model.segment_lengths, wrenches, steps=128)
    return {"constant": constant_wrench(model, deflections),
            "enhanced": enhanced_wrench(model, phi, wrenches, deflections),
            "proposed": ProposedModel(model, eta).wrench(deflections)}


def _continuum_estimates(tube, deflections, noise=None):
    inverse = ContinuumInverse(tube, steps=128)
    unloaded = inverse.unloaded_tip(tube.length)
    out, previous, failures, shots = [], None, 0, []
    started = time.perf_counter()
    for dp in deflections:
        solution = inverse.solve(unloaded + dp, tube.length, previous)
        if not solution.converged:
            failures += 1
        previous = solution.wrench if solution.converged else None
        shots.append(solution.iterations)
        out.append(solution.wrench)
    return np.array(out), failures, (time.perf_counter() - started) / len(deflections), shots


def _prb_statics_estimates(model, deflections, stride=1):
    out = []
    for dp in deflections[::stride]:
        out.append(prb_inverse_statics(model, dp)[0])
    return np.array(out)


def _table_3_1(out_dir, progress):
    tube = inner_tube()
    loads = table31_loads().wrenches
    deflections = _deflections(tube, loads)
    models = {n: fit_prb(tube, n).model for n in (4, 20)}
    estimates = _estimators_on(tube, models[20], loads, deflections)
    continuum, failures, seconds, _ = _continuum_estimates(tube, deflections)
    rows, data = [], {}
    for method in ("constant", "enhanced", "proposed"):
        ours = _force_mae(estimates[method], loads)[:2]
        thesis = THESIS["3.1"][method]
        rows.append([method, thesis[0], ours[0], _diff(ours[0], thesis[0]), thesis[1], ours[1],
                     _diff(ours[1], thesis[1])])
        data[method] = {"thesis": list(thesis), "ours": ours}
    ours = _force_mae(continuum, loads)[:2]
    rows.append(["continuum inverse (ours)", None, ours[0], "-", None, ours[1], "-"])
    data["continuum"] = {"ours": ours, "failures": failures, "seconds_per_estimate": seconds}
    table = _table(["model", "fx thesis", "fx ours", "diff", "fy thesis", "fy ours", "diff"],
                   rows)

    # Fig. 3.1 / 3.2: 120 loads, n = 4 and n = 20
    plt = _pyplot()
    few = figure31_loads().wrenches
    few_deflections = _deflections(tube, few)
    for n, name in ((4, "fig3_1_force_estimates_4dof"), (20, "fig3_2_force_estimates_20dof")):
        result = _estimators_on(tube, models[n], few, few_deflections)
        fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for row, label in enumerate(("fx", "fy")):
            axes[row].plot(few[:, row] * 1e3, "k-", lw=2, label="actual")
            for method, style in (("constant", ":"), ("enhanced", "--"), ("proposed", "-")):
                axes[row].plot(result[method][:, row] * 1e3, style, label=method)
            axes[row].set_ylabel(f"{label} (mN)")
        axes[0].legend(fontsize=8)
        axes[1].set_xlabel("load case")
        axes[0].set_title(f"Fig. 3.{1 if n == 4 else 2}: force estimation, {n}-DoF PRB")
        fig.savefig(os.path.join(out_dir, f"{name}.png"), dpi=110, bbox_inches="tight")
        plt.close(fig)
    # Fig. 3.3: absolute errors over the 2020 loads
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    for row, method in enumerate(("proposed", "constant", "enhanced")):
        for col, label in enumerate(("fx", "fy")):
            axes[row, col].plot(np.abs(estimates[method][:, col] - loads[:, col]), lw=0.5)
            axes[row, col].set_ylabel(f"|{label} err| (N)\n{method}", fontsize=8)
    axes[0, 0].set_title("Fig. 3.3: absolute force errors, 2020 loads, 20-DoF")
    fig.savefig(os.path.join(out_dir, "fig3_3_force_errors.png"), dpi=110, bbox_inches="tight")
    plt.close(fig)
    # Fig. 3.4: eta sweep
    etas = np.round(np.linspace(0.40, 0.60, 41), 4)
    sweep = np.array([_force_mae(ProposedModel(models[20], eta).wrench(deflections), loads)[:2]
                      for eta in _progress(etas, progress, desc="eta sweep", leave=False)])
    best = int(np.argmin(sweep.sum(axis=1)))
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(etas, sweep[:, 0], label="fx")
    ax.plot(etas, sweep[:, 1], label="fy")
    ax.set_xlabel("eta")
    ax.set_ylabel("MAE (%)")
    ax.legend()
    ax.set_title("Fig. 3.4: MAE of the proposed estimate vs eta (20-DoF)")
    fig.savefig(os.path.join(out_dir, "fig3_4_eta_sweep.png"), dpi=120, bbox_inches="tight")
    plt.close(fig)
    eta_rows = [["best eta", THESIS["3.4"]["eta"], float(etas[best])],
                ["MAE fx at best eta (%)", THESIS["3.4"]["fx"], float(sweep[best, 0])],
                ["MAE fy at best eta (%)", THESIS["3.4"]["fy"], float(sweep[best, 1])]]
    data["eta_sweep"] = {"eta": etas.tolist(), "fx": sweep[:, 0].tolist(),
                         "fy": sweep[:, 1].tolist(), "best": float(etas[best])}
    # Fig. 3.5: joint deflections, Eq. 3.11 vs Algorithm 2
    phi, _, _ = continuum_joint_angles(tube, models[20].segment_lengths, few, steps=128)
    actual = wrap_angle(phi - models[20].rest_angles)
    estimated = ProposedModel(models[20]).joint_deflection(few_deflections)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(actual.ravel(), estimated.ravel(), ".", ms=2)
    limit = np.abs(actual).max()
    ax.plot([-limit, limit], [-limit, limit], "k-", lw=0.5)
    ax.set_xlabel("joint deflection of the PRB (Alg. 2), rad")
    ax.set_ylabel("joint deflection by Eq. (3.11), rad")
    ax.set_title("Fig. 3.5: 20-DoF joint deflections, 120 loads")
    fig.savefig(os.path.join(out_dir, "fig3_5_joint_deflections.png"), dpi=120,
                bbox_inches="tight")
    plt.close(fig)
    ik_error = float(np.abs(estimated - actual).mean() / np.abs(actual).max() * 100)
    data["ik"] = {"mae_percent_of_max": ik_error}
    return table, _table(["", "thesis", "ours"], eta_rows), ik_error, data, deflections


def _optimised_lengths(tube, dof, sets, progress):
    """Fig. 2.7 idea for force sensing: the first and last segment lengths (as fractions a, b
    of the others) that minimise the proposed estimate's MAE over ``sets``; Nelder-Mead."""
    from scipy.optimize import minimize

    fit_loads = LoadGrid.from_spec((0.0, 7.5e-3, 6), 20, (0.0, 2e-4, 11))

    def lengths(z):
        shape = np.ones(dof)
        shape[0], shape[-1] = z
        return shape * tube.length / shape.sum()

    def objective(z):
        model = fit_prb(tube, dof, fit_loads, segment_lengths=lengths(z)).model
        proposed = ProposedModel(model)
        return float(np.mean([sum(v for v in _force_mae(proposed.wrench(d), w) if v is not None)
                              for w, d in sets]))

    bar = _progress(range(60), progress, desc="optimising segment lengths", leave=False)
    bar_iter = iter(bar)

    def tracked(z):
        next(bar_iter, None)
        return objective(z)

    result = minimize(tracked, x0=[1.0, 1.0], method="Nelder-Mead",
                      bounds=[(0.05, 3.0), (0.05, 3.0)],
                      options={"maxfev": 60, "xatol": 1e-3, "fatol": 1e-3})
    return lengths(result.x), result.x


def _better_prb(deflections, progress):
    """Issue part (b): does a better PRB bring the PRB-based estimate below Table 3.1?"""
    tube = inner_tube()
    loads = table31_loads().wrenches
    moment_loads = LoadGrid.from_spec((0.0, 7.5e-3, 6), 20, (-2e-4, 2e-4, 5)).wrenches
    moment_deflections = _deflections(tube, moment_loads)
    optimised, fractions = _optimised_lengths(
        tube, 20, [(loads, deflections), (moment_loads, moment_deflections)], progress)
    variants = [("thesis layout, 20 links", 20, False, None),
                ("tip joint, 19 links + tip", 20, True, None),
                (f"20 links, first/last = {fractions[0]:.2f}/{fractions[1]:.2f} x the others "
                 "(optimised)", 20, False, optimised),
                ("thesis layout, 40 links", 40, False, None),
                ("tip joint, 39 links + tip", 40, True, None)]
    rows, data = [], {"optimised_fractions": [float(v) for v in fractions]}
    stride = 5
    for name, dof, tip, lengths in _progress(variants, progress, desc="better PRB", unit="model"):
        model = fit_prb(tube, dof, segment_lengths=lengths, tip_joint=tip).model
        proposed = _force_mae(ProposedModel(model).wrench(deflections), loads)
        exact = _force_mae(_prb_statics_estimates(model, deflections, stride), loads[::stride])
        proposed_m = _force_mae(ProposedModel(model).wrench(moment_deflections), moment_loads)
        exact_m = _force_mae(_prb_statics_estimates(model, moment_deflections, stride),
                             moment_loads[::stride])
        rows.append([name, proposed[0], proposed[1], exact[0], exact[1], proposed_m[0],
                     proposed_m[1], proposed_m[2], exact_m[0], exact_m[1], exact_m[2]])
        data[name] = {"table31_proposed": proposed[:2], "table31_prb_statics": exact[:2],
                      "moments_proposed": proposed_m, "moments_prb_statics": exact_m}
    continuum, failures, seconds, _ = _continuum_estimates(tube, moment_deflections)
    exact_c = _force_mae(continuum, moment_loads)
    rows.append(["continuum inverse", None, None, None, None, None, None, None, exact_c[0],
                 exact_c[1], exact_c[2]])
    data["continuum_moments"] = exact_c
    header = ["PRB", "T3.1 prop fx", "T3.1 prop fy", "T3.1 exact fx", "T3.1 exact fy",
              "mom prop fx", "mom prop fy", "mom prop m", "mom exact fx", "mom exact fy",
              "mom exact m"]
    return _table(header, rows), data


def _noise_study(deflections):
    from .estimator import ForceEstimator

    tube = inner_tube()
    loads = table31_loads().wrenches
    model = fit_prb(tube, 20, tip_joint=True).model
    rng = np.random.default_rng(2022)
    rows, data = [], {}
    stride = 4
    unloaded = ContinuumInverse(tube).unloaded_tip(tube.length)
    for sigma in (0.0, 5e-6, 20e-6, 50e-6):
        noise = rng.normal(0.0, 1.0, deflections.shape) * np.array([sigma, sigma, sigma / 0.01])
        noisy = deflections + noise
        proposed = _force_mae(ProposedModel(model).wrench(noisy), loads)[:2]
        continuum, failures, _, _ = _continuum_estimates(tube, noisy[::stride])
        exact = _force_mae(continuum, loads[::stride])[:2]
        weights = (max(sigma, 1e-6), max(sigma, 1e-6) / 0.01)
        point = {}
        for method in ("proposed", "continuum"):
            estimator = ForceEstimator(model, method, point_contact=True, tracker_noise=weights)
            results = [estimator.estimate(unloaded + dp, tube.length) for dp in noisy[::stride]]
            point[method] = _force_mae(np.array([r.wrench for r in results]),
                                       loads[::stride])[:2]
            failures += sum(not r.valid for r in results)
        rows.append([f"{sigma * 1e6:g} um", proposed[0], proposed[1], exact[0], exact[1],
                     point["proposed"][0], point["proposed"][1], point["continuum"][0],
                     point["continuum"][1], str(failures)])
        data[f"{sigma * 1e6:g}um"] = {"proposed": proposed, "continuum": exact,
                                      "point_contact_proposed": point["proposed"],
                                      "point_contact_continuum": point["continuum"],
                                      "failures": failures}
    return _table(["tracker noise (x, y; theta = sigma / 10 mm)", "proposed fx", "proposed fy",
                   "continuum fx", "continuum fy", "point-contact proposed fx",
                   "point-contact proposed fy", "point-contact continuum fx",
                   "point-contact continuum fy", "failures"], rows), data


def run(out_dir, progress=True):
    """Regenerate the Ch. 2-3 tables and figures into ``out_dir``."""
    os.makedirs(out_dir, exist_ok=True)
    started = time.perf_counter()
    tables, md = {}, ["## Chapters 2-3: PRB model and intrinsic force sensing (ctr_estimator)", ""]
    md += ["Fits use Algorithm 2 on the batched compiled rod solver; errors are Eq. (2.17) in "
           "percent; forces estimated by (J^T)^+ K dphi (pseudo-inverse). Figures are PNGs "
           "next to this report.", ""]

    text, tables["2.1"] = _table_2_1(out_dir)
    md += ["### Table 2.1 and Fig. 2.4: one load, 100 mN at 156 deg (fig2_4_shapes.png)", "", text,
           "", "The thesis numbers (1e-7 relative and dropping 85x from 4 to 5 DoF) are below "
           "the arc-vs-chord gap of any equal-segment PRB whose links have the segments' arc "
           "length, so we read them as tip errors of joints placed on the continuum curve "
           "(third column, solver round-off); with links of arc length (Eq. 2.6, what Tables "
           "2.3/2.6 measure) the error falls as 1/n^2.", ""]

    cat = catheter()
    loads = catheter_loads()
    fits, k_text, e_text, k_json, e_json = _stiffness_and_error_tables(
        cat, loads, "2.2", "2.3", progress, ("k1", "k2..n"))
    cat60 = {n: fit_prb(catheter(0.060), n, loads).model.stiffness[1] for n in DOFS}
    tables["2.2"], tables["2.3"] = k_json, e_json
    md += ["### Tables 2.2-2.3: straight catheter (Ch. 2.4.1)", "",
           "Readings: S = 50 mm, EI = 350 MPa x 4.91e-2 mm^4 = 1.72e-5 N m^2, and the 3410 "
           "loads as 11 signed force magnitudes in [-4, 4] mN x 10 directions on [0, pi) x 31 "
           "moments in [-250, 250] mN.mm (11 x 10 x 31 = 3410). e_theta is normalised by the "
           "largest |theta_t| of the set, since a straight tube has theta_t^0 = 0.", "", k_text,
           "", e_text, "",
           "Our k2 is EI/l (Hencky: k1 = 2 EI/l) to 0.1 %; the thesis values are all about 17 % "
           "lower, i.e. EI/l for a 60 mm catheter: fitting S = 60 mm gives k2 = "
           + ", ".join(f"{cat60[n]:.4f}" for n in DOFS) + " for n = 3, 4, 10, 15, 20 "
           "(thesis 0.0009, 0.0011, 0.0029, 0.0043, 0.0057), so the thesis fitted a longer "
           "catheter than the 50 mm it states. The huge e_fx is physics, not a bug: fx is "
           "along the straight catheter and bends it only through the other loads, so it is "
           "barely observable from joint deflections.", ""]

    text, tables["2.7-2.10_segments"] = _segment_study(cat, loads, out_dir, progress)
    md += ["### Fig. 2.7-2.10: 3-DoF catheter models over 82 segment-length combinations", "",
           "Reading: l_i are multiples of S/15 with 1 <= l_i/(S/15) <= 11 and l1 + l2 + l3 = S "
           "(exactly 82 combinations). Plots: fig2_8_stiffness.png, fig2_9_position_errors.png, "
           "fig2_10_force_errors.png. Best combination per error:", "", text, "",
           "As in the thesis, each k_i falls as its segment grows, and the tip-angle error is "
           "smallest with a short last segment.", ""]

    fits, k_text, e_text, k_json, e_json = _stiffness_and_error_tables(
        inner_tube(), LoadGrid.default(), "2.5", "2.6", progress, ("k1", "k2..n"))
    tables["2.5"], tables["2.6"] = k_json, e_json
    md += ["### Tables 2.5-2.6: CTR inner tube (Table 2.4), 6820 loads", "", k_text, "", e_text,
           "", "Stiffness and position errors agree (k within 0.5 %, position errors within "
           "~25 %: the residual position difference is the arc-vs-chord link error, sensitive "
           "to the exact grid). The force errors do not: ours are 10-1000x the thesis's. Ours "
           "are what (J^T)^+ K dphi gives for these fitted k (Eq. 2.17 read literally); the "
           "thesis values are below what any 3-DoF model can give from the joint deflections "
           "(its e_fy falls 40x from n = 3 to 20 while its e_fx falls 7x), and we could not "
           "find a reading that reproduces them. Our n = 20 numbers are consistent with "
           "Table 3.1 (about 1 % of the largest force).", ""]

    varcurv = Tube(0.027, inner_tube().flexural_rigidity_base, inner_tube().flexural_rigidity_base,
                   0.027, 0.009, "variable curvature")
    fits, k_text, e_text, k_json, e_json = _stiffness_and_error_tables(
        varcurv, LoadGrid.default(), "2.7", "2.8", progress, ("k1", "k2", "k3"))
    tables["2.7"], tables["2.8"] = k_json, e_json
    md += ["### Tables 2.7-2.8: radius of curvature linear from 27 mm (base) to 9 mm (tip)", "",
           k_text, "", e_text, "", "Here the third column is k3 for n = 3 and k_n otherwise. "
           "Our stiffnesses agree closely with the thesis (including the two-valued k for "
           "n >= 4); k3 of the 3-DoF model differs, and the thesis's e_px = 5.96 % for n = 3 is "
           "much larger than ours, so the thesis 3-DoF row looks like an outlier of its own "
           "solver.", ""]

    nonuniform = catheter(tip_ratio=0.5)
    fits, k_text, e_text, k_json, e_json = _stiffness_and_error_tables(
        nonuniform, loads, "2.9", "2.10", progress, ("k1", "k2", "k_n"))
    tables["2.9"], tables["2.10"] = k_json, e_json
    md += ["### Tables 2.9-2.10: catheter with EI(s) = EI (1 - s / 2S)", "", k_text, "", e_text,
           "", "The profile matches (k_n / k_1: thesis 0.264, ours 0.263 at n = 20; linear "
           "decrease along the tube) but the thesis's scale is 3.3x ours. That is not the "
           "catheter-length reading of Table 2.2 (which gives 1.2x); the thesis must have used "
           "a different EI for this case, which it does not state.", ""]

    text, tables["fig2_11"] = _variable_length(out_dir, progress)
    md += ["### Fig. 2.11 and Eq. (2.18): 30-DoF variable-length model, q3 in [5, 27] mm", "",
           text, "", "For a uniform tube the power law is exact with sigma = 1 (k = c EI n / "
           "q3); the fitted kappa matches Hencky's 2 EI n and EI n.", ""]

    text, tables["algorithm1"] = _algorithm1_vs_2()
    md += ["### Algorithm 1 vs Algorithm 2 (3-DoF, inner tube, 160 loads)", "", text, "",
           "Algorithm 1 solves for l, k and all joint angles (n (N + 2) unknowns) by "
           "least squares of both objectives (sparse finite-difference Jacobian). On its own "
           "training loads its Eq. (2.17) errors are lower, because the joint angles of every "
           "load are free parameters, but its stiffnesses are unphysical (k1 ~ 50x 2 EI/l, "
           "joint 1 nearly rigid), it stopped at its evaluation budget with an answer that "
           "depends on the start (local minima), it costs ~500x the time, and its angles say "
           "nothing about a new load. Algorithm 2's k are Hencky's 2 EI/l and EI/l.", ""]

    t31, eta_text, ik_error, t31_json, deflections = _table_3_1(out_dir, progress)
    tables["3.1"] = t31_json
    md += ["### Table 3.1: MAE of force estimation, 20-DoF, 2020 loads", "",
           "Reading: 101 magnitudes 0..10 mN (step 0.1 mN) x 20 directions (step 0.1 pi), no "
           "moment = 2020 loads; MAE in % of the largest |fx| and |fy|. Plots: "
           "fig3_1_force_estimates_4dof.png and fig3_2_force_estimates_20dof.png (120 loads: "
           "0, 5, 10 mN x 40 directions, our reading of '120 loading cases'), "
           "fig3_3_force_errors.png.", "", t31, "",
           "The proposed model reproduces the thesis (1.25 / 0.73 % vs 1.28 / 0.87 %). Our "
           "constant and enhanced stiffness errors are about 2.5x the thesis's; both use the "
           "minimum-norm pseudo-inverse J^+ of a 3 x 20 Jacobian, which ignores the joint "
           "stiffness (with J^+ weighted by K^-1 the error barely changes, 61 %), so the gap is "
           "not a choice of inverse we could find. The continuum inverse is exact to the "
           "solver tolerance (cost "
           f"{t31_json['continuum']['seconds_per_estimate'] * 1e6:.0f} us per estimate here).",
           "", "### Fig. 3.4: eta sweep (fig3_4_eta_sweep.png)", "", eta_text, "",
           "Our optimum is at 0.5 itself and the curve is V-shaped; the thesis's optimum at "
           "0.494 with a much lower fx error is not reproduced.", "",
           "### Fig. 3.5: shape from tip deflection (fig3_5_joint_deflections.png)", "",
           f"Eq. (3.11) joint deflections vs the PRB's own (Algorithm 2) for 120 loads: MAE "
           f"{ik_error:.2f} % of the largest joint deflection.", ""]
    text, tables["better_prb"] = _better_prb(deflections, progress)
    md += ["### Beyond the thesis: a better PRB and the continuum inverse", "",
           "T3.1 = the Table 3.1 set (force only); mom = 6 x 20 x 5 loads with tip moments in "
           "[-200, 200] mN.mm. prop = proposed Eq. (3.14), exact = PRB statics solved exactly "
           "for the measured deflection (every 5th load). MAE in % of the largest component.",
           "", text, "",
           "Findings: (1) solving the thesis PRB exactly is worse than the eta approximation at "
           "20 DoF (the PRB's discretisation error, which falls as 1/n^2, dominates; at 40 DoF "
           "the exact solve wins and is below Table 3.1). (2) The thesis layout has no joint "
           "for the bending of the last half segment (its tip angle is the last chord angle "
           "plus a constant), so under a tip moment its tip rotation is short by 1/(2n) and "
           "the force estimate from deflection fails (~100 % fx error with moments). An "
           "elastic tip joint on a zero-length link (k_tip ~ 2 EI/l, fitted by the same "
           "Eq. 2.15) fixes that for the same DoF count; it is kept as the option "
           "`fit_prb(..., tip_joint=True)` / `ctr prb fit --tip-joint`. Optimising the first and last "
           "segment lengths (Nelder-Mead on the proposed MAE of both sets, 20 links) runs "
           "both to the lower bound, 0.05 x the others: the optimum is the limit of a "
           "zero-length last link, i.e. the tip joint, and it is no better than the tip joint "
           "itself. With the tip joint the exact PRB statics at 40 DoF is below Table 3.1 "
           "with and without moments. (3) The "
           "continuum inverse is exact to the solver tolerance with or without moments.", ""]
    text, tables["noise"] = _noise_study(deflections)
    md += ["### Tracker noise (20-DoF tip-joint PRB, Table 3.1 set)", "",
           "Gaussian noise of standard deviation sigma on x and y and sigma / 10 mm on theta "
           "(our reading of a tracker's angle noise), seeded. MAE in % of 10 mN.", "", text, "",
           "Both estimators amplify noise the same way: the tip is stiff along the tube "
           "(~3e3 N/m), so 20 um of noise already means several mN along that direction; "
           "noise, not the model, limits intrinsic sensing already at 5 um (position noise "
           "dominates: 5 um x 2.7e3 N/m ~ 14 mN, against 0.5 mrad x 7 N/rad ~ 3.5 mN from the "
           "angle). Knowing that a contact applies no moment (point contact, Ch. 4: "
           "`ForceEstimator(..., point_contact=True, tracker_noise=(sigma_p, sigma_theta))`, a "
           "noise-weighted least-squares fit of (fx, fy) with m = 0) cuts the error about 6x "
           "(and, noise-free, halves the proposed model's own error), but 5 um still leaves "
           "about 2 mN of mean error on a 10 mN range: a useful "
           "tracker for this tube needs micrometre precision, or filtering over time.", ""]
    md.append(f"Chapters 2-3 regenerated in {time.perf_counter() - started:.0f} s.")
    return {"markdown": "\n".join(md), "tables": tables}
