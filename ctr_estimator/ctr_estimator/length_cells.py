"""The per-length entries of a variable-length PRB estimator (Ch. 2.4.5), on a grid of q3.

Everything of a force estimate that depends on the exposed length only (the PRB model at that
length, its unloaded Jacobian and pseudo-inverses) is built once per cell of ``resolution`` m
and cached; a moving q3 can have the next cell built ahead (:meth:`LengthCells.prefetch`), and
:meth:`LengthCells.around` gives the two cells of a q3 and its weight between them for a
stiffness interpolated linearly in q3 (:meth:`LengthCells.pair` reads both; :func:`hermite`:
a field with its slope in q3, cubic).
"""
import math
import time
from collections import OrderedDict

import numpy as np

from .prb import VariableLengthPRB

#: Cells kept (the least recently used go first).
CACHE_SIZE = 128


class LengthCells:
    """Per-length entries ``build(cell, q3)`` of ``model`` on a grid of ``resolution`` m.

    A fixed-length model, or a resolution of 0, has one entry per q3 asked for (no grid).
    ``build_time`` is the s the last build took (None before one): what a prefetch costs.
    """

    def __init__(self, model, build, resolution: float):
        self.model, self.build, self.resolution = model, build, float(resolution)
        self.entries = OrderedDict()
        self.build_time = None
        self.gridded = isinstance(model, VariableLengthPRB) and self.resolution > 0.0

    def cell(self, q3):
        """q3's cell: the nearest multiple of ``resolution``, or the range's edge where that is
        outside the model's range."""
        if not self.gridded:
            return q3
        low, high = self.model.length_range
        # rounded first, then clipped: rounding may step up to half a resolution past the range
        return min(max(round(self.model.check_length(q3) / self.resolution) * self.resolution,
                       low), high)

    def at(self, q3):
        """The entry of q3's cell, built when it is not held."""
        return self._entry(self.cell(q3), q3)

    def _entry(self, key, q3):
        entry = self.entries.get(key)
        if entry is not None:
            self.entries.move_to_end(key)
            return entry
        started = time.perf_counter()
        entry = self.build(key, q3)
        self.entries[key] = entry
        self.build_time = time.perf_counter() - started
        if len(self.entries) > CACHE_SIZE:
            self.entries.popitem(last=False)
        return entry

    def around(self, q3):
        """(lower cell, upper cell, weight of the upper in [0, 1]) of q3: the multiples of
        ``resolution`` around it, or the range's edge in place of one outside the range, as
        :meth:`cell` keys them."""
        if not self.gridded:
            return q3, q3, 0.0
        shortest, longest = self.model.length_range
        q3 = self.model.check_length(q3)
        multiple = math.floor(q3 / self.resolution)
        # each as cell() gives it: int * resolution, or the edge (off the grid in general)
        low = max(multiple * self.resolution, shortest)
        high = min((multiple + 1) * self.resolution, longest)
        weight = min(max((q3 - low) / (high - low), 0.0), 1.0) if high > low else 0.0
        return low, high, weight

    def pair(self, q3):
        """(entry of the lower cell, of the upper, weight of the upper, the cells' distance) of
        q3: what an interpolation in q3 reads, looked up once."""
        low, high, weight = self.around(q3)
        # around() checked q3 and gives the cells' own keys: no second check a tick
        start = self._entry(low, low)
        return start, (start if weight == 0.0 else self._entry(high, high)), weight, high - low

    def prefetch(self, q3) -> bool:
        """Build ahead the first missing entry of the cells next to ``q3``'s, for a moving q3:
        one build (~0.2 ms) in a real-time loop's slack; False: none was missing."""
        if not self.gridded:
            return False
        key, (low, high) = self.cell(q3), self.model.length_range
        for neighbour in (key + self.resolution, key - self.resolution):
            cell = self.cell(min(max(neighbour, low), high))
            if cell not in self.entries:
                self.at(cell)
                return True
        return False


def hermite(pair, value, slope):
    """Entry field ``value`` between the two cells of ``pair`` (:meth:`LengthCells.pair`): a
    cubic Hermite in q3 from their ``value`` and ``slope`` (d value / d q3) fields; exact on a
    cell, fourth order in the resolution between."""
    start, end, t, step = pair
    if t == 0.0:
        return start[value].copy()
    h00, h10 = (2.0 * t - 3.0) * t * t + 1.0, ((t - 2.0) * t + 1.0) * t * step
    h01, h11 = (3.0 - 2.0 * t) * t * t, (t - 1.0) * t * t * step
    # on floats (a 1-D field: a tick's unloaded pose): numpy's overhead was most of it
    return np.array([h00 * a + h10 * da + h01 * b + h11 * db for a, da, b, db in zip(
        start[value].tolist(), start[slope].tolist(), end[value].tolist(), end[slope].tolist())])
