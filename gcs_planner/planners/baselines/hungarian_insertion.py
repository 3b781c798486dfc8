"""Hungarian assignment of one task per vehicle, then cheapest insertion of the rest.

Idea (assignment-based allocation, zhou2021efficient): solve the K x N bipartite assignment
of vehicles to first tasks that minimises the sum of start-to-task distances (Hungarian
method), then grow the routes by cheapest insertion: repeatedly insert the (task, route,
position) whose insertion adds the least length.  It minimises the total distance only, so
its routes tend to be unbalanced (the paper's observation, Section II).

Complexity: O(K^2 N) for the assignment, O(N^2 * n_max) for the insertions (one vectorised
cache column refresh per insertion).  Deterministic: the seed is ignored.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from .. import PlannerResult, register
from ._common import Insertion


@register("hungarian_insertion")
def hungarian_insertion(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                        time_limit: float | None, closed: bool, threads: int | None = None,
                        progress: bool | None = None) -> PlannerResult:
    """Hungarian seeding + cheapest insertion (see the module docstring)."""
    K = n_vehicles
    state = Insertion(dist, K, closed)
    vehicles, tasks = linear_sum_assignment(dist[:K, K:])
    for k, j in zip(vehicles, tasks):
        state.insert(K + int(j), int(k))
    while state.unassigned.any():
        t, k = np.unravel_index(np.argmin(state.cost), state.cost.shape)
        state.insert(int(t), int(k))
    return PlannerResult(state.routes)
