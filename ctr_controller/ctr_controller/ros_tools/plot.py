"""``ctr bag plot``: the Fig. 4.12 tracking plot and the tracking-error summary of a recorded run.

Sources in the bag (topic names as the nodes publish them; options override):

- ``/ctr/controller_status`` (``ctr_interfaces/msg/ControllerStatus``): the time base (one status
  per control cycle), the estimated force and the first contact (``in_contact``). The desired
  force and position are its ``desired_force`` / ``desired_position`` fields when the recorded
  definition has them, else ``estimated_force + force_error`` and
  ``measured position + position_error`` (the errors are desired - estimated/measured).
- ``/ctr/true_wrench`` (``geometry_msgs/msg/WrenchStamped``, world): actual normal force
  ``-force.x`` (the wall pushes the tip towards -X).
- ``/ctr/tip_pose`` (``geometry_msgs/msg/PoseStamped``, world): actual tangential position
  ``position.y`` (the tracked tip: the true tip when the scenario's tracker has no noise/latency).

Times are the header stamps (sim time in lockstep runs), or the receive times when a topic has
unstamped messages. Force and position are interpolated onto the status times. Errors count from
the first status in contact, as in ``ctr sim run``; the summary uses the same names.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctr_sim.cli_util import InputError, emit

from .bag import bag_summary, read_topics


def tracking_series(bag, status_topic="/ctr/controller_status", wrench_topic="/ctr/true_wrench",
                    pose_topic="/ctr/tip_pose") -> tuple[dict, dict]:
    """Time series on the status times (``closed_loop.COLUMNS`` names) and where each came from."""
    present = {t["name"]: t for t in bag_summary(bag)["topics"]}
    for role, topic in (("status", status_topic), ("true wrench", wrench_topic), ("tip pose", pose_topic)):
        if topic not in present or present[topic]["count"] == 0:
            recorded = ", ".join(f"{n} ({t['count']})" for n, t in present.items()) or "none"
            raise InputError(f"bag {str(bag)!r}: no {role} messages on {topic} (recorded: {recorded})")

    from tqdm import tqdm

    rows = {status_topic: [], wrench_topic: [], pose_topic: []}
    stamped = {topic: True for topic in rows}
    has_desired = None
    total = sum(present[topic]["count"] for topic in rows)
    messages = tqdm(read_topics(bag, rows), total=total, desc=f"reading {Path(bag).name}", unit="msg",
                    unit_scale=True, mininterval=0.5, disable=None, leave=False)
    for topic, received, msg in messages:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        stamped[topic] &= stamp > 0
        if topic == status_topic:
            if has_desired is None:
                has_desired = hasattr(msg, "desired_force") and hasattr(msg, "desired_position")
            desired = (msg.desired_force, msg.desired_position) if has_desired else (np.nan, np.nan)
            rows[topic].append((stamp, received * 1e-9, msg.estimated_force, msg.force_error,
                                msg.position_error, float(msg.in_contact), *desired))
        elif topic == wrench_topic:
            rows[topic].append((stamp, received * 1e-9, -msg.wrench.force.x))
        else:
            rows[topic].append((stamp, received * 1e-9, msg.pose.position.y))
    column = 0 if all(stamped.values()) else 1  # header stamps, or receive times for all
    data = {topic: np.array(values) for topic, values in rows.items()}
    status, wrench, pose = data[status_topic], data[wrench_topic], data[pose_topic]
    order = [np.argsort(a[:, column], kind="stable") for a in (status, wrench, pose)]
    status, wrench, pose = (a[o] for a, o in zip((status, wrench, pose), order))

    time = status[:, column]
    true_force = np.interp(time, wrench[:, column], wrench[:, 2])
    position = np.interp(time, pose[:, column], pose[:, 2])
    estimated = status[:, 2]
    if has_desired:
        desired_force, desired_position = status[:, 6], status[:, 7]
    else:
        desired_force, desired_position = estimated + status[:, 3], position + status[:, 4]
    series = {"time_s": time - time[0], "desired_force_N": desired_force, "true_force_N": true_force,
              "estimated_force_N": estimated, "desired_position_m": desired_position,
              "position_m": position, "controller_in_contact": status[:, 5]}
    sources = {
        "time": "header stamps" if column == 0 else "receive times",
        "desired": (f"{status_topic} desired_force, desired_position" if has_desired else
                    f"{status_topic} estimated_force + force_error, {pose_topic} y + position_error"),
        "actual_force": f"-{wrench_topic} wrench.force.x", "actual_position": f"{pose_topic} pose.position.y",
        "start_time_s": float(time[0]),
    }
    return series, sources


def tracking_summary(series: dict) -> dict:
    """Max and RMS errors from the first contact on (names as ``ctr sim run`` reports them)."""
    contact = np.flatnonzero(series["controller_in_contact"] > 0)
    keys = ("max_force_error", "rms_force_error", "max_position_error", "rms_position_error",
            "max_estimated_force_error", "rms_estimated_force_error", "max_estimation_error")
    summary = {"samples": int(series["time_s"].size), "duration": float(series["time_s"][-1]),
               "contact_time": None, "errors_from": None}
    if contact.size == 0:
        return {**summary, **{key: None for key in keys}}
    first = contact[0]
    counted = slice(first, None)
    force_error = (series["desired_force_N"] - series["true_force_N"])[counted]
    position_error = (series["desired_position_m"] - series["position_m"])[counted]
    feedback_error = (series["desired_force_N"] - series["estimated_force_N"])[counted]
    estimation_error = (series["estimated_force_N"] - series["true_force_N"])[counted]

    def rms(values):
        return float(np.sqrt(np.mean(values**2)))

    contact_time = float(series["time_s"][first])
    return {**summary, "contact_time": contact_time, "errors_from": contact_time,
            "max_force_error": float(np.max(np.abs(force_error))), "rms_force_error": rms(force_error),
            "max_position_error": float(np.max(np.abs(position_error))),
            "rms_position_error": rms(position_error),
            "max_estimated_force_error": float(np.max(np.abs(feedback_error))),
            "rms_estimated_force_error": rms(feedback_error),
            "max_estimation_error": float(np.max(np.abs(estimation_error)))}


def bag_plot(args) -> int:
    from ctr_controller.closed_loop import RunResult, plot

    bag = Path(args.bag)
    output = Path(args.output) if args.output else bag / "tracking.png"
    if output.suffix.lower() != ".png":
        raise InputError(f"-o/--output: {str(output)!r} must be a .png file")
    series, sources = tracking_series(bag, args.status_topic, args.wrench_topic, args.pose_topic)
    summary = tracking_summary(series)
    if not np.all(np.isfinite(np.column_stack(list(series.values())))):
        raise InputError(f"bag {str(bag)!r}: the recorded values are not all finite; cannot plot them")
    output.parent.mkdir(parents=True, exist_ok=True)
    plot(RunResult(series, summary, limits=[], scenario=None), output,
         title=f"{bag.name}: tracking from the recorded graph")
    payload = {"bag": str(bag), "plot": str(output), **summary, "sources": sources}
    emit(args, payload, _summary_text(payload))
    return 0


def _summary_text(p: dict) -> str:
    lines = [f"plot: {p['plot']} ({p['samples']} control cycles over {p['duration']:.3f} s)"]
    if p["contact_time"] is None:
        lines.append("no contact in the run: no tracking errors")
        return "\n".join(lines)
    lines += [
        f"errors from first contact at t = {p['contact_time']:.3f} s:",
        f"  force      max {p['max_force_error'] * 1e6:9.3f} uN   rms {p['rms_force_error'] * 1e6:9.3f} uN"
        "   (desired - actual)",
        f"  position   max {p['max_position_error'] * 1e6:9.3f} um   rms {p['rms_position_error'] * 1e6:9.3f} um",
        f"  feedback   max {p['max_estimated_force_error'] * 1e6:9.3f} uN   "
        f"rms {p['rms_estimated_force_error'] * 1e6:9.3f} uN   (desired - estimated)",
        f"  estimation max {p['max_estimation_error'] * 1e6:9.3f} uN   (estimated - actual)",
    ]
    return "\n".join(lines)
