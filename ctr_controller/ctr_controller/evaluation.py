"""The tracking summary of a closed-loop run (Fig. 4.12's errors): one definition for all runs."""
from __future__ import annotations

import numpy as np

#: Columns of the time series and of the CSV (SI units in the names).
COLUMNS = ("time_s", "desired_force_N", "true_force_N", "estimated_force_N",
           "commanded_force_N", "desired_position_m", "position_m", "tracked_position_m",
           "tip_x_m", "q1_m", "q2_rad", "q3_m", "setpoint_q1_m", "setpoint_q2_rad",
           "setpoint_q3_m", "ke_estimate_N_per_m", "plant_in_contact", "controller_in_contact",
           "saturated")


def tracking_summary(series: dict, limits: list, contact_time: float | None,
                     settle_time: float = 0.1) -> dict:
    """Tracking errors from ``settle_time`` after first contact (max, RMS), saturation, maxima.

    The one summary of a run, whoever ran it: ``ctr sim run``, the launched graph (from the
    nodes' logs) and ``ctr bag plot`` (from a bag) all call it on a series of :data:`COLUMNS`.
    """
    count = {}
    for active in limits:
        for name in active:
            count[name] = count.get(name, 0) + 1
    errors_from = None if contact_time is None else contact_time + settle_time
    summary = {"contact_time": contact_time, "errors_from": errors_from,
               "saturated": bool(count), "saturation_ticks": count,
               "max_true_force": float(np.max(series["true_force_N"])),
               "max_commanded_force": float(np.max(series["commanded_force_N"]))}
    keys = ("max_force_error", "max_position_error", "rms_force_error", "rms_position_error",
            "max_estimated_force_error", "rms_estimated_force_error", "max_estimation_error",
            "contact_lost_ticks", "touchdown_max_force_error", "touchdown_max_position_error")
    time = series["time_s"]
    counted = np.zeros(time.shape, bool) if errors_from is None else \
        time >= errors_from - 1e-9
    if not counted.any():
        summary.update({key: None for key in keys})
        return summary
    force_error = (series["desired_force_N"] - series["true_force_N"])
    position_error = (series["desired_position_m"] - series["position_m"])
    touchdown = (time >= contact_time - 1e-9) & ~counted
    summary["touchdown_max_force_error"] = float(np.max(np.abs(force_error[touchdown]),
                                                        initial=0.0))
    summary["touchdown_max_position_error"] = float(np.max(np.abs(position_error[touchdown]),
                                                           initial=0.0))
    force_error, position_error = force_error[counted], position_error[counted]
    feedback_error = (series["desired_force_N"] - series["estimated_force_N"])[counted]
    estimation_error = (series["estimated_force_N"] - series["true_force_N"])[counted]

    def rms(values):
        return float(np.sqrt(np.mean(values**2)))

    summary.update({
        "max_force_error": float(np.max(np.abs(force_error))),
        "max_position_error": float(np.max(np.abs(position_error))),
        "rms_force_error": rms(force_error), "rms_position_error": rms(position_error),
        "max_estimated_force_error": float(np.max(np.abs(feedback_error))),
        "rms_estimated_force_error": rms(feedback_error),
        "max_estimation_error": float(np.max(np.abs(estimation_error))),
        "contact_lost_ticks": int(np.sum(series["plant_in_contact"][counted] == 0))})
    return summary


def run_summary(series: dict, limits: list, contact_time: float | None, scenario, *,
                architecture: str, estimator: str, ke_final: float, duration: float) -> dict:
    """:func:`tracking_summary` plus the facts of the run that say what was run."""
    summary = tracking_summary(series, limits, contact_time, scenario.settle_time)
    summary.update({
        "scenario": scenario.name, "architecture": architecture,
        "working_mode": scenario.working_mode, "estimator": estimator,
        "ke_true": scenario.ke, "ke_known": scenario.ke_guess is None,
        "ke_initial": scenario.ke if scenario.ke_guess is None else scenario.ke_guess,
        "ke_final_estimate": float(ke_final), "duration": duration, "rate": scenario.rate,
        "steps": int(series["time_s"].size)})
    return summary
