"""Free-space tare: the zero-force offset of the tracked pose, learned before contact.

A tracker with a bias, or a model whose unloaded tip is off (a precurvature 1 % off moves it by
~70 um), reads a deflection, hence a force, where there is none. Before contact the tip is free
(a scenario refuses a start pressed into the wall), so the mean of the first n fresh samples of
(tracked pose - the model's unloaded tip) is that offset, with standard deviation sigma / sqrt(n)
per component; every later pose is corrected by it. While the tare is learning, the estimator
reports an unbounded sigma, and the controller holds (``uncertain``): the tip does not move
toward the wall before the offset is known.
"""
import math

import numpy as np

from ctr_sim.validate import number

from .wrench import WrenchEstimate

#: Longest tare, s (beyond a second the joints' own drift would matter more than the noise).
MAX_TARE = 2.0


class FreeSpaceTare:
    """Mean pose residual of the first ``samples`` fresh free-space samples.

    Parameters
    ----------
    samples : int
        Samples to average (0: no tare, the offset is zero).
    position_only : bool
        The tracker gives no angle: the angle offset stays 0.
    """

    def __init__(self, samples: int, position_only: bool = False):
        self.samples = int(samples)
        self.position_only = bool(position_only)
        self.reset()

    @classmethod
    def over(cls, duration: float, rate: float, position_only: bool = False):
        """A tare over ``duration`` s of a tracker giving ``rate`` samples per second."""
        duration = number(duration, "tare", 0.0, MAX_TARE, unit="s")
        return cls(int(round(duration * rate)), position_only)

    def reset(self):
        self._sum = np.zeros(3)
        self.count = 0
        self.offset = np.zeros(3)

    @property
    def learning(self) -> bool:
        """Samples are still being averaged (the offset is not known yet)."""
        return self.count < self.samples

    def add(self, residual) -> None:
        """One fresh free-space sample's tracked pose minus the model's unloaded tip."""
        residual = np.array(residual, dtype=float)
        if self.position_only or not np.isfinite(residual[2]):
            residual[2] = 0.0
        self._sum += residual
        self.count += 1
        if not self.learning:
            self.offset = self._sum / self.count

    def apply(self, pose) -> np.ndarray:
        """The pose corrected by the offset (the offset is zero until the tare is done)."""
        return np.asarray(pose, dtype=float) - self.offset


def learning_estimate(method: str, stiffness, deflection) -> WrenchEstimate:
    """The estimate while the tare learns: no force known yet, sigma unbounded (the controller
    holds), with the unloaded tube's ``stiffness`` and the measured ``deflection``."""
    return WrenchEstimate(np.zeros(3), stiffness, deflection, True,
                          "free-space tare, learning the zero-force offset", method,
                          covariance=np.diag([math.inf, math.inf, 0.0]), normal_sigma=math.inf)
