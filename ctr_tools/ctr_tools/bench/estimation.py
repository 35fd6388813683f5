"""Speed figures of the estimator package for ``scripts/bench --json``.

Fit: Algorithm 2 for a 30-DoF model on the 6820-load grid. Estimate: one wrench from one tip
pose with a 20-DoF model, proposed (Eq. 3.14) and continuum inverse (Newton on the rod BVP),
at a fixed q3 (per-q3 work cached, as at 1 kHz with q3 held) and with q3 changing every call.
The baseline measured in the same process is one ``solve_rod`` call for a single load.
"""
import time

import numpy as np

from ctr_estimator.estimator import ForceEstimator
from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import fit_prb, fit_variable_length
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube


def _per_call(func, repeat):
    func()                                       # warm up (compilation, caches)
    best = np.inf
    for _ in range(3):
        started = time.perf_counter()
        for _ in range(repeat):
            func()
        best = min(best, (time.perf_counter() - started) / repeat)
    return best


def run(quick=False):
    tube = inner_tube()
    grid = LoadGrid.from_spec((0.0, 7.5e-3, 4), 8, (0.0, 2e-4, 5)) if quick else LoadGrid.default()
    dof_fit = 10 if quick else 30
    repeat = 50 if quick else 500
    fit_prb(tube, 3, LoadGrid.from_spec((0.0, 1e-3, 2), 2, (0.0, 0.0, 1)))   # compile
    started = time.perf_counter()
    fit_prb(tube, dof_fit, grid)
    fit_seconds = time.perf_counter() - started

    variable = fit_variable_length(tube, 20, np.linspace(0.01, 0.027, 4),
                                   LoadGrid.from_spec((0.0, 7.5e-3, 4), 8, (0.0, 2e-4, 4)))
    wrench = (3e-3, -4e-3, 1e-5)
    q3 = 0.02
    pose = solve_rod(tube.exposed(q3), *wrench).tip
    figures = {"prb_fit_30dof_6820_loads_s": fit_seconds,
               "prb_fit_loads": int(grid.size), "prb_fit_dof": dof_fit}
    q3_values = np.linspace(0.015, 0.025, repeat)
    poses = [solve_rod(tube.exposed(q), *wrench).tip for q in q3_values]
    for method in ("proposed", "continuum"):
        estimator = ForceEstimator(variable, method)
        last = [estimator.estimate(pose, q3)]

        def fixed():
            last[0] = estimator.estimate(pose, q3, warm_start=last[0])

        figures[f"estimate_{method}_20dof_s"] = _per_call(fixed, repeat)
        figures[f"estimate_{method}_20dof_changing_q3_s"] = _changing_q3(
            ForceEstimator(variable, method), q3_values, poses)
    figures["baseline_solve_rod_single_s"] = _per_call(lambda: solve_rod(tube, *wrench),
                                                       repeat)
    for method in ("proposed", "continuum"):
        figures[f"estimate_{method}_vs_solve_rod_ratio"] = (
            figures[f"estimate_{method}_20dof_s"] / figures["baseline_solve_rod_single_s"])
    figures["quick"] = bool(quick)
    return figures


def _changing_q3(estimator, q3_values, poses):
    """Mean cost when every call brings a new q3 (each one pays the per-q3 precomputation),
    warm-started from the previous estimate as a 1 kHz loop would."""
    previous = None
    started = time.perf_counter()
    for q, pose in zip(q3_values, poses):
        previous = estimator.estimate(pose, q, warm_start=previous)
    return (time.perf_counter() - started) / len(q3_values)
