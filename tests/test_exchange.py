"""The Iterative Exchange planner (planners/exchange.py) and the OR-Tools reference."""

from __future__ import annotations

import builtins
import itertools
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_planner.errors import PlanningError
from gcs_planner.planners import methods, solve
from gcs_planner.planners.exchange import iterative_exchange
from gcs_planner.planners.objective import evaluate, route_length


def matrix(seed: int, M: int, asymmetric: bool = False, clustered: bool = False) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if clustered:
        centres = rng.random((3, 2)) * 100.0
        P = centres[rng.integers(0, 3, M)] + rng.normal(0.0, 4.0, (M, 2))
    else:
        P = rng.random((M, 2)) * 100.0
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    if asymmetric:
        D = D * rng.uniform(0.6, 1.6, size=D.shape)
    np.fill_diagonal(D, 0.0)
    return D


def brute_force(D: np.ndarray, K: int, alpha: float, closed: bool) -> tuple[float, float, float]:
    """Exact lexicographic min of (J, makespan, total) over every assignment and order.

    For a fixed assignment the shortest order of each route minimises all three at once.
    """
    N = D.shape[0] - K
    best_len: dict[tuple[int, frozenset], float] = {}

    def route_best(k: int, tasks: frozenset) -> float:
        key = (k, tasks)
        if key not in best_len:
            best_len[key] = min(route_length(D, k, list(p), closed)
                                for p in itertools.permutations(tasks))
        return best_len[key]

    best = (np.inf, np.inf, np.inf)
    for assign in itertools.product(range(K), repeat=N):
        lengths = [route_best(k, frozenset(K + t for t in range(N) if assign[t] == k))
                   for k in range(K)]
        cand = (alpha * sum(lengths) + (1 - alpha) * max(lengths), max(lengths), sum(lengths))
        if cand[0] < best[0] - 1e-9 or (cand[0] <= best[0] + 1e-9 and cand[1:] < best[1:]):
            best = cand
    return best


def test_methods_are_registered():
    assert {"exchange", "lpt_balanced", "ortools"} <= set(methods())


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.integers(0, 14), st.booleans(),
       st.booleans(), st.floats(0.0, 1.0))
def test_every_task_once_and_exact_objective(seed, K, N, asym, closed, alpha):
    D = matrix(seed, K + N, asym)
    start = solve(D, K, alpha, "lpt_balanced", closed=closed)
    sol = solve(D, K, alpha, "exchange", closed=closed, time_limit=0)   # checks coverage
    assert sorted(t for r in sol.routes for t in r) == list(range(K, K + N))
    J, total, makespan, lengths = evaluate(D, sol.routes, alpha, closed)
    assert sol.objective == pytest.approx(J, rel=1e-12, abs=1e-12)
    assert sol.stats["local_optimum_J" if N else "sweeps"] is not None
    if N:
        assert sol.stats["start_J"] == pytest.approx(start.objective, rel=1e-9)
        assert sol.stats["local_optimum_J"] == pytest.approx(J, rel=1e-9)
    assert sol.objective <= start.objective + 1e-9 * max(1.0, start.objective)


def test_more_vehicles_than_tasks_leaves_empty_routes():
    D = matrix(1, 9 + 3)
    for closed in (False, True):
        sol = solve(D, 9, 0.5, "exchange", closed=closed, time_limit=0)
        assert len(sol.routes) == 9
        assert sum(1 for r in sol.routes if not r) >= 6
        assert sol.objective == pytest.approx(brute_force(D, 9, 0.5, closed)[0])


@pytest.mark.parametrize("closed", [False, True])
def test_single_vehicle_is_an_open_tsp(closed):
    for seed in range(6):
        D = matrix(seed, 8, asymmetric=seed % 2 == 1)
        exact = min(route_length(D, 0, list(p), closed)
                    for p in itertools.permutations(range(1, 8)))
        sol = solve(D, 1, 0.5, "exchange", closed=closed, time_limit=0)
        assert sol.objective >= exact - 1e-9
        anytime = iterative_exchange(D, 1, 0.5, closed, seed=seed, ils_iterations=300)
        assert route_length(D, 0, anytime.routes[0], closed) == pytest.approx(exact)


