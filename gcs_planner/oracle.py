"""The distance oracle D: shortest 3D paths between all vehicle starts and tasks.

The paper (Section III) computes ``D(., .)`` with A* over the terrain-aware configuration
space.  A*'s heuristic only pays off for one pair at a time; here every point needs its
distance to every other one, so each point runs one Dijkstra search (Dijkstra 1959; exact,
with an O(1) bucket queue, see :func:`_search`) over the move graph that stops as soon as
all of its targets are settled.  Because the graph is symmetric, a search only targets the
points after its own in the search order (:func:`search_order`), and the path ``j -> i`` is
the path ``i -> j`` reversed: each pair is searched once and the last searches stop early.
The searches are compiled with numba, release the GIL and run on a thread per core.

Each exact point snaps to the cell that contains it; ``D[i, j]`` is the 3D leg from point
``i`` to its cell centre, plus the grid path between the centres, plus the leg from the last
centre to point ``j``.  It is exactly the length of the polyline :meth:`DistanceOracle.path`
returns, so what the stitcher flies is what the planner optimised.

**Grids too large for every pair** (a whole one-arc-second tile, 13 M cells, with hundreds of
points: the exact oracle's M searches each cover most of it) get a :class:`CoarseOracle`
(issue 18): the same searches on blocks of cells give an estimate of D for the planner, and
only the legs the plan flies get exact fine-grid paths, by A* (Hart, Nilsson and Raphael
1968) with a consistent 3D lower bound (:func:`_astar`); J is then recomputed on them.
``compute_oracle(method="auto")`` picks by the work (:func:`pick_method`); both oracles keep
one protocol (``dist``, ``path``, ``reach_m``, ``make_exact``, ``exact``).  Their searches can
run on a Dask cluster (``scheduler``), bit for bit as locally.

Results are cached on disk (``$GCS_PLANNER_CACHE``, default ``~/.cache/gcs-planner``) under a
digest of the configuration space and the points, so re-planning the same mission is a load.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import math
import os
import sys
import threading
import zipfile
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from .atomic import write_bytes_atomic
from .errors import PlanningError
from .progress import Progress
from .space import ConfigSpace, build_space
from .terrain import Terrain

_CACHE_VERSION = "oracle-v2"  # v2: heights between centres are the source surface
CACHE_LIMIT_BYTES = 2 << 30  # oldest-used oracles are dropped beyond this


@njit(cache=True, nogil=True)
def _search(move_mask, step, horizontal_sq, altitude, width, n_buckets, max_entries, source,
            targets, keep_paths=True):  # pragma: no cover (compiled)
    """Dijkstra from ``source`` until every node of ``targets`` is settled.

    The graph is implicit, as :attr:`ConfigSpace.move_mask` (allowed moves per node) with
    :attr:`ConfigSpace.move_steps` and the flight altitudes; an edge costs
    ``sqrt(horizontal_sq[k] + dz^2)``, the same expression (bit for bit) as the CSR
    :attr:`ConfigSpace.graph`.  A few bytes per node instead of a CSR's ~100 keep the search
    in cache.

    The priority queue is a ring of buckets of ``width`` metres (Dial 1969), with ``width``
    no larger than the lightest edge.  Then every node in the lowest non-empty bucket
    already has its final distance: any other path to it leaves through a node at least as
    far and adds an edge of at least ``width`` (the Delta-stepping argument of Meyer and
    Sanders 2003 with Delta = the minimum weight, where no bucket is ever re-relaxed).  The
    search is exact, and push and pop are O(1) instead of a heap's O(log V).  A node whose
    distance drops is pushed again; its stale entries are skipped once it is settled.
    ``n_buckets`` must exceed ``max(edge) / width + 1`` so the ring never wraps onto live
    entries, and be a power of two (a mask instead of a modulo on every push).

    Returns the distance to each target (inf if unreachable), the node sequences
    ``source .. target`` concatenated, and their offsets (an empty run if unreachable; every
    run empty without ``keep_paths``).
    """
    n = move_mask.size
    n_moves = step.size
    dist = np.full(n, np.inf)
    pred = np.empty(n, dtype=np.int32)
    settled = np.zeros(n, dtype=np.bool_)
    wanted = np.zeros(n, dtype=np.int32)
    for t in targets:
        wanted[t] += 1
    remaining = targets.size
    # Bucket b is a singly linked list of entries.  Each edge is relaxed at most once (from
    # its settled tail), so max_entries = number of edges + 1 suffices; the entry arrays
    # start small and double as needed (a search that stops early touches a few cells, and
    # a whole-grid allocation per search was most of the memory and page faults).
    head = np.full(n_buckets, -1, dtype=np.int32)
    ring = n_buckets - 1
    inv_width = 1.0 / width
    capacity = min(max_entries, 1 << 16)
    entry_node = np.empty(capacity, dtype=np.int32)
    entry_next = np.empty(capacity, dtype=np.int32)
    dist[source] = 0.0
    pred[source] = -1
    entry_node[0] = source
    entry_next[0] = -1
    head[0] = 0
    used = 1
    queued = 1
    k = 0
    while queued > 0 and remaining > 0:
        e = head[k & ring]
        head[k & ring] = -1
        while e != -1 and remaining > 0:
            u = entry_node[e]
            e = entry_next[e]
            queued -= 1
            if settled[u]:
                continue
            settled[u] = True
            remaining -= wanted[u]
            du = dist[u]
            zu = altitude[u]
            moves_u = move_mask[u]
            # Room for this node's pushes, made here and not per push: swapping the arrays
            # inside the relaxation loop made the whole search 2.2x slower.
            if used + n_moves > capacity and capacity < max_entries:
                capacity = min(2 * capacity, max_entries)
                grown_node = np.empty(capacity, dtype=np.int32)
                grown_next = np.empty(capacity, dtype=np.int32)
                grown_node[:used] = entry_node[:used]
                grown_next[:used] = entry_next[:used]
                entry_node, entry_next = grown_node, grown_next
            for a in range(n_moves):
                if not (moves_u >> a) & 1:
                    continue
                v = u + step[a]
                dz = altitude[v] - zu
                nd = du + np.sqrt(horizontal_sq[a] + dz * dz)
                if nd < dist[v]:
                    dist[v] = nd
                    pred[v] = u
                    b = int(nd * inv_width) & ring
                    entry_node[used] = v
                    entry_next[used] = head[b]
                    head[b] = used
                    used += 1
                    queued += 1
        k += 1

    out_dist = np.full(targets.size, np.inf)
    offsets = np.zeros(targets.size + 1, dtype=np.int64)
    for i in range(targets.size):
        t = targets[i]
        length = 0
        if settled[t]:
            out_dist[i] = dist[t]
            v = t
            while keep_paths and v != -1:
                length += 1
                v = pred[v]
        offsets[i + 1] = offsets[i] + length
    nodes = np.empty(offsets[-1], dtype=np.int32)
    for i in range(targets.size):
        v = targets[i]
        for p in range(offsets[i + 1] - 1, offsets[i] - 1, -1):
            nodes[p] = v
            v = pred[v]
    return out_dist, nodes, offsets


def pair_index(i: int, j: int, m: int) -> int:
    """Position of the unordered pair ``i < j`` in row-major upper-triangle order."""
    return i * m - i * (i + 1) // 2 + (j - i - 1)


@dataclass(eq=False)
class _Oracle:
    """What every oracle holds: the points, D, and where the points sit on the grid.

    Attributes
    ----------
    names : list of str
        One per point: the K starts, then the N tasks (used in error messages).
    points_xy : ndarray (M, 2)
        Exact positions, metres in the terrain's CRS.
    dist : ndarray (M, M)
        Symmetric, 0 on the diagonal: the length in metres of :meth:`path` ``(i, j)`` for
        every exact pair.
    space : ConfigSpace
    cells : ndarray (M,) of int64
        Graph node (cell) each point snaps to.
    points_z_m : ndarray (M,)
        Flight altitude AMSL at each exact point (:meth:`ConfigSpace.point_altitude_m`).
    legs_m : ndarray (M,)
        3D length from each exact point to its cell centre, part of every exact ``dist``.
    """

    names: list[str]
    points_xy: np.ndarray
    dist: np.ndarray
    space: ConfigSpace
    cells: np.ndarray
    points_z_m: np.ndarray
    legs_m: np.ndarray

    def cell_path(self, i: int, j: int) -> np.ndarray:
        """Graph nodes from point ``i``'s cell to point ``j``'s cell, both included."""
        raise NotImplementedError

    def path(self, i: int, j: int) -> np.ndarray:
        """The flown 3D polyline from point ``i`` to point ``j``.

        Returns
        -------
        ndarray (P, 3)
            x, y (metres) and z (flight altitude AMSL).  The first and last rows are the
            exact points at ``h(point) + H_safety``, the rows between them the centres of the
            cells of the grid path at their flight altitude.  Its 3D length is ``dist[i, j]``.
            For ``i == j`` a single row.
        """
        ends = np.array([i, j])
        exact = np.column_stack([self.points_xy[ends], self.points_z_m[ends]])
        if i == j:
            return exact[:1]
        row, col = self.space.cell_of(self.cell_path(i, j))
        x, y = self.space.terrain.xy(row, col)
        centres = np.column_stack([x, y, self.space.altitude_m[row, col]])
        return np.vstack([exact[:1], centres, exact[1:]])


@dataclass(eq=False)
class DistanceOracle(_Oracle):
    """All-pairs exact shortest 3D paths between the vehicle starts and the tasks.

    Attributes (besides those of every oracle: names, points_xy, dist, space, cells,
    points_z_m, legs_m)
    ----------
    dist : ndarray (M, M)
        The exact shortest path on the move graph of the configuration space, every pair.
    rank : ndarray (M,) of int64
        Position of each point in the search order: the path of a pair is stored as found
        by the search from its lower-ranked point.
    from_cache : bool
        Whether ``dist`` and the paths were loaded from the disk cache.
    """

    rank: np.ndarray
    pair_nodes: np.ndarray = field(repr=False)    # node paths of rank pairs a < b, joined
    pair_offsets: np.ndarray = field(repr=False)  # (M (M - 1) / 2 + 1,) into pair_nodes
    from_cache: bool = False
    exact = True  # every entry of dist is an exact shortest path

    def make_exact(self, pairs: Sequence[tuple[int, int]], *, progress: bool | None = None,
                   workers: int | None = None) -> None:
        """Nothing to do: every pair is exact (the protocol of :class:`CoarseOracle`)."""

    def make_paths(self, pairs: Sequence[tuple[int, int]], *, within: float,
                   progress: bool | None = None, workers: int | None = None) -> None:
        """Nothing to do: every path is there (the protocol of :class:`CoarseOracle`)."""

    def __repr__(self) -> str:
        src = ", from the cache" if self.from_cache else ""
        return f"DistanceOracle({len(self.names)} points on {self.space!r}{src})"

    def reach_m(self, among: Sequence[int] | None = None) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) that any path as short as a computed one stays within.

        Every move costs at least its horizontal length, so a path from cell centre ``a`` to
        ``b`` through a point ``p`` is at least ``|a - p| + |p - b|`` long: paths of length
        ``d`` lie in the ellipse with foci ``a``, ``b`` and that sum ``d``.  The union of the
        pairs' ellipses is where a shorter path than a computed one could go; a grid that
        holds that area gives the same distances as any larger grid.  ``among``: only the
        pairs of these points (a re-plan flies between a few of an extended oracle's points).
        """
        grid = self.dist - self.legs_m[:, None] - self.legs_m[None, :]
        if among is None:
            return reach_bounds(self.space, self.cells, grid)
        sel = np.asarray(among, dtype=np.int64)
        return reach_bounds(self.space, self.cells[sel], grid[np.ix_(sel, sel)])

    def cell_path(self, i: int, j: int) -> np.ndarray:
        """Graph nodes from point ``i``'s cell to point ``j``'s cell, both included."""
        if i == j:
            return self.cells[i:i + 1].astype(np.int32)
        a, b = int(self.rank[i]), int(self.rank[j])
        k = pair_index(min(a, b), max(a, b), len(self.names))
        nodes = self.pair_nodes[self.pair_offsets[k]:self.pair_offsets[k + 1]]
        return nodes if a < b else nodes[::-1]



