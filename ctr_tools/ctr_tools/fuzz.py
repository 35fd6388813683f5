"""Fuzzing the ``ctr sim run`` machinery: random valid and invalid scenarios, counted failures.

Each case (:mod:`ctr_tools.fuzz_cases`, a pure function of its seed) goes through what
``ctr sim run`` does: the scenario is written as YAML and read back with ``load_scenario`` (or
handed to ``Scenario(data)``), its PRB model is loaded or fitted, and a valid one is run with
``run_scenario`` for its short duration. Cases run in worker processes, each case under a time
budget, so a solve that never returns is killed and counted rather than hanging the fuzzer.

What is counted (a case may count in several classes):

crashes
    An exception other than ``InputError`` from any case, an ``InputError`` raised during the
    run of a scenario that loaded, or a worker process that died.
nan
    A non-finite number in the summary or in a series of a converged run (one whose plant
    contact solve converged at every tick). ``None`` (e.g. no error before contact) is not a
    number and does not count, nor does NaN in the columns that mark "not available" with it
    by design (``ctr_controller.evaluation.SENSING_COLUMNS``, the estimator's bound and
    sigma); those runs are reported as ``nan_marker_runs``.
over_ceiling
    ``max_true_force`` above ``force_ceiling + k_e * tip_speed / rate``: the ceiling plus
    what the wall stiffness gives for one tick of travel at the tip-speed limit (issue 9,
    item 2).
unbounded
    A case whose load (scenario + PRB model) took over ``load_s`` of CPU time, or whose run
    took over ``tick_s`` of CPU time per tick on average (CPU time of the worker, so that a
    busy machine does not count), or that did not answer at all within its wall-time deadline
    ``HANG_FACTOR * (load_s + ticks * tick_s) + hang_slack_s`` (then it is killed).
invalid_accepted
    An invalid case whose scenario loads without ``InputError``: ``Scenario`` /
    ``load_scenario``, then what ``run_scenario`` builds before its first tick (PRB model,
    estimator, controller, the plant at the initial joints).

Not failures, but reported: ``valid_rejected`` (a valid case refused with ``InputError``, with
the reason: either the generator strayed or the reader is stricter than its documented
ranges), runs that touched the wall, runs where the force ceiling bound, runs with plant
solver failures, and the largest ``max_true_force`` / bound ratio.
"""
import math
import multiprocessing
import os
import tempfile
import time
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path

import numpy as np

from ctr_sim.validate import InputError

from .fuzz_cases import make_case, scenario_bytes

COUNTERS = ("crashes", "nan", "over_ceiling", "unbounded", "invalid_accepted")
#: Case seeds of one fuzz run are ``seed * SEED_STRIDE + i``, so runs of other seeds differ.
SEED_STRIDE = 1_000_000
#: A case that has not answered after HANG_FACTOR times its CPU budget plus
#: ``Budget.hang_slack_s`` of wall time is taken as hung (a busy machine slows a run by a
#: factor, not forever).
HANG_FACTOR = 4.0
MAX_LISTED = 500                    # failures and rejections listed in the report at most
WARM_UP_SCENARIO = "case1-soft-a"
ROOT = Path(__file__).resolve().parents[2]


class FuzzError(RuntimeError):
    """The fuzzer itself cannot run (e.g. the warm-up run fails: the library is broken)."""


@dataclass(frozen=True)
class Budget:
    """Wall-time budgets of a case, in s.

    load_s : float
        CPU time of scenario reading plus the PRB model (loaded or fitted).
    tick_s : float
        Mean CPU time per tick of the run.
    warm_up_s : float
        A worker's start: imports and one short run (JIT-compiled kernels).
    hang_slack_s : float
        Wall time added to a case's hang deadline (see :meth:`deadline`).
    """

    load_s: float = 20.0
    tick_s: float = 0.01
    warm_up_s: float = 300.0
    hang_slack_s: float = 30.0

    def deadline(self, case):
        """Wall seconds after which a case that has not answered is killed and counted."""
        return HANG_FACTOR * (self.load_s + case.ticks * self.tick_s) + self.hang_slack_s


# -- one case (runs in a worker, or in-process) -------------------------------------------------
def _one_line(err):
    # the innermost frame of the project's own code says where to look
    frames = [frame for frame in traceback.extract_tb(err.__traceback__)
              if Path(frame.filename).is_relative_to(ROOT) and
              not Path(frame.filename).is_relative_to(ROOT / ".venv")]
    where = ""
    if frames:
        frame = frames[-1]
        where = f" (at {Path(frame.filename).relative_to(ROOT)}:{frame.lineno} in {frame.name})"
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text[:300]}{where}"


