"""Intrinsic force sensing: the tip wrench from the measured tip pose (Ch. 3).

:class:`ForceEstimator` is what the estimator node and the controller call every tick. It takes
the tracked tip pose in the tube base frame and the exposed length q3, subtracts the unloaded tip
pose of that exposed length (the tip deflection a tracker sees) and returns the wrench and the
Cartesian stiffness at this deflection. Everything that depends only on q3 (the PRB model at
that length, its unloaded Jacobian and pseudo-inverses, the RK4 grid) is cached per q3.

Methods
-------
``proposed``   Eq. (3.6)-(3.14) with the tuning variable eta (default 0.5).
``constant``   Eq. (3.1), the classical constant Cartesian stiffness.
``prb_statics`` the PRB statics solved exactly for the deflection (Newton; see ``stiffness``).
``continuum``  Newton on the wrench of the rod BVP itself, warm-started (``continuum``); its
               stiffness is the inverse of the exact tip compliance.
"""
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ctr_sim.rod import DEFAULT_STEPS
from ctr_sim.validate import InputError, choice, number

from .continuum import ContinuumInverse
from .prb import PRBModel, VariableLengthPRB
from .stiffness import (
    DEFAULT_ETA,
    ProposedModel,
    check_eta,
    constant_stiffness,
    prb_inverse_statics,
)

METHODS = ("proposed", "constant", "prb_statics", "continuum")
_CACHE_SIZE = 128


@dataclass
class WrenchEstimate:
    """One force estimate.

    Attributes
    ----------
    wrench : ndarray (3,)
        (fx, fy, m) on the tip in the tube base frame, N and N m.
    stiffness : ndarray (3, 3)
        Cartesian stiffness at this deflection (Eq. 3.14 for proposed, Eq. 3.1 for constant,
        the inverse tip compliance for continuum), in N/m, N, N m/rad.
    deflection : ndarray (3,)
        Measured tip pose minus the unloaded tip pose (m, m, rad).
    valid : bool
        False when the input was not finite or the method failed; numbers are then NaN.
    message : str
    method : str
    iterations : int
        Newton iterations (RK4 shots for continuum); 0 for the closed-form methods.
    joint_deflection : ndarray (n,) or None
        PRB joint deflections (Eq. 3.11 for proposed), the estimated shape.
    """

    wrench: np.ndarray
    stiffness: np.ndarray
    deflection: np.ndarray
    valid: bool
    message: str
    method: str = "proposed"
    iterations: int = 0
    joint_deflection: np.ndarray | None = None

    def as_dict(self):
        """Plain floats for JSON (only call on valid estimates; NaN is not JSON)."""
        return {"fx": float(self.wrench[0]), "fy": float(self.wrench[1]),
                "m": float(self.wrench[2]), "valid": self.valid, "message": self.message}


