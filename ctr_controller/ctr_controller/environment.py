"""Online estimate of the environment stiffness k_e (the thesis's future work, Ch. 5.1).

In contact the tip sits on the displaced wall, X_tip = X_w + f / k_e (Eq. 4.1). Written in the
compliance c_e = 1/k_e this is linear in the two unknowns (X_w, c_e) with the regressor
(1, f), so recursive least squares on the tracked tip X and the *estimated* normal force gives
both. Working in compliance keeps a hard wall well posed: its c_e goes to ~0 (the robot
compliance dominates K_r^-1 anyway), where k_e itself would be unobservable.

Samples enter only when the force has moved by ``force_step`` since the last one, so a held
force does not inflate the covariance under forgetting (no information, no update).
"""
import numpy as np

from ctr_sim.robot import KE_RANGE
from ctr_sim.validate import InputError

COMPLIANCE_RANGE = (1.0 / KE_RANGE[1], 1.0 / KE_RANGE[0])   # m/N


class EnvironmentEstimator:
    """Recursive least squares on X_tip = X_w + c_e f.

    Parameters
    ----------
    stiffness : float
        k_e in N/m: the known value (``known=True``) or the initial guess.
    known : bool
        Keep k_e fixed and estimate only the wall's free surface X_w.
    forgetting : float
        RLS forgetting factor per accepted sample, in (0, 1].
    force_step : float
        Least change of the estimated force (N) between accepted samples.
    position_noise : float
        Standard deviation of the tracked tip X about the wall model (m): tracker noise plus
        model error. It sets how much one sample moves the estimate against the prior.
    surface_sigma : float
        Prior standard deviation of X_w about the contact point (m).
    compliance_spread : float
        Prior standard deviation of c_e as a multiple of the guess (30: a guess 10x off either
        way is well inside it).
    """

    def __init__(self, stiffness, known=False, *, forgetting=0.999, force_step=2e-6,
                 position_noise=1e-6, surface_sigma=1e-4, compliance_spread=30.0):
        if not (np.isfinite(stiffness) and KE_RANGE[0] <= stiffness <= KE_RANGE[1]):
            raise InputError(f"ke: expected a stiffness in [{KE_RANGE[0]:g}, {KE_RANGE[1]:g}] "
                             f"N/m, got {stiffness!r}")
        if not (0.0 < forgetting <= 1.0):
            raise InputError(f"forgetting: expected a number in (0, 1], got {forgetting!r}")
        self.known = known
        self.initial_compliance = 1.0 / float(stiffness)
        self.forgetting = forgetting
        self.force_step = force_step
        self.noise_variance = position_noise**2
        self.surface_sigma = surface_sigma
        self.compliance_spread = compliance_spread
        self.reset()

    def reset(self):
        self.parameters = np.array([np.nan, self.initial_compliance])   # X_w, c_e
        self.covariance = None
        self.last_force = None
        self.samples = 0

    @property
    def started(self):
        return self.covariance is not None

    @property
    def compliance(self):
        """Current c_e = 1/k_e in m/N."""
        return float(self.parameters[1])

    @property
    def stiffness(self):
        """Current k_e estimate in N/m."""
        return 1.0 / self.compliance

    @property
    def surface(self):
        """Estimated free-surface X of the wall (NaN before contact)."""
        return float(self.parameters[0])

    def surface_position(self, force):
        """Tip X at which the wall model gives ``force``: X_w + c_e f."""
        return self.surface + self.compliance * force

    def start(self, tip_x, force):
        """First contact: X_w from the contact point, the prior about it."""
        self.parameters = np.array([tip_x - self.compliance * force, self.compliance])
        spread = 0.0 if self.known else self.compliance_spread * self.initial_compliance
        self.covariance = np.diag([self.surface_sigma**2, spread**2])
        self.last_force = force

    def assign(self, surface, compliance):
        """Take (X_w, c_e) identified elsewhere (the model-based estimator) instead of the RLS."""
        self.parameters = np.array([float(surface), float(np.clip(compliance,
                                                                   *COMPLIANCE_RANGE))])
        if self.covariance is None:
            self.covariance = np.zeros((2, 2))

    def update(self, tip_x, force):
        """Add one (tip X, estimated normal force) sample; returns True when it was used."""
        if not self.started:
            self.start(tip_x, force)
            return True
        if abs(force - self.last_force) < self.force_step:
            return False
        regressor = np.array([1.0, force])
        gain_vector = self.covariance @ regressor
        gain_vector /= self.forgetting * self.noise_variance + regressor @ gain_vector
        self.parameters = self.parameters + gain_vector * (tip_x - regressor @ self.parameters)
        self.covariance = (self.covariance - np.outer(gain_vector, regressor @ self.covariance)) \
            / self.forgetting
        self.parameters[1] = min(max(float(self.parameters[1]), COMPLIANCE_RANGE[0]),
                                 COMPLIANCE_RANGE[1])     # np.clip costs ~3 us on a number
        self.last_force = force
        self.samples += 1
        return True
