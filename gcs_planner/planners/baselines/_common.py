"""Construction pieces shared by the baselines of Table I.

Every baseline works on the matrix layout of :mod:`gcs_planner.planners.objective` (nodes
0..K-1 the starts, K..K+N-1 the tasks) and returns routes of task nodes.  The pieces here are
the textbook building blocks the baselines combine beyond those of
:mod:`gcs_planner.planners.moves` (nearest-neighbour order, best-improvement 2-opt, single
cheapest insertion): cheapest insertion of *all* open tasks at once with cached per-route
costs, MST helpers, assigning task groups to vehicles with the Hungarian method, and the
randomised first-improvement open 2-opt of GRASP.

All of them respect ``closed`` (the leg back to the start counts) and use the matrix as given
(``dist[a, b]`` is the cost of flying from a to b), so they are correct on asymmetric matrices.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import minimum_spanning_tree


class Insertion:
    """Routes under construction with cached cheapest-insertion costs.

    The batched, vectorised form of :func:`gcs_planner.planners.moves.cheapest_insertion`:
    one numpy update prices every open task at every position of a route.

    ``cost[t, k]`` is the smallest increase of route ``k``'s length when task node ``t`` is
    inserted into it (at position ``pos[t, k]``); only the column of the route that changed is
    recomputed after an insertion, so a full insertion heuristic costs O(N) vectorised
    updates of O(N * n_k) each.

    Parameters
    ----------
    dist : ndarray (M, M)
    n_vehicles : int
    closed : bool
        The route returns to its start (the closing leg is part of every insertion cost).
    """

    def __init__(self, dist: np.ndarray, n_vehicles: int, closed: bool) -> None:
        self.dist = dist
        self.K = n_vehicles
        self.closed = closed
        m = dist.shape[0]
        self.routes: list[list[int]] = [[] for _ in range(n_vehicles)]
        self.lengths = np.zeros(n_vehicles)
        self.unassigned = np.ones(m, dtype=bool)
        self.unassigned[:n_vehicles] = False
        self.cost = np.full((m, n_vehicles), np.inf)
        self.pos = np.zeros((m, n_vehicles), dtype=np.int64)
        for k in range(n_vehicles):
            self._refresh(k)

    def _refresh(self, k: int) -> None:
        """Recompute column ``k`` of the insertion cache for the unassigned tasks."""
        d = self.dist
        cand = np.flatnonzero(self.unassigned)
        self.cost[:, k] = np.inf
        if cand.size == 0:
            return
        nodes = np.asarray([k, *self.routes[k]], dtype=np.int64)
        # position p: between nodes[p] and nodes[p + 1]; the last position of an open route
        # appends after the last task, of a closed one sits before the leg back to the start
        nxt = np.append(nodes[1:], k) if self.closed else nodes[1:]
        prev = nodes[: nxt.size]
        full = d[np.ix_(cand, nxt)] + d[np.ix_(prev, cand)].T - d[prev, nxt][None, :]
        if not self.closed:
            full = np.hstack([full, d[nodes[-1], cand][:, None]])
        best = np.argmin(full, axis=1)
        self.cost[cand, k] = full[np.arange(cand.size), best]
        self.pos[cand, k] = best  # position in the task list (0 = right after the start)

    def insert(self, t: int, k: int) -> None:
        """Insert task ``t`` into route ``k`` at its cached cheapest position."""
        self.routes[k].insert(int(self.pos[t, k]), int(t))
        self.lengths[k] += self.cost[t, k]
        self.unassigned[t] = False
        self.cost[t, :] = np.inf
        self._refresh(k)

    def delta_objective(self, alpha: float) -> np.ndarray:
        """J after each cached insertion, shape (M, K) (inf for assigned tasks).

        Exact for negative insertion costs too (a matrix without the triangle inequality):
        the makespan is the max of the other routes and the new length of route k.
        """
        L = self.lengths
        total = L.sum()
        if self.K > 1:
            order = np.argsort(L)
            top, second = order[-1], order[-2]
            others = np.where(np.arange(self.K) == top, L[second], L[top])
        else:
            others = np.zeros(1)
        new_len = L[None, :] + self.cost
        return alpha * (total + self.cost) + (1.0 - alpha) * np.maximum(others[None, :], new_len)


def assign_groups(dist: np.ndarray, n_vehicles: int, groups: Sequence[Sequence[int]]) -> list[list[int]]:
    """Give each task group to a distinct vehicle, minimising the sum of entry legs.

    The cost of group ``g`` for vehicle ``k`` is ``min over t in g of dist[k, t]``; the
    assignment is the Hungarian method (``scipy.optimize.linear_sum_assignment``, O(K^3)).
    With fewer groups than vehicles the extra vehicles stay empty.
    """
    cost = np.array([[dist[k, list(g)].min() for g in groups] for k in range(n_vehicles)])
    rows, cols = linear_sum_assignment(cost)
    routes: list[list[int]] = [[] for _ in range(n_vehicles)]
    for k, g in zip(rows, cols):
        routes[int(k)] = [int(t) for t in groups[g]]
    return routes


def symmetrised(dist: np.ndarray) -> np.ndarray:
    """``(D + D^T) / 2``: the undirected cost used by tree and matching constructions."""
    return 0.5 * (dist + dist.T)


def mst_edges(sym: np.ndarray) -> np.ndarray:
    """Edges (i, j, w) of a minimum spanning tree of the complete graph ``sym``, shape (n-1, 3).

    scipy treats a zero entry as a missing edge, so a constant is added to every off-diagonal
    weight first: every spanning tree has n - 1 edges, so the minimum tree is unchanged.
    """
    n = sym.shape[0]
    shift = 1.0 + float(sym.max())
    tree = minimum_spanning_tree(sym + shift * (1.0 - np.eye(n))).tocoo()
    i, j = tree.row.astype(np.int64), tree.col.astype(np.int64)
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    return np.column_stack([i, j, sym[i, j]])


@njit(cache=True)
def _two_opt_pass(dist: np.ndarray, nodes: np.ndarray, closed: bool, pairs: np.ndarray) -> bool:
    """One pass of open 2-opt over ``pairs`` (i, j), applying every improving reversal.

    ``nodes[0]`` is the start and never moves.  Reversing ``nodes[i..j]`` (1 <= i < j)
    replaces the edges (i-1, i) and (j, j+1) (when j is the last node: the closing edge to
    the start if ``closed``, none otherwise) and flips the direction of the edges inside the
    segment, which matters for an asymmetric matrix; prefix sums of the forward and backward
    edge costs make each candidate O(1), and they are rebuilt (O(n)) after each applied move.
    """
    n = nodes.size
    fwd = np.zeros(n)
    bwd = np.zeros(n)
    improved = False
    rebuild = True
    for p in range(pairs.shape[0]):
        if rebuild:
            for q in range(1, n):
                fwd[q] = fwd[q - 1] + dist[nodes[q - 1], nodes[q]]
                bwd[q] = bwd[q - 1] + dist[nodes[q], nodes[q - 1]]
            rebuild = False
        i = pairs[p, 0]
        j = pairs[p, 1]
        a = nodes[i - 1]
        b = nodes[i]
        c = nodes[j]
        old = dist[a, b] + fwd[j] - fwd[i]
        new = dist[a, c] + bwd[j] - bwd[i]
        if j + 1 < n:
            e = nodes[j + 1]
            old += dist[c, e]
            new += dist[b, e]
        elif closed:
            old += dist[c, nodes[0]]
            new += dist[b, nodes[0]]
        if new < old - 1e-9 * max(1.0, old):
            nodes[i : j + 1] = nodes[i : j + 1][::-1].copy()
            improved = True
            rebuild = True
    return improved


def randomized_two_opt(dist: np.ndarray, start: int, route: Sequence[int], closed: bool,
                       rng: np.random.Generator) -> list[int]:
    """Randomised first-improvement open 2-opt of one route until no reversal shortens it.

    (The deterministic best-improvement variant is
    :func:`gcs_planner.planners.moves.two_opt_path`.)

    Parameters
    ----------
    dist : ndarray
    start : int
        The vehicle's start node (fixed first node; an open route's far end is free).
    route : sequence of int
        Task nodes in order.
    closed : bool
        Include the leg back to the start.
    rng : numpy Generator
        Each pass scans the candidate reversals in a fresh random order and applies every
        improving one it meets (the randomised 2-opt of GRASP).

    Returns
    -------
    list of int
        The improved order.  O(n^2) per pass.
    """
    nodes = np.asarray([start, *route], dtype=np.int64)
    n = nodes.size
    if n < 3:
        return [int(t) for t in route]
    ii, jj = np.triu_indices(n, k=1)
    keep = ii >= 1
    pairs = np.column_stack([ii[keep], jj[keep]]).astype(np.int64)
    while True:
        order = np.ascontiguousarray(pairs[rng.permutation(len(pairs))])
        if not _two_opt_pass(dist, nodes, closed, order):
            break
    return [int(t) for t in nodes[1:]]
