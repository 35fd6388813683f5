"""Tube description: arc length, flexural rigidity EI(s) and precurvature 1/r(s), as in Eq. (2.2).

Users write a tube as YAML in SI units::

    length: 0.027              # m, total arc length S
    youngs_modulus: 71.0e9     # Pa          } or flexural_rigidity: 8.88e-5 (N m^2)
    outer_diameter: 0.406e-3   # m           } or flexural_rigidity: {base: ..., tip: ...}
    inner_diameter: 0.203e-3   # m
    radius_of_curvature: 0.027 # m; null = straight; {base: 0.027, tip: 0.009} = linear in s

Both EI(s) and r(s) are linear in arc length s from the base (s = 0) to the tip (s = S), which
covers every case study of Ch. 2.4 (Eq. 2.3 with constant, linear-radius and linear-EI tubes).
"""
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .validate import InputError, number, read_yaml, shipped_names, shipped_or_path

#: Arc lengths accepted, in m: up to a 2 m catheter, down to the shortest exposed part (1 um).
LENGTH_RANGE = (1e-6, 2.0)
#: q3 may exceed the tube length by this factor (rounding), and is then the tube length.
LENGTH_SLACK = 1.0 + 1e-12
#: Most precurvature, as the unloaded bending angle S / r_min in rad (two full turns): a radius
#: below S / MAX_PRECURVATURE_ANGLE is refused, as the RK4 steps it would need grow like S / r.
MAX_PRECURVATURE_ANGLE = 4.0 * math.pi

_KNOWN_KEYS = {"name", "length", "youngs_modulus", "outer_diameter", "inner_diameter",
               "flexural_rigidity", "radius_of_curvature"}


def _positive(value, field):
    return number(value, field, 0.0, low_open=True)


def _profile(value, field):
    """A positive quantity that is constant (a number) or linear in s ({base: .., tip: ..})."""
    if isinstance(value, dict):
        unknown = set(value) - {"base", "tip"}
        if unknown or set(value) != {"base", "tip"}:
            raise InputError(f"{field}: expected a number or {{base: number, tip: number}}, "
                             f"got keys {sorted(value)}")
        return _positive(value["base"], f"{field}.base"), _positive(value["tip"], f"{field}.tip")
    constant = _positive(value, field)
    return constant, constant


