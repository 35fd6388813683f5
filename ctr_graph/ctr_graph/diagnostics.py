"""Each node's health on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), once a second.

A node hands :class:`NodeDiagnostics` a function that returns a :class:`Snapshot` of its running
totals; every :data:`PERIOD` s (an rclpy timer on the executor thread, nothing at the loop's
rate) the helper takes the differences to the previous snapshot, grades them (:func:`assess`)
and publishes one ``DiagnosticStatus`` named after the node, with every figure as a key/value.

Levels, from the last period's differences (the thresholds are the constants below):

OK     the loop runs at its rate and nothing was missed, dropped, held or limited.
WARN   degraded but handled: a missed or late cycle, a dropped input, an invalid estimate, a hold
       on stale input, a safety limit binding, the loop rate below :data:`RATE_WARN` of the
       requested one, or the estimate's force uncertainty above :data:`FORCE_STD_WARN`.
ERROR  the node cannot do its job: no cycle in a period while running, the rate below
       :data:`RATE_ERROR`, missed cycles above :data:`MISSED_ERROR_FRACTION` of the cycles,
       dropped inputs or invalid estimates above :data:`BAD_INPUT_ERROR_FRACTION`, holds above
       :data:`HOLD_ERROR_FRACTION` of the answers, a limit of :data:`ERROR_LIMITS` binding, or a
       force uncertainty above :data:`FORCE_STD_ERROR`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

TOPIC = "/diagnostics"
PERIOD = 1.0                  # s between DiagnosticArrays
HARDWARE_ID = "ctr"

#: Loop rate below this fraction of the requested rate over a period: WARN.
RATE_WARN = 0.98
#: Loop rate below this fraction of the requested rate: ERROR (the loop cannot keep up).
RATE_ERROR = 0.90
#: Missed cycles above this fraction of a period's cycles: ERROR (any missed cycle: WARN).
MISSED_ERROR_FRACTION = 0.01
#: Dropped inputs or invalid estimates above this fraction of a period's cycles: ERROR.
BAD_INPUT_ERROR_FRACTION = 0.10
#: Holds (answers on stale input) above this fraction of a period's answers: ERROR.
HOLD_ERROR_FRACTION = 0.5
#: One-sigma uncertainty of the estimated force above this, N: WARN (a tenth of a typical
#: 10 mN contact force).
FORCE_STD_WARN = 1e-3
#: One-sigma uncertainty of the estimated force above this, N: ERROR (half a typical force).
FORCE_STD_ERROR = 5e-3
#: Safety limits whose binding means the task is stopped, not just slowed: ERROR.
ERROR_LIMITS = ("force_ceiling", "singular_jacobian", "estimate_invalid")
#: Running totals :func:`assess` grades (any other counter is reported only).
GRADED = ("missed", "late", "dropped_inputs", "invalid_estimates", "holds")

OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = ("OK", "WARN", "ERROR")


@dataclass
class Snapshot:
    """A node's running totals at one moment.

    state : str
        What the node does ("waiting for ...", "running", "finished"); only "running" is graded.
    cycles : int
        Loop cycles so far (the simulator's ticks, the estimator's estimates, the controller's
        steps).
    rate_requested : float or None
        Hz the loop must run at (None: no rate to keep, e.g. lockstep).
    counters : dict
        Running totals by name (see :data:`GRADED`).
    force_std : float or None
        One-sigma uncertainty of the newest estimated force, N (None: the estimate has none).
    limits : tuple
        Safety limits binding in the newest cycle.
    values : dict
        More figures to report as they are.
    """

    state: str
    cycles: int
    rate_requested: float | None = None
    counters: dict = field(default_factory=dict)
    force_std: float | None = None
    limits: tuple = ()
    values: dict = field(default_factory=dict)


def force_std(estimate) -> float | None:
    """One-sigma uncertainty of the force of ``estimate`` (its ``covariance``: the force block
    first, N^2), the larger of its X and Y; None without a covariance."""
    covariance = getattr(estimate, "covariance", None)
    if covariance is None:
        return None
    try:
        variances = [float(covariance[i][i]) for i in (0, 1)]
    except (TypeError, IndexError, ValueError):
        return None
    return math.sqrt(max(variances)) if all(math.isfinite(v) and v >= 0 for v in variances) \
        else None


def assess(previous: Snapshot, current: Snapshot, elapsed: float) -> tuple:
    """(level, reasons, figures) of the period from ``previous`` to ``current`` (``elapsed`` s).

    ``reasons``: one text per finding, worst first; ``figures``: {name: value} to report.
    """
    cycles = current.cycles - previous.cycles
    rate = cycles / elapsed if elapsed > 0 else math.nan
    findings = []       # (level, text)
    figures = {"state": current.state, "rate_hz": round(rate, 3), "cycles": current.cycles}
    if current.rate_requested:
        figures["rate_requested_hz"] = current.rate_requested
    running = current.state == "running" and previous.state == "running"
    if running and cycles == 0:
        findings.append((ERROR, f"no cycle in the last {elapsed:.1f} s"))
    elif running and current.rate_requested:
        ratio = rate / current.rate_requested
        if ratio < RATE_WARN:
            findings.append((ERROR if ratio < RATE_ERROR else WARN,
                             f"loop rate {rate:.1f} Hz, {100 * ratio:.1f}% of "
                             f"{current.rate_requested:g} Hz"))
    for name, total in current.counters.items():
        new = total - previous.counters.get(name, 0)
        figures[name] = total
        figures[f"{name}_last_period"] = new
        if name in GRADED and new > 0:
            findings.append((_count_level(name, new, cycles), f"{new} {name.replace('_', ' ')}"))
    if current.force_std is not None:
        figures["force_std_N"] = current.force_std
        if current.force_std > FORCE_STD_WARN:
            findings.append((ERROR if current.force_std > FORCE_STD_ERROR else WARN,
                             f"force uncertainty {current.force_std * 1e3:.3g} mN (1 sigma)"))
    figures["safety_limits"] = ",".join(current.limits) or "none"
    if current.limits:
        level = ERROR if set(current.limits) & set(ERROR_LIMITS) else WARN
        findings.append((level, f"safety limit binding: {', '.join(current.limits)}"))
    figures.update(current.values)
    findings.sort(key=lambda finding: -finding[0])
    level = findings[0][0] if findings else OK
    return level, [text for _, text in findings], figures


def _count_level(name, new, cycles):
    if name == "missed":
        return ERROR if new > MISSED_ERROR_FRACTION * max(cycles, 1) else WARN
    if name in ("dropped_inputs", "invalid_estimates"):
        return ERROR if new > BAD_INPUT_ERROR_FRACTION * max(cycles, 1) else WARN
    if name == "holds":
        return ERROR if new > HOLD_ERROR_FRACTION * max(cycles + new, 1) else WARN
    return WARN


class NodeDiagnostics:
    """Publishes ``snapshot()``'s grading on :data:`TOPIC` every ``period`` s (see the module
    docstring). ``node``: an rclpy node; the status is named after it."""

    def __init__(self, node, snapshot, period: float = PERIOD):
        from diagnostic_msgs.msg import DiagnosticArray

        from .topics import command_qos

        self.node, self.snapshot = node, snapshot
        self.name = node.get_fully_qualified_name()
        self.publisher = node.create_publisher(DiagnosticArray, TOPIC, command_qos())
        self.previous = (time.monotonic(), snapshot())
        self.published = 0
        self.timer = node.create_timer(period, self.publish)

    def publish(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        now, current = time.monotonic(), self.snapshot()
        before, previous = self.previous
        self.previous = (now, current)
        level, reasons, figures = assess(previous, current, now - before)
        status = DiagnosticStatus(level=bytes([level]), name=self.name,
                                  hardware_id=HARDWARE_ID,
                                  message="; ".join(reasons) or current.state)
        status.values = [KeyValue(key=key, value=f"{value:.6g}" if isinstance(value, float)
                                  else str(value)) for key, value in figures.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.publisher.publish(array)
        self.published += 1
