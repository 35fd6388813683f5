"""Safety limits a surgeon expects of a membrane peel (Ch. 4.1): force ceiling, tip speed, joints.

Each limit takes the task velocity of :mod:`ctr_controller.laws` (or the joint setpoint) and
returns the limited value and whether it bound, so the controller can freeze its integrators
(anti-windup) and report which limit is active. Order in the controller: tip speed, then force
ceiling (which never commands a force increase past the ceiling and, when the estimate is
already above it, backs off at the tip speed limit), then joint limits.
"""
import math
from dataclasses import dataclass

import numpy as np

from ctr_sim.validate import InputError

FORCE_CEILING = 7.5e-3      # N, membrane-peeling limit [34]
TIP_SPEED = 500e-6          # m/s, top of the 100-500 um/s peeling range [36]
#: Highest ceiling accepted with ``safety.above_retinal_limit: true`` (bench tests on phantoms),
#: N: a typo such as 7.5e3 is refused even then.
RETINAL_LIMIT_OPT_IN_MAX = 0.1


def force_bound(ceiling: float, ke: float, tip_speed: float, dt: float) -> float:
    """The most true force a run may see: the ceiling plus k_e times one tick of the tip-speed
    limit (the force the wall can gain in the tick before the controller sees it), N."""
    return ceiling + ke * tip_speed * dt


@dataclass(frozen=True)
class SafetyLimits:
    """Limits applied every tick.

    force_ceiling : float
        Largest normal force the controller ever commands, N.
    tip_speed : float
        Largest commanded tip speed, m/s.
    """

    force_ceiling: float = FORCE_CEILING
    tip_speed: float = TIP_SPEED

    def __post_init__(self):
        for name in ("force_ceiling", "tip_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"safety.{name}: expected a finite number > 0, got {value!r}")


def limit_tip_speed(velocity, limit):
    """Scale the task velocity (m/s) down to ``limit`` keeping its direction."""
    speed = math.hypot(velocity[0], velocity[1])
    if speed <= limit:
        return velocity, False
    return velocity * (limit / speed), True


def commanded_force(force, velocity_x, normal_compliance, dt, pending_x=0.0):
    """Normal force the contact model predicts once the joints reach the new setpoint.

    f + (pending_X + dt u_X) / (K_r^-1)_XX, where ``pending_x`` is the free-tip X motion still
    owed by the servos to the previous setpoint (servo lag, tracker latency).
    """
    return force + (pending_x + dt * velocity_x) / normal_compliance


def limit_force(velocity, force, normal_compliance, ceiling, dt, pending_x=0.0,
                speed_limit=math.inf):
    """Cap the X velocity so that the commanded force stays <= ``ceiling`` (N).

    ``normal_compliance`` is (K_r^-1)_XX, the free-tip X travel per newton of normal force.
    When the estimate is already above the ceiling the cap is negative: the tip backs off, at
    most at ``speed_limit`` (a jump away from the tissue is no safer than one into it), and the
    tangential motion gives way so that the speed stays within the limit. Returns (velocity,
    bound, commanded force).
    """
    cap = max(((ceiling - force) * normal_compliance - pending_x) / dt, -speed_limit)
    if velocity[0] <= cap:
        return velocity, False, commanded_force(force, velocity[0], normal_compliance, dt,
                                                pending_x)
    tangential = velocity[1]
    room = math.sqrt(max(speed_limit**2 - cap**2, 0.0)) if math.isfinite(speed_limit) \
        else abs(tangential)
    limited = np.array([cap, math.copysign(min(abs(tangential), room), tangential)])
    return limited, True, commanded_force(force, cap, normal_compliance, dt, pending_x)


def clip_joints(setpoint, limits, names=("q1", "q2", "q3")):
    """Clip a joint setpoint to ``limits`` (3x2); returns (setpoint, names of bound joints)."""
    clipped = np.minimum(np.maximum(setpoint, limits[:, 0]), limits[:, 1])
    bound = [f"joint_{name}" for name, a, b in zip(names, setpoint.tolist(), clipped.tolist())
             if a != b]
    return clipped, bound
