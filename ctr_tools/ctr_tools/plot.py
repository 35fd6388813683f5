"""``ctr bag plot``: the Fig. 4.12 tracking plot and the tracking-error summary of a recorded run.

Sources in the bag (topic names as the nodes publish them; options override):

- ``/ctr/controller_status`` (``ctr_interfaces/msg/ControllerStatus``): the time base (one status
  per control cycle), the estimated force and the first contact (its ``phase``, or
  ``/ctr/contact_time`` when recorded). The desired
  force and position are its ``desired_force`` / ``desired_position`` fields when the recorded
  definition has them, else ``estimated_force + force_error`` and
  ``measured position + position_error`` (the errors are desired - estimated/measured).
- ``/ctr/true_wrench`` (``geometry_msgs/msg/WrenchStamped``, world): actual normal force
  ``-force.x`` (the wall pushes the tip towards -X).
- ``/ctr/true_tip_pose`` (``geometry_msgs/msg/PoseStamped``, world, evaluation only): actual
  tangential position ``position.y``; without it, the tracked ``/ctr/tip_pose`` (the same when the
  scenario's tracker has no noise or latency).

Times are the header stamps (simulation time from 0). A status is paired with the truth of the
tick it answers (same stamp), by the launcher's own builder (:func:`ctr_bringup.evaluation.
join_ticks`): only ticks that have both are evaluated. The summary is ``ctr sim run``'s
(:func:`ctr_controller.evaluation.tracking_summary`): errors count from the settle time (the
scenario's, with ``--scenario``) after the first contact.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ctr_bringup.evaluation import SENSING_FIELDS, STATUS_FIELDS, join_ticks
from ctr_graph import topics, wire
from ctr_tools.bag import bag_summary, read_topics
from ctr_tools.cli_util import InputError, emit

DEFAULT_SETTLE_TIME = 0.1  # s, the scenarios' default (evaluation.settle_time)


def _status_fields(msg, tracked_y: dict) -> dict:
    """The evaluation's status fields of one ControllerStatus, whatever its generation.

    Older definitions carry the errors only (desired = estimated + force_error, tracked tip +
    position_error), no phase (``in_contact`` instead) and no k_e estimate.
    """
    stamp = wire.stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
    if hasattr(msg, "desired_force") and hasattr(msg, "desired_position"):
        desired = (msg.desired_force, msg.desired_position)
    else:
        desired = (
            msg.estimated_force + msg.force_error,
            tracked_y.get(stamp, np.nan) + msg.position_error,
        )
    phase = getattr(msg, "phase", "") or ("contact" if msg.in_contact else "approach")
    sensing = {field: getattr(msg, field) for field in SENSING_FIELDS if hasattr(msg, field)}
    return sensing | {
        "stamp_ns": stamp,
        "desired_force": desired[0],
        "estimated_force": msg.estimated_force,
        "commanded_force": getattr(msg, "commanded_force", np.nan),
        "desired_position": desired[1],
        "phase": phase,
        "limits": tuple(msg.active_limits),
        "ke_estimate": getattr(msg, "environment_stiffness_estimate", np.nan),
        "architecture": msg.architecture,
    }


def _check_sources(bag, present, status_topic, wrench_topic, pose_topic, true_pose_topic):
    """The topic of the actual position; an InputError naming what the bag lacks."""

    def recorded(topic):
        return present.get(topic, 0) > 0

    actual_pose_topic = true_pose_topic if recorded(true_pose_topic) else pose_topic
    for role, topic, ok in (
        ("status", status_topic, recorded(status_topic)),
        ("true wrench", wrench_topic, recorded(wrench_topic)),
        ("tip pose", f"{pose_topic} or {true_pose_topic}", recorded(actual_pose_topic)),
    ):
        if not ok:
            listing = ", ".join(f"{n} ({c})" for n, c in present.items()) or "none"
            raise InputError(
                f"bag {str(bag)!r}: no {role} messages on {topic} (recorded: {listing})"
            )
    return actual_pose_topic


def _read_sources(bag, wanted, present, status_topic, wrench_topic) -> tuple:
    """``(statuses, {topic: {stamp: value}}, contact time)`` of the ``wanted`` topics."""
    from tqdm import tqdm

    by_topic = {topic: {} for topic in wanted}
    statuses, contact_time = [], None
    messages = tqdm(
        read_topics(bag, wanted),
        total=sum(present[t] for t in wanted),
        unit="msg",
        desc=f"reading {Path(bag).name}",
        unit_scale=True,
        mininterval=0.5,
        disable=None,
        leave=False,
    )
    for topic, _received, msg in messages:
        if topic == status_topic:
            statuses.append(msg)
        elif topic == topics.CONTACT_TIME:
            contact_time = wire.from_stamp(msg)
        else:
            stamp = wire.stamp_ns(msg.header.stamp.sec, msg.header.stamp.nanosec)
            by_topic[topic][stamp] = (
                -msg.wrench.force.x if topic == wrench_topic else msg.pose.position.y
            )
    return statuses, by_topic, contact_time


def tracking_series(
    bag,
    status_topic=topics.CONTROLLER_STATUS,
    wrench_topic=topics.TRUE_WRENCH,
    pose_topic=topics.TIP_POSE,
    true_pose_topic=topics.TRUE_TIP_POSE,
) -> tuple:
    """``(evaluation, sources)``: the run's :class:`ctr_bringup.evaluation.Evaluation` from the
    bag, built by the launcher's own builder (ticks paired by stamp), and where each series came
    from.

    The actual position is the true tip (``true_pose_topic``) when the bag has it, else the tracked
    one (``pose_topic``). The first contact is ``/ctr/contact_time`` when recorded.
    """
    present = {t["name"]: t["count"] for t in bag_summary(bag)["topics"]}
    actual_pose_topic = _check_sources(bag, present, status_topic, wrench_topic, pose_topic,
                                       true_pose_topic)
    wanted = [
        t
        for t in dict.fromkeys(
            (status_topic, wrench_topic, pose_topic, actual_pose_topic, topics.CONTACT_TIME)
        )
        if present.get(t, 0) > 0
    ]
    statuses, by_topic, contact_time = _read_sources(bag, wanted, present, status_topic,
                                                     wrench_topic)
    rows = [_status_fields(msg, by_topic.get(pose_topic, {})) for msg in statuses]
    sensed = tuple(f for f in SENSING_FIELDS if rows and all(f in row for row in rows))
    status = {field: [row[field] for row in rows] for field in STATUS_FIELDS + sensed}
    status["stamp_ns"] = np.array(status["stamp_ns"], dtype=np.int64)
    force, position = by_topic[wrench_topic], by_topic[actual_pose_topic]
    stamps = np.array(sorted(set(force) & set(position)), dtype=np.int64)
    true_force = np.array([force[k] for k in stamps])
    truth = {
        "stamp_ns": stamps,
        "true_force": true_force,
        "true_tip_y": np.array([position[k] for k in stamps]),
        "plant_in_contact": (true_force > 0).astype(float),
    }
    evaluation = join_ticks(truth, status, contact_time)
    if evaluation is None:
        raise InputError(
            f"bag {str(bag)!r}: no control cycle has both a status on "
            f"{status_topic} and the truth on {wrench_topic} and "
            f"{actual_pose_topic} (stamps do not meet)"
        )
    has_desired = bool(statuses) and hasattr(statuses[0], "desired_force")
    sources = {
        "time": "header stamps",
        "desired": f"{status_topic} desired_force, desired_position"
        if has_desired
        else f"{status_topic} estimated_force + force_error, {pose_topic} y + position_error",
        "actual_force": f"-{wrench_topic} wrench.force.x",
        "actual_position": f"{actual_pose_topic} pose.position.y",
        "contact_time": topics.CONTACT_TIME
        if contact_time is not None
        else f"first {status_topic} in contact",
        "start_time_s": float(evaluation.series["time_s"][0]),
    }
    return evaluation, sources


def bag_tracking_summary(evaluation, settle_time: float) -> dict:
    """``ctr sim run``'s summary of the recorded run: errors from ``settle_time`` after the
    controller's first contact."""
    from ctr_controller.evaluation import tracking_summary

    series = evaluation.series
    summary = tracking_summary(series, evaluation.limits, evaluation.contact_time, settle_time)
    if not np.isfinite(summary["max_commanded_force"]):  # a status definition without it
        summary["max_commanded_force"] = None
    return {
        "samples": int(series["time_s"].size),
        "duration": float(series["time_s"][-1] - series["time_s"][0]),
        "settle_time": settle_time,
        **summary,
    }