@dataclass(frozen=True)
class Tube:
    """A planar, initially curved tube clamped at s = 0 (Fig. 2.2).

    Parameters
    ----------
    length : float
        Arc length S in m.
    flexural_rigidity_base, flexural_rigidity_tip : float
        EI at s = 0 and s = S in N m^2; EI(s) is linear in between.
    radius_base, radius_tip : float or None
        Radius of precurvature r at s = 0 and s = S in m, linear in between; None for straight.
    name : str
        Free-form label.
    """

    length: float
    flexural_rigidity_base: float
    flexural_rigidity_tip: float
    radius_base: float | None = None
    radius_tip: float | None = None
    name: str = ""

    def __post_init__(self):
        number(self.length, "length", *LENGTH_RANGE, unit="m")
        _positive(self.flexural_rigidity_base, "flexural_rigidity.base")
        _positive(self.flexural_rigidity_tip, "flexural_rigidity.tip")
        if (self.radius_base is None) != (self.radius_tip is None):
            raise InputError("radius_of_curvature: give both base and tip, or neither (straight)")
        if self.radius_base is not None:
            least = self.length / MAX_PRECURVATURE_ANGLE
            for end in ("base", "tip"):
                number(getattr(self, f"radius_{end}"), f"radius_of_curvature.{end}", least,
                       unit=f"m (length / {MAX_PRECURVATURE_ANGLE:.4g}: at most two turns)")

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict) -> "Tube":
        """Build a tube from the YAML mapping; every field is validated with a named error."""
        if not isinstance(data, dict):
            raise InputError(f"tube: expected a mapping of fields, got {type(data).__name__}")
        unknown = set(data) - _KNOWN_KEYS
        if unknown:
            raise InputError(f"tube: unknown field(s) {sorted(unknown)}; known fields are "
                             f"{sorted(_KNOWN_KEYS)}")
        if "length" not in data:
            raise InputError("length: required (total arc length S in m)")
        length = number(data["length"], "length", *LENGTH_RANGE, unit="m")
        material = {"youngs_modulus", "outer_diameter", "inner_diameter"} & set(data)
        if "flexural_rigidity" in data:
            if material:
                raise InputError(f"flexural_rigidity: give it or {sorted(material)}, not both")
            ei_base, ei_tip = _profile(data["flexural_rigidity"], "flexural_rigidity")
        else:
            missing = {"youngs_modulus", "outer_diameter"} - material
            if missing:
                raise InputError(f"{' and '.join(sorted(missing, reverse=True))}: required "
                                 "unless flexural_rigidity is given")
            modulus = _positive(data["youngs_modulus"], "youngs_modulus")
            outer = _positive(data["outer_diameter"], "outer_diameter")
            inner = number(data.get("inner_diameter", 0.0), "inner_diameter")
            if inner < 0.0 or inner >= outer:
                raise InputError(f"inner_diameter: expected 0 <= inner_diameter < outer_diameter "
                                 f"({outer!r} m), got {inner!r}")
            ei_base = ei_tip = modulus * math.pi * (outer**4 - inner**4) / 64.0
        radius = data.get("radius_of_curvature")
        r_base, r_tip = (None, None) if radius is None else _profile(radius, "radius_of_curvature")
        name = data.get("name", "")
        if not isinstance(name, str):
            raise InputError(f"name: expected a string, got {name!r}")
        return cls(length, ei_base, ei_tip, r_base, r_tip, name)

    @classmethod
    def from_yaml(cls, path) -> "Tube":
        """Read a tube YAML file (see the module docstring for the format)."""
        return read_yaml(path, cls.from_dict)

    def to_dict(self) -> dict:
        """The YAML mapping that ``from_dict`` reads back to an equal tube."""
        def profile(base, tip):
            return base if base == tip else {"base": base, "tip": tip}

        data = {"length": self.length,
                "flexural_rigidity": profile(self.flexural_rigidity_base,
                                             self.flexural_rigidity_tip),
                "radius_of_curvature": (None if self.radius_base is None
                                        else profile(self.radius_base, self.radius_tip))}
        if self.name:
            data["name"] = self.name
        return data

    # -- profiles -------------------------------------------------------------------------------
    @property
    def is_straight(self) -> bool:
        return self.radius_base is None

    def flexural_rigidity(self, s) -> np.ndarray:
        """EI(s) in N m^2."""
        return _along(self.flexural_rigidity_base, self.flexural_rigidity_tip, self.length,
                      np.asarray(s, dtype=float))

    def precurvature(self, s) -> np.ndarray:
        """1/r(s) in 1/m (zero for a straight tube)."""
        s = np.asarray(s, dtype=float)
        if self.is_straight:
            return np.zeros_like(s)
        return 1.0 / _along(self.radius_base, self.radius_tip, self.length, s)

    def exposed(self, exposed_length: float) -> "Tube":
        """The distal ``exposed_length`` of this tube as a tube of its own (Ch. 4.1.1, q3).

        The exposed part keeps the precurvature and EI of the tube's last metres, so its base
        values are those of this tube at s = S - exposed_length.
        """
        length = self.length
        if not (isinstance(exposed_length, float) and
                0.0 < exposed_length <= length * LENGTH_SLACK):
            exposed_length = number(exposed_length, "q3", 0.0, length * LENGTH_SLACK,
                                    low_open=True, unit="m (the tube length)")
        exposed_length = min(float(exposed_length), length)
        start = length - exposed_length      # a float: _along without numpy's overhead
        radius_base = None if self.is_straight else \
            _along(self.radius_base, self.radius_tip, length, start)
        # a part of a valid tube is valid (EI and radius in their ranges, a shorter length):
        # not checked again, since the robot and the estimator cut one every tick q3 moves
        part = object.__new__(Tube)
        for name, value in (("length", exposed_length),
                            ("flexural_rigidity_base", _along(
                                self.flexural_rigidity_base, self.flexural_rigidity_tip, length,
                                start)),
                            ("flexural_rigidity_tip", self.flexural_rigidity_tip),
                            ("radius_base", radius_base), ("radius_tip", self.radius_tip),
                            ("name", self.name)):
            object.__setattr__(part, name, value)
        return part

    def kernel_parameters(self) -> np.ndarray:
        """Packed parameters for the compiled integrator: [S, EI0, dEI/ds, r0, dr/ds, curved]."""
        ei_slope = (self.flexural_rigidity_tip - self.flexural_rigidity_base) / self.length
        if self.is_straight:
            return np.array([self.length, self.flexural_rigidity_base, ei_slope, 1.0, 0.0, 0.0])
        r_slope = (self.radius_tip - self.radius_base) / self.length
        return np.array([self.length, self.flexural_rigidity_base, ei_slope,
                         self.radius_base, r_slope, 1.0])


def _along(base, tip, length, s):
    """A profile linear in arc length, ``base`` at s = 0 and ``tip`` at s = ``length``, at s."""
    return base + (tip - base) / length * s


TUBE_DIR = Path(__file__).parent / "data" / "tubes"


def shipped_tubes() -> list[str]:
    """Names of the tube files shipped with ctr_sim (the case studies of Ch. 2.4)."""
    return shipped_names(TUBE_DIR)


def load_tube(name_or_path) -> Tube:
    """A tube from a YAML path, or by the name of a shipped file (e.g. ``ctr_inner``)."""
    return Tube.from_yaml(shipped_or_path(name_or_path, TUBE_DIR, "tube", "tube"))


def inner_tube() -> Tube:
    """The inner tube of the eye-surgery CTR of Table 2.4 (nitinol, E = 71 GPa)."""
    return load_tube("ctr_inner")
