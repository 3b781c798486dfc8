"""Routes -> one dense 3D path per vehicle -> few waypoints that are provably terrain-safe.

The oracle gives, for each leg of a route, a grid path flown at ``z = h + H_safety`` (paper,
Section III).  The autopilot does not fly that staircase: it flies straight 3D lines between
mission waypoints with the altitude interpolated linearly.  :func:`stitch_routes` therefore
joins each route's oracle paths (start -> t1 -> t2 ... and, for closed routes, back to the
start) and keeps a waypoint only where the straight line would otherwise break the flight
envelope.  A straight leg is accepted only if, *everywhere along it* (not only at samples):

* its clearance above the terrain is at least ``H_safety - tolerance_m``;
* its height above ground stays at most ``max_agl_m`` (the legal limit, 120 m by default);
* it stays under the ceiling AMSL;
* it enters no blocked cell of the configuration space (no-fly, above ceiling, nodata) and
  crosses no no-fly polygon edge.

**Exact envelope test.**  The terrain is :meth:`Terrain.height`: the DEM's own surface,
bilinear between its pixel centres (in its own CRS when the planning grid was resampled
from it).  A leg is cut at every crossing of those pixel-centre lines
(:meth:`Terrain.crossings`) and of the planning grid's cell edges, so that each piece lies
inside one bilinear patch and one planning cell.  On such a piece ``h(t) - z(t)`` is exactly
a quadratic in the leg parameter ``t``; fitting it through the piece's two ends and its
midpoint and taking its vertex gives the true highest and lowest terrain relative to the leg
within the patch, so no ridge between samples is missed (:meth:`Terrain.profile`, compiled:
the stitcher tests thousands of candidate legs).

**Simplification** (greedy farthest reach, Imai-Iri style on a polyline with an envelope
predicate): from the current waypoint, candidate end points ``a + 1, a + 2, a + 4, ...`` of
the dense path are tested in one vectorised batch (galloping), then the boundary between the
last feasible and first infeasible candidate is found by bisection down to a small window
whose candidates are tested in one batch (the farthest feasible one wins).  Tasks (and the
start, and the home point of a closed route) are anchors: every anchor is a waypoint at the
exact task position.

**Altitudes.**  Waypoints start from the oracle's ``h + H_safety``.  Two adjustments, both
only upward and never above ``max_agl_m``:

1. *Lift*: a dense grid step can itself dip below the floor (a diagonal step over a saddle
   runs up to ``(b + c - a - d) / 4`` lower than its ends on bilinear terrain); both ends of
   such a step are raised by its deficit, so the dense path is always a feasible fallback.
2. *Raise*: a leg that fails only on clearance may end higher, if that lets it clear the
   crest while the end stays within ``raise_agl_m`` above ground (default halfway between
   ``H_safety`` and ``max_agl_m``).  The lowest such end altitude is found by Newton's method
   on the concave clearance function, then verified exactly.  Anchors (tasks) keep their
   altitude, so tasks are visited at ``h + H_safety`` (plus any lift).

**Variants.**  ``follow_terrain`` (missions in MAV_FRAME 10: the autopilot holds the height
above ground) keeps every waypoint at ``h + H_safety`` and only obstacles and the ceiling
bound a leg.  ``layers_m`` (deconfliction by altitude layers) flies a vehicle ``layer``
higher with the floor raised by as much, under the same ``max_agl_m``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import PlanningError
from .polygons import PolygonXY, ZoneShape

if TYPE_CHECKING:
    from .mission import Mission, Vehicle
    from .oracle import DistanceOracle
    from .planners import Solution
    from .space import ConfigSpace
    from .terrain import Terrain

__all__ = ["CLEARANCE_TOLERANCE_M", "Waypoint", "StitchedRoute", "FlightEnvelope",
           "stitch_routes"]

#: How far under ``H_safety`` the stitcher lets a leg go.  Half of the pre-flight check's
#: default tolerance (1 m), so that rounding in the written files never fails a check.
CLEARANCE_TOLERANCE_M = 0.5
#: Margin kept under ``max_agl_m`` for the same reason.
AGL_MARGIN_M = 0.5
#: Candidates tested per vectorised batch while galloping (a + 1, a + 2, ..., a + 2**k).
_GALLOP_BATCH = 4
#: Largest bracket (in dense points) searched in one batch rather than by bisection.
_WINDOW = 48


@dataclass
class Waypoint:
    """One waypoint of a stitched route.

    Attributes
    ----------
    x_m, y_m : float
        Position in the terrain's metric CRS.
    lat_deg, lon_deg : float
        The same position, WGS84.
    alt_amsl_m : float
        Flight altitude above mean sea level.
    ground_m : float
        Terrain height AMSL under the waypoint (bilinear).
    task : str or None
        The task visited here, ``"home"`` for the start (and the end of a closed route),
        None for an intermediate waypoint.
    """

    x_m: float
    y_m: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ground_m: float
    task: str | None


@dataclass
class StitchedRoute:
    """A vehicle's route as flyable waypoints.

    Attributes
    ----------
    vehicle : Vehicle
    tasks : list of str
        Task names in visiting order.
    path_xyz : ndarray (P, 3)
        The dense oracle path (x, y, z AMSL) the waypoints simplify.
    waypoints : list of Waypoint
        First = the start (home); each task exactly at its position; for a closed route the
        last is home again.  A vehicle without tasks has only its home waypoint.
    length_m : float
        3D length of the waypoint polyline, as flown.
    min_clearance_m : float
        Smallest height of any leg above the terrain (exact over the bilinear DEM); NaN when
        there is no leg.
    max_agl_m : float
        Largest height above ground of any leg; NaN when there is no leg.
    """

    vehicle: Vehicle
    tasks: list[str]
    path_xyz: np.ndarray
    waypoints: list[Waypoint]
    length_m: float
    min_clearance_m: float
    max_agl_m: float


@dataclass
class _Profile:
    """Exact extremes of straight legs over the terrain (arrays, one entry per leg)."""

    clearance_m: np.ndarray     # min over the leg of z - h
    clearance_t: np.ndarray     # leg parameter where it is reached
    agl_m: np.ndarray           # max over the leg of z - h
    forbidden: np.ndarray       # crosses a blocked cell, a no-fly polygon or nodata


class FlightEnvelope:
    """The volume a straight leg must stay in, and the exact test of legs against it.

    Parameters
    ----------
    space : ConfigSpace
        Blocked cells (no-fly, ceiling, nodata) on the planning grid.
    terrain : Terrain, optional
        The terrain legs are checked against; default ``space.terrain``.  Pass the DEM at
        its native resolution when planning on a coarser grid.
    max_agl_m : float
        Highest allowed height above ground.
    tolerance_m : float
        Allowed shortfall under ``space.safety_height_m``.
    no_fly_xy : sequence of PolygonXY or ndarray (V, 2)
        No-fly polygons (with their holes) in metres, for the exact segment-polygon test.
    raise_agl_m : float, optional
        Highest height above ground a waypoint may be raised to; default halfway between
        ``H_safety`` and ``max_agl_m``.
    follow_terrain : bool
        Legs are flown at a height above ground interpolated between the waypoints (MAVLink
        terrain frame): clearance and AGL hold by construction, only obstacles and the
        ceiling (``h + H_safety`` along the leg) constrain a leg.
    layer_m : float
        An altitude layer above ``H_safety`` (separation by altitude): the vehicle flies at
        ``h + H_safety + layer_m`` and the floor rises with it; ``max_agl_m`` stays.
    """

    def __init__(self, space: ConfigSpace, *, terrain: Terrain | None = None,
                 max_agl_m: float = 120.0, tolerance_m: float = CLEARANCE_TOLERANCE_M,
                 no_fly_xy: Sequence[ZoneShape] = (), raise_agl_m: float | None = None,
                 follow_terrain: bool = False, layer_m: float = 0.0) -> None:
        self.space = space
        self.follow_terrain = bool(follow_terrain)
        self.terrain = terrain if terrain is not None else space.terrain
        self.safety_height_m = float(space.safety_height_m) + float(layer_m)
        self.floor_m = self.safety_height_m - float(tolerance_m)
        self.max_agl_m = float(max_agl_m) - AGL_MARGIN_M
        if self.max_agl_m <= self.safety_height_m:
            raise PlanningError(
                f"max_agl_m ({max_agl_m:g} m) must exceed the flight height "
                f"({self.safety_height_m:g} m: safety_height_m plus any altitude layer) by "
                f"more than {AGL_MARGIN_M} m: raise max_agl_m or lower safety_height_m")
        self.ceiling_amsl_m = (math.inf if space.ceiling_amsl_m is None
                               else float(space.ceiling_amsl_m))
        if raise_agl_m is None:
            raise_agl_m = 0.5 * (self.safety_height_m + self.max_agl_m)
        self.raise_agl_m = min(float(raise_agl_m), self.max_agl_m)
        self.no_fly_xy = [PolygonXY.of(p) for p in no_fly_xy]

    # -- the exact test ------------------------------------------------------------------

    def profile(self, a_xy: np.ndarray, za: np.ndarray, b_xy: np.ndarray,
                zb: np.ndarray) -> _Profile:
        """Exact clearance extremes and obstacle hits of straight legs (vectorised).

        The terrain's compiled :meth:`Terrain.profile` (pieces between its quadratic lines
        and the planning grid's cell edges) gives the extremes and the blocked, off-grid and
        nodata hits; the no-fly polygons are tested exactly here.

        Parameters
        ----------
        a_xy, b_xy : ndarray (n, 2)
            Leg ends, metres.
        za, zb : ndarray (n,)
            Altitudes AMSL at the ends.
        """
        a = np.atleast_2d(np.asarray(a_xy, dtype=np.float64))
        b = np.atleast_2d(np.asarray(b_xy, dtype=np.float64))
        clearance, clearance_t, agl, forbidden = self.terrain.profile(
            a, za, b, zb, blocked=(self.space.blocked, self.space.terrain.transform))
        box_lo, box_hi = np.minimum(a, b), np.maximum(a, b)
        for poly in self.no_fly_xy:
            pmin, pmax = poly.bounds
            # The blocked cells already cover each zone; the exact test is for the legs
            # that come near one (a corner touched between cell centres).
            near = np.flatnonzero(((box_lo <= pmax) & (box_hi >= pmin)).all(axis=1)
                                  & ~forbidden)
            if near.size:
                forbidden[near] |= poly.crossed_by(a[near], b[near])
        return _Profile(clearance_m=clearance, clearance_t=clearance_t, agl_m=agl,
                        forbidden=forbidden)

    # -- feasibility with the end altitude free to rise ------------------------------------

    def fits(self, p: _Profile, za: np.ndarray, zb: np.ndarray) -> np.ndarray:
        """Whether legs with profile ``p`` and end altitudes ``za``, ``zb`` are flyable."""
        return (~p.forbidden & (p.clearance_m >= self.floor_m) & (p.agl_m <= self.max_agl_m)
                & (np.maximum(za, zb) <= self.ceiling_amsl_m))

    def reach(self, a_xy: np.ndarray, za: float, b_xy: np.ndarray, zb: np.ndarray,
              ground_b: np.ndarray, can_raise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Test legs from one point to many; raise ends that fail only on clearance.

        Returns
        -------
        (ok, z_end) : bool and float arrays (n,)
            Which legs are flyable and the end altitude that makes them so.
        """
        n = len(b_xy)
        a = np.broadcast_to(np.asarray(a_xy, dtype=np.float64), (n, 2))
        za_arr = np.full(n, float(za))
        zb = np.array(zb, dtype=np.float64)
        if self.follow_terrain:
            # With za = zb = 0 the "clearance" is minus the highest ground under the leg.
            p = self.profile(a, 0.0, b_xy, 0.0)
            return (~p.forbidden & (self.safety_height_m - p.clearance_m
                                    <= self.ceiling_amsl_m)), zb
        p = self.profile(a, za_arr, b_xy, zb)
        ok = self.fits(p, za_arr, zb)
        # Newton on the concave, increasing clearance(zb): from below it never overshoots.
        todo = (~ok & can_raise & ~p.forbidden & (p.clearance_m < self.floor_m)
                & (p.agl_m <= self.max_agl_m))
        cap = np.minimum(ground_b + self.raise_agl_m, self.ceiling_amsl_m)
        for _ in range(8):
            if not todo.any():
                break
            idx = np.nonzero(todo)[0]
            step = (self.floor_m - p.clearance_m[idx]) / np.maximum(p.clearance_t[idx], 1e-3)
            zb[idx] += step + 1e-6
            over = zb[idx] > cap[idx]
            todo[idx[over]] = False
            idx = idx[~over]
            q = self.profile(a[idx], za_arr[idx], b_xy[idx], zb[idx])
            good = self.fits(q, za_arr[idx], zb[idx])
            ok[idx] = good
            p.clearance_m[idx], p.clearance_t[idx] = q.clearance_m, q.clearance_t
            # Stop on success, on a new obstacle or on breaking the AGL limit.
            todo[idx] = ~good & ~q.forbidden & (q.agl_m <= self.max_agl_m)
        return ok, zb


