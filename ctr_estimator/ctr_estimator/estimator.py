"""Intrinsic force sensing: the tip wrench from the measured tip pose (Ch. 3).

:class:`ForceEstimator` is what the estimator node and the controller call every tick. It takes
the tracked tip pose in the tube base frame and the exposed length q3, subtracts the unloaded tip
pose of that exposed length (the tip deflection a tracker sees) and returns the wrench and the
Cartesian stiffness at this deflection. What depends on q3 only is built per length cell.

Methods
-------
``proposed``   Eq. (3.6)-(3.14) with the tuning variable eta (default 0.5).
``constant``   Eq. (3.1), the classical constant Cartesian stiffness.
``prb_statics`` the PRB statics solved exactly for the deflection (Newton; see ``stiffness``).
``continuum``  Newton on the wrench of the rod BVP itself, warm-started (``continuum``); its
               stiffness is the inverse of the exact tip compliance.
``known_normal`` a frictionless plate with a known normal (world X): one unknown, the normal
               force F, by weighted least squares on dp = K^-1 u F (u the wrench of a unit
               normal force in the base frame); needs q2. Its one-sample Cramer-Rao bound is the
               smallest of the deflection methods (:mod:`ctr_estimator.bounds`).

Every estimate carries the covariance of its wrench from the tracker noise model (``noise``):
the linearised covariance of the weighted least-squares fit, which for these unbiased linear
fits is also the one-sample Cramer-Rao bound of the method's own model. The stateful per-tick
entry point :meth:`ForceEstimator.observe` adds an optional force bandwidth (a first-order
low-pass on the wrench), the same call the model-based estimator answers.
"""
import math

import numpy as np

from ctr_sim.rod import DEFAULT_STEPS
from ctr_sim.validate import InputError, choice, number

from .bounds import noise_information, normal_row, single_sample_bound
from .continuum import ContinuumInverse
from .length_cells import LengthCells, hermite
from .prb import PRBModel, VariableLengthPRB
from .stiffness import (
    DEFAULT_ETA,
    ProposedModel,
    check_eta,
    constant_stiffness,
    prb_inverse_statics,
)
from .tare import FreeSpaceTare, learning_estimate
from .wrench import (
    WrenchEstimate,
    invalid_estimate,
    inverse_or_none,
    least_squares_two,
    wrench_covariance,
)

METHODS = ("proposed", "constant", "prb_statics", "continuum", "known_normal")
#: The methods whose stiffness is interpolated in q3 between two length cells; the default
#: cell (m) of the others and of these.
INTERPOLATED = ("proposed", "constant")
LENGTH_RESOLUTION = {False: 1e-6, True: 5e-5}
#: What a scenario's ``estimator.method`` may be: the deflection methods and the model-based one
#: (:mod:`ctr_estimator.model_based`).
ALL_METHODS = METHODS + ("model",)
#: Gauss-Newton steps of known_normal (from Eq. 3.14's estimate; from no load without angle).
KNOWN_NORMAL_ITERATIONS = {False: 2, True: 3}


