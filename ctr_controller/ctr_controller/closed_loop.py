"""The closed loop of Fig. 4.11 without ROS: plant <-> controller, one tick at a time.

Each tick, in this order (the ROS lockstep mode reproduces it): read the plant state (joints,
tracked tip), ``controller.step``, ``plant.step(setpoint)``. Errors are what the tissue feels:
the true contact force of the plant against the desired force, the true tip Y against the
desired Y. The trajectories start at the tick at which the controller first declares contact
(its estimated normal force reaches ``contact_threshold``, see :mod:`ctr_controller.controller`);
before it there is nothing to track (the approach). Errors count from ``settle_time`` (scenario
``evaluation``, default 0.1 s = five time constants of the 50 rad/s loops) after that tick: the
touch-down transient in between (the approach speed meeting the wall through the servo lag) is
reported on its own as ``touchdown_max_force_error`` / ``touchdown_max_position_error``.
"""
from dataclasses import dataclass
import math
import time as wall_clock

import numpy as np

from ctr_sim.validate import InputError

from .scenario import load_scenario

#: Columns of the time series and of the CSV (SI units in the names).
COLUMNS = ("time_s", "desired_force_N", "true_force_N", "estimated_force_N",
           "commanded_force_N", "desired_position_m", "position_m", "tracked_position_m",
           "tip_x_m", "q1_m", "q2_rad", "q3_m", "setpoint_q1_m", "setpoint_q2_rad",
           "setpoint_q3_m", "ke_estimate_N_per_m", "plant_in_contact", "controller_in_contact",
           "saturated")


@dataclass
class RunResult:
    """Outcome of :func:`run_scenario`.

    Attributes
    ----------
    timeseries : dict of str -> ndarray
        One array per entry of :data:`COLUMNS`, one value per tick.
    summary : dict
        Errors after first contact (see :func:`summarize`), JSON-ready.
    limits : list of list of str
        Active limits at each tick.
    scenario : Scenario
    """

    timeseries: dict
    summary: dict
    limits: list
    scenario: object


def run_scenario(scenario, duration=None, progress=False, estimator_method=None):
    """Run a scenario (object, shipped name or path) for ``duration`` s (default its own).

    ``estimator_method`` overrides the scenario's estimator (e.g. ``continuum``).
    """
    scenario = load_scenario(scenario)
    duration = scenario.duration if duration is None else float(duration)
    if not (math.isfinite(duration) and duration > 0.0):
        raise InputError(f"duration: expected a time > 0 in s, got {duration!r}")
    plant = scenario.make_plant()
    estimator = scenario.make_estimator(estimator_method)
    controller = scenario.make_controller(estimator)
    ticks = int(round(duration * scenario.rate))
    rows = np.empty((ticks, len(COLUMNS)))
    limits = []
    state = plant.state
    solver_failures = 0
    iterator = range(ticks)
    if progress:
        from tqdm import tqdm
        iterator = tqdm(iterator, desc=f"ctr sim run {scenario.name}", unit="tick",
                        unit_scale=True, mininterval=0.5)
    started = wall_clock.perf_counter()
    for k in iterator:
        step = controller.step(state.time, state.joints, state.tracked_tip,
                               tracked_time=state.tracked_time)
        rows[k] = (state.time, step.desired_force, state.force, step.estimated_force,
                   step.commanded_force, step.desired_position, state.tip[1],
                   state.tracked_tip[1], state.tip[0], *state.joints, *step.setpoint,
                   step.ke_estimate, state.in_contact, step.in_contact, step.saturated)
        limits.append(step.active_limits)
        state = plant.step(step.setpoint)
        solver_failures += not state.solver_ok
    elapsed = wall_clock.perf_counter() - started
    series = {name: rows[:, i] for i, name in enumerate(COLUMNS)}
    summary = summarize(series, limits, controller.contact_time, scenario.settle_time)
    summary.update({
        "scenario": scenario.name, "architecture": controller.architecture,
        "working_mode": scenario.working_mode, "estimator": estimator.method,
        "ke_true": scenario.ke, "ke_known": scenario.ke_guess is None,
        "ke_initial": scenario.ke if scenario.ke_guess is None else scenario.ke_guess,
        "ke_final_estimate": float(controller.environment.stiffness),
        "duration": duration, "rate": scenario.rate, "steps": ticks,
        "solver_failures": solver_failures, "wall_time_s": elapsed,
        "steps_per_s": ticks / elapsed if elapsed > 0 else None})
    return RunResult(series, summary, limits, scenario)


def summarize(series, limits, contact_time, settle_time=0.1):
    """Tracking errors from ``settle_time`` after first contact (max, RMS), saturation, maxima."""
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


def write_csv(result, path):
    """The time series as CSV with a header of :data:`COLUMNS`."""
    np.savetxt(path, np.column_stack([result.timeseries[c] for c in COLUMNS]), delimiter=",",
               header=",".join(COLUMNS), comments="", fmt="%.12g")


def plot(result, path, title=None):
    """Fig. 4.12-style plot: desired and actual force and position, and their errors."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series, summary = result.timeseries, result.summary
    time = series["time_s"]
    start = summary["contact_time"]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    (ax_force, ax_position), (ax_force_error, ax_position_error) = axes
    ax_force.plot(time, series["desired_force_N"] * 1e3, "k--", label="desired")
    ax_force.plot(time, series["true_force_N"] * 1e3, label="actual (plant)")
    ax_force.plot(time, series["estimated_force_N"] * 1e3, ":", label="estimated (feedback)")
    ax_force.set(ylabel="normal force (mN)")
    ax_force.legend(fontsize=8)
    origin = series["desired_position_m"][0]
    ax_position.plot(time, (series["desired_position_m"] - origin) * 1e6, "k--",
                     label="desired")
    ax_position.plot(time, (series["position_m"] - origin) * 1e6, label="actual (plant)")
    ax_position.set(ylabel="tangential position Y (um, from start)")
    ax_position.legend(fontsize=8)
    counted = time >= (start if start is not None else math.inf)
    ax_force_error.plot(time[counted], (series["desired_force_N"] - series["true_force_N"])
                        [counted] * 1e6, label="desired - actual")
    ax_force_error.plot(time[counted], (series["desired_force_N"] -
                                        series["estimated_force_N"])[counted] * 1e6, ":",
                        label="desired - estimated")
    ax_force_error.set(xlabel="time (s)", ylabel="force error (uN)")
    ax_force_error.legend(fontsize=8)
    ax_position_error.plot(time[counted], (series["desired_position_m"] - series["position_m"])
                           [counted] * 1e6)
    ax_position_error.set(xlabel="time (s)", ylabel="position error (um)")
    for ax in axes.ravel():
        if start is not None:
            ax.axvline(start, color="grey", lw=0.6, ls=":")
            ax.axvline(summary["errors_from"], color="grey", lw=0.6, ls="--")
        ax.grid(alpha=0.3)
    ax_force_error.set_title("from first contact (dotted); errors count after the dashed line",
                             fontsize=8)
    fig.suptitle(title or f"{summary['scenario']}: {summary['architecture']}, "
                 f"{summary['working_mode']}, estimator {summary['estimator']}, "
                 f"k_e = {summary['ke_true']:g} N/m")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
