"""ctr fuzz: a short fuzz run, and that each failure class is detected when it happens.

The detection tests inject each failure through the machinery the fuzzer drives (a fake
``run_scenario``, a valid scenario passed off as invalid, a hang, a dying worker), so a fuzzer
that stopped seeing a class fails here. Workers are forked: a monkeypatch reaches them.
"""
import math
import os
import time

import pytest

from ctr_controller import closed_loop
from ctr_controller.scenario import load_scenario
from ctr_sim.validate import InputError
from ctr_tools import fuzz
from ctr_tools.cli import main as ctr_main
from ctr_tools.fuzz_cases import Case, make_case, scenario_bytes

#: Failures the library shows today (/work/notes/fuzz-findings.md), by a fragment of their
#: reason. A short fuzz run may show these and nothing else; remove a line when it is fixed
#: (F1-F9 are fixed: tests/test_fuzz_fixes.py).
KNOWN_FINDINGS = ()
SHORT_SEED = 15   # 20 cases in about 10 s of two workers


def _valid_case(seed=7):
    """A short valid case built from a shipped scenario (k_e known, noise-free)."""
    data = load_scenario("case1-soft-a").to_dict()
    data["name"], data["duration"] = f"fuzz-{seed}", 0.15
    return Case(seed, True, "shipped case1-soft-a", data, file="direct", ticks=150)


def test_short_fuzz_run_counts_only_known_findings():
    report = fuzz.fuzz(20, seed=SHORT_SEED, jobs=2)
    assert report["runs"] == 20
    assert report["valid_runs"] + report["invalid_runs"] == 20
    assert report["valid_runs"] >= 10 and report["invalid_runs"] >= 1
    assert report["contact_runs"] >= 1       # the runs do reach the wall
    unknown = [f for f in report["failures"]
               if not all(any(k in f"{f['label']}: {part}" for k in KNOWN_FINDINGS)
                          for part in f["reason"].split("; "))]
    assert not unknown, f"new fuzz failures (replay with scripts/fuzz --replay SEED): {unknown}"
    assert set(fuzz.COUNTERS) <= set(report)


def test_cases_are_a_function_of_their_seed():
    first, again = make_case(123), make_case(123)
    assert first.to_dict() == again.to_dict()
    assert make_case(124).to_dict() != first.to_dict()
    seeds = fuzz.case_seeds(5, 3)
    assert seeds == [3_000_000 + i for i in range(5)]
    with pytest.raises(InputError, match="--runs"):
        fuzz.case_seeds(0, 3)


def test_a_valid_run_counts_nothing():
    outcome = fuzz.run_case(_valid_case())
    assert outcome["classes"] == [] and outcome["rejected"] is None
    assert outcome["max_true_force"] <= outcome["force_bound"]


def test_an_invalid_scenario_that_loads_is_counted():
    case = _valid_case()
    accepted = Case(case.seed, False, "valid, labelled invalid", case.data, file="direct")
    assert fuzz.run_case(accepted)["classes"] == ["invalid_accepted"]
    refused = Case(1, False, "environment.ke=-1", {**case.data, "environment": {
        "wall_gap": 2e-5, "ke": -1.0}}, file=None)
    assert fuzz.run_case(refused)["classes"] == []


@pytest.mark.parametrize("kind", ["binary", "truncated", "empty", "directory"])
def test_broken_scenario_files_are_refused(kind):
    case = make_case(5)
    broken = Case(case.seed, False, f"file:{kind}", _valid_case().data, file=kind)
    if kind != "directory":
        assert scenario_bytes(broken) != scenario_bytes(Case(1, False, "", broken.data))
    assert fuzz.run_case(broken)["classes"] == []


def test_a_crash_is_counted(monkeypatch):
    def crash(scenario, **kwargs):
        raise ZeroDivisionError("injected")

    monkeypatch.setattr(closed_loop, "run_scenario", crash)
    outcome = fuzz.run_case(_valid_case())
    assert outcome["classes"] == ["crashes"]
    assert "ZeroDivisionError: injected" in outcome["reason"]
    assert "tests/test_fuzz.py" in outcome["reason"]   # where it was raised


def test_an_input_error_mid_run_is_a_crash_and_at_load_a_rejection(monkeypatch):
    def refuse(scenario, **kwargs):
        raise InputError("q3: injected")

    monkeypatch.setattr(closed_loop, "run_scenario", refuse)
    assert fuzz.run_case(_valid_case())["classes"] == ["crashes"]
    bad = _valid_case()
    bad.data["environment"] = {"wall_gap": 2e-5, "ke": 0.0}
    outcome = fuzz.run_case(bad)
    assert outcome["classes"] == [] and "environment.ke" in outcome["rejected"]


