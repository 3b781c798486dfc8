"""The objective of the paper (eq. 1): J = alpha * sum_k L(pi_k) + (1 - alpha) * max_k L(pi_k).

Matrix layout shared by every planner: nodes 0..K-1 are the vehicle starts, K..K+N-1 the
tasks.  A route is the list of task nodes visited by one vehicle, in order; it starts at the
vehicle's start node and is *open* (ends at its last task) unless ``closed`` is set, in which
case it also flies back to its start.  An empty route has length 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def route_length(dist: np.ndarray, start: int, route: Sequence[int], closed: bool = False) -> float:
    """Length of one route from scratch.

    Parameters
    ----------
    dist : ndarray, shape (M, M)
        Distance matrix (may be asymmetric).
    start : int
        The vehicle's start node.
    route : sequence of int
        Task nodes in visiting order.
    closed : bool
        Add the leg from the last task back to ``start``.

    Returns
    -------
    float
        The route length; 0 for an empty route.
    """
    if len(route) == 0:
        return 0.0
    nodes = np.asarray([start, *route], dtype=np.int64)
    length = float(dist[nodes[:-1], nodes[1:]].sum())
    if closed:
        length += float(dist[nodes[-1], start])
    return length


def objective(lengths: Sequence[float], alpha: float) -> float:
    """J from per-route lengths (eq. 1 of the paper)."""
    arr = np.asarray(lengths, dtype=float)
    if arr.size == 0:
        return 0.0
    return float(alpha * arr.sum() + (1.0 - alpha) * arr.max())


def evaluate(dist: np.ndarray, routes: Sequence[Sequence[int]], alpha: float,
             closed: bool = False) -> tuple[float, float, float, list[float]]:
    """Recompute J, total length, makespan and per-route lengths from scratch.

    Route ``k`` starts at node ``k``.

    Returns
    -------
    (J, total, makespan, lengths)
    """
    lengths = [route_length(dist, k, r, closed) for k, r in enumerate(routes)]
    total = float(sum(lengths))
    makespan = float(max(lengths)) if lengths else 0.0
    return objective(lengths, alpha), total, makespan, lengths


def better(a: tuple[float, float, float], b: tuple[float, float, float], eps: float = 1e-9) -> bool:
    """Whether (J, makespan, total) ``a`` is strictly better than ``b``.

    The paper's acceptance rule: a strict decrease of J, ties broken by smaller makespan,
    then by smaller total distance.  ``eps`` is a relative tolerance that keeps floating
    point noise from counting as an improvement.
    """
    for x, y in zip(a, b):
        tol = eps * max(1.0, abs(x), abs(y))
        if x < y - tol:
            return True
        if x > y + tol:
            return False
    return False
