"""Ch. 2 studies beyond the tables: segment lengths (Fig. 2.7-2.10), the variable-length model
(Fig. 2.11, Eq. 2.18) and Algorithm 1 against Algorithm 2."""
import itertools

import numpy as np

from ctr_estimator.algorithm1 import fit_algorithm1
from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import fit_prb, fit_variable_length
from ctr_sim.tube import inner_tube

from .common import progress_bar, pyplot, save, table
from .grid import Grid

ERROR_KEYS = ("e_px", "e_py", "e_ptheta", "e_fx", "e_fy", "e_m")
VARIABLE_LENGTHS = (0.005, 0.027)       # m, q3 range of Fig. 2.11
ALGORITHM1_FORCE = 7.5e-3               # N
ALGORITHM1_MOMENT = 2e-4                # N m
SEGMENT_PLOTS = (("fig2_8_stiffness.png", None, "Fig. 2.8: joint stiffness (N m/rad)"),
                 ("fig2_9_position_errors.png", ERROR_KEYS[:3], "Fig. 2.9: position errors (%)"),
                 ("fig2_10_force_errors.png", ERROR_KEYS[3:], "Fig. 2.10: force errors (%)"))


def segment_combinations(grid: Grid) -> list:
    """l_i = c_i S / units with 1 <= c_i <= max_units and sum c_i = units (82 for 15 / 11)."""
    units = grid.segment_units
    return [c for c in itertools.product(range(1, units), repeat=3)
            if sum(c) == units and max(c) <= grid.segment_max_units]


def segment_study(tube, loads, out_dir, grid: Grid, progress: bool):
    """Fig. 2.7-2.10: 3-DoF models over the segment-length combinations."""
    combos = segment_combinations(grid)
    results = []
    for combo in progress_bar(combos, progress, desc="segment combinations", unit="combo"):
        lengths = np.array(combo) * tube.length / grid.segment_units
        fit = fit_prb(tube, 3, loads.wrenches, segment_lengths=lengths)
        results.append({"lengths": lengths.tolist(), "k": fit.model.stiffness.tolist(),
                        "errors": fit.errors})
    _plot_segments(results, out_dir)
    lengths = np.array([r["lengths"] for r in results])
    k = np.array([r["k"] for r in results])
    best = {key: min(results, key=lambda r: r["errors"][key]) for key in ERROR_KEYS}
    rows = [[key, "/".join(f"{v * 1e3:.1f}" for v in best[key]["lengths"]),
             best[key]["errors"][key]] for key in ERROR_KEYS]
    data = {"combinations": results, "count": len(results),
            "k_vs_length_correlation": [float(np.corrcoef(lengths[:, i], k[:, i])[0, 1])
                                        for i in range(3)],
            "best_ptheta_lengths_mm": [v * 1e3 for v in best["e_ptheta"]["lengths"]]}
    return table(["error", "best l1/l2/l3 (mm)", "its error (%)"], rows), data


def _plot_segments(results, out_dir):
    plt = pyplot()
    index = np.arange(len(results))
    lengths = np.array([r["lengths"] for r in results]) * 1e3
    for name, keys, title in SEGMENT_PLOTS:
        fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
        for i in range(3):
            axes[0].plot(index, lengths[:, i], ".-", label=f"l{i + 1}")
            values = ([r["k"][i] for r in results] if keys is None
                      else [r["errors"][keys[i]] for r in results])
            axes[i + 1].plot(index, values, ".-")
            axes[i + 1].set_ylabel(f"k{i + 1}" if keys is None else keys[i])
        axes[0].set_ylabel("l (mm)")
        axes[0].legend(fontsize=7)
        axes[-1].set_xlabel("combination")
        axes[0].set_title(title)
        save(fig, out_dir, name, dpi=110)


