"""The paper's Iterative Exchange planner (Algorithm 1, Section III) and its anytime extension.

Registered methods:

``"lpt_balanced"``
    Stage A (LPT-style balanced assignment with the marginal-cost proxy) and Stage B
    (nearest-neighbour order, then open-path 2-opt per route) alone.
``"exchange"``
    Stages A and B, then the improvement loop of Algorithm 1: up to ``I_max`` sweeps of the
    five neighbourhoods (relocate from critical routes first, swap*, intra-route 2-opt,
    cross-exchange, Kernighan-Lin boundary rebalancing; see :mod:`.moves`), best-improving,
    a move accepted only on a strict decrease of J (ties: makespan, then total); with
    ``time_limit=0`` that is all.  By default the planner goes on past the local optimum
    with an iterated local search (beyond the paper), for a budget counted in iterations
    (:func:`default_budget`) or, with ``time_limit`` seconds, until the clock runs out:
    ruin-and-recreate in the style of SISR (Christiaens and Vanden Berghe 2020: remove
    strings of tasks around a random task, reinsert them greedily with blinks at the
    positions next to their nearest neighbours), with shares of the iterations moving a
    whole string (of the longest route half of the time) into another route instead
    (``BLOCK_MOVE``), swapping two vehicles' task sequences (``ROUTE_SWAP``), emptying a
    whole route (``ROUTE_RUIN``), splitting the longest routes into unused vehicles
    (``SPLIT``) or rotating strings along a cycle of routes (``CYCLIC``), simulated
    annealing acceptance, the same exchange descent on every candidate that matches or beats
    the best plan, keeping the best plan, which is therefore never worse than the plain
    local optimum. Several such chains run in parallel threads (``CHAINS`` for a budget in
    iterations, one per thread with a time limit), the odd ones annealing on a soft
    makespan; the best plan wins. Then every idle vehicle that a string of tasks would lower
    J for gets the best one (:func:`_feed_idle_vehicles`).

The plain algorithm and the default search are deterministic: the same instance and seed
give the same plan on any machine, under any load and whatever the number of threads.  A
time-limited search is deterministic for a given seed, number of chains and number of ILS
iterations, but the iterations that fit in the time vary with the machine and its load.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from ..errors import PlanningError
from ..progress import Progress
from . import PACKAGE_DIR, PlannerResult, register
from .kernel_cache import cache_lock
from .moves import (NONE, PENALTY, Active, RouteState, activate_around, best_insertion, better,
                    deactivate_all, descent, everywhere, hot_njit, insert_task, load_routes,
                    make_state, neighbour_lists, nn_order, nowhere, rebuild, refresh, score,
                    snapshot, state_routes, two_opt_nodes, zero_diagonal)

#: Sweeps of the five neighbourhoods at most (I_max of Algorithm 1).
MAX_SWEEPS = 1000
#: Nearest-neighbour list length (candidate moves per task).
NEIGHBOURS = 20
#: Transfers in one Kernighan-Lin chain.
KL_DEPTH = 6
# The values of the search's constants below, and what each was measured against, are in
# docs/benchmarks.md ("Constants of the search").
#: Initial SA temperature of the ILS, as a multiple of J / N (the mean J per task).
TEMPERATURE = 10.0
#: The ILS runs the exchange descent on candidates within this factor of the best J
#: (0: only on candidates that match or beat the best).
POLISH = 0.0
#: Length of one annealing cycle of a time-limited ILS, seconds, up to LOCAL_N tasks (one
#: cycle above: see annealing_cycles).
CYCLE_S = 2.0
#: Share of the ILS iterations that are block moves instead of a ruin-and-recreate.
BLOCK_MOVE = 0.3
#: Share of the ILS iterations whose ruin empties a whole route (see _ruin_route).
ROUTE_RUIN = 0.05
#: Share of the ILS iterations that swap two vehicles' task sequences (see _route_swap).
ROUTE_SWAP = 0.05
#: Tasks removed by one ruin at most (and at most a third of them).
MAX_REMOVE = 30
#: Length of one removed string at most (block moves: three times as long).
MAX_STRING = 10
#: Probability that the recreate skips a position ("blinks" of SISR).
BLINK = 0.01
#: Share of the ILS iterations that split the longest routes into unused vehicles (see
#: _split_routes), each followed by the exchange descent.
SPLIT = 0.0003
#: Share of the ILS iterations that are cyclic transfers (see _cyclic_transfer), each
#: followed by the exchange descent.
CYCLIC = 0.002
#: Routes in one cyclic transfer at most (every route with two tasks while K <= 8; more
#: would make one move and its descent rewrite most of a large plan).
MAX_CYCLE_ROUTES = 8
#: ILS chains of a search counted in iterations (the default search), whatever the number
#: of threads they run on (a time-limited search runs one per thread).  Even chains anneal
#: on J, odd ones on a soft makespan (see _soft_J); the best plan of all is kept.
CHAINS = 2
#: The default search's budget rule (see default_budget and docs/benchmarks.md, "Default
#: search"): annealing cycles of CYCLE_PER_TASK ILS iterations per task, within
#: [MIN_CYCLE, MAX_CYCLE], ...
CYCLE_PER_TASK = 250
MIN_CYCLE = 5_000
MAX_CYCLE = 50_000
#: ... at most MAX_CYCLES of them, stopping after STALL_CYCLES cycles in a row without a
#: better plan.
MAX_CYCLES = 6
STALL_CYCLES = 2
#: Above this many tasks the descents of the ILS (and of the feeding of idle vehicles) scan
#: only around where the plan changed (moves.Active): the paper's descent over the whole
#: plan costs O(N) per applied move (30 ms at N = 5000, K = 50).
LOCAL_N = 400
#: Seconds of one compiled ILS batch: long enough to keep the Python overhead negligible,
#: short enough for a close deadline and a prompt Ctrl-C and progress line (the plan of a
#: search counted in iterations does not depend on it).
BATCH_S = 0.02
#: A descent of the ILS (and of the feeding of idle vehicles) stops after this many applied
#: moves per node. A converging one applies a few per changed task and never gets near; it
#: bounds one that does not converge, which would keep its batch, and so the clock and
#: Ctrl-C, from returning (seen once: u2152, m = 10, alpha 0, a relocate loop 20 minutes past
#: the time limit).
DESCENT_MOVES_PER_NODE = 64
_LOG_1M_BLINK = np.log(1.0 - BLINK)
_MOVE_NAMES = ("relocate", "swap", "two_opt", "cross", "kl")


# --------------------------------------------------------------------------------------
# Stage A and B
# --------------------------------------------------------------------------------------

@njit(cache=True)
def _lpt_assign(D, K, alpha, order):
    """Stage A: task -> route, LPT order by max_k of the marginal-cost proxy.

    The proxy c_k(t) = min(D(s_k, t), min_{t' in sigma_k} D(t', t)) is the paper's; tasks
    are taken in ``order``, descending max_k c_k(t) (computed on the empty routes, i.e. the
    distance from the farthest start; see :func:`_stage_ab`), and each goes to the route
    whose estimated length (sum of the proxies of its tasks) gives the smallest J, ties by
    makespan, total, then lowest k.
    """
    M = D.shape[0]
    N = M - K
    c = D[:K, :].copy()
    E = np.zeros(K)
    assign = np.empty(N, np.int64)
    for idx in order:
        t = idx + K
        tot = E.sum()
        m1 = -1.0
        m2 = -1.0
        k1 = NONE
        for k in range(K):
            if E[k] > m1:
                m2 = m1
                m1 = E[k]
                k1 = k
            elif E[k] > m2:
                m2 = E[k]
        bk = NONE
        bJ = 0.0
        bm = 0.0
        bt = 0.0
        for k in range(K):
            Ek = E[k] + c[k, t]
            other = m2 if k == k1 else m1
            m = max(Ek, other)
            tt = tot + c[k, t]
            J = alpha * tt + (1.0 - alpha) * m
            if bk < 0 or better(J, m, tt, bJ, bm, bt):
                bk, bJ, bm, bt = k, J, m, tt
        assign[idx] = bk
        E[bk] += c[bk, t]
        for u in range(K, M):
            if D[t, u] < c[bk, u]:
                c[bk, u] = D[t, u]
    return assign


def _stage_ab(D: np.ndarray, K: int, alpha: float, closed: bool) -> list[list[int]]:
    """Stages A and B of Algorithm 1: LPT assignment, then NN order + 2-opt per route."""
    # the LPT order, stable (ties by task index); numba's own sort took 3 s to compile
    order = np.argsort(-D[:K, K:].max(axis=0), kind="stable").astype(np.int64)
    assign = _lpt_assign(D, K, alpha, order)
    routes = []
    for k in range(K):
        nodes = np.concatenate(([k], np.flatnonzero(assign == k) + K)).astype(np.int64)
        nn_order(D, nodes)
        two_opt_nodes(D, nodes, closed)
        routes.append([int(v) for v in nodes[1:]])
    return routes


# --------------------------------------------------------------------------------------
# Iterated local search
# --------------------------------------------------------------------------------------

class SearchParams(NamedTuple):
    """The settings of one ILS chain, one record for the compiled kernels (numba takes
    NamedTuples, as :class:`.moves.RouteState`); built by :func:`search_params`."""

    max_sweeps: int       # I_max of every exchange descent
    kl_depth: int         # transfers per Kernighan-Lin chain
    polish: float         # descent on candidates within (1 + polish) of the best J
    max_remove: int       # tasks one ruin removes at most
    max_string: int       # length of one removed string at most (block moves: 3x)
    split_p: float        # shares of the iterations, in the order _ruin_recreate draws them
    cyclic_p: float
    block_p: float
    swap_p: float
    route_ruin_p: float   # share of the ruins that empty a whole route
    soft: bool            # accept on the soft makespan (_soft_J) instead of J
    local: bool           # descents only around the changes (N > LOCAL_N)


def search_params(n_tasks: int, max_sweeps: int, kl_depth: int, soft: bool) -> SearchParams:
    """The chain settings of the module constants for ``n_tasks`` tasks."""
    return SearchParams(
        max_sweeps=int(max_sweeps), kl_depth=int(kl_depth), polish=float(POLISH),
        max_remove=int(min(n_tasks, max(5, min(MAX_REMOVE, n_tasks // 3)))),
        max_string=int(MAX_STRING), split_p=float(SPLIT), cyclic_p=float(CYCLIC),
        block_p=float(BLOCK_MOVE), swap_p=float(ROUTE_SWAP), route_ruin_p=float(ROUTE_RUIN),
        soft=bool(soft), local=bool(n_tasks > LOCAL_N))


class Plan(NamedTuple):
    """A plan as the ILS keeps it beside the route state (the current one, the best one)."""

    R: np.ndarray         # (K, N + 2) int64, as RouteState.R
    n: np.ndarray         # (K,) int64
    obj: np.ndarray       # (4,) float64, as RouteState.obj

    @staticmethod
    def of(st: RouteState) -> Plan:
        """A copy of the plan the state holds."""
        return Plan(st.R.copy(), st.n.copy(), st.obj.copy())


class Schedule(NamedTuple):
    """The annealing temperature of one batch of iterations: ``temp`` throughout when
    ``cycle_len`` is 0 (a time-limited search sets it per batch), else iteration
    ``it0 + i`` of a cycle of ``cycle_len`` gets ``t_hot * exp(log_ratio * (it0 + i) /
    cycle_len)``."""

    temp: float
    t_hot: float
    log_ratio: float
    it0: int
    cycle_len: int


class Work(NamedTuple):
    """Scratch arrays of ruin-and-recreate, allocated once per chain."""

    removed: np.ndarray   # (M,) int64: the removed tasks (and the tasks other moves carry)
    mark: np.ndarray      # (M,) int64: 1 while a task is out of every route (all 0 between)
    ruined: np.ndarray    # (K,) int64: 1 for the routes a ruin has cut
    far: np.ndarray       # (M,) float64: distance of each removed task to its nearest start
    owner: np.ndarray     # (M,) int64: the route a cyclic transfer gives each task to
    cyc: np.ndarray       # (3, K) int64: a cyclic transfer's routes, cuts and lengths
    act: Active           # the scope of the descent after a move (SearchParams.local)
    oldpred: np.ndarray   # (M,) int64: each node's predecessor in the current plan

    @staticmethod
    def new(M: int, K: int, local: bool) -> Work:
        """Scratch for K vehicles over M nodes."""
        return Work(np.empty(M, np.int64), np.zeros(M, np.int64), np.zeros(K, np.int64),
                    np.empty(M), np.empty(M, np.int64), np.empty((3, K), np.int64),
                    nowhere(M) if local else everywhere(), np.empty(M, np.int64))


@njit(cache=True)
def _seed(seed):
    np.random.seed(seed)


@hot_njit
def _cut(D, st, r, s, length, closed):
    """Delete positions s .. s + length - 1 of route r and rebuild it."""
    for m in range(s, st.n[r] - length + 1):
        st.R[r, m] = st.R[r, m + length]
    st.n[r] -= length
    rebuild(D, st, r, closed, s)


@hot_njit
def _string_start(st, r, p, length):
    """First position of a random string of ``length`` tasks of route r covering position p."""
    lo = max(1, p - length + 1)
    hi = min(p, st.n[r] - length + 1)
    return np.random.randint(lo, hi + 1)


@hot_njit
def _remove_string(D, st, r, u, length, closed, removed, mark, cnt):
    """Remove ``length`` consecutive tasks of route r including task u (random offset)."""
    s = _string_start(st, r, st.pos[u], length)
    for m in range(length):
        v = st.R[r, s + m]
        removed[cnt] = v
        cnt += 1
        mark[v] = 1
    _cut(D, st, r, s, length, closed)
    return cnt


@hot_njit
def _string_try(D, st, sc, closed, k, q, a, z, fwd, bwd, bk, bq, brev, bJ, bm, bt):
    """The string a..z (of inner length ``fwd``, ``bwd`` reversed) inserted after position
    q of route k, in both orientations, against the best so far; returns the new best
    ``(bk, bq, brev, bJ, bm, bt)``."""
    x = st.R[k, q]
    y = st.R[k, q + 1] if q < st.n[k] else (k if closed else -1)
    for rev in (False, True):
        h, t, inner = (z, a, bwd) if rev else (a, z, fwd)
        c = D[x, h] + inner + (D[t, y] - D[x, y] if y >= 0 else 0.0)
        J, ms, tt = score(sc, st.L, st.cap, k, st.L[k] + c, NONE, 0.0)
        if bk < 0 or better(J, ms, tt, bJ, bm, bt):
            bk, bq, brev, bJ, bm, bt = k, q, rev, J, ms, tt
    return bk, bq, brev, bJ, bm, bt


@hot_njit
def _move_string(D, st, nl, closed, alpha, r, max_len, only, buf, local):
    """Move a random string (2 to ``max_len`` tasks) of route r, in order or reversed, to
    the best (J, makespan, total) position of another route (of route ``only`` if >= 0).

    The positions tried: every one, or with ``local`` those beside the nearest neighbours
    of the string's ends and the heads and ends of the routes of its first task's nearest
    starts (and of route ``only``), falling back on every one where none qualifies.
    Returns the target route, or -1 (nothing done) when route r has fewer than two tasks.
    """
    K = st.L.shape[0]
    if st.n[r] < 2 or r == only:
        return -1
    length = np.random.randint(2, min(max_len, st.n[r]) + 1)
    s = np.random.randint(1, st.n[r] - length + 2)
    e = s + length - 1
    fwd = st.pre[r, e] - st.pre[r, s]
    bwd = st.rpre[r, e] - st.rpre[r, s]
    for m in range(length):
        buf[m] = st.R[r, s + m]
    _cut(D, st, r, s, length, closed)
    refresh(st, alpha)
    a, z = buf[0], buf[length - 1]
    sc = snapshot(st, alpha)
    bk = NONE
    bq = NONE
    brev = False
    bJ = 0.0
    bm = 0.0
    bt = 0.0
    if local:
        for u in (a, z):
            for h in range(nl.shape[1]):
                x = nl[u, h]
                k = st.rof[x]       # a task of the string still reads r: skipped
                if k == r or only >= 0 and k != only:
                    continue
                for q in (st.pos[x] - 1, st.pos[x]):
                    bk, bq, brev, bJ, bm, bt = _string_try(D, st, sc, closed, k, q, a, z, fwd,
                                                           bwd, bk, bq, brev, bJ, bm, bt)
        for h in range(st.heads.shape[1] + 1):
            k = st.heads[a, h] if h < st.heads.shape[1] else only
            if k < 0 or k == r or only >= 0 and k != only:
                continue
            for q in (0, st.n[k]):
                bk, bq, brev, bJ, bm, bt = _string_try(D, st, sc, closed, k, q, a, z, fwd, bwd,
                                                       bk, bq, brev, bJ, bm, bt)
    if bk < 0:
        for k in range(K):
            if k == r or only >= 0 and k != only:
                continue
            for q in range(st.n[k] + 1):
                bk, bq, brev, bJ, bm, bt = _string_try(D, st, sc, closed, k, q, a, z, fwd, bwd,
                                                       bk, bq, brev, bJ, bm, bt)
    for p in range(st.n[bk], bq, -1):
        st.R[bk, p + length] = st.R[bk, p]
    for m in range(length):
        st.R[bk, bq + 1 + m] = buf[length - 1 - m] if brev else buf[m]
    st.n[bk] += length
    rebuild(D, st, bk, closed)
    refresh(st, alpha)
    return bk


@hot_njit
def _block_move(D, st, nl, closed, alpha, max_len, buf, local):
    """Move a string of tasks of one route into another (:func:`_move_string`).

    The source is the longest route half of the time, else a random one.  Task by task the
    recreate cannot see that a group of tasks shares one detour into another route's
    region, so it never moves a cluster off a critical route (r15 and r17 of the benchmark
    stayed 2 to 4 % above their best known for that): this move does.  When it leaves the
    longest route, half of the time a string of the then longest route follows it into the
    same target: with two critical routes, moving a string off one alone gains nothing
    (r07 kept three routes of 11.3, 9.9 and 11.1 km where the best plan flies five).
    Returns False (nothing done) when the source route has fewer than two tasks.
    """
    K = st.L.shape[0]
    if K < 2:
        return False
    longest = np.random.random() < 0.5
    k = _move_string(D, st, nl, closed, alpha,
                     st.topi[0] if longest else np.random.randint(K), max_len, NONE, buf, local)
    if k < 0:
        return False
    if longest and np.random.random() < 0.5:
        _move_string(D, st, nl, closed, alpha, st.topi[0], max_len, k, buf, local)
    return True


@hot_njit
def _oriented(D, st, u, v, closed, out, at):
    """Write route u's tasks into ``out[at:]`` in the orientation flying shorter from start v."""
    n = st.n[u]
    a, z = st.R[u, 1], st.R[u, n]
    fwd = D[v, a] + st.pre[u, n] - st.pre[u, 1] + (D[z, v] if closed else 0.0)
    bwd = D[v, z] + st.rpre[u, n] - st.rpre[u, 1] + (D[a, v] if closed else 0.0)
    for m in range(n):
        out[at + m] = st.R[u, n - m] if bwd < fwd else st.R[u, 1 + m]


