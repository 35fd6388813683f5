"""A graph run's tracking series, built from what the nodes logged or a bag recorded.

One builder, :func:`join_ticks`, pairs the simulator's truth with the controller's statuses by the
tick they belong to (the stamp both carry), so the launcher (from the nodes' row logs), the
in-process graph and ``ctr bag plot`` (from a bag) produce the same series, and one summary
(:func:`ctr_controller.evaluation.run_summary`) turns it into ``ctr sim run``'s figures. Only
ticks that have both a truth and a status are evaluated: a bag started mid-run is evaluated
where it has data, never across a gap.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ctr_graph import rowlog

#: What the builder needs of each source (names of ``ctr_graph.rowlog``'s schemas).
TRUTH_FIELDS = ("stamp_ns", "true_force", "true_tip_y", "plant_in_contact")
STATUS_FIELDS = ("stamp_ns", "desired_force", "estimated_force", "commanded_force",
                 "desired_position", "phase", "limits", "ke_estimate", "architecture")
#: Optional status fields -> series columns: the estimate's uncertainty (a source without them,
#: e.g. an older bag, gives a series without them: their summary keys are then None).
SENSING_FIELDS = {"force_sigma": "force_sigma_N", "force_bound": "force_bound_N",
                  "mismatch": "mismatch"}


@dataclass
class Evaluation:
    """The series of a run (``ctr_controller.evaluation.COLUMNS`` names) and its facts."""

    series: dict
    limits: list
    contact_time: float | None
    architecture: str
    ke_final: float


def _unique_statuses(status: dict) -> np.ndarray:
    """Indices of the statuses in tick order, an exact repeat of a tick's answer dropped once.

    A repeated tick 0 at start-up is answered again with the same numbers; anything else that
    shares a tick (a respawned controller answering it anew) is kept: rows are never merged.
    """
    stamps = status["stamp_ns"]
    numbers = np.column_stack([np.asarray(status[f], dtype=float) for f in
                               ("desired_force", "estimated_force", "commanded_force",
                                "desired_position", "ke_estimate")])
    order = np.argsort(stamps, kind="stable")
    keep = np.ones(order.size, bool)
    same_tick = stamps[order][1:] == stamps[order][:-1]
    same_numbers = np.all((numbers[order][1:] == numbers[order][:-1]) |
                          (np.isnan(numbers[order][1:]) & np.isnan(numbers[order][:-1])), axis=1)
    keep[1:] = ~(same_tick & same_numbers)
    return order[keep]


def join_ticks(truth: dict, status: dict, contact_time: float | None = None
               ) -> Evaluation | None:
    """The :class:`Evaluation` of the ticks that have both a truth row and a status.

    ``truth`` and ``status`` map the names of :data:`TRUTH_FIELDS` and :data:`STATUS_FIELDS`
    (and of :data:`SENSING_FIELDS`, optional) to one value per row. ``contact_time``: the
    first contact as the controller announced it (``/ctr/contact_time``); default the first
    status in the ``contact`` phase. None when no tick has both.
    """
    truth_stamps = np.asarray(truth["stamp_ns"], dtype=np.int64)
    truth_row = {int(stamp): i for i, stamp in enumerate(truth_stamps)}
    rows = [i for i in _unique_statuses(status) if int(status["stamp_ns"][i]) in truth_row]
    if not rows:
        return None
    at = np.array([truth_row[int(status["stamp_ns"][i])] for i in rows])
    pick = np.asarray(rows)

    def column(field):
        return np.asarray(status[field], dtype=float)[pick]

    series = {"time_s": np.asarray(status["stamp_ns"], dtype=np.int64)[pick] * 1e-9,
              "desired_force_N": column("desired_force"),
              "true_force_N": np.asarray(truth["true_force"], dtype=float)[at],
              "estimated_force_N": column("estimated_force"),
              "commanded_force_N": column("commanded_force"),
              "desired_position_m": column("desired_position"),
              "position_m": np.asarray(truth["true_tip_y"], dtype=float)[at],
              "plant_in_contact": np.asarray(truth["plant_in_contact"], dtype=float)[at]}
    series.update({name: column(field) for field, name in SENSING_FIELDS.items()
                   if field in status})
    phases = [status["phase"][i] for i in rows]
    if contact_time is None:
        first = next((k for k, phase in enumerate(phases) if phase == "contact"), None)
        contact_time = None if first is None else float(series["time_s"][first])
    return Evaluation(series, [list(status["limits"][i]) for i in rows], contact_time,
                      str(status["architecture"][rows[-1]]), float(status["ke_estimate"][rows[-1]]))


def from_logs(truth_file, status_files, contact_time: float | None = None) -> Evaluation | None:
    """:func:`join_ticks` of the simulator's truth log and the controller's status logs (one
    per incarnation of the controller; a missing one is skipped)."""
    if not Path(truth_file).exists():
        return None
    truth = rowlog.read_row_log(truth_file)
    logs = [rowlog.read_row_log(path) for path in status_files if Path(path).exists()]
    if not logs:
        return None
    fields = STATUS_FIELDS + tuple(f for f in SENSING_FIELDS if all(f in log for log in logs))
    status = {field: [value for log in logs for value in log[field]] for field in fields}
    status["stamp_ns"] = np.asarray(status["stamp_ns"], dtype=np.int64)
    return join_ticks(truth, status, contact_time)


def summary(evaluation: Evaluation | None, scenario, *, mode: str, duration: float) -> dict | None:
    """``ctr sim run``'s summary of a graph run (None without data)."""
    from ctr_controller.evaluation import run_summary

    if evaluation is None:
        return None
    result = run_summary(evaluation.series, evaluation.limits, evaluation.contact_time, scenario,
                         architecture=evaluation.architecture, estimator=scenario.estimator_method,
                         ke_final=evaluation.ke_final, duration=duration)
    result["mode"] = mode
    return result
