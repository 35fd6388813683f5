"""Force control with a real tracker: error against tracker noise, the bound, presets, robustness.

Beyond the thesis (which assumes a noise-free tracker). For case1-soft-a, case1-hard and
case2-soft it runs the closed loop with the tracker noise sigma from 0 to 100 um (angle noise
sigma / q3, as a tracker that sees the tip's last q3 of tube would give), one line per
estimator: the thesis's ``proposed`` (Eq. 3.14), ``known_normal`` and the model-based estimator
with k_e known and with k_e identified from a guess 10x off; the causal Cramer-Rao bound each
run reports goes beside it. Then the shipped tracker presets, and the model-based estimator when
the model is wrong (friction, EI, precurvature, a moving or tilted wall): there, either its
uncertainty covers the error or its residual test flags the mismatch. Two checks of the issue's
targets: the coverage of the reported 2 sigma over several tracker seeds (one run's coverage is
one draw of an error that is strongly correlated in time), and sigma = 10 um in runs of the
issue's 8 s beside the closed-form causal bound of the run's one-sample bound sigma_1 averaged
over the contact (``ctr_estimator.bounds.rms_causal_bound``): about the least RMS error of an
estimator that learns the wall from the touch-down window on, which says for which run length a
target is reachable at all (approximately: the one-sample bound varies along a run).

``ctr study tracker --out DIR`` runs it alone; ``ctr reproduce`` includes it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from .common import Prose, Section, fmt, progress_bar, pyplot, save, table

SCENARIOS = ("case1-soft-a", "case1-hard", "case2-soft")
#: (label, estimator.method, controller.ke_guess as a multiple of the true k_e or None)
ESTIMATORS = (("proposed", "proposed", None), ("known_normal", "known_normal", None),
              ("model, k_e known", "model", None), ("model, k_e 10x", "model", 10.0))
PRESETS = ("oct", "optical", "em")
#: Robustness cases on case1-soft-a with the model estimator at 1 um: (label, --set list).
ROBUSTNESS = (("nominal", ()),
              ("friction mu = 0.1", ("environment.friction=0.1",)),
              ("EI +2 %", ("plant.ei_scale=1.02",)),
              ("precurvature -1 %", ("plant.curvature_scale=0.99",)),
              ("wall moves 10 um at 1 Hz", ("environment.motion.amplitude=1e-5",
                                            "environment.motion.frequency=1.0")),
              ("wall tilted 0.05 rad", ("environment.normal_angle=0.05",)))
ROBUSTNESS_SIGMA = 1e-6
TUBE_Q3 = 0.020           # m: angle noise = sigma / q3
KEYS = ("rms_force_error", "rms_estimate_error", "crlb_rms_force", "coverage_2sigma",
        "mismatch_flagged", "mismatch_time", "max_true_force", "force_ceiling_held",
        "contact_time", "saturation_ticks", "steps_per_s")
RETINAL_LIMIT = 7.5e-3
#: The issue's force-error target at 10 um (N), its run length (s), the settle time (s).
TARGET_10UM, TARGET_DURATION, SETTLE = 30e-6, 8.0, 0.1
TARGET_SIGMA = 1e-5
#: Tracker seeds of the coverage check (nominal model runs at ROBUSTNESS_SIGMA).
COVERAGE_SEEDS = (1, 2, 3, 4, 5, 6)
#: P(|x| <= 2) for x ~ N(0, 1), rounded: the coverage of an honest 2 sigma.
HONEST_COVERAGE = 0.95


@dataclass(frozen=True)
class StudySize:
    """How much of the study to run: noise levels, scenarios, run length, worker processes."""

    sigmas: tuple = (0.0, 1e-9, 1e-7, 1e-6, 1e-5, 1e-4)
    scenarios: tuple = SCENARIOS
    estimators: tuple = ESTIMATORS
    presets: tuple = PRESETS
    robustness: tuple = ROBUSTNESS
    duration: float = 3.0      # s of each run (the figures are for 8 s: see the note)
    workers: int = 2
    coverage_seeds: tuple = COVERAGE_SEEDS
    target_duration: float = TARGET_DURATION


FULL = StudySize()
QUICK = StudySize(sigmas=(0.0, 1e-6), scenarios=("case1-soft-a",),
                  estimators=ESTIMATORS[2:3], presets=("oct",), robustness=ROBUSTNESS[:2],
                  duration=0.5, workers=1, coverage_seeds=(1,), target_duration=0.5)


def _overrides(sigma: float, method: str, ke_factor: float | None, ke: float) -> list:
    sets = [f"estimator.method={method}", f"tracker.noise={sigma!r}",
            f"tracker.angle_noise={sigma / TUBE_Q3!r}"]
    if ke_factor is not None:
        sets.append(f"controller.ke_guess={ke * ke_factor!r}")
    return sets


def _jobs(size: StudySize) -> list:
    from ctr_controller.scenario import load_scenario

    jobs = []
    for name in size.scenarios:
        ke = load_scenario(name).ke
        for label, method, factor in size.estimators:
            for sigma in size.sigmas:
                jobs.append((("curve", name, label, sigma), name,
                             _overrides(sigma, method, factor, ke), size.duration))
        for seed in size.coverage_seeds:
            jobs.append((("seed", name, seed), name, _overrides(
                ROBUSTNESS_SIGMA, "model", None, ke) + [f"tracker.seed={seed}"], size.duration))
        for method in ("known_normal", "model"):
            jobs.append((("target", name, method), name,
                         _overrides(TARGET_SIGMA, method, None, ke), size.target_duration))
    for preset in size.presets:
        for method in ("known_normal", "model"):
            jobs.append((("preset", preset, method), "case1-soft-a",
                         [f"tracker={preset}", f"estimator.method={method}"], size.duration))
    for label, sets in size.robustness:
        jobs.append((("robustness", label), "case1-soft-a",
                     _overrides(ROBUSTNESS_SIGMA, "model", None, 0.0) + list(sets),
                     size.duration))
    return jobs


def _run(job):
    """One run in a worker: the summary keys, or the one-line refusal of its input."""
    from ctr_controller.closed_loop import run_scenario
    from ctr_controller.scenario import load_scenario
    from ctr_sim.validate import InputError

    key, name, sets, duration = job
    try:
        summary = run_scenario(load_scenario(name, sets), duration=duration).summary
    except InputError as err:
        return key, {"refused": str(err)}
    return key, {k: summary.get(k) for k in KEYS}


def run_study(out_dir, size: StudySize = FULL, progress: bool = True) -> dict:
    """Run every case (in ``size.workers`` processes); returns the tables."""
    jobs = _jobs(size)
    results = {}
    if size.workers > 1:
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(size.workers) as pool:
            for key, row in progress_bar(pool.imap_unordered(_run, jobs), progress,
                                         total=len(jobs), desc="tracker study", unit="run"):
                results[key] = row
    else:
        for job in progress_bar(jobs, progress, desc="tracker study", unit="run"):
            key, row = _run(job)
            results[key] = row
    curves = {name: {label: [dict(sigma=sigma, **results[("curve", name, label, sigma)])
                             for sigma in size.sigmas]
                     for label, _, _ in size.estimators} for name in size.scenarios}
    tables = {"settings": {"duration": size.duration, "sigmas": list(size.sigmas),
                           "target_duration": size.target_duration,
                           "angle_noise": "sigma / 0.020 m", "robustness_sigma": ROBUSTNESS_SIGMA},
              "curves": curves,
              "presets": {preset: {method: results[("preset", preset, method)]
                                   for method in ("known_normal", "model")}
                          for preset in size.presets},
              "robustness": {label: results[("robustness", label)]
                             for label, _ in size.robustness}}
    tables["coverage"] = _coverage(results, size)
    tables["target_10um"] = _target(results, size)
    tables["max_true_force"] = max((row.get("max_true_force") or 0.0) for row in results.values())
    tables["plot"] = _plot(curves, size, Path(out_dir))
    return tables


def _coverage(results, size) -> dict:
    """Per scenario: each seed's coverage and RMS error / bound, and their pooled values."""
    out = {}
    for name in size.scenarios:
        rows = [results[("seed", name, seed)] for seed in size.coverage_seeds]
        rows = [r for r in rows if r.get("coverage_2sigma") is not None]
        ratios = [(r["rms_estimate_error"] / r["crlb_rms_force"]) ** 2 for r in rows]
        out[name] = {"coverages": [r["coverage_2sigma"] for r in rows],
                     "pooled": sum(r["coverage_2sigma"] for r in rows) / len(rows)
                     if rows else None,
                     "error_over_bound": math.sqrt(sum(ratios) / len(ratios)) if rows else None}
    return out