@hot_njit
def _route_swap(D, st, closed, alpha, buf):
    """Give two random vehicles each other's tasks, each flown in its shorter orientation.

    Which vehicle serves which region is decided early and then defended by every other
    move: exchanging two clusters between vehicles task by task passes through much worse
    plans (r13 of the benchmark sat 0.8 % above its best known for that).  Returns False
    when both routes are empty.
    """
    K = st.L.shape[0]
    if K < 2:
        return False
    r1 = np.random.randint(K)
    r2 = np.random.randint(K - 1)
    r2 += r2 >= r1
    n1, n2 = st.n[r1], st.n[r2]
    if n1 + n2 == 0:
        return False
    if n1 > 0:
        _oriented(D, st, r1, r2, closed, buf, np.int64(0))   # typed: see moves.NONE
    if n2 > 0:
        _oriented(D, st, r2, r1, closed, buf, n1)
    for m in range(n1):
        st.R[r2, 1 + m] = buf[m]
    for m in range(n2):
        st.R[r1, 1 + m] = buf[n1 + m]
    st.n[r1], st.n[r2] = n2, n1
    rebuild(D, st, r1, closed)
    rebuild(D, st, r2, closed)
    refresh(st, alpha)
    return True


@hot_njit
def _ruin_route(D, st, closed, removed, mark):
    """Remove every task of one route (the shortest half of the time); returns the count.

    Plans differing in the number of vehicles used lie in different basins: emptying a
    route by single moves passes through plans that are all worse.  Does nothing (returns
    0) when fewer than two routes have tasks.
    """
    K = st.L.shape[0]
    used = 0
    r = NONE
    for k in range(K):
        if st.n[k] > 0:
            used += 1
            if r < 0 or st.L[k] < st.L[r]:
                r = k
    if used < 2:
        return 0
    if np.random.random() < 0.5:
        pick = np.random.randint(used)
        for k in range(K):
            if st.n[k] > 0:
                if pick == 0:
                    r = k
                    break
                pick -= 1
    return _remove_string(D, st, r, st.R[r, 1], st.n[r], closed, removed, mark, np.int64(0))


