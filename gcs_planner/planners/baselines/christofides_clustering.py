"""Cluster-first route-second: k-medoids clusters, one Christofides tour per cluster.

Idea (clustering-first routing-second with Christofides tours, kudathanthirige2023optimum):
1. partition the tasks into K clusters by k-medoids (Voronoi iteration): the initial medoids
   are the K tasks a Hungarian assignment gives the K starts, then tasks join their nearest
   medoid and each medoid moves to the member with the least summed distance to the others,
   until nothing changes;
2. give each cluster to a distinct vehicle (Hungarian, cost: start to the cluster's nearest
   task);
3. per vehicle, Christofides' 3/2-approximation of the tour through its start and its
   cluster: minimum spanning tree, minimum-weight perfect matching of the odd-degree nodes,
   Euler circuit of the union, shortcut to a Hamiltonian cycle;
4. cut the cycle into an open path from the start by dropping one of the start's two cycle
   edges (the orientation that is shorter under the true, possibly asymmetric, matrix);
   with ``closed`` the whole cycle is kept in its shorter orientation.

Christofides' guarantee needs a symmetric metric: steps 1 and 3 run on ``(D + D^T) / 2``
and step 4 evaluates with ``D`` itself.  The matching is solved exactly as a small binary
program (each odd node matched once) with scipy's HiGHS MILP, which is deterministic.

Complexity: O(I N K) for I medoid iterations; per cluster of size m, O(m^2) for the tree,
the matching MILP on O(m^2) variables (exact; milliseconds at m <= 60), O(m) for the Euler
circuit.  Deterministic; the seed is ignored.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, linear_sum_assignment, milp

from .. import PlannerResult, register
from ..objective import route_length
from ._common import assign_groups, mst_edges, symmetrised

_MAX_MEDOID_ITERATIONS = 100


def k_medoids(sym: np.ndarray, medoids: np.ndarray) -> np.ndarray:
    """Voronoi-iteration k-medoids on the symmetric matrix ``sym``; returns each point's cluster."""
    medoids = medoids.copy()
    label = np.argmin(sym[:, medoids], axis=1)
    for _ in range(_MAX_MEDOID_ITERATIONS):
        for c in range(medoids.size):
            members = np.flatnonzero(label == c)
            if members.size:
                medoids[c] = members[np.argmin(sym[np.ix_(members, members)].sum(axis=0))]
        new = np.argmin(sym[:, medoids], axis=1)
        if np.array_equal(new, label):
            break
        label = new
    return label


def min_weight_perfect_matching(sym: np.ndarray, nodes: np.ndarray) -> list[tuple[int, int]]:
    """Exact minimum-weight perfect matching of an even set of ``nodes`` (binary program)."""
    m = nodes.size
    ii, jj = np.triu_indices(m, k=1)
    a = np.zeros((m, ii.size))
    a[ii, np.arange(ii.size)] = 1.0
    a[jj, np.arange(ii.size)] = 1.0
    res = milp(sym[nodes[ii], nodes[jj]], constraints=LinearConstraint(a, 1.0, 1.0),
               integrality=np.ones(ii.size), bounds=Bounds(0.0, 1.0))
    if res.x is None:  # a complete graph on an even node set always has a perfect matching
        raise RuntimeError(f"matching failed: {res.message}")
    chosen = np.flatnonzero(res.x > 0.5)
    return [(int(nodes[ii[e]]), int(nodes[jj[e]])) for e in chosen]


def christofides_cycle(sym: np.ndarray) -> list[int]:
    """Christofides' Hamiltonian cycle over nodes 0..n-1 of ``sym``, starting at node 0."""
    n = sym.shape[0]
    if n <= 3:
        return list(range(n))
    edges = [(int(i), int(j)) for i, j, _ in mst_edges(sym)]
    degree = np.bincount(np.array(edges).ravel(), minlength=n)
    edges += min_weight_perfect_matching(sym, np.flatnonzero(degree % 2 == 1))
    adjacency: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for e, (i, j) in enumerate(edges):
        adjacency[i].append((j, e))
        adjacency[j].append((i, e))
    # Hierholzer's Euler circuit from node 0, then shortcut repeated nodes
    used = np.zeros(len(edges), dtype=bool)
    stack, circuit = [0], []
    while stack:
        v = stack[-1]
        while adjacency[v] and used[adjacency[v][-1][1]]:
            adjacency[v].pop()
        if adjacency[v]:
            w, e = adjacency[v].pop()
            used[e] = True
            stack.append(w)
        else:
            circuit.append(stack.pop())
    seen: set[int] = set()
    cycle = [v for v in circuit if not (v in seen or seen.add(v))]
    at = cycle.index(0)
    return cycle[at:] + cycle[:at]


@register("christofides_clustering")
def christofides_clustering(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                            time_limit: float | None, closed: bool, threads: int | None = None,
                            progress: bool | None = None) -> PlannerResult:
    """k-medoids clusters + Christofides tour per cluster (see the module docstring)."""
    K = n_vehicles
    if dist.shape[0] == K:
        return PlannerResult([[] for _ in range(K)])
    sym = symmetrised(dist)
    _, first = linear_sum_assignment(sym[:K, K:])
    label = k_medoids(sym[K:, K:], first)
    groups = [list(K + np.flatnonzero(label == c)) for c in range(first.size)]
    routes = assign_groups(dist, K, [g for g in groups if g])
    for k, tasks in enumerate(routes):
        if not tasks:
            continue
        nodes = np.array([k, *tasks])
        cycle = nodes[christofides_cycle(sym[np.ix_(nodes, nodes)])].tolist()
        forward, backward = cycle[1:], cycle[1:][::-1]
        routes[k] = min(forward, backward, key=lambda r: route_length(dist, k, r, closed))
    return PlannerResult(routes)