def _target(results, size) -> dict:
    """sigma = 10 um in runs of ``target_duration``: achieved, reported bound, and the
    closed-form causal bound of the known-normal one-sample bound for this run and for 3 s."""
    from ctr_estimator.bounds import rms_causal_bound
    from ctr_estimator.touchdown import MAX_WINDOW

    out = {}
    for name in size.scenarios:
        model, single = results[("target", name, "model")], \
            results[("target", name, "known_normal")]
        contact, one = model.get("contact_time"), single.get("crlb_rms_force")
        entry = {"rms_force_error": model.get("rms_force_error"),
                 "rms_estimate_error": model.get("rms_estimate_error"),
                 "crlb_rms_force": model.get("crlb_rms_force"), "single_sample_bound": one,
                 "closed_form": {}}
        for duration in (size.duration, size.target_duration):
            if contact is not None and one and duration - contact > SETTLE:
                entry["closed_form"][f"{duration:g}"] = rms_causal_bound(
                    one, 1000.0, SETTLE, duration - contact, MAX_WINDOW)
        out[name] = entry
    return out


def _plot(curves, size, out):
    plt = pyplot()
    fig, axes = plt.subplots(1, len(curves), figsize=(5.2 * len(curves), 4.4), squeeze=False)
    floor = 1e-10       # where sigma = 0 is drawn on the log axis
    for ax, (name, lines) in zip(axes[0], curves.items()):
        for index, (label, rows) in enumerate(lines.items()):
            xs = [max(r["sigma"], floor) for r in rows if r.get("rms_force_error") is not None]
            ys = [r["rms_force_error"] for r in rows if r.get("rms_force_error") is not None]
            color = f"C{index}"
            ax.loglog(xs, ys, "o-", color=color, label=label)
            bound = [(max(r["sigma"], floor), r["crlb_rms_force"]) for r in rows
                     if r.get("crlb_rms_force")]
            if bound:
                ax.loglog(*zip(*bound), "--", color=color, lw=0.9, alpha=0.8)
        ax.set(title=f"{name} ({size.duration:g} s runs)", xlabel="tracker noise sigma (m); "
               "0 drawn at 1e-10", ylabel="RMS true normal-force error (N)")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize=8, title="solid: achieved, dashed: bound", title_fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    return save(fig, out, "tracker_study.png")