@hot_njit
def _split_routes(D, st, closed, alpha, buf):
    """Give a string of each of the (up to three) longest routes to an unused vehicle.

    A route within 20 % of the makespan hands a random string (1 to n - 1 tasks, around its
    task nearest the vehicle) to the unused vehicle nearest to any of its tasks, flown in the
    shorter orientation.  Plans flying fewer vehicles than the best one are a trap that no
    one- or two-route move leaves: r07 of the benchmark (three clusters, six vehicles) kept
    one vehicle per cluster, +1.1 % above plans splitting the clusters among five, because
    each single split adds an approach leg and lowers the makespan only once every critical
    route is split.  Returns False (nothing done) when no vehicle is unused or no route is
    long enough.
    """
    K = st.L.shape[0]
    ms = st.obj[1]
    done = False
    for ri in range(3):
        r = st.topi[ri]
        if r < 0 or st.n[r] < 2 or st.L[r] < 0.8 * ms:
            continue
        bu = NONE
        bp = NONE
        bd = np.inf
        for u in range(K):
            if st.n[u] != 0:
                continue
            for m in range(1, st.n[r] + 1):
                d = D[u, st.R[r, m]]
                if d < bd:
                    bd, bu, bp = d, u, m
        if bu < 0:
            break
        length = np.random.randint(1, st.n[r])
        s0 = _string_start(st, r, bp, length)
        for m in range(length):
            st.R[bu, 1 + m] = st.R[r, s0 + m]
        st.n[bu] = length
        _cut(D, st, r, s0, length, closed)
        rebuild(D, st, bu, closed)
        _oriented(D, st, bu, bu, closed, buf, np.int64(0))
        for m in range(length):
            st.R[bu, 1 + m] = buf[m]
        rebuild(D, st, bu, closed)
        done = True
    refresh(st, alpha)
    return done


