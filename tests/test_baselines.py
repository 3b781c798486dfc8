"""The Table I baselines: valid plans on any matrix, seeds reproduce, each idea does its job."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_planner.planners import check_routes, methods, solve
from gcs_planner.planners.baselines._common import Insertion, mst_edges, randomized_two_opt
from gcs_planner.planners.baselines.christofides_clustering import (
    christofides_cycle,
    min_weight_perfect_matching,
)
from gcs_planner.planners.objective import evaluate, route_length

BASELINES = ["hungarian_insertion", "prioritized_mapf", "christofides_clustering", "grasp_2opt",
             "genetic_mtsp", "mst_cut_nn", "nearest_insertion", "round_robin"]
RANDOMISED = ["grasp_2opt", "genetic_mtsp", "round_robin"]


def euclidean(n_points: int, seed: int, asymmetric: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    xy = rng.random((n_points, 2)) * 1000.0
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    if asymmetric:  # e.g. climbing costs more than descending
        dist = dist * (1.0 + 0.5 * rng.random(dist.shape))
        np.fill_diagonal(dist, 0.0)
    return dist


def test_all_registered() -> None:
    assert set(BASELINES) <= set(methods())


@pytest.mark.parametrize("method", BASELINES)
@pytest.mark.parametrize("K, N, closed, asym", [(4, 40, False, False), (3, 25, True, True),
                                                (7, 3, False, True), (3, 0, False, False),
                                                (1, 12, True, False), (5, 5, False, False)])
def test_valid_plan(method: str, K: int, N: int, closed: bool, asym: bool) -> None:
    dist = euclidean(K + N, seed=K * 100 + N, asymmetric=asym)
    sol = solve(dist, K, alpha=0.5, method=method, seed=1, closed=closed)
    check_routes(sol.routes, K, K + N)
    assert sol.objective == pytest.approx(evaluate(dist, sol.routes, 0.5, closed)[0])
    if N < K:  # K > N: some vehicles must stay idle, and their routes are empty
        assert sum(1 for r in sol.routes if r) <= N


@settings(max_examples=15, deadline=None)
@given(K=st.integers(1, 6), N=st.integers(0, 14), seed=st.integers(0, 10**6),
       closed=st.booleans(), method=st.sampled_from(BASELINES))
def test_valid_on_random_matrices(K: int, N: int, seed: int, closed: bool, method: str) -> None:
    # arbitrary non-negative matrices: no symmetry, no triangle inequality, ties
    rng = np.random.default_rng(seed)
    dist = rng.integers(0, 20, size=(K + N, K + N)).astype(float)
    sol = solve(dist, K, method=method, seed=seed, closed=closed)
    check_routes(sol.routes, K, K + N)


@pytest.mark.parametrize("method", RANDOMISED)
def test_seed_reproduces(method: str) -> None:
    dist = euclidean(45, seed=7)
    a = solve(dist, 5, method=method, seed=11)
    b = solve(dist, 5, method=method, seed=11)
    c = solve(dist, 5, method=method, seed=12)
    assert a.routes == b.routes and a.objective == b.objective
    assert c.routes != a.routes


@pytest.mark.parametrize("method", sorted(set(BASELINES) - set(RANDOMISED)))
def test_deterministic_ignores_seed(method: str) -> None:
    dist = euclidean(45, seed=8)
    assert solve(dist, 5, method=method, seed=0).routes == solve(dist, 5, method=method, seed=99).routes


def test_randomised_beat_their_weakest_idea() -> None:
    """Search must pay: GRASP and the GA beat a random round-robin deal on geometry."""
    dist = euclidean(44, seed=3)
    rr = np.mean([solve(dist, 4, method="round_robin", seed=s).objective for s in range(5)])
    for method in ("grasp_2opt", "genetic_mtsp"):
        assert solve(dist, 4, method=method, seed=0).objective < 0.8 * rr


def test_hungarian_seeds_each_vehicle_with_its_assigned_task() -> None:
    # two vehicles far apart, each beside one task cluster: each gets its own cluster
    xy = np.array([[0, 0], [1000, 0], [10, 0], [20, 0], [990, 0], [980, 0]], float)
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    sol = solve(dist, 2, method="hungarian_insertion")
    assert sol.routes == [[2, 3], [4, 5]]


def test_nearest_insertion_is_optimal_on_a_line() -> None:
    # tasks on a line to the east of the only start: the optimal open route sweeps east
    xy = np.array([[0, 0]] + [[x, 0] for x in (50, 10, 40, 20, 30)], float)
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    sol = solve(dist, 1, method="nearest_insertion")
    assert sol.routes == [[2, 4, 5, 3, 1]] and sol.total == pytest.approx(50.0)


def test_prioritized_conflict_goes_to_higher_priority() -> None:
    # both vehicles are 10 from task 2; vehicle 0 has priority and claims it
    dist = np.array([[0, 50, 10, 30], [50, 0, 10, 40], [10, 10, 0, 20], [30, 40, 20, 0]], float)
    sol = solve(dist, 2, method="prioritized_mapf")
    assert sol.routes[0][0] == 2 and sol.routes[1] == [3]


def test_mst_cut_separates_clusters() -> None:
    rng = np.random.default_rng(0)
    centres = np.array([[0, 0], [5000, 0], [0, 5000]])
    tasks = np.concatenate([c + rng.random((8, 2)) * 100 for c in centres])
    starts = centres + 50.0
    xy = np.concatenate([starts, tasks])
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    sol = solve(dist, 3, method="mst_cut_nn")
    assert [sorted(r) for r in sol.routes] == [list(range(3 + 8 * k, 3 + 8 * (k + 1))) for k in range(3)]


def test_round_robin_balances_task_counts() -> None:
    sol = solve(euclidean(4 + 23, seed=2), 4, method="round_robin", seed=5)
    assert sorted(len(r) for r in sol.routes) == [5, 6, 6, 6]


def test_mst_edges_handle_zero_distances() -> None:
    # duplicate task positions: scipy would read the zero entries as missing edges
    sym = np.array([[0, 0, 5], [0, 0, 4], [5, 4, 0]], float)
    edges = mst_edges(sym)
    assert len(edges) == 2 and edges[:, 2].sum() == pytest.approx(4.0)


def test_matching_is_minimum() -> None:
    xy = np.array([[0, 0], [1, 0], [10, 0], [11, 0], [0, 10], [1, 10]], float)
    sym = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    pairs = {tuple(sorted(p)) for p in min_weight_perfect_matching(sym, np.arange(6))}
    assert pairs == {(0, 1), (2, 3), (4, 5)}


def test_christofides_within_three_halves_of_optimum() -> None:
    import itertools

    sym = euclidean(8, seed=4)
    cycle = christofides_cycle(sym)
    assert sorted(cycle) == list(range(8)) and cycle[0] == 0
    best = min(route_length(sym, 0, list(p), closed=True) for p in itertools.permutations(range(1, 8)))
    assert route_length(sym, 0, cycle[1:], closed=True) <= 1.5 * best + 1e-9


def test_two_opt_untangles_and_respects_asymmetry() -> None:
    xy = np.array([[0, 0], [1, 0], [3, 0], [2, 0], [4, 0]], float)
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    rng = np.random.default_rng(0)
    assert randomized_two_opt(dist, 0, [1, 2, 3, 4], False, rng) == [1, 3, 2, 4]
    # going "backwards" along the line costs 10x: the reversal must not look free
    asym = np.where(xy[:, None, 0] > xy[None, :, 0], 10.0, 1.0) * dist
    out = randomized_two_opt(asym, 0, [4, 3, 2, 1], False, rng)
    assert route_length(asym, 0, out) == pytest.approx(4.0)


def test_insertion_cache_matches_recomputation() -> None:
    dist = euclidean(12, seed=9, asymmetric=True)
    for closed in (False, True):
        state = Insertion(dist, 2, closed)
        for t in (5, 7, 3, 9):
            k = int(np.argmin(state.cost[t]))
            before = route_length(dist, k, state.routes[k], closed)
            expected = state.cost[t, k]
            state.insert(t, k)
            assert route_length(dist, k, state.routes[k], closed) - before == pytest.approx(expected)
            best_direct = min(
                route_length(dist, k, state.routes[k][:p] + [6] + state.routes[k][p:], closed)
                for p in range(len(state.routes[k]) + 1)
            ) - route_length(dist, k, state.routes[k], closed)
            assert state.cost[6, k] == pytest.approx(best_direct)


def test_insertion_cache_agrees_with_single_cheapest_insertion() -> None:
    from gcs_planner.planners.moves import cheapest_insertion

    dist = euclidean(15, seed=10, asymmetric=True)
    for closed in (False, True):
        state = Insertion(dist, 3, closed)
        for t in (4, 9, 12, 6, 8):
            state.insert(t, t % 3)
        for t in np.flatnonzero(state.unassigned):
            for k in range(3):
                _, added = cheapest_insertion(dist, k, state.routes[k], int(t), closed)
                assert state.cost[t, k] == pytest.approx(added)
