"""RK4 grids of the spatial CTR: a node at every section boundary, steps sized per section.

A section is an arc-length interval over which the tubes present and their precurved parts do
not change (tube ends, starts of precurved parts and point forces bound it). Each section gets
enough RK4 steps that the backbone turns at most ``step_angle`` per step, bounded by the largest
precurvature present there plus the curvature the load can add, and at least its share of
``steps`` over the whole robot. Grids are cached by robot, beta and step counts, so a loop at
fixed beta builds them once.
"""
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import _ctr3d_kernels as kernels

#: RK4 steps, over the whole robot, of the unloaded shot that gives Newton's first guess.
GUESS_STEPS = 8


@lru_cache(maxsize=256)
def kernel_table(robot, beta):
    """The robot's kernel table at ``beta`` (a tuple), read-only and cached."""
    table = robot.kernel_table(beta)
    table.flags.writeable = False
    return table


@lru_cache(maxsize=256)
def smallest_flexural_rigidity(robot) -> float:
    """The smallest EI of the robot's tubes (N m^2): it bounds the curvature a load adds."""
    return min(t.flexural_rigidity for t in robot.tubes)


@dataclass(frozen=True)
class Sections:
    """Boundaries (0 .. tip), the largest precurvature in each section and the tip tube."""

    knots: tuple
    precurvature: tuple
    tip_tube: int

    @property
    def length(self) -> float:
        return self.knots[-1]


@lru_cache(maxsize=1024)
def sections(robot, beta, point_s) -> Sections:
    """The sections of ``robot`` at ``beta`` with point forces at ``point_s`` (tuples)."""
    table = kernel_table(robot, beta)
    ends = table[:, kernels.END]
    tip_tube = int(np.argmax(ends))  # ties: the innermost of them carries the tip
    length = float(ends[tip_tube])
    knots = np.concatenate(([0.0, length], table[:, kernels.CURVE_START], ends, point_s))
    knots = np.unique(knots[(knots >= 0.0) & (knots <= length)])
    largest = []
    for start, stop in zip(knots[:-1], knots[1:]):
        mid = 0.5 * (start + stop)
        curved = (table[:, kernels.END] > mid) & (table[:, kernels.CURVED] > 0.0) & \
            (table[:, kernels.CURVE_START] < mid)
        ends_of_section = np.array([[start], [stop]]) - table[curved, kernels.CURVE_START]
        radius = table[curved, kernels.RADIUS] + table[curved, kernels.RADIUS_SLOPE] * \
            ends_of_section
        largest.append(float(1.0 / radius.min()) if curved.any() else 0.0)
    return Sections(tuple(knots.tolist()), tuple(largest), tip_tube)


def section_steps(parts: Sections, load_curvature: float, steps: int,
                  step_angle: float) -> tuple:
    """RK4 steps of each section (see the module docstring)."""
    counts = []
    for start, stop, kappa in zip(parts.knots[:-1], parts.knots[1:], parts.precurvature):
        width = stop - start
        counts.append(max(1, math.ceil(width * (kappa + load_curvature) / step_angle - 1e-9),
                          math.ceil(width * steps / parts.length - 1e-9)))
    return tuple(counts)


def _nodes(knots, counts, extra=()):
    pieces = [np.array([knots[0]])]
    for start, stop, count in zip(knots[:-1], knots[1:], counts):
        pieces.append(np.linspace(start, stop, count + 1)[1:])
    grid = np.unique(np.concatenate(pieces + [np.asarray(extra, dtype=float)]))
    grid[-1] = knots[-1]
    return grid


@dataclass(frozen=True)
class Layout:
    """Grid, the indices of the requested arc lengths (or of the tip), and the guess grid."""

    grid: np.ndarray
    index: np.ndarray
    coarse_grid: np.ndarray


@lru_cache(maxsize=1024)
def layout(parts: Sections, counts: tuple, s_eval) -> Layout:
    """Grids for these sections and step counts; ``s_eval`` (tuple or None) become nodes."""
    requested = () if s_eval is None else s_eval
    grid = _nodes(parts.knots, counts, requested)
    index = np.searchsorted(grid, np.array(requested if s_eval is not None else
                                           (parts.length,)))
    coarse = _nodes(parts.knots, section_steps(parts, 0.0, GUESS_STEPS, math.inf))
    for array in (grid, index, coarse):
        array.flags.writeable = False
    return Layout(grid, index, coarse)