@hot_njit
def _cyclic_transfer(D, st, closed, alpha, max_string, buf, owner, cyc):
    """Cyclic transfer: along a random cycle of 3 or more routes, each hands a string to
    the next one (Thompson and Psaraftis 1993), all at once; the caller polishes the plan.

    Each route gives a string (1 to ``max_string`` tasks, at least one task kept) around
    its task nearest to the next route, inserted task by task at the cheapest position of
    that route.  Good plans of a uniform instance can be rotations of each other's
    partition (r12: 83 to 105 of 145 tasks on another vehicle than in the best plan, in
    chains of vehicles); a move changing two routes at a time climbs through far worse
    plans to get there, this one shifts every boundary of the cycle in one step.  Returns
    False (nothing done) when fewer than three routes have two tasks or more.
    Work arrays: ``buf`` and ``owner`` (M) get each moved task and its new route, ``cyc``
    (3, K) the cycle's routes, where each is cut and how many tasks it gives.
    """
    K = st.L.shape[0]
    order = cyc[0]
    used = 0
    for k in range(K):
        if st.n[k] > 1:
            order[used] = k
            used += 1
    if used < 3:
        return False
    for a in range(used - 1, 0, -1):
        b = np.random.randint(a + 1)
        order[a], order[b] = order[b], order[a]
    m = np.random.randint(3, min(used, MAX_CYCLE_ROUTES) + 1)
    cnt = 0
    for i in range(m):
        r = order[i]
        j = order[(i + 1) % m]
        bp = 1
        bd = np.inf
        for p in range(1, st.n[r] + 1):
            u = st.R[r, p]
            for q in range(1, st.n[j] + 1):
                if D[u, st.R[j, q]] < bd:
                    bd, bp = D[u, st.R[j, q]], p
        length = np.random.randint(1, min(max_string, st.n[r] - 1) + 1)
        s0 = max(1, min(bp - np.random.randint(0, length), st.n[r] - length + 1))
        for x in range(length):
            buf[cnt] = st.R[r, s0 + x]
            owner[cnt] = j
            cnt += 1
        cyc[1, i] = s0
        cyc[2, i] = length
    # every string is chosen before any route is cut: each route's nearest task is taken
    # against the next route as it was
    for i in range(m):
        _cut(D, st, order[i], cyc[1, i], cyc[2, i], closed)
    for c in range(cnt):
        t = buf[c]
        k = owner[c]
        q = st.pos[best_insertion(D, st.R, st.n, k, t, closed)[1]] + 1
        insert_task(st, k, q, t)
        rebuild(D, st, k, closed, q)
    refresh(st, alpha)
    return True


@hot_njit
def _ruin_recreate(D, st, nl, closed, alpha, prm, work):
    """Remove strings of tasks around a random task, reinsert them greedily by J.

    With probability ``prm.split_p`` (a :class:`SearchParams`) the iteration is a
    :func:`_split_routes` instead, with ``prm.cyclic_p`` a :func:`_cyclic_transfer` (returns
    True for both: the caller polishes the plan), with ``prm.block_p`` a :func:`_block_move`,
    with ``prm.swap_p`` a :func:`_route_swap`; with ``prm.route_ruin_p`` the ruin empties a
    whole route (:func:`_ruin_route`).  ``work``: a :class:`Work`.

    Up to ``max_remove`` tasks are removed as strings of at most ``max_string`` consecutive
    tasks, at most one string per route, taken around the random task and its nearest
    neighbours.  They are reinserted one by one (in random order, or farthest from every
    start first) at the position giving the best (J, makespan, total) among the head and
    end of every route and the positions next to the task's nearest neighbours, each
    position being skipped with probability ``BLINK`` ("blinks"), which diversifies the
    reinsertion.
    """
    K = st.L.shape[0]
    M = D.shape[0]
    removed, mark, ruined, far = work.removed, work.mark, work.ruined, work.far
    max_string = prm.max_string
    target = np.random.randint(1, prm.max_remove + 1)
    t0 = np.random.randint(K, M)
    ruined[:] = 0
    cnt = 0
    roll = np.random.random()
    if roll < prm.split_p and _split_routes(D, st, closed, alpha, removed):
        return True
    roll -= prm.split_p
    if 0.0 <= roll < prm.cyclic_p and _cyclic_transfer(D, st, closed, alpha, max_string,
                                                       removed, work.owner, work.cyc):
        return True
    roll -= prm.cyclic_p
    if 0.0 <= roll < prm.block_p and _block_move(D, st, nl, closed, alpha, 3 * max_string,
                                                 removed, prm.local):
        return False
    roll -= prm.block_p
    if 0.0 <= roll < prm.swap_p and _route_swap(D, st, closed, alpha, removed):
        return False
    roll -= prm.swap_p
    if 0.0 <= roll < prm.route_ruin_p:
        cnt = _ruin_route(D, st, closed, removed, mark)
    if cnt == 0:
        for h in range(-1, nl.shape[1]):
            u = t0 if h < 0 else nl[t0, h]
            if mark[u] == 1:
                continue
            r = st.rof[u]
            if ruined[r] == 1:
                continue
            length = np.random.randint(1, min(max_string, st.n[r], target - cnt) + 1)
            cnt = _remove_string(D, st, r, u, length, closed, removed, mark, cnt)
            ruined[r] = 1
            if cnt >= target:
                break
    refresh(st, alpha)
    todo = removed[:cnt]
    if np.random.random() < 0.5:
        np.random.shuffle(todo)
    else:
        # farthest from every start first (insertion sort: cnt <= MAX_REMOVE)
        for m in range(cnt):
            v = np.inf
            for k in range(K):
                v = min(v, D[k, todo[m]])
            far[m] = v
        for m in range(1, cnt):
            t, v = todo[m], far[m]
            p = m - 1
            while p >= 0 and far[p] < v:
                todo[p + 1] = todo[p]
                far[p + 1] = far[p]
                p -= 1
            todo[p + 1] = t
            far[p + 1] = v
    skip = int(np.log(1.0 - np.random.random()) / _LOG_1M_BLINK)
    for m in range(cnt):
        t = todo[m]
        bk = NONE
        bq = NONE
        bJ = 0.0
        bm = 0.0
        bt = 0.0
        sc = snapshot(st, alpha)
        # granular: the head and the end of every route and both sides of every neighbour
        # still in a route (all positions cost twice the time per iteration, and in the
        # same time gave worse plans)
        for h in range(-2 * K, 2 * nl.shape[1]):
            if h < 0:
                k = (h + 2 * K) >> 1
                q = 0 if h & 1 else st.n[k]
            else:
                u = nl[t, h >> 1]
                if mark[u] == 1:
                    continue
                k, q = st.rof[u], st.pos[u] - (h & 1)
            if bk >= 0:
                skip -= 1
                if skip < 0:
                    # a blink; the gap to the next one is geometric (one draw per blink,
                    # not one per position: the draws were a third of the recreate's time)
                    skip = int(np.log(1.0 - np.random.random()) / _LOG_1M_BLINK)
                    continue
            x = st.R[k, q]
            y = st.R[k, q + 1] if q < st.n[k] else (k if closed else -1)
            c = D[x, t] + (D[t, y] - D[x, y] if y >= 0 else 0.0)
            J, ms, tt = score(sc, st.L, st.cap, k, st.L[k] + c, NONE, 0.0)
            if bk < 0 or better(J, ms, tt, bJ, bm, bt):
                bk, bq, bJ, bm, bt = k, q, J, ms, tt
        insert_task(st, bk, bq + 1, t)
        mark[t] = 0
        rebuild(D, st, bk, closed, bq + 1)
        refresh(st, alpha)
    return False


