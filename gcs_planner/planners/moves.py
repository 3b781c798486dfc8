"""Compiled route state and local-search moves on a distance matrix (paper Section III).

The five move families of the Iterative Exchange framework (relocate, swap, intra-route
2-opt, cross-exchange, Kernighan-Lin style boundary rebalancing) are evaluated here in O(1)
from cached prefix lengths, so a scan over thousands of candidates costs microseconds.
Any planner may reuse them; the small building blocks other planners need most are exposed
as plain Python functions:

* :func:`nearest_neighbour_order`, :func:`two_opt_path` (open-path 2-opt, Stage B of the
  paper), :func:`cheapest_insertion`, :func:`neighbour_lists`.

Route state (:class:`RouteState`) for K vehicles over M = K + N nodes:

* ``R[k, 0] = k`` (the start), ``R[k, 1..n[k]]`` the tasks of route k in order;
* ``pre[k, m]`` = length of the path R[k, 0..m]; ``rpre[k, m]`` the same path flown
  backwards (sum of D[R[k, i], R[k, i-1]]), so reversing a segment of an *asymmetric* matrix
  costs ``rpre[q] - rpre[p]`` instead of ``pre[q] - pre[p]``;
* ``L[k]`` the route length (``pre[k, n[k]]`` plus the return leg when closed);
* ``rof[v]`` / ``pos[v]``: route and position of node v (starts: ``rof[k] = k, pos = 0``);
* ``obj = (J, makespan, total, excess)``, ``topi`` / ``topv`` the three longest routes,
  which give the makespan after any move touching two routes in O(1);
* ``cap[k]`` a limit on the length of route k (``inf``: none, the default): every metre over
  it adds ``PENALTY`` to J, and ``excess`` (obj[3]) is the sum of the metres over.  J in
  ``obj[0]`` and in every score includes that penalty, so the moves respect the limits
  (a vehicle's endurance) wherever a plan within them exists; without limits it is the
  paper's J exactly.

The successor of the last task is the route's start when ``closed`` (the return leg), and
"none" (-1, costing 0) on an open route.  The diagonal of D must be zero (an empty closed
route has length 0): :func:`make_state` takes care of it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit

#: numba's njit without reference counting, for the hot functions that allocate nothing
#: (numba refuses to compile an allocation in them).  A compiled function otherwise
#: increments and decrements, atomically, the count of every array it is passed, on each
#: call: with the route state's 15 arrays that was 30 % of the ILS time (perf, N = 161).
hot_njit = njit(cache=True, _nrt=False)
_EPS = 1e-9          # relative tolerance of the acceptance rule, as objective.better
_INF = np.inf
#: "No node / route" in compiled code.  A typed -1: numba types a bare -1 as a literal, and
#: a variable initialised to it and overwritten later makes it compile every function that
#: variable reaches twice, once for the literal (the first step of its type inference).
NONE = np.int64(-1)
#: J per metre of a route over its length limit (``RouteState.cap``).
PENALTY = 10.0
#: Route heads a relocate tries per task: those of its HEADS nearest starts (every start
#: while K <= HEADS), so that a scan costs O(N (HEADS + 2 W)), not O(N K).
HEADS = 8


class RouteState(NamedTuple):
    """Arrays of the compiled route state (see the module docstring)."""

    R: np.ndarray        # (K, N + 2) int64
    n: np.ndarray        # (K,) int64
    pre: np.ndarray      # (K, N + 2) float64
    rpre: np.ndarray     # (K, N + 2) float64
    L: np.ndarray        # (K,) float64
    rof: np.ndarray      # (M,) int64
    pos: np.ndarray      # (M,) int64
    ver: np.ndarray      # (K,) int64: how often route k was rebuilt (its version)
    changed: np.ndarray  # (K,) bool: route rebuilt since the caller last cleared it
    obj: np.ndarray      # (4,) float64: J (with the penalty), makespan, total, excess
    topi: np.ndarray     # (3,) int64: the three longest routes (-1 when K < 3)
    topv: np.ndarray     # (3,) float64
    insc: np.ndarray     # (M, K, 3) float64: three cheapest insertion costs of task t in k
    insx: np.ndarray     # (M, K, 3) int64: node after which each of them inserts
    insv: np.ndarray     # (M, K) int64: version of route k they were computed for (-1: none)
    cap: np.ndarray      # (K,) float64: route length limits (inf: none)
    heads: np.ndarray    # (M, H) int64: the H starts nearest each node (all, K <= H)


class Active(NamedTuple):
    """The nodes a descent scans moves from ("anchors"), for a descent local to where a plan
    changed: ``count[0]`` nodes in ``nodes`` (their ``mask`` entry 1), or every node when
    ``count[0]`` is -1 (:func:`everywhere`)."""

    mask: np.ndarray     # (M,) int64: 1 for a listed node
    nodes: np.ndarray    # (M,) int64
    count: np.ndarray    # (1,) int64


def everywhere() -> Active:
    """The scope of a descent over the whole plan (the paper's)."""
    return Active(np.zeros(0, np.int64), np.zeros(0, np.int64), np.full(1, -1, np.int64))


def nowhere(M: int) -> Active:
    """An empty scope for M nodes, to be filled with :func:`activate`."""
    return Active(np.zeros(M, np.int64), np.zeros(M, np.int64), np.zeros(1, np.int64))


# --------------------------------------------------------------------------------------
# Primitives
# --------------------------------------------------------------------------------------

@njit(cache=True)
def _dd(D, a, b):
    """D[a, b], or 0 when b is the missing successor (-1) of an open route's end."""
    if b < 0:
        return 0.0
    return D[a, b]


@njit(cache=True)
def _succ(R, n, k, p, closed):
    """Node after position p of route k: the next task, the start (closed) or -1 (open)."""
    if p < n[k]:
        return R[k, p + 1]
    return k if closed else -1


@njit(cache=True)
def better(j1, m1, t1, j2, m2, t2):
    """(J, makespan, total) lexicographic strict improvement, as :func:`objective.better`."""
    tol = _EPS * max(1.0, abs(j1), abs(j2))
    if j1 < j2 - tol:
        return True
    if j1 > j2 + tol:
        return False
    tol = _EPS * max(1.0, abs(m1), abs(m2))
    if m1 < m2 - tol:
        return True
    if m1 > m2 + tol:
        return False
    tol = _EPS * max(1.0, abs(t1), abs(t2))
    return t1 < t2 - tol


@hot_njit
def rebuild(D, st, k, closed, start=1):
    """Recompute prefix lengths, positions and the length of route k (O(n_k)).

    Positions before ``start`` must be unchanged since the last rebuild (an insertion or a
    cut at ``start``): their prefixes are kept, and the sums come out bit for bit the same.
    """
    s = st.pre[k, start - 1]
    r = st.rpre[k, start - 1]
    for m in range(start, st.n[k] + 1):
        a = st.R[k, m - 1]
        b = st.R[k, m]
        s += D[a, b]
        r += D[b, a]
        st.pre[k, m] = s
        st.rpre[k, m] = r
        st.rof[b] = k
        st.pos[b] = m
    if closed and st.n[k] > 0:
        s += D[st.R[k, st.n[k]], k]
    st.L[k] = s
    st.ver[k] += 1
    st.changed[k] = True


@hot_njit
def refresh(st, alpha):
    """Recompute (J, makespan, total, excess) and the three longest routes from ``L``
    (O(K))."""
    K = st.L.shape[0]
    tot = 0.0
    over = 0.0
    for r in range(3):
        st.topi[r] = -1
        st.topv[r] = 0.0
    for k in range(K):
        v = st.L[k]
        tot += v
        over += max(0.0, v - st.cap[k])
        for r in range(3):
            if st.topi[r] < 0 or v > st.topv[r]:
                for s in range(2, r, -1):
                    st.topi[s] = st.topi[s - 1]
                    st.topv[s] = st.topv[s - 1]
                st.topi[r] = k
                st.topv[r] = v
                break
    ms = st.topv[0]
    st.obj[0] = alpha * tot + (1.0 - alpha) * ms + PENALTY * over
    st.obj[1] = ms
    st.obj[2] = tot
    st.obj[3] = over


@hot_njit
def snapshot(st, alpha):
    """Scalars :func:`score` needs: (alpha, total, (route, length) of the 3 longest,
    excess).  Scalars only: a hot function must not hand an array to its caller (without
    reference counting, the caller would release it)."""
    return (alpha, st.obj[2], st.topi[0], st.topv[0], st.topi[1], st.topv[1],
            st.topi[2], st.topv[2], st.obj[3])


@njit(cache=True)
def score(sc, L, cap, i, Li, j, Lj):
    """(J, makespan, total) if route i gets length Li and route j (-1: none) gets Lj.

    ``sc`` is the :func:`snapshot` of the current state, ``L`` its route lengths and ``cap``
    their limits: O(1).  J includes the penalty of the routes over their limits.
    """
    alpha, tot, i0, v0, i1, v1, i2, v2, over = sc
    tot = tot - L[i] + Li
    over += max(0.0, Li - cap[i]) - max(0.0, L[i] - cap[i])
    m = Li
    if j >= 0:
        tot += Lj - L[j]
        over += max(0.0, Lj - cap[j]) - max(0.0, L[j] - cap[j])
        if Lj > m:
            m = Lj
    if i0 >= 0 and i0 != i and i0 != j:
        other = v0
    elif i1 >= 0 and i1 != i and i1 != j:
        other = v1
    elif i2 >= 0 and i2 != i and i2 != j:
        other = v2
    else:
        other = 0.0
    if other > m:
        m = other
    return alpha * tot + (1.0 - alpha) * m + PENALTY * over, m, tot


@hot_njit
def _remove(st, k, p):
    """Remove position p of route k (arrays only; call rebuild after)."""
    for m in range(p, st.n[k]):
        st.R[k, m] = st.R[k, m + 1]
    st.n[k] -= 1


@hot_njit
def insert_task(st, k, q, t):
    """Insert task t at position q of route k (arrays only; call rebuild after)."""
    for m in range(st.n[k], q - 1, -1):
        st.R[k, m + 1] = st.R[k, m]
    st.R[k, q] = t
    st.n[k] += 1


@njit(cache=True)
def _ins_cost(D, t, x, y):
    """Added length of flying x -> t -> y instead of x -> y."""
    return D[x, t] + _dd(D, t, y) - _dd(D, x, y)


@hot_njit
def best_insertion(D, R, n, k, t, closed):
    """Cheapest position of task t in route k: (added length, node after which)."""
    best = _INF
    bx = NONE
    for q in range(n[k] + 1):
        x = R[k, q]
        c = _ins_cost(D, t, x, _succ(R, n, k, q, closed))
        if c < best:
            best = c
            bx = x
    return best, bx


# --------------------------------------------------------------------------------------
# Move kinds: new lengths (O(1)) and application
# --------------------------------------------------------------------------------------

@hot_njit
def removal_gain(D, R, n, k, p, closed):
    """Length route k saves when the task at position p leaves it (its neighbours joined)."""
    a = R[k, p - 1]
    b = _succ(R, n, k, p, closed)
    return D[a, R[k, p]] + _dd(D, R[k, p], b) - _dd(D, a, b)


@hot_njit
def insertion_after(D, R, n, rof, pos, closed, t, x):
    """Length the route of node x gains when task t is inserted right after x."""
    return _ins_cost(D, t, x, _succ(R, n, rof[x], pos[x], closed))


@hot_njit
def relocate_lengths(D, R, L, rof, pos, t, x, gain, c):
    """Relocate task t to just after node x (any route, x != t), given its
    :func:`removal_gain` ``gain`` and the cost ``c`` of :func:`insertion_after` x.

    Returns ``(i, Li, j, Lj)``: the new lengths of the source route i and of the target
    route j, ``j = -1`` for a move inside route i; ``i = -1`` when the move is a no-op.
    """
    i = rof[t]
    Li = L[i] - gain
    j = rof[x]
    if j == i:
        if x == R[i, pos[t] - 1] or x == t:
            return -1, 0.0, -1, 0.0
        return i, Li + c, -1, 0.0
    return i, Li, j, L[j] + c


@hot_njit
def relocate_apply(D, st, closed, alpha, t, x):
    """Apply :func:`relocate_lengths` (t goes right after x)."""
    i = st.rof[t]
    p = st.pos[t]
    j = st.rof[x]
    q = st.pos[x]
    _remove(st, i, p)
    if j == i and q > p:
        q -= 1
    insert_task(st, j, q + 1, t)
    rebuild(D, st, i, closed)
    if j != i:
        rebuild(D, st, j, closed)
    refresh(st, alpha)


@hot_njit
def insertion_row(D, st, t, k, closed):
    """The three cheapest insertion positions of task t into route k (for swap*), kept in
    ``insc`` / ``insx`` until route k changes (computed on first use: O(n_k))."""
    if st.insv[t, k] == st.ver[k]:
        return
    c0 = _INF
    c1 = _INF
    c2 = _INF
    x0 = NONE
    x1 = NONE
    x2 = NONE
    for q in range(st.n[k] + 1):
        x = st.R[k, q]
        y = _succ(st.R, st.n, k, q, closed)
        if x == t or y == t:
            continue
        c = _ins_cost(D, t, x, y)
        if c < c2:
            if c < c1:
                c2 = c1
                x2 = x1
                if c < c0:
                    c1 = c0
                    x1 = x0
                    c0 = c
                    x0 = x
                else:
                    c1 = c
                    x1 = x
            else:
                c2 = c
                x2 = x
    st.insc[t, k, 0] = c0
    st.insc[t, k, 1] = c1
    st.insc[t, k, 2] = c2
    st.insx[t, k, 0] = x0
    st.insx[t, k, 1] = x1
    st.insx[t, k, 2] = x2
    st.insv[t, k] = st.ver[k]


@hot_njit
def _swap_side(D, st, closed, out, inn):
    """New length of out's route when out leaves and inn enters at its cheapest position.

    The cheapest position in the route without ``out`` is either out's own slot or one of
    the three best cached positions not adjacent to out (swap* of Vidal 2022): O(1) once
    the row of :func:`insertion_row` is cached.
    Returns ``(length, node after which inn goes)``.
    """
    R, n, L, rof, pos, insc, insx = st.R, st.n, st.L, st.rof, st.pos, st.insc, st.insx
    i = rof[out]
    p = pos[out]
    insertion_row(D, st, inn, i, closed)
    a = R[i, p - 1]
    b = _succ(R, n, i, p, closed)
    base = L[i] - removal_gain(D, R, n, i, p, closed)
    best = _ins_cost(D, inn, a, b)
    bx = a
    for r in range(3):
        x = insx[inn, i, r]
        if x < 0:
            break
        if x == a or x == out:
            continue
        if insc[inn, i, r] < best:
            best = insc[inn, i, r]
            bx = x
        break
    return base + best, bx


@hot_njit
def swap_lengths(D, st, closed, ta, tb):
    """Swap tasks ta, tb of different routes, each reinserted at its cheapest position.

    Returns ``(i, Li, xi, j, Lj, xj)``: route, new length and insertion node for each side.
    """
    Li, xi = _swap_side(D, st, closed, ta, tb)
    Lj, xj = _swap_side(D, st, closed, tb, ta)
    return st.rof[ta], Li, xi, st.rof[tb], Lj, xj


@hot_njit
def swap_apply(D, st, closed, alpha, ta, tb, xi, xj):
    """Apply a swap found by :func:`swap_lengths` (tb after xi in ta's route, and v.v.)."""
    i = st.rof[ta]
    j = st.rof[tb]
    pa = st.pos[ta]
    pb = st.pos[tb]
    qi = st.pos[xi]
    qj = st.pos[xj]
    _remove(st, i, pa)
    _remove(st, j, pb)
    if qi > pa:
        qi -= 1
    if qj > pb:
        qj -= 1
    insert_task(st, i, qi + 1, tb)
    insert_task(st, j, qj + 1, ta)
    rebuild(D, st, i, closed)
    rebuild(D, st, j, closed)
    refresh(st, alpha)


@hot_njit
def two_opt_length(D, R, n, pre, rpre, L, closed, k, p, q):
    """New length of route k after reversing positions p..q (1 <= p < q <= n_k)."""
    a = R[k, p - 1]
    u = R[k, p]
    v = R[k, q]
    y = _succ(R, n, k, q, closed)
    return (L[k] - D[a, u] - _dd(D, v, y) + D[a, v] + _dd(D, u, y)
            + (rpre[k, q] - rpre[k, p]) - (pre[k, q] - pre[k, p]))


@hot_njit
def two_opt_apply(D, st, closed, alpha, k, p, q):
    """Reverse positions p..q of route k."""
    while p < q:
        tmp = st.R[k, p]
        st.R[k, p] = st.R[k, q]
        st.R[k, q] = tmp
        p += 1
        q -= 1
    rebuild(D, st, k, closed)
    refresh(st, alpha)


@hot_njit
def _tail_cost(D, R, n, pre, closed, src, c, head, dst):
    """Length added by appending src's tail (positions c+1..) after node head on route dst."""
    m = n[src]
    if c < m:
        cost = D[head, R[src, c + 1]] + pre[src, m] - pre[src, c + 1]
        if closed:
            cost += D[R[src, m], dst]
        return cost
    return D[head, dst] if closed else 0.0


@hot_njit
def cross_lengths(D, R, n, pre, closed, i, p, j, q):
    """Tail swap (2-opt*): route i keeps 0..p and gets j's tail q+1..; j keeps 0..q, gets i's.

    Returns ``(Li, Lj)``.
    """
    Li = pre[i, p] + _tail_cost(D, R, n, pre, closed, j, q, R[i, p], i)
    Lj = pre[j, q] + _tail_cost(D, R, n, pre, closed, i, p, R[j, q], j)
    return Li, Lj


@hot_njit
def cross_apply(D, st, closed, alpha, i, p, j, q, buf):
    """Apply :func:`cross_lengths`; ``buf`` is scratch of at least N ints."""
    ti = st.n[i] - p
    for m in range(ti):
        buf[m] = st.R[i, p + 1 + m]
    tj = st.n[j] - q
    for m in range(tj):
        st.R[i, p + 1 + m] = st.R[j, q + 1 + m]
    for m in range(ti):
        st.R[j, q + 1 + m] = buf[m]
    st.n[i] = p + tj
    st.n[j] = q + ti
    rebuild(D, st, i, closed)
    rebuild(D, st, j, closed)
    refresh(st, alpha)


# --------------------------------------------------------------------------------------
# Neighbourhood scans (best improving move of one family)
# --------------------------------------------------------------------------------------

@hot_njit
def activate(act, v):
    """Add node v (a task or a start; -1 is ignored) to a local scope."""
    if v >= 0 and act.count[0] >= 0 and act.mask[v] == 0:
        act.mask[v] = 1
        act.nodes[act.count[0]] = v
        act.count[0] += 1


@hot_njit
def activate_around(st, act, v, closed):
    """Activate node v and the nodes before and after it in its route."""
    if v < 0 or act.count[0] < 0:
        return
    k = st.rof[v]
    p = st.pos[v]
    activate(act, v)
    activate(act, st.R[k, p - 1] if p > 0 else NONE)
    activate(act, _succ(st.R, st.n, k, p, closed) if p < st.n[k] else NONE)


@hot_njit
def deactivate_all(act):
    """Empty a local scope (O(its size))."""
    for i in range(max(act.count[0], 0)):
        act.mask[act.nodes[i]] = 0
    if act.count[0] > 0:
        act.count[0] = 0

@njit(cache=True)
def _is_critical(L, ms, k):
    return L[k] >= ms - _EPS * max(1.0, ms)


@hot_njit
def _relocate_from(D, st, nl, closed, sc, critical, t, k, p, bJ, bm, bt_, bt, bx):
    """:func:`scan_relocate`'s candidates for task t (route k, position p), against the
    best so far; returns the new best ``(bJ, bm, bt_, bt, bx)``."""
    R, n, L, rof, pos = st.R, st.n, st.L, st.rof, st.pos
    W = nl.shape[1]
    H = st.heads.shape[1]
    gain = removal_gain(D, R, n, k, p, closed)
    for h in range(H + 2 * W):
        if h < H:
            x = st.heads[t, h]          # head of a route of a near start
        elif h < H + W:
            x = nl[t, h - H]            # after a neighbour
        else:
            u = nl[t, h - H - W]        # before a neighbour
            x = R[rof[u], pos[u] - 1]
        if x == t:
            continue
        c = insertion_after(D, R, n, rof, pos, closed, t, x)
        # off a route shorter than the makespan a move cannot lower the makespan (unless it
        # inserts at a negative cost into a critical route: D without the triangle
        # inequality), so only a cheaper insertion than the removal saves can improve J:
        # most candidates stop here, exactly
        if (not critical and c >= gain
                and (c >= 0.0 or not _is_critical(L, st.obj[1], rof[x]))):
            continue
        i, Li, j, Lj = relocate_lengths(D, R, L, rof, pos, t, x, gain, c)
        if i < 0:
            continue
        J, m, tt = score(sc, L, st.cap, i, Li, j, Lj)
        if better(J, m, tt, bJ, bm, bt_):
            bJ, bm, bt_ = J, m, tt
            bt = t
            bx = x
    return bJ, bm, bt_, bt, bx


@hot_njit
def scan_relocate(D, st, nl, closed, alpha, critical, act):
    """Best improving relocate of a task of the critical (``critical``) or other routes.

    Target positions: next to each of the task's nearest neighbours (after or before it),
    and the head of the routes of its ``HEADS`` nearest starts (of every route while
    K <= HEADS, which also reaches empty routes).  Tasks: all, route by route, or those of
    the local scope ``act`` (an :class:`Active`).  Returns ``(t, x)`` or ``(-1, -1)``.
    """
    R, n, L, rof, pos = st.R, st.n, st.L, st.rof, st.pos
    sc = snapshot(st, alpha)
    K = L.shape[0]
    bJ, bm, bt_ = st.obj[0], st.obj[1], st.obj[2]
    bt = NONE
    bx = NONE
    if act.count[0] < 0:
        for k in range(K):
            if _is_critical(L, st.obj[1], k) != critical:
                continue
            for p in range(1, n[k] + 1):
                bJ, bm, bt_, bt, bx = _relocate_from(D, st, nl, closed, sc, critical, R[k, p],
                                                     k, p, bJ, bm, bt_, bt, bx)
    else:
        for idx in range(act.count[0]):
            t = act.nodes[idx]
            k = rof[t]
            if t < K or _is_critical(L, st.obj[1], k) != critical:
                continue
            bJ, bm, bt_, bt, bx = _relocate_from(D, st, nl, closed, sc, critical, t, k,
                                                 pos[t], bJ, bm, bt_, bt, bx)
    return bt, bx


@hot_njit
def scan_swap(D, st, nl, closed, alpha, act):
    """Best improving swap of a task with one of its nearest neighbours in another route
    (tasks: all, or those of the local scope ``act``).

    Returns ``(ta, tb, xi, xj)`` or ``(-1, -1, -1, -1)``.
    """
    K = st.L.shape[0]
    M = D.shape[0]
    L, rof = st.L, st.rof
    sc = snapshot(st, alpha)
    bJ, bm, bt_ = st.obj[0], st.obj[1], st.obj[2]
    ba = NONE
    bb = NONE
    bxi = NONE
    bxj = NONE
    local = act.count[0] >= 0
    for idx in range(act.count[0] if local else M - K):
        ta = act.nodes[idx] if local else K + idx
        if ta < K:
            continue
        for h in range(nl.shape[1]):
            tb = nl[ta, h]
            if rof[tb] == rof[ta]:
                continue
            i, Li, xi, j, Lj, xj = swap_lengths(D, st, closed, ta, tb)
            J, m, tt = score(sc, L, st.cap, i, Li, j, Lj)
            if better(J, m, tt, bJ, bm, bt_):
                bJ, bm, bt_ = J, m, tt
                ba, bb, bxi, bxj = ta, tb, xi, xj
    return ba, bb, bxi, bxj


@hot_njit
def _two_opt_from(D, st, nl, closed, sc, k, p1, bJ, bm, bt_, bk, bp, bq):
    """:func:`scan_two_opt`'s candidates whose new edge starts at position p1 of route k,
    against the best so far; returns the new best ``(bJ, bm, bt_, bk, bp, bq)``."""
    R, n, pre, rpre, L, rof, pos = st.R, st.n, st.pre, st.rpre, st.L, st.rof, st.pos
    a = R[k, p1]
    for h in range(nl.shape[1]):
        c = nl[a, h]
        if rof[c] != k:
            continue
        for pattern in range(2):
            if pattern == 0:    # new edge a -> c: reverse p1+1 .. pos(c)
                if pos[c] <= p1 + 1:
                    continue
                p, q = p1 + 1, pos[c]
            else:               # new edge R[p1] -> c = R[q+1]: reverse p1 .. pos(c)-1
                if p1 < 1 or pos[c] < p1 + 2:
                    continue
                p, q = p1, pos[c] - 1
            Lk = two_opt_length(D, R, n, pre, rpre, L, closed, k, p, q)
            J, m, tt = score(sc, L, st.cap, k, Lk, NONE, 0.0)
            if better(J, m, tt, bJ, bm, bt_):
                bJ, bm, bt_ = J, m, tt
                bk, bp, bq = k, p, q
    return bJ, bm, bt_, bk, bp, bq


@hot_njit
def scan_two_opt(D, st, nl, closed, alpha, act):
    """Best improving intra-route 2-opt whose new edge joins nearest neighbours (its first
    node: any, route by route, or one of the local scope ``act``).

    Returns ``(k, p, q)`` or ``(-1, -1, -1)``.
    """
    sc = snapshot(st, alpha)
    K = st.L.shape[0]
    bJ, bm, bt_ = st.obj[0], st.obj[1], st.obj[2]
    bk = NONE
    bp = NONE
    bq = NONE
    if act.count[0] < 0:
        for k in range(K):
            for p1 in range(st.n[k]):
                bJ, bm, bt_, bk, bp, bq = _two_opt_from(D, st, nl, closed, sc, k, p1, bJ, bm,
                                                        bt_, bk, bp, bq)
    else:
        for idx in range(act.count[0]):
            a = act.nodes[idx]
            k = st.rof[a]
            if st.pos[a] < st.n[k]:
                bJ, bm, bt_, bk, bp, bq = _two_opt_from(D, st, nl, closed, sc, k, st.pos[a],
                                                        bJ, bm, bt_, bk, bp, bq)
    return bk, bp, bq


@hot_njit
def scan_cross(D, st, nl, closed, alpha, act):
    """Best improving tail swap whose new edge joins a node to a nearest neighbour task
    (the node: any, or one of the local scope ``act``).

    Returns ``(i, p, j, q)`` or ``(-1, -1, -1, -1)``.
    """
    R, n, pre, L, rof, pos = st.R, st.n, st.pre, st.L, st.rof, st.pos
    sc = snapshot(st, alpha)
    M = D.shape[0]
    bJ, bm, bt_ = st.obj[0], st.obj[1], st.obj[2]
    bi = NONE
    bp = NONE
    bj = NONE
    bq = NONE
    local = act.count[0] >= 0
    for idx in range(act.count[0] if local else M):
        a = act.nodes[idx] if local else idx
        i = rof[a]
        p = pos[a]
        for h in range(nl.shape[1]):
            b = nl[a, h]
            j = rof[b]
            if j == i:
                continue
            q = pos[b] - 1
            Li, Lj = cross_lengths(D, R, n, pre, closed, i, p, j, q)
            J, m, tt = score(sc, L, st.cap, i, Li, j, Lj)
            if better(J, m, tt, bJ, bm, bt_):
                bJ, bm, bt_ = J, m, tt
                bi, bp, bj, bq = i, p, j, q
    return bi, bp, bj, bq

@njit(cache=True)
def _boundary(rof, nl, t, other):
    """Whether task t has a nearest neighbour in route ``other``."""
    for h in range(nl.shape[1]):
        if rof[nl[t, h]] == other:
            return True
    return False


@njit(cache=True)
def kl_rebalance(D, st, nl, closed, alpha, depth, lock, saved, act):
    """Kernighan-Lin style boundary reallocation between a critical route and a neighbour.

    For a critical route i and each route j holding a neighbour of one of its tasks, a
    chain of up to ``depth`` single-task transfers between i and j is built: each step
    moves the unlocked boundary task whose transfer (at its cheapest position) gives the
    best J, even when J gets worse, then locks it.  The best prefix of the chain is kept if
    it strictly improves J, else both routes are restored.  Within a local scope ``act``
    only the pairs holding one of its nodes are tried.  Returns the pair ``(i, j)`` whose
    chain improved J, or ``(-1, -1)``.  ``lock`` is (M,) int scratch, ``saved`` (4, N + 2)
    int scratch.
    """
    K = st.L.shape[0]
    for i in range(K):
        if not _is_critical(st.L, st.obj[1], i) or st.n[i] == 0:
            continue
        for j in range(K):
            if j == i or not (_in_scope(st, act, i) or _in_scope(st, act, j)):
                continue
            adjacent = False
            for p in range(1, st.n[i] + 1):
                if _boundary(st.rof, nl, st.R[i, p], j):
                    adjacent = True
                    break
            if adjacent and _kl_chain(D, st, nl, closed, alpha, depth, i, j, lock, saved,
                                      act):
                return i, j
    return NONE, NONE


@hot_njit
def _in_scope(st, act, k):
    """Whether route k (its start or a task) is in the scope ``act`` (always when global)."""
    if act.count[0] < 0:
        return True
    for m in range(st.n[k] + 1):
        if act.mask[st.R[k, m]] == 1:
            return True
    return False


@hot_njit
def _save_rows(st, i, j, saved, row):
    saved[row, 0] = st.n[i]
    saved[row + 1, 0] = st.n[j]
    for m in range(1, st.n[i] + 1):
        saved[row, m] = st.R[i, m]
    for m in range(1, st.n[j] + 1):
        saved[row + 1, m] = st.R[j, m]


@hot_njit
def _restore_rows(D, st, closed, alpha, i, j, saved, row):
    st.n[i] = saved[row, 0]
    st.n[j] = saved[row + 1, 0]
    for m in range(1, st.n[i] + 1):
        st.R[i, m] = saved[row, m]
    for m in range(1, st.n[j] + 1):
        st.R[j, m] = saved[row + 1, m]
    rebuild(D, st, i, closed)
    rebuild(D, st, j, closed)
    refresh(st, alpha)


@njit(cache=True)
def _kl_chain(D, st, nl, closed, alpha, depth, i, j, lock, saved, act):
    start = st.obj.copy()
    best = st.obj.copy()
    moved = np.empty(depth, np.int64)
    n_moved = 0
    _save_rows(st, i, j, saved, np.int64(0))     # typed: see NONE
    improved = False
    for step in range(depth):
        cJ = _INF
        cm = _INF
        ct = _INF
        bt = NONE
        bx = NONE
        sc = snapshot(st, alpha)
        for side in range(2):
            r = i if side == 0 else j
            o = j if side == 0 else i
            for p in range(1, st.n[r] + 1):
                t = st.R[r, p]
                if lock[t] == 1 or not _boundary(st.rof, nl, t, o):
                    continue
                Lr = st.L[r] - removal_gain(D, st.R, st.n, r, p, closed)
                c, x = best_insertion(D, st.R, st.n, o, t, closed)
                J, m, tt = score(sc, st.L, st.cap, r, Lr, o, st.L[o] + c)
                if bt < 0 or better(J, m, tt, cJ, cm, ct):
                    cJ, cm, ct = J, m, tt
                    bt = t
                    bx = x
        if bt < 0:
            break
        relocate_apply(D, st, closed, alpha, bt, bx)
        lock[bt] = 1
        moved[n_moved] = bt
        n_moved += 1
        if better(st.obj[0], st.obj[1], st.obj[2], best[0], best[1], best[2]):
            best[:] = st.obj
            _save_rows(st, i, j, saved, np.int64(2))
            improved = True
    for side in range(2):
        r = i if side == 0 else j
        for p in range(1, st.n[r] + 1):
            lock[st.R[r, p]] = 0
    _restore_rows(D, st, closed, alpha, i, j, saved, 2 if improved else 0)
    if improved:
        for m in range(n_moved):    # where the kept prefix put them (or back home)
            activate_around(st, act, moved[m], closed)
    return improved and better(st.obj[0], st.obj[1], st.obj[2], start[0], start[1], start[2])


# --------------------------------------------------------------------------------------
# The improvement loop of Algorithm 1
# --------------------------------------------------------------------------------------

@njit(cache=True)
def descent(D, st, nl, closed, alpha, max_sweeps, kl_depth, counts, act, max_moves):
    """Sweeps of the five neighbourhoods in cyclic order until a sweep finds nothing.

    Each neighbourhood applies its best improving move until it has none left; a move is
    accepted only on a strict lexicographic decrease of (J, makespan, total).  ``counts``
    (5,) accumulates the applied moves per family.  ``act`` (an :class:`Active`): the
    whole plan (:func:`everywhere`, the paper's descent), or a local scope, which every
    applied move extends by the nodes it touched and their route neighbours.  Stops after
    ``max_moves`` applied moves (-1: none), so that a caller may watch a clock.  Returns
    ``(sweeps, converged)``: whether the last sweep found nothing.
    """
    N = D.shape[0] - st.L.shape[0]
    applied = 0
    buf = np.empty(N + 2, np.int64)
    lock = np.zeros(D.shape[0], np.int64)
    saved = np.empty((4, N + 2), np.int64)
    sweeps = 0
    for _ in range(max_sweeps):
        sweeps += 1
        improved = False
        while True:     # relocate, critical routes first
            for critical in (True, False):
                t, x = scan_relocate(D, st, nl, closed, alpha, critical, act)
                if t >= 0:
                    break
            if t < 0:
                break
            activate_around(st, act, t, closed)
            relocate_apply(D, st, closed, alpha, t, x)
            activate_around(st, act, t, closed)
            counts[0] += 1
            improved = True
            applied += 1
            if applied == max_moves:
                return sweeps, False
        while True:
            ta, tb, xi, xj = scan_swap(D, st, nl, closed, alpha, act)
            if ta < 0:
                break
            activate_around(st, act, ta, closed)
            activate_around(st, act, tb, closed)
            swap_apply(D, st, closed, alpha, ta, tb, xi, xj)
            activate_around(st, act, ta, closed)
            activate_around(st, act, tb, closed)
            counts[1] += 1
            improved = True
            applied += 1
            if applied == max_moves:
                return sweeps, False
        while True:
            k, p, q = scan_two_opt(D, st, nl, closed, alpha, act)
            if k < 0:
                break
            u, v = st.R[k, p], st.R[k, q]
            activate_around(st, act, u, closed)
            activate_around(st, act, v, closed)
            two_opt_apply(D, st, closed, alpha, k, p, q)
            activate_around(st, act, u, closed)
            activate_around(st, act, v, closed)
            counts[2] += 1
            improved = True
            applied += 1
            if applied == max_moves:
                return sweeps, False
        while True:
            i, p, j, q = scan_cross(D, st, nl, closed, alpha, act)
            if i < 0:
                break
            u, v = st.R[i, p], st.R[j, q]
            activate_around(st, act, u, closed)
            activate_around(st, act, v, closed)
            cross_apply(D, st, closed, alpha, i, p, j, q, buf)
            activate_around(st, act, u, closed)
            activate_around(st, act, v, closed)
            counts[3] += 1
            improved = True
            applied += 1
            if applied == max_moves:
                return sweeps, False
        if kl_depth > 0:
            while True:
                i, j = kl_rebalance(D, st, nl, closed, alpha, kl_depth, lock, saved, act)
                if i < 0:
                    break
                counts[4] += 1
                improved = True
                applied += 1
                if applied == max_moves:
                    return sweeps, False
        if not improved:
            return sweeps, True
    return sweeps, False


# --------------------------------------------------------------------------------------
# Single-route building blocks (Stage B of the paper, reused by other planners)
# --------------------------------------------------------------------------------------

@njit(cache=True)
def nn_order(D, nodes):
    """Reorder nodes[1:] greedily by nearest neighbour from nodes[0] (in place)."""
    m = nodes.shape[0]
    for i in range(1, m):
        cur = nodes[i - 1]
        bj = i
        for j in range(i + 1, m):
            if D[cur, nodes[j]] < D[cur, nodes[bj]]:
                bj = j
        tmp = nodes[i]
        nodes[i] = nodes[bj]
        nodes[bj] = tmp


@njit(cache=True)
def two_opt_nodes(D, nodes, closed):
    """Best-improvement 2-opt of the path nodes[0] -> nodes[1..] (nodes[0] fixed), in place.

    Open path: the end is free and never reconnected to the start; closed: the return leg
    to nodes[0] counts.  Segment reversal uses reverse prefix sums (asymmetric D).
    Returns the number of improving reversals.
    """
    m = nodes.shape[0] - 1
    pre = np.zeros(m + 1)
    rpre = np.zeros(m + 1)
    moves = 0
    while True:
        for i in range(1, m + 1):
            pre[i] = pre[i - 1] + D[nodes[i - 1], nodes[i]]
            rpre[i] = rpre[i - 1] + D[nodes[i], nodes[i - 1]]
        best = 0.0
        bp = NONE
        bq = NONE
        for p in range(1, m):
            a = nodes[p - 1]
            u = nodes[p]
            for q in range(p + 1, m + 1):
                v = nodes[q]
                if q < m:
                    y = nodes[q + 1]
                else:
                    y = nodes[0] if closed else -1
                delta = (D[a, v] + _dd(D, u, y) - D[a, u] - _dd(D, v, y)
                         + rpre[q] - rpre[p] - pre[q] + pre[p])
                if delta < best:
                    best = delta
                    bp = p
                    bq = q
        if bp < 0 or best > -_EPS * max(1.0, pre[m]):
            return moves
        moves += 1
        while bp < bq:
            tmp = nodes[bp]
            nodes[bp] = nodes[bq]
            nodes[bq] = tmp
            bp += 1
            bq -= 1


def _path(start: int, route: Sequence[int]) -> np.ndarray:
    return np.asarray([start, *route], dtype=np.int64)


def nearest_neighbour_order(dist: np.ndarray, start: int, tasks: Sequence[int]) -> list[int]:
    """Order ``tasks`` by the nearest-neighbour rule from ``start`` (Stage B of the paper).

    Ties go to the task listed first, so the result is deterministic.
    """
    nodes = _path(start, tasks)
    nn_order(np.ascontiguousarray(dist, dtype=np.float64), nodes)
    return [int(v) for v in nodes[1:]]


def two_opt_path(dist: np.ndarray, start: int, route: Sequence[int],
                 closed: bool = False) -> list[int]:
    """Improve a route by best-improvement 2-opt until no reversal shortens it.

    Parameters
    ----------
    dist : ndarray (M, M)
        Distance matrix, may be asymmetric.
    start : int
        The start node (fixed first).
    route : sequence of int
        Task nodes in visiting order.
    closed : bool
        False (the paper's *open-path* 2-opt): the route ends at its last task and the
        end is never reconnected; True: the return leg to ``start`` counts.

    Returns
    -------
    list of int
        The improved order (never longer than ``route``).
    """
    nodes = _path(start, route)
    D = np.ascontiguousarray(dist, dtype=np.float64)
    if D[start, start] != 0.0 and closed:
        D = D.copy()
        np.fill_diagonal(D, 0.0)
    two_opt_nodes(D, nodes, closed)
    return [int(v) for v in nodes[1:]]


def cheapest_insertion(dist: np.ndarray, start: int, route: Sequence[int], task: int,
                       closed: bool = False) -> tuple[int, float]:
    """Cheapest place to insert ``task`` into a route.

    Returns
    -------
    (index, added_length)
        ``route.insert(index, task)`` is the cheapest insertion; it adds ``added_length``
        (the return leg included when ``closed``).  Ties go to the earliest index.
    """
    x = _path(start, route)
    y = np.append(x[1:], start)
    cost = dist[x, task] + dist[task, y] - np.where(x == y, 0.0, dist[x, y])
    if not closed:      # the open end: flying on to the task adds only that leg
        cost[-1] = dist[x[-1], task]
    best_i = int(np.argmin(cost))
    return best_i, float(cost[best_i])


def neighbour_lists(dist: np.ndarray, n_vehicles: int, size: int) -> np.ndarray:
    """For every node, the ``size`` nearest *tasks* by D[a, b] + D[b, a] (never itself).

    Starts are left out of the lists on purpose: K depot copies at one place would fill
    them; moves reach route heads explicitly instead.  Returns (M, size) int64.
    """
    M = dist.shape[0]
    K = n_vehicles
    size = max(0, min(size, M - K - 1))
    sym = dist[:, K:] + dist[K:, :].T
    sym[np.arange(K, M), np.arange(M - K)] = np.inf
    if size == 0:
        return np.zeros((M, 0), np.int64)
    part = np.argpartition(sym, size - 1, axis=1)[:, :size]
    order = np.take_along_axis(sym, part, axis=1).argsort(axis=1, kind="stable")
    return (np.take_along_axis(part, order, axis=1) + K).astype(np.int64)


def nearest_starts(dist: np.ndarray, n_vehicles: int, size: int) -> np.ndarray:
    """For every node, the ``size`` starts nearest to it by D[k, v] + D[v, k] (ties by
    index); every start, in index order, when there are no more than ``size``.
    Returns (M, min(size, K)) int64."""
    K = n_vehicles
    M = dist.shape[0]
    if K <= size:
        return np.tile(np.arange(K, dtype=np.int64), (M, 1))
    sym = dist[:K, :].T + dist[:, :K]
    return np.argsort(sym, axis=1, kind="stable")[:, :size].astype(np.int64)


def zero_diagonal(dist: np.ndarray) -> np.ndarray:
    """A C-contiguous float64 copy of ``dist`` with a zero diagonal (a node to itself)."""
    D = np.array(dist, dtype=np.float64, order="C", copy=True)
    np.fill_diagonal(D, 0.0)
    return D


def make_state(dist: np.ndarray, n_vehicles: int, routes: Sequence[Sequence[int]],
               alpha: float, closed: bool, caps: Sequence[float] | None = None
               ) -> tuple[np.ndarray, RouteState]:
    """Compiled state of ``routes``, with route length limits ``caps`` (one per vehicle,
    ``inf`` for none; None: no limits); returns ``(D, state)`` where D has a zero
    diagonal."""
    D = zero_diagonal(dist)
    M = D.shape[0]
    K = n_vehicles
    N = M - K
    st = RouteState(
        R=np.zeros((K, N + 2), np.int64), n=np.zeros(K, np.int64),
        pre=np.zeros((K, N + 2)), rpre=np.zeros((K, N + 2)), L=np.zeros(K),
        rof=np.zeros(M, np.int64), pos=np.zeros(M, np.int64), ver=np.zeros(K, np.int64),
        changed=np.ones(K, np.bool_), obj=np.zeros(4), topi=np.full(3, -1, np.int64),
        topv=np.zeros(3),
        insc=np.zeros((M, K, 3)), insx=np.full((M, K, 3), -1, np.int64),
        insv=np.full((M, K), -1, np.int64), heads=nearest_starts(D, K, HEADS),
        cap=np.full(K, np.inf) if caps is None else np.array(caps, dtype=np.float64))
    load_routes(D, st, routes, alpha, closed)
    return D, st


def load_routes(D: np.ndarray, st: RouteState, routes: Sequence[Sequence[int]],
                alpha: float, closed: bool) -> None:
    """Overwrite the state with ``routes`` (list of K task lists)."""
    K = st.L.shape[0]
    for k in range(K):
        st.R[k, 0] = k
        st.rof[k] = k
        st.pos[k] = 0
        r = routes[k]
        st.n[k] = len(r)
        st.R[k, 1:len(r) + 1] = r
        rebuild(D, st, k, closed)
    refresh(st, alpha)


def state_routes(st: RouteState) -> list[list[int]]:
    """The routes held by the state, as K lists of task nodes."""
    return [[int(v) for v in st.R[k, 1:st.n[k] + 1]] for k in range(st.L.shape[0])]
