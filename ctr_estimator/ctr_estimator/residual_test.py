"""The model-based estimator's residual tests: outlier gate and model-mismatch flag.

Under the estimator's model the normalised innovations r_k = nu_k / sqrt(S_k) of its Kalman
filter are white and N(0, 1), and the pose residual that no normal force explains is chi^2 with
the tracker's remaining degrees of freedom; their sum, the NIS, is chi^2 with ``dof``. Three
statistics are tested, each N(0, 1) or nearly so under the model, against
:data:`MISMATCH_SIGMAS` (a false alarm per test of about 6e-7):

* the **mean** innovation, sqrt(n) * mean(r) ~ N(0, 1): a slowly varying bias that the still-wall
  model cannot follow (a wall that moves, an EI off by a few per cent while the force ramps,
  friction) keeps the innovations on one side for many samples, long before it raises their
  mean square; the recursive estimate of a still wall averages over the whole contact, so the
  bias stays in the innovations instead of being absorbed;
* the **mean NIS**, mean(NIS) - dof over its standard deviation sqrt(2 dof / n): a residual the
  normal force cannot explain (a tilted wall, a tip moment);
* the **score of a force scale** since contact, T = sum r_k g_k / sqrt(sum g_k^2): the score
  test of z = (1 + delta) F against delta = 0, g_k = dnu_k/d(delta) / sqrt(S_k) the sensitivity of
  the innovation to a scale the filter does not have (the estimator computes it). A tube EI
  off by a few per cent scales the force the tracker sees but not the one the joints and the
  wall give; the still-wall filter absorbs the mean of that difference, not its growth with
  the force. g_k depends on past samples only, so T is N(0, 1) under the model whatever g is;
  its mean under a scale error delta is delta sqrt(sum g_k^2), which grows with the force range
  covered (it cannot flag an EI error before the force has varied by ~5 / delta per-sample
  sigmas).

A sample whose NIS is above the chi^2 gate is an outlier (dropped); more than a fifth of a window
dropped is a mismatch too.
"""
import math
from collections import deque

#: chi^2 gates at 1 - 1e-4 for 2 and 3 degrees of freedom (outlier rejection).
GATE = {2: 18.42, 3: 21.11}
#: A window statistic this many of its standard deviations from its mean flags a mismatch.
MISMATCH_SIGMAS = 5.0
#: Fewest samples in a window before it is tested.
MIN_WINDOW = 20
#: More than this share of a window's samples gated out flags a mismatch.
MAX_REJECTED = 0.2


class ResidualTest:
    """Windowed tests on the filter's innovations (see the module docstring).

    Parameters
    ----------
    window : int
        Samples per window (>= :data:`MIN_WINDOW`).
    dof : int
        Degrees of freedom of the tracked pose (2 position only, 3 with the angle).
    """

    def __init__(self, window: int, dof: int):
        self.window = max(int(window), MIN_WINDOW)
        self.dof = int(dof)
        self.gate = GATE[self.dof]
        self.mismatch = False
        self._innovations = deque()
        self._nis = deque()
        self._rejected = deque()
        self._sum_innovation = 0.0
        self._sum_nis = 0.0
        self._count_rejected = 0
        self._score = 0.0
        self._score_information = 0.0

    def add(self, normalised: float, nis: float, sensitivity: float = 0.0) -> bool:
        """One sample's normalised innovation, NIS and normalised scale sensitivity g_k;
        False when the gate drops the sample."""
        accepted = nis <= self.gate
        self._rejected.append(not accepted)
        self._count_rejected += not accepted
        if len(self._rejected) > self.window:
            self._count_rejected -= self._rejected.popleft()
        if accepted:
            self._innovations.append(normalised)
            self._nis.append(nis)
            self._sum_innovation += normalised
            self._sum_nis += nis
            if len(self._nis) > self.window:
                self._sum_innovation -= self._innovations.popleft()
                self._sum_nis -= self._nis.popleft()
            self._score += normalised * sensitivity
            self._score_information += sensitivity * sensitivity
        if not self.mismatch and len(self._rejected) >= self.window:
            self._check()
        return accepted

    def statistics(self) -> tuple:
        """(mean-innovation z, mean-NIS z, scale score T); 0 while the window is short."""
        count = len(self._nis)
        if count < MIN_WINDOW:
            return 0.0, 0.0, 0.0
        mean_z = self._sum_innovation / math.sqrt(count)
        nis_z = (self._sum_nis / count - self.dof) / math.sqrt(2.0 * self.dof / count)
        score = self._score / math.sqrt(self._score_information) \
            if self._score_information > 0.0 else 0.0
        return mean_z, nis_z, score

    def _check(self):
        if self._count_rejected > MAX_REJECTED * len(self._rejected):
            self.mismatch = True
            return
        mean_z, nis_z, score = self.statistics()
        self.mismatch = max(abs(mean_z), nis_z, abs(score)) > MISMATCH_SIGMAS