def _invalid(deflection, method, message):
    return WrenchEstimate(np.full(3, np.nan), np.full((3, 3), np.nan),
                          np.asarray(deflection, dtype=float), False, message, method)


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
    length_resolution : float
        A variable-length PRB model is rebuilt when q3 moves by this much (m); in between the
        PRB of the nearest multiple is used. The unloaded tip, from which the deflection is
        taken, is always that of the exact q3. At 1 um the stiffness differs from the exact one
        by ~sigma * 1e-6 / q3 (5e-5 relative at 20 mm), and a q3 moving at 500 um/s rebuilds the
        model every other tick instead of every tick.
    """

    def __init__(self, model, method="proposed", eta=DEFAULT_ETA, steps=DEFAULT_STEPS,
                 point_contact=False, tracker_noise=(5e-6, 5e-4), length_resolution=1e-6):
        if not isinstance(model, (PRBModel, VariableLengthPRB)):
            raise InputError(f"model: expected a PRBModel or VariableLengthPRB, got "
                             f"{type(model).__name__}")
        self.model = model
        self.method = choice(method, "method", METHODS)
        self.eta = check_eta(eta)
        self.point_contact = bool(point_contact)
        noise = np.asarray(tracker_noise, dtype=float)
        if noise.shape != (2,) or not np.all(np.isfinite(noise)) or np.any(noise <= 0.0):
            raise InputError(f"tracker_noise: expected (position m, angle rad) > 0, got "
                             f"{tracker_noise!r}")
        self._weights = 1.0 / noise[[0, 0, 1]]
        if not (math.isfinite(length_resolution) and length_resolution >= 0.0):
            raise InputError(f"length_resolution: expected a length >= 0 in m, got "
                             f"{length_resolution!r}")
        self.length_resolution = float(length_resolution)
        self._continuum = ContinuumInverse(self.tube, steps=steps)
        self._per_length = OrderedDict()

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

    def _model_length(self, q3):
        """q3 on the ``length_resolution`` grid, for the PRB-derived cache entries."""
        if not isinstance(self.model, VariableLengthPRB) or self.length_resolution == 0.0:
            return q3
        q3 = self.model.check_length(q3)
        return self.model.check_length(round(q3 / self.length_resolution)
                                       * self.length_resolution)

    def _at(self, q3):
        key = self._model_length(q3)
        entry = self._per_length.get(key)
        if entry is not None:
            self._per_length.move_to_end(key)
            return entry
        if self.method == "continuum":
            self._continuum.check_q3(q3)
            if isinstance(self.model, VariableLengthPRB):
                self.model.check_length(q3)
            # the PRB (for a cold start only) is built when first needed
            entry = {"proposed": None}
        else:
            prb = self._prb_at(key)
            entry = {"prb": prb, "proposed": ProposedModel(prb, self.eta)}
            if self.method == "constant":
                entry["constant"] = constant_stiffness(prb)
        self._per_length[key] = entry
        if len(self._per_length) > _CACHE_SIZE:
            self._per_length.popitem(last=False)
        return entry

    def _prb_or_none(self, q3):
        """The PRB model for a continuum warm start, when q3 is inside its range."""
        try:
            return self._prb_at(q3)
        except InputError:
            return None

    def unloaded_tip(self, q3):
        """Tip pose (x, y, theta) of the unloaded exposed tube in the base frame."""
        self._at(q3)  # checks q3 against the model's range
        return self._continuum.unloaded_tip(q3)

    # -- the estimate -----------------------------------------------------------------------------
    def estimate(self, tip_pose_base, q3, warm_start=None):
        """Wrench from the measured tip pose (x, y, theta) in the tube base frame.

        Parameters
        ----------
        tip_pose_base : array_like (3,)
        q3 : float
            Exposed length in m.
        warm_start : WrenchEstimate or array_like (3,), optional
            The previous estimate; used as the Newton start of the iterative methods.

        Returns
        -------
        WrenchEstimate
            ``valid`` is False (and the numbers NaN) for non-finite input or a failed solve.
        """
        pose = np.asarray(tip_pose_base, dtype=float)
        if pose.shape != (3,):
            raise InputError(f"tip_pose_base: expected (x, y, theta), got shape {pose.shape}")
        entry = self._at(q3)
        deflection = pose - self._continuum.unloaded_tip(q3)
        if not np.all(np.isfinite(pose)):
            return _invalid(deflection, self.method, "tip_pose_base: not finite; dropped")
        if self.method == "continuum":
            return self._continuum_estimate(pose, q3, deflection, entry, warm_start)
        if self.method == "constant":
            stiffness = entry["constant"]
            return self._checked(self._wrench(stiffness, deflection), stiffness, deflection, 0,
                                 None, "constant stiffness, Eq. (3.1)")
        stiffness, joint_deflection = entry["proposed"].solve(deflection)
        wrench = self._wrench(stiffness, deflection)
        if self.method == "proposed":
            return self._checked(wrench, stiffness, deflection, 0, joint_deflection,
                                 f"proposed stiffness, Eq. (3.14), eta = {self.eta:g}")
        prb = entry["prb"]
        guess = _warm_wrench(warm_start)
        wrench, stiffness, phi, converged, iterations = prb_inverse_statics(
            prb, deflection, prb.rest_angles + joint_deflection,
            wrench if guess is None else guess)
        if not converged:
            return _invalid(deflection, self.method,
                            f"PRB statics did not converge in {iterations} iterations")
        return self._checked(wrench, stiffness, deflection, iterations, phi - prb.rest_angles,
                             f"PRB statics solved exactly in {iterations} iterations")

    def _wrench(self, stiffness, deflection):
        """w = K dp, or with a point contact the (fx, fy, 0) that best gives dp = K^-1 w."""
        if not self.point_contact:
            return stiffness @ deflection
        try:
            compliance = np.linalg.inv(stiffness)
        except np.linalg.LinAlgError:
            return np.full(3, np.nan)
        force = np.linalg.lstsq(self._weights[:, None] * compliance[:, :2],
                                self._weights * deflection, rcond=None)[0]
        return np.array([force[0], force[1], 0.0])

    def _continuum_estimate(self, pose, q3, deflection, entry, warm_start):
        guess = _warm_wrench(warm_start)
        if guess is None:
            if entry["proposed"] is None:
                prb = self._prb_or_none(q3)
                entry["proposed"] = False if prb is None else ProposedModel(prb, self.eta)
            if entry["proposed"]:
                stiffness, _ = entry["proposed"].solve(deflection)
                guess = self._wrench(stiffness, deflection)
        if self.point_contact:
            solution = self._continuum.solve_point_contact(pose, q3, self._weights, guess)
            if not solution.converged:
                return _invalid(deflection, self.method, "continuum " + solution.message)
            return self._checked(solution.wrench, solution.stiffness, deflection,
                                 solution.iterations, None, "continuum " + solution.message)
        solution = self._continuum.solve(pose, q3, guess)
        if not solution.converged and guess is not None:
            solution = self._continuum.solve(pose, q3, None)     # retry from no load
        if not solution.converged:
            return _invalid(deflection, self.method, "continuum inverse " + solution.message)
        return self._checked(solution.wrench, solution.stiffness, deflection,
                             solution.iterations, None, "continuum inverse " + solution.message)

    def _checked(self, wrench, stiffness, deflection, iterations, joint_deflection, message):
        if not (np.all(np.isfinite(wrench)) and np.all(np.isfinite(stiffness))):
            return _invalid(deflection, self.method, f"{self.method}: non-finite result; dropped")
        return WrenchEstimate(np.asarray(wrench, dtype=float), stiffness, deflection, True,
                              message, self.method, iterations, joint_deflection)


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
