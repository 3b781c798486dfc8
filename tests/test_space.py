"""Configuration space: blocked cells, why a point is blocked, and the move graph."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from gcs_planner.errors import MissionError
from gcs_planner.space import build_space, crossed_cells, moves
from gcs_planner.terrain import Terrain, load_terrain

CELL = 50.0
X0, Y0 = 500_000.0, 4_000_000.0


def terrain(elev: np.ndarray) -> Terrain:
    return Terrain.from_array(elev, x0_m=X0, y0_m=Y0, cell_m=CELL)


def centre(row: float, col: float) -> tuple[float, float]:
    """x, y of a (possibly fractional) cell position; (r, c) integer = the cell centre."""
    return X0 + (col + 0.5) * CELL, Y0 - (row + 0.5) * CELL


def box(r0: float, c0: float, r1: float, c1: float) -> np.ndarray:
    """Polygon covering cell rows r0..r1, cols c0..c1 in fractional cell units (edges)."""
    return np.array([[X0 + c0 * CELL, Y0 - r0 * CELL], [X0 + c1 * CELL, Y0 - r0 * CELL],
                     [X0 + c1 * CELL, Y0 - r1 * CELL], [X0 + c0 * CELL, Y0 - r1 * CELL]])


def reference_edges(space) -> dict[tuple[int, int], float]:
    """The move graph enumerated cell by cell (the slow, obvious way)."""
    rows, cols = space.shape
    free = ~space.blocked
    edges = {}
    for r in range(rows):
        for c in range(cols):
            if not free[r, c]:
                continue
            for dr, dc in moves(space.connectivity):
                path = [(r + dr, c + dc)] + [(r + a, c + b) for a, b in crossed_cells(dr, dc)]
                if all(0 <= pr < rows and 0 <= pc < cols and free[pr, pc] for pr, pc in path):
                    dz = space.altitude_m[r + dr, c + dc] - space.altitude_m[r, c]
                    edges[(r * cols + c, (r + dr) * cols + c + dc)] = math.sqrt(
                        (dr * CELL) ** 2 + (dc * CELL) ** 2 + dz ** 2)
    return edges


def test_flat_grid_move_costs() -> None:
    space = build_space(terrain(np.full((5, 5), 300.0)), safety_height_m=40)
    g = space.graph.toarray()
    assert np.all(space.altitude_m == 340.0)
    mid = 2 * 5 + 2
    assert np.count_nonzero(g[mid]) == 8
    assert g[mid, mid + 1] == CELL
    assert g[mid, mid + 6] == pytest.approx(CELL * math.sqrt(2))
    space16 = build_space(terrain(np.full((5, 5), 300.0)), safety_height_m=40, connectivity=16)
    g16 = space16.graph.toarray()
    assert np.count_nonzero(g16[mid]) == 16
    assert g16[mid, mid + 5 + 2] == pytest.approx(CELL * math.sqrt(5))  # knight (1, 2)


def test_move_cost_is_3d_length_between_flight_altitudes() -> None:
    elev = np.tile(np.arange(4) * 30.0, (3, 1)) + 200.0  # rises 30 m per column eastwards
    space = build_space(terrain(elev), safety_height_m=25)
    g = space.graph
    assert g[0, 1] == pytest.approx(math.hypot(CELL, 30.0))
    assert g[4 + 1, 0] == pytest.approx(math.sqrt(2 * CELL ** 2 + 30.0 ** 2))


@pytest.mark.parametrize("connectivity", [8, 16])
def test_graph_matches_cell_by_cell_enumeration(connectivity: int) -> None:
    rng = np.random.default_rng(3)
    elev = rng.uniform(200, 400, size=(9, 11))
    elev[rng.random(elev.shape) < 0.05] = np.nan
    zones = [("a", box(2.3, 3.3, 3.6, 3.7)), ("b", box(6.2, 7.1, 6.4, 9.9))]
    space = build_space(terrain(elev), safety_height_m=30, no_fly=zones, ceiling_amsl_m=420,
                        connectivity=connectivity)
    g = space.graph.tocoo()
    got = {(int(u), int(v)): float(w) for u, v, w in zip(g.row, g.col, g.data)}
    want = reference_edges(space)
    assert got.keys() == want.keys()
    assert all(got[k] == pytest.approx(want[k]) for k in want)
    assert (space.graph != space.graph.T).nnz == 0


def test_no_diagonal_cuts_the_corner_of_a_blocked_cell() -> None:
    # Block only cell (1, 2): the diagonal (1,1) -> (2,2) passes its corner, so it is gone,
    # as are the knight moves that cross it.
    space = build_space(terrain(np.full((4, 4), 100.0)), safety_height_m=10,
                        no_fly=[("pole", box(1.4, 2.4, 1.6, 2.6))], connectivity=16)
    assert space.blocked.sum() == 1 and space.blocked[1, 2]
    g = space.graph.toarray()
    node = space.node
    assert g[node(1, 1), node(2, 2)] == 0 and g[node(2, 2), node(1, 1)] == 0
    assert g[node(0, 1), node(1, 3)] == 0  # knight (1, 2): crosses (0, 2) and (1, 2)
    assert g[node(1, 1), node(2, 3)] == 0  # knight (1, 2): crosses (1, 2) and (2, 2)
    assert g[node(2, 1), node(1, 2)] == 0  # into the blocked cell
    assert g[node(2, 1), node(2, 2)] == CELL  # beside it: free
    assert g[node(2, 1), node(3, 2)] > 0  # a diagonal away from it


def test_no_fly_zone_blocks_every_cell_it_touches() -> None:
    # A sliver covering a few percent of four cells blocks all four (all_touched).
    space = build_space(terrain(np.full((6, 6), 100.0)), safety_height_m=10,
                        no_fly=[("quarry", box(1.9, 1.9, 2.1, 2.1))])
    assert np.argwhere(space.nofly).tolist() == [[1, 1], [1, 2], [2, 1], [2, 2]]
    assert space.why_blocked(*centre(1, 1)) == "in no-fly zone 'quarry'"
    assert space.why_blocked(*centre(0, 0)) is None
    assert space.why_blocked(*centre(3, 3)) is None


def test_overlapping_zones_name_the_first() -> None:
    space = build_space(terrain(np.full((6, 6), 100.0)), safety_height_m=10,
                        no_fly=[("first", box(1, 1, 3, 3)), ("second", box(2, 2, 4, 4))])
    assert space.nofly.sum() == 7  # two 2 x 2 squares sharing cell (2, 2)
    assert space.why_blocked(*centre(2, 2)) == "in no-fly zone 'first'"
    assert space.why_blocked(*centre(3, 3)) == "in no-fly zone 'second'"


def test_ceiling_and_nodata_and_outside() -> None:
    elev = np.full((4, 4), 500.0)
    elev[0, 0] = 1076.0
    elev[3, 3] = np.nan
    space = build_space(terrain(elev), safety_height_m=40, ceiling_amsl_m=1000)
    assert np.argwhere(space.above_ceiling).tolist() == [[0, 0]]
    assert np.argwhere(space.nodata).tolist() == [[3, 3]]
    assert space.blocked.sum() == 2
    assert space.why_blocked(*centre(0, 0)) == \
        "above the ceiling: flight altitude 1116 m > ceiling 1000 m"
    assert space.why_blocked(*centre(3, 3)) == "on a DEM nodata hole"
    assert space.why_blocked(*centre(-1, 2)) == "outside the DEM"
    assert space.why_blocked(*centre(2, 4)) == "outside the DEM"
    assert space.why_blocked(*centre(1.5, 1.5)) is None
    assert np.isnan(space.altitude_m[3, 3])


def test_ceiling_checks_the_exact_point_too() -> None:
    # Cell (0, 1) itself is under the ceiling, but towards its high neighbour the bilinear
    # terrain rises above it.
    elev = np.array([[990.0, 940.0], [940.0, 940.0]])
    space = build_space(terrain(elev), safety_height_m=40, ceiling_amsl_m=1000)
    assert not space.blocked[0, 1]
    assert space.why_blocked(*centre(0, 1)) is None
    assert space.why_blocked(*centre(0, 0.55)).startswith("above the ceiling")


def test_point_altitude_falls_back_to_the_cell_next_to_nodata() -> None:
    elev = np.array([[100.0, 200.0], [np.nan, 300.0]])
    space = build_space(terrain(elev), safety_height_m=40)
    x, y = centre(0.2, 0.2)  # bilinear would need the nodata corner
    assert space.point_altitude_m(x, y)[0] == 140.0
    assert space.point_altitude_m(*centre(0, 0.5))[0] == pytest.approx(190.0)
    assert np.isnan(space.point_altitude_m(*centre(1, 0))[0])
    assert np.isnan(space.point_altitude_m(*centre(5, 5))[0])


def test_bad_inputs() -> None:
    with pytest.raises(MissionError, match="no-fly zone 'tiny'"):
        build_space(terrain(np.zeros((3, 3))), safety_height_m=10,
                    no_fly=[("tiny", box(0, 0, 1, 1)[:2])])
    with pytest.raises(ValueError, match="connectivity"):
        build_space(terrain(np.zeros((3, 3))), safety_height_m=10, connectivity=4)


def test_fingerprint_tracks_what_changes_distances() -> None:
    t = terrain(np.full((5, 5), 100.0))
    base = build_space(t, safety_height_m=40).fingerprint
    assert build_space(t, safety_height_m=40).fingerprint == base
    assert build_space(t, safety_height_m=50).fingerprint != base
    assert build_space(t, safety_height_m=40, connectivity=16).fingerprint != base
    assert build_space(t, safety_height_m=40, no_fly=[("z", box(1, 1, 2, 2))]).fingerprint != base


def test_shipped_dem_ceiling_blocks_the_ridges(repo_root: Path) -> None:
    t = load_terrain(repo_root / "dem" / "jacksboro.tif")
    space = build_space(t, safety_height_m=40, ceiling_amsl_m=1000)
    expected = t.valid & (t.peak_m + 40 > 1000)  # the DEM's highest ground in each cell
    assert expected.any() and (space.above_ceiling == expected).all()
    assert (space.above_ceiling >= (t.valid & (t.elevation_m + 40 > 1000))).all()
    rows, cols = space.shape
    g = space.graph
    assert g.shape == (rows * cols, rows * cols)
    free = ~space.blocked.ravel()
    # No edge touches a blocked cell, and most free cells keep all 8 moves.
    assert not np.diff(g.indptr)[~free].any()
    assert np.median(np.diff(g.indptr)[free]) == 8


# -- planning grids coarser than the DEM ------------------------------------------------------

def test_ceiling_is_tested_on_each_cells_highest_ground() -> None:
    elev = np.full((3, 3), 300.0)
    peak = elev.copy()
    peak[1, 1] = 350.0  # a crest between the centres
    space = build_space(Terrain.from_array(elev, x0_m=X0, y0_m=Y0, cell_m=CELL, peak_m=peak),
                        safety_height_m=40, ceiling_amsl_m=380)
    assert np.argwhere(space.blocked).tolist() == [[1, 1]]
    np.testing.assert_array_equal(space.altitude_m, 340.0)  # flown at h + H_safety
    assert space.why_blocked(*centre(1, 1)) == (
        "above the ceiling: flight altitude 390 m > ceiling 380 m (40 m over 350 m, the highest "
        "ground of its 50 m planning cell: a finer resolution_m may free it)")
    assert space.why_blocked(*centre(0, 0)) is None
    assert space.fingerprint != build_space(terrain(elev), safety_height_m=40,
                                            ceiling_amsl_m=380).fingerprint
    # On a coarse grid the altitudes are part of the cache key in their own right.
    higher = dataclasses.replace(space, altitude_m=space.altitude_m + 1.0)
    assert higher.fingerprint != space.fingerprint


def test_coarse_grid_closes_the_cells_of_a_spike_between_centres(spike_dem) -> None:
    path, _, _ = spike_dem
    coarse = build_space(load_terrain(path, resolution_m=50), safety_height_m=40,
                         ceiling_amsl_m=380)
    # Centre heights alone (300 m) would leave every cell open under 380 m.
    assert np.argwhere(coarse.above_ceiling).tolist() == [[5, 5], [5, 6]]
    assert coarse.why_blocked(*coarse.terrain.xy(5, 6)).startswith(
        "above the ceiling: flight altitude 540 m > ceiling 380 m (40 m over 500 m")
    # At the DEM's resolution nothing changes: only the spike's own cell is closed.
    native = build_space(load_terrain(path), safety_height_m=40, ceiling_amsl_m=380)
    assert np.argwhere(native.above_ceiling).tolist() == [[27, 30]]
    assert native.why_blocked(*native.terrain.xy(27, 30)) == \
        "above the ceiling: flight altitude 540 m > ceiling 380 m"


def test_plan_on_a_coarse_grid_goes_around_a_hidden_spike(spike_dem, tmp_path, monkeypatch) -> None:
    """End to end: the straight route over the spike would need 540 m under a 380 m ceiling;
    the coarse grid routes around it and the legs pass the checks on the native DEM."""
    from gcs_planner.mission import load_mission
    from gcs_planner.pipeline import plan_mission

    monkeypatch.setenv("GCS_PLANNER_CACHE", str(tmp_path / "cache"))
    path, _, _ = spike_dem
    coarse = load_terrain(path, resolution_m=50)
    (slat, slon), (tlat, tlon) = (coarse.to_latlon(*coarse.xy(5, c)) for c in (1, 10))
    mission_path = tmp_path / "spike.yaml"
    mission_path.write_text(
        f"name: spike\ndem: {path}\nsafety_height_m: 40\nceiling_amsl_m: 380\nresolution_m: 50\n"
        f"vehicles:\n  - {{name: uav1, lat: {slat:.8f}, lon: {slon:.8f}}}\n"
        f"tasks:\n  - {{name: t1, lat: {tlat:.8f}, lon: {tlon:.8f}}}\n")
    result = plan_mission(load_mission(mission_path), end="land")
    assert result.report.passed, result.report.to_text()
    assert result.terrain.cell_m == 10  # checked against the native DEM
    (route,) = result.routes
    assert route.min_clearance_m >= 40 - 0.5
    wp = np.array([[w.x_m, w.y_m, w.alt_amsl_m] for w in route.waypoints])
    assert wp[:, 2].max() <= 380
    row, col = coarse.rowcol(route.path_xyz[:, 0], route.path_xyz[:, 1])
    assert not result.space.blocked[row, col].any()