@hot_njit
def _copy_route(src_R, src_n, dst_R, dst_n, k):
    """Copy route k of one plan (R, n arrays) into another."""
    dst_n[k] = src_n[k]
    for m in range(src_n[k] + 1):
        dst_R[k, m] = src_R[k, m]


@hot_njit
def _copy_routes(src_R, src_n, dst_R, dst_n):
    for k in range(src_n.shape[0]):
        _copy_route(src_R, src_n, dst_R, dst_n, k)


@hot_njit
def _load_plan(D, st, closed, alpha, R, n):
    """Make the state hold the plan (R, n): copy, rebuild every route, refresh."""
    _copy_routes(R, n, st.R, st.n)
    for k in range(st.L.shape[0]):
        rebuild(D, st, k, closed)
    refresh(st, alpha)
    st.changed[:] = False


@hot_njit
def _sync_changed(D, st, closed, alpha, cur_R, cur_n, accept):
    """Make the current plan and the state agree again on the routes changed since the
    last sync: copy them into the current plan (``accept``) or restore them from it.

    An iteration touches a few routes; restoring all K of them on every rejected
    candidate was 3 to 4 % of the ILS time (N = 74 to 200, K = 6 to 8).
    """
    for k in range(st.L.shape[0]):
        if st.changed[k]:
            if accept:
                _copy_route(st.R, st.n, cur_R, cur_n, k)
            else:
                _copy_route(cur_R, cur_n, st.R, st.n, k)
                rebuild(D, st, k, closed)
            st.changed[k] = False
    if not accept:
        refresh(st, alpha)


@hot_njit
def _soft_J(L, cap, alpha, width):
    """J with the makespan replaced by a log-sum-exp of the route lengths of ``width`` (and
    the penalty of the routes over their limits ``cap``, as in :func:`.moves.score`).

    Under the max only the critical route's length counts, so a move that shortens the
    second-longest route by a kilometre looks free to the annealing; the soft maximum pays
    for it, which lets a chain reach the balanced plans a J-driven one rarely finds (r12:
    four routes near the makespan instead of one).  It tends to the makespan as the
    temperature, used as the width, falls.
    """
    m = L[0]
    for k in range(1, L.shape[0]):
        m = max(m, L[k])
    tot = 0.0
    e = 0.0
    over = 0.0
    for k in range(L.shape[0]):
        tot += L[k]
        e += np.exp((L[k] - m) / width)
        over += max(0.0, L[k] - cap[k])
    return alpha * tot + (1.0 - alpha) * (m + width * np.log(e)) + PENALTY * over


@hot_njit
def _best_string_for(D, st, closed, alpha, u):
    """The move of one string of another route, as it is or reversed, into empty route u
    that gives the best (J, makespan, total), if it beats the plan's.

    Every string of every route is scored in O(1) from the prefix lengths (O(N^2 / K) in
    all).  Returns ``(route, first position, last position, reversed)``, route -1 when
    no string lowers (J, makespan, total).
    """
    K = st.L.shape[0]
    sc = snapshot(st, alpha)
    bJ, bm, bt = st.obj[0], st.obj[1], st.obj[2]
    br, bs, be, brev = NONE, NONE, NONE, False
    for r in range(K):
        n = st.n[r]
        if r == u or n == 0:
            continue
        for s in range(1, n + 1):
            a = st.R[r, s - 1]
            h = st.R[r, s]
            for e in range(s, n + 1):
                z = st.R[r, e]
                b = st.R[r, e + 1] if e < n else (r if closed else -1)
                join = D[a, b] - D[z, b] if b >= 0 else 0.0
                Lr = st.L[r] - (st.pre[r, e] - st.pre[r, s - 1]) + join
                for rev in (False, True):
                    if rev:
                        Lu = D[u, z] + st.rpre[r, e] - st.rpre[r, s] + (D[h, u] if closed else 0.0)
                    else:
                        Lu = D[u, h] + st.pre[r, e] - st.pre[r, s] + (D[z, u] if closed else 0.0)
                    J, m, t = score(sc, st.L, st.cap, r, Lr, u, Lu)
                    if better(J, m, t, bJ, bm, bt):
                        bJ, bm, bt = J, m, t
                        br, bs, be, brev = r, s, e, rev
    return br, bs, be, brev


@hot_njit
def _give_string(D, st, closed, alpha, u, r, s, e, rev, act):
    """Move positions s..e of route r into empty route u (reversed if ``rev``), and add
    the nodes around the cut and the string's ends to the scope ``act``."""
    activate_around(st, act, st.R[r, s], closed)
    activate_around(st, act, st.R[r, e], closed)
    length = e - s + 1
    for m in range(length):
        st.R[u, 1 + m] = st.R[r, e - m] if rev else st.R[r, s + m]
    st.n[u] = length
    _cut(D, st, r, s, length, closed)
    rebuild(D, st, u, closed)
    refresh(st, alpha)
    activate_around(st, act, st.R[u, 1], closed)
    activate_around(st, act, st.R[u, length], closed)


def scope(n_tasks: int, M: int) -> Active:
    """The scope of the descents that follow a change of a plan of ``n_tasks`` tasks: the
    whole plan up to ``LOCAL_N`` tasks, else a local one (filled where the plan changed)."""
    return everywhere() if n_tasks <= LOCAL_N else nowhere(M)


def _feed_idle_vehicles(D: np.ndarray, st: RouteState, nl: np.ndarray, alpha: float,
                        closed: bool, max_sweeps: int, kl_depth: int,
                        counts: np.ndarray) -> int:
    """Give idle vehicles work wherever that lowers J; returns the strings given.

    For each vehicle without a task, the best string of another route (:func:`_best_string_for`)
    moves to it when that lowers (J, makespan, total), followed by the exchange descent,
    until no idle vehicle can take any string for a lower J.  The ILS splits routes into
    unused vehicles only now and then and cannot guarantee this; the paper's local optimum
    often leaves a vehicle idle where a whole chain of tasks would lower J (one relocate at a
    time adds an approach leg before it shortens the makespan).
    """
    given = 0
    while True:
        moved = False
        for u in range(st.L.shape[0]):
            if st.n[u] != 0:
                continue
            r, s, e, rev = _best_string_for(D, st, closed, alpha, u)
            if r >= 0:
                act = scope(D.shape[0] - st.L.shape[0], D.shape[0])
                _give_string(D, st, closed, alpha, u, r, s, e, rev, act)
                descent(D, st, nl, closed, alpha, max_sweeps, kl_depth, counts, act,
                        DESCENT_MOVES_PER_NODE * D.shape[0])
                given += 1
                moved = True
        if not moved:
            return given


@hot_njit
def _activate_changes(st, cur, work, closed):
    """Add to ``work.act`` every node whose predecessor differs from the current plan's
    ``cur`` (and the new last task of a route whose end changed), with its neighbours: the
    places a local descent scans after a move.  O(length of the changed routes)."""
    K = st.L.shape[0]
    for k in range(K):
        if st.changed[k]:
            for m in range(1, cur.n[k] + 1):
                work.oldpred[cur.R[k, m]] = cur.R[k, m - 1]
    for k in range(K):
        if not st.changed[k]:
            continue
        for m in range(1, st.n[k] + 1):
            v = st.R[k, m]
            if work.oldpred[v] != st.R[k, m - 1]:
                activate_around(st, work.act, v, closed)
        n = st.n[k]
        if n > 0 and (cur.n[k] == 0 or cur.R[k, cur.n[k]] != st.R[k, n]):
            activate_around(st, work.act, st.R[k, n], closed)


