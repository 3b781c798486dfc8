"""Genetic algorithm for the multi-start mTSP on a two-part chromosome.

Idea (the GA family for multi-UAV mTSP surveyed and used in fan2024multi, with the two-part
chromosome of Carter and Ragsdale, 2006): an individual is
- part one: a permutation of the N tasks (the visiting order, route after route), and
- part two: how many of them each of the K vehicles takes, stored as K - 1 sorted breakpoints
  in 0..N (equivalent to the counts, and closed under the operators below).
Fitness is the objective J itself.  Each generation draws parents by tournament
(size 3), recombines part one with order crossover (OX: a slice of one parent, the rest in
the other parent's order) and part two with uniform crossover of the breakpoints (re-sorted),
mutates part one by segment inversion and by a swap of two positions, and part two by moving
one breakpoint, and keeps the best individuals of the old population (elitism).

Parameters (fixed, so a result depends on the matrix and the seed only): population 100,
600 generations, tournament size 3, crossover rate 0.9, inversion / swap / breakpoint
mutation rates 0.3 / 0.1 / 0.3, 2 elites.

Complexity: O(G P (N + K)) (fitness, OX and mutations in numba kernels).  Randomised: every
draw comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import PlannerResult, register

POPULATION = 100
GENERATIONS = 600
TOURNAMENT = 3
P_CROSSOVER = 0.9
P_INVERSION = 0.3
P_SWAP = 0.1
P_BREAKPOINT = 0.3
ELITES = 2


@njit(cache=True)
def _fitness(dist: np.ndarray, perms: np.ndarray, cuts: np.ndarray, n_vehicles: int,
             alpha: float, closed: bool) -> np.ndarray:
    """J of every individual (route k = perm[cuts[k-1]:cuts[k]] from start k)."""
    P, N = perms.shape
    out = np.empty(P)
    for p in range(P):
        total = 0.0
        longest = 0.0
        lo = 0
        for k in range(n_vehicles):
            hi = cuts[p, k] if k < n_vehicles - 1 else N
            length = 0.0
            prev = k
            for q in range(lo, hi):
                length += dist[prev, perms[p, q]]
                prev = perms[p, q]
            if closed and hi > lo:
                length += dist[prev, k]
            total += length
            longest = max(longest, length)
            lo = hi
        out[p] = alpha * total + (1.0 - alpha) * longest
    return out


@njit(cache=True)
def _order_crossover(pa: np.ndarray, pb: np.ndarray, cut: np.ndarray, n_nodes: int) -> np.ndarray:
    """OX per row: child keeps ``pa[i:j]`` in place, the rest follow ``pb``'s order after j."""
    P, N = pa.shape
    child = np.empty_like(pa)
    taken = np.zeros(n_nodes, dtype=np.bool_)
    for p in range(P):
        i, j = cut[p, 0], cut[p, 1]
        taken[:] = False
        for q in range(i, j):
            child[p, q] = pa[p, q]
            taken[pa[p, q]] = True
        w = j % N
        for s in range(N):
            v = pb[p, (j + s) % N]
            if not taken[v]:
                child[p, w] = v
                w = (w + 1) % N
    return child


@njit(cache=True)
def _mutate(perms: np.ndarray, inv: np.ndarray, inv_at: np.ndarray, swap: np.ndarray,
            swap_at: np.ndarray) -> None:
    """In place: reverse ``perm[a:b+1]`` where ``inv``, swap two positions where ``swap``."""
    for p in range(perms.shape[0]):
        if inv[p]:
            a, b = min(inv_at[p, 0], inv_at[p, 1]), max(inv_at[p, 0], inv_at[p, 1])
            perms[p, a : b + 1] = perms[p, a : b + 1][::-1].copy()
        if swap[p]:
            a, b = swap_at[p, 0], swap_at[p, 1]
            perms[p, a], perms[p, b] = perms[p, b], perms[p, a]


def _tournament(fit: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    entrants = rng.integers(fit.size, size=(fit.size, TOURNAMENT))
    return entrants[np.arange(fit.size), np.argmin(fit[entrants], axis=1)]


@register("genetic_mtsp")
def genetic_mtsp(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                 time_limit: float | None, closed: bool, threads: int | None = None,
                 progress: bool | None = None) -> PlannerResult:
    """Two-part-chromosome GA (see the module docstring)."""
    K, M = n_vehicles, dist.shape[0]
    N, P = M - K, POPULATION
    rng = np.random.default_rng(seed)
    perms = rng.permuted(np.tile(np.arange(K, M, dtype=np.int64), (P, 1)), axis=1)
    cuts = np.sort(rng.integers(0, N + 1, size=(P, K - 1)), axis=1)
    fit = _fitness(dist, perms, cuts, K, alpha, closed)
    for _ in range(GENERATIONS if N > 1 else 0):
        a, b = _tournament(fit, rng), _tournament(fit, rng)
        cut = np.sort(rng.integers(0, N + 1, size=(P, 2)), axis=1)
        crossed = _order_crossover(perms[a], perms[b], cut, M)
        do_cross = rng.random(P) < P_CROSSOVER
        child = np.where(do_cross[:, None], crossed, perms[a])
        pick = rng.random((P, K - 1)) < 0.5
        child_cuts = np.where(do_cross[:, None] & pick, cuts[b], cuts[a])
        _mutate(child, rng.random(P) < P_INVERSION, rng.integers(0, N, size=(P, 2)),
                rng.random(P) < P_SWAP, rng.integers(0, N, size=(P, 2)))
        if K > 1:
            moved = rng.random(P) < P_BREAKPOINT
            which = rng.integers(K - 1, size=P)
            step = rng.choice(np.array([-2, -1, 1, 2]), size=P)
            child_cuts[moved, which[moved]] += step[moved]
            child_cuts = np.sort(np.clip(child_cuts, 0, N), axis=1)
        child_fit = _fitness(dist, child, child_cuts, K, alpha, closed)
        elite = np.argsort(fit, kind="stable")[:ELITES]
        worst = np.argsort(child_fit, kind="stable")[-ELITES:]
        child[worst], child_cuts[worst], child_fit[worst] = perms[elite], cuts[elite], fit[elite]
        perms, cuts, fit = child, child_cuts, child_fit
    best = int(np.argmin(fit))
    bounds = np.concatenate([[0], cuts[best], [N]])
    routes = [perms[best, bounds[k]:bounds[k + 1]].tolist() for k in range(K)]
    return PlannerResult(routes, {"generations": GENERATIONS, "population": P})
