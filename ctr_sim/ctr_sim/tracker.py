"""The tip tracker of the simulated hardware: noise, sample rate, latency, dropouts, outliers.

A real tip tracker delivers a pose sample every ``1 / rate`` s, ``latency`` s after the instant
it measured, with Gaussian jitter per axis; a sample can be lost (``dropout``, e.g. a line of
sight blocked) or come with a gross error (``outlier_rate``, ``outlier_size``, e.g. a reflection
or a field distortion). Between deliveries the consumer has no new pose: :meth:`Tracker.observe`
returns the last delivered sample with ``fresh = False``.

Presets (usable by name in a scenario, ``tracker: oct``). The jitter figures are the published
ranges quoted in the project's force-control issue; the rates, latencies, angle noise, dropout
and outlier figures are this module's assumptions for typical devices of each kind (documented
here so a study states what it assumed):

``ideal``    the thesis's tracker: no noise, every control tick, no latency.
``oct``      OCT-based tool-tip tracking, 16-24 um position jitter -> 20 um; position only
             (the tip is located in the B-scan/volume, no orientation); 200 Hz, 5 ms (assumed).
``optical``  infrared optical tracker (marker body), 80-100 um jitter -> 90 um; orientation from
             the marker body, 2 mrad (assumed); 60 Hz, 20 ms, 1 % lost samples (line of
             sight, assumed).
``em``       electromagnetic tracker, 140-330 um jitter -> 230 um; 5 mrad (assumed); 40 Hz,
             10 ms; 0.2 % outliers of 1 mm (field distortion near metal, assumed).
"""
import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from .validate import InputError, choice, number

#: Largest tracker jitter accepted (m, rad): beyond it there is nothing left to track.
MAX_NOISE = 0.01
MAX_ANGLE_NOISE = 1.0
MAX_LATENCY = 1.0       # s
MAX_RATE = 1e5          # Hz
MAX_OUTLIER = 0.01      # m


@dataclass(frozen=True)
class TrackerModel:
    """What the tracker does to the true tip pose (SI units).

    Attributes
    ----------
    noise : float
        Standard deviation of each tracked position axis (X, Y), m.
    angle_noise : float or None
        Standard deviation of the tracked angle, rad; None for a position-only tracker (the
        tracked angle is then NaN).
    rate : float or None
        Samples per second; None: one sample every control tick.
    latency : float
        Delay from the measured instant to the delivery, s (rounded to whole ticks).
    dropout : float
        Probability that a sample is lost.
    outlier_rate : float
        Probability that a delivered sample carries a gross position error.
    outlier_size : float
        Size of that error (m), in a uniformly random direction.
    seed : int
        Seed of every random draw of the tracker (reproducible runs).
    """

    noise: float = 0.0
    angle_noise: float | None = 0.0
    rate: float | None = None
    latency: float = 0.0
    dropout: float = 0.0
    outlier_rate: float = 0.0
    outlier_size: float = 0.0
    seed: int = 0

    def __post_init__(self):
        number(self.noise, "tracker.noise", 0.0, MAX_NOISE, unit="m")
        if self.angle_noise is not None:
            number(self.angle_noise, "tracker.angle_noise", 0.0, MAX_ANGLE_NOISE, unit="rad")
        if self.rate is not None:
            number(self.rate, "tracker.rate", 0.0, MAX_RATE, low_open=True, unit="Hz")
        number(self.latency, "tracker.latency", 0.0, MAX_LATENCY, unit="s")
        number(self.dropout, "tracker.dropout", 0.0, 0.99)
        number(self.outlier_rate, "tracker.outlier_rate", 0.0, 1.0)
        number(self.outlier_size, "tracker.outlier_size", 0.0, MAX_OUTLIER, unit="m")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError(f"tracker.seed: expected an integer >= 0, got {self.seed!r}")

    @property
    def position_only(self) -> bool:
        return self.angle_noise is None

    @property
    def noisy(self) -> bool:
        return self.noise > 0.0 or bool(self.angle_noise) or \
            (self.outlier_rate > 0.0 and self.outlier_size > 0.0)

    def as_dict(self) -> dict:
        return {"noise": self.noise, "angle_noise": self.angle_noise, "rate": self.rate,
                "latency": self.latency, "dropout": self.dropout,
                "outlier_rate": self.outlier_rate, "outlier_size": self.outlier_size,
                "seed": self.seed}


PRESETS = {
    "ideal": TrackerModel(),
    "oct": TrackerModel(noise=20e-6, angle_noise=None, rate=200.0, latency=5e-3),
    "optical": TrackerModel(noise=90e-6, angle_noise=2e-3, rate=60.0, latency=20e-3,
                            dropout=0.01),
    "em": TrackerModel(noise=230e-6, angle_noise=5e-3, rate=40.0, latency=10e-3,
                       outlier_rate=2e-3, outlier_size=1e-3),
}

FIELDS = ("preset", "noise", "angle_noise", "rate", "latency", "dropout", "outlier_rate",
          "outlier_size", "seed")