@njit(cache=True, nogil=True)
def _ils_batch(D, st, nl, closed, alpha, prm, sched, n_iter, cur, best, work, counts):
    """``n_iter`` iterations of ruin-and-recreate with SA acceptance at the temperatures of
    ``sched`` (a :class:`Schedule`: a function of the iteration alone, so that a search
    counted in iterations gives the same plan however its iterations are cut into
    batches), on J or with ``prm.soft`` on :func:`_soft_J`; ``prm``: a
    :class:`SearchParams`.  ``cur`` and ``best`` (:class:`Plan`) are the current plan, which
    the state holds at the start of every iteration, and the best one (always the one of
    least J); ``counts`` (5,) accumulates the descent's moves.  Returns the accepted count.

    The exchange descent (the costly part) polishes only the promising candidates: those
    within a factor ``1 + polish`` of the best J, and every route split and cyclic
    transfer (unpolished, such a plan is far worse than the plans it leads to), so most
    iterations cost one ruin-and-recreate and the search can afford tens of thousands of
    them.
    """
    accepted = 0
    temp = sched.temp
    for i in range(n_iter):
        if sched.cycle_len > 0:
            temp = sched.t_hot * np.exp(sched.log_ratio * ((sched.it0 + i) / sched.cycle_len))
        cs = _soft_J(st.L, st.cap, alpha, temp) if prm.soft else 0.0
        split = _ruin_recreate(D, st, nl, closed, alpha, prm, work)
        if split or st.obj[0] <= best.obj[0] * (1.0 + prm.polish):
            if prm.local:
                _activate_changes(st, cur, work, closed)
            descent(D, st, nl, closed, alpha, prm.max_sweeps, prm.kl_depth, counts, work.act,
                    DESCENT_MOVES_PER_NODE * D.shape[0])
            deactivate_all(work.act)
        o = st.obj
        if prm.soft:
            acc = _soft_J(st.L, st.cap, alpha, temp) < cs - temp * np.log(np.random.random())
        else:
            acc = (better(o[0], o[1], o[2], cur.obj[0], cur.obj[1], cur.obj[2])
                   or o[0] < cur.obj[0] - temp * np.log(np.random.random()))
        _sync_changed(D, st, closed, alpha, cur.R, cur.n, acc)
        if acc:
            accepted += 1
            cur.obj[:] = o
            if better(o[0], o[1], o[2], best.obj[0], best.obj[1], best.obj[2]):
                _copy_routes(st.R, st.n, best.R, best.n)
                best.obj[:] = o
    return accepted


@dataclass(frozen=True)
class Budget:
    """Where each chain of the iterated local search stops.

    Counted in iterations (``deadline`` None): annealing cycles of ``cycle`` iterations, at
    most ``iterations`` in all, ending early once ``stall`` cycles in a row ended without a
    better plan (None: never).  The plan then depends only on the instance, the seed and
    these numbers, never on the machine or its load.  With a ``deadline``
    (``time.perf_counter()`` instant) the time is split into :func:`annealing_cycles` instead and
    ``iterations``, if set, caps the run.
    """

    iterations: int | None = None
    cycle: int | None = None
    stall: int | None = None
    deadline: float | None = None


def annealing_cycles(n_tasks: int, seconds: float) -> int:
    """Annealing cycles of a time-limited search of ``seconds``: cycles of ``CYCLE_S`` up to
    ``LOCAL_N`` tasks, one cooling over the whole time above.  At N = 5000, K = 50, 120 s
    (docs/benchmarks.md, "Planner at scale"): J 268 954 with cycles of 2 s (3 iterations
    per task each), 263 391 with cycles of 24 s, 261 154 with one cycle; 30 s of one cycle
    gave 263 403, so a longer limit keeps improving the plan."""
    if n_tasks > LOCAL_N:
        return 1
    return max(1, round(seconds / CYCLE_S))


def default_budget(n_tasks: int, n_vehicles: int, closed: bool) -> Budget:
    """The budget of the default search (``plan`` without ``--time-limit``).

    Rule: annealing cycles of ``CYCLE_PER_TASK * N`` iterations (within ``MIN_CYCLE`` ..
    ``MAX_CYCLE``), at most ``MAX_CYCLES`` of them, stopping after ``STALL_CYCLES`` cycles
    in a row that did not improve the chain's best plan.  The iterations a good plan needs
    grow with N; 250 per task met the shipped missions' target (the J of a 60 s run) with
    every cycle length tried (100 to 500 per task), and on the random suite (N = 50 to 200)
    left 5 of 40 runs above +0.5 % of the best known J against 11 of 40 for 100 per task
    and 1 of 40 for 500 per task at twice the time (docs/benchmarks.md, "Default search").
    Up to N = 200 this takes a few seconds here; the cap (reached at N = 200) keeps larger
    instances within one to two minutes (N = 1000 to 5000, with the local descents).  K and ``closed`` are not in the rule: a cycle costs more with more
    vehicles, but needs no more iterations.
    """
    del n_vehicles, closed      # not in the rule (see the docstring)
    cycle = min(MAX_CYCLE, max(MIN_CYCLE, CYCLE_PER_TASK * n_tasks))
    return Budget(iterations=MAX_CYCLES * cycle, cycle=cycle, stall=STALL_CYCLES)


def _iterated_local_search(D: np.ndarray, st: RouteState, nl: np.ndarray, alpha: float,
                           closed: bool, seed: int, budget: Budget, max_sweeps: int,
                           kl_depth: int, counts: np.ndarray, soft: bool,
                           stop: threading.Event,
                           report: Callable[[int, float], None]) -> dict[str, Any]:
    """Run the ILS on ``st`` (a local optimum) until ``budget`` is spent or ``stop`` is set,
    accepting on :func:`_soft_J` if ``soft``; ``report(iterations, best J)`` after every
    batch.

    In each annealing cycle the SA temperature falls geometrically from
    ``TEMPERATURE * J / N`` to a hundredth of it; each cycle restarts from the best plan, so
    a longer search never ends worse than a shorter one with the same cycles.  The state
    ends holding the best plan found.
    """
    K = st.L.shape[0]
    N = D.shape[0] - K
    _seed(seed)
    cur, best = Plan.of(st), Plan.of(st)
    prm = search_params(N, max_sweeps, kl_depth, soft)
    work = Work.new(D.shape[0], K, prm.local)
    st.changed[:] = False
    start_J = float(st.obj[0])
    t_hot = TEMPERATURE * max(start_J, 1e-12) / N
    log_ratio = float(np.log(0.01))
    t0 = time.perf_counter()
    deadline, cap = budget.deadline, budget.iterations
    if deadline is not None:
        cycles = annealing_cycles(N, deadline - t0)
    else:
        cycle_len = budget.cycle or cap
    cycle = 0
    cycle_start = 0
    cycle_best = start_J
    stalled = 0
    iters = 0
    accepted = 0
    batch = 1
    trace = [(0, 0.0, start_J)]

    def restart() -> None:
        _load_plan(D, st, closed, alpha, best.R, best.n)
        _copy_routes(best.R, best.n, cur.R, cur.n)
        cur.obj[:] = best.obj

    while not stop.is_set():
        temp = 0.0
        if deadline is not None:
            now = time.perf_counter()
            if now >= deadline or cap is not None and iters >= cap:
                break
            frac = (now - t0) / max(deadline - t0, 1e-9) * cycles
            if int(frac) > cycle:
                cycle = int(frac)
                restart()
            temp = t_hot * np.exp(log_ratio * (frac - cycle))
            n_iter, it0, clen = batch, 0, 0
            if cap is not None:
                n_iter = min(n_iter, cap - iters)
        else:
            if iters - cycle_start >= cycle_len:
                stalled = stalled + 1 if best.obj[0] >= cycle_best else 0
                cycle_best = float(best.obj[0])
                if budget.stall is not None and stalled >= budget.stall:
                    break
                cycle_start = iters
                restart()
            if iters >= cap:
                break
            it0, clen = iters - cycle_start, cycle_len
            n_iter = min(batch, clen - it0, cap - iters)
        tb = time.perf_counter()
        accepted += _ils_batch(D, st, nl, closed, alpha, prm,
                               Schedule(temp, t_hot, log_ratio, it0, clen), n_iter, cur, best,
                               work, counts)
        iters += n_iter
        now = time.perf_counter()
        if best.obj[0] < trace[-1][2]:
            trace.append((iters, now - t0, float(best.obj[0])))
        report(iters, float(best.obj[0]))
        dt = max(now - tb, 1e-6)
        batch = max(1, min(int(n_iter * BATCH_S / dt) + 1, 2 * n_iter))
        if deadline is not None:
            batch = max(1, min(batch, int(n_iter * max(deadline - now, 0.0) / dt)))
    _load_plan(D, st, closed, alpha, best.R, best.n)
    return {"ils_iterations": iters, "ils_accepted": accepted, "local_optimum_J": start_J,
            "trace": trace}