def _cell(value, scale=1e6):
    return None if value is None else value * scale


def markdown(tables: dict) -> tuple:
    """(markdown, Prose) of the study from its tables."""
    prose = Prose(tables)
    lines = ["## Force control with a real tracker (beyond the thesis)", "",
             f"Runs of {prose.num('settings/duration', 'g')} s, angle noise sigma / "
             f"{prose.given(TUBE_Q3 * 1e3)} mm (the exposed length). "
             "RMS true normal-force error (uN) after the settle time, with the causal "
             "Cramer-Rao bound each run reports (uN) in brackets; '-' where the controller held "
             "(the estimate's uncertainty was above its limit) or never touched the wall.", "",
             f"![tracker study]({tables['plot']})", ""]
    sigmas = tables["settings"]["sigmas"]
    for name, lines_of in tables["curves"].items():
        lines.append(f"### {name}")
        rows = []
        for label, entries in lines_of.items():
            rows.append([label] + [_pair(e) for e in entries])
        lines += [table(["estimator"] + [f"sigma {s:g} m" for s in sigmas], rows), ""]
    lines += ["### Tracker presets (case1-soft-a)", ""]
    rows = [[preset, method, _cell(r.get("rms_force_error")), _cell(r.get("crlb_rms_force")),
             r.get("coverage_2sigma"), _cell(r.get("max_true_force"), 1e3)]
            for preset, methods in tables["presets"].items() for method, r in methods.items()]
    lines += [table(["preset", "estimator", "RMS error (uN)", "bound (uN)", "coverage 2 sigma",
                     "max true force (mN)"], rows), ""]
    lines += ["### Model != reality (case1-soft-a, model estimator, sigma 1 um)", ""]
    rows = [[label, r.get("refused") or _cell(r.get("rms_force_error")),
             _cell(r.get("rms_estimate_error")), _cell(r.get("crlb_rms_force")),
             r.get("coverage_2sigma"), _flag(r.get("mismatch_flagged")), r.get("mismatch_time")]
            for label, r in tables["robustness"].items()]
    lines += [table(["case", "RMS error (uN)", "estimate error (uN)", "bound (uN)",
                     "coverage 2 sigma", "mismatch flagged", "flagged at (s)"], rows), ""]
    lines += _coverage_lines(tables, prose) + _target_lines(tables, prose)
    lines += [f"Largest true force in any run of the study: "
              f"{prose.num('max_true_force', '.4g', 1e3)} mN (retinal limit "
              f"{prose.given(RETINAL_LIMIT * 1e3, 'g')} mN).", ""]
    return "\n".join(lines), prose


