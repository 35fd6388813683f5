"""Safety limits a surgeon expects of a membrane peel (Ch. 4.1): force ceiling, tip speed, joints.

Each limit takes the task velocity of :mod:`ctr_controller.laws` (or the joint setpoint) and
returns the limited value and whether it bound, so the controller can freeze its integrators
(anti-windup) and report which limit is active. Order in the controller: tip speed, then force
ceiling (which never commands a force increase past the ceiling and, when the estimate is
already above it, backs off at the tip speed limit), then joint limits.

The ceiling acts on the estimate, so it holds for the true force only as far as the estimate
reads it. :func:`check_estimator` measures that before a run, as a bench calibration would:
the true tube (the rod model, Eq. 2.10) is pushed at its tip by the wall with true normal forces
at and past the ceiling, over the joint limits, and the estimator reads the tip poses. The
ceiling on the estimate is then lowered to the smallest estimate of a true force at the ceiling
(:attr:`SafetyLimits.estimate_ceiling`), and by what a low-pass on the estimate lags a force
rising at k_e times the tip-speed limit; an estimator that reads less than half of the ceiling
there is refused: it is no force sensor for that tube (or its filter is too slow for the wall).
"""
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ctr_sim.rod import load_limits, solve_rod
from ctr_sim.validate import InputError

from .kinematics import world_force
from .laws import weighted_pseudo_inverse