@pytest.mark.parametrize("alpha", [0.0, 1.0, 0.5])
def test_pure_total_pure_makespan_and_mixed_match_brute_force(alpha):
    hits = 0
    for seed in range(5):
        D = matrix(100 + seed, 3 + 6, asymmetric=seed == 4, clustered=seed % 2 == 0)
        exact = brute_force(D, 3, alpha, closed=seed == 3)
        res = iterative_exchange(D, 3, alpha, closed=seed == 3, seed=seed, ils_iterations=2000)
        J, total, makespan, _ = evaluate(D, res.routes, alpha, closed=seed == 3)
        assert J >= exact[0] - 1e-9
        # ties are broken by makespan, then total: alpha = 0 must also fly the least total
        hits += (J, makespan, total) == pytest.approx(exact, rel=1e-9)
    assert hits == 5


def test_same_seed_same_result_and_anytime_never_worse():
    D = matrix(11, 4 + 40, clustered=True)
    a = iterative_exchange(D, 4, 0.5, False, seed=3, ils_iterations=60)
    b = iterative_exchange(D, 4, 0.5, False, seed=3, ils_iterations=60)
    assert a.routes == b.routes
    plain = solve(D, 4, 0.5, "exchange", time_limit=0)
    assert plain.routes == solve(D, 4, 0.5, "exchange", seed=9, time_limit=0).routes
    timed = solve(D, 4, 0.5, "exchange", time_limit=0.5, seed=1)
    assert timed.stats["ils_iterations"] > 0
    assert timed.objective <= plain.objective + 1e-9
    assert evaluate(D, a.routes, 0.5)[0] <= plain.objective + 1e-9


def test_parallel_chains_keep_the_best_chain_and_are_reproducible():
    # chain 0 is the plain ILS with the caller's seed whether or not a second chain runs
    # beside it (in another thread, on the soft makespan); the plan is the better chain's
    D = matrix(12, 5 + 60)
    one = iterative_exchange(D, 5, 0.5, seed=4, ils_iterations=400, chains=1)
    two = iterative_exchange(D, 5, 0.5, seed=4, ils_iterations=400, chains=2)
    again = iterative_exchange(D, 5, 0.5, seed=4, ils_iterations=400, chains=2)
    J_one, J_two = evaluate(D, one.routes, 0.5)[0], evaluate(D, two.routes, 0.5)[0]
    assert two.stats["chain_J"][0] == pytest.approx(J_one, rel=1e-12)
    assert J_two == pytest.approx(min(two.stats["chain_J"]), rel=1e-12)
    assert J_two <= J_one + 1e-9
    assert two.stats["ils_iterations"] == 800
    assert again.routes == two.routes
    assert sorted(t for r in two.routes for t in r) == list(range(5, 65))


def test_ctrl_c_stops_the_parallel_chains_at_once():
    # the chains run in threads until the deadline; an operator's Ctrl-C must not wait for it
    # A background job of a non-interactive shell (a CI script's `cmd &`) starts with SIGINT
    # ignored, and Python then installs no handler: the child takes it as a terminal gives it.
    code = ("import faulthandler, numpy as np, signal, sys\n"
            "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
            "from gcs_planner.planners.exchange import iterative_exchange\n"
            "P = np.random.default_rng(0).random((84, 2)) * 1e4\n"
            "D = np.linalg.norm(P[:, None] - P[None], axis=2)\n"
            "iterative_exchange(D, 4, 0.5, seed=0, ils_iterations=50, chains=2)\n"
            "print('planning', flush=True)\n"
            "faulthandler.dump_traceback_later(25)\n"   # where it hangs, if it ever does
            "iterative_exchange(D, 4, 0.5, seed=0, time_limit=120, chains=2)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "planning"
        time.sleep(1.0)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"still running 30 s after Ctrl-C:\n{proc.communicate()[1][-4000:]}")
        assert time.monotonic() - sent < 5.0
        assert "KeyboardInterrupt" in err
    finally:
        proc.kill()
        proc.wait()