def usable_cores() -> int:
    """Cores this process may run on (its affinity where the OS has one: Linux)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _ils_chains(D: np.ndarray, st: RouteState, nl: np.ndarray, alpha: float, closed: bool,
                seed: int, budget: Budget, max_sweeps: int, kl_depth: int, counts: np.ndarray,
                chains: int, threads: int,
                report: Callable[[int, int, float], None]) -> dict[str, Any]:
    """Run ``chains`` independent ILS chains from ``st`` on ``threads`` threads (a chain
    waits for a free one); ``st`` ends holding the best plan of all of them (ties: the
    lowest chain).

    The compiled batches release the GIL, so the chains run in parallel on as many cores.
    Chain c gets its own seed (``seed`` for chain 0, so one chain is the plain ILS) and,
    when c is odd, the soft-makespan acceptance: with two chains the second explores the
    basins the first one's acceptance on J misses.  A chain's plan depends on its seed and
    budget alone, not on the thread it runs on nor on what runs beside it.
    """
    states = [st] + [RouteState(*(a.copy() for a in st)) for _ in range(chains - 1)]
    cnts = [counts] + [np.zeros_like(counts) for _ in range(chains - 1)]
    stop = threading.Event()
    pool = ThreadPoolExecutor(max(1, min(threads, chains)))
    try:
        futures = [pool.submit(_iterated_local_search, D, states[c], nl, alpha, closed,
                               (seed + 0x9E3779B1 * c) % (1 << 32), budget, max_sweeps,
                               kl_depth, cnts[c], c % 2 == 1, stop,
                               functools.partial(report, c))
                   for c in range(chains)]
        outs = [f.result() for f in futures]
    except BaseException:
        # Ctrl-C (or a failed chain), even while the chains are being started: the pool's
        # shutdown waits for them, so stop them at their next batch instead of at the end
        # of their budget
        stop.set()
        raise
    finally:
        pool.shutdown(wait=True)
    chain_J = [float(x.obj[0]) for x in states]
    b = 0
    for c in range(1, chains):
        o, q = states[c].obj, states[b].obj
        if better(o[0], o[1], o[2], q[0], q[1], q[2]):
            b = c
    if b:
        _load_plan(D, st, closed, alpha, states[b].R, states[b].n)
    for c in range(1, chains):
        counts += cnts[c]
    return {"ils_iterations": sum(o["ils_iterations"] for o in outs),
            "ils_accepted": sum(o["ils_accepted"] for o in outs),
            "local_optimum_J": outs[0]["local_optimum_J"], "chain_J": chain_J,
            "trace": [o["trace"] for o in outs]}


class _SearchMeter:
    """The search's progress line on stderr: done / budget (iterations or seconds), best J."""

    def __init__(self, chains: int, budget: Budget, enabled: bool | None) -> None:
        self.t0 = time.perf_counter()
        self.deadline = budget.deadline
        self.done = [0] * chains
        self.best = [np.inf] * chains
        self.lock = threading.Lock()
        if budget.deadline is not None:
            total = max(budget.deadline - self.t0, 0.0)
            self.bar = Progress(round(10 * total), "search", enabled=enabled, unit="s",
                                scale=0.1)
        else:
            self.bar = Progress(chains * (budget.iterations or 0), "search",
                                enabled=enabled, unit="iterations")

    def __call__(self, chain: int, iterations: int, best_J: float) -> None:
        with self.lock:
            self.done[chain] = iterations
            self.best[chain] = best_J
            done = (round(10 * (time.perf_counter() - self.t0)) if self.deadline is not None
                    else sum(self.done))
            self.bar.set(done, f"best J {min(self.best):,.0f}")

    def __enter__(self) -> _SearchMeter:
        self.bar.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.deadline is None:
            self.bar.total = sum(self.done)     # a stall rule may stop a chain early
        self.bar.set(self.bar.total if self.deadline is None else self.bar.done)
        self.bar.__exit__(*exc)


# --------------------------------------------------------------------------------------
# Planners
# --------------------------------------------------------------------------------------

_prepared = threading.Lock()
_ready = False


def prepare_kernels() -> None:
    """Compile the planner's numba kernels, or load them from the on-disk cache, once per
    process (a no-op after the first call); :func:`iterative_exchange` calls it before its
    clock starts, so a time limit counts planning only.

    Runs every kernel once on a tiny instance, under the cache's inter-process lock
    (:func:`.kernel_cache.cache_lock`): of several first runs at once, one compiles and
    writes the cache while the others wait, then load it.
    """
    global _ready
    with _prepared:
        if _ready:
            return
        with cache_lock(PACKAGE_DIR):
            P = np.array([[0.0, 0.0], [9.0, 1.0], [1.0, 2.0], [3.0, 7.0], [8.0, 8.0],
                          [2.0, 9.0], [6.0, 3.0], [7.0, 6.0], [4.0, 4.0], [5.0, 9.5]])
            dist = np.linalg.norm(P[:, None] - P[None], axis=2)
            _search(dist, 3, 0.5, False, 0, Budget(iterations=8), MAX_SWEEPS, NEIGHBOURS,
                    KL_DEPTH, chains=2, threads=1, progress=False)
            # idle vehicles to feed (the search above may leave none)
            D, st = make_state(dist, 3, [list(range(3, 10)), [], []], 0.5, False)
            _feed_idle_vehicles(D, st, neighbour_lists(D, 3, NEIGHBOURS), 0.5, False,
                                MAX_SWEEPS, KL_DEPTH, np.zeros(5, np.int64))
        _ready = True


