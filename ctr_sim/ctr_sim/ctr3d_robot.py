"""Robot file of the spatial multi-tube CTR: tubes innermost first, validated field by field.

Users write a robot as YAML in SI units::

    name: two-tube CTR
    tubes:                        # innermost first
      - length: 0.20              # m
        straight_length: 0.10     # m (default 0): the precurved part is the distal 0.10 m
        youngs_modulus: 58.0e9    # Pa } or flexural_rigidity: (N m^2, constant)
        outer_diameter: 1.0e-3    # m  }
        inner_diameter: 0.8e-3    # m  }
        radius_of_curvature: 0.10 # m; null = straight; {base, tip} = linear over the curved part
        poissons_ratio: 0.33      # default 0.33; or shear_modulus: (Pa)
      - ...

Every tube entry takes the fields of the tube file (:mod:`ctr_sim.tube`) and the three above.
The torsional rigidity is G J with J = pi (OD^4 - ID^4) / 32 and G = E / (2 (1 + nu)) unless
``shear_modulus`` is given; with ``flexural_rigidity`` it is EI / (1 + nu) (the same for a
circular tube of any wall).
"""
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from ._ctr3d_kernels import CURVE_START, CURVED, EI, END, GJ, RADIUS, RADIUS_SLOPE
from .tube import Tube
from .validate import InputError, number, read_yaml, shipped_names, shipped_or_path

DEFAULT_POISSONS_RATIO = 0.33
_ROBOT_KEYS = {"name", "tubes"}
_SPATIAL_KEYS = {"straight_length", "poissons_ratio", "shear_modulus"}
ROBOT_DIR = Path(__file__).parent / "data" / "robots"


@dataclass(frozen=True)
class SpatialTube:
    """One tube of the spatial robot (all SI).

    Parameters
    ----------
    length : float
        Total arc length in m.
    straight_length : float
        Proximal straight part in m; the distal ``length - straight_length`` is precurved.
    flexural_rigidity, torsional_rigidity : float
        EI and GJ in N m^2.
    radius_base, radius_tip : float or None
        Radius of precurvature at the start and end of the precurved part (linear in between),
        None for a straight tube.
    outer_diameter, inner_diameter : float or None
        For the nesting check (None when the file gives ``flexural_rigidity``).
    name : str
    """

    length: float
    straight_length: float
    flexural_rigidity: float
    torsional_rigidity: float
    radius_base: float | None = None
    radius_tip: float | None = None
    outer_diameter: float | None = None
    inner_diameter: float | None = None
    name: str = ""

    @property
    def is_straight(self) -> bool:
        return self.radius_base is None

    @property
    def curved_length(self) -> float:
        return 0.0 if self.is_straight else self.length - self.straight_length

    def precurvature(self, sigma):
        """kappa (1/m) at the tube's own arc length ``sigma`` from its proximal end."""
        sigma = np.asarray(sigma, dtype=float)
        if self.is_straight:
            return np.zeros_like(sigma)
        slope = (self.radius_tip - self.radius_base) / self.curved_length
        along = sigma - self.straight_length
        return np.where(along >= 0.0, 1.0 / (self.radius_base + slope * np.maximum(along, 0.0)),
                        0.0)

    @classmethod
    def from_dict(cls, data, field="tube"):
        """Build a tube from one entry of ``tubes:``; errors name ``field.<key>``."""
        if not isinstance(data, dict):
            raise InputError(f"{field}: expected a mapping of tube fields, got "
                             f"{type(data).__name__}")
        try:
            planar = Tube.from_dict({k: v for k, v in data.items() if k not in _SPATIAL_KEYS})
        except InputError as err:
            raise InputError(f"{field}.{err}") from None
        if planar.flexural_rigidity_base != planar.flexural_rigidity_tip:
            raise InputError(f"{field}.flexural_rigidity: the robot file takes a constant EI")
        straight = number(data.get("straight_length", 0.0), f"{field}.straight_length", 0.0,
                          planar.length, unit="m (the tube length)")
        if planar.radius_base is not None and straight >= planar.length:
            raise InputError(f"{field}.straight_length: expected < length ({planar.length!r} m) "
                             "for a precurved tube")
        return cls(planar.length, straight, planar.flexural_rigidity_base,
                   _torsional_rigidity(data, planar.flexural_rigidity_base, field),
                   planar.radius_base, planar.radius_tip,
                   *_diameters(data), planar.name)


