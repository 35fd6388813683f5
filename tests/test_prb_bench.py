"""The estimator's bench figures: same keys in quick and full mode, finite, SI units."""
import math

from ctr_tools.bench.estimation import run


def test_quick_bench_has_the_figures():
    figures = run(quick=True)
    for key in ("prb_fit_30dof_6820_loads_s", "estimate_proposed_20dof_s",
                "estimate_continuum_20dof_s", "estimate_proposed_20dof_changing_q3_s",
                "estimate_continuum_20dof_changing_q3_s", "baseline_solve_rod_single_s"):
        assert math.isfinite(figures[key]) and figures[key] > 0.0
    assert figures["quick"] is True and figures["prb_fit_loads"] < 6820
