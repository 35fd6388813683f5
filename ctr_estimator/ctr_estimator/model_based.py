"""Model-based force: joint encoders + tube model + a wall identified online from the tracker.

In contact the force is fixed by the joints (encoders, no noise) through the tube's contact BVP
(Eq. 4.1-4.3) and the environment: wall position X_w and compliance c_e = 1/k_e. The tracker is
needed only to identify those slow parameters, and their information accumulates over the whole
contact, so the force error falls as 1/sqrt(samples) instead of staying at the one-sample bound
of the deflection methods.

Estimator (the choice the issue leaves open): an extended Kalman filter on theta = (X_w) with
k_e known, or theta = (F_0, k_e) with k_e identified, F_0 the force at the touch-down joints
(the wall is then X_w = X_0 - F_0 (1 / k_e + c_n0), X_0 and c_n0 the free tip's X and the
robot's compliance along the normal there). Without process noise by default (a still wall: the
filter is recursive least squares with a prior, and its covariance is the causal Cramer-Rao bound
of this model for a linear Gaussian measurement). Per tracker sample:

1. the model's tip pose p_m and compliance C at the joints the sample was true at (contact BVP
   at the current theta, one RK4 shot with tangents);
2. the innovation of the force along the known normal, nu = (g^T W r) / (g^T W g) with
   r = p - p_m, g = C u (u the base-frame wrench of 1 N of normal force) and W = R^-1: under
   the model the pose depends on theta only through the normal force, so nu is the sufficient
   statistic of the sample (variance 1 / g^T W g);
3. the update with dF/dX_w = -1 / (c_e + c_n), c_n = u^T C u the robot's own compliance along
   the normal (implicit function theorem on F = (X_tip - X_w) / c_e), or with k_e unknown
   dF/d(F_0, k_e) = ((1 / k_e + c_n0) / (c_e + c_n), (F - F_0) / (k_e^2 (c_e + c_n))). In
   (F_0, k_e) the force of a soft wall is F_0 + k_e dX (dX the free tip's travel since
   touch-down): linear, so the filter needs no trust region and its covariance stays the
   bound even from a guess 10x off (an EKF in (X_w, ln c_e) settled 7 sigma off in k_e); on a
   hard wall dF/dk_e vanishes and k_e stays at its prior, which the force does not need. The
   prior on k_e is wide (:data:`KE_SPREAD` times the guess) and k_e is kept above
   guess / :data:`KE_FLOOR` (a projection: early its posterior may cross zero);
4. the measurement is unilateral: z = max(F, 0) + noise (a wall pulls nothing, and a tip off the
   wall tells nothing about where the wall is). The update's gradient is linearised
   statistically over the prior (Stein's lemma): P(F > 0) dF/dtheta, with P(F > 0) from the gap
   X_tip - X_w and X_w's variance. Deep in contact this is the plain EKF; with the model's tip
   off the wall by many sigma the sample moves nothing, and the covariance does not shrink on
   samples that carry no information about X_w (an EKF with the bilateral gradient there
   claimed a 50 uN sigma after a lift-off on a hard wall while its force was 400 uN off);
5. the residual tests of :mod:`ctr_estimator.residual_test` (an outlier gate, and a mismatch
   flag on the window's mean innovation and mean NIS, and with k_e known on the score of a
   force scale: a moving, tilted or rough wall, a wrong EI or precurvature). With k_e
   identified a force scale is, on a soft wall, a k_e the filter identifies: not tested.

Every tick the force is the model's at the current joints (no tracker latency), with variance
dF/dtheta P dF/dtheta^T (the bilateral gradient: off the wall that is the force the wall would
need, a conservative sigma). Optionally a free-space tare (:mod:`ctr_estimator.tare`) first
learns the tracked pose's zero-force offset. Before contact the wall is unknown: the estimate
is the known-normal innovation about the free tip, and
:class:`~ctr_estimator.touchdown.Touchdown` decides when the wall is touched; the sample that
completes it initialises X_w (or F_0).
The estimator never reads the plant's environment.
"""
import math
from collections import deque

import numpy as np

from ctr_sim.robot import KE_RANGE, Robot, base_to_world
from ctr_sim.rod import DEFAULT_STEPS
from ctr_sim.validate import InputError, number

from .bounds import noise_information, normal_row
from .continuum import ContinuumInverse
from .residual_test import ResidualTest
from .tare import FreeSpaceTare, learning_estimate
from .touchdown import Touchdown
from .wrench import WrenchEstimate

