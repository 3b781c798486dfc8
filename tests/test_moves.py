"""Move kernels of planners/moves.py: every O(1) delta equals the change recomputed from scratch."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_planner.planners import moves as mv
from gcs_planner.planners.objective import evaluate, objective, route_length


def random_matrix(rng: np.random.Generator, M: int, asymmetric: bool) -> np.ndarray:
    P = rng.random((M, 2)) * 100.0
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    if asymmetric:   # wind-like: a direction-dependent surcharge, still non-negative
        D = D * rng.uniform(0.6, 1.6, size=D.shape)
    np.fill_diagonal(D, 0.0)
    return D


def random_routes(rng: np.random.Generator, K: int, N: int) -> list[list[int]]:
    tasks = rng.permutation(np.arange(K, K + N))
    cuts = np.sort(rng.integers(0, N + 1, size=K - 1))
    return [[int(t) for t in part] for part in np.split(tasks, cuts)]


instances = st.tuples(st.integers(0, 2**32 - 1), st.integers(1, 4), st.integers(1, 12),
                      st.booleans(), st.booleans(), st.sampled_from([0.0, 0.3, 1.0]))


def setup(params):
    seed, K, N, asym, closed, alpha = params
    rng = np.random.default_rng(seed)
    D = random_matrix(rng, K + N, asym)
    routes = random_routes(rng, K, N)
    Dz, state = mv.make_state(D, K, routes, alpha, closed)
    return rng, D, Dz, state, routes, K, N, closed, alpha


def check_state(D, state, K, alpha, closed):
    """The cached state equals a from-scratch evaluation of its routes."""
    routes = mv.state_routes(state)
    J, total, makespan, lengths = evaluate(D, routes, alpha, closed)
    np.testing.assert_allclose(state.L, lengths, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(state.obj[:3], [J, makespan, total], rtol=1e-9, atol=1e-9)
    for k, r in enumerate(routes):
        for m, t in enumerate(r, start=1):
            assert state.rof[t] == k and state.pos[t] == m
    return routes


def predicted_score(state, alpha, i, Li, j, Lj):
    L = state.L.copy()
    L[i] = Li
    if j >= 0:
        L[j] = Lj
    return objective(L, alpha), L


@settings(max_examples=60, deadline=None)
@given(instances)
def test_relocate_delta_matches_recomputation(params):
    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    for _ in range(6):
        t = int(rng.integers(K, K + N))
        x = int(rng.integers(0, K + N))
        if x == t:
            continue
        gain = mv.removal_gain(Dz, s.R, s.n, s.rof[t], s.pos[t], closed)
        c = mv.insertion_after(Dz, s.R, s.n, s.rof, s.pos, closed, t, x)
        i, Li, j, Lj = mv.relocate_lengths(Dz, s.R, s.L, s.rof, s.pos, t, x, gain, c)
        if i < 0:       # no-op: x is t's predecessor
            assert s.R[s.rof[t], s.pos[t] - 1] == x
            continue
        J_pred, L_pred = predicted_score(s, alpha, i, Li, j, Lj)
        sc = mv.snapshot(s, alpha)
        assert mv.score(sc, s.L, s.cap, i, Li, j, Lj)[0] == pytest.approx(J_pred, rel=1e-12)
        mv.relocate_apply(Dz, s, closed, alpha, t, x)
        routes = check_state(D, s, K, alpha, closed)
        np.testing.assert_allclose(s.L, L_pred, rtol=1e-9, atol=1e-9)
        assert routes[s.rof[x]][s.pos[x]] == t          # t now follows x


@settings(max_examples=200, deadline=None)
@given(instances, st.booleans())
def test_relocate_scan_finds_the_best_improving_candidate(params, metric):
    # the scan skips candidates that cannot improve J without scoring them: along a whole
    # descent it must still return the best improving relocate of its candidate set (route
    # heads, both sides of each neighbour), recomputed from scratch, also where D breaks
    # the triangle inequality (negative insertion costs)
    from gcs_planner.planners.objective import better

    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    if not metric:
        D = rng.random(D.shape) * 100.0
        np.fill_diagonal(D, 0.0)
        Dz, s = mv.make_state(D, K, routes, alpha, closed)
    nl = mv.neighbour_lists(Dz, K, 4)

    def moved(routes, t, x):
        new = [[v for v in q if v != t] for q in routes]
        rx = int(s.rof[x])
        new[rx].insert(new[rx].index(x) + 1 if x >= K else 0, t)
        J, total, makespan, _ = evaluate(D, new, alpha, closed)
        return (J, makespan, total)

    for _ in range(3 * N):
        ms = s.obj[1]
        chosen = []
        for critical in (True, False):
            best, best_move = (s.obj[0], s.obj[1], s.obj[2]), None
            for k, r in enumerate(routes):
                if mv._is_critical(s.L, ms, k) != critical:
                    continue
                for t in r:
                    before = [int(s.R[s.rof[u], s.pos[u] - 1]) for u in nl[t]]
                    for x in [*range(K), *(int(u) for u in nl[t]), *before]:
                        if x != t and x != s.R[s.rof[t], s.pos[t] - 1]:
                            o = moved(routes, t, x)
                            if better(o, best):
                                best, best_move = o, (t, x)
            t, x = mv.scan_relocate(Dz, s, nl, closed, alpha, critical, mv.everywhere())
            if best_move is None:
                assert t < 0
                continue
            assert t >= 0 and moved(routes, t, x)[0] == pytest.approx(best[0], rel=1e-9)
            chosen.append((t, x))
        if not chosen:
            break
        mv.relocate_apply(Dz, s, closed, alpha, *chosen[0])    # as the descent: critical first
        routes = mv.state_routes(s)


@settings(max_examples=60, deadline=None)
@given(instances)
def test_swap_delta_matches_recomputation_and_is_cheapest(params):
    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    for _ in range(4):
        ta, tb = (int(v) for v in rng.integers(K, K + N, size=2))
        if s.rof[ta] == s.rof[tb]:
            continue
        i, Li, xi, j, Lj, xj = mv.swap_lengths(Dz, s, closed, ta, tb)
        # swap* picks the cheapest reinsertion: compare with every position by brute force
        for k_route, out, inn, L_new in ((i, ta, tb, Li), (j, tb, ta, Lj)):
            rest = [v for v in mv.state_routes(s)[k_route] if v != out]
            best = min(route_length(D, k_route, rest[:q] + [inn] + rest[q:], closed)
                       for q in range(len(rest) + 1))
            assert L_new == pytest.approx(best, rel=1e-9, abs=1e-9)
        _, L_pred = predicted_score(s, alpha, i, Li, j, Lj)
        mv.swap_apply(Dz, s, closed, alpha, ta, tb, xi, xj)
        check_state(D, s, K, alpha, closed)
        np.testing.assert_allclose(s.L, L_pred, rtol=1e-9, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(instances)
def test_two_opt_delta_matches_recomputation(params):
    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    for _ in range(6):
        k = int(rng.integers(0, K))
        if s.n[k] < 2:
            continue
        p, q = sorted(int(v) for v in rng.choice(np.arange(1, s.n[k] + 1), 2, replace=False))
        Lk = mv.two_opt_length(Dz, s.R, s.n, s.pre, s.rpre, s.L, closed, k, p, q)
        before = mv.state_routes(s)[k]
        mv.two_opt_apply(Dz, s, closed, alpha, k, p, q)
        after = check_state(D, s, K, alpha, closed)[k]
        assert after == before[:p - 1] + before[p - 1:q][::-1] + before[q:]
        assert s.L[k] == pytest.approx(Lk, rel=1e-9, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(instances)
def test_cross_exchange_delta_matches_recomputation(params):
    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    if K < 2:
        return
    buf = np.empty(N + 2, np.int64)
    for _ in range(6):
        i, j = (int(v) for v in rng.choice(K, 2, replace=False))
        p = int(rng.integers(0, s.n[i] + 1))
        q = int(rng.integers(0, s.n[j] + 1))
        Li, Lj = mv.cross_lengths(Dz, s.R, s.n, s.pre, closed, i, p, j, q)
        before = mv.state_routes(s)
        mv.cross_apply(Dz, s, closed, alpha, i, p, j, q, buf)
        after = check_state(D, s, K, alpha, closed)
        assert after[i] == before[i][:p] + before[j][q:]
        assert after[j] == before[j][:q] + before[i][p:]
        assert (s.L[i], s.L[j]) == pytest.approx((Li, Lj), rel=1e-9, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(instances)
def test_descent_keeps_state_exact_and_never_worsens(params):
    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    start = evaluate(D, routes, alpha, closed)
    nl = mv.neighbour_lists(Dz, K, 5)
    counts = np.zeros(5, np.int64)
    mv.descent(Dz, s, nl, closed, alpha, 100, 4, counts, mv.everywhere(), -1)
    new = check_state(D, s, K, alpha, closed)
    assert sorted(t for r in new for t in r) == list(range(K, K + N))
    J = evaluate(D, new, alpha, closed)[0]
    assert J <= start[0] + 1e-9 * max(1.0, start[0])


def test_two_opt_path_reaches_a_two_opt_optimum_on_asymmetric_matrices():
    rng = np.random.default_rng(3)
    for closed in (False, True):
        D = random_matrix(rng, 10, asymmetric=True)
        route = list(range(1, 10))
        out = mv.two_opt_path(D, 0, route, closed)
        assert sorted(out) == route
        L = route_length(D, 0, out, closed)
        assert L <= route_length(D, 0, route, closed) + 1e-9
        for p, q in itertools.combinations(range(len(out) + 1), 2):
            rev = out[:p] + out[p:q][::-1] + out[q:]
            assert route_length(D, 0, rev, closed) >= L - 1e-9


def test_cheapest_insertion_matches_brute_force():
    rng = np.random.default_rng(4)
    for closed in (False, True):
        D = random_matrix(rng, 8, asymmetric=True)
        for route in ([], [3], [2, 5, 4, 7]):
            idx, added = mv.cheapest_insertion(D, 0, route, 6, closed)
            base = route_length(D, 0, route, closed)
            costs = [route_length(D, 0, route[:q] + [6] + route[q:], closed) - base
                     for q in range(len(route) + 1)]
            assert idx == int(np.argmin(costs))
            assert added == pytest.approx(min(costs))


def test_nearest_neighbour_order_and_neighbour_lists():
    rng = np.random.default_rng(5)
    D = random_matrix(rng, 12, asymmetric=True)
    order = mv.nearest_neighbour_order(D, 0, list(range(3, 12)))
    cur, left = 0, set(range(3, 12))
    for t in order:
        assert D[cur, t] == min(D[cur, u] for u in left)
        left.remove(t)
        cur = t
    nl = mv.neighbour_lists(D, 3, 4)
    for a in range(12):
        cand = sorted((D[a, b] + D[b, a], b) for b in range(3, 12) if b != a)
        assert [b for _, b in cand[:4]] == list(nl[a])


def local_scope(rng, s, K, N):
    """A scope of a few random tasks (and sometimes a start), as a descent after a move."""
    act = mv.nowhere(K + N)
    for v in rng.choice(np.arange(K + N), size=min(K + N, 1 + N // 3), replace=False):
        mv.activate(act, int(v))
    return act


@settings(max_examples=40, deadline=None)
@given(instances)
def test_local_scans_find_the_best_move_from_their_anchors(params):
    # a scan restricted to a scope returns the best improving move of the global scan's
    # candidates anchored at a node of the scope (relocate: the task moved; cross: the node
    # whose tail is cut)
    from gcs_planner.planners.objective import better

    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    nl = mv.neighbour_lists(Dz, K, 4)
    act = local_scope(rng, s, K, N)
    scope = {int(v) for v in act.nodes[:act.count[0]]}
    ms = s.obj[1]

    def moved(t, x):
        new = [[v for v in q if v != t] for q in routes]
        rx = int(s.rof[x])
        new[rx].insert(new[rx].index(x) + 1 if x >= K else 0, t)
        J, total, makespan, _ = evaluate(D, new, alpha, closed)
        return J, makespan, total

    for critical in (True, False):
        best, best_move = (s.obj[0], s.obj[1], s.obj[2]), None
        for t in sorted(scope):
            if t < K or mv._is_critical(s.L, ms, s.rof[t]) != critical:
                continue
            before = [int(s.R[s.rof[u], s.pos[u] - 1]) for u in nl[t]]
            for x in [*range(K), *(int(u) for u in nl[t]), *before]:
                if x != t and x != s.R[s.rof[t], s.pos[t] - 1] and better(moved(t, x), best):
                    best, best_move = moved(t, x), (t, x)
        t, x = mv.scan_relocate(Dz, s, nl, closed, alpha, critical, act)
        assert (t >= 0) == (best_move is not None)
        if t >= 0:
            assert t in scope and moved(t, x)[0] == pytest.approx(best[0], rel=1e-9)
    i, p, j, q = mv.scan_cross(Dz, s, nl, closed, alpha, act)
    if i >= 0:
        assert int(s.R[i, p]) in scope


@settings(max_examples=40, deadline=None)
@given(instances)
def test_local_descent_keeps_state_exact_never_worsens_and_grows_its_scope(params):
    rng, D, Dz, s, routes, K, N, closed, alpha = setup(params)
    start = evaluate(D, routes, alpha, closed)
    nl = mv.neighbour_lists(Dz, K, 5)
    act = local_scope(rng, s, K, N)
    n0 = int(act.count[0])
    counts = np.zeros(5, np.int64)
    mv.descent(Dz, s, nl, closed, alpha, 100, 4, counts, act, -1)
    new = check_state(D, s, K, alpha, closed)
    assert sorted(t for r in new for t in r) == list(range(K, K + N))
    assert evaluate(D, new, alpha, closed)[0] <= start[0] + 1e-9 * max(1.0, start[0])
    listed = act.nodes[:act.count[0]]
    assert act.count[0] >= n0 and sorted(set(listed.tolist())) == sorted(listed.tolist())
    assert (act.mask == 0).sum() == K + N - act.count[0]
    mv.deactivate_all(act)
    assert act.count[0] == 0 and not act.mask.any()


def test_relocate_heads_are_the_nearest_starts_beyond_heads_vehicles():
    rng = np.random.default_rng(7)
    K = mv.HEADS + 5
    D = random_matrix(rng, K + 30, asymmetric=True)
    heads = mv.nearest_starts(D, K, mv.HEADS)
    assert heads.shape == (K + 30, mv.HEADS)
    for v in range(K + 30):
        sym = D[:K, v] + D[v, :K]
        assert sorted(heads[v]) == sorted(np.argsort(sym, kind="stable")[:mv.HEADS])
    small = mv.nearest_starts(D[:12, :12], 4, mv.HEADS)    # K <= HEADS: every start, in order
    assert (small == np.arange(4)).all()