def _load(case, folder):
    from ctr_controller.scenario import Scenario, load_scenario

    if case.file == "direct":
        return Scenario(case.data)
    path = folder / "scenario.yaml"
    if case.file == "directory":
        path.mkdir()
    else:
        path.write_bytes(scenario_bytes(case))
    return load_scenario(path)


def _numbers(obj, prefix=""):
    """(name, value) of every number in a nested summary (bools, None and text skipped)."""
    if isinstance(obj, dict):
        for key, value in obj.items():
            yield from _numbers(value, f"{prefix}{key}.")
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            yield from _numbers(value, f"{prefix}{i}.")
    elif isinstance(obj, (int, float, np.number)) and not isinstance(obj, (bool, np.bool_)):
        yield prefix.rstrip("."), float(obj)


def _marker_columns():
    """Series columns where NaN marks "not available" by design (the estimator's bound)."""
    from ctr_controller import evaluation

    return set(getattr(evaluation, "SENSING_COLUMNS", ()))


def non_finite(summary, series, markers=frozenset()):
    """(names of the summary entries and series that hold a NaN or an infinity, names of the
    ``markers`` columns that hold NaN: "not available", not counted)."""
    bad = [name for name, value in _numbers(summary) if not math.isfinite(value)]
    marked = []
    for name, values in series.items():
        values = np.asarray(values, dtype=float)
        if np.all(np.isfinite(values)):
            continue
        if name in markers and not np.any(np.isinf(values)):
            marked.append(name)
        else:
            bad.append(name)
    return bad, marked


def force_bound(scenario):
    """The force ``max_true_force`` may reach: the ceiling plus k_e times one tick of the
    tip-speed limit (N)."""
    return scenario.safety.force_ceiling + \
        scenario.ke * scenario.safety.tip_speed / scenario.rate


def _check_run(result, load_time, run_time, case, budget, outcome):
    from ctr_controller.closed_loop import RunResult

    if not isinstance(result, RunResult):
        raise TypeError(f"run_scenario returned {type(result).__name__}, not a RunResult")
    summary, scenario = result.summary, result.scenario
    bound = force_bound(scenario)
    outcome.update({
        "contact": summary.get("contact_time") is not None,
        "ceiling_active": "force_ceiling" in summary.get("saturation_ticks", {}),
        "solver_failures": int(summary.get("solver_failures", 0)),
        "max_true_force": summary.get("max_true_force"), "force_bound": bound,
        "load_s": load_time, "run_s": run_time,
        "ticks": int(summary.get("steps", case.ticks))})
    problems = []
    if outcome["solver_failures"] == 0:
        bad, outcome["nan_markers"] = non_finite(summary, result.timeseries, _marker_columns())
        if bad:
            problems.append(("nan", f"non-finite {', '.join(bad[:6])}"))
    peak = summary.get("max_true_force")
    if peak is not None and math.isfinite(peak) and peak > bound * (1.0 + 1e-9):
        problems.append(("over_ceiling", f"max_true_force {peak:.6g} N > bound {bound:.6g} N "
                         f"(ceiling {scenario.safety.force_ceiling:.4g} N + k_e "
                         f"{scenario.ke:.4g} N/m x tip_speed {scenario.safety.tip_speed:.4g} "
                         f"m/s / rate {scenario.rate:.5g} Hz)"))
    ticks = max(outcome["ticks"], 1)
    if load_time > budget.load_s:
        problems.append(("unbounded", f"load took {load_time:.2f} s of CPU > "
                         f"{budget.load_s:g} s"))
    if run_time > ticks * budget.tick_s:
        problems.append(("unbounded", f"run took {run_time / ticks * 1e3:.2f} ms of CPU per "
                         f"tick > {budget.tick_s * 1e3:g} ms"))
    return problems