def variable_length(out_dir, grid: Grid, progress: bool):
    """Fig. 2.11: k1, k2 of the variable-length PRB against q3 and the power laws (Eq. 2.18)."""
    tube = inner_tube()
    lengths = np.linspace(*VARIABLE_LENGTHS, grid.variable_lengths)
    variable = fit_variable_length(tube, grid.variable_dof, lengths, progress=progress)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    s = np.linspace(lengths[0], lengths[-1], 100)
    for name, law in (("k1", variable.k1_law), ("k2", variable.k2_law)):
        ax.plot(np.array(variable.samples["lengths"]) * 1e3, variable.samples[name], "o",
                label=f"{name} fitted")
        ax.plot(s * 1e3, law(s), "-", label=f"{name} = {law.kappa:.4g} s^-{law.sigma:.4f}")
    ax.set(xlabel="exposed length (mm)", ylabel="k (N m/rad)", yscale="log",
           title=f"Fig. 2.11: {grid.variable_dof}-DoF stiffness vs length, power law Eq. (2.18)")
    ax.legend(fontsize=8)
    save(fig, out_dir, "fig2_11_power_law.png")
    ei, n = tube.flexural_rigidity_base, grid.variable_dof
    hencky = {"k1": 2 * ei * n, "k2": ei * n}
    laws = {"k1": variable.k1_law, "k2": variable.k2_law}
    rows = [[name, law.kappa, law.sigma, hencky[name], 1.0] for name, law in laws.items()]
    fitted = np.array(variable.samples["k2"])
    data = {name: [law.kappa, law.sigma] for name, law in laws.items()}
    data.update({"kappa_over_hencky": {name: laws[name].kappa / hencky[name] for name in laws},
                 "k2_law_worst_deviation_percent":
                     float(np.max(np.abs(variable.k2_law(lengths) / fitted - 1)) * 100),
                 "samples": {k: variable.samples[k] for k in ("lengths", "k1", "k2")}})
    text = table(["law", "kappa (N m^(1+sigma))", "sigma", "Hencky 2EIn or EIn", "sigma = 1"],
                 rows)
    return text, data


def algorithm1_vs_2(grid: Grid):
    """Algorithm 1 (every unknown by least squares) against Algorithm 2, 3-DoF inner tube."""
    tube = inner_tube()
    forces, angles, moments = grid.algorithm1_loads
    loads = LoadGrid.from_spec((0.0, ALGORITHM1_FORCE, forces), angles,
                               (0.0, ALGORITHM1_MOMENT, moments))
    model1, errors1, seconds1, info = fit_algorithm1(tube, loads,
                                                     max_nfev=grid.algorithm1_evaluations)
    fit2 = fit_prb(tube, 3, loads)
    rows = []
    for name, seconds, unknowns, model, errors in (
            ("Algorithm 1 (least squares, both objectives)", seconds1, info["unknowns"], model1,
             errors1),
            ("Algorithm 2 (closed form Eq. 2.15)", fit2.seconds, 3, fit2.model, fit2.errors)):
        rows.append([name, seconds, unknowns, "/".join(f"{v:.4f}" for v in model.stiffness),
                     "/".join(f"{v * 1e3:.2f}" for v in model.segment_lengths)]
                    + [errors[k] for k in ERROR_KEYS])
    header = ["method", "time (s)", "unknowns", "k (N m/rad)", "l (mm)"] + list(ERROR_KEYS)
    hencky_k1 = 2 * tube.flexural_rigidity_base / model1.segment_lengths[0]
    data = {"loads": int(loads.size), "budget": grid.algorithm1_evaluations,
            "algorithm1": {"seconds": seconds1, "errors": errors1,
                           "k": model1.stiffness.tolist(), **info},
            "algorithm2": {"seconds": fit2.seconds, "errors": fit2.errors,
                           "k": fit2.model.stiffness.tolist()},
            "k1_over_hencky": float(model1.stiffness[0] / hencky_k1),
            "time_ratio": seconds1 / fit2.seconds,
            "mean_error": {"algorithm1": float(np.mean([errors1[k] for k in ERROR_KEYS])),
                           "algorithm2": float(np.mean([fit2.errors[k] for k in ERROR_KEYS]))}}
    return table(header, rows), data
