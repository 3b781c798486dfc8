"""Distance oracle: exact shortest 3D paths, their reconstruction, errors and the cache."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from gcs_planner import oracle as oracle_mod
from gcs_planner.errors import PlanningError
from gcs_planner.oracle import compute_oracle, extend_oracle
from gcs_planner.space import build_space, crossed_cells, moves
from gcs_planner.terrain import Terrain, load_terrain

CELL = 50.0
X0, Y0 = 500_000.0, 4_000_000.0
SQ2, SQ5 = math.sqrt(2), math.sqrt(5)


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch) -> Path:
    """Each test gets its own empty oracle cache."""
    monkeypatch.setenv("GCS_PLANNER_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def terrain(elev: np.ndarray) -> Terrain:
    return Terrain.from_array(elev, x0_m=X0, y0_m=Y0, cell_m=CELL)


def at(row: float, col: float) -> tuple[float, float]:
    """x, y of a cell centre (fractional offsets move within or across cells)."""
    return X0 + (col + 0.5) * CELL, Y0 - (row + 0.5) * CELL


def points(*cells: tuple[float, float]) -> np.ndarray:
    return np.array([at(r, c) for r, c in cells])


def names(m: int) -> list[str]:
    return [f"task t{k:02d}" for k in range(m)]


def box(r0: float, c0: float, r1: float, c1: float) -> np.ndarray:
    """Polygon spanning fractional cell rows r0..r1 and cols c0..c1."""
    return np.array([[X0 + c0 * CELL, Y0 - r0 * CELL], [X0 + c1 * CELL, Y0 - r0 * CELL],
                     [X0 + c1 * CELL, Y0 - r1 * CELL], [X0 + c0 * CELL, Y0 - r1 * CELL]])


def octile(dr: int, dc: int) -> float:
    a, b = sorted((abs(dr), abs(dc)))
    return CELL * (b - a + SQ2 * a)


def metric16(dr: int, dc: int) -> float:
    """Shortest 16-connected distance: the two generators bracketing the direction."""
    b, a = sorted((abs(dr), abs(dc)))  # a >= b
    if 2 * b <= a:
        return CELL * (b * SQ5 + (a - 2 * b))
    return CELL * ((a - b) * SQ5 + (2 * b - a) * SQ2)


def assert_flyable_path(orc, i: int, j: int) -> None:
    """Rows are the exact ends and free cell centres joined by legal moves; length = D."""
    space = orc.space
    p = orc.path(i, j)
    assert np.allclose(p[0, :2], orc.points_xy[i]) and np.allclose(p[-1, :2], orc.points_xy[j])
    assert p[0, 2] == pytest.approx(space.point_altitude_m(*orc.points_xy[i])[0])
    assert p[-1, 2] == pytest.approx(space.point_altitude_m(*orc.points_xy[j])[0])
    row, col = space.terrain.rowcol(p[1:-1, 0], p[1:-1, 1])
    assert space.inside(row, col).all() and not space.blocked[row, col].any()
    assert np.allclose(np.column_stack(space.terrain.xy(row, col)), p[1:-1, :2])
    assert np.allclose(space.altitude_m[row, col], p[1:-1, 2])
    legal = set(moves(space.connectivity))
    for r, c, dr, dc in zip(row[:-1], col[:-1], np.diff(row), np.diff(col)):
        assert (dr, dc) in legal
        for a, b in crossed_cells(dr, dc):
            assert not space.blocked[r + a, c + b], "path cuts a blocked corner"
    length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
    assert length == pytest.approx(orc.dist[i, j], rel=1e-9)


def test_flat_terrain_gives_the_octile_distance() -> None:
    space = build_space(terrain(np.full((30, 40), 250.0)), safety_height_m=40)
    cells = [(3, 4), (3, 30), (25, 7), (20, 38), (10, 10), (0, 0)]
    orc = compute_oracle(space, points(*cells), names(len(cells)))
    want = np.array([[octile(r1 - r2, c1 - c2) for r2, c2 in cells] for r1, c1 in cells])
    assert np.allclose(orc.dist, want, rtol=1e-12)


def test_flat_terrain_16_connected_metric() -> None:
    space = build_space(terrain(np.full((30, 40), 250.0)), safety_height_m=40, connectivity=16)
    cells = [(3, 4), (3, 30), (25, 7), (20, 38), (10, 10), (4, 5)]
    orc = compute_oracle(space, points(*cells), names(len(cells)))
    want = np.array([[metric16(r1 - r2, c1 - c2) for r2, c2 in cells] for r1, c1 in cells])
    assert np.allclose(orc.dist, want, rtol=1e-12)
    assert orc.dist[0, 1] < octile(0, 26) + 1e-9 and orc.dist[0, 2] < octile(22, 3)


def test_exact_points_add_their_legs_to_the_cell_centres() -> None:
    space = build_space(terrain(np.full((10, 10), 250.0)), safety_height_m=40)
    pts = points((1.2, 1.3), (7.6, 4.9), (7.9, 4.6))  # the last two share cell (8, 5)
    orc = compute_oracle(space, pts, names(3))
    c = points((1, 1), (8, 5), (8, 5))
    legs = np.linalg.norm(pts - c, axis=1)
    assert np.allclose(orc.legs_m, legs)
    assert orc.dist[0, 1] == pytest.approx(legs[0] + octile(7, 4) + legs[1])
    assert orc.dist[1, 2] == pytest.approx(legs[1] + legs[2])  # through their common centre
    assert np.all(np.diag(orc.dist) == 0)
    assert orc.path(1, 1).shape == (1, 3)
    for i in range(3):
        for j in range(3):
            if i != j:
                assert_flyable_path(orc, i, j)


def test_wall_of_no_fly_cells_forces_the_detour() -> None:
    # Column 10 is blocked on rows 0..14 (the zone sits inside the cells, touching no
    # neighbour).  From (5, 5) to (5, 15) the path must turn round the wall's end through
    # (15, 10), entering it straight from (15, 9) because the diagonal from (14, 9) would cut
    # the wall's corner: 2 x (4 diagonals + 7 straight).
    space = build_space(terrain(np.full((20, 20), 300.0)), safety_height_m=40,
                        no_fly=[("wall", box(-1, 10.2, 14.8, 10.8))])
    assert np.argwhere(space.nofly).tolist() == [[r, 10] for r in range(15)]
    orc = compute_oracle(space, points((5, 5), (5, 15)), names(2))
    assert orc.dist[0, 1] == pytest.approx(CELL * (8 * SQ2 + 14))
    assert_flyable_path(orc, 0, 1)
    assert_flyable_path(orc, 1, 0)
    assert at(15, 10) in {tuple(xy) for xy in orc.path(0, 1)[:, :2]}


def test_a_diagonal_line_of_blocked_cells_is_a_wall() -> None:
    # Cells (k, k) blocked: only corner-cutting diagonals could pass between them.
    elev = np.full((12, 12), 200.0)
    np.fill_diagonal(elev, np.nan)
    space = build_space(terrain(elev), safety_height_m=40)
    with pytest.raises(PlanningError, match=r"task t01 is unreachable from task t00: enclosed"):
        compute_oracle(space, points((2, 8), (8, 2)), names(2))
    elev[11, 11] = 200.0  # open the far corner: the detour goes round it
    space = build_space(terrain(elev), safety_height_m=40)
    orc = compute_oracle(space, points((10, 11), (11, 10)), names(2))
    assert orc.dist[0, 1] == pytest.approx(2 * CELL)  # via (11, 11), not the 1.41 diagonal
    assert_flyable_path(orc, 0, 1)


def rugged_space(connectivity: int = 8):
    rng = np.random.default_rng(7)
    elev = 400 + np.cumsum(np.cumsum(rng.normal(0, 6, size=(40, 50)), 0), 1)
    elev[rng.random(elev.shape) < 0.03] = np.nan
    zones = [("quarry", box(10.3, 10.3, 18.6, 12.4)), ("school", box(25, 30, 27.5, 42))]
    return build_space(terrain(elev), safety_height_m=35, no_fly=zones,
                       ceiling_amsl_m=float(np.nanpercentile(elev, 95)) + 35,
                       connectivity=connectivity)


def free_points(space, m: int, seed: int) -> np.ndarray:
    """Random exact points on flyable cells of the largest connected area."""
    from scipy.sparse.csgraph import connected_components

    rng = np.random.default_rng(seed)
    _, labels = connected_components(space.graph, directed=False)
    ok = ~space.blocked.ravel() & (labels == np.bincount(labels[~space.blocked.ravel()]).argmax())
    rows, cols = space.cell_of(rng.choice(np.flatnonzero(ok), 2 * m, replace=False))
    x, y = space.terrain.xy(rows, cols)
    pts = np.column_stack([x, y]) + rng.uniform(-0.45, 0.45, (2 * m, 2)) * CELL
    # The exact point may still be above the ceiling where its cell is not.
    keep = [k for k in range(2 * m) if space.why_blocked(*pts[k]) is None]
    return pts[keep[:m]]


@pytest.mark.parametrize("connectivity", [8, 16])
def test_rugged_terrain_matches_scipy_and_paths_are_flyable(connectivity: int) -> None:
    space = rugged_space(connectivity)
    pts = free_points(space, 12, seed=connectivity)
    orc = compute_oracle(space, pts, names(len(pts)), workers=2)
    assert np.array_equal(orc.dist, orc.dist.T)
    grid = dijkstra(space.graph, indices=orc.cells)[:, orc.cells]
    leg = orc.legs_m
    off = ~np.eye(len(pts), dtype=bool)
    assert np.allclose((orc.dist - leg[:, None] - leg[None, :])[off], grid[off], rtol=1e-12)
    for i in range(len(pts)):
        for j in range(len(pts)):
            if i != j:
                assert_flyable_path(orc, i, j)
        assert np.array_equal(orc.path(i, 0), orc.path(0, i)[::-1])


@pytest.mark.parametrize("connectivity", [8, 16])
def test_steep_terrain_stays_exact(connectivity: int) -> None:
    # Moves up to ~40x the lightest one: many buckets in flight, many re-pushed nodes.
    rng = np.random.default_rng(connectivity)
    space = build_space(terrain(rng.uniform(0, 2000, size=(30, 30))), safety_height_m=40,
                        connectivity=connectivity)
    pts = free_points(space, 10, seed=3)
    orc = compute_oracle(space, pts, names(len(pts)), cache=False)
    grid = dijkstra(space.graph, indices=orc.cells)[:, orc.cells]
    off = ~np.eye(len(pts), dtype=bool)
    want = grid + orc.legs_m[:, None] + orc.legs_m[None, :]
    assert np.allclose(orc.dist[off], want[off], rtol=1e-12)
    assert_flyable_path(orc, 0, len(pts) - 1)


def test_search_past_its_first_entry_arrays_stays_exact() -> None:
    # 90 000 cells: the first search settles more nodes than the 65 536 entries it starts
    # with (each pushed once at least), so its entry arrays grow mid-search.
    rng = np.random.default_rng(11)
    elev = 300 + np.cumsum(np.cumsum(rng.normal(0, 3, size=(300, 300)), 0), 1)
    space = build_space(terrain(elev), safety_height_m=40, connectivity=16)
    pts = free_points(space, 4, seed=2)
    orc = compute_oracle(space, pts, names(len(pts)), cache=False, method="exact")
    grid = dijkstra(space.graph, indices=orc.cells)[:, orc.cells]
    off = ~np.eye(len(pts), dtype=bool)
    want = grid + orc.legs_m[:, None] + orc.legs_m[None, :]
    assert np.allclose(orc.dist[off], want[off], rtol=1e-12)
    assert_flyable_path(orc, 0, len(pts) - 1)


@pytest.mark.parametrize("connectivity", [8, 16])
def test_extended_oracle_equals_one_computed_for_all_points(connectivity: int) -> None:
    # A re-plan: vehicles now off the grid's centres, two tasks added, the old pairs cached.
    space = rugged_space(connectivity)
    pts = free_points(space, 13, seed=5 + connectivity)
    old, new = pts[:9], pts[9:] + np.array([[7.3, -11.9], [-3.1, 5.5], [12.0, 1.0], [-9.0, -4.0]])
    new = np.array([p for p in new if space.why_blocked(*p) is None])
    base = compute_oracle(space, old, names(len(old)))
    ext = extend_oracle(base, new, [f"uav{k} position" for k in range(len(new))], workers=2)
    whole = compute_oracle(space, np.vstack([old, new]), names(len(old) + len(new)),
                           cache=False)
    m = len(old) + len(new)
    assert ext.names[:len(old)] == base.names and ext.names[-1] == f"uav{len(new) - 1} position"
    assert np.array_equal(ext.dist[:len(old), :len(old)], base.dist)
    assert np.array_equal(ext.dist, ext.dist.T) and not ext.dist.diagonal().any()
    assert np.allclose(ext.dist, whole.dist, rtol=1e-12)
    for i in range(m):
        for j in range(m):
            if i != j:
                assert_flyable_path(ext, i, j)
                p = ext.path(i, j)
                assert np.linalg.norm(np.diff(p, axis=0), axis=1).sum() == pytest.approx(
                    ext.dist[i, j], rel=1e-9)
    for i in range(len(old)):
        for j in range(len(old)):
            assert np.array_equal(ext.path(i, j), base.path(i, j))


def test_reach_among_some_points_is_that_of_their_pairs() -> None:
    # A re-plan flies between a few of an extended oracle's points: only their paths need
    # to fit the area read (pipeline.mission_space).
    from gcs_planner.oracle import reach_bounds

    space = big_rugged_space()
    pts = free_points(space, 12, seed=3)
    for orc in (compute_oracle(space, pts, names(len(pts)), cache=False),
                compute_oracle(space, pts, names(len(pts)), method="coarse", factor=4,
                               cache=False)):
        assert orc.reach_m(range(len(pts))) == orc.reach_m()
        among = [7, 2, 9]
        some, every = orc.reach_m(among), orc.reach_m()
        assert every[0] <= some[0] and every[1] <= some[1]
        assert some[2] <= every[2] and some[3] <= every[3]
        if orc.exact:
            grid = orc.dist - orc.legs_m[:, None] - orc.legs_m[None, :]
            sel = np.array(among)
            assert some == reach_bounds(space, orc.cells[sel], grid[np.ix_(sel, sel)])
        else:
            orc.make_exact([(2, 7)])
            assert orc.reach_m([7, 2]) == orc.reach_m([2, 7])   # either order of the pair


def test_extending_with_a_blocked_or_enclosed_point_names_it() -> None:
    space = rugged_space()
    base = compute_oracle(space, free_points(space, 4, seed=1), names(4))
    with pytest.raises(PlanningError, match="uav2 position at lat .* in no-fly zone 'quarry'"):
        extend_oracle(base, points((12, 11)), ["uav2 position"])
    assert extend_oracle(base, np.empty((0, 2)), []) is base


def test_single_worker_gives_the_same_result() -> None:
    space = rugged_space()
    pts = free_points(space, 8, seed=1)
    a = compute_oracle(space, pts, names(len(pts)), cache=False, workers=1)
    b = compute_oracle(space, pts, names(len(pts)), cache=False, workers=2)
    assert np.array_equal(a.dist, b.dist) and np.array_equal(a.pair_nodes, b.pair_nodes)


@pytest.mark.parametrize(("where", "why"), [
    ((12, 11), "in no-fly zone 'quarry'"),
    ((-3, 4), "outside the DEM"),
])
def test_blocked_point_is_an_error_naming_it(where, why) -> None:
    space = rugged_space()
    pts = np.vstack([free_points(space, 3, seed=2), points(where)])
    nm = ["vehicle uav1 start", "task t01", "task t02", "task t07"]
    with pytest.raises(PlanningError, match=f"task t07 at lat .* is {why}"):
        compute_oracle(space, pts, nm)


def test_ceiling_nodata_and_enclosed_points_are_errors_naming_them() -> None:
    elev = np.full((12, 12), 300.0)
    elev[2, 2] = 990.0          # above a 1000 m ceiling at H_safety = 40
    elev[9, 2] = np.nan         # nodata hole
    ring = [("north", box(6, 6, 7, 9)), ("south", box(8, 6, 9, 9)),
            ("west", box(7, 6, 8, 7)), ("east", box(7, 8, 8, 9))]
    space = build_space(terrain(elev), safety_height_m=40, ceiling_amsl_m=1000, no_fly=ring)
    assert space.nofly.sum() == 8 and not space.blocked[7, 7]  # a free cell nothing reaches
    ok = at(0, 11)
    with pytest.raises(PlanningError, match=r"vehicle uav1 start at .* above the ceiling: "
                                            r"flight altitude 1030 m > ceiling 1000 m"):
        compute_oracle(space, np.array([at(2, 2), ok]), ["vehicle uav1 start", "task t01"])
    with pytest.raises(PlanningError, match="task t03 at .* is on a DEM nodata hole"):
        compute_oracle(space, np.array([ok, at(9, 2)]), ["vehicle uav1 start", "task t03"])
    with pytest.raises(PlanningError, match="task t07 is unreachable from vehicle uav1 start: "
                                            "enclosed by no-fly zones / ceiling / nodata"):
        compute_oracle(space, np.array([ok, at(0, 0), at(7, 7)]),
                       ["vehicle uav1 start", "task t01", "task t07"])


def test_cache_hit_returns_the_same_oracle_without_searching(monkeypatch, private_cache) -> None:
    space = rugged_space()
    pts = free_points(space, 6, seed=4)
    first = compute_oracle(space, pts, names(len(pts)))
    assert not first.from_cache and len(list(private_cache.glob("oracle-*.npz"))) == 1

    def no_search(*args, **kwargs):
        raise AssertionError("the cache hit searched again")

    monkeypatch.setattr(oracle_mod, "_search", no_search)
    again = compute_oracle(space, pts, ["vehicle a start"] + names(len(pts) - 1))
    assert again.from_cache
    assert np.array_equal(again.dist, first.dist)
    assert again.names[0] == "vehicle a start"
    for i, j in [(0, 1), (3, 2), (5, 0)]:
        assert np.array_equal(again.path(i, j), first.path(i, j))
    # Anything that changes the distances misses the cache.
    with pytest.raises(AssertionError, match="searched again"):
        compute_oracle(space, pts[::-1], names(len(pts)))
    with pytest.raises(AssertionError, match="searched again"):
        compute_oracle(rugged_space(16), pts, names(len(pts)))


def test_damaged_cache_file_is_recomputed(private_cache) -> None:
    space = rugged_space()
    pts = free_points(space, 4, seed=5)
    first = compute_oracle(space, pts, names(len(pts)))
    (cached,) = private_cache.glob("oracle-*.npz")
    cached.write_bytes(b"not a zip file")
    again = compute_oracle(space, pts, names(len(pts)))
    assert not again.from_cache and np.array_equal(again.dist, first.dist)
    assert compute_oracle(space, pts, names(len(pts))).from_cache


def test_progress_bar_on_stderr(capsys) -> None:
    space = rugged_space()
    compute_oracle(space, free_points(space, 4, seed=6), names(4), cache=False, progress=True)
    err = capsys.readouterr().err
    assert "oracle" in err and "3/3" in err


def test_shipped_dem_end_to_end(repo_root: Path) -> None:
    t = load_terrain(repo_root / "dem" / "jacksboro.tif")
    lat, lon = np.array([36.70, 36.66, 36.69, 36.64]), np.array([-84.38, -84.30, -84.22, -84.12])
    x, y = t.to_xy(lat, lon)
    zx, zy = t.to_xy(np.array([36.69, 36.69, 36.66, 36.66]), np.array([-84.27, -84.24, -84.24, -84.27]))
    space = build_space(t, safety_height_m=40, ceiling_amsl_m=1000,
                        no_fly=[("quarry", np.column_stack([zx, zy]))])
    nm = ["vehicle uav1 start", "task t01", "task t02", "task t03"]
    orc = compute_oracle(space, np.column_stack([x, y]), nm)
    crow = np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :])
    assert (orc.dist >= crow - 1e-6).all() and np.array_equal(orc.dist, orc.dist.T)
    for i, j in [(0, 3), (3, 0), (1, 2)]:
        assert_flyable_path(orc, i, j)
        assert (orc.path(i, j)[:, 2] <= 1000 + 1e-9).all()


def test_cache_drops_the_least_recently_used_beyond_its_limit(monkeypatch, private_cache) -> None:
    space = rugged_space()
    sets = [free_points(space, 5, seed=s) for s in (10, 11, 12)]
    compute_oracle(space, sets[0], names(5))
    (first,) = private_cache.glob("oracle-*.npz")
    monkeypatch.setattr(oracle_mod, "CACHE_LIMIT_BYTES", int(first.stat().st_size * 2.5))
    compute_oracle(space, sets[1], names(5))
    os.utime(first, (1, 1))  # long unused ...
    compute_oracle(space, sets[1], names(5))  # ... while this hit marks the second as used
    compute_oracle(space, sets[2], names(5))
    assert len(list(private_cache.glob("oracle-*.npz"))) == 2 and not first.exists()
    assert compute_oracle(space, sets[1], names(5)).from_cache
    assert compute_oracle(space, sets[2], names(5)).from_cache


# -- the coarse oracle: estimates, exact legs on demand ----------------------------------------

def big_rugged_space(connectivity: int = 8, shape=(120, 150)):
    """A rugged 6 x 7.5 km terrain with holes, two no-fly zones and closed crests."""
    rng = np.random.default_rng(11)
    import scipy.ndimage

    elev = 500 + 300 * scipy.ndimage.gaussian_filter(rng.normal(size=shape), 6) / 0.05
    elev += 8 * rng.normal(size=shape)
    elev[rng.random(shape) < 0.01] = np.nan
    zones = [("quarry", box(30.3, 30.3, 48.6, 36.4)), ("school", box(80, 60, 84.5, 110))]
    return build_space(terrain(elev), safety_height_m=35, no_fly=zones,
                       ceiling_amsl_m=float(np.nanpercentile(elev, 97)) + 35,
                       connectivity=connectivity)


@pytest.mark.parametrize("connectivity", [8, 16])
def test_astar_legs_are_the_exact_oracles_paths(connectivity: int) -> None:
    space = big_rugged_space(connectivity)
    pts = free_points(space, 14, seed=5)
    exact = compute_oracle(space, pts, names(len(pts)), method="exact", cache=False)
    coarse = compute_oracle(space, pts, names(len(pts)), method="coarse", factor=4, cache=False)
    assert not coarse.exact and exact.exact and coarse.factor == 4
    pairs = [(i, j) for i in range(len(pts)) for j in range(i + 1, len(pts))]
    coarse.make_exact(pairs[::2], workers=2)
    for i, j in pairs[::2]:
        assert coarse.dist[i, j] == pytest.approx(exact.dist[i, j], rel=1e-12)
        assert coarse.dist[j, i] == coarse.dist[i, j]
        assert_flyable_path(coarse, i, j)
        assert_flyable_path(coarse, j, i)
    # A pair not made exact yet is computed when its path is asked for.
    i, j = pairs[1]
    assert (i, j) not in coarse.exact_pairs
    assert_flyable_path(coarse, j, i)
    assert coarse.dist[i, j] == pytest.approx(exact.dist[i, j], rel=1e-12)


def test_coarse_estimates_are_close_and_paths_near_shortest_stay_within_their_bound() -> None:
    space = big_rugged_space()
    pts = free_points(space, 30, seed=9)
    exact = compute_oracle(space, pts, names(len(pts)), method="exact", cache=False)
    coarse = compute_oracle(space, pts, names(len(pts)), method="coarse", factor=5, cache=False)
    off = ~np.eye(len(pts), dtype=bool)
    # Block-averaged altitudes smooth the climbs away: a few % short on this rugged ground,
    # but alike for every pair, which is what the planner's choices depend on.
    ratio = coarse.dist[off] / exact.dist[off]
    assert abs(np.median(ratio) - 1) < 0.05
    assert np.percentile(np.abs(ratio / np.median(ratio) - 1), 90) < 0.05
    coarse.make_paths([(0, 1), (2, 3)], within=0.05)
    for i, j in ((0, 1), (3, 2)):
        p = coarse.path(i, j)
        length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
        assert exact.dist[i, j] - 1e-9 <= length <= 1.05 * exact.dist[i, j]
    assert coarse.exact_pairs == []  # near-shortest paths leave D as it was


def test_coarse_blocks_are_aligned_on_the_dem_lattice(repo_root) -> None:
    from gcs_planner.oracle import coarse_space
    from gcs_planner.terrain import open_dem

    dem = open_dem(repo_root / "dem" / "jacksboro.tif")
    whole, _ = dem.read()
    transform, _ = dem.lattice()
    window, _ = dem.read((transform.c + 37.2 * transform.a, transform.f - 300 * transform.a,
                          transform.c + 301 * transform.a, transform.f - 50.5 * transform.a))
    big = coarse_space(build_space(whole, safety_height_m=40, ceiling_amsl_m=950), 6)
    small = coarse_space(build_space(window, safety_height_m=40, ceiling_amsl_m=950), 6)
    # The window's inner blocks are blocks of the whole grid, with the same altitudes.
    r0 = round((big.terrain.transform.f - small.terrain.transform.f) / big.terrain.cell_m)
    c0 = round((small.terrain.transform.c - big.terrain.transform.c) / big.terrain.cell_m)
    inner = (slice(1, small.shape[0] - 1), slice(1, small.shape[1] - 1))
    np.testing.assert_array_equal(
        small.altitude_m[inner],
        big.altitude_m[r0 + 1:r0 + small.shape[0] - 1, c0 + 1:c0 + small.shape[1] - 1])


def test_auto_picks_exact_on_small_grids_and_coarse_on_large_ones(monkeypatch) -> None:
    from gcs_planner import oracle as oracle_module

    space = big_rugged_space()
    pts = free_points(space, 8, seed=1)
    assert compute_oracle(space, pts, names(8), cache=False).exact
    monkeypatch.setattr(oracle_module, "EXACT_WORK", 1000)
    monkeypatch.setattr(oracle_module, "COARSE_CELLS", 500)
    orc = compute_oracle(space, pts, names(8), cache=False)
    free = int((~space.blocked).sum())
    assert not orc.exact and orc.factor == math.ceil(math.sqrt(free / 500))


def test_coarse_oracle_names_points_no_path_joins() -> None:
    elev = np.full((40, 40), 200.0)
    elev[:, 20] = np.nan  # a nodata wall: blocks on both sides of it are joined, cells not
    space = build_space(terrain(elev), safety_height_m=40)
    with pytest.raises(PlanningError, match=r"task t01 is unreachable from task t00"):
        compute_oracle(space, points((5, 5), (5, 30)), names(2), method="coarse", factor=4)


def test_coarse_oracle_cache_round_trip(private_cache) -> None:
    space = big_rugged_space()
    pts = free_points(space, 10, seed=2)
    first = compute_oracle(space, pts, names(10), method="coarse", factor=4)
    again = compute_oracle(space, pts, names(10), method="coarse", factor=4)
    assert again.from_cache and not first.from_cache
    np.testing.assert_array_equal(again.dist, first.dist)
    other = compute_oracle(space, pts, names(10), method="coarse", factor=5)
    assert not other.from_cache


def test_progress_writes_a_line_every_tenth_to_a_log(monkeypatch) -> None:
    import io

    from gcs_planner import progress
    from gcs_planner.progress import Progress

    monkeypatch.setattr(progress, "_LOG_AFTER_S", 0.0)
    monkeypatch.delenv("GCS_PLANNER_PROGRESS", raising=False)

    log = io.StringIO()
    with Progress(40, "oracle", stream=log, log_every=0.1) as bar:
        for _ in range(40):
            bar.update(1)
    lines = log.getvalue().splitlines()
    assert len(lines) == 10 and lines[0].startswith("oracle: 4/40 (10 %), ")
    assert "ETA" in lines[0] and "ETA" not in lines[-1] and lines[-1].startswith("oracle: 40/40")
    silent = io.StringIO()
    with Progress(40, "oracle", stream=silent, log_every=0.1, enabled=False) as bar:
        bar.update(40)
    assert silent.getvalue() == ""
    monkeypatch.setattr(progress, "_LOG_AFTER_S", 60.0)
    with Progress(40, "oracle", stream=silent, log_every=0.1) as bar:
        bar.update(40)
    assert silent.getvalue() == ""  # done in under a minute: nothing to log


def test_extended_coarse_oracle_equals_one_computed_for_all_points() -> None:
    space = big_rugged_space()
    pts = free_points(space, 14, seed=4)
    old, new = pts[:10], pts[10:]
    base = compute_oracle(space, old, names(10), method="coarse", factor=4, cache=False)
    base.make_exact([(0, 1), (2, 5)])
    ext = extend_oracle(base, new, [f"uav{k} position" for k in range(len(new))])
    whole = compute_oracle(space, pts, names(14), method="coarse", factor=4, cache=False)
    np.testing.assert_allclose(ext.coarse_grid, whole.coarse_grid, rtol=1e-12)
    assert ext.exact_pairs == [(0, 1), (2, 5)]
    assert ext.dist[0, 1] == base.dist[0, 1] and ext.dist[5, 2] == base.dist[2, 5]
    ext.make_exact([(3, 12)])
    exact = compute_oracle(space, pts, names(14), method="exact", cache=False)
    assert ext.dist[3, 12] == pytest.approx(exact.dist[3, 12], rel=1e-12)
    assert_flyable_path(ext, 12, 3)


@pytest.mark.slow
def test_searches_on_a_dask_cluster_give_the_local_oracle_bit_for_bit() -> None:
    distributed = pytest.importorskip("distributed")
    space = big_rugged_space()
    pts = free_points(space, 12, seed=6)
    local = compute_oracle(space, pts, names(12), method="exact", cache=False)
    local_coarse = compute_oracle(space, pts, names(12), method="coarse", factor=4, cache=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", protocol="tcp://", scheduler_port=0,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = compute_oracle(space, pts, names(12), method="exact", cache=False,
                                scheduler=cluster.scheduler_address)
        scattered: list[tuple[list, bool]] = []
        named: list[bool] = []
        scatter, submit = client.scatter, client.submit

        def spy_scatter(data, **kw):
            scattered.append((list(data), kw.get("broadcast", False)))
            return scatter(data, **kw)

        def spy_submit(fn, *args, **kw):
            named.append(isinstance(args[0], distributed.Future))
            return submit(fn, *args, **kw)

        client.scatter, client.submit = spy_scatter, spy_submit
        remote_coarse = compute_oracle(space, pts, names(12), method="coarse", factor=4,
                                       cache=False, scheduler=client)
        # The (coarse) space went to every worker at once, under one key; each job names it.
        assert scattered == [([f"gcs-planner-space-{remote_coarse.coarse.fingerprint}"], True)]
        assert named and all(named)
    np.testing.assert_array_equal(remote.dist, local.dist)
    np.testing.assert_array_equal(remote.pair_nodes, local.pair_nodes)
    np.testing.assert_array_equal(remote_coarse.coarse_grid, local_coarse.coarse_grid)
    np.testing.assert_array_equal(remote_coarse.dist, local_coarse.dist)