def reach_bounds(space: ConfigSpace, cells: np.ndarray,
                 grid_dist: np.ndarray) -> tuple[float, float, float, float]:
    """Bounding box of the ellipses of :meth:`DistanceOracle.reach_m` for the pairs of
    ``cells`` at the centre-to-centre distances ``grid_dist`` (M x M, upper triangle read;
    the diagonal and non-finite entries are skipped)."""
    x, y = space.terrain.xy(*space.cell_of(cells))
    i, j = np.triu_indices(len(cells), 1)
    d = grid_dist[i, j]
    keep = np.isfinite(d)
    i, j, d = i[keep], j[keep], d[keep]
    if d.size == 0:
        return float(x.min()), float(y.min()), float(x.max()), float(y.max())
    dx, dy = x[j] - x[i], y[j] - y[i]
    a2 = 0.25 * d * d  # squared semi-major axis; half-widths sqrt(a^2 - (d_other / 2)^2)
    hx = np.sqrt(np.maximum(a2 - 0.25 * dy * dy, 0.0))
    hy = np.sqrt(np.maximum(a2 - 0.25 * dx * dx, 0.0))
    cx, cy = 0.5 * (x[i] + x[j]), 0.5 * (y[i] + y[j])
    return (float((cx - hx).min()), float((cy - hy).min()), float((cx + hx).max()),
            float((cy + hy).max()))


