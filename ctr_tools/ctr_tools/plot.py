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
is unstamped. Force and position are interpolated onto the status times. The summary is
``ctr sim run``'s (``closed_loop.summarize``): errors count from the settle time (the scenario's,
with ``--scenario``) after the first status in contact.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctr_sim import topics
from ctr_sim.cli_util import InputError, emit

from .bag import bag_summary, read_topics

DEFAULT_SETTLE_TIME = 0.1  # s, the scenarios' default (evaluation.settle_time)


def tracking_series(bag, status_topic=topics.CONTROLLER_STATUS, wrench_topic=topics.TRUE_WRENCH,
                    pose_topic=topics.TIP_POSE, true_pose_topic=topics.TRUE_TIP_POSE) -> tuple:
    """``(series, limits, sources)``: time series on the status times (``closed_loop.COLUMNS``
    names), the active limits of each status, and where each series came from.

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

    has_desired = has_commanded = None
    limits = []

    def status_row(msg):
        nonlocal has_desired, has_commanded
        if has_desired is None:
            has_desired = hasattr(msg, "desired_force") and hasattr(msg, "desired_position")
            has_commanded = hasattr(msg, "commanded_force")
        desired = (msg.desired_force, msg.desired_position) if has_desired else (np.nan, np.nan)
        limits.append(list(msg.active_limits))
        return (msg.estimated_force, msg.force_error, msg.position_error, float(msg.in_contact), *desired,
                msg.commanded_force if has_commanded else np.nan)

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
    order = {topic: np.argsort(t[:, column], kind="stable") for topic, t in tables.items()}
    tables = {topic: t[order[topic]] for topic, t in tables.items()}
    limits = [limits[i] for i in order[status_topic]]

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
    true_force = on_status_times(wrench_topic)
    series = {"time_s": time - time[0], "desired_force_N": desired_force, "true_force_N": true_force,
              "estimated_force_N": estimated, "commanded_force_N": status[:, 8],
              "desired_position_m": desired_position, "position_m": on_status_times(actual_pose_topic),
              "controller_in_contact": status[:, 5], "plant_in_contact": (true_force > 0).astype(float)}
    sources = {"time": "header stamps" if column == 0 else "receive times", "desired": desired_source,
               "actual_force": f"-{wrench_topic} wrench.force.x",
               "actual_position": f"{actual_pose_topic} pose.position.y", "start_time_s": float(time[0])}
    return series, limits, sources


def tracking_summary(series: dict, limits: list, settle_time: float) -> dict:
    """``ctr sim run``'s summary of the recorded run (``closed_loop.summarize``): errors from
    ``settle_time`` after the controller's first contact."""
    from ctr_controller.closed_loop import summarize

    contact = np.flatnonzero(series["controller_in_contact"] > 0)
    contact_time = float(series["time_s"][contact[0]]) if contact.size else None
    summary = summarize(series, limits, contact_time, settle_time)
    if not np.isfinite(summary["max_commanded_force"]):  # a status definition without it
        summary["max_commanded_force"] = None
    return {"samples": int(series["time_s"].size), "duration": float(series["time_s"][-1]),
            "settle_time": settle_time, **summary}


def bag_plot(args) -> int:
    from ctr_controller.closed_loop import RunResult, plot

    bag = Path(args.bag)
    output = Path(args.output) if args.output else bag / "tracking.png"
    if output.suffix.lower() != ".png":
        raise InputError(f"-o/--output: {str(output)!r} must be a .png file")
    settle_time = args.settle_time
    if settle_time is None:
        from ctr_controller.scenario import load_scenario

        settle_time = load_scenario(args.scenario).settle_time if args.scenario else DEFAULT_SETTLE_TIME
    if not (np.isfinite(settle_time) and settle_time >= 0):
        raise InputError(f"--settle-time: expected a time >= 0 in s, got {settle_time!r}")
    series, limits, sources = tracking_series(bag, args.status_topic, args.wrench_topic, args.pose_topic,
                                              args.true_pose_topic)
    summary = tracking_summary(series, limits, settle_time)
    checked = [v for k, v in series.items() if k != "commanded_force_N"]  # NaN when not recorded
    if not np.all(np.isfinite(np.column_stack(checked))):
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
    if p["max_force_error"] is None:
        lines.append(f"first contact at {p['contact_time']:.3f} s: the run ended within the "
                     f"{p['settle_time']:g} s settle time, no tracking errors")
        return "\n".join(lines)
    lines += [
        f"errors from t = {p['errors_from']:.3f} s (first contact {p['contact_time']:.3f} s "
        f"+ settle {p['settle_time']:g} s):",
        f"  force      max {p['max_force_error'] * 1e6:9.3f} uN   rms {p['rms_force_error'] * 1e6:9.3f} uN"
        "   (desired - actual)",
        f"  position   max {p['max_position_error'] * 1e6:9.3f} um   rms {p['rms_position_error'] * 1e6:9.3f} um",
        f"  feedback   max {p['max_estimated_force_error'] * 1e6:9.3f} uN   "
        f"rms {p['rms_estimated_force_error'] * 1e6:9.3f} uN   (desired - estimated)",
        f"  estimation max {p['max_estimation_error'] * 1e6:9.3f} uN   (estimated - actual)",
    ]
    return "\n".join(lines)
