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
import math
import time as wall_clock
from dataclasses import dataclass

import numpy as np

from ctr_sim.validate import InputError

from .evaluation import COLUMNS, run_summary
from .scenario import load_scenario


@dataclass
class RunResult:
    """Outcome of :func:`run_scenario`.

    Attributes
    ----------
    timeseries : dict of str -> ndarray
        One array per entry of :data:`COLUMNS`, one value per tick.
    summary : dict
        Errors after first contact (:func:`ctr_controller.evaluation.tracking_summary`).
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
                               tracked_time=state.tracked_time,
                               tracked_fresh=state.tracked_fresh)
        rows[k] = (state.time, step.desired_force, state.force, step.estimated_force,
                   step.commanded_force, step.desired_position, state.tip[1],
                   state.tracked_tip[1], state.tip[0], *state.joints, *step.setpoint,
                   step.ke_estimate, state.in_contact, step.in_contact, step.saturated,
                   step.force_sigma, step.force_bound, step.mismatch)
        limits.append(step.active_limits)
        state = plant.step(step.setpoint)
        solver_failures += not state.solver_ok
    elapsed = wall_clock.perf_counter() - started
    series = {name: rows[:, i] for i, name in enumerate(COLUMNS)}
    summary = run_summary(series, limits, controller.contact_time, scenario,
                          architecture=controller.architecture, estimator=estimator.method,
                          ke_final=controller.environment.stiffness, duration=duration)
    summary.update({
        "solver_failures": solver_failures, "wall_time_s": elapsed,
        "steps_per_s": ticks / elapsed if elapsed > 0 else None})
    return RunResult(series, summary, limits, scenario)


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