FORCE_CEILING = 7.5e-3      # N, membrane-peeling limit [34]
TIP_SPEED = 500e-6          # m/s, top of the 100-500 um/s peeling range [36]
#: Highest ceiling accepted with ``safety.above_retinal_limit: true`` (bench tests on phantoms),
#: N: a typo such as 7.5e3 is refused even then.
RETINAL_LIMIT_OPT_IN_MAX = 0.1
#: True normal forces of the estimator check, in multiples of the ceiling: where the ceiling
#: must bind, and past it (the estimate must not fall back under the ceiling as the force grows).
CHECK_FORCES = (1.0, 1.5)
#: Shaft angles of the check across the q2 limits (with the initial one).
CHECK_ANGLES = 3
#: An estimator that reads a true force at the ceiling as less than this share of it is refused.
MIN_VALIDATED_SHARE = 0.5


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
    estimate_ceiling : float or None
        The ceiling applied to the estimate, N: ``force_ceiling`` lowered by the estimator's
        validated under-read (:func:`check_estimator`) and its low-pass lag
        (:func:`filter_lag`); None: ``force_ceiling``.
    wall_friction : float
        The wall's Coulomb friction coefficient that the ceiling's force prediction allows for
        (:func:`wall_force_gains`): a scenario's ``environment.friction``, as the estimator
        check takes it.
    """

    force_ceiling: float = FORCE_CEILING
    tip_speed: float = TIP_SPEED
    estimate_ceiling: float | None = None
    wall_friction: float = 0.0

    def __post_init__(self):
        for name in ("force_ceiling", "tip_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"safety.{name}: expected a finite number > 0, got {value!r}")
        if not (math.isfinite(self.wall_friction) and self.wall_friction >= 0.0):
            raise InputError(f"wall_friction: expected a finite number >= 0, got "
                             f"{self.wall_friction!r}")
        if self.estimate_ceiling is not None and \
                not 0.0 < self.estimate_ceiling <= self.force_ceiling:
            raise InputError(f"estimate_ceiling: expected a force in (0, force_ceiling = "
                             f"{self.force_ceiling!r}] N, got {self.estimate_ceiling!r}")

    @property
    def estimate_limit(self) -> float:
        """The ceiling on the estimated normal force, N."""
        return self.force_ceiling if self.estimate_ceiling is None else self.estimate_ceiling


def limit_tip_speed(velocity, limit):
    """Scale the task velocity (m/s) down to ``limit`` keeping its direction."""
    speed = math.hypot(velocity[0], velocity[1])
    if speed <= limit:
        return velocity, False
    return velocity * (limit / speed), True


def wall_force_gains(compliance, friction=0.0, stuck=False):
    """Normal force on the wall per free-tip motion, N/m along world (X, Y), on each wall the
    tip can be on.

    ``compliance`` is K_r^-1 of Eq. (4.6), world X-Y (2 x 2, the wall's 1/k_e in XX). On a
    frictionless wall the tip slides and the force grows by u_X / (K_r^-1)_XX. Coulomb
    friction ``friction`` (mu) makes a slide carry F_t = +-mu F_n, so the force grows by u_X /
    ((K_r^-1)_XX -+ mu (K_r^-1)_XY); where that is not positive the slide locks. A tip that
    touched the wall may stick where it is (``stuck``; ctr_sim.wall): both components of the
    force then answer the motion, (K_r^-1)^-1 u, and the normal one gains more per X motion (the
    Schur complement: several times more where the tube's cross-compliance is large) and answers
    the tangential motion too. Returns the gains (g_X, g_Y) of those walls.
    """
    (xx, xy), (yx, yy) = np.asarray(compliance, dtype=float).tolist()
    gains = [(1.0 / xx, 0.0)]
    if friction > 0.0:
        sliding = xx - friction * abs(xy)
        if sliding > 0.0:
            gains.append((1.0 / sliding, 0.0))
        determinant = xx * yy - xy * yx
        if stuck and yy > 0.0 and determinant > 0.0:
            gains.append((yy / determinant, -xy / determinant))
    return gains


def commanded_force(force, velocity, gains, dt, pending=(0.0, 0.0)):
    """Normal force the contact model predicts once the joints reach the new setpoint, N.

    f + g . (pending + dt u) on the worst of the walls :func:`wall_force_gains` gives, where
    ``pending`` is the free-tip (X, Y) motion still owed by the servos to the previous setpoint
    (servo lag, tracker latency).
    """
    motion_x, motion_y = pending[0] + dt * velocity[0], pending[1] + dt * velocity[1]
    return force + max(g_x * motion_x + g_y * motion_y for g_x, g_y in gains)


def limit_force(velocity, force, gains, ceiling, dt, pending=(0.0, 0.0), speed_limit=math.inf):
    """Cap the X velocity so that the commanded force (:func:`commanded_force`) stays <=
    ``ceiling`` (N) on every wall of ``gains`` (:func:`wall_force_gains`).

    When the estimate is already above the ceiling the cap is negative: the tip backs off, at
    most at ``speed_limit`` (a jump away from the tissue is no safer than one into it), and the
    tangential motion gives way so that the speed stays within the limit. The cap counts the
    tangential motion as asked where it pushes the force up and as none where it eases it, so
    it holds for any tangential motion between none and the one asked. Returns (velocity,
    bound, commanded force).
    """
    tangential = velocity[1]
    cap = max(min(((ceiling - force) - g_x * pending[0] - g_y * pending[1] -
                   max(g_y * dt * tangential, 0.0)) / (g_x * dt) for g_x, g_y in gains),
              -speed_limit)
    if velocity[0] <= cap:
        return velocity, False, commanded_force(force, velocity, gains, dt, pending)
    room = math.sqrt(max(speed_limit**2 - cap**2, 0.0)) if math.isfinite(speed_limit) \
        else abs(tangential)
    limited = np.array([cap, math.copysign(min(abs(tangential), room), tangential)])
    return limited, True, commanded_force(force, limited, gains, dt, pending)


def keep_partial_move(jacobian, start, moved, force, gains, ceiling, dt, pending=(0.0, 0.0)):
    """``moved``, the setpoint :func:`increment_within_limits` gave, or ``start`` (no move)
    where the free-tip motion ``jacobian`` (2 x 3) gives it would take the commanded force
    (:func:`commanded_force` on ``gains``) past ``ceiling`` and past what no move gives.

    With too few free joints left to solve again, the joints stopped at a limit keep their
    share of a motion that the others no longer make, and that share alone can move the tip
    into the wall. Returns (setpoint, its commanded force).
    """
    motion = (jacobian @ (moved - start) / dt).tolist()
    partial = commanded_force(force, motion, gains, dt, pending)
    still = commanded_force(force, (0.0, 0.0), gains, dt, pending)
    return (moved, partial) if partial <= max(ceiling, still) else (start.copy(), still)


def clip_joints(setpoint, limits, names=("q1", "q2", "q3")):
    """Clip a joint setpoint to ``limits`` (3x2); returns (setpoint, names of bound joints)."""
    clipped = np.minimum(np.maximum(setpoint, limits[:, 0]), limits[:, 1])
    bound = [f"joint_{name}" for name, a, b in zip(names, setpoint.tolist(), clipped.tolist())
             if a != b]
    return clipped, bound


def increment_within_limits(jacobian, velocity, dt, setpoint, columns, weights, limits,
                            max_condition):
    """Eq. (4.11) inside the joint limits: ``setpoint`` moved by the weighted pseudo-inverse of
    ``jacobian`` (2 x 3) over the joints ``columns`` (their ``weights``) for the task
    ``velocity`` over ``dt``. A joint that would pass a limit stops at it and the other joints
    are solved again for the rest of the motion: clipping it alone would leave them their share
    of a motion that needed it (a redundant robot whose tube retracted at its shortest length
    pushed its shaft on into the wall, to 1.09 N on a 5.9 mN ceiling). With fewer joints left
    than task directions, or a singular rest, the free ones stay where they are, and the
    stopped ones keep their share (:func:`keep_partial_move` checks it against the ceiling).

    Returns (setpoint, names of the bound joints, condition number of the first solve: the
    caller holds when it is ``max_condition`` or more).
    """
    columns, weights = list(columns), list(weights)
    base, bound, first = setpoint, [], None
    while True:
        inverse, condition = weighted_pseudo_inverse(
            [[row[i] for i in columns] for row in jacobian.tolist()], weights)
        first = condition if first is None else first
        if not condition < max_condition:
            return base, bound, first
        moved = base.copy()
        moved[columns] += inverse @ velocity * dt
        limited, names = clip_joints(moved, limits)
        stopped = [i for i in columns if limited[i] != moved[i]]
        bound += [name for name in names if name not in bound]
        if not stopped:
            return limited, bound, first
        base = base.copy()
        for i in stopped:
            velocity = velocity - jacobian[:, i] * ((limited[i] - base[i]) / dt)
            base[i] = limited[i]
        weights = [w for i, w in zip(columns, weights) if i not in stopped]
        columns = [i for i in columns if i not in stopped]
        if len(columns) < len(velocity):
            return base, bound, first


@dataclass(frozen=True)
class EstimatorCheck:
    """What :func:`check_estimator` found (forces in N).

    ceiling : float
        The force ceiling checked.
    validated_ceiling : float
        The smallest estimated normal force of a true one at or past the ceiling over the
        samples (at most ``ceiling``): a ceiling on the estimate there keeps the true force
        under ``ceiling`` wherever the samples reach.
    worst : dict or None
        q2 (rad), q3 (m), true and estimated normal force of the sample that set it.
    samples : int
        Samples with a valid estimate (an invalid one makes the controller hold: safe).
    """

    ceiling: float
    validated_ceiling: float
    worst: dict | None
    samples: int

    @property
    def under_read(self) -> float:
        """How much the estimate reads below a true force at the ceiling, a share of it."""
        return 1.0 - self.validated_ceiling / self.ceiling


def check_angles(q2_limits, q2_initial):
    """The shaft angles of the check: :data:`CHECK_ANGLES` across the limits and the start."""
    return sorted({*np.linspace(q2_limits[0], q2_limits[1], CHECK_ANGLES).tolist(),
                   float(q2_initial)})


def _wall_loads(q2_values, ceiling, friction, normal_angle):
    """(q2, true normal force, base-frame tip force) of the check's wall pushes."""
    loads = []
    normal = np.array([-math.cos(normal_angle), -math.sin(normal_angle)])   # on the tube
    along = np.array([-normal[1], normal[0]])
    for q2 in q2_values:
        c, s = math.cos(q2), math.sin(q2)
        for share in CHECK_FORCES:
            force = share * ceiling
            # the reading is linear in the tangential load to first order: its two extremes
            for slide in sorted({-friction, friction}):
                world = force * (normal + slide * along)
                loads.append((q2, force, (c * world[0] + s * world[1],
                                          -s * world[0] + c * world[1])))
    return loads


def check_estimator(estimator, tube, q2_values, q3_values, ceiling, friction=0.0,
                    normal_angle=0.0) -> EstimatorCheck:
    """How low ``estimator`` reads true normal forces at and past ``ceiling`` on ``tube``.

    At every exposed length of ``q3_values`` and shaft angle of ``q2_values``, the rod model of
    ``tube`` (the real instrument: a scenario's plant) takes a tip force from a wall tilted by
    ``normal_angle``: :data:`CHECK_FORCES` times the ceiling along its normal, with Coulomb
    friction ``friction`` times that along it either way. ``estimator``
    (:class:`ctr_estimator.estimator.ForceEstimator`) reads the tip pose, and its world-X
    normal force (what the controller's ceiling acts on) is compared with the true one.
    """
    loads = _wall_loads(q2_values, ceiling, friction, normal_angle)
    lowest, worst, samples = ceiling, None, 0
    for q3 in q3_values:
        exposed = tube.exposed(float(q3))
        inside = [load for load in loads if math.hypot(*load[2]) <= load_limits(exposed)[0]]
        if not inside:
            continue
        forces = np.array([load[2] for load in inside])
        rod = solve_rod(exposed, forces[:, 0], forces[:, 1], 0.0)
        for (q2, force, _), tip, converged in zip(inside, rod.tip, rod.converged):
            estimate = estimator.estimate(tip, float(q3), q2=q2)
            if not (converged and estimate.valid):
                continue
            samples += 1
            read = -float(world_force(q2, estimate.wrench)[0])
            if read < lowest:
                lowest = read
                worst = {"q2": float(q2), "q3": float(q3), "force": force, "estimate": read}
    return EstimatorCheck(ceiling, lowest, worst, samples)


def filter_lag(bandwidth, ke: float, tip_speed: float) -> float:
    """How far (N) a first-order low-pass of ``bandwidth`` Hz on the estimate lags a force that
    rises at k_e times the tip-speed limit: rate x time constant 1 / (2 pi f); 0 unfiltered."""
    return 0.0 if bandwidth is None else ke * tip_speed / (2.0 * math.pi * bandwidth)


def validated_limits(limits: SafetyLimits, check: EstimatorCheck, what: str, lag=0.0,
                     bandwidth=None) -> SafetyLimits:
    """``limits`` with the ceiling on the estimate at ``check.validated_ceiling`` less the
    estimate's filter ``lag`` (N, :func:`filter_lag` of ``bandwidth``); InputError naming
    ``what`` (the estimator), or ``estimator.bandwidth`` when the lag is what takes it, when
    that is under :data:`MIN_VALIDATED_SHARE` of the ceiling."""
    lowest = MIN_VALIDATED_SHARE * check.ceiling
    if check.validated_ceiling < lowest:
        worst = check.worst
        raise InputError(
            f"{what}: reads a true normal force of {worst['force']:.4g} N (at or past the "
            f"{check.ceiling:.4g} N ceiling) as {worst['estimate']:.4g} N at q2 = "
            f"{worst['q2']:.4g} rad, q3 = {worst['q3']:.6g} m (checked against the rod model "
            f"of the plant's tube over the joint limits); expected at least "
            f"{MIN_VALIDATED_SHARE:g} x the ceiling: not a force sensor for this tube (more "
            f"prb.dof or another method)")
    if check.validated_ceiling - lag < lowest:
        needed = bandwidth * lag / (check.validated_ceiling - lowest)
        raise InputError(
            f"estimator.bandwidth: a {bandwidth:.4g} Hz low-pass lags a force rising at k_e x "
            f"safety.tip_speed by {lag:.4g} N, more than the {check.ceiling:.4g} N ceiling "
            f"allows; expected >= {needed:.4g} Hz or null (unfiltered)")
    if check.validated_ceiling - lag >= check.ceiling:
        return limits
    return dataclasses.replace(limits, estimate_ceiling=check.validated_ceiling - lag)


class GuardChannel:
    """A second reading of the normal force for the ceiling, independent of the controller's
    estimator: a deflection estimator (:class:`ctr_estimator.estimator.ForceEstimator`) of
    the tracked tip, checked by :func:`check_estimator`, at its lower confidence bound.

    The controller's ceiling binds on whichever channel is nearer its own validated ceiling,
    so an estimator whose model is not the world's (e.g. the model-based one on a tilted wall,
    or on a tip stuck by friction) cannot push the true force past the ceiling while the tip's
    deflection shows it. A noisy reading (a noisy tracker seen through the stiff directions of
    the tube) counts too: its lower bound is low, not wrong. Its noise fakes a force over the
    ceiling on at most a share Phi(-confidence) of the samples, and such a false alarm costs
    at most one tick of back-off at the tip-speed limit.

    Parameters
    ----------
    estimator : ForceEstimator
    limit : float
        Its validated ceiling (:attr:`EstimatorCheck.validated_ceiling`), N.
    confidence : float
        z of the lower confidence bound.
    """

    def __init__(self, estimator, limit: float, confidence: float):
        self.estimator = estimator
        self.limit = float(limit)
        self.confidence = float(confidence)

    def margin(self, tip_base, q3: float, q2: float) -> float:
        """How far (N) the lower confidence bound of this channel's reading is under its
        ceiling; inf when it has no valid reading."""
        estimate = self.estimator.estimate(tip_base, q3, q2=q2)
        if not estimate.valid:
            return math.inf
        sigma = estimate.normal_force_sigma(q2)
        lower = -float(world_force(q2, estimate.wrench)[0]) - self.confidence * sigma
        return self.limit - lower if math.isfinite(lower) else math.inf