class ForceEstimator:
    """Tip wrench from the tracked tip pose of the exposed tube.

    Parameters
    ----------
    model : PRBModel or VariableLengthPRB
        A fixed-length PRB model (q3 must then be its length) or a variable-length one.
    method : {"proposed", "constant", "prb_statics", "continuum"}
    eta : float
        Tuning variable of Eq. (3.6).
    steps : int
        Least RK4 steps over the whole tube for the continuum method (as ``ctr_sim``'s Robot).
    point_contact : bool
        The tip load is a contact force with no moment (Ch. 4): estimate (fx, fy) with m = 0
        by least squares on the deflection weighted by ``tracker_noise``, instead of reading
        all three wrench components from a noisy deflection.
    tracker_noise : (float, float)
        Standard deviation of the tracked tip position (m) and angle (rad), for the weights.
    noise : (float, float or None), optional
        The tracker noise model (position m, angle rad; None = position-only tracker) from
        which each estimate's covariance is computed; default None: no noise (zeros).
    bandwidth : float or None
        Force bandwidth of :meth:`observe` in Hz (a first-order low-pass), None: unfiltered.
    rate : float
        Rate of :meth:`observe` calls in Hz (for the filter).
    tare : float
        Free-space tare of :meth:`observe` before contact, s of tracker samples at ``rate``
        (0: none; :mod:`ctr_estimator.tare`).
    length_resolution : float, optional
        A variable-length PRB model is built at the multiples of this length (m,
        :class:`~ctr_estimator.length_cells.LengthCells`). For ``proposed`` and ``constant``
        (:data:`INTERPOLATED`; default 50 um) the stiffness is linear in q3 between the two
        cells around it and the unloaded tip cubic; the other methods use the nearest cell
        (default 1 um). Case 2's error: nearest cell, 5.6 uN at 1 um, 137 uN at 50 um;
        interpolated, the PRB's own (2.7 uN); a moving q3 builds a cell every ~200 ticks.
    """

    def __init__(self, model, method="proposed", eta=DEFAULT_ETA, steps=DEFAULT_STEPS,
                 point_contact=False, tracker_noise=(5e-6, 5e-4), length_resolution=None,
                 noise=None, bandwidth=None, rate=1000.0, tare=0.0):
        if not isinstance(model, (PRBModel, VariableLengthPRB)):
            raise InputError(f"model: expected a PRBModel or VariableLengthPRB, got "
                             f"{type(model).__name__}")
        self.model = model
        self.method = choice(method, "method", METHODS)
        self.eta = check_eta(eta)
        self.point_contact = bool(point_contact)
        weights = np.asarray(tracker_noise, dtype=float)
        if weights.shape != (2,) or not np.all(np.isfinite(weights)) or np.any(weights <= 0.0):
            raise InputError(f"tracker_noise: expected (position m, angle rad) > 0, got "
                             f"{tracker_noise!r}")
        self._weights = 1.0 / weights[[0, 0, 1]]
        if length_resolution is None:
            length_resolution = LENGTH_RESOLUTION[self.method in INTERPOLATED]
        if not (math.isfinite(length_resolution) and length_resolution >= 0.0):
            raise InputError(f"length_resolution: expected a length >= 0 in m, got "
                             f"{length_resolution!r}")
        self._continuum = ContinuumInverse(self.tube, steps=steps)
        self.cells = LengthCells(model, self._entry, length_resolution)
        self.noise = None if noise is None else (float(noise[0]), noise[1])
        self._information = None if noise is None else noise_information(*noise)
        if self.position_only and self.method not in ("known_normal",) and \
                not self.point_contact:
            raise InputError(f"method: {self.method} reads the tip angle, which a position-only"
                             " tracker (angle_noise: null) does not give; use known_normal, "
                             "point_contact or model")
        self.bandwidth = None if bandwidth is None else \
            number(bandwidth, "bandwidth", 0.0, 0.5 * rate, low_open=True, unit="Hz")
        self._filter_gain = 1.0 if bandwidth is None else \
            1.0 - math.exp(-2.0 * math.pi * self.bandwidth / rate)
        self._filtered = None
        self.tare = FreeSpaceTare.over(tare, rate, self.position_only)
        # the offset's error is common to every later estimate: variance x (1 + 1/n)
        self._tare_inflation = 1.0 + 1.0 / self.tare.samples if self.tare.samples else 1.0

    @property
    def position_only(self):
        return self.noise is not None and self.noise[1] is None

    @classmethod
    def from_yaml(cls, path, method="proposed", eta=DEFAULT_ETA):
        """Load a model written by ``ctr prb fit -o`` (see :mod:`ctr_estimator.prb_io`)."""
        from .prb_io import load_prb

        return cls(load_prb(path), method=method, eta=eta)

    @property
    def tube(self):
        """The full tube (a fixed-length model's tube is the tube it was fitted to)."""
        return self.model.tube

    # -- per-q3 precomputation ----------------------------------------------------------------
    def _prb_at(self, q3):
        if isinstance(self.model, VariableLengthPRB):
            return self.model.at_length(q3)
        length = self.model.length
        q3 = number(q3, "q3", unit="m")
        if not abs(q3 - length) <= 1e-9 * length:
            raise InputError(f"q3: this fixed-length PRB model covers q3 = {length!r} m only "
                             f"(fit with --lengths for a variable-length model), got {q3!r}")
        return self.model

    def _entry(self, key, q3):
        """What the method needs of the length cell ``key`` (q3 the length asked for)."""
        if self.method == "continuum":
            self._continuum.check_q3(q3)
            if isinstance(self.model, VariableLengthPRB):
                self.model.check_length(q3)
            return {"proposed": None}   # the PRB (for a cold start only) when first needed
        prb = self._prb_at(key)
        entry = {"prb": prb, "proposed": ProposedModel(prb, self.eta)}
        if self.method in INTERPOLATED:
            entry.update(unloaded=self._continuum.unloaded_tip(key),
                         unloaded_slope=self._continuum.unloaded_slope(key))
        if self.method == "constant":
            entry["constant"] = constant_stiffness(prb)
        return entry

    def prefetch(self, q3) -> bool:
        """Build ahead a moving q3's next length cell (:meth:`LengthCells.prefetch`)."""
        return self.cells.prefetch(q3)

    @property
    def build_time(self):
        """s the last length cell took to build (None before one): what a prefetch costs."""
        return self.cells.build_time

    def _interpolated(self, pair, deflection):
        """(stiffness, joint deflection), linear in q3 between the cells of ``pair``."""
        low, high, weight, _ = pair
        values = self._cell_stiffness(low, deflection)
        if weight == 0.0:
            return values
        upper = self._cell_stiffness(high, deflection)
        return tuple(None if a is None else a + weight * (b - a) for a, b in zip(values, upper))

    def _cell_stiffness(self, entry, deflection):
        return (entry["constant"], None) if self.method == "constant" else \
            entry["proposed"].solve(deflection)

    def unloaded_tip(self, q3):
        """Unloaded tip pose (x, y, theta) in the base frame: exact, or cubic in q3 (_cells)."""
        return self._cells(q3)[1]

    def _cells(self, q3):
        """(q3's cell, or for :data:`INTERPOLATED` the pair around it; the unloaded tip)."""
        if self.method in INTERPOLATED:
            pair = self.cells.pair(q3)
            return pair, hermite(pair, "unloaded", "unloaded_slope")
        return self.cells.at(q3), self._continuum.unloaded_tip(q3)

    # -- the estimate -----------------------------------------------------------------------------
    def estimate(self, tip_pose_base, q3, warm_start=None, q2=None):
        """Wrench from the measured tip pose (x, y, theta) in the tube base frame.

        Parameters
        ----------
        tip_pose_base : array_like (3,)
            theta may be NaN with a position-only tracker (``noise=(sigma, None)``).
        q3 : float
            Exposed length in m.
        warm_start : WrenchEstimate or array_like (3,), optional
            The previous estimate; used as the Newton start of the iterative methods.
        q2 : float, optional
            Shaft angle (rad): the direction of the wall normal in the base frame, needed by
            ``known_normal``.

        Returns
        -------
        WrenchEstimate
            ``valid`` is False (and the numbers NaN) for non-finite input or a failed solve.
        """
        pose = np.asarray(tip_pose_base, dtype=float)
        if pose.shape != (3,):
            raise InputError(f"tip_pose_base: expected (x, y, theta), got shape {pose.shape}")
        cells, unloaded = self._cells(q3)
        if self.position_only and math.isnan(pose[2]):
            pose = np.array([pose[0], pose[1], unloaded[2]])   # weight 0: the value is unused
        deflection = pose - unloaded
        if not np.isfinite(pose).all():
            return invalid_estimate(deflection, self.method, "tip_pose_base: not finite; dropped")
        if self.method == "known_normal":
            return self._known_normal(cells, deflection, q2, q3)
        if self.method == "continuum":
            return self._continuum_estimate(pose, q3, deflection, cells, warm_start)
        if self.method in INTERPOLATED:
            stiffness, joint_deflection = self._interpolated(cells, deflection)
            if self.method == "constant":
                return self._checked(self._wrench(stiffness, deflection), stiffness, deflection,
                                     0, None, "constant stiffness, Eq. (3.1)")
        else:
            stiffness, joint_deflection = cells["proposed"].solve(deflection)
        wrench = self._wrench(stiffness, deflection)
        if self.method == "proposed":
            return self._checked(wrench, stiffness, deflection, 0, joint_deflection,
                                 f"proposed stiffness, Eq. (3.14), eta = {self.eta:g}")
        prb = cells["prb"]
        guess = _warm_wrench(warm_start)
        wrench, stiffness, phi, converged, iterations = prb_inverse_statics(
            prb, deflection, prb.rest_angles + joint_deflection,
            wrench if guess is None else guess)
        if not converged:
            return invalid_estimate(deflection, self.method,
                            f"PRB statics did not converge in {iterations} iterations")
        return self._checked(wrench, stiffness, deflection, iterations, phi - prb.rest_angles,
                             f"PRB statics solved exactly in {iterations} iterations")

    def _fit_weights(self):
        """Square-root weights of the least-squares fits: the noise model's, else the defaults."""
        if self._information is not None:
            return np.sqrt(self._information)
        return self._weights

    def _wrench(self, stiffness, deflection):
        """w = K dp, or with a point contact the (fx, fy, 0) that best gives dp = K^-1 w."""
        if not self.point_contact:
            return stiffness @ deflection
        compliance = inverse_or_none(stiffness)
        if compliance is None:
            return np.full(3, np.nan)
        weights = self._weights if not self.position_only else self._fit_weights()
        force = least_squares_two(weights[:, None] * compliance[:, :2], weights * deflection)
        return np.array([force[0], force[1], 0.0])

    def _known_normal(self, entry, deflection, q2, q3):
        """F along the known wall normal: weighted Gauss-Newton on the continuum deflection.

        Start from Eq. (3.14)'s estimate projected on the normal, then one step with the exact
        tip pose and compliance of the rod under F u (one RK4 shot; the base moment from the
        moment balance at the measured tip, so the tip moment is ~0).
        """
        if q2 is None:
            raise InputError("q2: known_normal needs the shaft angle (the wall normal's "
                             "direction in the base frame)")
        normal = normal_row(q2)
        stiffness, joint_deflection = entry["proposed"].solve(deflection)
        unloaded = self._continuum.unloaded_tip(q3)
        pose = unloaded + deflection
        weights = self._fit_weights() ** 2
        # without the angle, Eq. (3.14)'s K at dtheta = 0 is no start: Newton from no load
        force = 0.0 if self.position_only else float(normal @ (stiffness @ deflection))
        for _ in range(KNOWN_NORMAL_ITERATIONS[self.position_only]):
            wrench = force * normal
            tip, compliance = self._continuum.shot(
                q3, wrench, wrench[1] * pose[0] - wrench[0] * pose[1])
            direction = compliance @ normal
            residual = pose - tip
            if self.position_only:
                residual[2] = 0.0
            information = float(direction @ (weights * direction))
            if not (np.all(np.isfinite(compliance)) and information > 0.0):
                # a failed shot, or a normal the tracked pose does not see: no estimate
                return invalid_estimate(deflection, self.method,
                                        "known_normal: the rod shot failed or the normal "
                                        "force is not observable")
            force += float(direction @ (weights * residual)) / information
            if not math.isfinite(force):
                return invalid_estimate(deflection, self.method,
                                        "known_normal: non-finite force; dropped")
        stiffness = inverse_or_none(compliance)
        if stiffness is None:
            return invalid_estimate(deflection, self.method, "known_normal: singular compliance")
        estimate = self._checked(force * normal, stiffness, deflection, 2,
                                 joint_deflection, "known normal, weighted Gauss-Newton on the "
                                 "continuum deflection")
        if estimate.valid and self._information is not None:
            variance = 1.0 / float(direction @ (self._information * direction))
            estimate.covariance = variance * np.outer(normal, normal)
            estimate.normal_sigma = estimate.bound = math.sqrt(variance)
        return estimate

    def _continuum_estimate(self, pose, q3, deflection, entry, warm_start):
        guess = _warm_wrench(warm_start)
        if guess is None:
            if entry["proposed"] is None:     # a PRB start only where q3 is in its range
                try:
                    entry["proposed"] = ProposedModel(self._prb_at(q3), self.eta)
                except InputError:
                    entry["proposed"] = False
            if entry["proposed"]:
                stiffness, _ = entry["proposed"].solve(deflection)
                guess = self._wrench(stiffness, deflection)
        if self.point_contact:
            solution = self._continuum.solve_point_contact(pose, q3, self._weights, guess)
            if not solution.converged:
                return invalid_estimate(deflection, self.method, "continuum " + solution.message)
            return self._checked(solution.wrench, solution.stiffness, deflection,
                                 solution.iterations, None, "continuum " + solution.message)
        solution = self._continuum.solve(pose, q3, guess)
        if not solution.converged and guess is not None:
            solution = self._continuum.solve(pose, q3, None)     # retry from no load
        if not solution.converged:
            return invalid_estimate(deflection, self.method,
                                    "continuum inverse " + solution.message)
        return self._checked(solution.wrench, solution.stiffness, deflection,
                             solution.iterations, None, "continuum inverse " + solution.message)

    def _checked(self, wrench, stiffness, deflection, iterations, joint_deflection, message):
        if not (np.isfinite(wrench).all() and np.isfinite(stiffness).all()):
            return invalid_estimate(deflection, self.method,
                                    f"{self.method}: non-finite result; dropped")
        estimate = WrenchEstimate(np.asarray(wrench, dtype=float), stiffness, deflection, True,
                                  message, self.method, iterations, joint_deflection)
        if self._information is not None and self.method != "known_normal":
            estimate.covariance = wrench_covariance(stiffness, self._information,
                                                    self.point_contact)
        return estimate

    # -- the per-tick entry point ---------------------------------------------------------------
    def reset(self):
        """Forget the filter state and the tare (a new run)."""
        self._filtered = None
        self.tare.reset()

    def observe(self, joints, paired_joints, tip_pose_base, fresh=True, warm_start=None):
        """This tick's estimate: :meth:`estimate` at the joints the pose was true at, filtered.

        ``joints`` (the encoders now) is unused by the deflection methods (they read the force
        of the instant the pose was measured); ``fresh`` is False between tracker samples.
        """
        paired = np.asarray(paired_joints, dtype=float)
        pose = tip_pose_base
        if self.tare.samples:
            if self.tare.learning:
                return self._taring(np.asarray(pose, dtype=float), paired[2], fresh)
            pose = self.tare.apply(pose)
        estimate = self.estimate(pose, paired[2], warm_start=warm_start, q2=paired[1])
        if estimate.valid and estimate.bound is None and self._information is not None:
            estimate.bound = self.bound(estimate, pose, paired)
        if estimate.valid and self._tare_inflation != 1.0:
            estimate.covariance = estimate.covariance * self._tare_inflation
            if estimate.normal_sigma is not None:
                estimate.normal_sigma *= math.sqrt(self._tare_inflation)
        if self.bandwidth is None or not estimate.valid:
            return estimate
        if self._filtered is None:
            self._filtered = estimate.wrench.copy()
        elif fresh:
            self._filtered = self._filtered + self._filter_gain * (estimate.wrench -
                                                                   self._filtered)
        gain = self._filter_gain
        # white noise through a first-order low-pass: variance x gain / (2 - gain)
        shrink = gain / (2.0 - gain)
        estimate.wrench = self._filtered.copy()
        estimate.covariance = estimate.covariance * shrink
        if estimate.normal_sigma is not None:
            estimate.normal_sigma *= math.sqrt(shrink)
        return estimate

    def _taring(self, pose, q3, fresh):
        """While the tare learns: no force known yet (sigma unbounded, the controller holds)."""
        unloaded = self.unloaded_tip(q3)
        if fresh and np.all(np.isfinite(pose[:2])):
            self.tare.add(pose - unloaded)
        stiffness = np.linalg.inv(self._continuum.compliance_at(q3, np.zeros(3), 0.0))
        return learning_estimate(self.method, stiffness, pose - unloaded)

    def bound(self, estimate, tip_pose_base, joints):
        """One-sample Cramer-Rao bound (N) on the normal force for this method's model.

        The physics, not the method's approximation: the exact rod compliance at the estimated
        wrench (one RK4 shot), with the unknowns this method assumes (three, or two for a point
        contact); see :mod:`ctr_estimator.bounds`. None: no bound (ill-conditioned).
        """
        wrench = estimate.wrench
        pose = np.asarray(tip_pose_base, dtype=float)
        _, compliance = self._continuum.shot(joints[2], wrench, wrench[2] + wrench[1] * pose[0]
                                             - wrench[0] * pose[1])
        if not np.all(np.isfinite(compliance)):
            return None
        bound = single_sample_bound(compliance, self._information, joints[1],
                                    "point" if self.point_contact else "full")
        return bound if math.isfinite(bound) else None


def _warm_wrench(warm_start):
    if warm_start is None:
        return None
    if isinstance(warm_start, WrenchEstimate):
        return warm_start.wrench.copy() if warm_start.valid else None
    guess = np.asarray(warm_start, dtype=float)
    if guess.shape != (3,):
        raise InputError(f"warm_start: expected a WrenchEstimate or (fx, fy, m), got shape "
                         f"{guess.shape}")
    return guess if np.all(np.isfinite(guess)) else None
