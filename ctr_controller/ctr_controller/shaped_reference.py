"""The reference a running controller follows: the scenario's, a user's override, a ramp-in."""
from .trajectory import Reference


class ShapedReference:
    """The scenario's reference (callable tau -> Reference) with an override and a ramp-in.

    ``force`` / ``position``: (value, rate) replacing the scenario's, or None. ``ramp``:
    (tau0, duration, force0, position0): from tau0 the result blends linearly from (force0,
    position0) to the (overridden) reference over ``duration`` s; rates follow the blend.
    """

    def __init__(self, base):
        self.base = base
        self.force = None
        self.position = None
        self.ramp = None

    def __call__(self, tau):
        reference = self.base(tau)
        if self.force is None and self.position is None and self.ramp is None:
            return reference
        force, force_rate = self.force or (reference.desired_force,
                                           reference.desired_force_rate)
        position, velocity = self.position or (reference.desired_position,
                                               reference.desired_velocity)
        if self.ramp is not None:
            tau0, duration, force0, position0 = self.ramp
            progress = (tau - tau0) / duration
            if progress >= 1.0:
                self.ramp = None
            else:
                weight, weight_rate = (0.0, 0.0) if progress <= 0.0 else (progress,
                                                                          1.0 / duration)
                force_rate = weight * force_rate + weight_rate * (force - force0)
                force = force0 + weight * (force - force0)
                velocity = weight * velocity + weight_rate * (position - position0)
                position = position0 + weight * (position - position0)
        return Reference(force, force_rate, position, velocity)