def test_soft_makespan_tends_to_the_makespan():
    from gcs_planner.planners.exchange import _soft_J
    from gcs_planner.planners.moves import PENALTY

    L = np.array([3.0, 9.0, 8.5, 0.0])
    free = np.full(4, np.inf)
    for width in (1.0, 0.1, 1e-3):
        soft = _soft_J(L, free, 0.25, width)
        assert soft >= 0.25 * L.sum() + 0.75 * 9.0
    assert _soft_J(L, free, 0.25, 1e-3) == pytest.approx(0.25 * L.sum() + 0.75 * 9.0, rel=1e-9)
    # the second-longest route is paid for while the width is comparable to the gap
    assert _soft_J(np.array([3.0, 9.0, 8.0, 0.0]), free, 0.25, 1.0) < _soft_J(L, free, 0.25, 1.0)
    # and a route over its limit pays the penalty on each metre over
    capped = np.array([np.inf, 8.0, np.inf, np.inf])
    assert _soft_J(L, capped, 0.25, 1e-3) == pytest.approx(
        _soft_J(L, free, 0.25, 1e-3) + PENALTY * 1.0, rel=1e-9)


@pytest.mark.parametrize("closed", [False, True])
def test_anytime_moves_keep_every_task_once_and_exact_objective(closed):
    # thousands of ILS iterations, a tenth of them block moves (reversed blocks included),
    # on asymmetric and clustered matrices: the plan stays a partition, never worse than
    # the local optimum it started from
    for seed in range(3):
        D = matrix(200 + seed, 4 + 45, asymmetric=seed != 1, clustered=seed != 2)
        res = iterative_exchange(D, 4, 0.5, closed, seed=seed, ils_iterations=3000)
        assert sorted(t for r in res.routes for t in r) == list(range(4, 49))
        J = evaluate(D, res.routes, 0.5, closed)[0]
        assert J <= res.stats["local_optimum_J"] * (1 + 1e-12)
        assert J < solve(D, 4, 0.5, "lpt_balanced", closed=closed).objective


def test_ortools_reference_optimises_the_same_objective():
    pytest.importorskip("ortools", reason="OR-Tools is the bench extra: pip install -e '.[bench]'")
    D = matrix(5, 2 + 6, asymmetric=True)
    for closed, alpha in ((False, 0.5), (True, 0.5), (False, 1.0)):
        sol = solve(D, 2, alpha, "ortools", time_limit=0.5, closed=closed)
        assert sol.objective == pytest.approx(brute_force(D, 2, alpha, closed)[0], rel=1e-6)


def test_ortools_missing_is_a_clear_error(monkeypatch):
    real_import = builtins.__import__

    def no_ortools(name, *args, **kwargs):
        if name.startswith("ortools"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ortools)
    with pytest.raises(PlanningError, match=r"pip install \.\[bench\]"):
        solve(matrix(0, 5), 2, 0.5, "ortools", time_limit=0.1)


@pytest.mark.parametrize("closed", [False, True])
def test_cyclic_transfer_rotates_strings_and_keeps_the_state_exact(closed):
    # strings move along a cycle of at least three routes; every route keeps a task, the
    # plan stays a partition and the compiled state matches a recomputation from scratch
    from gcs_planner.planners.exchange import _cyclic_transfer, _seed
    from gcs_planner.planners.moves import make_state, state_routes

    K, N = 5, 40
    D0 = matrix(41, K + N, asymmetric=closed)
    start = [list(range(K + 8 * k, K + 8 * k + 8)) for k in range(K)]
    owner, cyc = np.empty(K + N, np.int64), np.empty((3, K), np.int64)
    for seed in range(20):
        D, st = make_state(D0, K, start, 0.5, closed)
        _seed(seed)
        assert _cyclic_transfer(D, st, closed, 0.5, 10, np.empty(K + N, np.int64), owner,
                                cyc)
        routes = state_routes(st)
        assert sorted(t for r in routes for t in r) == list(range(K, K + N))
        assert all(routes)
        moved = [k for k in range(K) if set(routes[k]) != set(start[k])]
        assert len(moved) >= 3
        for k, r in enumerate(routes):
            assert st.L[k] == pytest.approx(route_length(D, k, r, closed))
            assert all(st.rof[t] == k and st.pos[t] == m for m, t in enumerate(r, 1))
        assert st.obj[0] == pytest.approx(evaluate(D, routes, 0.5, closed)[0])
    # fewer than three routes with two tasks: nothing to rotate
    D, st = make_state(D0, K, [list(range(K, K + N - 3)), [K + N - 3], [K + N - 2],
                               [K + N - 1], []], 0.5, closed)
    before = state_routes(st)
    assert not _cyclic_transfer(D, st, closed, 0.5, 10, np.empty(K + N, np.int64), owner,
                                cyc)
    assert state_routes(st) == before