def _patched_result(monkeypatch, change):
    original = closed_loop.run_scenario

    def run(scenario, **kwargs):
        result = original(scenario, **kwargs)
        change(result)
        return result

    monkeypatch.setattr(closed_loop, "run_scenario", run)


def test_a_nan_in_a_series_or_the_summary_is_counted(monkeypatch):
    _patched_result(monkeypatch, lambda r: r.timeseries["estimated_force_N"].__setitem__(
        3, math.nan))
    outcome = fuzz.run_case(_valid_case())
    assert outcome["classes"] == ["nan"] and "estimated_force_N" in outcome["reason"]
    _patched_result(monkeypatch, lambda r: r.summary.__setitem__("rms_force_error", math.inf))
    assert fuzz.run_case(_valid_case())["classes"] == ["nan"]


def test_nan_markers_are_reported_not_counted():
    series = {"force_bound_N": [math.nan, 1.0], "true_force_N": [0.0, 1.0]}
    assert fuzz.non_finite({"a": None, "b": 1.0}, series, {"force_bound_N"}) == \
        ([], ["force_bound_N"])
    series["force_bound_N"][1] = math.inf
    assert fuzz.non_finite({}, series, {"force_bound_N"}) == (["force_bound_N"], [])


def test_a_force_over_the_bound_is_counted(monkeypatch):
    scenario = load_scenario("case1-soft-a")
    bound = fuzz.force_bound(scenario)
    assert bound == pytest.approx(7.5e-3 + 5.0 * 5e-4 / 1000.0)

    def push(result):
        result.summary["max_true_force"] = 1.01 * fuzz.force_bound(result.scenario)

    _patched_result(monkeypatch, push)
    outcome = fuzz.run_case(_valid_case())
    assert outcome["classes"] == ["over_ceiling"]


def test_a_slow_run_is_counted():
    outcome = fuzz.run_case(_valid_case(), fuzz.Budget(tick_s=1e-9))
    assert outcome["classes"] == ["unbounded"] and "per tick" in outcome["reason"]


def _hang_or_die(monkeypatch, action):
    original = closed_loop.run_scenario

    def run(scenario, **kwargs):
        if isinstance(scenario, str):          # the worker's warm-up runs a shipped name
            return original(scenario, **kwargs)
        action()

    monkeypatch.setattr(closed_loop, "run_scenario", run)


def test_a_hang_is_killed_and_counted_and_the_fuzzer_goes_on(monkeypatch):
    _hang_or_die(monkeypatch, lambda: time.sleep(1e6))
    budget = fuzz.Budget(load_s=0.2, tick_s=1e-3, hang_slack_s=2.0)
    started = time.monotonic()
    outcomes = fuzz.run_cases([_valid_case(1), _valid_case(2)], budget, jobs=1)
    assert [o["classes"] for o in outcomes] == [["unbounded"], ["unbounded"]]
    assert "killed" in outcomes[0]["reason"]
    assert time.monotonic() - started < 120.0


def test_a_dying_worker_is_a_crash(monkeypatch):
    _hang_or_die(monkeypatch, lambda: os._exit(3))
    outcome = fuzz.run_cases([_valid_case()], jobs=1)[0]
    assert outcome["classes"] == ["crashes"] and "exit code 3" in outcome["reason"]


def test_summary_counts_each_class_once_per_case():
    outcomes = [
        {"seed": 1, "valid": True, "label": "a", "rejected": None, "classes": [],
         "reason": "", "contact": True, "ceiling_active": False, "solver_failures": 0,
         "max_true_force": 1e-3, "force_bound": 2e-3, "load_s": 0.1, "run_s": 0.1,
         "ticks": 10},
        {"seed": 2, "valid": False, "label": "b", "rejected": None,
         "classes": ["crashes", "crashes"], "reason": "crashes: x; crashes: y"}]
    report = fuzz.summarize(outcomes)
    assert (report["runs"], report["crashes"], report["valid_runs"]) == (2, 1, 1)
    assert report["failures"][0]["seed"] == 2 and report["max_force_over_bound"] == 0.5


def test_cli_refuses_bad_arguments_in_one_line(capsys):
    assert ctr_main(["fuzz", "--runs", "0", "--no-progress"]) == 2
    assert ctr_main(["fuzz", "--tick-budget", "-1"]) == 2
    assert ctr_main(["fuzz", "--save", "x.yaml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("ctr: error: --") for line in err)