def bag_plot(args) -> int:
    from ctr_controller.closed_loop import RunResult, plot

    bag = Path(args.bag)
    output = Path(args.output) if args.output else bag / "tracking.png"
    if output.suffix.lower() != ".png":
        raise InputError(f"-o/--output: {str(output)!r} must be a .png file")
    settle_time = args.settle_time
    if settle_time is None:
        from ctr_controller.scenario import load_scenario

        settle_time = (
            load_scenario(args.scenario).settle_time if args.scenario else DEFAULT_SETTLE_TIME
        )
    if not (np.isfinite(settle_time) and settle_time >= 0):
        raise InputError(f"--settle-time: expected a time >= 0 in s, got {settle_time!r}")
    evaluation, sources = tracking_series(
        bag, args.status_topic, args.wrench_topic, args.pose_topic, args.true_pose_topic
    )
    series = evaluation.series
    summary = bag_tracking_summary(evaluation, settle_time)
    checked = [v for k, v in series.items() if k != "commanded_force_N"]  # NaN when not recorded
    if not np.all(np.isfinite(np.column_stack(checked))):
        raise InputError(
            f"bag {str(bag)!r}: the recorded values are not all finite; cannot plot them"
        )
    output.parent.mkdir(parents=True, exist_ok=True)
    plot(
        RunResult(series, summary, limits=[], scenario=None),
        output,
        title=f"{bag.name}: tracking from the recorded graph",
    )
    payload = {"bag": str(bag), "plot": str(output), **summary, "sources": sources}
    emit(args, payload, _summary_text(payload))
    return 0


