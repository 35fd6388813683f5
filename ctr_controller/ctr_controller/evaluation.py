"""The tracking summary of a closed-loop run (Fig. 4.12's errors): one definition for all runs.

Beside the tracking errors it says how good the sensing was: ``rms_estimate_error`` (estimate
against the true force), ``crlb_rms_force`` (RMS over the counted ticks of the estimator's own
Cramer-Rao bound), ``coverage_2sigma`` (share of counted ticks whose error is within 2 reported
sigma), ``mismatch_flagged`` (the estimator's residual test fired, and when), and whether the
force ceiling held: ``max_true_force`` against ``max_true_force_bound`` = ceiling + k_e times
one tick of the tip-speed limit.
"""
from __future__ import annotations

import numpy as np

#: Columns of the time series and of the CSV (SI units in the names).
COLUMNS = ("time_s", "desired_force_N", "true_force_N", "estimated_force_N",
           "commanded_force_N", "desired_position_m", "position_m", "tracked_position_m",
           "tip_x_m", "q1_m", "q2_rad", "q3_m", "setpoint_q1_m", "setpoint_q2_rad",
           "setpoint_q3_m", "ke_estimate_N_per_m", "plant_in_contact", "controller_in_contact",
           "saturated", "force_sigma_N", "force_bound_N", "mismatch")
#: Columns a series may lack (a graph run without the estimator's uncertainty): their summary
#: keys are then None.
SENSING_COLUMNS = ("force_sigma_N", "force_bound_N", "mismatch")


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
    summary.update(_mismatch(series))
    keys = ("max_force_error", "max_position_error", "rms_force_error", "rms_position_error",
            "max_estimated_force_error", "rms_estimated_force_error", "max_estimation_error",
            "contact_lost_ticks", "touchdown_max_force_error", "touchdown_max_position_error",
            "rms_estimate_error", "crlb_rms_force", "coverage_2sigma")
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
        "rms_estimate_error": rms(estimation_error),
        "contact_lost_ticks": int(np.sum(series["plant_in_contact"][counted] == 0))})
    summary.update(_sensing(series, counted, estimation_error))
    return summary


def _sensing(series, counted, estimation_error):
    """crlb_rms_force and coverage_2sigma over the counted ticks (None without the columns)."""
    result = {"crlb_rms_force": None, "coverage_2sigma": None}
    if "force_bound_N" in series:
        bound = np.asarray(series["force_bound_N"], dtype=float)[counted]
        if bound.size and np.all(np.isfinite(bound)):
            result["crlb_rms_force"] = float(np.sqrt(np.mean(bound ** 2)))
    if "force_sigma_N" in series:
        sigma = np.asarray(series["force_sigma_N"], dtype=float)[counted]
        result["coverage_2sigma"] = float(np.mean(np.abs(estimation_error) <= 2.0 * sigma))
    return result


def _mismatch(series):
    if "mismatch" not in series:
        return {"mismatch_flagged": None, "mismatch_time": None}
    flagged = np.asarray(series["mismatch"]) > 0
    return {"mismatch_flagged": bool(flagged.any()),
            "mismatch_time": float(series["time_s"][np.argmax(flagged)]) if flagged.any()
            else None}


def run_summary(series: dict, limits: list, contact_time: float | None, scenario, *,
                architecture: str, estimator: str, ke_final: float, duration: float) -> dict:
    """:func:`tracking_summary` plus the facts of the run that say what was run."""
    from .safety import force_bound

    summary = tracking_summary(series, limits, contact_time, scenario.settle_time)
    bound = force_bound(scenario.safety.force_ceiling, scenario.ke, scenario.safety.tip_speed,
                        1.0 / scenario.rate)
    summary.update({
        "force_ceiling": scenario.safety.force_ceiling, "max_true_force_bound": bound,
        "force_ceiling_held": bool(summary["max_true_force"] <= bound),
        "tracker": scenario.tracker.as_dict(),
        "scenario": scenario.name, "architecture": architecture,
        "working_mode": scenario.working_mode, "estimator": estimator,
        "ke_true": scenario.ke, "ke_known": scenario.ke_guess is None,
        "ke_initial": scenario.ke if scenario.ke_guess is None else scenario.ke_guess,
        "ke_final_estimate": float(ke_final), "duration": duration, "rate": scenario.rate,
        "steps": int(series["time_s"].size)})
    return summary
