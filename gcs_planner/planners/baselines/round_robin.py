"""Randomised round-robin assignment with nearest-neighbour ordering.

Idea (the decentralised round-robin allocation of ho2020decentralized): shuffle the tasks and
deal them to the vehicles in turn, starting at a random vehicle, so each vehicle receives
floor(N/K) or ceil(N/K) tasks regardless of where they are; then each vehicle visits its
tasks in nearest-neighbour order from its start.  Balanced task counts, but no geometry in
the assignment, hence long routes.

Complexity: O(N + sum_k n_k^2).  Randomised: the shuffle and the first vehicle come from
``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import numpy as np

from .. import PlannerResult, register
from ..moves import nearest_neighbour_order


@register("round_robin")
def round_robin(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                time_limit: float | None, closed: bool, threads: int | None = None,
                progress: bool | None = None) -> PlannerResult:
    """Randomised round-robin deal + nearest-neighbour order (see the module docstring)."""
    K = n_vehicles
    rng = np.random.default_rng(seed)
    tasks = K + rng.permutation(dist.shape[0] - K)
    first = int(rng.integers(K))
    owner = (first + np.arange(tasks.size)) % K
    routes = [nearest_neighbour_order(dist, k, tasks[owner == k]) for k in range(K)]
    return PlannerResult(routes)
