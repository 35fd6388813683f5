"""Elastic stability of a spatial CTR equilibrium: design test and branch of a solution.

Two precurved tubes turned against each other store torsional energy; past a bifurcation the
relative rotation at the tip jumps (snaps) as alpha is turned. Two reports:

- Design test (Dupont et al. 2010, fully overlapping tubes of constant curvature, no load and no
  transmission length): the relative twist obeys theta'' = c sin(theta) with
  c = k_1 k_2 EI_1 EI_2 / (EI_1 + EI_2) (1/GJ_1 + 1/GJ_2) (= (1 + nu) k_1 k_2 when GJ = EI/(1+nu)),
  theta(0) = alpha_2 - alpha_1, theta'(L) = 0; it has one solution for every alpha iff
  lambda = L sqrt(c) < pi / 2. Here lambda is taken over the precurved overlap of each pair.
- Branch of a solution: along a path of stable equilibria the shooting Jacobian
  d(distal conditions)/d(base unknowns) cannot become singular (a singular one is a Jacobi field
  with zero second variation), so its determinant keeps the sign it has for the aligned,
  unloaded tubes, which are the minimum-energy state. A solution whose determinant has the other
  sign is past an odd number of folds: on an unstable branch. (The sign counts folds modulo 2,
  so a solution two folds away, possible only for lambda > 3 pi / 2, would read as stable.)
"""
import math
from dataclasses import dataclass

import numpy as np

from . import _ctr3d_kernels as kernels

CRITICAL_LAMBDA = math.pi / 2.0
CACHE_SIZE = 1024
_REFERENCE_SIGN: dict = {}  # per robot, beta and grid
_LAMBDA: dict = {}  # per robot and beta


@dataclass(frozen=True)
class StabilityReport:
    """Branch of one solution and the Dupont design test of its robot at its beta.

    Attributes
    ----------
    stable : bool
        The solution is on the branch of the aligned, unloaded tubes (stable).
    branch : str
        "stable" or "unstable".
    determinant_sign, reference_sign : int
        Sign of det(shooting Jacobian) at the solution and for the aligned, unloaded tubes.
    dupont_lambda : float
        Largest L sqrt(c) over pairs of precurved tubes (0 with fewer than two).
    past_bifurcation : bool
        dupont_lambda >= pi / 2: some alpha has more than one equilibrium (the robot can snap).
    """

    stable: bool
    branch: str
    determinant_sign: int
    reference_sign: int
    dupont_lambda: float
    past_bifurcation: bool

    def as_dict(self) -> dict:
        return {"stable": self.stable, "branch": self.branch,
                "dupont_lambda": self.dupont_lambda, "past_bifurcation": self.past_bifurcation}


def dupont_lambda(table) -> float:
    """Largest L sqrt(c) over pairs of precurved tubes, L their precurved overlap at s >= 0."""
    largest = 0.0
    curved = [i for i in range(table.shape[0]) if table[i, kernels.CURVED] > 0.0]
    for a, i in enumerate(curved):
        for j in curved[a + 1:]:
            start = max(0.0, table[i, kernels.CURVE_START], table[j, kernels.CURVE_START])
            overlap = min(table[i, kernels.END], table[j, kernels.END]) - start
            if overlap <= 0.0:
                continue
            ei_i, ei_j = table[i, kernels.EI], table[j, kernels.EI]
            c = (ei_i * ei_j / (ei_i + ei_j) * (1.0 / table[i, kernels.GJ]
                                                + 1.0 / table[j, kernels.GJ])
                 / (table[i, kernels.RADIUS] * table[j, kernels.RADIUS]))
            largest = max(largest, overlap * math.sqrt(c))
    return largest


def _determinant_sign(y, problem, moment, nx):
    out = np.empty((nx + 1, nx))
    kernels.residual(y, problem.table, problem.tip_tube, moment, problem.scale_moment,
                     problem.length, nx, out)
    return int(np.sign(np.linalg.det(out[1:nx + 1].T)))


def _remember(cache, key, compute):
    """``cache[key]``, computed once; the cache is emptied when full (a sweep over beta)."""
    if key not in cache:
        if len(cache) >= CACHE_SIZE:
            cache.clear()
        cache[key] = compute()
    return cache[key]


def _reference_sign(problem, nx):
    def compute():
        y0 = kernels.initial_state(problem.table, np.zeros(nx - 2), np.zeros(nx), 0)
        y = kernels.shoot(problem.grid, problem.table, y0, np.zeros(3), problem.point_s,
                          np.zeros_like(problem.point_f), np.zeros((nx, 3)),
                          np.empty((0, kernels.state_size(nx - 2))))
        return _determinant_sign(y, problem, np.zeros(3), nx)

    key = (problem.table.tobytes(), problem.grid.tobytes(), problem.point_s.tobytes())
    return _remember(_REFERENCE_SIGN, key, compute)


def stability_report(problem, determinant: float) -> StabilityReport:
    """Classify a converged solution of ``problem`` by its shooting Jacobian's determinant."""
    nx = 2 + problem.alpha.size
    sign = int(np.sign(determinant))
    reference = _reference_sign(problem, nx)
    lam = _remember(_LAMBDA, problem.table.tobytes(), lambda: dupont_lambda(problem.table))
    stable = sign == reference
    return StabilityReport(stable, "stable" if stable else "unstable", sign, reference,
                           float(lam), bool(lam >= CRITICAL_LAMBDA))
