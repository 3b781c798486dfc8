"""Multi-vehicle task allocation and ordering on a plain distance matrix.

``solve(dist, n_vehicles, alpha, method, seed, time_limit, closed)`` is the one entry point
used by the CLI, the benchmark and the tests.  Planners know nothing of terrain, files or
MAVLink.  Nodes 0..K-1 of ``dist`` are the vehicle starts, K..K+N-1 the tasks; see
:mod:`gcs_planner.planners.objective` for the objective J.

A planner is a function registered with :func:`register`::

    @register("name")
    def my_planner(dist, n_vehicles, *, alpha, seed, time_limit, closed) -> PlannerResult

that returns the routes (and optional statistics); :func:`solve` validates the input, times
the call, checks that every task is covered exactly once and recomputes J from scratch, so
every method is measured by the same yardstick.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import PlanningError
from .kernel_cache import drop_stale_kernels
from .objective import evaluate

drop_stale_kernels(Path(__file__).resolve().parent)


@dataclass
class PlannerResult:
    """What a registered planner returns: routes of task nodes, plus free-form statistics."""

    routes: list[list[int]]
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class Solution:
    """A validated multi-vehicle plan.

    Attributes
    ----------
    routes : list of list of int
        ``routes[k]`` are the task nodes (K..K+N-1) vehicle ``k`` visits, in order.
    objective : float
        J = alpha * total + (1 - alpha) * makespan.
    total, makespan : float
        Sum and maximum of the route lengths.
    lengths : list of float
        Per-route lengths (the return leg included when ``closed``).
    stats : dict
        Method-specific statistics; always holds ``time_s``.
    method, alpha, closed : as passed to :func:`solve`.
    """

    routes: list[list[int]]
    objective: float
    total: float
    makespan: float
    lengths: list[float]
    stats: dict[str, Any]
    method: str
    alpha: float
    closed: bool


class Planner(Protocol):
    def __call__(self, dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                 time_limit: float | None, closed: bool) -> PlannerResult: ...


_REGISTRY: dict[str, Planner] = {}

# Modules whose import registers planners; imported lazily on first use so that importing
# this package stays cheap (numba kernels compile on first use, not at import).
_PLANNER_MODULES = (
    ".exchange",        # exchange, lpt_balanced
    ".ortools_ref",     # ortools (OR-Tools from the bench extra, imported on use)
    ".baselines.hungarian_insertion",
    ".baselines.prioritized_mapf",
    ".baselines.christofides_clustering",
    ".baselines.grasp_2opt",
    ".baselines.genetic_mtsp",
    ".baselines.mst_cut_nn",
    ".baselines.nearest_insertion",
    ".baselines.round_robin",
)


def register(name: str) -> Callable[[Planner], Planner]:
    """Decorator registering a planner under ``name`` (see module docstring)."""

    def deco(fn: Planner) -> Planner:
        if name in _REGISTRY and _REGISTRY[name] is not fn:
            raise ValueError(f"planner {name!r} registered twice")
        _REGISTRY[name] = fn
        return fn

    return deco


def _load_all() -> None:
    for mod in _PLANNER_MODULES:
        importlib.import_module(mod, __name__)


def methods() -> list[str]:
    """Names of all registered planners."""
    _load_all()
    return sorted(_REGISTRY)


def check_routes(routes: list[list[int]], n_vehicles: int, n_nodes: int) -> None:
    """Raise ``AssertionError`` unless ``routes`` covers every task node exactly once."""
    assert len(routes) == n_vehicles, f"{len(routes)} routes for {n_vehicles} vehicles"
    seen = sorted(t for r in routes for t in r)
    assert seen == list(range(n_vehicles, n_nodes)), "tasks not covered exactly once"


def solve(dist: np.ndarray, n_vehicles: int, alpha: float = 0.5, method: str = "exchange",
          seed: int = 0, time_limit: float | None = None, closed: bool = False) -> Solution:
    """Plan routes for ``n_vehicles`` over the distance matrix ``dist``.

    Parameters
    ----------
    dist : ndarray, shape (K + N, K + N)
        Non-negative finite distances; rows/columns 0..K-1 are the starts.  May be asymmetric.
    n_vehicles : int
        K >= 1.
    alpha : float
        Weight of the total length against the makespan, in [0, 1].
    method : str
        A registered planner (see :func:`methods`).
    seed : int
        Seed of randomised methods; deterministic ones ignore it.
    time_limit : float or None
        Seconds the method may keep improving (methods without anytime behaviour ignore it).
    closed : bool
        Routes return to their start (the return leg counts in every length).

    Returns
    -------
    Solution

    Raises
    ------
    PlanningError
        Unknown method or invalid matrix.
    """
    dist = np.asarray(dist, dtype=np.float64)
    if dist.ndim != 2 or dist.shape[0] != dist.shape[1]:
        raise PlanningError(f"distance matrix must be square, got shape {dist.shape}")
    if n_vehicles < 1 or n_vehicles > dist.shape[0]:
        raise PlanningError(f"n_vehicles must be in 1..{dist.shape[0]}, got {n_vehicles}")
    if not np.all(np.isfinite(dist)) or np.any(dist < 0):
        raise PlanningError("distance matrix must be finite and non-negative")
    if not 0.0 <= alpha <= 1.0:
        raise PlanningError(f"alpha must be in [0, 1], got {alpha}")
    _load_all()
    try:
        planner = _REGISTRY[method]
    except KeyError:
        raise PlanningError(f"unknown method {method!r}; choose one of {', '.join(methods())}") from None
    t0 = time.perf_counter()
    result = planner(dist, n_vehicles, alpha=alpha, seed=seed, time_limit=time_limit, closed=closed)
    elapsed = time.perf_counter() - t0
    routes = [[int(t) for t in r] for r in result.routes]
    check_routes(routes, n_vehicles, dist.shape[0])
    J, total, makespan, lengths = evaluate(dist, routes, alpha, closed)
    stats = dict(result.stats)
    stats["time_s"] = elapsed
    return Solution(routes, J, total, makespan, lengths, stats, method, alpha, closed)