def _summary_text(p: dict) -> str:
    lines = [f"plot: {p['plot']} ({p['samples']} control cycles over {p['duration']:.3f} s)"]
    if p["contact_time"] is None:
        lines.append("no contact in the run: no tracking errors")
        return "\n".join(lines)
    if p["max_force_error"] is None:
        lines.append(
            f"first contact at {p['contact_time']:.3f} s: the run ended within the "
            f"{p['settle_time']:g} s settle time, no tracking errors"
        )
        return "\n".join(lines)
    lines += [
        f"errors from t = {p['errors_from']:.3f} s (first contact {p['contact_time']:.3f} s "
        f"+ settle {p['settle_time']:g} s):",
        f"  force      max {p['max_force_error'] * 1e6:9.3f} uN   "
        f"rms {p['rms_force_error'] * 1e6:9.3f} uN   (desired - actual)",
        f"  position   max {p['max_position_error'] * 1e6:9.3f} um   "
        f"rms {p['rms_position_error'] * 1e6:9.3f} um",
        f"  feedback   max {p['max_estimated_force_error'] * 1e6:9.3f} uN   "
        f"rms {p['rms_estimated_force_error'] * 1e6:9.3f} uN   (desired - estimated)",
        f"  estimation max {p['max_estimation_error'] * 1e6:9.3f} uN   (estimated - actual)",
    ]
    return "\n".join(lines)