def run_case(case, budget=Budget()):
    """Run one case in this process; a dict with ``classes`` (the counters it adds) and
    ``reason`` (one line per class)."""
    from ctr_controller.closed_loop import run_scenario

    outcome = {"seed": case.seed, "valid": case.valid, "label": case.label, "rejected": None}
    problems = []
    loaded = False
    with tempfile.TemporaryDirectory(prefix="ctr-fuzz-") as folder:
        started = time.process_time()
        try:
            scenario = _load(case, Path(folder))
            # what run_scenario builds before its first tick is part of loading
            scenario.make_controller(scenario.make_estimator())
            scenario.make_plant()
            loaded = True
            if not case.valid:
                problems.append(("invalid_accepted", "loaded without InputError"))
            else:
                load_time = time.process_time() - started
                result = run_scenario(scenario)
                run_time = time.process_time() - started - load_time
                problems += _check_run(result, load_time, run_time, case, budget, outcome)
        except InputError as err:
            if loaded:   # accepted, then refused mid-run: the run broke, not the input
                problems.append(("crashes", f"during the run: {_one_line(err)}"))
            elif case.valid:
                outcome["rejected"] = _one_line(err)
        except Exception as err:   # noqa: BLE001 - counting every other exception is the point
            problems.append(("crashes", _one_line(err)))
    outcome["classes"] = [name for name, _ in problems]
    outcome["reason"] = "; ".join(f"{name}: {text}" for name, text in problems)
    return outcome


def _warm_up():
    from ctr_controller.closed_loop import run_scenario

    for method in ("proposed", "continuum"):
        run_scenario(WARM_UP_SCENARIO, duration=0.02, estimator_method=method)


def _serve(conn, budget):
    """A worker: warm up, then answer cases until the pipe closes."""
    os.dup2(2, 1)   # library prints must not mix into the fuzzer's JSON on stdout
    try:
        _warm_up()
    except Exception as err:   # noqa: BLE001 - reported to the parent, which stops
        conn.send(("warm_up_failed", _one_line(err)))
        return
    conn.send(("ready", None))
    while True:
        try:
            case = conn.recv()
        except EOFError:
            return
        conn.send(("result", run_case(case, budget)))


# -- the pool: cases under deadlines --------------------------------------------------------------
class _Worker:
    def __init__(self, context, budget):
        self.conn, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child, budget), daemon=True)
        self.process.start()
        child.close()
        self.case = None
        self.ready = False
        self.deadline = time.monotonic() + budget.warm_up_s

    def submit(self, case, budget):
        self.conn.send(case)
        self.case = case
        self.deadline = time.monotonic() + budget.deadline(case)

    def stop(self):
        if self.process.is_alive():
            self.process.kill()
        self.process.join()
        self.conn.close()


def _lost(case, how, exit_code, budget):
    """The outcome of a case whose worker hung (killed) or died."""
    if how == "hung":
        name, reason = "unbounded", (f"no answer within {budget.deadline(case):.1f} s of "
                                     f"wall time ({case.ticks} ticks); killed")
    else:
        name, reason = "crashes", f"the worker died (exit code {exit_code})"
    return {"seed": case.seed, "valid": case.valid, "label": case.label, "rejected": None,
            "classes": [name], "reason": f"{name}: {reason}"}


def run_cases(cases, budget=Budget(), jobs=2, progress=False):
    """Run ``cases`` on ``jobs`` worker processes; one outcome per case, in order of seed.

    A case that does not answer within ``budget.deadline(case)`` is killed and counted as
    unbounded; a worker that dies counts its case as a crash. Workers are forked, so a test's
    monkeypatches reach them.
    """
    context = multiprocessing.get_context("fork")
    queue = deque(cases)
    workers = [_Worker(context, budget) for _ in range(max(1, min(jobs, len(queue))))]
    outcomes = []
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=len(queue), desc="ctr fuzz", unit="case", mininterval=0.5)
    try:
        while queue or any(w.case is not None for w in workers):
            for worker in workers:
                if worker.ready and worker.case is None and queue:
                    worker.submit(queue.popleft(), budget)
            timeout = max(0.0, min(w.deadline for w in workers) - time.monotonic())
            answered = wait([w.conn for w in workers],
                            timeout=None if math.isinf(timeout) else timeout)
            for i, worker in enumerate(workers):
                outcome = _poll(worker, worker.conn in answered, budget)
                if outcome in ("hung", "died"):
                    worker.stop()
                    workers[i] = _Worker(context, budget)
                    outcome = _lost(worker.case, outcome, worker.process.exitcode, budget)
                if isinstance(outcome, dict):
                    outcomes.append(outcome)
                    if bar is not None:
                        bar.update()
    finally:
        for worker in workers:
            worker.stop()
        if bar is not None:
            bar.close()
    return sorted(outcomes, key=lambda o: o["seed"])