def cache_dir() -> Path:
    """Where oracles are cached: ``$GCS_PLANNER_CACHE`` or ``~/.cache/gcs-planner``."""
    env = os.environ.get("GCS_PLANNER_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "gcs-planner"


def _cache_key(space: ConfigSpace, points_xy: np.ndarray, kind: str = "") -> str:
    h = hashlib.blake2b(digest_size=20)
    h.update((_CACHE_VERSION + kind).encode())
    h.update(space.fingerprint.encode())
    h.update(np.ascontiguousarray(points_xy, dtype=np.float64).tobytes())
    return h.hexdigest()


def _snap(space: ConfigSpace, points_xy: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Cell of each point; PlanningError naming every point that sits on a blocked cell."""
    problems = []
    lat, lon = space.terrain.to_latlon(points_xy[:, 0], points_xy[:, 1])
    for (x, y), name, la, lo in zip(points_xy, names, lat, lon):
        why = space.why_blocked(float(x), float(y))
        if why is not None:
            problems.append(f"{name} at lat {la:.5f}, lon {lo:.5f} is {why}")
    if problems:
        more = f"; and {len(problems) - 5} more" if len(problems) > 5 else ""
        raise PlanningError("; ".join(problems[:5]) + more
                            + ": move it onto flyable ground or relax the constraints")
    row, col = space.terrain.rowcol(points_xy[:, 0], points_xy[:, 1])
    return space.node(row, col)


class UnreachableError(PlanningError):
    """Points that no path of the configuration space joins (the message names them)."""


def _unreachable(space: ConfigSpace, cells: np.ndarray, names: Sequence[str],
                 labels: np.ndarray | None = None) -> PlanningError:
    """The error naming the points cut off from the main group of points (``labels``:
    :func:`_components`, computed when not given)."""
    if labels is None:
        labels = _components(space)
    point_labels = labels[cells]
    assert not (point_labels == point_labels[0]).all(), "a search missed a connected target"
    values, counts = np.unique(point_labels, return_counts=True)
    # The main group is the biggest one, ties going to the first point's.
    best = counts.max()
    main = point_labels[0] if counts[values == point_labels[0]][0] == best else \
        values[counts == best][0]
    anchor = names[int(np.flatnonzero(point_labels == main)[0])]
    cut = [names[k] for k in np.flatnonzero(point_labels != main)]
    listed = ", ".join(cut[:5]) + (f" and {len(cut) - 5} more" if len(cut) > 5 else "")
    verb = "is" if len(cut) == 1 else "are"
    return UnreachableError(f"{listed} {verb} unreachable from {anchor}: enclosed by no-fly zones "
                         "/ ceiling / nodata; move it or relax the constraints")


def _load(path: Path, points_xy: np.ndarray,
          keys: Sequence[str] = ("dist", "cells", "rank", "pair_nodes", "pair_offsets"),
          ) -> dict[str, np.ndarray] | None:
    """A cached oracle's arrays, or None when missing, damaged or for other points."""
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in (*keys, "points_xy")}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # recompute and overwrite
    if arrays["points_xy"].shape != points_xy.shape or \
            not np.array_equal(arrays["points_xy"], points_xy):
        return None
    with contextlib.suppress(OSError):  # mark it recently used (see _store)
        os.utime(path)
    return arrays


def _store(path: Path, **arrays: np.ndarray) -> None:
    """Write one oracle atomically, then drop the least recently used beyond the limit."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, buf.getvalue())
        files = sorted(path.parent.glob("oracle-*.npz"), key=lambda f: f.stat().st_mtime,
                       reverse=True)
        total = 0
        for f in files:
            total += f.stat().st_size
            if total > CACHE_LIMIT_BYTES and f != path:
                f.unlink(missing_ok=True)
    except OSError as exc:  # a read-only or full cache must not stop a plan
        print(f"gcs-planner: could not write oracle cache {path}: {exc}", file=sys.stderr)


def _workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def compute_oracle(space: ConfigSpace, points_xy: np.ndarray, names: Sequence[str], *,
                   cache: bool = True, progress: bool | None = None,
                   workers: int | None = None, method: str = "auto",
                   factor: int | None = None, scheduler: Any = None,
                   ) -> DistanceOracle | CoarseOracle:
    """Shortest paths between every pair of points (vehicle starts, then tasks).

    Parameters
    ----------
    space : ConfigSpace
        The configuration space to fly in.
    points_xy : ndarray (M, 2)
        x, y metres of the K starts then the N tasks.
    names : sequence of str
        One per point, as it should read in an error: ``'vehicle uav1 start'``,
        ``'task t07'``.
    cache : bool
        Load from / store to the disk cache (:func:`cache_dir`).
    progress : bool, optional
        Force the stderr progress bar on or off; default: a bar with an ETA when stderr is
        a terminal, else a line every 10 % (a log).
    workers : int, optional
        Search threads; default one per available core.
    method : {"auto", "exact", "coarse"}
        ``exact``: every pair's exact shortest path (:class:`DistanceOracle`); ``coarse``:
        estimates from a coarse grid, exact paths for the pairs flown
        (:class:`CoarseOracle`); ``auto`` (default): exact while it is cheap
        (:func:`pick_method`), else coarse.
    factor : int, optional
        Cells per block side of the coarse grid (default :func:`pick_method`'s).
    scheduler : str or distributed.Client, optional
        Run the searches on this Dask cluster (the space sent once per worker); D is bit for
        bit that of a local run.  The A* legs of a coarse oracle stay local (a few hundred
        small searches: the whole fine grid would cost more to send than to search).

    Returns
    -------
    DistanceOracle or CoarseOracle
        The same protocol: ``dist``, ``path(i, j)``, ``reach_m()``, ``make_exact(pairs)``
        and ``exact`` (False while ``dist`` holds estimates).

    Raises
    ------
    PlanningError
        A point outside the DEM, on nodata, in a no-fly zone or above the ceiling, or a
        point no path connects to the others; the message names it and says why.

    Notes
    -----
    M - 1 single-source Dijkstra searches (each targets the points after it in
    :func:`search_order`) with a bucket queue, each stopped once its targets are settled:
    O(M (E + L / w)) for the longest distance L and the lightest move w, in the worst case.
    """
    points_xy = np.ascontiguousarray(points_xy, dtype=np.float64).reshape(-1, 2)
    names = list(names)
    if len(names) != len(points_xy) or not names:
        raise ValueError(f"{len(names)} names for {len(points_xy)} points")
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
    m = len(points_xy)
    cells = _snap(space, points_xy, names)
    points_z, legs = _ends(space, points_xy, cells)
    if method != "exact":
        chosen, auto_factor = pick_method(space, m)
        if method == "coarse" or chosen == "coarse" or factor is not None:
            return _coarse_oracle(space, points_xy, names, cells, points_z, legs,
                                  factor or auto_factor, cache, progress, workers, scheduler)

    cache_path = cache_dir() / f"oracle-{_cache_key(space, points_xy)}.npz" if cache else None
    if cache_path is not None:
        hit = _load(cache_path, points_xy)
        if hit is not None:
            return DistanceOracle(names=names, points_xy=points_xy, space=space,
                                  points_z_m=points_z, legs_m=legs, from_cache=True,
                                  **{k: v for k, v in hit.items() if k != "points_xy"})

    order = search_order(points_xy)
    rank = np.argsort(order)
    ranked_cells = cells[order]
    grid_dist = np.zeros((m, m))  # in rank order, upper triangle
    pieces: list[np.ndarray] = [np.empty(0, dtype=np.int32)] * m
    lengths: list[np.ndarray] = [np.empty(0, dtype=np.int64)] * m
    # Submitted longest first, which also balances the threads.
    jobs = [(int(ranked_cells[q]), ranked_cells[q + 1:]) for q in range(m - 1)]
    for q, (d, nodes, offsets) in _searches(space, jobs, progress, workers,
                                            scheduler=scheduler):
        grid_dist[q, q + 1:] = d
        pieces[q] = nodes
        lengths[q] = np.diff(offsets)
    if not np.isfinite(np.triu(grid_dist, 1)).all():
        raise _unreachable(space, cells, names)
    ranked_legs = legs[order]
    dist = np.triu(grid_dist + ranked_legs[:, None] + ranked_legs[None, :], 1)
    dist += dist.T  # exactly symmetric, 0 on the diagonal
    dist = dist[np.ix_(rank, rank)]
    pair_nodes = np.concatenate(pieces)
    pair_offsets = np.zeros(m * (m - 1) // 2 + 1, dtype=np.int64)
    np.cumsum(np.concatenate(lengths), out=pair_offsets[1:])
    if cache_path is not None:
        _store(cache_path, dist=dist, cells=cells, rank=rank, pair_nodes=pair_nodes,
               pair_offsets=pair_offsets, points_xy=points_xy)
    return DistanceOracle(names=names, points_xy=points_xy, dist=dist, space=space, cells=cells,
                          points_z_m=points_z, legs_m=legs, rank=rank, pair_nodes=pair_nodes,
                          pair_offsets=pair_offsets)


def _searches(space: ConfigSpace, jobs: Sequence[tuple[int, np.ndarray]],
              progress: bool | None, workers: int | None, *, keep_paths: bool = True,
              label: str = "oracle", scheduler: Any = None,
              ) -> Iterator[tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Run one :func:`_search` per ``(source cell, target cells)`` job on a thread pool, or
    on the Dask cluster of ``scheduler`` (an address or a ``distributed.Client``).

    Yields ``(job index, (dist, nodes, offsets))`` as the searches finish, with a progress
    bar of the jobs done.  On a cluster the space's arrays go to every worker once
    (broadcast), the jobs carry only their cells; the kernel is the same, so the results
    are bit for bit those of a local run.
    """
    move_mask = space.move_mask.ravel()
    step, horizontal_sq = space.move_steps
    altitude = space.altitude_m.ravel()
    # Every move is at least one cell long.  The bucket width is a hair under that so that
    # float rounding in d / width can never put two dependent nodes into one bucket.
    width = float(space.terrain.cell_m) * (1.0 - 1e-9)
    free_alt = altitude[~space.blocked.ravel()]
    rise = float(free_alt.max() - free_alt.min()) if free_alt.size else 0.0
    n_buckets = 1 << (int(np.sqrt(horizontal_sq.max() + rise * rise) / width) + 2).bit_length()
    max_entries = int(np.bitwise_count(move_mask).sum()) + 1
    kernel_args = (move_mask, step, horizontal_sq, altitude, width, n_buckets, max_entries)
    with Progress(len(jobs), label, enabled=progress, log_every=0.1) as bar:
        if scheduler is not None:
            yield from _dask_searches(space, kernel_args, jobs, keep_paths, scheduler, bar)
            return
        with ThreadPoolExecutor(max_workers=workers or _workers()) as pool:
            futures = {pool.submit(_search, *kernel_args, source, targets, keep_paths): q
                       for q, (source, targets) in enumerate(jobs)}
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
                bar.update(1)


def _search_job(kernel_args: tuple, source: int, targets: np.ndarray,
                keep_paths: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One :func:`_search` on a Dask worker (``kernel_args``: the broadcast space)."""
    return _search(*kernel_args, source, targets, keep_paths)


def _dask_searches(space: ConfigSpace, kernel_args: tuple,
                   jobs: Sequence[tuple[int, np.ndarray]], keep_paths: bool, scheduler: Any,
                   bar: Progress) -> Iterator[tuple[int, tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """The jobs of :func:`_searches` on a Dask cluster."""
    from distributed import Client
    from distributed import as_completed as completed

    from .cluster import connect

    client = connect(scheduler)
    try:
        # The space goes to every worker once, under a key of its own; the jobs name it.
        key = f"gcs-planner-space-{space.fingerprint}"
        arrays = client.scatter({key: kernel_args}, broadcast=True, hash=False)[key]
        futures = {client.submit(_search_job, arrays, source, targets, keep_paths, pure=False): q
                   for q, (source, targets) in enumerate(jobs)}
        for fut in completed(futures):
            yield futures[fut], fut.result()
            bar.update(1)
    finally:
        if not isinstance(scheduler, Client):
            client.close()


def extend_oracle(base: DistanceOracle | CoarseOracle, points_xy: np.ndarray,
                  names: Sequence[str], *, progress: bool | None = None,
                  workers: int | None = None) -> DistanceOracle | CoarseOracle:
    """The oracle of ``base``'s points followed by new points, searching only from the new.

    A re-plan in flight needs distances from where the vehicles are now (anywhere, not grid
    points) and to tasks added since; the pairs of ``base`` (from the disk cache, typically)
    are reused as they are, and one search runs from each new point to every base point and
    every later new point.  The distances are those :func:`compute_oracle` gives for all the
    points together (exact shortest paths; a pair searched from its other end may differ in
    the last float bit, or take another path of the same length), in ``Q`` searches instead
    of ``M + Q - 1``.

    Parameters
    ----------
    base : DistanceOracle
        Its points keep their indices 0..M-1.
    points_xy : ndarray (Q, 2)
        The new points, metres in the terrain's CRS; they become M..M+Q-1.
    names : sequence of str
        One per new point, as it should read in an error (``'uav1 position'``).
    progress, workers
        As :func:`compute_oracle`.

    Returns
    -------
    DistanceOracle or CoarseOracle
        Not cached (``from_cache`` False): its new points change with every re-plan.  For a
        :class:`CoarseOracle` base, one coarse search per new point; the estimates are
        those of all the points together and the base's exact pairs stay exact.

    Raises
    ------
    PlanningError
        A new point that is blocked or that no path connects to the others.
    """
    points_xy = np.ascontiguousarray(points_xy, dtype=np.float64).reshape(-1, 2)
    names = list(names)
    if len(names) != len(points_xy):
        raise ValueError(f"{len(names)} names for {len(points_xy)} points")
    space, m, q_new = base.space, len(base.names), len(points_xy)
    if q_new == 0:
        return base
    if isinstance(base, CoarseOracle):
        return _extend_coarse(base, points_xy, names, progress, workers)
    cells = _snap(space, points_xy, names)
    points_z, legs = _ends(space, points_xy, cells)
    all_cells = np.concatenate([base.cells, cells])
    all_names = base.names + names
    # Base points keep their ranks; new points rank after them in the given order, so each
    # base pair keeps its stored orientation and a (base, new) pair is stored from the base
    # point: the reverse of the search from the new point.
    base_by_rank = np.argsort(base.rank)
    targets = all_cells[np.concatenate([base_by_rank, m + np.arange(q_new)])]
    jobs = [(int(cells[i]), targets[np.r_[0:m, m + i + 1:m + q_new]]) for i in range(q_new)]
    found = dict(_searches(space, jobs, progress, workers))
    if not all(np.isfinite(d).all() for d, _, _ in found.values()):
        raise _unreachable(space, all_cells, all_names)
    mm = m + q_new
    all_legs = np.concatenate([base.legs_m, legs])
    dist = np.zeros((mm, mm))
    dist[:m, :m] = base.dist
    for i, (d, _, _) in found.items():
        # d is in rank order of the targets: the base points by rank, then new points i+1..
        others = np.r_[0:m, m + i + 1:mm]
        grid = np.concatenate([d[:m][base.rank], d[m:]])  # base points back in index order
        dist[m + i, others] = grid + legs[i] + all_legs[others]
    upper = np.triu(dist[m:, m:], 1)
    dist[:m, m:] = dist[m:, :m].T
    dist[m:, m:] = upper + upper.T
    # Pair paths in the rank order of the extended oracle (pair_index with M + Q points).
    pieces: list[np.ndarray] = []
    lengths: list[np.ndarray] = []

    def path_of(i: int, k: int) -> np.ndarray:
        """Nodes of new point i's search to its k-th target."""
        _, nodes, offsets = found[i]
        return nodes[offsets[k]:offsets[k + 1]]

    for a in range(mm - 1):
        if a < m - 1:  # the base pairs (a, a+1..m-1) lie together in the base table
            k0, k1 = pair_index(a, a + 1, m), pair_index(a, m - 1, m) + 1
            pieces.append(base.pair_nodes[base.pair_offsets[k0]:base.pair_offsets[k1]])
            lengths.append(np.diff(base.pair_offsets[k0:k1 + 1]))
        if a < m:  # (base rank a, new i): the search from new point i, reversed
            news = [path_of(i, a)[::-1] for i in range(q_new)]
        else:      # (new a - m, later new points): its own search, as found
            i = a - m
            news = [path_of(i, k) for k in range(m, m + q_new - i - 1)]
        pieces += news
        lengths.append(np.array([n.size for n in news], dtype=np.int64))
    pair_offsets = np.zeros(mm * (mm - 1) // 2 + 1, dtype=np.int64)
    np.cumsum(np.concatenate(lengths), out=pair_offsets[1:])
    return DistanceOracle(
        names=all_names, points_xy=np.vstack([base.points_xy, points_xy]), dist=dist,
        space=space, cells=all_cells, points_z_m=np.concatenate([base.points_z_m, points_z]),
        legs_m=all_legs, rank=np.concatenate([base.rank, m + np.arange(q_new)]),
        pair_nodes=np.concatenate(pieces).astype(np.int32), pair_offsets=pair_offsets)


# -- the coarse oracle: estimated D on a coarse grid, exact paths for the legs flown ----------

#: ``auto`` computes the exact oracle while (points x free cells) stays under this: a few
#: seconds of searches; above it, the coarse oracle.
EXACT_WORK = 5e7
#: The coarse grid of ``auto`` has about this many cells, whatever the number of points (on
#: the 1-arc-second test tile: blocks of 10 x 10 cells, 280 m; the K = 8, N = 200 plan flew
#: the exact oracle's J to 0.01 % with blocks of 7, 8, 10 and 14, +0.2 % with 9, +1.8 % with
#: 12: the planner's local optimum moves, not the estimate's bias; docs/benchmarks.md).
COARSE_CELLS = 1.5e5
METHODS = ("auto", "exact", "coarse")


@njit(cache=True, nogil=True)
def _heap_push(keys, nodes, size, key, node):  # pragma: no cover (compiled)
    """Push onto the binary min-heap ``keys``/``nodes`` of ``size`` entries (grown x2 when
    full); returns the (possibly new) arrays and the size."""
    if size == keys.size:
        grown_keys = np.empty(2 * keys.size)
        grown_nodes = np.empty(2 * keys.size, dtype=np.int32)
        grown_keys[:size] = keys[:size]
        grown_nodes[:size] = nodes[:size]
        keys, nodes = grown_keys, grown_nodes
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if keys[parent] <= key:
            break
        keys[i] = keys[parent]
        nodes[i] = nodes[parent]
        i = parent
    keys[i] = key
    nodes[i] = node
    return keys, nodes, size + 1


@njit(cache=True, nogil=True)
def _heap_pop(keys, nodes, size):  # pragma: no cover (compiled)
    """Pop the smallest entry; returns its node and the new size."""
    top = nodes[0]
    size -= 1
    key, node = keys[size], nodes[size]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and keys[child + 1] < keys[child]:
            child += 1
        if keys[child] >= key:
            break
        keys[i] = keys[child]
        nodes[i] = nodes[child]
        i = child
    if size > 0:
        keys[i] = key
        nodes[i] = node
    return top, size


@njit(cache=True, nogil=True)
def _lower_bound(v, t_row, t_col, z_t, cols, cell, knight, altitude):  # pragma: no cover
    """A consistent lower bound of the path length from node ``v`` to the target: the 3D
    length of the shortest obstacle-free grid path's horizontal part (octile, or its
    16-move analogue) and the climb between the two flight altitudes.  Any path is at
    least that long (each move costs ``sqrt(h^2 + dz^2)``, and by Minkowski the sum is at
    least ``sqrt((sum h)^2 + (sum dz)^2)``), and the bound obeys the triangle inequality."""
    r = v // cols
    c = v - r * cols
    a = abs(r - t_row)
    b = abs(c - t_col)
    if a < b:
        a, b = b, a
    if knight:
        if 2 * b <= a:
            horizontal = cell * (b * 2.23606797749979 + (a - 2 * b))
        else:
            horizontal = cell * ((a - b) * 2.23606797749979 + (2 * b - a) * 1.4142135623730951)
    else:
        horizontal = cell * (a + 0.41421356237309515 * b)
    dz = altitude[v] - z_t
    return math.sqrt(horizontal * horizontal + dz * dz)


@njit(cache=True, nogil=True)
def _astar(move_mask, step, horizontal_sq, altitude, cols, cell, knight, source, target,
           dist, pred, closed, weight=1.0):  # pragma: no cover (compiled)
    """Exact shortest path from ``source`` to ``target`` by A* (Hart, Nilsson, Raphael 1968)
    with the consistent bound :func:`_lower_bound` as heuristic.

    The graph and edge costs are those of :func:`_search`, bit for bit.  ``dist`` (inf),
    ``pred`` and ``closed`` (False) are whole-grid work arrays, left as they were found (only
    the touched entries are reset), so one allocation serves every search of a thread.  A
    node reached again more cheaply is reopened, so float rounding in the bound can never
    cost optimality.  With ``weight`` w > 1 the bound counts w times (weighted A*, Pohl
    1970) and closed nodes stay closed: the path found is at most w times the shortest, and
    on long legs the search is hundreds of times smaller.  Returns the distance (inf if
    unreachable), the node path ``source .. target`` and the number of nodes expanded.
    """
    t_row = target // cols
    t_col = target - t_row * cols
    z_t = altitude[target]
    keys = np.empty(1024)
    nodes = np.empty(1024, dtype=np.int32)
    touched = np.empty(1024, dtype=np.int64)
    dist[source] = 0.0
    pred[source] = -1
    touched[0] = source
    n_touched = 1
    keys, nodes, size = _heap_push(keys, nodes, 0, _lower_bound(
        source, t_row, t_col, z_t, cols, cell, knight, altitude), source)
    expanded = 0
    while size > 0:
        u, size = _heap_pop(keys, nodes, size)
        if closed[u]:
            continue
        closed[u] = True
        expanded += 1
        if u == target:
            break
        du = dist[u]
        zu = altitude[u]
        moves_u = move_mask[u]
        for a in range(step.size):
            if not (moves_u >> a) & 1:
                continue
            v = u + step[a]
            dz = altitude[v] - zu
            nd = du + np.sqrt(horizontal_sq[a] + dz * dz)
            if nd < dist[v] and (weight == 1.0 or not closed[v]):
                if dist[v] == np.inf:
                    if n_touched == touched.size:
                        grown = np.empty(2 * n_touched, dtype=np.int64)
                        grown[:n_touched] = touched
                        touched = grown
                    touched[n_touched] = v
                    n_touched += 1
                dist[v] = nd
                pred[v] = u
                closed[v] = False
                keys, nodes, size = _heap_push(keys, nodes, size, nd + weight * _lower_bound(
                    v, t_row, t_col, z_t, cols, cell, knight, altitude), v)
    d = dist[target]
    length = 0
    if d < np.inf:
        v = target
        while v != -1:
            length += 1
            v = pred[v]
    path = np.empty(length, dtype=np.int32)
    v = target
    for i in range(length - 1, -1, -1):
        path[i] = v
        v = pred[v]
    for i in range(n_touched):
        w = touched[i]
        dist[w] = np.inf
        closed[w] = False
    return d, path, expanded


class _Legs:
    """Exact shortest paths between cells of one configuration space, by A*, on a thread
    pool with one set of whole-grid work arrays per thread (allocated on first use)."""

    def __init__(self, space: ConfigSpace) -> None:
        self.space = space
        self._local = threading.local()

    def one(self, source: int, target: int, weight: float = 1.0) -> tuple[float, np.ndarray]:
        """Length (inf if unreachable) and node path of the shortest path between two cells
        (``weight`` > 1: of a path at most that many times as long, :func:`_astar`)."""
        ws = getattr(self._local, "work", None)
        if ws is None:
            n = self.space.altitude_m.size
            ws = self._local.work = (np.full(n, np.inf), np.empty(n, dtype=np.int32),
                                     np.zeros(n, dtype=np.bool_))
        step, horizontal_sq = self.space.move_steps
        d, path, _ = _astar(self.space.move_mask.ravel(), step, horizontal_sq,
                            self.space.altitude_m.ravel(), self.space.shape[1],
                            float(self.space.terrain.cell_m), self.space.connectivity == 16,
                            int(source), int(target), *ws, float(weight))
        return float(d), path

    def many(self, pairs: Sequence[tuple[int, int]], progress: bool | None,
             workers: int | None, weight: float = 1.0) -> list[tuple[float, np.ndarray]]:
        """:meth:`one` for each (source, target) cell pair, in order."""
        out: list[tuple[float, np.ndarray]] = [(math.inf, np.empty(0, np.int32))] * len(pairs)
        with Progress(len(pairs), "oracle legs", enabled=progress, log_every=0.1) as bar, \
                ThreadPoolExecutor(max_workers=workers or _workers()) as pool:
            futures = {pool.submit(self.one, a, b, weight): k for k, (a, b) in enumerate(pairs)}
            for fut in as_completed(futures):
                out[futures[fut]] = fut.result()
                bar.update(1)
        return out


def coarse_space(space: ConfigSpace, factor: int) -> ConfigSpace:
    """The configuration space of blocks of ``factor`` x ``factor`` cells of ``space``.

    A block is free when any of its cells is (so points joined in ``space`` are joined in
    it) and flies at the mean flight altitude of its free cells.  Blocks are aligned on the
    DEM's lattice, not on the window (partial blocks at its edges), so that a window and
    the whole DEM share their blocks.
    """
    terrain = space.terrain
    rows, cols = space.shape
    r_off, c_off = _lattice_offset(terrain)
    top, left = r_off % factor, c_off % factor
    R, C = -(-(rows + top) // factor), -(-(cols + left) // factor)
    free = np.zeros((R * factor, C * factor), dtype=bool)
    free[top:top + rows, left:left + cols] = ~space.blocked
    alt = np.zeros(free.shape)
    alt[top:top + rows, left:left + cols] = np.where(space.blocked, 0.0, space.altitude_m)
    count = free.reshape(R, factor, C, factor).sum(axis=(1, 3))
    total = alt.reshape(R, factor, C, factor).sum(axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        elevation = np.where(count > 0, total / count - space.safety_height_m, np.nan)
    cell = terrain.cell_m * factor
    coarse = Terrain.from_array(elevation, x0_m=terrain.transform.c - left * terrain.cell_m,
                                y0_m=terrain.transform.f + top * terrain.cell_m, cell_m=cell,
                                crs=terrain.crs, path=terrain.path)
    return build_space(coarse, safety_height_m=space.safety_height_m,
                       connectivity=space.connectivity)


def _lattice_offset(terrain: Terrain) -> tuple[int, int]:
    """(row, col) of ``terrain``'s first cell in its DEM's lattice ((0, 0) without one)."""
    if terrain.dem is None:
        return 0, 0
    transform, _ = terrain.dem.lattice(None if math.isclose(
        terrain.cell_m, terrain.dem.native_cell_m, rel_tol=1e-9) else terrain.cell_m)
    return (round((transform.f - terrain.transform.f) / terrain.cell_m),
            round((terrain.transform.c - transform.c) / terrain.cell_m))


@dataclass(eq=False)
class CoarseOracle(_Oracle):
    """Estimated distances from a coarse grid, exact paths for the pairs that are flown.

    ``dist`` starts as an estimate of the exact oracle's D for every pair: the shortest
    path between the points' blocks on :func:`coarse_space`, scaled from block centres to
    the points (``grid(a, b) / |a - b| * |p - q|``; pairs in one block take the 3D
    distance times the median of that ratio).  :meth:`make_exact` then computes the exact
    shortest path on the fine grid (A*, :func:`_astar`) of the pairs a plan flies and puts
    their exact lengths (the same definition as :class:`DistanceOracle`: legs to the cell
    centres plus the grid path) into ``dist``; :meth:`path` computes any other pair on
    demand.

    Attributes
    ----------
    names, points_xy, space, cells, points_z_m, legs_m, from_cache
        As :class:`DistanceOracle` (``space`` is the fine grid).
    dist : ndarray (M, M)
        Estimates, exact for the pairs in ``exact_pairs``.
    coarse : ConfigSpace
        The coarse grid (blocks of ``factor`` cells).
    coarse_cells : ndarray (M,)
        Block of each point.
    coarse_grid : ndarray (M, M)
        Block-centre to block-centre shortest paths on ``coarse``.
    """

    coarse: ConfigSpace
    factor: int
    coarse_cells: np.ndarray
    coarse_grid: np.ndarray = field(repr=False)
    from_cache: bool = False
    exact = False  # D holds estimates: make_exact the pairs a plan flies

    def __post_init__(self) -> None:
        self._paths: dict[tuple[int, int], np.ndarray] = {}  # exact, i < j
        self._near: dict[tuple[int, int], tuple[float, np.ndarray]] = {}  # (length, nodes)
        self._legs = _Legs(self.space)

    def __repr__(self) -> str:
        src = ", from the cache" if self.from_cache else ""
        return (f"CoarseOracle({len(self.names)} points on {self.space!r}, blocks of "
                f"{self.factor} x {self.factor} cells{src})")

    @property
    def exact_pairs(self) -> list[tuple[int, int]]:
        """The pairs ``i < j`` whose ``dist`` is exact."""
        return sorted(self._paths)

    def make_exact(self, pairs: Sequence[tuple[int, int]], *, progress: bool | None = None,
                   workers: int | None = None) -> None:
        """Compute the exact shortest paths of ``pairs`` (point indices) and put their
        lengths into ``dist``; pairs already exact, and i == j, are skipped.

        Raises
        ------
        UnreachableError
            Two points of a pair that no path joins.
        """
        todo = sorted({(min(i, j), max(i, j)) for i, j in pairs if i != j} - set(self._paths))
        if not todo:
            return
        found = self._legs.many([(self.cells[i], self.cells[j]) for i, j in todo],
                                progress, workers)
        for (i, j), (d, nodes) in zip(todo, found):
            if not math.isfinite(d):
                raise _unreachable(self.space, self.cells[[i, j]], [self.names[i], self.names[j]])
            self._paths[(i, j)] = nodes
            self.dist[i, j] = self.dist[j, i] = self.legs_m[i] + d + self.legs_m[j]

    def make_paths(self, pairs: Sequence[tuple[int, int]], *, within: float,
                   progress: bool | None = None, workers: int | None = None) -> None:
        """Paths at most ``1 + within`` times as long as the shortest for ``pairs`` (weighted
        A*), for legs that are flown but count in no length (the flight home of an open
        route before its RTL); ``dist`` is left as it is and exact pairs are skipped."""
        todo = sorted({(min(i, j), max(i, j)) for i, j in pairs if i != j}
                      - set(self._paths) - set(self._near))
        if not todo:
            return
        found = self._legs.many([(self.cells[i], self.cells[j]) for i, j in todo],
                                progress, workers, weight=1.0 + within)
        for (i, j), (d, nodes) in zip(todo, found):
            if not math.isfinite(d):
                raise _unreachable(self.space, self.cells[[i, j]], [self.names[i], self.names[j]])
            self._near[(i, j)] = (d, nodes)

    def cell_path(self, i: int, j: int) -> np.ndarray:
        """Graph nodes from point ``i``'s cell to point ``j``'s cell (exact; computed now
        when the pair is not exact yet)."""
        if i == j:
            return self.cells[i:i + 1].astype(np.int32)
        a, b = min(i, j), max(i, j)
        if (a, b) in self._near:
            nodes = self._near[(a, b)][1]
        else:
            if (a, b) not in self._paths:
                self.make_exact([(a, b)], progress=False, workers=1)
            nodes = self._paths[(a, b)]
        return nodes if i < j else nodes[::-1]

    def reach_m(self, among: Sequence[int] | None = None) -> tuple[float, float, float, float]:
        """As :meth:`DistanceOracle.reach_m`, for the coarse paths (on the coarse grid) and
        the exact ones (``among``: only the pairs of these points)."""
        sel = (np.arange(len(self.names)) if among is None
               else np.asarray(among, dtype=np.int64))
        boxes = [reach_bounds(self.coarse, self.coarse_cells[sel],
                              self.coarse_grid[np.ix_(sel, sel)])]
        if self._paths or self._near:
            grid = np.full((len(self.names),) * 2, np.inf)
            for i, j in self._paths:
                grid[i, j] = self.dist[i, j] - self.legs_m[i] - self.legs_m[j]
            for (i, j), (d, _) in self._near.items():
                grid[i, j] = d  # an upper bound of the shortest: its ellipse holds that one
            grid = np.fmin(grid, grid.T)[np.ix_(sel, sel)]  # upper triangle of the selection
            boxes.append(reach_bounds(self.space, self.cells[sel], grid))
        return (min(b[0] for b in boxes), min(b[1] for b in boxes),
                max(b[2] for b in boxes), max(b[3] for b in boxes))


def flown_pairs(routes: Sequence[Sequence[int]], closed: bool) -> list[tuple[int, int]]:
    """The (from, to) node pairs the routes fly: vehicle ``k`` from node ``k`` through its
    tasks, and back to ``k`` when ``closed``."""
    pairs = []
    for k, route in enumerate(routes):
        nodes = [k, *route, *([k] if closed and len(route) else [])]
        pairs += list(zip(nodes[:-1], nodes[1:]))
    return pairs


def pick_method(space: ConfigSpace, n_points: int) -> tuple[str, int]:
    """The oracle ``auto`` computes and the block side of a coarse grid.

    ``"exact"`` while points x free cells stays under :data:`EXACT_WORK`, else
    ``"coarse"``; the factor gives about :data:`COARSE_CELLS` free blocks (at least 2 x 2
    cells a block).
    """
    free = int((~space.blocked).sum())
    kind = "exact" if n_points * free <= EXACT_WORK else "coarse"
    return kind, max(2, math.ceil(math.sqrt(free / COARSE_CELLS)))


def _coarse_oracle(space: ConfigSpace, points_xy: np.ndarray, names: list[str],
                   cells: np.ndarray, points_z: np.ndarray, legs: np.ndarray, factor: int,
                   cache: bool, progress: bool | None, workers: int | None,
                   scheduler: Any = None) -> CoarseOracle:
    """Build a :class:`CoarseOracle` (searches on the coarse grid; no exact pair yet)."""
    labels = _components(space)
    if len(np.unique(labels[cells])) > 1:
        raise _unreachable(space, cells, names, labels)
    coarse = coarse_space(space, factor)
    coarse_cells = coarse.node(*coarse.terrain.rowcol(points_xy[:, 0], points_xy[:, 1]))
    cache_path = None
    if cache:
        key = _cache_key(space, points_xy, f"coarse-{factor}")
        cache_path = cache_dir() / f"oracle-{key}.npz"
        hit = _load(cache_path, points_xy, ("coarse_grid",))
        if hit is not None:
            return _coarse_from_grid(space, points_xy, names, cells, points_z, legs, coarse,
                                     factor, coarse_cells, hit["coarse_grid"], True)
    m = len(points_xy)
    order = search_order(points_xy)
    ranked = coarse_cells[order]
    grid = np.zeros((m, m))
    jobs = [(int(ranked[q]), ranked[q + 1:]) for q in range(m - 1)]
    for q, (d, _, _) in _searches(coarse, jobs, progress, workers, keep_paths=False,
                                  label="oracle coarse", scheduler=scheduler):
        grid[order[q], order[q + 1:]] = d
    grid += grid.T  # each pair was searched once, from its lower-ranked point
    return _coarse_from_grid(space, points_xy, names, cells, points_z, legs, coarse, factor,
                             coarse_cells, grid, False, cache_path)


def _coarse_from_grid(space: ConfigSpace, points_xy: np.ndarray, names: list[str],
                      cells: np.ndarray, points_z: np.ndarray, legs: np.ndarray,
                      coarse: ConfigSpace, factor: int, coarse_cells: np.ndarray,
                      grid: np.ndarray, from_cache: bool,
                      cache_path: Path | None = None) -> CoarseOracle:
    """The estimates of :class:`CoarseOracle` from the block-centre distances ``grid``."""
    assert np.isfinite(grid).all(), "blocks of joined cells are joined"
    cx, cy = coarse.terrain.xy(*coarse.cell_of(coarse_cells))
    centres = np.hypot(cx[:, None] - cx[None, :], cy[:, None] - cy[None, :])
    dxy = points_xy[:, None, :] - points_xy[None, :, :]
    flat = np.hypot(dxy[..., 0], dxy[..., 1])
    dz = points_z[:, None] - points_z[None, :]
    apart = centres > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(apart, grid / centres, np.nan)
    typical = float(np.median(ratio[apart])) if apart.any() else 1.0
    dist = np.where(apart, ratio * flat, typical * np.sqrt(flat * flat + dz * dz))
    np.fill_diagonal(dist, 0.0)
    if cache_path is not None:
        _store(cache_path, coarse_grid=grid, points_xy=points_xy)
    return CoarseOracle(names=names, points_xy=points_xy, dist=dist, space=space, cells=cells,
                        points_z_m=points_z, legs_m=legs, coarse=coarse, factor=factor,
                        coarse_cells=coarse_cells, coarse_grid=grid, from_cache=from_cache)


def _extend_coarse(base: CoarseOracle, points_xy: np.ndarray, names: list[str],
                   progress: bool | None, workers: int | None) -> CoarseOracle:
    """:func:`extend_oracle` of a :class:`CoarseOracle`."""
    space, m, q_new = base.space, len(base.names), len(points_xy)
    cells = _snap(space, points_xy, names)
    points_z, legs = _ends(space, points_xy, cells)
    all_cells = np.concatenate([base.cells, cells])
    all_names = base.names + names
    labels = _components(space)
    if len(np.unique(labels[all_cells])) > 1:
        raise _unreachable(space, all_cells, all_names, labels)
    coarse = base.coarse
    new_blocks = coarse.node(*coarse.terrain.rowcol(points_xy[:, 0], points_xy[:, 1]))
    blocks = np.concatenate([base.coarse_cells, new_blocks])
    mm = m + q_new
    grid = np.zeros((mm, mm))
    grid[:m, :m] = base.coarse_grid
    jobs = [(int(new_blocks[i]), blocks[np.r_[0:m, m + i + 1:mm]]) for i in range(q_new)]
    for i, (d, _, _) in _searches(coarse, jobs, progress, workers, keep_paths=False,
                                  label="oracle coarse"):
        others = np.r_[0:m, m + i + 1:mm]
        grid[m + i, others] = grid[others, m + i] = d
    out = _coarse_from_grid(space, np.vstack([base.points_xy, points_xy]), all_names,
                            all_cells, np.concatenate([base.points_z_m, points_z]),
                            np.concatenate([base.legs_m, legs]), coarse, base.factor, blocks,
                            grid, False)
    for (i, j), nodes in base._paths.items():
        out._paths[(i, j)] = nodes
        out.dist[i, j] = out.dist[j, i] = base.dist[i, j]
    out._near.update(base._near)
    return out


def _components(space: ConfigSpace) -> np.ndarray:
    """Label of the connected part of the move graph each node is in (-1: blocked).

    A diagonal or knight move needs the cells it crosses free, so two cells are joined
    exactly when 4-connected paths of free cells join them: a label pass over the mask, no
    graph needed.
    """
    import scipy.ndimage

    labels, _ = scipy.ndimage.label(~space.blocked)
    return labels.ravel().astype(np.int64) - 1


def search_order(points_xy: np.ndarray) -> np.ndarray:
    """The order in which points run their searches: farthest from the centroid first.

    The search of the ``q``-th point only has to reach the points after it.  Taking the
    outlying points first leaves the later searches a shrinking, central group of targets,
    so they stop after a small ball instead of crossing the whole map (about a third less
    work than an arbitrary order on uniform points).
    """
    spread = np.hypot(*(points_xy - points_xy.mean(axis=0)).T)
    return np.argsort(-spread, kind="stable")


def _ends(space: ConfigSpace, points_xy: np.ndarray,
          cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flight altitude at each exact point and its 3D leg to the centre of its cell."""
    row, col = space.cell_of(cells)
    cx, cy = space.terrain.xy(row, col)
    z = space.point_altitude_m(points_xy[:, 0], points_xy[:, 1])
    dz = z - space.altitude_m[row, col]
    return z, np.sqrt((points_xy[:, 0] - cx) ** 2 + (points_xy[:, 1] - cy) ** 2 + dz ** 2)
