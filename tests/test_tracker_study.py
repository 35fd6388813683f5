"""The tracker study's target checks on synthetic run results: the pooled coverage over seeds
and the closed-form bound of the 10 um check against a direct sum."""
import math
from dataclasses import replace

import numpy as np
import pytest

from ctr_tools.reproduce import study_tracker as study

SIZE = replace(study.QUICK, scenarios=("a", "b"), coverage_seeds=(1, 2), duration=3.0,
               target_duration=8.0)


def results():
    rows = {}
    for name in SIZE.scenarios:
        rows[("seed", name, 1)] = {"coverage_2sigma": 0.9, "rms_estimate_error": 2e-6,
                                   "crlb_rms_force": 2e-6}
        rows[("seed", name, 2)] = {"coverage_2sigma": 1.0, "rms_estimate_error": 4e-6,
                                   "crlb_rms_force": 2e-6}
        rows[("target", name, "model")] = {"contact_time": 0.4, "rms_force_error": 2e-5,
                                           "rms_estimate_error": 2e-5, "crlb_rms_force": 2.5e-5}
        rows[("target", name, "known_normal")] = {"crlb_rms_force": 9e-4}
    return rows


def test_coverage_is_pooled_over_seeds_and_the_error_ratio_is_an_rms():
    coverage = study._coverage(results(), SIZE)
    assert coverage["a"]["pooled"] == pytest.approx(0.95)
    assert coverage["a"]["error_over_bound"] == pytest.approx(math.sqrt((1 + 4) / 2))


def test_closed_form_bound_of_the_10um_check_against_the_sum_of_its_ticks():
    target = study._target(results(), SIZE)["a"]
    for duration in (3.0, 8.0):
        # the causal bound each tick from the settle time on, the touch-down window's
        # samples counted before contact; RMS by direct summation
        ticks = np.arange(study.SETTLE, duration - 0.4, 1e-3)
        direct = math.sqrt(np.mean((9e-4) ** 2 / (1000.0 * ticks + 64)))
        assert target["closed_form"][f"{duration:g}"] == pytest.approx(direct, rel=2e-3)
    # the 30 uN: out of reach in 3 s, within reach in 8 s, at 10 um and 0.9 mN
    assert target["closed_form"]["3"] > study.TARGET_10UM > target["closed_form"]["8"]


def test_the_new_tables_are_in_the_markdown():
    tables = {"settings": {"duration": 3.0, "target_duration": 8.0, "sigmas": []},
              "curves": {}, "presets": {}, "robustness": {}, "plot": "p.png",
              "max_true_force": 1e-3, "coverage": study._coverage(results(), SIZE),
              "target_10um": study._target(results(), SIZE)}
    text, _ = study.markdown(tables)
    assert "| a | 0.900 1.000 | 0.9500 | 1.5811 |" in text
    assert "closed-form bound, 8 s run (uN)" in text
