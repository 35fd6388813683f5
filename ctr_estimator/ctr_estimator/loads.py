"""Sets of tip loads (wrenches) over which a PRB model is fitted and checked (Ch. 2.4).

A :class:`LoadGrid` is the product of force magnitudes, force directions and tip moments, as in
the thesis: 11 magnitudes in [0, 7.5] mN x 20 directions on [0, 2 pi) x 31 moments in
[0, 200] mN.mm = 6820 loads (Ch. 2.4.2). Wrenches are (fx, fy, m_t) = (f cos psi, f sin psi, m)
in the tube base frame, SI units.
"""
import math
from dataclasses import dataclass

import numpy as np

from ctr_sim.validate import InputError

DEFAULT_FORCES = (0.0, 7.5e-3, 11)     # N
DEFAULT_ANGLES = 20                    # evenly on [0, 2 pi)
DEFAULT_MOMENTS = (0.0, 200e-6, 31)    # N m
#: Most loads in one set (about 12 us of rod solve each, times the DoF work of the fit): 30 x
#: the thesis grid. The load sizes are bounded by ctr_sim.rod.load_limits.
MAX_LOADS = 200_000


def parse_range(text, field: str) -> np.ndarray:
    """Read ``"A:B:N"`` (N evenly spaced values from A to B inclusive) or a single number."""
    parts = str(text).split(":")
    try:
        if len(parts) == 1:
            values = np.array([float(parts[0])])
        elif len(parts) == 3:
            count = int(parts[2])
            if not 1 <= count <= MAX_LOADS:
                raise ValueError
            values = np.linspace(float(parts[0]), float(parts[1]), count)
        else:
            raise ValueError
    except ValueError:
        raise InputError(f"{field}: expected START:STOP:COUNT (COUNT in [1, {MAX_LOADS}]) or a "
                         f"number, "
                         f"got {text!r}") from None
    if not np.all(np.isfinite(values)):
        raise InputError(f"{field}: expected finite numbers, got {text!r}")
    return values


def _vector(values, field):
    values = np.atleast_1d(np.asarray(values, dtype=float))
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values)):
        raise InputError(f"{field}: expected a non-empty list of finite numbers")
    return values


@dataclass(frozen=True)
class LoadGrid:
    """Product grid of force magnitudes (N), force angles psi (rad) and tip moments (N m).

    Magnitudes may be negative (a force along psi + pi); the catheter study uses that.
    """

    forces: np.ndarray
    angles: np.ndarray
    moments: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "forces", _vector(self.forces, "forces"))
        object.__setattr__(self, "angles", _vector(self.angles, "angles"))
        object.__setattr__(self, "moments", _vector(self.moments, "moments"))
        if self.size > MAX_LOADS:
            raise InputError(f"loads: expected at most {MAX_LOADS} loads (forces x angles x "
                             f"moments), got {self.size}")

    @classmethod
    def default(cls) -> "LoadGrid":
        """11 x 20 x 31 = 6820 loads, f in [0, 7.5] mN, m_t in [0, 200] mN.mm (Ch. 2.4.2)."""
        return cls.from_spec()

    @classmethod
    def from_spec(cls, forces=DEFAULT_FORCES, angles=DEFAULT_ANGLES, moments=DEFAULT_MOMENTS,
                  angle_span: float = 2.0 * math.pi) -> "LoadGrid":
        """Build from ``(start, stop, count)`` tuples or ``"A:B:N"`` strings.

        ``angles`` is a count of directions evenly spaced on [0, angle_span).
        """
        def values(spec, field):
            if isinstance(spec, str):
                return parse_range(spec, field)
            start, stop, count = spec
            if not 1 <= int(count) <= MAX_LOADS:
                raise InputError(f"{field}: expected a count in [1, {MAX_LOADS}], got {count!r}")
            return np.linspace(float(start), float(stop), int(count))

        try:
            count = int(angles)
        except (TypeError, ValueError):
            raise InputError(f"angles: expected a count of directions >= 1, got {angles!r}") \
                from None
        if not 1 <= count <= MAX_LOADS or count != float(angles):
            raise InputError(f"angles: expected a count of directions in [1, {MAX_LOADS}], "
                             f"got {angles!r}")
        return cls(values(forces, "forces"), angle_span * np.arange(count) / count,
                   values(moments, "moments"))

    @property
    def size(self) -> int:
        return self.forces.size * self.angles.size * self.moments.size

    @property
    def wrenches(self) -> np.ndarray:
        """(size, 3) array of (fx, fy, m_t), force magnitude slowest, moment fastest."""
        f, psi, m = np.meshgrid(self.forces, self.angles, self.moments, indexing="ij")
        return np.stack([f * np.cos(psi), f * np.sin(psi), m], axis=-1).reshape(-1, 3)

    def describe(self) -> str:
        return (f"{self.forces.size} forces in [{self.forces.min() * 1e3:g}, "
                f"{self.forces.max() * 1e3:g}] mN x {self.angles.size} angles x "
                f"{self.moments.size} moments in [{self.moments.min() * 1e6:g}, "
                f"{self.moments.max() * 1e6:g}] mN.mm = {self.size} loads")


def as_wrenches(loads) -> np.ndarray:
    """A LoadGrid, None (default grid) or an (N, 3) array of wrenches -> (N, 3) array."""
    if loads is None:
        return LoadGrid.default().wrenches
    if isinstance(loads, LoadGrid):
        return loads.wrenches
    wrenches = np.asarray(loads, dtype=float)
    if wrenches.ndim != 2 or wrenches.shape[1] != 3 or not 0 < wrenches.shape[0] <= MAX_LOADS:
        raise InputError(f"loads: expected a LoadGrid or an (N, 3) array of (fx, fy, m), got "
                         f"shape {wrenches.shape} (at most {MAX_LOADS} loads)")
    if not np.all(np.isfinite(wrenches)):
        raise InputError("loads: expected finite wrenches")
    return wrenches
