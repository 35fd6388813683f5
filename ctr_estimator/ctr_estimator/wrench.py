"""One force estimate (:class:`WrenchEstimate`): the wrench, its stiffness and uncertainty."""
import math
from dataclasses import dataclass, field

import numpy as np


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
    covariance : ndarray (3, 3)
        Covariance of ``wrench`` from the tracker noise (zeros for a noise-free tracker).
    normal_sigma : float or None
        Standard deviation of the normal force on the wall, N, when the method gives it
        directly (known_normal, model); else from ``covariance`` and q2
        (:meth:`normal_force_sigma`).
    bound : float or None
        Cramer-Rao bound on the normal force for the method's own model, N (causal, so for the
        model-based estimator the bound given all samples so far).
    mismatch : bool
        The estimator's residual test says its model does not explain the data.
    tip_world : ndarray (3,) or None
        The model-based estimator's tip pose (joint encoders + model), world frame.
    wall : tuple or None
        The model-based estimator's wall (X_w m, c_e = 1/k_e m/N).
    """

    wrench: np.ndarray
    stiffness: np.ndarray
    deflection: np.ndarray
    valid: bool
    message: str
    method: str = "proposed"
    iterations: int = 0
    joint_deflection: np.ndarray | None = None
    covariance: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    normal_sigma: float | None = None
    bound: float | None = None
    mismatch: bool = False
    tip_world: np.ndarray | None = None
    wall: tuple | None = None

    def normal_force_sigma(self, q2: float) -> float:
        """Standard deviation of the normal force on the wall (world X), N."""
        if self.normal_sigma is not None:
            return float(self.normal_sigma)
        # row (-cos q2, sin q2, 0) C row^T on floats: this runs every tick
        c, s = -math.cos(q2), math.sin(q2)
        (a, b, _), (d, e, _), _ = np.asarray(self.covariance, dtype=float).tolist()
        return math.sqrt(max(c * (a * c + b * s) + s * (d * c + e * s), 0.0))

    def as_dict(self):
        """Plain floats for JSON (only call on valid estimates; NaN is not JSON)."""
        return {"fx": float(self.wrench[0]), "fy": float(self.wrench[1]),
                "m": float(self.wrench[2]), "valid": self.valid, "message": self.message}


def invalid_estimate(deflection, method, message):
    return WrenchEstimate(np.full(3, np.nan), np.full((3, 3), np.nan),
                          np.asarray(deflection, dtype=float), False, message, method)


def inverse_or_none(matrix):
    """Inverse of a square matrix, None if singular; 2x2 and 3x3 by cofactors (a tenth of
    numpy's overhead: the per-tick compliances and Fisher matrices)."""
    matrix = np.asarray(matrix, dtype=float)
    if matrix.shape == (2, 2):
        (a, b), (c, d) = matrix.tolist()
        det = a * d - b * c
        return None if det == 0.0 or not math.isfinite(det) else \
            np.array([[d, -b], [-c, a]]) / det
    if matrix.shape == (3, 3):
        (a, b, c), (d, e, f), (g, h, i) = matrix.tolist()
        cofactor_a, cofactor_b, cofactor_c = e * i - f * h, f * g - d * i, d * h - e * g
        det = a * cofactor_a + b * cofactor_b + c * cofactor_c
        if det == 0.0 or not math.isfinite(det):
            return None
        return np.array([[cofactor_a, c * h - b * i, b * f - c * e],
                         [cofactor_b, a * i - c * g, c * d - a * f],
                         [cofactor_c, b * g - a * h, a * e - b * d]]) / det
    try:
        return np.linalg.inv(matrix)
    except np.linalg.LinAlgError:
        return None


def least_squares_two(columns, values):
    """x (2,) minimising |columns x - values| for a (3, 2) ``columns`` of full rank, by
    Gram-Schmidt QR (as stable as numpy's lstsq for two columns, without its overhead);
    NaN when the columns are dependent."""
    (a1, a2), (b1, b2), (c1, c2) = np.asarray(columns, dtype=float).tolist()
    v1, v2, v3 = (float(v) for v in values)
    norm1 = math.sqrt(a1 * a1 + b1 * b1 + c1 * c1)
    if norm1 == 0.0:
        return np.full(2, np.nan)
    q1 = (a1 / norm1, b1 / norm1, c1 / norm1)
    r12 = q1[0] * a2 + q1[1] * b2 + q1[2] * c2
    w = (a2 - r12 * q1[0], b2 - r12 * q1[1], c2 - r12 * q1[2])
    r22 = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if not r22 > 1e-15 * math.sqrt(a2 * a2 + b2 * b2 + c2 * c2):
        return np.full(2, np.nan)
    x2 = (w[0] * v1 + w[1] * v2 + w[2] * v3) / (r22 * r22)
    x1 = (q1[0] * v1 + q1[1] * v2 + q1[2] * v3 - r12 * x2) / norm1
    return np.array([x1, x2])


def wrench_covariance(stiffness, information, point_contact=False):
    """Covariance of the wrench fitted to a deflection with noise information diag(information).

    Full wrench: (C^T W C)^-1 = K W^-1 K^T (C = K^-1); point contact (m = 0): the 2 x 2
    (A^T W A)^-1 of A = C[:, :2], padded.     """
    compliance = inverse_or_none(stiffness)
    if compliance is None:
        return np.full((3, 3), np.nan)
    if point_contact:     # the 2 x 2 Fisher matrix on floats: this runs every tick
        (a0, a1, _), (b0, b1, _), (c0, c1, _) = compliance.tolist()
        w0, w1, w2 = np.asarray(information, dtype=float).tolist()
        f00 = a0 * a0 * w0 + b0 * b0 * w1 + c0 * c0 * w2
        f01 = a0 * a1 * w0 + b0 * b1 * w1 + c0 * c1 * w2
        f11 = a1 * a1 * w0 + b1 * b1 * w1 + c1 * c1 * w2
        det = f00 * f11 - f01 * f01
        if det == 0.0 or not math.isfinite(det):
            return np.full((3, 3), np.nan)
        return np.array([[f11 / det, -f01 / det, 0.0], [-f01 / det, f00 / det, 0.0],
                         [0.0, 0.0, 0.0]])
    inverse = inverse_or_none(compliance.T @ (information[:, None] * compliance))
    return np.full((3, 3), np.nan) if inverse is None else inverse
