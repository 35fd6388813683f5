"""Ch. 3 of the thesis, intrinsic force sensing: Table 3.1 (two readings), Fig. 3.1-3.5.

``run(out_dir, grid)`` computes the estimates and plots, then the text from the tables. Table
3.1's constant and enhanced rows are computed in two readings: the full 3 x 3 wrench stiffness
on (dx, dy, dtheta), and pure tip forces (2 x n position Jacobian, 2 x 2 force block on dx, dy;
``force_only`` in ctr_estimator.stiffness).
"""
import time

import numpy as np

from ctr_estimator.continuum import ContinuumInverse
from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import continuum_joint_angles, fit_prb, wrap_angle
from ctr_estimator.stiffness import ProposedModel, constant_wrench, enhanced_wrench
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube

from . import ch3_beyond, ch3_text
from .ch2 import ctr_loads
from .common import Prose, Section, progress_bar, pyplot, save, table
from .grid import FULL, Grid

ROD_STEPS = 128
TABLE31_FORCE = 0.01                   # N, magnitudes 0..10 mN
ETA_RANGE = (0.40, 0.60)
#: What the thesis printed: Table 3.1 (MAE fx, fy in %) and Fig. 3.4 (best eta, MAE there).
THESIS = {"3.1": {"constant": (25.414, 19.001), "enhanced": (25.649, 19.175),
                  "proposed": (1.277, 0.873)},
          "3.4": {"eta": 0.4940, "fx": 0.2866, "fy": 0.6197}}
#: Table 3.1 rows: (key, label, estimator of (model, phi, loads, deflections)).
READINGS = {"wrench_3x3": False, "force_2x2": True}
STIFFNESS_ROWS = (
    ("constant", "constant (Eq. 3.1)",
     lambda m, phi, w, d, force: constant_wrench(m, d, force_only=force)),
    ("enhanced", "enhanced (Eq. 3.4), J at the loaded pose",
     lambda m, phi, w, d, force: enhanced_wrench(m, phi, w, d, force_only=force)),
    ("enhanced_rest_jacobian", "enhanced, J^+ of the unloaded pose, K_g loaded",
     lambda m, phi, w, d, force: enhanced_wrench(m, phi, w, d, force_only=force,
                                                 rest_jacobian=True)))


def table31_loads(grid: Grid = FULL) -> LoadGrid:
    """Magnitudes 0..10 mN x directions on [0, 2 pi), no moment (101 x 20 = 2020 loads)."""
    return LoadGrid.from_spec((0.0, TABLE31_FORCE, grid.table31_loads[0]),
                              grid.table31_loads[1], (0.0, 0.0, 1))


def figure31_loads(grid: Grid = FULL) -> LoadGrid:
    """Magnitudes (0, 5, 10) mN x directions (40: step 0.05 pi), no moment."""
    return LoadGrid.from_spec((0.0, TABLE31_FORCE, 3), grid.figure31_directions, (0.0, 0.0, 1))


def deflections(tube, wrenches: np.ndarray) -> np.ndarray:
    """Continuum tip deflections of a load set (what a tracker would measure)."""
    tips = solve_rod(tube, wrenches[:, 0], wrenches[:, 1], wrenches[:, 2], steps=ROD_STEPS).tip
    return tips - solve_rod(tube, steps=ROD_STEPS).tip


def force_mae(estimate: np.ndarray, wrenches: np.ndarray) -> list:
    """MAE of fx, fy (and m when present) in % of the largest |component| (as Table 3.1)."""
    scale = np.abs(wrenches).max(axis=0)
    error = np.abs(estimate - wrenches).mean(axis=0)
    return [float(e / s * 100) if s > 0 else None for e, s in zip(error, scale)]