#: Tip accuracy of the model itself (m): the contact BVP on the estimator's grid against the
#: hardware's (ctr_sim.plant.PLANT_STEPS) differs by up to ~2.5e-8 m; the filter adds it to
#: the tracker noise so that a nearly noise-free tracker does not make it over-confident.
MODEL_RESOLUTION = 3e-8
#: Beyond sqrt(DEEP_CONTACT) standard deviations into the wall, P(contact) is 1 in floating point.
DEEP_CONTACT = 80.0
#: Prior standard deviation of an identified k_e, as a multiple of its guess: a guess 10x too
#: soft is then 0.9 sigma from the truth, one 10x too stiff 0.09 sigma.
KE_SPREAD = 10.0
#: The model's wall never softer than the guess / this: early, with little travel since
#: touch-down, k_e's posterior is wide and may even be negative, and a wall that soft would
#: need an indentation of centimetres for the touch-down force.
KE_FLOOR = 30.0


def contact_probability(gap: float, variance: float) -> float:
    """P(gap > 0) for gap ~ N(``gap``, ``variance``): the chance the tip is on the wall."""
    if gap > 0.0 and gap * gap > DEEP_CONTACT * variance:
        return 1.0                              # the usual case, without the erf
    if not variance > 0.0:
        return 1.0 if gap > 0.0 else 0.0
    return 0.5 * (1.0 + math.erf(gap / math.sqrt(2.0 * variance)))


