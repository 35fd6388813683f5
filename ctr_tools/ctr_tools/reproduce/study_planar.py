"""The planar assumptions in the closed loop: the studies against a spatial plant.

The studies' estimator and controller are planar (the thesis's model). Here the plant is the
spatial model (:mod:`ctr_sim.spatial_plant`, scenario ``plant.model: spatial``): one tube whose
rotation joint is off by 0, 1, 2 or 5 deg, and a wall tilted out of the plane, the tracker
seeing the tip projected into the plane. Each row is one closed-loop run; the planar plant's
run comes first as the reference. The errors are those of the studies
(:func:`ctr_controller.evaluation.tracking_summary`): the true force against the desired one,
the estimate against the true force, after touch-down.

``ctr study planar --out DIR`` runs it (``DIR/planar_study.md``, ``DIR/planar_study.json``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .common import fmt, progress_bar, table

SCENARIOS = ("case1-soft-a", "case1-hard")
ROTATION_ERRORS_DEG = (0.0, 0.1, 0.25, 1.0, 2.0, 5.0)
WALL_TILT = 0.05           # rad (2.9 deg) out of the plane
KEYS = ("max_force_error", "rms_force_error", "max_estimation_error", "rms_estimate_error",
        "max_true_force", "max_commanded_force", "contact_time", "saturated",
        "force_ceiling_held", "solver_failures", "wall_time_s")
#: A force error this many times the planar plant's counts as "the planar loop broke down".
BREAKDOWN_FACTOR = 10.0
START_TIME = 1e-9          # s: contact "declared at the start"


@dataclass(frozen=True)
class StudySize:
    """Scenarios, rotation errors (deg), the wall tilt (rad) and the length of each run (s)."""

    scenarios: tuple = SCENARIOS
    rotation_errors_deg: tuple = ROTATION_ERRORS_DEG
    wall_tilt: float = WALL_TILT
    duration: float = 3.0


FULL = StudySize()
QUICK = StudySize(scenarios=SCENARIOS[:1], rotation_errors_deg=(0.0, 1.0), duration=0.3)


def variants(size: StudySize) -> list:
    """(label, --set overrides) of each plant, the planar one first."""
    rows = [("planar plant", [])]
    rows += [(f"spatial, joint {angle:g} deg",
              ["plant.model=spatial", f"plant.rotation_error={math.radians(angle)!r}"])
             for angle in size.rotation_errors_deg]
    rows.append((f"spatial, wall tilt {size.wall_tilt:g} rad",
                 ["plant.model=spatial", f"plant.wall_tilt={size.wall_tilt!r}"]))
    return rows


def run_study(size: StudySize = FULL, progress: bool = True) -> dict:
    """Run every scenario against every plant; ``{"cases": {scenario: [row, ...]}, ...}``."""
    from ctr_controller.closed_loop import run_scenario
    from ctr_controller.scenario import load_scenario

    jobs = [(name, label, sets) for name in size.scenarios for label, sets in variants(size)]
    cases = {name: [] for name in size.scenarios}
    for name, label, sets in progress_bar(jobs, progress, desc="ctr study planar",
                                          unit="run"):
        summary = run_scenario(load_scenario(name, sets), duration=size.duration).summary
        cases[name].append({"plant": label, "overrides": sets,
                            **{key: summary.get(key) for key in KEYS}})
    return {"duration": size.duration, "wall_tilt": size.wall_tilt, "cases": cases}


def _um(value):
    return None if value is None or not math.isfinite(value) else value * 1e6


def markdown(tables: dict) -> str:
    """The study as markdown: one table per scenario and prose computed from the numbers."""
    lines = ["# The planar assumptions in the closed loop", "",
             f"Each run {tables['duration']:g} s; forces in uN; errors after touch-down "
             f"(the studies' evaluation).", ""]
    header = ["plant", "max force error", "RMS force error", "max estimate error",
              "RMS estimate error", "max true force", "contact at (s)", "ceiling held"]
    for name, rows in tables["cases"].items():
        lines += [f"## {name}", "", table(header, [
            [row["plant"], _um(row["max_force_error"]), _um(row["rms_force_error"]),
             _um(row["max_estimation_error"]), _um(row["rms_estimate_error"]),
             _um(row["max_true_force"]), row["contact_time"],
             "yes" if row["force_ceiling_held"] else "no"] for row in rows]), "",
            _prose(name, rows), ""]
    return "\n".join(lines)


def _prose(name: str, rows: list) -> str:
    """What the numbers of one scenario say (computed, not written by hand)."""
    planar, spatial = rows[0], rows[1:]
    prose = []
    base = planar["rms_force_error"]
    zero = spatial[0]
    if base is not None and zero["rms_force_error"] is not None:
        prose.append(f"{name}: the spatial plant with no joint error and an upright wall gives an "
                  f"RMS force error of {fmt(_um(zero['rms_force_error']))} uN against "
                  f"{fmt(_um(base))} uN with the planar plant (max true force "
                  f"{fmt(_um(zero['max_true_force']))} vs {fmt(_um(planar['max_true_force']))}"
                  f" uN).")
    broken = [row for row in spatial
              if row["rms_force_error"] is None or base is None or
              row["rms_force_error"] > BREAKDOWN_FACTOR * max(base, 1e-12)]
    if broken:
        first = broken[0]
        rms = first["rms_force_error"]
        prose.append(f"The first plant at which the planar loop's RMS force error exceeds "
                  f"{BREAKDOWN_FACTOR:g}x the planar plant's is '{first['plant']}' "
                  f"(RMS {fmt(_um(rms)) if rms is not None else 'undefined'} uN, max true "
                  f"force {fmt(_um(first['max_true_force']))} uN, contact declared at "
                  f"{fmt(first['contact_time'])} s).")
    else:
        prose.append(f"No plant raised the RMS force error above {BREAKDOWN_FACTOR:g}x the "
                  f"planar plant's.")
    at_start = [row for row in spatial if row["contact_time"] is not None and
                row["contact_time"] <= START_TIME and row["max_true_force"] == 0.0]
    if at_start:
        prose.append(f"With {', '.join(row['plant'] for row in at_start)} the controller "
                     f"declared contact at the start, in free space (true force 0 throughout): "
                     f"the estimate error there is the force read from the free tip alone, "
                     f"{fmt(_um(at_start[0]['max_estimation_error']))} uN at the smallest of "
                     f"them.")
    failed = [row["plant"] for row in spatial if not row["force_ceiling_held"]]
    if failed:
        prose.append(f"The force ceiling did not hold with: {', '.join(failed)}.")
    return " ".join(prose)