def continuum_estimates(tube, tip_deflections):
    """Continuum inverse for each deflection, warm-started; (wrenches, failures, s/estimate)."""
    inverse = ContinuumInverse(tube, steps=ROD_STEPS)
    unloaded = inverse.unloaded_tip(tube.length)
    out, previous, failures = [], None, 0
    started = time.perf_counter()
    for dp in tip_deflections:
        solution = inverse.solve(unloaded + dp, tube.length, previous)
        failures += not solution.converged
        previous = solution.wrench if solution.converged else None
        out.append(solution.wrench)
    return np.array(out), failures, (time.perf_counter() - started) / len(tip_deflections)


def estimates_on(tube, model, wrenches, tip_deflections, force_only=False):
    """The constant, enhanced (two Jacobians) and proposed estimates of one load set."""
    phi, _, _ = continuum_joint_angles(tube, model.segment_lengths, wrenches, steps=ROD_STEPS)
    out = {key: estimate(model, phi, wrenches, tip_deflections, force_only)
           for key, _, estimate in STIFFNESS_ROWS}
    out["proposed"] = ProposedModel(model).wrench(tip_deflections)
    return out


def table_3_1(tube, model, loads, tip_deflections):
    """Table 3.1 in both readings plus the continuum inverse; (markdown, json)."""
    per_reading = {name: estimates_on(tube, model, loads, tip_deflections, force)
                   for name, force in READINGS.items()}
    rows, data = [], {}
    for key, label, _ in STIFFNESS_ROWS:
        thesis = THESIS["3.1"].get(key, (None, None))
        ours = {name: force_mae(per_reading[name][key], loads)[:2] for name in READINGS}
        rows.append([label, *thesis, *ours["wrench_3x3"], *ours["force_2x2"]])
        data[key] = {"thesis": list(thesis) if thesis[0] else None, **ours}
    proposed = force_mae(per_reading["wrench_3x3"]["proposed"], loads)[:2]
    rows.append(["proposed (Eq. 3.14)", *THESIS["3.1"]["proposed"], *proposed, None, None])
    data["proposed"] = {"thesis": list(THESIS["3.1"]["proposed"]), "wrench_3x3": proposed}
    continuum, failures, seconds = continuum_estimates(tube, tip_deflections)
    rows.append(["continuum inverse (ours)", None, None, *force_mae(continuum, loads)[:2],
                 None, None])
    data["continuum"] = {"wrench_3x3": force_mae(continuum, loads)[:2], "failures": failures,
                         "seconds_per_estimate": seconds}
    header = ["model", "fx thesis", "fy thesis", "fx 3 x 3", "fy 3 x 3", "fx 2 x 2 force",
              "fy 2 x 2 force"]
    return table(header, rows), data, per_reading["wrench_3x3"]


def run(out_dir, grid: Grid = FULL, progress: bool = True) -> Section:
    """Regenerate Table 3.1 and Fig. 3.1-3.5 into ``out_dir``."""
    tube = inner_tube()
    fit_loads = ctr_loads(grid)
    loads = table31_loads(grid).wrenches
    measured = deflections(tube, loads)
    models = {n: fit_prb(tube, n, fit_loads).model
              for n in sorted({*grid.figure31_dofs, grid.table31_dof})}
    model = models[grid.table31_dof]
    tables = {"settings": {"loads": len(loads), "magnitudes": grid.table31_loads[0],
                           "directions": grid.table31_loads[1], "dof": grid.table31_dof}}
    text31, tables["3.1"], estimates = table_3_1(tube, model, loads, measured)
    few = figure31_loads(grid).wrenches
    few_measured = deflections(tube, few)
    tables["settings"]["figure_loads"] = len(few)
    for n, name in zip(grid.figure31_dofs, ("fig3_1_force_estimates_4dof.png",
                                            "fig3_2_force_estimates_20dof.png")):
        _plot_estimates(estimates_on(tube, models[n], few, few_measured), few, n, out_dir, name)
    _plot_errors(estimates, loads, out_dir)
    eta_text, tables["eta_sweep"] = eta_sweep(model, loads, measured, out_dir, grid, progress)
    tables["ik"] = joint_deflection_study(tube, model, few, few_measured, out_dir)
    tables["summary"] = ch3_text.summary(tables)
    prose = Prose(tables)
    markdown = ch3_text.markdown({"3.1": text31, "eta": eta_text}, prose)
    beyond = ch3_beyond.run(tube, fit_loads, loads, measured, grid, progress)
    tables.update(beyond.tables)
    return Section(markdown + "\n" + beyond.markdown, tables, prose.merged(beyond.prose))


