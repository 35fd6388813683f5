"""``ctr bag plot``: the Fig. 4.12 tracking plot and the tracking-error summary of a recorded run.

Sources in the bag (topic names as the nodes publish them; options override):

- ``/ctr/controller_status`` (``ctr_interfaces/msg/ControllerStatus``): the time base (one status
  per control cycle), the estimated force and the first contact (``in_contact``). The desired
  force and position are its ``desired_force`` / ``desired_position`` fields when the recorded
  definition has them, else ``estimated_force + force_error`` and
  ``measured position + position_error`` (the errors are desired - estimated/measured).
- ``/ctr/true_wrench`` (``geometry_msgs/msg/WrenchStamped``, world): actual normal force
  ``-force.x`` (the wall pushes the tip towards -X).
- ``/ctr/true_tip_pose`` (``geometry_msgs/msg/PoseStamped``, world, evaluation only): actual
  tangential position ``position.y``; without it, the tracked ``/ctr/tip_pose`` (the same when the
  scenario's tracker has no noise or latency).

Times are the header stamps (simulation time from 0), or the receive times for all when a topic
is unstamped. Force and position are interpolated onto the status times. Errors count from
the first status in contact, as in ``ctr sim run``; the summary uses the same names.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctr_sim.cli_util import InputError, emit

from .bag import bag_summary, read_topics


def tracking_series(bag, status_topic="/ctr/controller_status", wrench_topic="/ctr/true_wrench",
                    pose_topic="/ctr/tip_pose", true_pose_topic="/ctr/true_tip_pose") -> tuple[dict, dict]:
    """Time series on the status times (``closed_loop.COLUMNS`` names) and where each came from.

    The actual position is the true tip (``true_pose_topic``) when the bag has it, else the tracked
    one (``pose_topic``); a desired position rebuilt from ``position_error`` uses the tracked tip,
    which is what the controller measured.
    """
    from tqdm import tqdm

    present = {t["name"]: t["count"] for t in bag_summary(bag)["topics"]}

    def recorded(topic):
        return present.get(topic, 0) > 0

    poses = [t for t in (pose_topic, true_pose_topic) if recorded(t)]
    for role, topic, ok in (("status", status_topic, recorded(status_topic)),
                            ("true wrench", wrench_topic, recorded(wrench_topic)),
                            ("tip pose", f"{pose_topic} or {true_pose_topic}", bool(poses))):
        if not ok:
            listing = ", ".join(f"{n} ({c})" for n, c in present.items()) or "none"
            raise InputError(f"bag {str(bag)!r}: no {role} messages on {topic} (recorded: {listing})")

    has_desired = None

    def status_row(msg):
        nonlocal has_desired
        if has_desired is None:
            has_desired = hasattr(msg, "desired_force") and hasattr(msg, "desired_position")
        desired = (msg.desired_force, msg.desired_position) if has_desired else (np.nan, np.nan)
        return (msg.estimated_force, msg.force_error, msg.position_error, float(msg.in_contact), *desired)

    extract = {status_topic: status_row, wrench_topic: lambda msg: (-msg.wrench.force.x,),
               **{topic: (lambda msg: (msg.pose.position.y,)) for topic in poses}}
    rows = {topic: [] for topic in extract}
    messages = tqdm(read_topics(bag, rows), total=sum(present[t] for t in rows), unit="msg",
                    desc=f"reading {Path(bag).name}", unit_scale=True, mininterval=0.5, disable=None,
                    leave=False)
    for topic, received, msg in messages:
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        rows[topic].append((stamp, received * 1e-9, *extract[topic](msg)))
    tables = {topic: np.array(values) for topic, values in rows.items()}
    # Header stamps (sim time from 0) unless a topic is unstamped: then receive times for all.
    column = 0 if all(table[:, 0].max() > 0 for table in tables.values()) else 1
    tables = {topic: t[np.argsort(t[:, column], kind="stable")] for topic, t in tables.items()}

    status = tables[status_topic]
    time = status[:, column]

    def on_status_times(topic):
        return np.interp(time, tables[topic][:, column], tables[topic][:, 2])

    actual_pose_topic = true_pose_topic if recorded(true_pose_topic) else pose_topic
    estimated = status[:, 2]
    if has_desired:
        desired_force, desired_position = status[:, 6], status[:, 7]
        desired_source = f"{status_topic} desired_force, desired_position"
    elif recorded(pose_topic):
        desired_force, desired_position = estimated + status[:, 3], on_status_times(pose_topic) + status[:, 4]
        desired_source = f"{status_topic} estimated_force + force_error, {pose_topic} y + position_error"
    else:
        raise InputError(f"bag {str(bag)!r}: the status has no desired_position and there is no "
                         f"{pose_topic} to rebuild it from position_error")
    series = {"time_s": time - time[0], "desired_force_N": desired_force,
              "true_force_N": on_status_times(wrench_topic), "estimated_force_N": estimated,
              "desired_position_m": desired_position, "position_m": on_status_times(actual_pose_topic),
              "controller_in_contact": status[:, 5]}
    sources = {"time": "header stamps" if column == 0 else "receive times", "desired": desired_source,
               "actual_force": f"-{wrench_topic} wrench.force.x",
               "actual_position": f"{actual_pose_topic} pose.position.y", "start_time_s": float(time[0])}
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
    series, sources = tracking_series(bag, args.status_topic, args.wrench_topic, args.pose_topic,
                                      args.true_pose_topic)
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
