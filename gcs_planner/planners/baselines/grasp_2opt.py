"""GRASP: greedy randomised adaptive construction plus randomised 2-opt, best of restarts.

Idea (GRASP, Feo and Resende, as applied to multi-region UAV coverage in xie2022multiregional):
each of a fixed number of restarts
1. builds a plan greedily but randomised: at every step all (task, route) insertions are
   scored by the objective J after the insertion (each task at its cheapest position in
   each route); the restricted candidate list (RCL) holds those within
   ``J_min + beta (J_max - J_min)``; one is drawn uniformly and applied;
2. improves each route by randomised open 2-opt (candidate reversals scanned in a fresh
   random order each pass, every improving one applied, until a pass finds none);
and the best plan by (J, makespan, total) over the restarts is returned.

Parameters (fixed, so a result depends on the matrix and the seed only): 32 restarts,
``beta = 0.25``.

Complexity: O(R N^2 n_max) for the constructions (one vectorised insertion-cache column per
step) plus O(R sum_k n_k^2) per 2-opt pass.  Randomised: all draws come from
``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import numpy as np

from .. import PlannerResult, register
from ..objective import better, evaluate
from ._common import Insertion, randomized_two_opt

RESTARTS = 32
BETA = 0.25


def grasp_construct(dist: np.ndarray, n_vehicles: int, alpha: float, closed: bool,
                    rng: np.random.Generator, beta: float = BETA) -> list[list[int]]:
    """One randomised greedy construction with a value-based RCL on J."""
    state = Insertion(dist, n_vehicles, closed)
    while state.unassigned.any():
        score = state.delta_objective(alpha)
        finite = np.isfinite(score)
        lo, hi = score[finite].min(), score[finite].max()
        rcl = np.flatnonzero(finite.ravel() & (score.ravel() <= lo + beta * (hi - lo)))
        t, k = np.unravel_index(rcl[rng.integers(rcl.size)], score.shape)
        state.insert(int(t), int(k))
    return state.routes


@register("grasp_2opt")
def grasp_2opt(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
               time_limit: float | None, closed: bool, threads: int | None = None,
               progress: bool | None = None) -> PlannerResult:
    """GRASP with randomised 2-opt (see the module docstring)."""
    rng = np.random.default_rng(seed)
    best, best_key = None, None
    for _ in range(RESTARTS):
        routes = grasp_construct(dist, n_vehicles, alpha, closed, rng)
        routes = [randomized_two_opt(dist, k, r, closed, rng) for k, r in enumerate(routes)]
        J, total, makespan, _ = evaluate(dist, routes, alpha, closed)
        if best_key is None or better((J, makespan, total), best_key):
            best, best_key = routes, (J, makespan, total)
    return PlannerResult(best, {"restarts": RESTARTS})
