"""Reference solver ``"ortools"``: Google OR-Tools routing on the same objective J.

Model (exactly J of eq. 1): the arc cost of every vehicle is ``alpha * d`` and a distance
dimension carries ``d`` with a global span cost coefficient ``1 - alpha``; the span of a
vehicle is its route length, so the global span cost is ``(1 - alpha) * makespan``.  Open
routes end at one extra *free end* node, reached at zero cost from everywhere and shared by
all vehicles; closed routes end at their own start.  OR-Tools needs integer costs: distances
are scaled so that the longest arc is 10^6 units and both weights by 10^6, which leaves the
rounding error of J below ~1e-6 relative.  With alpha = 0 the arcs keep a weight of 1e-6
(J + 1e-6 * total), which GLS needs to make progress on a pure makespan.

Search: PATH_CHEAPEST_ARC first solution, then GUIDED_LOCAL_SEARCH until ``time_limit``
(without a time limit: plain local search to a local optimum).  OR-Tools is a benchmark
extra (``pip install .[bench]``), imported only when the method runs.
"""

from __future__ import annotations

import numpy as np

from ..errors import PlanningError
from . import PlannerResult, register

_DIST_UNITS = 1_000_000     # the longest arc, in integer units
_WEIGHT_UNITS = 1_000_000   # alpha and 1 - alpha, in integer units


def _import_ortools():
    try:
        from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    except ImportError:
        raise PlanningError("method 'ortools' needs OR-Tools: pip install .[bench]") from None
    return pywrapcp, routing_enums_pb2


@register("ortools")
def ortools_routing(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                    time_limit: float | None, closed: bool, threads: int | None = None,
                    progress: bool | None = None) -> PlannerResult:
    """Solve J with OR-Tools routing (guided local search for ``time_limit`` seconds).

    ``seed`` is ignored: OR-Tools' search is deterministic for a given time budget
    (up to timing).  Stats hold OR-Tools' own objective in scaled units.
    """
    pywrapcp, enums = _import_ortools()
    K = n_vehicles
    M = dist.shape[0]
    D = np.array(dist, dtype=np.float64)
    np.fill_diagonal(D, 0.0)
    scale = _DIST_UNITS / max(float(D.max()), 1e-300)
    if closed:
        di = np.rint(D * scale).astype(np.int64)
        ends = list(range(K))
    else:
        di = np.zeros((M + 1, M + 1), np.int64)
        di[:M, :M] = np.rint(D * scale)
        ends = [M] * K          # the free end: zero cost from every node
    # alpha = 0 keeps a 1e-6 arc weight: with zero arc costs guided local search has no
    # arc penalties to work with and stalls; it is also the planner's tie-break by total
    w_arc = max(1, int(round(alpha * _WEIGHT_UNITS)))
    w_span = _WEIGHT_UNITS - int(round(alpha * _WEIGHT_UNITS))
    manager = pywrapcp.RoutingIndexManager(di.shape[0], K, list(range(K)), ends)
    routing = pywrapcp.RoutingModel(manager)
    # matrix callbacks run in C++ (a Python callback would make the reference ~10x slower)
    dist_idx = routing.RegisterTransitMatrix(di.tolist())
    arc_idx = routing.RegisterTransitMatrix((di * w_arc).tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(arc_idx)
    horizon = int(di.max()) * di.shape[0] + 1     # no route is longer
    routing.AddDimension(dist_idx, 0, horizon, True, "distance")
    routing.GetDimensionOrDie("distance").SetGlobalSpanCostCoefficient(w_span)

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = enums.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    if time_limit is not None:
        params.local_search_metaheuristic = enums.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
        params.time_limit.FromMilliseconds(max(1, int(time_limit * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        raise PlanningError("OR-Tools found no solution; give it a longer time limit")
    routes = []
    for k in range(K):
        idx = routing.Start(k)
        route = []
        while True:
            idx = solution.Value(routing.NextVar(idx))
            if routing.IsEnd(idx):
                break
            route.append(manager.IndexToNode(idx))
        routes.append(route)
    return PlannerResult(routes, {"ortools_objective": solution.ObjectiveValue(),
                                  "scale": scale})
