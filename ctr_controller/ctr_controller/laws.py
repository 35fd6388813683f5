"""Indirect force/position control laws in task space, Eq. (4.5)-(4.11), Fig. 4.7-4.10.

Task space is the wall frame: index 0 is world X, the wall normal (force controlled; the force
is what the tip exerts on the wall, >= 0 pressing toward +X), index 1 is world Y, tangential
(position controlled). The laws output a *task velocity* u: the rate at which the joints are to
move the tip with its load held (the quantity J maps, see :mod:`ctr_controller.kinematics`).
Read as rates, Eq. (4.7)-(4.8) give the error dynamics of Eq. (4.9):

    force       delta_f  = f_d' + K_p e_f + K_i int e_f (+ K_d e_f')      N/s      (4.7)
                delta_xf = K_r^-1 delta_f,  K_r^-1 = K^-1 + K_e^-1        m/s      (4.5-4.6)
    position    delta_xp = x_d' + K'_p e_x + K'_i int e_x                  m/s      (4.8)
    sum         u = delta_xf + delta_xp                                            (4.10)

With the contact law f = K_r (free-tip motion), f' = delta_f, so e_f'' + K_p e_f' + K_i e_f = 0
(Eq. 4.9; with K_d the leading coefficient is 1 + K_d). The off-diagonal X-Y compliance in
K_r^-1 makes the force loop also cancel the tangential slip that a force change causes.

The four architectures are one law with three choices (:class:`Architecture`):

* ``hybrid`` (Fig. 4.7): selection S = diag(1, 0); force in X, position in Y only.
* ``partial_hybrid`` (Fig. 4.8): force in X (S), position in X and Y.
* ``parallel`` (Fig. 4.9): no selection matrix; force in X and Y (desired tangential force 0),
  position in X and Y.
* ``external_loop`` (Fig. 4.10): force in X (S); its output displacement accumulates into the X
  position reference of a position loop acting in X and Y.

Where the force and position loops share a direction, the position loop there is proportional
only (the thesis: PI for the force, PD for the position, so that the force prevails), and its X
reference is the tip X at which the environment model gives the desired force (partial hybrid,
parallel) or the accumulated force displacement (external loop).
"""
import math
from dataclasses import dataclass

import numpy as np

from ctr_sim.validate import InputError, choice


@dataclass(frozen=True)
class Architecture:
    """Which task directions each loop acts in (X normal, Y tangential)."""

    name: str
    force: tuple          # selection S of the force loop
    position: tuple       # directions of the position loop
    position_integral: tuple
    external: bool        # the force loop moves the X position reference


ARCHITECTURES = {
    "hybrid": Architecture("hybrid", (1, 0), (0, 1), (0, 1), False),
    "partial_hybrid": Architecture("partial_hybrid", (1, 0), (1, 1), (0, 1), False),
    "parallel": Architecture("parallel", (1, 1), (1, 1), (0, 0), False),
    "external_loop": Architecture("external_loop", (1, 0), (1, 1), (0, 1), True),
}


def architecture(name):
    """The :class:`Architecture` called ``name``; InputError naming the choices otherwise."""
    return ARCHITECTURES[choice(name, "architecture", ARCHITECTURES)]


@dataclass(frozen=True)
class Gains:
    """Gains of Eq. (4.7)-(4.8), all >= 0.

    force_kp (1/s), force_ki (1/s^2), force_kd (dimensionless): force loop.
    position_kp (1/s), position_ki (1/s^2): position loop in the tangential direction.
    normal_kp (1/s): position loop in a force-controlled direction (partial hybrid, parallel,
    external loop), proportional only.
    """

    force_kp: float
    force_ki: float
    position_kp: float
    position_ki: float
    force_kd: float = 0.0
    normal_kp: float = 0.0

    def __post_init__(self):
        for name, value in self.__dict__.items():
            if not (np.isfinite(value) and value >= 0.0):
                raise InputError(f"gains.{name}: expected a finite number >= 0, got {value!r}")


