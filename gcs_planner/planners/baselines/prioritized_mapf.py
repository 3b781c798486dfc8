"""Prioritised planning by token passing: vehicles claim their greedy best tasks in turn.

Idea (Token Passing of ma20173, the prioritised decoupled scheme of multi-agent pickup and
delivery): a shared token holds the set of unclaimed tasks.  The vehicle that becomes free
first takes the token (ties: the higher priority, i.e. the lower vehicle index) and claims
the unclaimed task it reaches soonest from where it is; its claim is final, so a task two
vehicles want goes to the one ahead in the (time, priority) order: conflicts are resolved by
priority, never renegotiated.  Each vehicle plans greedily for itself; nobody optimises the
team's objective.

The matrix is a space of distances, not of space-time cells, so the conflicts left to
resolve are task claims; keeping the flown paths apart is the separation check's job
(``gcs-planner check``).  With ``closed`` the greedy choice is unchanged and the return leg is
added to the lengths afterwards.

Complexity: O(N * (N + log K)).  Deterministic; the seed is ignored.
"""

from __future__ import annotations

import heapq

import numpy as np

from .. import PlannerResult, register


@register("prioritized_mapf")
def prioritized_mapf(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                     time_limit: float | None, closed: bool, threads: int | None = None,
                     progress: bool | None = None) -> PlannerResult:
    """Token passing with priority tie-breaks (see the module docstring)."""
    K = n_vehicles
    free = np.ones(dist.shape[0], dtype=bool)
    free[:K] = False
    routes: list[list[int]] = [[] for _ in range(K)]
    # (time the vehicle is free, priority, current node)
    queue = [(0.0, k, k) for k in range(K)]
    while free.any():
        now, k, at = heapq.heappop(queue)
        t = int(np.argmin(np.where(free, dist[at], np.inf)))
        free[t] = False
        routes[k].append(t)
        heapq.heappush(queue, (now + float(dist[at, t]), k, t))
    return PlannerResult(routes)