def _poll(worker, answered, budget):
    """A finished outcome, ``"hung"`` or ``"died"`` (on its case), or None."""
    if answered:
        try:
            kind, payload = worker.conn.recv()
        except (EOFError, OSError):
            worker.process.join(5.0)
            if worker.case is None:
                raise FuzzError(f"a fuzz worker died while warming up (exit code "
                                f"{worker.process.exitcode})") from None
            return "died"
        if kind == "warm_up_failed":
            raise FuzzError(f"the warm-up run of {WARM_UP_SCENARIO} failed: {payload}")
        if kind == "ready":
            worker.ready, worker.deadline = True, math.inf
            return None
        worker.case, worker.deadline = None, math.inf
        return payload
    if time.monotonic() >= worker.deadline:
        if worker.case is None:
            raise FuzzError(f"a fuzz worker did not finish warming up within "
                            f"{budget.warm_up_s:g} s")
        return "hung"
    return None


# -- the report -----------------------------------------------------------------------------------
def case_seeds(runs, seed):
    """The case seeds of a fuzz run of ``runs`` cases with master ``seed``."""
    if not 1 <= runs <= SEED_STRIDE:
        raise InputError(f"--runs: expected an integer in [1, {SEED_STRIDE}], got {runs!r}")
    if seed < 0:
        raise InputError(f"--seed: expected an integer >= 0, got {seed!r}")
    return [seed * SEED_STRIDE + i for i in range(runs)]


def summarize(outcomes):
    """The fuzz report: the counters of :data:`COUNTERS` and what else the runs did."""
    report = {"runs": len(outcomes), **{name: 0 for name in COUNTERS}}
    valid = [o for o in outcomes if o["valid"]]
    ran = [o for o in valid if "force_bound" in o]
    ratios = [o["max_true_force"] / o["force_bound"] for o in ran
              if o["max_true_force"] is not None and math.isfinite(o["max_true_force"])]
    failures = []
    for outcome in outcomes:
        for name in dict.fromkeys(outcome["classes"]):
            report[name] += 1
        if outcome["classes"]:
            failures.append({"seed": outcome["seed"], "classes": outcome["classes"],
                             "label": outcome["label"], "reason": outcome["reason"]})
    rejected = [{"seed": o["seed"], "reason": o["rejected"]} for o in valid if o["rejected"]]
    report.update({
        "valid_runs": len(valid), "invalid_runs": len(outcomes) - len(valid),
        "valid_rejected": len(rejected),
        "contact_runs": sum(o["contact"] for o in ran),
        "ceiling_active_runs": sum(o["ceiling_active"] for o in ran),
        "solver_failure_runs": sum(o["solver_failures"] > 0 for o in ran),
        "nan_marker_runs": sum(bool(o.get("nan_markers")) for o in ran),
        "max_force_over_bound": max(ratios, default=None),
        "max_load_s": max((o["load_s"] for o in ran), default=None),
        "max_run_s_per_tick": max((o["run_s"] / max(o["ticks"], 1) for o in ran
                                   if o["run_s"] is not None), default=None),
        "failures": failures[:MAX_LISTED], "failures_listed": min(len(failures), MAX_LISTED),
        "rejected": rejected[:MAX_LISTED]})
    return report


def fuzz(runs, seed=0, jobs=2, budget=Budget(), progress=False):
    """Generate and run ``runs`` cases; the report of :func:`summarize` plus timing."""
    seeds = case_seeds(runs, seed)
    started = time.monotonic()
    cases = [make_case(s) for s in seeds]
    outcomes = run_cases(cases, budget, jobs=jobs, progress=progress)
    report = summarize(outcomes)
    elapsed = time.monotonic() - started
    report.update({"seed": seed, "first_case_seed": seeds[0], "jobs": jobs,
                   "commit": _commit(),
                   "elapsed_s": elapsed, "budget": {"load_s": budget.load_s,
                                                    "tick_s": budget.tick_s}})
    return report


def _commit():
    """The git commit of the code fuzzed (a case seed replays on the same generator and reader)."""
    import subprocess

    try:
        return subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                              capture_output=True, text=True, timeout=10).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def replay(case_seed, budget=Budget()):
    """Regenerate and run one case by its seed (in a worker, under its budget)."""
    case = make_case(case_seed)
    return case, run_cases([case], budget, jobs=1)[0]


def printable(obj):
    """A JSON-safe copy of a scenario mapping: non-finite floats and odd objects as text."""
    if isinstance(obj, dict):
        return {str(k): printable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [printable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return repr(obj)