def resultant_compliance(robot_compliance_world, environment_compliance):
    """K_r^-1 = K^-1 + K_e^-1 of Eq. (4.6), in the task (world X-Y) frame.

    The wall is frictionless: it is a spring of compliance 1/k_e along its normal and offers no
    tangential resistance, so K_e^-1 = diag(1/k_e, 0) (a tangential force command is then
    produced by the robot compliance alone).
    """
    compliance = np.array(robot_compliance_world, dtype=float)
    compliance[0, 0] += float(environment_compliance)
    return compliance


def weighted_pseudo_inverse(jacobian, weights=None):
    """W^-1 J^T (J W^-1 J^T)^-1 of a 2 x m task Jacobian (the inverse in Eq. 4.11).

    For a square, non-singular J it is J^-1 whatever the weights; for a redundant robot it is
    the joint increment of least weighted norm dq^T W dq. ``weights`` are the diagonal of W
    (cost of each joint's motion); default 1. Returns (inverse, condition number of
    J W^-1 J^T); the inverse is NaN when that matrix is singular. (Scalar arithmetic: a 2 x 2
    Gram matrix does not need LAPACK, and this runs every tick.)
    """
    first, second = np.asarray(jacobian, dtype=float).tolist()
    inverse_weights = [1.0] * len(first) if weights is None else \
        [1.0 / w for w in np.asarray(weights, dtype=float).tolist()]
    a = b = d = 0.0
    for u, v, w in zip(first, second, inverse_weights):
        a += u * u * w
        b += u * v * w
        d += v * v * w
    det = a * d - b * b
    half_trace = 0.5 * (a + d)
    spread = math.sqrt(max(half_trace**2 - det, 0.0))
    smallest = half_trace - spread
    if det <= 0.0 or smallest <= 0.0:
        return np.full((len(first), 2), np.nan), math.inf
    g00, g01, g11 = d / det, -b / det, a / det            # (J W^-1 J^T)^-1, symmetric
    return np.array([[w * (u * g00 + v * g01), w * (u * g01 + v * g11)]
                     for u, v, w in zip(first, second, inverse_weights)]), \
        (half_trace + spread) / smallest


@dataclass
class TaskInputs:
    """What the task-space law needs each tick (see :meth:`IndirectHybridLaw.command`).

    force : ndarray (2,)
        Estimated force of the tip on the wall, world (X, Y), N.
    position : ndarray (2,)
        Measured tip position, world (X, Y), m.
    desired_force, desired_force_rate : float
        Normal force reference (N) and its rate (N/s).
    desired_position, desired_velocity : float
        Tangential (Y) reference (m) and its rate (m/s).
    normal_reference : float
        X position reference from the environment model (m), for the architectures with a
        position loop in X (unused by hybrid and external loop). It has no feed-forward: the
        force loop's feed-forward already moves the tip along X as the desired force changes.
    compliance : ndarray (2, 2)
        K_r^-1 in the task frame (m/N).
    dt : float
    """

    force: np.ndarray
    position: np.ndarray
    desired_force: float
    desired_force_rate: float
    desired_position: float
    desired_velocity: float
    normal_reference: float
    compliance: np.ndarray
    dt: float


@dataclass
class TaskCommand:
    """Output of one law evaluation, before the safety limits.

    velocity : ndarray (2,), task velocity u of Eq. (4.10) in m/s.
    force_part, position_part : (X, Y) floats, delta_x_f and delta_x_p (m/s).
    force_rate : (X, Y) floats, delta_f of Eq. (4.7) (N/s).
    force_error, position_error : (X, Y) floats (N, m).
    """

    velocity: np.ndarray
    force_part: tuple
    position_part: tuple
    force_rate: tuple
    force_error: tuple
    position_error: tuple


