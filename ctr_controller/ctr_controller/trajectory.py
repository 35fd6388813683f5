"""Desired force and position trajectories of the closed-loop studies (Ch. 4.5).

A trajectory is a smooth function of the task time tau (s since the controller first detected
contact, see :mod:`ctr_controller.controller`) with its exact rate, so the feed-forward terms
of Eq. (4.7) and (4.8) are the analytic derivatives, not finite differences. Scenario files
write them as mappings::

    {type: constant, value: 2.0e-3}
    {type: ramp, start: 0.0, final: 2.0e-3, duration: 4.0}          # linear, then held
    {type: exponential, start: 2.0e-5, final: 4.0e-3, time_constant: 2.5}
    {type: cosine, start: 0.0, amplitude: 1.0e-4, period: 5.0}      # start + A (1 - cos)

Every one starts at ``start`` (``value`` for constant) at tau = 0; before contact (tau < 0)
the trajectory holds its start value.
"""
import math
from dataclasses import dataclass

from ctr_sim.validate import InputError, choice, number


def _number(data, key, field, *, positive=False, allow_zero=True):
    if key not in data:
        raise InputError(f"{field}.{key}: required")
    return number(data[key], f"{field}.{key}", 0.0 if positive else -math.inf,
                  low_open=positive and not allow_zero)


@dataclass(frozen=True)
class Constant:
    value: float

    def __call__(self, tau):
        return self.value, 0.0

    @property
    def start(self):
        return self.value


@dataclass(frozen=True)
class Ramp:
    """Linear from ``start`` to ``final`` over ``duration`` s, then held."""

    start: float
    final: float
    duration: float

    def __call__(self, tau):
        if tau <= 0.0:
            return self.start, 0.0
        if tau >= self.duration:
            return self.final, 0.0
        rate = (self.final - self.start) / self.duration
        return self.start + rate * tau, rate


@dataclass(frozen=True)
class Exponential:
    """Exponential approach from ``start`` to ``final`` with ``time_constant`` s."""

    start: float
    final: float
    time_constant: float

    def __call__(self, tau):
        if tau <= 0.0:
            return self.start, 0.0
        decay = math.exp(-tau / self.time_constant)
        return self.final + (self.start - self.final) * decay, \
            (self.final - self.start) * decay / self.time_constant


@dataclass(frozen=True)
class Cosine:
    """``start + amplitude (1 - cos(2 pi tau / period))``: starts at rest, peaks at start + 2A."""

    start: float
    amplitude: float
    period: float

    def __call__(self, tau):
        if tau <= 0.0:
            return self.start, 0.0
        omega = 2.0 * math.pi / self.period
        return self.start + self.amplitude * (1.0 - math.cos(omega * tau)), \
            self.amplitude * omega * math.sin(omega * tau)


_TYPES = {
    "constant": (Constant, ("value",), ()),
    "ramp": (Ramp, ("start", "final"), ("duration",)),
    "exponential": (Exponential, ("start", "final"), ("time_constant",)),
    "cosine": (Cosine, ("start", "amplitude"), ("period",)),
}


def trajectory_from_dict(data, field):
    """Build a trajectory from its scenario mapping; errors name ``field`` and the key."""
    if not isinstance(data, dict):
        raise InputError(f"{field}: expected a mapping with a 'type' "
                         f"({' | '.join(_TYPES)}), got {data!r}")
    kind = choice(data.get("type"), f"{field}.type", _TYPES)
    cls, values, durations = _TYPES[kind]
    unknown = set(data) - {"type", *values, *durations}
    if unknown:
        raise InputError(f"{field}: unknown key(s) {sorted(unknown)} for a {kind} trajectory "
                         f"(expected {', '.join(values + durations)})")
    args = [_number(data, key, field) for key in values]
    args += [_number(data, key, field, positive=True, allow_zero=False) for key in durations]
    return cls(*args)


def trajectory_to_dict(trajectory):
    kind = {cls: name for name, (cls, _, _) in _TYPES.items()}[type(trajectory)]
    return {"type": kind, **trajectory.__dict__}


@dataclass(frozen=True)
class Reference:
    """One sample of the task reference (SI units; the fields of ctr_interfaces/TaskReference).

    desired_force : float
        Normal force on the wall in N (>= 0, pressing toward +X).
    desired_force_rate : float
        Its rate in N/s (feed-forward of Eq. 4.7).
    desired_position : float
        Tangential tip coordinate, world Y, in m.
    desired_velocity : float
        Its rate in m/s (feed-forward of Eq. 4.8).
    """

    desired_force: float
    desired_force_rate: float
    desired_position: float
    desired_velocity: float

    @classmethod
    def checked(cls, desired_force, desired_force_rate, desired_position, desired_velocity):
        """A Reference from user input (a message, a service call): every field checked."""
        values = {"desired_force": desired_force, "desired_force_rate": desired_force_rate,
                  "desired_position": desired_position, "desired_velocity": desired_velocity}
        for name, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                raise InputError(f"{name}: expected a finite number, got {value!r}")
        if desired_force < 0.0:
            raise InputError(f"desired_force: expected >= 0 N (pressing on the wall), "
                             f"got {desired_force!r}")
        return cls(*(float(v) for v in values.values()))


@dataclass(frozen=True)
class ReferenceTrajectories:
    """The scenario's force trajectory and position trajectory (offset from ``position_origin``).

    ``position_origin`` is the world Y the position trajectory is measured from (the unloaded
    tip's Y at the initial joints), so scenario files stay independent of the geometry.
    """

    force: object
    position: object
    position_origin: float = 0.0

    def __call__(self, tau):
        force, force_rate = self.force(tau)
        position, velocity = self.position(tau)
        return Reference(max(force, 0.0), force_rate, self.position_origin + position, velocity)