def _plot_estimates(result, few, n, out_dir, name):
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for row, label in enumerate(("fx", "fy")):
        axes[row].plot(few[:, row] * 1e3, "k-", lw=2, label="actual")
        for method, style in (("constant", ":"), ("enhanced", "--"), ("proposed", "-")):
            axes[row].plot(result[method][:, row] * 1e3, style, label=method)
        axes[row].set_ylabel(f"{label} (mN)")
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("load case")
    axes[0].set_title(f"force estimation, {n}-DoF PRB")
    save(fig, out_dir, name, dpi=110)


def _plot_errors(estimates, loads, out_dir):
    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(9, 7), sharex=True)
    for row, method in enumerate(("proposed", "constant", "enhanced")):
        for col, label in enumerate(("fx", "fy")):
            axes[row, col].plot(np.abs(estimates[method][:, col] - loads[:, col]), lw=0.5)
            axes[row, col].set_ylabel(f"|{label} err| (N)\n{method}", fontsize=8)
    axes[0, 0].set_title(f"Fig. 3.3: absolute force errors, {len(loads)} loads")
    save(fig, out_dir, "fig3_3_force_errors.png", dpi=110)


def eta_sweep(model, loads, measured, out_dir, grid, progress):
    """Fig. 3.4: MAE of the proposed estimate against eta."""
    etas = np.round(np.linspace(*ETA_RANGE, grid.eta_points), 4)
    sweep = np.array([force_mae(ProposedModel(model, eta).wrench(measured), loads)[:2]
                      for eta in progress_bar(etas, progress, desc="eta sweep", leave=False)])
    best = int(np.argmin(sweep.sum(axis=1)))
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(etas, sweep[:, 0], label="fx")
    ax.plot(etas, sweep[:, 1], label="fy")
    ax.set(xlabel="eta", ylabel="MAE (%)", title="Fig. 3.4: MAE of the proposed estimate vs eta")
    ax.legend()
    save(fig, out_dir, "fig3_4_eta_sweep.png")
    rows = [["best eta", THESIS["3.4"]["eta"], float(etas[best])],
            ["MAE fx at best eta (%)", THESIS["3.4"]["fx"], float(sweep[best, 0])],
            ["MAE fy at best eta (%)", THESIS["3.4"]["fy"], float(sweep[best, 1])]]
    data = {"eta": etas.tolist(), "fx": sweep[:, 0].tolist(), "fy": sweep[:, 1].tolist(),
            "best": float(etas[best]), "best_fx": float(sweep[best, 0]),
            "best_fy": float(sweep[best, 1]), "interior": 0 < best < len(etas) - 1}
    return table(["", "thesis", "ours"], rows), data


def joint_deflection_study(tube, model, few, few_measured, out_dir):
    """Fig. 3.5: Eq. (3.11) joint deflections against the PRB's own (Algorithm 2)."""
    phi, _, _ = continuum_joint_angles(tube, model.segment_lengths, few, steps=ROD_STEPS)
    actual = wrap_angle(phi - model.rest_angles)
    estimated = ProposedModel(model).joint_deflection(few_measured)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(actual.ravel(), estimated.ravel(), ".", ms=2)
    limit = np.abs(actual).max()
    ax.plot([-limit, limit], [-limit, limit], "k-", lw=0.5)
    ax.set(xlabel="joint deflection of the PRB (Alg. 2), rad",
           ylabel="joint deflection by Eq. (3.11), rad",
           title=f"Fig. 3.5: {model.dof}-DoF joint deflections, {len(few)} loads")
    save(fig, out_dir, "fig3_5_joint_deflections.png")
    return {"mae_percent_of_max": float(np.abs(estimated - actual).mean()
                                        / np.abs(actual).max() * 100)}