@dataclass
class IndirectHybridLaw:
    """Eq. (4.5)-(4.10) with integrators that the caller commits (conditional anti-windup).

    Call :meth:`command` once a tick, apply the limits to its velocity, then :meth:`commit`
    with ``integrate=False`` when a limit bound: the integrators then keep their values, so a
    saturated loop does not wind up. (Two task directions: plain floats are several times
    faster than numpy arrays here, which matters at 1 kHz.)
    """

    gains: Gains
    architecture: Architecture
    force_integral: tuple = (0.0, 0.0)        # int e_f dt, N s
    position_integral: tuple = (0.0, 0.0)     # int e_x dt, m s
    external_offset: float = 0.0      # accumulated force displacement in X (external loop)
    external_origin: float = 0.0      # tip X when the external loop took over
    previous_force_error: tuple | None = None

    def reset(self, tip_x=0.0):
        self.force_integral = (0.0, 0.0)
        self.position_integral = (0.0, 0.0)
        self.start_contact(tip_x)

    def start_contact(self, tip_x):
        """Contact begins: the force loop starts from rest, the external reference at the tip."""
        self.force_integral = (0.0, 0.0)
        self.external_offset = 0.0
        self.external_origin = float(tip_x)
        self.previous_force_error = None

    def set_architecture(self, arch, tip_x):
        """Switch architecture bumplessly: a new X position reference starts at the tip."""
        self.architecture = arch
        self.external_offset = 0.0
        self.external_origin = float(tip_x)
        self.force_integral = tuple(v * m for v, m in zip(self.force_integral, arch.force))
        self.position_integral = tuple(v * m for v, m in zip(self.position_integral,
                                                             arch.position_integral))

    def command(self, inputs, force_active=True):
        """Task velocity for this tick; ``force_active=False`` drops the force loop (approach)."""
        arch, g = self.architecture, self.gains
        s_force = arch.force if force_active else (0, 0)
        s_position = arch.position if force_active else (0, arch.position[1])   # X: approach
        force = inputs.force
        force_error = (inputs.desired_force - float(force[0]), -float(force[1]))
        force_rate = (inputs.desired_force_rate, 0.0)
        previous = self.previous_force_error
        delta_f = [0.0, 0.0]
        for i in (0, 1):
            if s_force[i]:
                derivative = 0.0 if not g.force_kd or previous is None else \
                    (force_error[i] - previous[i]) / inputs.dt
                delta_f[i] = force_rate[i] + g.force_kp * force_error[i] + \
                    g.force_ki * self.force_integral[i] + g.force_kd * derivative     # (4.7)
        (c00, c01), (c10, c11) = np.asarray(inputs.compliance).tolist()
        force_part = (c00 * delta_f[0] + c01 * delta_f[1],
                      c10 * delta_f[0] + c11 * delta_f[1])                        # (4.5)

        normal_reference = self.external_origin + self.external_offset if arch.external \
            else inputs.normal_reference
        position = inputs.position
        position_error = (normal_reference - float(position[0]),
                          inputs.desired_position - float(position[1]))
        feedforward = (0.0, inputs.desired_velocity)
        kp = (g.normal_kp, g.position_kp)
        ki = (0.0, g.position_ki)
        position_part = tuple(
            s_position[i] * (feedforward[i] + kp[i] * position_error[i] +
                             arch.position_integral[i] * ki[i] * self.position_integral[i])
            for i in (0, 1))                                                      # (4.8)
        self._pending = (tuple(m * e for m, e in zip(s_force, force_error)),
                         tuple(m * e for m, e in zip(arch.position_integral, position_error)),
                         force_part[0] if arch.external and force_active else 0.0,
                         force_error)
        return TaskCommand(np.array([force_part[0] + position_part[0],
                                     force_part[1] + position_part[1]]),
                           force_part, position_part, tuple(delta_f), force_error,
                           position_error)

    def commit(self, dt, integrate=True):
        """Advance the integrators by this tick's errors, unless a limit bound (anti-windup)."""
        force_increment, position_increment, external_rate, force_error = self._pending
        self.previous_force_error = force_error
        if not integrate:
            return
        self.force_integral = tuple(v + e * dt for v, e in zip(self.force_integral,
                                                               force_increment))
        self.position_integral = tuple(v + e * dt for v, e in zip(self.position_integral,
                                                                  position_increment))
        self.external_offset += external_rate * dt
