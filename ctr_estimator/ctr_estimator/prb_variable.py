"""PRB model of a tube of variable exposed length and its power-law stiffness (Ch. 2.4.5)."""
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from ctr_sim.tube import Tube
from ctr_sim.validate import InputError, number

from .loads import as_wrenches
from .prb_fit import fit_prb
from .prb_model import PRBModel, check_dof, equal_segments, rest_configuration


@dataclass(frozen=True)
class PowerLaw:
    """k = kappa * s^(-sigma), Eq. (2.18); s in m, k in N m/rad."""

    kappa: float
    sigma: float

    def __call__(self, s) -> np.ndarray:
        return self.kappa * np.asarray(s, dtype=float) ** (-self.sigma)

    @classmethod
    def fit(cls, lengths, values) -> "PowerLaw":
        """Least squares on log k = log kappa - sigma log s."""
        slope, intercept = np.polyfit(np.log(lengths), np.log(values), 1)
        return cls(float(math.exp(intercept)), float(-slope))


@dataclass(frozen=True, eq=False)
class VariableLengthPRB:
    """n-DoF PRB model of a tube whose exposed length q3 varies (Ch. 2.4.5).

    k_1(q3) and k_2(q3) (shared by joints 2..n) follow power laws, Eq. (2.18); segments are
    equal, q3 / n; the rest angles come from the unloaded exposed tube.

    Attributes
    ----------
    tube : Tube
        The whole tube; q3 exposes its distal part.
    dof : int
    k1_law, k2_law : PowerLaw
    length_range : tuple of float
        (q3_min, q3_max) in m over which the laws were fitted.
    samples : dict
        Fitted lengths, k1, k2 (and k_tip) and per-length errors (for plots and reports).
    tip_law : PowerLaw or None
        Stiffness law of an elastic tip joint (see :func:`fit_prb`); None for the thesis layout.
    """

    tube: Tube
    dof: int
    k1_law: PowerLaw
    k2_law: PowerLaw
    length_range: tuple
    samples: dict = field(default_factory=dict, compare=False)
    tip_law: PowerLaw | None = None

    def __post_init__(self):
        check_dof(self.dof)
        low, high = (float(v) for v in self.length_range)
        if not (0.0 < low <= high <= self.tube.length * (1 + 1e-12)):
            raise InputError(f"length_range: expected 0 < q3_min <= q3_max <= tube length "
                             f"({self.tube.length!r} m), got {self.length_range!r}")
        object.__setattr__(self, "length_range", (low, high))
        # a per-instance cache: the estimator asks for the same q3 every tick
        object.__setattr__(self, "_cached", functools.lru_cache(maxsize=256)(self._build))

    @property
    def tip_joint(self) -> bool:
        return self.tip_law is not None

    def stiffness_at(self, q3: float) -> np.ndarray:
        k = np.full(self.dof, float(self.k2_law(q3)))
        k[0] = float(self.k1_law(q3))
        if self.tip_law is not None:
            k[-1] = float(self.tip_law(q3))
        return k

    def check_length(self, q3: float) -> float:
        low, high = self.length_range
        tolerance = 1e-9 * high
        q3 = number(q3, "q3", low - tolerance, high + tolerance,
                    unit="m (the exposed lengths the model was fitted over)")
        return min(max(q3, low), high)

    def _build(self, q3):
        exposed = self.tube.exposed(q3)
        lengths = equal_segments(exposed, self.dof, self.tip_joint)
        rest, tip_offset = rest_configuration(exposed, lengths)
        return PRBModel(exposed, lengths, self.stiffness_at(q3), rest, tip_offset)

    def at_length(self, q3: float) -> PRBModel:
        """The PRB model of the exposed distal ``q3`` m (cached; InputError outside range)."""
        return self._cached(self.check_length(q3))


def fit_variable_length(tube: Tube, dof: int, lengths, loads=None, progress: bool = False, *,
                        tip_joint: bool = False, steps: int = 64) -> VariableLengthPRB:
    """Fit k_1, k_2 at each exposed length and the power laws of Eq. (2.18).

    Parameters
    ----------
    tube : Tube
        The whole tube; each length L exposes its distal L.
    dof : int
    lengths : array_like
        Exposed lengths in m (at least two distinct ones), each in (0, tube length].
    loads : LoadGrid or (N, 3) array, optional
        Default: the 6820-load grid.
    progress : bool
        tqdm bar over the lengths.
    tip_joint : bool
        Last joint an elastic tip joint with a power law of its own (see :func:`fit_prb`).

    Returns
    -------
    VariableLengthPRB
    """
    dof = check_dof(dof)
    lengths = np.unique(np.asarray(lengths, dtype=float).ravel())
    if lengths.size < 2 or not np.all(np.isfinite(lengths)) or lengths.min() <= 0.0 or \
            lengths.max() > tube.length * (1 + 1e-12):
        raise InputError(f"lengths: expected at least two distinct exposed lengths in "
                         f"(0, {tube.length!r}] m")
    wrenches = as_wrenches(loads)
    groups = np.minimum(np.arange(dof), 1)      # joint 1 alone, joints 2..n pooled
    if tip_joint:
        equal_segments(tube, dof, True)         # checks dof >= 2
        groups[-1] = 2                          # the tip joint has its own law
    iterator = lengths
    if progress:
        from tqdm import tqdm
        iterator = tqdm(lengths, desc=f"{dof}-DoF fits over lengths", unit="length")
    k1, k2, k_tip, errors = [], [], [], []
    for length in iterator:
        fit = fit_prb(tube.exposed(float(length)), dof, wrenches, tip_joint=tip_joint,
                      groups=groups, steps=steps)
        k = fit.model.stiffness
        k1.append(k[0])
        k2.append(k[min(1, dof - 1)])
        k_tip.append(k[-1])
        errors.append(fit.errors)
    samples = {"lengths": lengths.tolist(), "k1": k1, "k2": k2, "errors": errors}
    if tip_joint:
        samples["k_tip"] = k_tip
    return VariableLengthPRB(tube, dof, PowerLaw.fit(lengths, k1), PowerLaw.fit(lengths, k2),
                             (float(lengths.min()), float(lengths.max())), samples,
                             PowerLaw.fit(lengths, k_tip) if tip_joint else None)
