"""Stitching: routes become few waypoints whose straight legs keep the flight envelope.

The checks here re-fly every leg with a test-local sampler (bilinear heights computed from
the raw grid, not by the stitcher's code) at an eighth of a cell.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from gcs_planner.errors import PlanningError
from gcs_planner.mission import NoFlyZone
from gcs_planner.oracle import compute_oracle
from gcs_planner.space import build_space
from gcs_planner.stitch import CLEARANCE_TOLERANCE_M, FlightEnvelope, stitch_routes
from gcs_planner.terrain import Terrain

CELL_M = 50.0
H_M = 40.0
X0, Y0 = 500_000.0, 4_000_000.0


def bilinear(elev: np.ndarray, x: np.ndarray, y: np.ndarray, cell_m: float = CELL_M) -> np.ndarray:
    """Independent bilinear interpolation between cell centres (edges clamped)."""
    rows, cols = elev.shape
    fc = np.clip((x - X0) / cell_m - 0.5, 0, cols - 1)
    fr = np.clip((Y0 - y) / cell_m - 0.5, 0, rows - 1)
    c0 = np.minimum(fc.astype(int), cols - 2)
    r0 = np.minimum(fr.astype(int), rows - 2)
    u, v = fc - c0, fr - r0
    return ((1 - u) * (1 - v) * elev[r0, c0] + u * (1 - v) * elev[r0, c0 + 1]
            + (1 - u) * v * elev[r0 + 1, c0] + u * v * elev[r0 + 1, c0 + 1])


def fly(elev: np.ndarray, route, step_m: float = CELL_M / 8, cell_m: float = CELL_M):
    """Sample every leg of a stitched route: (x, y, z, ground) along the whole flight."""
    pts = np.array([[w.x_m, w.y_m, w.alt_amsl_m] for w in route.waypoints])
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        n = max(2, int(np.ceil(np.hypot(*(b[:2] - a[:2])) / step_m)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        p = a + t * (b - a)
        out.append(np.column_stack([p, bilinear(elev, p[:, 0], p[:, 1], cell_m)]))
    return np.vstack(out)


def ridge_terrain(rows: int = 60, cols: int = 80) -> np.ndarray:
    """A north-south ridge (300 m high) across a valley floor at 200 m, plus roughness."""
    rng = np.random.default_rng(7)
    c = np.arange(cols)[None, :]
    r = np.arange(rows)[:, None]
    ridge = 300.0 * np.exp(-((c - 40) / 6.0) ** 2) * (0.7 + 0.3 * np.cos(r / 9.0))
    return 200.0 + ridge + rng.normal(0, 3.0, (rows, cols))


def xy_of(terrain: Terrain, row: float, col: float) -> tuple[float, float]:
    return X0 + (col + 0.5) * CELL_M, Y0 - (row + 0.5) * CELL_M


def setup(elev, points_rc, *, no_fly=(), ceiling=None, max_agl=120.0, K=1, routes=None):
    terrain = Terrain.from_array(elev, x0_m=X0, y0_m=Y0, cell_m=CELL_M)
    zones_xy = [(name, np.asarray(poly, float)) for name, poly in no_fly]
    space = build_space(terrain, safety_height_m=H_M, no_fly=zones_xy, ceiling_amsl_m=ceiling)
    pts = np.array([xy_of(terrain, r, c) for r, c in points_rc])
    names = [f"start{k}" for k in range(K)] + [f"t{i}" for i in range(len(pts) - K)]
    oracle = compute_oracle(space, pts, names, cache=False, progress=False)
    zones = []
    for name, poly in zones_xy:
        lat, lon = terrain.to_latlon(poly[:, 0], poly[:, 1])
        zones.append(NoFlyZone(name, tuple(zip(lat, lon))))
    mission = SimpleNamespace(vehicles=tuple(SimpleNamespace(name=f"uav{k}") for k in range(K)),
                              tasks=tuple(SimpleNamespace(name=n) for n in names[K:]),
                              max_agl_m=max_agl, no_fly=tuple(zones))
    sol = SimpleNamespace(routes=routes or [list(range(K, len(pts)))])
    return terrain, space, oracle, mission, sol


def assert_safe(elev, route, max_agl=120.0):
    f = fly(elev, route)
    clearance = f[:, 2] - f[:, 3]
    assert clearance.min() >= H_M - CLEARANCE_TOLERANCE_M - 1e-6
    assert clearance.max() <= max_agl
    assert route.min_clearance_m <= clearance.min() + 1e-6   # reported figure is a bound
    return clearance


def test_ridge_crossing_is_safe_and_sparse():
    elev = ridge_terrain()
    terrain, space, oracle, mission, sol = setup(elev, [(30, 5), (10, 75), (50, 70)])
    (route,) = stitch_routes(oracle, space, sol, mission, closed=False)
    assert_safe(elev, route)
    assert route.tasks == ["t0", "t1"]
    assert [w.task for w in route.waypoints if w.task] == ["home", "t0", "t1"]
    # Tasks are waypoints exactly at their positions.
    for w in route.waypoints:
        if w.task and w.task != "home":
            i = oracle.names.index(w.task)
            assert np.hypot(w.x_m - oracle.points_xy[i, 0], w.y_m - oracle.points_xy[i, 1]) < 1e-6
    # Far fewer waypoints than grid cells on the path.
    assert len(route.waypoints) < len(route.path_xyz) / 3
    assert route.length_m > 0


def test_flat_ground_needs_only_the_ends():
    elev = np.full((30, 30), 150.0)
    terrain, space, oracle, mission, sol = setup(elev, [(3, 3), (25, 20)])
    (route,) = stitch_routes(oracle, space, sol, mission, closed=False)
    assert len(route.waypoints) == 2
    assert route.min_clearance_m == pytest.approx(H_M)
    assert route.waypoints[-1].alt_amsl_m == pytest.approx(150.0 + H_M)


def test_no_fly_zone_is_never_entered():
    elev = np.full((40, 40), 100.0) + np.random.default_rng(1).normal(0, 2, (40, 40))
    x, y = xy_of(None, 20, 20)
    square = [[x - 300, y - 300], [x + 300, y - 300], [x + 300, y + 300], [x - 300, y + 300]]
    terrain, space, oracle, mission, sol = setup(elev, [(20, 2), (20, 37)],
                                                 no_fly=[("box", square)])
    (route,) = stitch_routes(oracle, space, sol, mission, closed=False)
    assert_safe(elev, route)
    f = fly(elev, route, step_m=1.0)
    assert not MplPath(np.array(square)).contains_points(f[:, :2]).any()
    assert len(route.waypoints) <= 6


def test_closed_route_returns_home_and_counts_the_leg():
    elev = ridge_terrain()
    _, space, oracle, mission, sol = setup(elev, [(30, 5), (20, 60)])
    (open_r,) = stitch_routes(oracle, space, sol, mission, closed=False)
    (closed_r,) = stitch_routes(oracle, space, sol, mission, closed=True)
    home = closed_r.waypoints[0]
    assert closed_r.waypoints[-1].task == "home"
    assert (closed_r.waypoints[-1].x_m, closed_r.waypoints[-1].y_m) == (home.x_m, home.y_m)
    assert closed_r.length_m > 1.8 * open_r.length_m
    assert_safe(elev, closed_r)


def test_ceiling_and_max_agl_hold():
    elev = ridge_terrain()
    # The ceiling blocks the ridge's high middle: the route must go round its low ends.
    ceiling = 200.0 + 0.85 * 300.0 + H_M
    _, space, oracle, mission, sol = setup(elev, [(30, 5), (30, 75)], ceiling=ceiling,
                                           max_agl=90.0)
    (route,) = stitch_routes(oracle, space, sol, mission, closed=False)
    assert_safe(elev, route, max_agl=90.0)
    assert max(w.alt_amsl_m for w in route.waypoints) <= ceiling


def test_follow_terrain_needs_fewer_waypoints_at_constant_height():
    elev = ridge_terrain()
    _, space, oracle, mission, sol = setup(elev, [(30, 5), (10, 75), (50, 70)])
    (amsl,) = stitch_routes(oracle, space, sol, mission, closed=False)
    (terr,) = stitch_routes(oracle, space, sol, mission, closed=False, follow_terrain=True)
    assert len(terr.waypoints) < len(amsl.waypoints)
    for w in terr.waypoints:
        assert w.alt_amsl_m - w.ground_m == pytest.approx(H_M)


def test_several_vehicles_and_an_idle_one():
    elev = ridge_terrain()
    pts = [(5, 5), (55, 5), (1, 1), (10, 70), (50, 70), (30, 30)]
    _, space, oracle, mission, _ = setup(elev, pts, K=3)
    sol = SimpleNamespace(routes=[[4, 3], [5], []])
    routes = stitch_routes(oracle, space, sol, mission, closed=False)
    assert [r.tasks for r in routes] == [["t1", "t0"], ["t2"], []]
    assert len(routes[2].waypoints) == 1 and routes[2].length_m == 0
    for r in routes[:2]:
        assert_safe(elev, r)


def test_routes_can_end_at_another_node_than_their_start():
    # A re-plan: uav0 is mid-flight at node 0, its home is node 3 (past the tasks); uav1 has
    # no task left and still gets its safe flight home.
    elev = ridge_terrain()
    pts = [(30, 20), (40, 60), (10, 70), (30, 5), (55, 70)]
    _, space, oracle, mission, _ = setup(elev, pts, K=2)
    mission.tasks = mission.tasks[:1]                 # node 2 is the only task
    sol = SimpleNamespace(routes=[[2], []])
    a, b = stitch_routes(oracle, space, sol, mission, closed=True, ends=[3, 4])
    assert [w.task for w in a.waypoints if w.task] == ["home", "t0", "home"]
    assert (a.waypoints[-1].x_m, a.waypoints[-1].y_m) == tuple(oracle.points_xy[3])
    assert b.tasks == [] and (b.waypoints[-1].x_m, b.waypoints[-1].y_m) == tuple(
        oracle.points_xy[4])
    assert b.waypoints[-1].task == "home" and len(b.waypoints) >= 2
    for r in (a, b):
        assert_safe(elev, r)
    # Ending where it starts, an idle vehicle has no leg at all (as before).
    (_, idle) = stitch_routes(oracle, space, sol, mission, closed=True, ends=[3, 1])
    assert len(idle.waypoints) == 1


def test_profile_matches_dense_sampling():
    """The exact piecewise test finds the true worst point of random legs."""
    rng = np.random.default_rng(3)
    elev = 300.0 + rng.normal(0, 25.0, (20, 20))
    terrain = Terrain.from_array(elev, x0_m=X0, y0_m=Y0, cell_m=CELL_M)
    space = build_space(terrain, safety_height_m=H_M)
    env = FlightEnvelope(space, max_agl_m=500.0)
    a = np.column_stack([rng.uniform(X0, X0 + 1000, 30), rng.uniform(Y0 - 1000, Y0, 30)])
    b = np.column_stack([rng.uniform(X0, X0 + 1000, 30), rng.uniform(Y0 - 1000, Y0, 30)])
    za, zb = rng.uniform(350, 450, 30), rng.uniform(350, 450, 30)
    p = env.profile(a, za, b, zb)
    t = np.linspace(0, 1, 20001)[None, :]
    x, y = a[:, :1] + t * (b[:, :1] - a[:, :1]), a[:, 1:] + t * (b[:, 1:] - a[:, 1:])
    clear = za[:, None] + t * (zb - za)[:, None] - bilinear(elev, x, y)
    assert np.allclose(p.clearance_m, clear.min(axis=1), atol=0.02)   # 5 cm sampling
    assert np.allclose(p.agl_m, clear.max(axis=1), atol=0.02)
    assert (p.clearance_m <= clear.min(axis=1) + 1e-9).all()


def test_too_low_agl_limit_is_a_planning_error():
    elev = ridge_terrain()
    _, space, oracle, mission, sol = setup(elev, [(30, 5), (30, 75)], max_agl=40.2)
    with pytest.raises(PlanningError, match="max_agl_m"):
        stitch_routes(oracle, space, sol, mission, closed=False)


def test_altitude_layer_raises_the_floor_under_the_same_agl_limit():
    elev = ridge_terrain()
    _, space, oracle, mission, sol = setup(elev, [(30, 5), (10, 75), (50, 70)])
    (base,) = stitch_routes(oracle, space, sol, mission, closed=False)
    (high,) = stitch_routes(oracle, space, sol, mission, closed=False, layers_m={"uav0": 20.0})
    c = fly(elev, high)
    clearance = c[:, 2] - c[:, 3]
    assert clearance.min() >= H_M + 20.0 - CLEARANCE_TOLERANCE_M - 1e-6
    assert clearance.max() <= 120.0
    assert high.waypoints[-1].alt_amsl_m >= base.waypoints[-1].alt_amsl_m + 20.0 - 1e-6


def test_a_dem_hole_is_never_crossed():
    elev = np.full((40, 40), 120.0) + np.random.default_rng(2).normal(0, 2, (40, 40))
    elev[8:32, 18:22] = np.nan                      # a void between start and task
    _, space, oracle, mission, sol = setup(elev, [(20, 3), (20, 36)])
    (route,) = stitch_routes(oracle, space, sol, mission, closed=False)
    f = fly(np.where(np.isnan(elev), 1e9, elev), route, step_m=5.0)   # any hole sample shows
    assert (f[:, 3] < 1e8).all()
    assert route.min_clearance_m >= H_M - CLEARANCE_TOLERANCE_M


def test_checked_against_a_finer_dem_than_the_planning_grid():
    """Planning on a coarse grid must not hide a narrow peak of the real DEM."""
    fine = np.full((80, 80), 200.0) + np.random.default_rng(4).normal(0, 1.0, (80, 80))
    fine[39:41, 39:41] += 80.0                       # a 50 m knoll astride 4 coarse cells
    coarse = fine.reshape(40, 2, 40, 2).mean(axis=(1, 3))
    fine_t = Terrain.from_array(fine, x0_m=X0, y0_m=Y0, cell_m=CELL_M / 2)
    _, space, oracle, mission, sol = setup(coarse, [(20, 2), (20, 37)])
    (route,) = stitch_routes(oracle, space, sol, mission, closed=False, terrain=fine_t)
    f = fly(fine, route, step_m=CELL_M / 16, cell_m=CELL_M / 2)
    assert (f[:, 2] - f[:, 3]).min() >= H_M - CLEARANCE_TOLERANCE_M - 1e-6
    (blind,) = stitch_routes(oracle, space, sol, mission, closed=False)
    g = fly(fine, blind, step_m=CELL_M / 16, cell_m=CELL_M / 2)
    assert (g[:, 2] - g[:, 3]).min() < H_M - 5.0      # the coarse grid alone would clip it
