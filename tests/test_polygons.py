"""No-fly zones with holes: a hole is flyable in the configuration space, the stitcher's
segment test, the pre-flight check and the ``.plan`` exclusion fences."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from gcs_planner import items as mi
from gcs_planner.checks import VehicleMission, _fence_zones, run_checks
from gcs_planner.mission import NoFlyZone
from gcs_planner.missionfiles import plan_dict, read_plan, write_plan
from gcs_planner.polygons import PolygonXY, hole_free_pieces, segments_touch
from gcs_planner.space import build_space
from test_checks import X0, Y0, flat, latlon, mission_items, mission_of, terrain_of

# x east, y south of the grid's north-west corner (m): a 1200 m square with a 400 m hole.
OUTER_M = [(400, 400), (1600, 400), (1600, 1600), (400, 1600)]
HOLE_M = [(800, 800), (1200, 800), (1200, 1200), (800, 1200)]


def metric(ring):
    return np.array([(X0 + x, Y0 - y) for x, y in ring], dtype=float)


def donut() -> PolygonXY:
    return PolygonXY(metric(OUTER_M), (metric(HOLE_M),))


def test_a_point_or_segment_in_the_hole_is_outside_the_zone() -> None:
    zone = donut()
    px, py = metric([(1000, 1000), (600, 1000), (2000, 1000)]).T
    assert zone.contains(px, py).tolist() == [False, True, False]
    a = metric([(900, 900), (900, 900), (1700, 300)])
    b = metric([(1100, 1100), (1500, 1000), (1700, 1700)])
    assert zone.crossed_by(a, b).tolist() == [False, True, False]
    # The same segment against the zone without its hole.
    assert PolygonXY.of(metric(OUTER_M)).crossed_by(a[:1], b[:1]).tolist() == [True]


def test_segments_crossing_touching_or_inside_a_square_cross_it() -> None:
    square = PolygonXY.of(np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float))
    a = np.array([[-5, 5], [2, 2], [-5, -5], [-5, 12], [-1, 11], [-5, 10], [10, 10]], float)
    b = np.array([[15, 5], [3, 3], [-1, -1], [15, 12], [1, 9], [-1, 10], [12, 12]], float)
    # Through it, inside it, beside it, above it, across a corner, on the line of an edge
    # short of it, and from a corner out.
    assert square.crossed_by(a, b).tolist() == [True, True, False, False, True, False, True]


@pytest.mark.parametrize("ab, pq, touch", [
    (((0, 0), (4, 4)), ((0, 4), (4, 0)), True),     # crossing
    (((0, 0), (2, 2)), ((2, 2), (5, 0)), True),     # sharing an end
    (((0, 0), (4, 0)), ((2, 0), (2, 3)), True),     # one end on the other (a T)
    (((0, 0), (4, 0)), ((3, 0), (6, 0)), True),     # collinear, overlapping
    (((0, 0), (2, 0)), ((3, 0), (6, 0)), False),    # collinear, apart
    (((0, 0), (4, 0)), ((0, 1), (4, 1)), False),    # parallel
    (((0, 0), (4, 0)), ((5, -1), (5, 1)), False),   # on the line beyond the end
])
def test_segments_touch_counts_touching_as_meeting(ab, pq, touch) -> None:
    a, b, p, q = (np.array(v, dtype=float) for v in (*ab, *pq))
    assert bool(segments_touch(a, b, p, q)) is touch
    assert bool(segments_touch(p, q, a, b)) is touch        # either way round
    assert bool(segments_touch(b, a, q, p)) is touch


@pytest.mark.parametrize("seed", range(4))
def test_hole_free_pieces_cover_exactly_the_holed_polygon(seed) -> None:
    rng = np.random.default_rng(seed)
    outer = shapely.Point(0, 0).buffer(10.0, quad_segs=8)
    holes = []
    while len(holes) < 3:  # disjoint holes well inside
        c = rng.uniform(-6, 6, 2)
        h = shapely.Point(*c).buffer(rng.uniform(0.5, 2.0), quad_segs=4)
        if outer.buffer(-0.5).contains(h) and not any(h.buffer(0.3).intersects(o) for o in holes):
            holes.append(h)
    holed = shapely.Polygon(outer.exterior.coords, [h.exterior.coords for h in holes])
    pieces = [shapely.Polygon(p) for p in hole_free_pieces(
        np.asarray(outer.exterior.coords), [np.asarray(h.exterior.coords) for h in holes])]
    assert all(p.is_valid and not p.interiors for p in pieces)
    assert sum(p.area for p in pieces) == pytest.approx(holed.area, rel=1e-12)
    assert shapely.union_all(pieces).symmetric_difference(holed).area < 1e-9
    assert hole_free_pieces(np.asarray(outer.exterior.coords)) and \
        len(hole_free_pieces(np.asarray(outer.exterior.coords))) == 1


def test_hole_cells_are_free_in_the_configuration_space() -> None:
    t = terrain_of(flat())
    space = build_space(t, safety_height_m=40, no_fly=[("donut", donut())])
    row, col = t.rowcol(*metric([(1000, 1000), (600, 1000), (1000, 500)]).T)
    assert space.nofly[row, col].tolist() == [False, True, True]
    assert space.why_blocked(X0 + 1000, Y0 - 1000) is None
    assert space.why_blocked(X0 + 600, Y0 - 1000) == "in no-fly zone 'donut'"
    # Hole cells touched by the hole's edge are blocked (all_touched), the others free.
    r0, c0 = t.rowcol(*metric([(810, 810)]).T)
    r1, c1 = t.rowcol(*metric([(1190, 1190)]).T)
    inner = space.nofly[int(r0[0]) + 1:int(r1[0]), int(c0[0]) + 1:int(c1[0])]
    assert inner.size and not inner.any()


def donut_zone(t) -> NoFlyZone:
    return NoFlyZone("donut", tuple(latlon(t, x, y) for x, y in OUTER_M),
                     (tuple(latlon(t, x, y) for x, y in HOLE_M),))


def test_check_passes_a_flight_inside_the_hole_and_fails_one_leaving_it() -> None:
    t = terrain_of(flat())
    zone = donut_zone(t)
    inside = mission_items(t, (1000, 1000), [(900, 900, 60), (1100, 1100, 60)], end=mi.Command.NAV_LAND)
    report = run_checks([VehicleMission("uav1", inside)], t, mission_of(no_fly=(zone,)))
    assert not report.failed("no_fly"), report.to_text()
    leaving = mission_items(t, (1000, 1000), [(900, 900, 60), (1000, 1800, 60)], end=mi.Command.NAV_LAND)
    report = run_checks([VehicleMission("uav1", leaving)], t, mission_of(no_fly=(zone,)))
    (fail,) = report.failed("no_fly")
    assert fail.item == 3 and "donut" in fail.message
    # Inside for y in 1200..1600 of the leg (900, 900) -> (1000, 1800).
    assert fail.value == pytest.approx(400.0 * np.hypot(100, 900) / 900, abs=0.5)


def test_plan_fence_of_a_holed_zone_leaves_the_hole_flyable(tmp_path) -> None:
    t = terrain_of(flat())
    zone = donut_zone(t)
    items = mission_items(t, (1000, 1000), [(900, 900, 60), (1100, 1100, 60)], end=mi.Command.NAV_LAND)
    path = write_plan(tmp_path / "uav1.plan", items, no_fly=[zone])
    fence = read_plan(path).fence
    assert len(fence.polygons) >= 2 and not any(p.inclusion for p in fence.polygons)
    pieces = [shapely.Polygon([(lon, lat) for lat, lon in p.polygon]) for p in fence.polygons]
    holed = shapely.Polygon([(lon, lat) for lat, lon in zone.polygon],
                            [[(lon, lat) for lat, lon in zone.holes[0]]])
    assert shapely.union_all(pieces).symmetric_difference(holed).area < 1e-12
    # The checker flies the plan against its own fence alone: the hole is no exclusion.
    report = run_checks([VehicleMission("uav1", items, fence=fence)], t, None, min_clearance_m=30)
    assert not report.failed("no_fly"), report.to_text()
    # With the mission, the pieces are recognised as its zone (not checked twice).
    assert _fence_zones(fence, t, mission_of(no_fly=(zone,))) == ([], [])
    assert plan_dict(items, no_fly=[zone])["geoFence"]["polygons"] == \
        [{"inclusion": False, "polygon": p.tolist(), "version": 1}
         for p in hole_free_pieces(zone.polygon, zone.holes)]


def test_touching_and_overlapping_zones_block_their_union() -> None:
    """Zones that share an edge or overlap: every cell of the union is blocked, the first
    zone named wins where they overlap, and a leg along the shared edge touches both."""
    t = terrain_of(flat())
    west = metric([(400, 400), (1000, 400), (1000, 1000), (400, 1000)])
    east = metric([(1000, 400), (1600, 400), (1600, 1000), (1000, 1000)])   # shares x = 1000
    over = metric([(800, 800), (1200, 800), (1200, 1400), (800, 1400)])    # overlaps both
    space = build_space(t, safety_height_m=40, no_fly=[("west", west), ("east", east),
                                                       ("over", over)])
    row, col = t.rowcol(*metric([(700, 700), (1300, 700), (900, 900), (1000, 1300)]).T)
    assert [space.zone_names[i] for i in space.zone_index[row, col]] == ["west", "east", "west", "over"]
    union = shapely.union_all([shapely.Polygon(p) for p in (west, east, over)])
    centres = np.column_stack(t.xy(*np.indices(t.shape).reshape(2, -1)))
    inside = shapely.contains_xy(union, centres[:, 0], centres[:, 1]).reshape(t.shape)
    assert space.nofly[inside].all()
    a, b = metric([(1000, 300)]), metric([(1000, 1100)])
    assert PolygonXY.of(west).crossed_by(a, b).tolist() == [True]
    assert PolygonXY.of(east).crossed_by(a, b).tolist() == [True]