@pytest.mark.parametrize("closed", [False, True])
def test_route_split_gives_unused_vehicles_work_and_keeps_the_state_exact(closed):
    # one vehicle flies everything: the split hands strings of it to unused vehicles, the
    # plan stays a partition and the compiled state matches a recomputation from scratch
    from gcs_planner.planners.exchange import _seed, _split_routes
    from gcs_planner.planners.moves import make_state, state_routes

    D0 = matrix(31, 4 + 30, asymmetric=True, clustered=True)
    D, st = make_state(D0, 4, [list(range(4, 34)), [], [], []], 0.5, closed)
    _seed(5)
    assert _split_routes(D, st, closed, 0.5, np.empty(34, np.int64))
    routes = state_routes(st)
    assert sum(1 for r in routes if r) >= 2
    assert sorted(t for r in routes for t in r) == list(range(4, 34))
    for k, r in enumerate(routes):
        assert st.L[k] == pytest.approx(route_length(D, k, r, closed))
    assert st.obj[0] == pytest.approx(evaluate(D, routes, 0.5, closed)[0])
    # every vehicle flying: nothing to split into
    D, st = make_state(D0, 4, [list(range(4 + 8 * k, 12 + 8 * k)) for k in range(3)]
                       + [list(range(28, 34))], 0.5, closed)
    before = state_routes(st)
    assert not _split_routes(D, st, closed, 0.5, np.empty(34, np.int64))
    assert state_routes(st) == before


def tempting(seed: int = 30) -> tuple[np.ndarray, int]:
    """Three clusters, K = 3: the paper's local optimum leaves vehicle 0 idle although a
    string of tasks would lower J by 16 % (found by a scan of seeded instances)."""
    rng = np.random.default_rng(seed)
    K, N = int(rng.integers(3, 6)), int(rng.integers(12, 30))
    centres = rng.random((3, 2)) * 100
    P = np.vstack([rng.random((K, 2)) * 100,
                   centres[rng.integers(0, 3, N)] + rng.normal(0, 5, (N, 2))])
    return np.linalg.norm(P[:, None] - P[None], axis=2), K


def string_moves_to_idle(routes: list[list[int]]):
    """Every plan that moves one string of one route, as it is or reversed, to an idle vehicle."""
    for u, idle in enumerate(routes):
        if idle:
            continue
        for r, route in enumerate(routes):
            for s in range(len(route)):
                for e in range(s + 1, len(route) + 1):
                    for piece in (route[s:e], route[s:e][::-1]):
                        new = [list(x) for x in routes]
                        new[u] = list(piece)
                        new[r] = route[:s] + route[e:]
                        yield new


@pytest.mark.parametrize("closed", [False, True])
def test_default_search_leaves_no_vehicle_idle_where_work_lowers_J(closed):
    D, K = tempting()
    plain = solve(D, K, 0.5, "exchange", time_limit=0, closed=closed)
    assert not all(plain.routes)                # the paper's local optimum leaves one idle
    for res in (solve(D, K, 0.5, "exchange", closed=closed),
                # the feeding alone, from the paper's plan (the search may fix it first)
                iterative_exchange(D, K, 0.5, closed, ils_iterations=1)):
        J = evaluate(D, res.routes, 0.5, closed)[0]
        # open routes: the idle vehicle should fly (-16 %); closed ones: it may stay idle
        assert J <= plain.objective * (1.0 if closed else 0.9)
        for other in string_moves_to_idle(res.routes):
            assert evaluate(D, other, 0.5, closed)[0] >= J - 1e-9 * J