def _diameters(data):
    """(OD, ID) when the file gives the material (already checked by Tube), else (None, None)."""
    if "outer_diameter" not in data:
        return None, None
    return float(data["outer_diameter"]), float(data.get("inner_diameter", 0.0))


def _torsional_rigidity(data, flexural_rigidity, field):
    if "poissons_ratio" in data and "shear_modulus" in data:
        raise InputError(f"{field}.shear_modulus: give it or poissons_ratio, not both")
    if "shear_modulus" in data:
        if "youngs_modulus" not in data:
            raise InputError(f"{field}.shear_modulus: needs youngs_modulus and the diameters "
                             "(with flexural_rigidity give poissons_ratio)")
        shear = number(data["shear_modulus"], f"{field}.shear_modulus", 0.0, low_open=True,
                       unit="Pa")
        outer, inner = float(data["outer_diameter"]), float(data.get("inner_diameter", 0.0))
        return shear * math.pi * (outer**4 - inner**4) / 32.0
    ratio = number(data.get("poissons_ratio", DEFAULT_POISSONS_RATIO),
                   f"{field}.poissons_ratio", -1.0, 0.5, low_open=True)
    return flexural_rigidity / (1.0 + ratio)


@dataclass(frozen=True)
class SpatialRobot:
    """Concentric tubes, innermost first.

    Parameters
    ----------
    tubes : tuple of SpatialTube
    name : str
    """

    tubes: tuple
    name: str = ""

    def __hash__(self):
        # hashed on every solve (the grids are cached per robot): compute it once
        return self._hash

    @cached_property
    def _hash(self):
        return hash((self.tubes, self.name))

    def __post_init__(self):
        if not self.tubes:
            raise InputError("tubes: expected at least one tube")
        for i, (inner, outer) in enumerate(zip(self.tubes[:-1], self.tubes[1:])):
            if inner.outer_diameter is not None and outer.inner_diameter is not None \
                    and inner.outer_diameter > outer.inner_diameter:
                raise InputError(
                    f"tubes[{i + 1}].inner_diameter: expected >= the outer_diameter of tubes[{i}] "
                    f"({inner.outer_diameter!r} m; tubes are listed innermost first), got "
                    f"{outer.inner_diameter!r}")

    @classmethod
    def from_dict(cls, data) -> "SpatialRobot":
        """Build a robot from the YAML mapping; every field is validated with a named error."""
        if not isinstance(data, dict):
            raise InputError(f"robot: expected a mapping with 'tubes', got {type(data).__name__}")
        unknown = set(data) - _ROBOT_KEYS
        if unknown:
            raise InputError(f"robot: unknown field(s) {sorted(unknown)}; known fields are "
                             f"{sorted(_ROBOT_KEYS)}")
        tubes = data.get("tubes")
        if not isinstance(tubes, list) or not tubes:
            raise InputError("tubes: required, a list of tube entries (innermost first)")
        name = data.get("name", "")
        if not isinstance(name, str):
            raise InputError(f"name: expected a string, got {name!r}")
        return cls(tuple(SpatialTube.from_dict(entry, f"tubes[{i}]")
                         for i, entry in enumerate(tubes)), name)

    @classmethod
    def from_yaml(cls, path) -> "SpatialRobot":
        """Read a robot YAML file (see the module docstring for the format)."""
        return read_yaml(path, cls.from_dict)

    def kernel_table(self, beta) -> np.ndarray:
        """Packed tube table for the compiled kernels, arc lengths in the base frame."""
        table = np.zeros((len(self.tubes), 7))
        for i, (tube, b) in enumerate(zip(self.tubes, beta)):
            table[i, EI] = tube.flexural_rigidity
            table[i, GJ] = tube.torsional_rigidity
            table[i, CURVE_START] = b + tube.straight_length
            table[i, END] = b + tube.length
            if not tube.is_straight:
                table[i, RADIUS] = tube.radius_base
                table[i, RADIUS_SLOPE] = (tube.radius_tip - tube.radius_base) / tube.curved_length
                table[i, CURVED] = 1.0
        return table


def shipped_robots() -> list:
    """Names of the robot files shipped with ctr_sim."""
    return shipped_names(ROBOT_DIR)


def load_robot(name_or_path) -> SpatialRobot:
    """A robot from a YAML path, or by the name of a shipped file (e.g. ``two_tube``)."""
    return SpatialRobot.from_yaml(shipped_or_path(name_or_path, ROBOT_DIR, "robot", "robot"))