class ModelBasedEstimator:
    """The ``model`` estimator (see the module docstring).

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
        The tube model (not necessarily the plant's).
    ke : float
        Wall stiffness, N/m: known (``ke_known``) or the initial guess.
    ke_known : bool
    noise : (float, float or None)
        Tracker noise (position m, angle rad or None for a position-only tracker).
    contact_threshold, touchdown_confidence : float
        Of the touch-down test.
    sample_rate : float
        Tracker samples per second (for the mismatch window).
    mismatch_window : float
        Length of the NIS window, s.
    ke_spread : float
        Prior standard deviation of an identified k_e as a multiple of ``ke``.
    wall_drift : float
        Random-walk standard deviation of X_w per sample, m (0: a still wall).
    tare : float
        Free-space tare before contact, s of tracker samples (0: none; see
        :mod:`ctr_estimator.tare`).
    force_tolerance : float
        Declared relative error of the model's force (e.g. 0.02 for a tube whose EI is known to
        2 %), added to sigma in quadrature as ``force_tolerance x force``. The tracker cannot
        reveal such a scale error quickly (at 1 um, 2 % takes ~2 s of contact to tell apart from
        k_e), so only a declared tolerance makes sigma cover it; the bound stays the noise's.
    steps : int
        RK4 steps over the tube of the model's contact BVP.
    """

    method = "model"

    def __init__(self, tube, *, ke: float, ke_known: bool = True, noise=(0.0, 0.0),
                 contact_threshold: float = 2e-5, touchdown_confidence: float = 3.0,
                 sample_rate: float = 1000.0, mismatch_window: float = 0.25,
                 ke_spread: float = KE_SPREAD, wall_drift: float = 0.0,
                 tare: float = 0.0, force_tolerance: float = 0.0,
                 steps: int = DEFAULT_STEPS):
        ke = number(ke, "ke", *KE_RANGE, unit="N/m")
        self.tube = tube
        self.robot = Robot(tube, steps=steps)
        self.continuum = ContinuumInverse(tube, steps=steps)
        self.ke_known = bool(ke_known)
        self.initial_compliance = 1.0 / ke
        sigma, angle_sigma = float(noise[0]), noise[1]
        self.position_only = angle_sigma is None
        self.dof = 2 if self.position_only else 3
        effective = math.hypot(sigma, MODEL_RESOLUTION)
        effective_angle = None if angle_sigma is None else \
            math.hypot(float(angle_sigma), MODEL_RESOLUTION / tube.length)
        self.information = noise_information(effective, effective_angle, tube.length)
        self.touchdown = Touchdown(contact_threshold, touchdown_confidence)
        self.window_samples = int(round(mismatch_window * sample_rate))
        self.tare = FreeSpaceTare.over(tare, sample_rate, self.position_only)
        self.ke_spread = number(ke_spread, "ke_spread", 0.0, low_open=True)
        self.wall_drift = number(wall_drift, "wall_drift", 0.0, unit="m")
        self.force_tolerance = number(force_tolerance, "force_tolerance", 0.0, 0.5)
        self.reset()

    def reset(self):
        """Forget the wall (a new run)."""
        self.theta = None           # the model's wall (X_w, c_e)
        self.state = None           # the filter's: (X_w) or (F_0, k_e)
        self.covariance = None      # of the state
        self._anchor = None         # (X_0, c_n0, least k_e) at touch-down, k_e identified
        self.touchdown.reset()
        self.tare.reset()
        self.residuals = ResidualTest(self.window_samples, self.dof)
        self.samples = 0
        self._warm = {}
        self._free = {}
        self._last_innovation = (0.0, 0.0)
        self._shared = None
        # the touch-down window's samples: (free tip X, measured force, its variance)
        self._approach = deque(maxlen=self.touchdown.max_window)

    @property
    def started(self) -> bool:
        return self.theta is not None

    @property
    def mismatch(self) -> bool:
        """The residual test says the model does not explain the tracker's samples."""
        return self.residuals.mismatch

    # -- the model -------------------------------------------------------------------------------
    def _free_state(self, q3):
        entry = self._free.get(q3)
        if entry is None:
            tip = self.continuum.unloaded_tip(q3)
            entry = (tip, self.continuum.compliance_at(q3, np.zeros(3), 0.0))
            if len(self._free) > 64:
                self._free.clear()
            self._free[q3] = entry
        return entry

    def _predict(self, joints, key):
        """(signed normal force, model tip pose in base frame, compliance, contact or None)."""
        q1, q2, q3 = (float(v) for v in joints)
        if self.theta is None:
            tip, compliance = self._free_state(q3)
            return 0.0, tip, compliance, None
        wall_x, compliance_e = self.theta
        contact = self.robot.solve_contact(q1, q2, q3, wall_x, 1.0 / compliance_e,
                                           warm_start=self._warm.get(key))
        if not contact.converged:
            raise _ModelFailure("the model's contact BVP did not converge")
        self._warm[key] = contact
        if contact.in_contact:
            compliance = self.continuum.compliance_at(q3, contact.wrench_base,
                                                      contact.base_moment)
            return contact.force, np.array(contact.tip_base), compliance, contact
        tip, compliance = self._free_state(q3)
        # a bilateral linear model off the wall keeps the filter's gradient alive
        normal = normal_row(q2)
        free_x = base_to_world(q1, q2, tip[0], tip[1])[0]
        signed = (free_x - wall_x) / (compliance_e + normal @ compliance @ normal)
        return signed, tip, compliance, contact

    def _gradient(self, force, compliance, q2, total=None):
        """dF/d(state) at the model's wall: dF/dX_w, or dF/d(F_0, k_e) with k_e unknown
        (``total`` = c_e + c_n when the caller has it)."""
        if total is None:
            normal = normal_row(q2)
            total = self.theta[1] + float(normal @ compliance @ normal)
        if self.ke_known:
            return np.array([-1.0 / total])
        stiffness = 1.0 / self.theta[1]
        return np.array([(self.theta[1] + self._anchor[1]) / total,
                         (force - self.state[0]) / (stiffness * stiffness * total)])

    def _measurement(self, force, compliance, q2):
        """The predicted unilateral force max(F, 0) and its gradient in the state.

        Statistically linearised (Stein's lemma: E d max(F, 0)/dtheta = P(F > 0) dF/dtheta),
        P(F > 0) from the gap X_tip - X_w = F (c_e + c_n) with X_w's variance given k_e (a
        wrong k_e scales the force, it cannot take the tip off the wall).
        """
        normal = normal_row(q2)
        total = self.theta[1] + float(normal @ compliance @ normal)
        if self.ke_known:
            wall_variance = float(self.covariance[0, 0])
        else:
            conditional = float(self.covariance[0, 0]) - \
                float(self.covariance[0, 1]) ** 2 / float(self.covariance[1, 1])
            wall_variance = (self.theta[1] + self._anchor[1]) ** 2 * conditional
        touching = contact_probability(force * total, wall_variance)
        return max(force, 0.0), touching * self._gradient(force, compliance, q2, total)

    def _wall(self, state):
        """The model's wall (X_w, c_e) of a filter state."""
        if self.ke_known:
            return np.array([state[0], self.initial_compliance])
        stiffness = float(np.clip(state[1], max(KE_RANGE[0], self._anchor[2]), KE_RANGE[1]))
        origin, robot_compliance, _ = self._anchor
        return np.array([origin - state[0] * (1.0 / stiffness + robot_compliance),
                         1.0 / stiffness])

    # -- one tick --------------------------------------------------------------------------------
    def observe(self, joints, paired_joints, tip_pose_base, fresh: bool = True,
                warm_start=None) -> WrenchEstimate:
        """The estimate at ``joints`` (encoders now) given the tracked pose of ``paired_joints``."""
        joints = np.asarray(joints, dtype=float)
        paired = np.asarray(paired_joints, dtype=float)
        pose = np.asarray(tip_pose_base, dtype=float)
        try:
            self._shared = None
            usable = fresh and np.all(np.isfinite(pose[:2]))
            if self.tare.learning:
                if usable:
                    self.tare.add(pose - self._free_state(float(paired[2]))[0])
                return self._taring(joints, pose)
            if self.tare.samples:
                pose = self.tare.apply(pose)
            if usable:
                self._sample(paired, pose)
                if not np.array_equal(joints, paired):
                    self._shared = None
            return self._estimate(joints, pose)
        except (_ModelFailure, InputError, np.linalg.LinAlgError) as err:
            return WrenchEstimate(np.full(3, np.nan), np.full((3, 3), np.nan),
                                  np.full(3, np.nan), False, f"model: {err}", self.method)

    def _sample(self, paired, pose):
        force, model_tip, compliance, contact = self._predict(paired, "paired")
        if self.started:
            # the same joints now (no latency): the estimate reuses this solve, moved to the
            # updated theta to first order (theta moves by ~1e-9 m per sample)
            self._shared = (force, compliance, contact, self.state.copy())
        return self._update(paired, pose, force, model_tip, compliance)

    def _update(self, paired, pose, force, model_tip, compliance):
        residual = pose - model_tip
        if self.position_only or not math.isfinite(residual[2]):
            residual[2] = 0.0
        direction = compliance @ normal_row(paired[1])
        information = float(direction @ (self.information * direction))
        innovation = float(direction @ (self.information * residual)) / information
        unexplained = max(float(residual @ (self.information * residual))
                          - innovation ** 2 * information, 0.0)
        variance = 1.0 / information
        measured = max(force, 0.0) + innovation      # the model tip is free when force <= 0
        self._last_innovation = (measured, math.sqrt(variance))
        if not self.started:
            tip = self._free_state(float(paired[2]))[0]
            self._approach.append((base_to_world(paired[0], paired[1], tip[0], tip[1])[0],
                                   measured, variance))
            if self.touchdown.update(measured, math.sqrt(variance)):
                self._start(paired, compliance, measured, math.sqrt(variance))
            return
        if self.wall_drift > 0.0:       # X_w's random walk, as F_0's with k_e unknown
            scale = 1.0 if self.ke_known else self.theta[1] + self._anchor[1]
            self.covariance[0, 0] += (self.wall_drift / scale) ** 2
        mean, gradient = self._measurement(force, compliance, paired[1])
        spread_vector = self.covariance @ gradient
        spread = float(gradient @ spread_vector) + variance
        surprise = measured - mean
        # d(surprise)/d(force scale): the scale's force less what theta has absorbed of it;
        # with k_e unknown a scale is (on a soft wall) a c_e the filter identifies: no test
        scale_sensitivity = mean - float(gradient @ self._scale_absorbed) \
            if self.ke_known else 0.0
        if not self.residuals.add(surprise / math.sqrt(spread),
                                  surprise ** 2 / spread + unexplained,
                                  scale_sensitivity / math.sqrt(spread)):
            return                  # an outlier
        gain = spread_vector / spread
        self._apply(gain, surprise, spread)
        if self.ke_known:
            self._scale_absorbed = self._scale_absorbed + gain * scale_sensitivity

    def _apply(self, gain, surprise, spread):
        """The Kalman update of the state and its covariance with this gain."""
        self.state = self.state + gain * surprise
        if not self.ke_known and self.state[1] < self._anchor[2]:
            self.state[1] = self._anchor[2]     # projected back: the model is the state's
        self.theta = self._wall(self.state)
        self.covariance = self.covariance - np.outer(gain, gain) * spread
        self.samples += 1

    def _start(self, paired, compliance, force, sigma):
        """X_w from the touch-down sample: the free tip's X minus the travel its force needs.

        The sample that completed the touch-down, not the window's mean: on a hard wall the
        force rises within the window, and the mean would start X_w microns off with a prior
        that claims a tenth of a micron. With k_e unknown the state is (F_0, k_e): the
        sample's force and the guess, independent.
        """
        q1, q2, q3 = paired
        tip, _ = self._free_state(q3)
        normal = normal_row(q2)
        robot_compliance = float(normal @ compliance @ normal)
        free_x = base_to_world(q1, q2, tip[0], tip[1])[0]
        sigma = max(sigma, 1e-9)
        if self.ke_known:
            total = self.initial_compliance + robot_compliance
            self.state = np.array([free_x - total * force])
            self.covariance = np.array([[(total * sigma) ** 2]])
        else:
            guess = 1.0 / self.initial_compliance
            self._anchor = (free_x, robot_compliance, guess / KE_FLOOR)
            self.state = np.array([force, guess])
            self.covariance = np.diag([sigma ** 2, (self.ke_spread * guess) ** 2])
        self.theta = self._wall(self.state)
        # d state / d(force scale) of the filter so far, for the residual test's scale score
        self._scale_absorbed = np.zeros(len(self.state))
        self._replay(compliance, q2, free_x)

    def _replay(self, compliance, q2, free_x):
        """The touch-down window's earlier samples through the update, their force from the
        linear spring model about the touch-down sample (the joints moved, the model's
        compliance did not, over the window's ~64 ms): a noisy tracker's single sample
        starts the wall ~1 mN off at 10 um, the window's samples in contact bring it to a
        few hundred uN, and those before contact weigh little (the unilateral update). The
        window's selection (its mean crossed the threshold) is an uncertainty of the initial
        force of z window sigmas, added."""
        samples = list(self._approach)[:-1]
        self._approach.clear()
        for travel_x, measured, variance in samples:
            if self.ke_known:
                total = self.theta[1] + float(normal_row(q2) @ compliance @ normal_row(q2))
                force = (travel_x - self.theta[0]) / total
            else:
                force = self.state[0] + (travel_x - free_x) / (self.theta[1] + self._anchor[1])
            mean, gradient = self._measurement(force, compliance, q2)
            spread_vector = self.covariance @ gradient
            spread = float(gradient @ spread_vector) + variance
            if (measured - mean) ** 2 / spread <= self.residuals.gate:     # not an outlier
                self._apply(spread_vector / spread, measured - mean, spread)
        # the window was chosen by its mean crossing the threshold by z of its sigmas: its
        # noise is biased up by up to that much, an uncertainty of the initial force
        selection = self.touchdown.confidence * self.touchdown.mean_sigma
        scale = 1.0 / abs(float(self._gradient(0.0, compliance, q2)[0]))
        self.covariance[0, 0] += (selection * scale) ** 2

    def _taring(self, joints, pose):
        """While the tare learns: no force known yet (sigma unbounded, the controller holds)."""
        tip, compliance = self._free_state(float(joints[2]))
        return learning_estimate(self.method, np.linalg.inv(compliance), pose - tip)

    def _estimate(self, joints, pose):
        normal = normal_row(joints[1])
        if not self.started:
            force, sigma = self._last_innovation
            bound = sigma
            _, compliance = self._free_state(float(joints[2]))
            tip_world, wall = None, None
        else:
            before = None
            if self._shared is not None:
                force, compliance, contact, before = self._shared
            else:
                force, _, compliance, contact = self._predict(joints, "now")
            total = self.theta[1] + float(normal @ compliance @ normal)
            gradient = self._gradient(force, compliance, joints[1], total)
            if before is not None:
                force += float(gradient @ (self.state - before))
                if not self.ke_known:       # the k_e gradient depends on the force
                    gradient = self._gradient(force, compliance, joints[1], total)
            sigma = math.sqrt(max(float(gradient @ self.covariance @ gradient), 0.0))
            force = max(force, 0.0)
            bound, sigma = sigma, math.hypot(sigma, self.force_tolerance * force)
            tip_base = self._free_state(float(joints[2]))[0] if contact is None or \
                not contact.in_contact else np.array(contact.tip_base)
            tip_world = np.array(base_to_world(joints[0], joints[1], *tip_base))
            wall = (float(self.theta[0]), float(self.theta[1]))
        stiffness = np.linalg.inv(compliance)
        unloaded = self._free_state(float(joints[2]))[0]
        estimate = WrenchEstimate(
            force * normal, stiffness, pose - unloaded, True,
            "model: " + ("wall identified" if self.started else "free, known-normal innovation"),
            self.method, covariance=sigma ** 2 * np.outer(normal, normal), normal_sigma=sigma,
            bound=bound, mismatch=self.mismatch, tip_world=tip_world, wall=wall)
        return estimate


class _ModelFailure(RuntimeError):
    """The model's own solve failed this tick (reported as an invalid estimate)."""
