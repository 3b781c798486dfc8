"""Minimum spanning tree over the tasks, cut into K subtrees, nearest-neighbour order.

Idea (MST-based partitioning of the task set, ko2022uav): build the minimum spanning tree of
the task graph (undirected: the matrix is symmetrised), delete its K - 1 heaviest edges,
which leaves K subtrees of mutually close tasks (single-linkage clustering), give each
subtree to a distinct vehicle with the Hungarian method (cost: the leg from the start to the
subtree's nearest task), and order each vehicle's tasks by nearest neighbour from its start.
Compact clusters, but their sizes follow the gaps in the task layout, not the workload.

Complexity: O(N^2) for the tree (scipy's minimum_spanning_tree on the dense graph), O(K^3)
for the assignment, O(sum_k n_k^2) for the ordering.  Deterministic (ties between equal edge
weights: the lower index pair is kept); the seed is ignored.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .. import PlannerResult, register
from ..moves import nearest_neighbour_order
from ._common import assign_groups, mst_edges, symmetrised


@register("mst_cut_nn")
def mst_cut_nn(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
               time_limit: float | None, closed: bool, threads: int | None = None,
               progress: bool | None = None) -> PlannerResult:
    """MST cut into K subtrees + nearest-neighbour order (see the module docstring)."""
    K = n_vehicles
    n = dist.shape[0] - K
    if n == 0:
        return PlannerResult([[] for _ in range(K)])
    edges = mst_edges(symmetrised(dist[K:, K:]))
    n_cut = min(K - 1, len(edges))
    # stable sort: among equal weights the earlier (lower index) edge is cut last
    keep = edges[np.argsort(-edges[:, 2], kind="stable")][n_cut:, :2].astype(np.int64)
    graph = coo_matrix((np.ones(len(keep)), (keep[:, 0], keep[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    groups = [list(K + np.flatnonzero(label == c)) for c in range(label.max() + 1)]
    routes = assign_groups(dist, K, groups)
    return PlannerResult([nearest_neighbour_order(dist, k, r) for k, r in enumerate(routes)])
