"""Touch-down detection that tracker noise cannot fake.

The thesis declares contact when the estimated normal force reaches a threshold (20 uN). With a
noisy tracker a single estimate crosses it by chance within milliseconds. :class:`Touchdown`
averages the last n estimates, n just large enough that the confidence band of the mean is the
size of the threshold (n = ceil((z sigma / threshold)^2), at most ``max_window``), and declares
contact when the *lower* confidence bound of that mean reaches the threshold; it releases when
the *upper* bound falls below half of it. A noise-free estimate (sigma = 0) gives n = 1 and the
thesis's rule exactly.
"""
import math
from collections import deque

from ctr_sim.validate import number

#: Longest averaging window, samples: at 1 kHz 64 ms, so that a hard wall (force rising at
#: ~20 mN/s at the approach speed) is detected within ~1.3 mN.
MAX_WINDOW = 64


class Touchdown:
    """Contact / no-contact decision on a stream of (force, sigma) estimates.

    Parameters
    ----------
    threshold : float
        Normal force (N) at which contact is declared.
    confidence : float
        z of the confidence bounds (3: a false touch-down per sample at most 1.3e-3).
    max_window : int
    """

    def __init__(self, threshold: float, confidence: float = 3.0, max_window: int = MAX_WINDOW):
        self.threshold = number(threshold, "contact_threshold", 0.0, low_open=True, unit="N")
        self.confidence = number(confidence, "touchdown_confidence", 0.0, 10.0)
        self.max_window = int(max_window)
        self.reset()

    def reset(self):
        self.samples = deque(maxlen=self.max_window)
        self.in_contact = False
        self.mean = 0.0
        self.mean_sigma = 0.0

    def window(self, sigma: float) -> int:
        """Samples averaged at this noise level."""
        if not sigma > 0.0:
            return 1
        wanted = (self.confidence * sigma / self.threshold) ** 2
        return int(min(max(math.ceil(wanted), 1), self.max_window))

    def update(self, force: float, sigma: float, fresh: bool = True) -> bool:
        """Add an estimate (a repeated one, ``fresh`` False, adds nothing); returns in_contact."""
        if fresh or not self.samples:
            self.samples.append(float(force))
        count = min(self.window(sigma), len(self.samples))
        recent = list(self.samples)[-count:]
        self.mean = sum(recent) / count
        self.mean_sigma = sigma / math.sqrt(count) if sigma > 0.0 else 0.0
        band = self.confidence * self.mean_sigma
        if not self.in_contact and self.mean - band >= self.threshold:
            self.in_contact = True
        elif self.in_contact and self.mean + band < 0.5 * self.threshold:
            self.in_contact = False
        return self.in_contact
