"""What one controller tick decided (:class:`ControlStep`), and the reference of a tick."""
import math
from dataclasses import dataclass, field

import numpy as np

from ctr_sim.validate import InputError

from .trajectory import Reference

#: The limits a tick may report as active (``ControlStep.active_limits``), the last nine of
#: them the reasons of a hold: ``tip_speed``, ``force_ceiling``, ``joint_q1``.. ``joint_q3``
#: (limits the command met); ``singular_jacobian``, ``estimate_invalid``, ``bad_input``,
#: ``uncertain`` (the estimate's sigma is above ``force_sigma_limit``), ``mismatch`` (the
#: estimator's model does not explain the data), ``implausible`` (the tip pulls on the wall),
#: ``unpaired`` (the tracked pose's tick has no joint reading), ``stale_input`` (the controller
#: node's inputs are too old), ``hold`` (any other).
ACTIVE_LIMITS = ("tip_speed", "force_ceiling", "joint_q1", "joint_q2", "joint_q3",
                 "singular_jacobian", "estimate_invalid", "bad_input", "uncertain", "mismatch",
                 "implausible", "unpaired", "stale_input", "hold")


@dataclass
class ControlStep:
    """What one controller tick decided (SI units).

    Attributes
    ----------
    time : float
    setpoint : ndarray (3,)
        Absolute joint setpoints (q1 m, q2 rad, q3 m).
    estimated_force : float
        Estimated normal force on the wall, N.
    tangential_force : float
        Estimated tangential (world Y) force on the wall, N (ideally 0: frictionless wall).
    force_error : float
        desired - estimated normal force, N.
    position_error : float
        desired - measured tangential position, m.
    in_contact : bool
    phase : str
        ``approach`` | ``contact`` | ``hold``.
    saturated : bool
        True when any limit is active this tick.
    active_limits : list of str
        Names of :data:`ACTIVE_LIMITS`.
    ke_estimate : float
        Environment stiffness used in K_r, N/m.
    desired_force, desired_position : float
    commanded_force : float
        Normal force the contact model predicts once the joints reach ``setpoint``: <= the
        force ceiling, or, when the estimate is above the ceiling, below the estimate (backing
        off at the tip speed limit).
    task_velocity : ndarray (2,)
        Commanded task velocity (X, Y) after the limits, m/s.
    tip_base : ndarray (3,)
        Tracked tip pose in the base frame that the estimate used.
    estimate : WrenchEstimate or None
    force_sigma : float
        Reported standard deviation of ``estimated_force``, N.
    force_bound : float
        The estimator's Cramer-Rao bound on the normal force, N (NaN when it has none).
    mismatch : bool
        The estimator's residual test flags a model mismatch.
    """

    time: float
    setpoint: np.ndarray
    estimated_force: float
    tangential_force: float
    force_error: float
    position_error: float
    in_contact: bool
    phase: str
    saturated: bool
    active_limits: list
    ke_estimate: float
    desired_force: float
    desired_position: float
    commanded_force: float
    task_velocity: np.ndarray
    tip_base: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    estimate: object = None
    force_sigma: float = 0.0
    force_bound: float = math.nan
    mismatch: bool = False


REFERENCE_FIELDS = ("desired_force", "desired_force_rate", "desired_position",
                     "desired_velocity")


def as_reference(reference):
    """A checked Reference from a Reference, a mapping or any object with its four fields."""
    if reference is None:
        return None
    if isinstance(reference, dict):
        unknown = set(reference) - set(REFERENCE_FIELDS)
        missing = set(REFERENCE_FIELDS) - set(reference)
        if unknown or missing:
            raise InputError(f"reference: expected the fields {', '.join(REFERENCE_FIELDS)}"
                             f" (missing {sorted(missing)}, unknown {sorted(unknown)})")
        return Reference.checked(*(reference[name] for name in REFERENCE_FIELDS))
    try:
        values = [getattr(reference, name) for name in REFERENCE_FIELDS]
    except AttributeError as err:
        raise InputError(f"reference: {err}") from None
    return Reference.checked(*values)



@dataclass
class Sensed:
    """What the controller's ``_sense`` made of this tick's inputs."""

    dt: float
    joints: np.ndarray
    paired: np.ndarray
    tip_base: np.ndarray
    tip_world: np.ndarray
    estimate: object
    compliance_base: np.ndarray
    on_wall: np.ndarray
    normal_force: float
    sigma: float


def or_nan(value):
    return math.nan if value is None else float(value)
