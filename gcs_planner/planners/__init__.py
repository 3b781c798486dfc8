"""Multi-vehicle task allocation and ordering on a plain distance matrix.

``solve(dist, n_vehicles, alpha, method, seed, time_limit, closed, threads=, progress=)`` is
the one entry point used by the CLI, the benchmark and the tests.  Planners know nothing of
terrain, files or MAVLink.  Nodes 0..K-1 of ``dist`` are the vehicle starts, K..K+N-1 the
tasks; see :mod:`gcs_planner.planners.objective` for the objective J.

A planner is a function registered with :func:`register`::

    @register("name")
    def my_planner(dist, n_vehicles, *, alpha, seed, time_limit, closed, threads,
                   progress) -> PlannerResult

that returns the routes (and optional statistics); :func:`solve` validates the input, times
the call, checks that every task is covered exactly once and recomputes J from scratch, so
every method is measured by the same yardstick.  A planner with compiled kernels exposes
them as a ``prepare()`` attribute, which :func:`solve` calls before its clock starts (a
time limit counts planning, not compiling).
"""

from __future__ import annotations

import importlib
import inspect
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..errors import PlanningError
from .kernel_cache import install
from .objective import evaluate

#: The package's directory: every kernel compiled from a source under it is cached with a
#: hash of all of them (:mod:`.kernel_cache`).
PACKAGE_DIR = Path(__file__).resolve().parent
install(PACKAGE_DIR)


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
                 time_limit: float | None, closed: bool, threads: int | None,
                 progress: bool | None) -> PlannerResult: ...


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


def takes_length_limits(method: str) -> bool:
    """Whether the registered planner ``method`` takes per-route length limits."""
    _load_all()
    planner = _REGISTRY.get(method)
    return planner is not None and "max_lengths" in inspect.signature(planner).parameters


def prepare_in_background(method: str) -> None:
    """Start compiling (or loading from the cache) ``method``'s kernels on a daemon thread.

    ``gcs-planner plan`` calls it before it reads the DEM and computes the oracle, so that
    the kernels are ready, or nearly, when the planner starts (:func:`solve` then waits for
    them; a failure here is left for it to raise).  Unknown methods are left to it too.
    """
    _load_all()
    prepare = getattr(_REGISTRY.get(method), "prepare", None)
    if prepare is not None:
        threading.Thread(target=_quietly, args=(prepare,), name=f"prepare-{method}",
                         daemon=True).start()


def _quietly(fn: Callable[[], None]) -> None:
    try:
        fn()
    except Exception:  # noqa: BLE001 -- solve() prepares again and raises it
        pass


def check_routes(routes: list[list[int]], n_vehicles: int, n_nodes: int,
                 method: str | None = None) -> None:
    """Check that ``routes`` is one route per vehicle visiting every task node exactly once.

    :func:`solve` runs it on every planner's answer, so that a faulty planner never hands
    the stitcher a plan that drops or repeats a task (raised, not asserted: it holds under
    ``python -O`` too).

    Raises
    ------
    PlanningError
        Naming the planner and what is wrong: the number of routes, a node that is no task,
        tasks visited twice or never.
    """
    who = f"planner {method!r}" if method is not None else "the planner"
    problems = []
    if len(routes) != n_vehicles:
        problems.append(f"{len(routes)} routes for {n_vehicles} vehicles")
    flat = [t for r in routes for t in r]
    alien = sorted({t for t in flat if not n_vehicles <= t < n_nodes})
    if alien:
        problems.append(f"node(s) {_listed(alien)} visited, which are no tasks (tasks are "
                        f"nodes {n_vehicles}..{n_nodes - 1})")
    else:
        visits = np.bincount(np.asarray(flat, dtype=np.int64) - n_vehicles,
                             minlength=n_nodes - n_vehicles)
        for bad, what in ((visits > 1, "visited more than once"),
                          (visits == 0, "never visited")):
            if bad.any():
                problems.append(f"task node(s) {_listed(np.flatnonzero(bad) + n_vehicles)} "
                                f"{what}")
    if problems:
        raise PlanningError(f"{who} returned an invalid plan: {'; '.join(problems)}; this is a "
                            "fault of the planner, not of the mission: report it and plan "
                            "with another --method")


def _listed(nodes: Sequence[int], most: int = 8) -> str:
    """``2, 5, 9`` (and how many more)."""
    nodes = [int(n) for n in nodes]
    more = f" and {len(nodes) - most} more" if len(nodes) > most else ""
    return ", ".join(map(str, nodes[:most])) + more


def solve(dist: np.ndarray, n_vehicles: int, alpha: float = 0.5, method: str = "exchange",
          seed: int = 0, time_limit: float | None = None, closed: bool = False, *,
          threads: int | None = None, progress: bool | None = False,
          max_lengths: Sequence[float] | None = None) -> Solution:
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
        Seconds for the whole call (methods without anytime behaviour ignore it).  For
        ``exchange``: None runs its default search, whose budget is counted in iterations
        (the same plan on any machine), and 0 the paper's plain Algorithm 1.
    closed : bool
        Routes return to their start (the return leg counts in every length).
    threads : int or None
        Threads a parallel method may use (None: the usable cores).  ``exchange`` gives the
        same plan for a given seed and budget counted in iterations whatever the number.
    progress : bool or None
        A progress line on stderr for methods that search (None: when it is a terminal).
    max_lengths : sequence of float or None
        A length limit per route (``inf``: none), for the methods that take limits
        (:func:`takes_length_limits`); J stays the paper's, the limits steer the search.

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
    if threads is not None and threads < 1:
        raise PlanningError(f"threads must be at least 1, got {threads}")
    prepare = getattr(planner, "prepare", None)
    if prepare is not None:
        prepare()
    t0 = time.perf_counter()
    options: dict[str, Any] = {}
    if max_lengths is not None:
        if not takes_length_limits(method):
            raise PlanningError(f"method {method!r} takes no route length limits")
        options["max_lengths"] = [float(x) for x in max_lengths]
    result = planner(dist, n_vehicles, alpha=alpha, seed=seed, time_limit=time_limit,
                     closed=closed, threads=threads, progress=progress, **options)
    elapsed = time.perf_counter() - t0
    routes = [[int(t) for t in r] for r in result.routes]
    check_routes(routes, n_vehicles, dist.shape[0], method)
    J, total, makespan, lengths = evaluate(dist, routes, alpha, closed)
    stats = dict(result.stats)
    stats["time_s"] = elapsed
    return Solution(routes, J, total, makespan, lengths, stats, method, alpha, closed)
