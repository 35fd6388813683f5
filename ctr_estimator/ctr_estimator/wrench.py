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
        row = np.array([-math.cos(q2), math.sin(q2), 0.0])
        return float(math.sqrt(max(row @ self.covariance @ row, 0.0)))

    def as_dict(self):
        """Plain floats for JSON (only call on valid estimates; NaN is not JSON)."""
        return {"fx": float(self.wrench[0]), "fy": float(self.wrench[1]),
                "m": float(self.wrench[2]), "valid": self.valid, "message": self.message}


def invalid_estimate(deflection, method, message):
    return WrenchEstimate(np.full(3, np.nan), np.full((3, 3), np.nan),
                          np.asarray(deflection, dtype=float), False, message, method)


def inverse_or_none(matrix):
    try:
        return np.linalg.inv(matrix)
    except np.linalg.LinAlgError:
        return None


def wrench_covariance(stiffness, information, point_contact=False):
    """Covariance of the wrench fitted to a deflection with noise information diag(information).

    Full wrench: (C^T W C)^-1 = K W^-1 K^T (C = K^-1); point contact (m = 0): the 2 x 2
    (A^T W A)^-1 of A = C[:, :2], padded.     """
    compliance = inverse_or_none(stiffness)
    if compliance is None:
        return np.full((3, 3), np.nan)
    columns = compliance if not point_contact else compliance[:, :2]
    fisher = columns.T @ (information[:, None] * columns)
    inverse = inverse_or_none(fisher)
    if inverse is None:
        return np.full((3, 3), np.nan)
    covariance = np.zeros((3, 3))
    size = columns.shape[1]
    covariance[:size, :size] = inverse
    return covariance