def _first_descent(D: np.ndarray, st: RouteState, nl: np.ndarray, closed: bool, alpha: float,
                   max_sweeps: int, kl_depth: int, counts: np.ndarray,
                   deadline: float | None) -> int:
    """The paper's descent over the whole plan from Stage A + B; returns its sweeps.

    With a ``deadline`` it runs in pieces of a few moves between looks at the clock, so
    that a time limit shorter than the descent (seconds at N = 5000) still holds; the
    search then starts from where it stopped.  Without one it is a single call (the
    plan of the paper's algorithm and of the default search).
    """
    if deadline is None:
        return int(descent(D, st, nl, closed, alpha, max_sweeps, kl_depth, counts,
                           everywhere(), -1)[0])
    sweeps = 0
    chunk = 8
    while True:
        tb = time.perf_counter()
        s, done = descent(D, st, nl, closed, alpha, max_sweeps, kl_depth, counts,
                          everywhere(), chunk)
        sweeps += int(s)
        now = time.perf_counter()
        if done or now >= deadline:
            return sweeps
        # pieces of ~0.1 s: a restart costs a rescan, a longer one overshoots the deadline
        chunk = max(1, min(4 * chunk, int(chunk * 0.1 / max(now - tb, 1e-6)) + 1))


def _search(dist: np.ndarray, K: int, alpha: float, closed: bool, seed: int,
            budget: Budget | None, max_sweeps: int, neighbours: int, kl_depth: int,
            chains: int, threads: int, progress: bool | None,
            max_lengths: Sequence[float] | None = None) -> PlannerResult:
    """Algorithm 1, then (``budget`` not None) the ILS chains and the feeding of idle
    vehicles; the body of :func:`iterative_exchange` after its arguments are resolved."""
    t0 = time.perf_counter()
    N = dist.shape[0] - K
    if N == 0:
        return PlannerResult([[] for _ in range(K)], {"sweeps": 0, "moves": {}})
    D, st = make_state(dist, K, [[] for _ in range(K)], alpha, closed, max_lengths)
    load_routes(D, st, _stage_ab(D, K, alpha, closed), alpha, closed)
    stats: dict[str, Any] = {"start_J": float(st.obj[0])}
    nl = neighbour_lists(D, K, neighbours)
    counts = np.zeros(5, np.int64)
    deadline = None if budget is None else budget.deadline
    stats["sweeps"] = _first_descent(D, st, nl, closed, alpha, max_sweeps, kl_depth, counts,
                                     deadline)
    stats["local_optimum_J"] = float(st.obj[0])
    stats["local_optimum_s"] = time.perf_counter() - t0
    if budget is not None:
        with _SearchMeter(chains, budget, progress) as meter:
            stats.update(_ils_chains(D, st, nl, alpha, closed, seed, budget, max_sweeps,
                                     kl_depth, counts, chains, threads, meter))
        stats["idle_fed"] = _feed_idle_vehicles(D, st, nl, alpha, closed, max_sweeps,
                                                kl_depth, counts)
    stats["moves"] = dict(zip(_MOVE_NAMES, (int(c) for c in counts)))
    stats["iterations"] = stats["sweeps"] + stats.get("ils_iterations", 0)
    return PlannerResult(state_routes(st), stats)


def iterative_exchange(dist: np.ndarray, n_vehicles: int, alpha: float = 0.5,
                       closed: bool = False, seed: int = 0, time_limit: float | None = None,
                       *, max_sweeps: int = MAX_SWEEPS, neighbours: int = NEIGHBOURS,
                       kl_depth: int = KL_DEPTH, ils_iterations: int | None = None,
                       chains: int | None = None, threads: int | None = None,
                       progress: bool | None = False,
                       max_lengths: Sequence[float] | None = None) -> PlannerResult:
    """The Iterative Exchange planner (Algorithm 1 of the paper), and the search beyond it.

    Parameters
    ----------
    dist : ndarray (K + N, K + N)
        Distances; nodes 0..K-1 are the starts.  May be asymmetric.
    n_vehicles : int
        K.
    alpha : float
        Weight of the total length in J (the makespan gets 1 - alpha).
    closed : bool
        Routes return to their start.
    seed : int
        Seed of the iterated local search.
    time_limit : float or None
        None (the default): the search with the budget of :func:`default_budget`, counted
        in iterations (reproducible on any machine).  0: stop at the local optimum (the
        paper's algorithm).  Otherwise seconds for the whole call (the kernels are
        compiled or loaded before its clock starts); past the local optimum the remaining
        time goes to the search.
    max_sweeps : int
        I_max, sweeps of the five neighbourhoods at most.
    neighbours : int
        Length of the nearest-neighbour candidate lists.
    kl_depth : int
        Transfers per Kernighan-Lin chain (0 disables the fifth neighbourhood).
    ils_iterations : int or None
        Iterations of each chain (one annealing cycle), instead of the default budget or
        as a cap on a time-limited search.
    chains : int or None
        Parallel ILS chains (see :func:`_ils_chains`).  None: ``CHAINS`` for a search
        counted in iterations (so its plan is the same whatever ``threads``), one per
        thread for a time-limited one.
    threads : int or None
        Threads the chains run on (None: the usable cores); with fewer threads than chains,
        chains wait for a free one.
    progress : bool or None
        The search's progress line on stderr (None: when stderr is a terminal).
    max_lengths : sequence of float or None
        A length limit per route (``inf``: none), e.g. from a vehicle's endurance: every
        metre over it costs ``moves.PENALTY`` in the J that every move and the search
        minimise, so a plan within the limits wins wherever one is found (the returned plan
        may still exceed them where none is).

    Returns
    -------
    PlannerResult
        Routes, and stats: ``start_J`` (after Stage A + B), ``local_optimum_J``, ``sweeps``,
        ``moves`` per family, ``ils_iterations`` (all chains), ``chain_J`` (the best J
        of each chain), ``trace`` (per chain: (iterations, seconds, best J) at the end of
        each batch that improved the best plan: the iterations are a batch's, not the
        improving iteration's), ``idle_fed`` (strings given to idle vehicles at the end).
    """
    prepare_kernels()
    t_begin = time.perf_counter()
    K = n_vehicles
    N = dist.shape[0] - K
    threads = max(1, usable_cores() if threads is None else int(threads))
    budget: Budget | None
    if time_limit is not None and time_limit <= 0:
        budget = None
    elif time_limit is not None:
        budget = Budget(iterations=ils_iterations, deadline=t_begin + time_limit)
    elif ils_iterations is not None:
        budget = Budget(iterations=ils_iterations)
    else:
        budget = default_budget(N, K, closed)
    if chains is None:
        chains = threads if budget is not None and budget.deadline is not None else CHAINS
    if max_lengths is not None and len(max_lengths) != K:
        raise PlanningError(f"{len(max_lengths)} route length limits for {K} vehicles")
    return _search(dist, K, alpha, closed, seed, budget, max_sweeps, neighbours, kl_depth,
                   max(1, chains), threads, progress, max_lengths)


@register("exchange")
def exchange(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
             time_limit: float | None, closed: bool, threads: int | None = None,
             progress: bool | None = None,
             max_lengths: Sequence[float] | None = None) -> PlannerResult:
    """Registered ``"exchange"``: :func:`iterative_exchange` with its defaults."""
    return iterative_exchange(dist, n_vehicles, alpha, closed, seed, time_limit,
                              threads=threads, progress=progress, max_lengths=max_lengths)


exchange.prepare = prepare_kernels  # type: ignore[attr-defined]


@register("lpt_balanced")
def lpt_balanced(dist: np.ndarray, n_vehicles: int, *, alpha: float, seed: int,
                 time_limit: float | None, closed: bool, threads: int | None = None,
                 progress: bool | None = None) -> PlannerResult:
    """Registered ``"lpt_balanced"``: the paper's Stage A + B alone (deterministic)."""
    return PlannerResult(_stage_ab(zero_diagonal(dist), n_vehicles, alpha, closed), {})
