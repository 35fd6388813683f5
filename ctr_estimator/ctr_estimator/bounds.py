"""Cramer-Rao bounds on the normal contact force from a noisy tip tracker.

A tracked tip pose p = p0 + C w + v, v ~ N(0, R), R = diag(sigma^2, sigma^2, sigma_theta^2),
carries the Fisher information C^T R^-1 C about the tip wrench w (C the tip compliance). What an
unbiased estimator of the normal force F on the wall can reach from one sample depends on what it
assumes of w:

* ``full``: all three components unknown (Eq. 3.14, the thesis's estimators): the bound is
  a^T (C^T R^-1 C)^-1 a, a the row that gives F from w;
* ``point``: a point contact, m = 0 (two unknowns);
* ``normal``: a frictionless plate with a known normal, w = F u (one unknown):
  1 / (u^T C^T R^-1 C u).

The model-based estimator (:mod:`ctr_estimator.model_based`) accumulates information about the
slow wall parameters over the whole contact; its causal bound is its own recursive covariance
(the Kalman filter of a linear Gaussian model attains the bound), reported with each estimate.
"""
import math

import numpy as np

from ctr_sim.validate import InputError

#: Floors of the noise standard deviations (m, and rad per m of tube) so that a noise-free or
#: angle-perfect tracker still gives a finite information (1 pm: far below any model accuracy).
NOISE_FLOOR = 1e-12
MODELS = ("full", "point", "normal")


def noise_information(sigma: float, angle_sigma: float | None, length: float = 0.02
                      ) -> np.ndarray:
    """diag(R^-1) of the tracked (x, y, theta): 0 for the angle of a position-only tracker.

    ``length`` (m) scales the angle floor (NOISE_FLOOR / length rad).
    """
    position = 1.0 / max(float(sigma), NOISE_FLOOR) ** 2
    angle = 0.0 if angle_sigma is None else \
        1.0 / max(float(angle_sigma), NOISE_FLOOR / length) ** 2
    return np.array([position, position, angle])


def normal_row(q2: float) -> np.ndarray:
    """Base-frame wrench of a unit normal force from the wall X = X_w (pushing toward -X)."""
    return np.array([-math.cos(q2), math.sin(q2), 0.0])


def single_sample_bound(compliance, information, q2: float, model: str = "full") -> float:
    """One-sample Cramer-Rao bound (standard deviation, N) on the normal force.

    Parameters
    ----------
    compliance : array_like (3, 3)
        d(tip pose)/d(wrench) in the base frame at the contact.
    information : array_like (3,)
        diag(R^-1) (:func:`noise_information`).
    q2 : float
        Shaft angle, rad.
    model : {"full", "point", "normal"}

    Returns
    -------
    float
        ``math.inf`` (no bound) when the Fisher information is singular or too ill-conditioned
        for its inverse to be positive definite in floating point.
    """
    compliance = np.asarray(compliance, dtype=float)
    information = np.asarray(information, dtype=float)
    normal = normal_row(q2)
    if model == "normal":
        direction = compliance @ normal
        return _sqrt_or_inf(1.0 / float(direction @ (information * direction))
                            if np.any(direction != 0.0) else math.inf)
    columns = compliance if model == "full" else compliance[:, :2]
    fisher = columns.T @ (information[:, None] * columns)
    try:
        covariance = np.linalg.inv(fisher)
    except np.linalg.LinAlgError:
        return math.inf
    # F on the wall = -(world X force on the tip) = normal . w (normal has unit length)
    row = normal[:columns.shape[1]]
    return _sqrt_or_inf(float(row @ covariance @ row))


def _sqrt_or_inf(variance: float) -> float:
    """The standard deviation of a variance; inf for one that round-off made <= 0 or NaN."""
    return math.sqrt(variance) if variance > 0.0 and math.isfinite(variance) else math.inf


def averaged_bound(single: float, samples: int) -> float:
    """The bound on a constant force from ``samples`` independent samples: single / sqrt(n)."""
    return single / math.sqrt(max(int(samples), 1))


def rms_causal_bound(single: float, rate: float, start: float, end: float,
                     earlier_samples: int = 0) -> float:
    """RMS over t in [start, end] of the causal bound single / sqrt(rate t + n0), N.

    t is the time since touch-down and n0 = ``earlier_samples`` the samples the estimator
    had before it (the touch-down window): the bound a recursive estimator of a still wall can
    at best report each tick, averaged as a run's ``crlb_rms_force`` is (from the settle time
    after contact to the end of the run):
    single sqrt(ln((rate end + n0) / (rate start + n0)) / (rate (end - start))).
    """
    if not 0.0 < start < end:
        raise InputError(f"start, end: expected 0 < start < end in s, got {start!r}, {end!r}")
    ratio = (rate * end + earlier_samples) / (rate * start + earlier_samples)
    return single * math.sqrt(math.log(ratio) / (rate * (end - start)))