def _coverage_lines(tables, prose) -> list:
    lines = [f"### Coverage of 2 sigma over tracker seeds (model, k_e known, sigma "
             f"{prose.given(ROBUSTNESS_SIGMA * 1e6, 'g')} um)", "",
             "One run's coverage is one draw of an error that is strongly correlated in time "
             f"(each seed's value below); honest sigma means a pooled coverage near "
             f"{prose.given(HONEST_COVERAGE, 'g')} and an RMS error / reported bound near "
             f"{prose.given(1)}.", ""]
    rows = [[name, " ".join(fmt(c, 3) for c in entry["coverages"]), entry["pooled"],
             entry["error_over_bound"]] for name, entry in tables["coverage"].items()]
    return lines + [table(["scenario", "coverage per seed", "pooled coverage",
                           "RMS error / bound"], rows), ""]


def _target_lines(tables, prose) -> list:
    from ctr_estimator.touchdown import MAX_WINDOW

    durations = sorted({key for entry in tables["target_10um"].values()
                        for key in entry["closed_form"]}, key=float)
    lines = [f"### sigma = {prose.given(TARGET_SIGMA * 1e6, 'g')} um, model with k_e known, "
             f"runs of {prose.given(tables['settings'].get('target_duration', 0.0), 'g')} s",
             "", f"The issue's target is {prose.given(TARGET_10UM * 1e6, 'g')} uN. The "
             "closed-form causal bound of the one-sample (known-normal) bound is about what "
             "an estimator that learns the wall from the touch-down window on (the "
             f"{prose.given(MAX_WINDOW, 'd')} samples before the declared contact) can reach "
             "on average (RMS from the settle time on; the one-sample bound is its RMS over "
             "the known-normal run, and one run's error is one draw); where it is above the "
             "target, the target is out of reach for that run length.", ""]
    rows = [[name, _cell(e["rms_force_error"]), _cell(e["rms_estimate_error"]),
             _cell(e["crlb_rms_force"]), _cell(e["single_sample_bound"])] +
            [_cell(e["closed_form"].get(d)) for d in durations]
            for name, e in tables["target_10um"].items()]
    return lines + [table(["scenario", "RMS error (uN)", "estimate error (uN)",
                           "reported bound (uN)", "one-sample bound (uN)"] +
                          [f"closed-form bound, {d} s run (uN)" for d in durations], rows), ""]


def _flag(value):
    return "-" if value is None else ("yes" if value else "no")


def _pair(entry):
    value, bound = entry.get("rms_force_error"), entry.get("crlb_rms_force")
    if value is None:
        return "-"
    text = fmt(value * 1e6, 3)
    return text if bound is None or not math.isfinite(bound) else \
        f"{text} ({fmt(bound * 1e6, 3)})"


def run(out_dir, grid=None, progress: bool = True) -> Section:
    """The report's chapter: the full study, or the quick one on a reduced report grid."""
    quick = grid is not None and getattr(grid, "duration", None) is not None
    size = replace(QUICK, duration=grid.duration) if quick else FULL
    tables = run_study(out_dir, size, progress)
    text, prose = markdown(tables)
    return Section(text, tables, prose)