def tracker_model(spec, field: str = "tracker") -> TrackerModel:
    """A TrackerModel from a preset name, a mapping (``preset`` then fields over it) or None.

    Every field is checked; an error names ``field.key`` and the expected range.
    """
    if spec is None:
        return PRESETS["ideal"]
    if isinstance(spec, TrackerModel):
        return spec
    if isinstance(spec, str):
        return PRESETS[choice(spec, field, tuple(PRESETS))]
    if not isinstance(spec, dict):
        raise InputError(f"{field}: expected a preset name ({', '.join(PRESETS)}) or a mapping, "
                         f"got {spec!r}")
    unknown = set(spec) - set(FIELDS)
    if unknown:
        raise InputError(f"{field}: unknown field(s) {sorted(unknown)}; known: {list(FIELDS)}")
    base = PRESETS[choice(spec.get("preset", "ideal"), f"{field}.preset", tuple(PRESETS))]
    values = {key: spec[key] for key in FIELDS[1:] if key in spec}
    for key in ("noise", "latency", "dropout", "outlier_rate", "outlier_size"):
        if key in values:
            values[key] = number(values[key], f"{field}.{key}")
    for key in ("angle_noise", "rate"):
        if values.get(key) is not None:
            values[key] = number(values[key], f"{field}.{key}")
    return replace(base, **values)


@dataclass
class TrackedSample:
    """The tracker's output at one tick.

    ``pose`` (X, Y, theta; theta NaN for a position-only tracker), ``time`` (the instant it was
    true), ``fresh`` (delivered this tick), ``outlier`` (this sample carries a gross error;
    evaluation only).
    """

    pose: np.ndarray
    time: float
    fresh: bool
    outlier: bool = False


class Tracker:
    """Samples the true tip pose as :class:`TrackerModel` says, one control tick at a time.

    Parameters
    ----------
    model : TrackerModel
    dt : float
        Control tick, s. The sample period and the latency are rounded to whole ticks (at
        least one tick per sample).
    """

    def __init__(self, model: TrackerModel, dt: float):
        self.model = model
        self.period_ticks = 1 if model.rate is None else max(1, int(round(1.0 / (model.rate
                                                                                 * dt))))
        self.latency_ticks = int(round(model.latency / dt))
        self.rng = np.random.default_rng(model.seed)
        self.sigma = np.array([model.noise, model.noise, model.angle_noise or 0.0])
        self._pending = deque()
        self._tick = 0
        self.last = None

    def observe(self, time: float, pose) -> TrackedSample:
        """The tracker's output at this tick, given the true pose at this tick."""
        pose = np.asarray(pose, dtype=float)
        if self._tick % self.period_ticks == 0:
            self._pending.append((self._tick + self.latency_ticks, time, self._measure(pose)))
        self._tick += 1
        fresh = None
        while self._pending and self._pending[0][0] <= self._tick - 1:
            _, stamp, measured = self._pending.popleft()
            if measured is not None:
                fresh = (stamp, measured)
        if fresh is None and self.last is None:
            # the robot rests before the start: the delayed reading of the first tick is its
            # pose now (a lost first sample is read again: a run needs a first pose)
            fresh = (time, self._measure(pose) or self._measure(pose, lossless=True))
        if fresh is not None:
            stamp, (measured, outlier) = fresh
            self.last = TrackedSample(measured, stamp, True, outlier)
        else:
            self.last = TrackedSample(self.last.pose, self.last.time, False, self.last.outlier)
        return self.last

    def _measure(self, pose, lossless=False):
        """(noisy pose, outlier) or None for a lost sample."""
        model = self.model
        if not lossless and model.dropout > 0.0 and self.rng.random() < model.dropout:
            return None
        measured = pose.copy()
        if self.sigma.any():
            measured = measured + self.rng.normal(0.0, 1.0, 3) * self.sigma
        outlier = model.outlier_rate > 0.0 and self.rng.random() < model.outlier_rate
        if outlier:
            angle = self.rng.uniform(0.0, 2.0 * math.pi)
            measured[:2] += model.outlier_size * np.array([math.cos(angle), math.sin(angle)])
        if model.position_only:
            measured[2] = math.nan
        return measured, outlier


class JointReadings:
    """The loop's last joint readings by tick, to read a tracked pose in the frame of the joints
    of the tick it was true at (its stamp, :class:`TrackedSample` ``time``).

    A pose read with the joints of another tick is off by their motion through the shaft's
    lever: in contact (case 1) one tick of rotation reads the normal force ~0.8 mN low. So a
    reading that did not come (a best-effort reader on a busy machine keeps only the newest) is
    missing, never replaced by a neighbour's. Readings cover the largest tracker latency
    (:data:`MAX_LATENCY`); the last pairing is remembered, so the ticks between tracker samples
    that read one pose again find its joints however old it gets.

    Parameters
    ----------
    dt : float
        Control tick, s.
    """

    def __init__(self, dt: float):
        self.half_tick = 0.5 * dt
        self.readings = deque(maxlen=int(math.ceil(MAX_LATENCY / dt)) + 2)  # (time s, joints)
        self._last = (math.nan, None)        # (pose time, its joints)

    def add(self, time: float, joints) -> None:
        """The joint reading of the tick at ``time`` s."""
        self.readings.append((time, joints))

    def clear(self) -> None:
        self.readings.clear()
        self._last = (math.nan, None)

    @property
    def newest(self):
        """(time s, joints) of the newest reading, or None before the first."""
        return self.readings[-1] if self.readings else None

    def at(self, time: float):
        """The joints of the tick at ``time`` s, or None when that reading is not held."""
        if time == self._last[0]:
            return self._last[1]
        for stamp, joints in reversed(self.readings):
            if stamp <= time + self.half_tick:
                if stamp < time - self.half_tick:
                    return None
                self._last = (time, joints)
                return joints
        return None