# -- stitching ---------------------------------------------------------------------------


def _dense_route(oracle: DistanceOracle, nodes: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate oracle paths through ``nodes``; returns the path and its anchor indices."""
    parts = [oracle.path(nodes[0], nodes[1])]
    anchors = [0, len(parts[0]) - 1]
    for i, j in zip(nodes[1:-1], nodes[2:]):
        seg = np.asarray(oracle.path(i, j), dtype=np.float64)
        parts.append(seg[1:])                   # its first row is the previous last row
        anchors.append(anchors[-1] + len(seg) - 1)
    return np.vstack(parts).astype(np.float64), np.asarray(anchors, dtype=np.int64)


def _lift(env: FlightEnvelope, xy: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Raise dense points so that every dense step clears the floor (see module notes)."""
    p = env.profile(xy[:-1], z[:-1], xy[1:], z[1:])
    deficit = np.maximum(env.floor_m - p.clearance_m, 0.0)
    deficit = np.where(np.isfinite(deficit), deficit, 0.0)
    lift = np.zeros(len(z))
    lift[:-1] = deficit
    lift[1:] = np.maximum(lift[1:], deficit)
    # A step lifted by exactly its deficit touches the floor; add a hair so it clears it.
    return z + np.where(lift > 0, lift + 1e-3, 0.0)


def _stuck(env: FlightEnvelope, a_xy: np.ndarray, za: float, b_xy: np.ndarray, zb: float,
           label: str) -> str:
    """Why not even one grid step of the path can be flown, as a one-line message."""
    lat, lon = env.terrain.to_latlon(b_xy[0], b_xy[1])
    where = f"{label}: no safe straight leg near lat {float(lat):.6f}, lon {float(lon):.6f}"
    p = env.profile(a_xy[None], za, b_xy[None], zb)
    if p.forbidden[0]:
        why = "the path touches a blocked cell, a no-fly zone or a DEM hole there"
    elif max(za, zb) > env.ceiling_amsl_m:
        why = (f"holding {env.safety_height_m:g} m over the terrain there needs "
               f"{max(za, zb):.0f} m AMSL, above the ceiling "
               f"({env.ceiling_amsl_m:g} m); with resolution_m set, the planning grid may "
               "smooth away peaks: plan at a finer resolution or raise the ceiling")
    else:
        why = (f"the terrain is steeper than max_agl_m ({env.max_agl_m + AGL_MARGIN_M:g} m) "
               "allows with this safety height: raise max_agl_m or check the DEM")
    return f"{where}: {why}"


def _simplify(env: FlightEnvelope, xy: np.ndarray, z: np.ndarray, ground: np.ndarray,
              anchors: np.ndarray, label: str) -> tuple[list[int], list[float]]:
    """Greedy farthest-reach waypoint selection between consecutive anchors.

    Returns the dense indices of the waypoints and their altitudes.
    """
    keep, alts = [int(anchors[0])], [float(z[anchors[0]])]
    for stop in anchors[1:]:
        a = keep[-1]
        while a < stop:
            za = alts[-1]

            def test(js: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                return env.reach(xy[a], za, xy[js], z[js], ground[js], js != stop)

            # Galloping: a+1, a+2, a+4, ... in batches of a few, until one fails.
            best_j, best_z, bad_j = a, za, None
            k = 0
            while bad_j is None and best_j < stop:
                js = np.unique(np.minimum(a + 2 ** np.arange(k, k + _GALLOP_BATCH), stop))
                js = js[js > best_j]
                ok, zs = test(js)
                n_ok = len(ok) if ok.all() else int(np.argmin(ok))
                if n_ok:
                    best_j, best_z = int(js[n_ok - 1]), float(zs[n_ok - 1])
                if n_ok < len(ok):
                    bad_j = int(js[n_ok])
                k += _GALLOP_BATCH
            if best_j == a:
                raise PlanningError(_stuck(env, xy[a], za, xy[a + 1], float(z[a + 1]), label))
            if bad_j is not None:
                lo, hi = best_j, bad_j                     # lo feasible, hi not
                while hi - lo > _WINDOW:                   # bisect down to a small window
                    mid = (lo + hi) // 2
                    ok_m, z_m = test(np.array([mid]))
                    if ok_m[0]:
                        lo, best_j, best_z = mid, mid, float(z_m[0])
                    else:
                        hi = mid
                if hi - lo > 1:                            # then the farthest in one batch
                    js = np.arange(lo + 1, hi)
                    ok, zs = test(js)
                    if ok.any():
                        last = int(np.flatnonzero(ok)[-1])
                        best_j, best_z = int(js[last]), float(zs[last])
            keep.append(best_j)
            alts.append(best_z)
            a = best_j
    return keep, alts


def stitch_routes(oracle: DistanceOracle, space: ConfigSpace, solution: Solution,
                  mission: Mission, *, closed: bool, terrain: Terrain | None = None,
                  tolerance_m: float = CLEARANCE_TOLERANCE_M,
                  raise_agl_m: float | None = None,
                  follow_terrain: bool = False,
                  layers_m: Mapping[str, float] | None = None,
                  ends: Sequence[int] | None = None) -> list[StitchedRoute]:
    """Turn a solution's routes into terrain-safe waypoints, one route per vehicle.

    Parameters
    ----------
    oracle : DistanceOracle
        Gives the dense grid path of each leg (nodes 0..K-1 starts, K.. tasks).
    space : ConfigSpace
        Blocked cells, ``H_safety`` and the ceiling.
    solution : Solution
        ``solution.routes[k]`` are the task nodes of vehicle ``k``.
    mission : Mission
        Vehicles, tasks (node ``K + i`` is ``mission.tasks[i]``), ``max_agl_m`` and the
        no-fly polygons.
    closed : bool
        Fly back to the start after the last task (the home leg becomes waypoints too).
    terrain : Terrain, optional
        Terrain the legs are checked against (default ``space.terrain``).
    tolerance_m : float
        Allowed shortfall under ``H_safety`` (default :data:`CLEARANCE_TOLERANCE_M`).
    raise_agl_m, follow_terrain : optional
        See :class:`FlightEnvelope`.  With ``follow_terrain`` (missions in the terrain
        frame) every waypoint is at ``h + H_safety`` and only obstacles and the ceiling
        bound a leg, so far fewer waypoints are needed.
    layers_m : mapping of vehicle name to metres, optional
        Altitude layers (deconfliction): that vehicle flies ``layer`` higher, its floor
        raised with it, under the same ``max_agl_m``.
    ends : sequence of int, optional
        With ``closed``: the oracle node each vehicle's route flies back to (default its
        start ``k``).  A re-plan starts a route where the vehicle is and ends it at its home,
        so a vehicle left without tasks still gets its flight home.

    Returns
    -------
    list of StitchedRoute
        In vehicle order.

    Raises
    ------
    PlanningError
        A stretch of path admits no safe straight leg (terrain too steep for ``max_agl_m``).
    """
    from .mission import no_fly_xy

    zones = [zone for _, zone in no_fly_xy(mission, space.terrain)]
    envelopes: dict[float, FlightEnvelope] = {}

    def envelope(layer_m: float) -> FlightEnvelope:
        if layer_m not in envelopes:
            envelopes[layer_m] = FlightEnvelope(
                space, terrain=terrain, max_agl_m=mission.max_agl_m, tolerance_m=tolerance_m,
                no_fly_xy=zones, raise_agl_m=raise_agl_m, follow_terrain=follow_terrain,
                layer_m=layer_m)
        return envelopes[layer_m]

    K = len(mission.vehicles)
    names = [f"start of {v.name}" for v in mission.vehicles] + [t.name for t in mission.tasks]
    out = []
    for k, vehicle in enumerate(mission.vehicles):
        route = [int(t) for t in solution.routes[k]]
        tasks = [names[t] for t in route]
        end = k if ends is None else int(ends[k])
        nodes = [k, *route, *([end] if closed and (route or end != k) else [])]
        label = f"vehicle '{vehicle.name}'"
        layer_m = float((layers_m or {}).get(vehicle.name, 0.0))
        env = envelope(layer_m)
        if len(nodes) < 2:
            xyz = np.asarray(oracle.points_xy[k:k + 1], dtype=np.float64)
            z = space.point_altitude_m(xyz[:, 0], xyz[:, 1]) + layer_m
            path = np.column_stack([xyz, z])
            keep, alts = [0], [float(z[0])]
            anchors = np.array([0])
        else:
            path, anchors = _dense_route(oracle, nodes)
            ground = env.terrain.height(path[:, 0], path[:, 1])
            z = (ground + env.safety_height_m if follow_terrain
                 else _lift(env, path[:, :2], path[:, 2] + layer_m))
            keep, alts = _simplify(env, path[:, :2], z, ground, anchors, label)
        out.append(_route(env, vehicle, tasks, path, keep, alts, anchors, nodes, names, K))
    return out


def _length(xy: np.ndarray, z: np.ndarray) -> float:
    """3D length of a polyline."""
    return float(np.linalg.norm(np.diff(np.column_stack([xy, z]), axis=0), axis=1).sum())


def _route(env: FlightEnvelope, vehicle: Any, tasks: list[str], path: np.ndarray,
           keep: list[int], alts: list[float], anchors: np.ndarray, nodes: list[int],
           names: list[str], K: int) -> StitchedRoute:
    """Assemble a StitchedRoute from the kept dense indices."""
    idx = np.asarray(keep, dtype=np.int64)
    xy = path[idx, :2]
    z = np.asarray(alts, dtype=np.float64)
    lat, lon = env.terrain.to_latlon(xy[:, 0], xy[:, 1])
    ground = env.terrain.height(xy[:, 0], xy[:, 1])
    # Starts and any node past the tasks (a home given as a route's end) read "home".
    label_at = {int(i): ("home" if n < K or n >= len(names) else names[n])
                for i, n in zip(anchors, nodes)}
    waypoints = [Waypoint(float(x), float(y), float(la), float(lo), float(zz), float(g),
                          label_at.get(int(i)))
                 for i, x, y, la, lo, zz, g in zip(idx, xy[:, 0], xy[:, 1], lat, lon, z, ground)]
    if len(idx) > 1 and env.follow_terrain:
        # Flown at the interpolated height above ground: the waypoints' heights bound it.
        clearance, agl = float((z - ground).min()), float((z - ground).max())
        length = _length(xy, z)
    elif len(idx) > 1:
        p = env.profile(xy[:-1], z[:-1], xy[1:], z[1:])
        clearance, agl = float(p.clearance_m.min()), float(p.agl_m.max())
        length = _length(xy, z)
    else:
        clearance = agl = math.nan
        length = 0.0
    return StitchedRoute(vehicle=vehicle, tasks=tasks, path_xyz=path, waypoints=waypoints,
                         length_m=length, min_clearance_m=clearance, max_agl_m=agl)
