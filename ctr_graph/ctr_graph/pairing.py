"""Pairing of the loop's inputs by the tick they belong to, never by "latest".

The simulator publishes, at tick T, the joint reading of T and the tip pose tracked at T, which
was true ``latency`` earlier (its stamp s = T - latency; at the start, before the tracker's delay
line is full, s stays at 0). The estimate of that pose carries s. A tick T may therefore be
answered with an estimate of stamp s only when s <= T <= s + latency: :class:`TickPairing` holds
the joint readings and estimates that arrived and gives the newest tick not answered yet that has
an estimate inside its window, with the newest such estimate. That is the newest joint reading
when the estimate came in time; when the next tick's reading overtook it (a slow or stalled
consumer), the estimate still answers its own tick, late, never a newer one, so a consumer that
lags one tick behind answers every tick one tick late instead of none. Ticks are answered in
increasing order, each at most once, each estimate used at most once; estimates too old for any
tick still to come are dropped and counted.

A tracker slower than the loop delivers a pose only on some ticks (:class:`TrackerSchedule`);
the estimator then publishes one estimate per tick, stamped with the tick it answers
(``WrenchEstimate.tick``), and the controller pairs by that stamp exactly (a zero latency).
"""
from __future__ import annotations

from collections import deque

#: Slack on stamp comparisons, ns (stamps are whole nanoseconds of float times).
STAMP_SLACK_NS = 1_000


class TickPairing:
    """Joint readings and estimates of the loop, paired by tick.

    Parameters
    ----------
    latency : float
        The tracker's latency, s: how much older than its tick a pose may be.
    keep : int
        Joint readings and estimates held at most (the oldest go first).
    """

    def __init__(self, latency: float, keep: int = 64):
        self.latency_ns = int(round(latency * 1e9))
        self.joints = deque(maxlen=keep)      # (tick ns, payload), in arrival order
        self.estimates = deque(maxlen=keep)   # (stamp ns, payload), in arrival order
        self.answered = None                  # tick ns answered last
        self.dropped = 0                      # estimates too old for any tick to come
        self._newest = None                   # the newest entry of ``joints``

    def add_joints(self, tick_ns: int, payload) -> None:
        entry = (tick_ns, payload)
        full = len(self.joints) == self.joints.maxlen
        dropping_newest = full and self.joints[0] is self._newest
        self.joints.append(entry)
        if self._newest is None or tick_ns >= self._newest[0]:
            self._newest = entry
        elif dropping_newest:     # (rare) it came before ``keep`` older ones: the next newest
            self._newest = max(self.joints, key=lambda held: held[0])

    def add_estimate(self, stamp_ns: int, payload) -> None:
        self.estimates.append((stamp_ns, payload))

    def newest_tick(self):
        """(tick ns, payload) of the newest joint reading, or None."""
        return self._newest

    def fits(self, stamp_ns: int, tick_ns: int) -> bool:
        """True when an estimate stamped ``stamp_ns`` may answer tick ``tick_ns``."""
        return stamp_ns - STAMP_SLACK_NS <= tick_ns <= stamp_ns + self.latency_ns + STAMP_SLACK_NS

    def match(self, usable=lambda stamp_ns: True):
        """``(tick ns, joint payload, estimate stamp ns, estimate payload)`` for the newest
        unanswered tick that has an estimate (one ``usable`` says may be used), or None. Marks
        the tick answered (and every older one) and the estimate used.
        """
        self._drop_unusable()
        best = None
        for entry in self.estimates:        # one or two: each is paired with its newest tick
            if not usable(entry[0]):
                continue
            held = self._newest_fitting(entry[0])
            if held is not None and (best is None or (held[0], entry[0]) > (best[0][0],
                                                                            best[1][0])):
                best = (held, entry)
        if best is None:
            return None
        (tick, joints), chosen = best
        self.estimates.remove(chosen)
        self.answered = tick
        self._drop_unusable()
        return tick, joints, chosen[0], chosen[1]

    def take_repeat(self, usable=lambda stamp_ns: True) -> bool:
        """True (and the estimate used) when an estimate answers the tick answered last again:
        a start-up repeat of tick 0, to be answered with the same setpoint."""
        newest = self.newest_tick()
        if newest is None or self.answered is None or newest[0] != self.answered:
            return False
        chosen = self._candidate(newest[0], usable)
        if chosen is not None:
            self.estimates.remove(chosen)
        return chosen is not None

    def is_answered(self, tick_ns: int) -> bool:
        return self.answered is not None and tick_ns <= self.answered

    def mark_answered(self, tick_ns: int) -> None:
        """``tick_ns`` was answered otherwise (a hold)."""
        self.answered = tick_ns if self.answered is None else max(self.answered, tick_ns)

    def _candidate(self, tick_ns, usable):
        candidates = [entry for entry in self.estimates
                      if self.fits(entry[0], tick_ns) and usable(entry[0])]
        return max(candidates, key=lambda entry: entry[0]) if candidates else None

    def _newest_fitting(self, stamp_ns):
        """The newest held, unanswered joint entry an estimate stamped ``stamp_ns`` may answer."""
        newest = self._newest
        if newest is not None and not self.is_answered(newest[0]) and \
                self.fits(stamp_ns, newest[0]):
            return newest               # the usual case: the estimate came in time
        fitting = [held for held in self.joints
                   if not self.is_answered(held[0]) and self.fits(stamp_ns, held[0])]
        return max(fitting, key=lambda held: held[0]) if fitting else None

    def _drop_unusable(self) -> None:
        """Estimates that can answer no tick after the one answered last."""
        if self.answered is None or not self.estimates:
            return
        keep = [entry for entry in self.estimates
                if entry[0] + self.latency_ns + STAMP_SLACK_NS > self.answered]
        self.dropped += len(self.estimates) - len(keep)
        self.estimates = deque(keep, maxlen=self.estimates.maxlen)


class TrackerSchedule:
    """The ticks on which the simulated tracker sends a frame (``ctr_sim.tracker.Tracker``).

    A sample is taken every ``period_ticks`` ticks and sent ``latency_ticks`` later; tick 0
    always brings one (the robot rests before the start: the first reading is its pose). A
    lost sample (``lossy``) goes out as the tracker's last frame again (same stamp and pose),
    so a consumer knows on which ticks a frame is due without waiting on a timeout.
    """

    def __init__(self, period_ticks: int = 1, latency_ticks: int = 0, lossy: bool = False):
        if period_ticks < 1 or latency_ticks < 0:
            raise ValueError(f"period_ticks >= 1 and latency_ticks >= 0 expected, got "
                             f"{period_ticks!r}, {latency_ticks!r}")
        self.period_ticks = int(period_ticks)
        self.latency_ticks = int(latency_ticks)
        self.lossy = bool(lossy)

    def due(self, tick_index: int) -> bool:
        """True when a frame goes out at tick ``tick_index`` (0, 1, ...)."""
        late = tick_index - self.latency_ticks
        return tick_index == 0 or (late >= 0 and late % self.period_ticks == 0)

    def fresh(self, frame, last_frame) -> bool:
        """True when ``frame`` (stamp and pose) is a new sample, not a lost one's repeat.

        A noise-free lossy tracker's sample equal to the last (same stamp, same pose: only the
        first sample, sent again after the latency) counts as a repeat."""
        return not self.lossy or last_frame is None or frame != last_frame
