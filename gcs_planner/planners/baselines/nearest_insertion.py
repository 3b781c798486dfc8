"""Nearest insertion generalised to K routes.

Idea (the classic nearest-insertion construction of Rosenkrantz, Stearns and Lewis, used for
multi-UAV routing in chung2024pseudo): every route starts at its vehicle's start; repeatedly
select the unrouted task nearest to any node already on a route (starts included) and insert
it at the position, over all routes, that adds the least length.  Like every pure
total-length construction it piles tasks on the vehicles nearest to them, so its total is
short and its makespan long.

Complexity: O(N^2 * n_max) (one nearest-node update and one vectorised cache refresh per
insertion).  Deterministic (ties: the lower index); the seed is ignored.
"""

from __future__ import annotations

import numpy as np

from .. import PlannerResult, register
from ._common import Insertion


@register("nearest_insertion")
def nearest_insertion(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                      time_limit: float | None, closed: bool, threads: int | None = None,
                      progress: bool | None = None) -> PlannerResult:
    """Nearest insertion over K routes (see the module docstring)."""
    K = n_vehicles
    state = Insertion(dist, K, closed)
    near = dist[:K].min(axis=0)  # distance from the routed nodes to every node
    near[:K] = np.inf
    while state.unassigned.any():
        t = int(np.argmin(np.where(state.unassigned, near, np.inf)))
        k = int(np.argmin(state.cost[t]))
        state.insert(t, k)
        near = np.minimum(near, dist[t])
    return PlannerResult(state.routes)