def test_default_search_gives_the_same_plan_whatever_the_threads_and_batches(monkeypatch):
    from gcs_planner.planners import exchange as ex

    D = matrix(7, 4 + 24, clustered=True)
    one = solve(D, 4, 0.5, "exchange", threads=1)
    two = solve(D, 4, 0.5, "exchange", threads=2)
    assert one.routes == two.routes and one.stats["chain_J"] == two.stats["chain_J"]
    assert one.stats["ils_iterations"] == two.stats["ils_iterations"] > 0
    assert one.objective <= solve(D, 4, 0.5, "exchange", time_limit=0).objective
    # the annealing temperature is a function of the iteration: batches of any size (here
    # one or two iterations, then ~20 ms) give the same plan
    budget = ex.Budget(iterations=2000, cycle=500, stall=2)
    args = (D, 4, 0.5, False, 3, budget, ex.MAX_SWEEPS, ex.NEIGHBOURS, ex.KL_DEPTH, 2, 2, False)
    big = ex._search(*args)
    monkeypatch.setattr(ex, "BATCH_S", 1e-9)
    small = ex._search(*args)
    assert small.routes == big.routes and small.stats["chain_J"] == big.stats["chain_J"]
    assert small.stats["ils_accepted"] == big.stats["ils_accepted"]


def test_the_clock_starts_after_the_kernels_are_ready(monkeypatch):
    from gcs_planner.planners import exchange as ex

    def slow_prepare():
        time.sleep(0.6)     # a first run compiles here (~40 s after an install)

    D = matrix(8, 3 + 30)
    ex.prepare_kernels()
    monkeypatch.setattr(ex, "prepare_kernels", slow_prepare)
    res = ex.iterative_exchange(D, 3, 0.5, time_limit=0.3)
    assert res.stats["ils_iterations"] > 0          # the search got its time
    monkeypatch.setattr(ex, "prepare_kernels", lambda: None)
    monkeypatch.setattr(ex.exchange, "prepare", slow_prepare)
    sol = solve(D, 3, 0.5, "exchange", time_limit=0.3)
    assert sol.stats["ils_iterations"] > 0 and sol.stats["time_s"] < 0.55


def test_search_progress_line(capsys):
    D = matrix(9, 3 + 20)
    solve(D, 3, 0.5, "exchange", progress=True)
    err = capsys.readouterr().err
    assert "search" in err and "iterations" in err and "best J" in err
    solve(D, 3, 0.5, "exchange", time_limit=0.3, progress=True)
    err = capsys.readouterr().err
    assert "/0.3 s" in err and "best J" in err


def test_route_length_limits_are_kept_where_a_plan_within_them_exists():
    # a vehicle's endurance, as the pipeline derives it from a failed check
    D = matrix(13, 4 + 30)
    free = solve(D, 4, 0.5, "exchange")
    k = int(np.argmax(free.lengths))
    caps = [np.inf] * 4
    caps[k] = 0.9 * free.lengths[k]
    for time_limit in (None, 0.5):
        capped = solve(D, 4, 0.5, "exchange", time_limit=time_limit, max_lengths=caps)
        assert capped.lengths[k] <= caps[k] * (1 + 1e-9)
        assert capped.objective == pytest.approx(evaluate(D, capped.routes, 0.5)[0])
    unbinding = solve(D, 4, 0.5, "exchange", max_lengths=[1e12] * 4)   # never binding
    assert unbinding.routes == free.routes
    with pytest.raises(PlanningError, match="takes no route length limits"):
        solve(D, 4, 0.5, "lpt_balanced", max_lengths=caps)
    with pytest.raises(PlanningError, match="3 route length limits for 4 vehicles"):
        solve(D, 4, 0.5, "exchange", max_lengths=caps[:3])


def test_a_large_plan_is_searched_locally_and_stays_exact():
    # beyond LOCAL_N tasks the descents scan only around the changes: the plan must stay a
    # partition whose J the state tracks exactly, and the search never loses the optimum
    from gcs_planner.planners import exchange as ex

    N, K = ex.LOCAL_N + 50, 12
    D = matrix(21, K + N, clustered=True)
    assert ex.search_params(N, 10, 6, False).local and not ex.search_params(200, 10, 6, False).local
    res = iterative_exchange(D, K, 0.5, seed=2, ils_iterations=1500, chains=1)
    assert sorted(t for r in res.routes for t in r) == list(range(K, K + N))
    J = evaluate(D, res.routes, 0.5)[0]
    assert res.stats["chain_J"][0] == pytest.approx(J, rel=1e-9)
    assert J < res.stats["local_optimum_J"]
