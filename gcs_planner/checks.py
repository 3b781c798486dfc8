"""Pre-flight checks of what is about to be flown: ours, or any ``.waypoints`` / ``.plan``.

Every check flies the mission items through the flight model of
:mod:`gcs_planner.flight` (straight legs, altitude interpolated in the file's frame,
vertical takeoff and landing, the vehicle's speeds) over the DEM, sampled at <= half the DEM
cell and at every terrain extreme under a leg (so leg extremes are exact), and reports each
failure with the vehicle, the item (a leg is named by the item it flies to), the position and
the value against its limit:

========== ===========================================================================
sanity     sequence numbers 0..n-1, supported commands and frames, finite values, lat/lon
           ranges, a home item, an altitude reference on every go-to item, the item count
           within the vehicle's ``capacity``
home       item 0's altitude against the DEM under it (the autopilot measures relative
           altitudes from where it arms: item 0 high above the ground fails)
clearance  height above the terrain of every leg >= the minimum (default: the mission's
           H_safety minus a tolerance; paper Sec. III, z = h + H_safety); the takeoff climb
           and the landing descent are exempt
low_agl    a warning for any waypoint under 5 m above the ground
ceiling    altitude AMSL along every leg <= the mission's ``ceiling_amsl_m``
max_agl    height above ground along every leg <= the mission's ``max_agl_m``
no_fly     no waypoint inside a no-fly zone and no leg crossing one (exact segment-polygon
           intersection in metres, not only the vertices): the mission's zones, plus the
           exclusion polygons and circles of a ``.plan``'s own geofence
geofence   every leg (take-off and landing included) inside the ``.plan``'s inclusion
           polygons and circles: inside each (ArduPilot) or one of them (PX4)
coverage   every sample over valid DEM data: nodata, or a run of exact zeros where the
           terrain around is high (a void filled with 0, not sea level), is a hole
tasks      every task of the mission within ``task_radius_m`` of some vehicle's waypoint
endurance  3D length and flight time (cruise speed, climb rate, holds) within
           ``(1 - reserve)`` of ``max_range_m`` / ``max_flight_time_s``
separation every pair of vehicles closer than ``min_separation_m`` horizontally while closer
           than ``min_vertical_m`` vertically on a common clock
========== ===========================================================================
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.ndimage

from . import items as mi
from .errors import DemError, MissionError
from .mission import no_fly_xy
from .items import describe_command, home_problem, item_problem
from .polygons import PolygonXY, ZoneShape, hole_free_pieces
from .flight import (
    CLIMB,
    CRUISE,
    DESCENT,
    GOTO_COMMANDS,
    HOLD,
    FlownPath,
    VehicleMission,
    describe_model,
    fly_mission,
    resolve_vehicle,
)
from .items import ALTITUDE_FRAMES
from .separation import deconflict, find_conflicts

if TYPE_CHECKING:
    from .missionfiles import GeoFence
    from .mission import Mission, Vehicle
    from .terrain import Terrain

__all__ = ["CHECKS", "CheckReport", "Finding", "VehicleMission", "deconflict", "run_checks"]

CHECKS: tuple[str, ...] = ("sanity", "home", "clearance", "low_agl", "ceiling", "max_agl",
                           "no_fly", "geofence", "coverage", "tasks", "endurance",
                           "separation")
LOW_AGL_WARN_M = 5.0          # a waypoint this close to the ground earns a warning
GROUND_STRIKE_TOLERANCE_M = 0.5  # a sloped climb or descent this far below the DEM hits it
#: The clearance floor without a mission file or --min-clearance: above the trees, masts and
#: buildings of most sites (give the mission's safety height, or your own, for yours).
DEFAULT_MIN_CLEARANCE_M = 20.0
BLANK_MARGIN_M = 2_000.0      # the blank grid reaches this far beyond the missions' points
HOME_ALT_TOLERANCE_M = 10.0   # item 0 altitude vs the DEM under it
ZERO_VOID_SURROUND_M = 30.0   # a run of exact zeros whose rim has this median height is a void
DEFAULT_MAX_AGL_M = 120.0     # the mission schema's default (and the usual legal limit)
WGS84_A_M = 6_378_137.0       # WGS84 semi-major axis and first eccentricity squared: the
WGS84_E2 = 6.694379990141e-3  # meridian radius turns a fence circle's metres into degrees


@dataclass(frozen=True)
class Finding:
    """One result of one check.

    Attributes
    ----------
    check : str
        One of :data:`CHECKS`.
    status : {"pass", "fail", "warn"}
    vehicle : str or None
    item : int or None
        The item's seq; a leg is named by the item it flies to.
    lat_deg, lon_deg : float or None
        Where (the worst point of a leg, the entry into a zone, the closest approach).
    value, limit : float or None
        The measured value and the limit it was held to, in ``unit``.
    unit : str
    message : str
        One line a person can act on.
    other : str or None
        The second vehicle of a separation finding.
    time_s : float or None
        Mission clock time (separation).
    """

    check: str
    status: str
    vehicle: str | None
    item: int | None
    lat_deg: float | None
    lon_deg: float | None
    value: float | None
    limit: float | None
    unit: str
    message: str
    other: str | None = None
    time_s: float | None = None


@dataclass
class CheckReport:
    """All findings of one run, plus the flown paths (for the profile plots).

    Attributes
    ----------
    findings : list of Finding
    paths : dict of str to FlownPath
        The flown path of each vehicle whose items could be flown.
    min_clearance_m : float
        The clearance floor the paths were held to.
    terrain_checked : bool
        False when no DEM was given: the first line of the text report says so.
    """

    findings: list[Finding] = field(default_factory=list)
    paths: dict[str, FlownPath] = field(default_factory=dict)
    min_clearance_m: float = 0.0
    terrain_checked: bool = True

    @property
    def passed(self) -> bool:
        """True when no finding failed (warnings do not fail a mission)."""
        return not any(f.status == "fail" for f in self.findings)

    def failed(self, check: str | None = None) -> list[Finding]:
        """The failing findings, of one check or all."""
        return [f for f in self.findings if f.status == "fail" and check in (None, f.check)]

    def to_text(self) -> str:
        """The human report: one line per finding, then the verdict."""
        lines = [] if self.terrain_checked else [
            "TERRAIN NOT CHECKED: no DEM given (--dem): clearance, home altitude, max AGL and "
            "DEM coverage were not checked"]
        lines += [f"{'STATUS':<6} {'CHECK':<10} {'VEHICLE':<12} {'ITEM':>4} {'LAT':>11} "
                 f"{'LON':>12} {'VALUE':>11}  MESSAGE"]
        order = {c: i for i, c in enumerate(CHECKS)}
        for f in sorted(self.findings, key=lambda f: (order.get(f.check, 99), f.vehicle or "")):
            pos = (f"{f.lat_deg:11.6f} {f.lon_deg:12.6f}" if f.lat_deg is not None
                   else f"{'':11} {'':12}")
            digits = 0 if f.unit in ("items", "samples") else 1
            val = f"{f.value:.{digits}f} {f.unit}" if f.value is not None else ""
            item = "" if f.item is None else str(f.item)
            lines.append(f"{f.status.upper():<6} {f.check:<10} {f.vehicle or '-':<12} "
                         f"{item:>4} {pos} {val:>11}  {f.message}")
        failed = self.failed()
        warned = [f for f in self.findings if f.status == "warn"]
        if failed:
            checks = sorted({f.check for f in failed}, key=lambda c: order.get(c, 99))
            verdict = (f"FAIL: {len(failed)} failure(s) in {', '.join(checks)}; "
                       f"{len(warned)} warning(s); do not fly this mission")
        else:
            verdict = f"PASS: all checks passed; {len(warned)} warning(s)"
        return "\n".join(lines + [verdict]) + "\n"

    def to_json(self) -> str:
        """The report for machines: ``{"passed", "terrain_checked", "min_clearance_m",
        "vehicles", "findings"}``."""
        vehicles = [{"name": p.name, "length_m": round(p.length_m, 2),
                     "duration_s": round(p.duration_s, 2),
                     "min_clearance_m": _round(_cruise_min(p, p.agl_m)),
                     "notes": list(p.notes)} for p in self.paths.values()]
        findings = [{k: (_round(v) if isinstance(v, float) else v) for k, v in asdict(f).items()}
                    for f in self.findings]
        return json.dumps({"passed": self.passed, "terrain_checked": self.terrain_checked,
                           "min_clearance_m": _round(self.min_clearance_m),
                           "vehicles": vehicles, "findings": findings}, indent=2) + "\n"


def _round(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else round(v, 6)


def _cruise_min(path: FlownPath, values: np.ndarray) -> float:
    """Smallest finite value over the samples of cruise legs (inf if none)."""
    mask = _cruise_mask(path) & np.isfinite(values)
    return float(values[mask].min()) if mask.any() else math.inf


def _cruise_mask(path: FlownPath) -> np.ndarray:
    """Samples on which clearance is held: in the air, but not the takeoff climb or landing."""
    return path.airborne & ~np.isin(path.seg_kind[path.seg], (CLIMB, DESCENT))


class _Context:
    """What every check needs: the terrain, the mission and the lat/lon of metric points."""

    def __init__(self, terrain: Terrain, mission: Mission | None) -> None:
        self.terrain = terrain
        self.mission = mission
        self.findings: list[Finding] = []

    def latlon(self, x: float, y: float) -> tuple[float, float]:
        lat, lon = self.terrain.to_latlon(np.array([x]), np.array([y]))
        return float(lat[0]), float(lon[0])

    def add(self, check: str, status: str, vehicle: str | None, message: str, *,
            item: int | None = None, xy: tuple[float, float] | None = None,
            latlon: tuple[float, float] | None = None, value: float | None = None,
            limit: float | None = None, unit: str = "m", **extra: object) -> None:
        if xy is not None:
            latlon = self.latlon(*xy)
        lat, lon = latlon if latlon is not None else (None, None)
        self.findings.append(Finding(check, status, vehicle, item, lat, lon,
                                     None if value is None else float(value),
                                     None if limit is None else float(limit), unit, message,
                                     **extra))  # type: ignore[arg-type]


def run_checks(missions: Sequence[VehicleMission], terrain: Terrain | None,
               mission: Mission | None = None, *, min_clearance_m: float | None = None,
               tolerance_m: float = 1.0, task_radius_m: float = 5.0,
               time_step_s: float = 0.5) -> CheckReport:
    """Run every pre-flight check on the missions of a team.

    Parameters
    ----------
    missions : sequence of VehicleMission
        One per vehicle; item 0 of each is home.
    terrain : Terrain or None
        The DEM the missions fly over (native resolution is the strictest test).  None: no
        DEM; every check that needs no terrain still runs (sanity, ceiling, no-fly zones and
        the file's own geofence, jump loops, tasks, endurance, separation) over a blank
        metric grid (:func:`blank_terrain`), and the report says on its first line that the
        terrain was not checked.
    mission : Mission, optional
        Safety height, ceiling, max AGL, no-fly zones, tasks, separation minima and the
        vehicles' speeds and limits.  Without it the mission-level checks (tasks,
        no-fly, ceiling, endurance limits, separation) are reported as not checked.
    min_clearance_m : float, optional
        The clearance floor; default ``mission.safety_height_m - tolerance_m``, or
        :data:`DEFAULT_MIN_CLEARANCE_M` without a mission.
    tolerance_m : float
        Slack under H_safety for the default floor (straight legs between stitched
        waypoints, rounding of the files).
    task_radius_m : float
        A task is visited when a waypoint lies within this horizontal distance.
    time_step_s : float
        Clock step of the separation check.

    Returns
    -------
    CheckReport

    Raises
    ------
    MissionError
        Neither ``mission`` nor ``min_clearance_m`` gives a clearance floor, or two missions
        have the same vehicle name.
    DemError
        A waypoint lies outside the DEM: the DEM does not cover the mission.
    """
    if min_clearance_m is None:
        min_clearance_m = (DEFAULT_MIN_CLEARANCE_M if mission is None
                           else float(mission.safety_height_m) - tolerance_m)
    names = [vm.name for vm in missions]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise MissionError(f"vehicle {twice[0]} has more than one mission file; give one "
                           ".waypoints or .plan per vehicle (or name them with --vehicle)")
    terrain_checked = terrain is not None
    if terrain is None:
        terrain = blank_terrain(missions, mission)
    ctx = _Context(terrain, mission)
    report = CheckReport(min_clearance_m=float(min_clearance_m), terrain_checked=terrain_checked)
    if terrain_checked:
        holes = _holes(terrain)
        off = _off_footprint(terrain)
    zones = [_Zone(name, polygon=poly) for name, poly in
             (no_fly_xy(mission, terrain) if mission is not None else [])]
    flown: list[tuple[VehicleMission, Vehicle, FlownPath]] = []
    for vm in missions:
        vehicle = resolve_vehicle(vm, mission)
        if not _sanity(ctx, vm, vehicle):
            continue
        if terrain_checked:
            _require_coverage(terrain, off, vm)
        path = fly_mission(vm, terrain, vehicle, model=vm.model or "copter",
                           firmware=vm.firmware)
        report.paths[vm.name] = path
        flown.append((vm, vehicle, path))
        if terrain_checked:
            _home(ctx, vm, path)
            _clearance(ctx, path, float(min_clearance_m))
            _low_agl(ctx, path)
        _ceiling_and_agl(ctx, path, terrain_checked or not _uses_terrain_frame(vm))
        fence_out, fence_in = _fence_zones(vm.fence, terrain, mission)
        _no_fly(ctx, path, zones + fence_out, len(fence_out))
        _geofence(ctx, path, fence_in, vm.fence is not None and vm.fence.inclusion_union)
        if terrain_checked:
            _coverage(ctx, path, holes)
        _endurance(ctx, path, vehicle)
    _tasks(ctx, [(vm, p) for vm, _, p in flown], task_radius_m)
    _separation(ctx, [p for *_, p in flown], [v for _, v, _ in flown], time_step_s)
    report.findings = ctx.findings
    return report


def _uses_terrain_frame(vm: VehicleMission) -> bool:
    return any(it.frame in mi.TERRAIN_FRAMES for it in vm.items[1:])


def blank_terrain(missions: Sequence[VehicleMission], mission: Mission | None = None,
                  margin_m: float = BLANK_MARGIN_M) -> Terrain:
    """A terrain without ground heights around the missions: the metric grid (UTM zone of
    their mean position) that the flight model flies in when no DEM is given.

    Every cell is nodata, so nothing is said of the ground; positions, distances, zones and
    the clock are as over a DEM.  Cells are at least 10 m and at most 2000 a side.
    """
    from rasterio.warp import transform

    from .terrain import Terrain

    points = [(it.lat_deg, it.lon_deg) for vm in missions for it in vm.items if it.has_position]
    if mission is not None:
        points += [(v.lat_deg, v.lon_deg) for v in mission.vehicles]
    lat, lon = (np.array(points, dtype=float).T if points else (np.zeros(1), np.zeros(1)))
    zone = int((float(np.mean(lon)) + 180.0) // 6.0) % 60 + 1
    crs = f"EPSG:{32600 + zone if float(np.mean(lat)) >= 0 else 32700 + zone}"
    xs, ys = transform("EPSG:4326", crs, lon.tolist(), lat.tolist())
    x0, x1 = min(xs) - margin_m, max(xs) + margin_m
    y0, y1 = min(ys) - margin_m, max(ys) + margin_m
    cell = max(10.0, max(x1 - x0, y1 - y0) / 2000.0)
    rows, cols = int(math.ceil((y1 - y0) / cell)), int(math.ceil((x1 - x0) / cell))
    return Terrain.from_array(np.full((rows, cols), np.nan), x0_m=x0, y0_m=y1, cell_m=cell,
                              crs=crs, path="no DEM")


# -- sanity -----------------------------------------------------------------------------------

def _sanity(ctx: _Context, vm: VehicleMission, vehicle: Vehicle) -> bool:
    """Mission file sanity; False when the items cannot be flown at all (no home)."""
    name = vm.name
    bad = 0
    for warning in vm.warnings:
        ctx.add("sanity", "warn", name, warning)
    if len(vm.items) == 1:
        ctx.add("sanity", "warn", name, "no mission items after home (an empty mission, or a "
                "fence or rally file): nothing to fly", item=0)
        return False
    if not any(it.has_position for it in vm.items):
        ctx.add("sanity", "warn", name, "no item has a position (home is the vehicle's own, "
                "set when it arms): nothing the checker can place on the ground", item=0)
        return False
    problem = home_problem(vm.items)
    if problem is not None:
        ctx.add("sanity", "fail", name, f"{problem}; the checker cannot fly this mission",
                item=0)
        return False
    for i, it in enumerate(vm.items):
        issue = None
        if it.seq != i:
            issue = f"item {i} has seq {it.seq}; items must be numbered 0..n-1 in order"
        elif (p := item_problem(it)) is not None:
            issue = f"item {i} {p[0]}: {p[1]}"
        elif i > 0 and mi.family(it.command) is None:
            ctx.add("sanity", "warn", name, f"item {i}: unknown command {it.command}: passed "
                    "through as no motion; check what the autopilot does with it", item=i)
        elif (i > 0 and it.frame == mi.Frame.MISSION and vm.firmware != mi.Firmware.PX4.value
              and it.command in GOTO_COMMANDS | {mi.Command.NAV_TAKEOFF,
                                                 mi.Command.NAV_VTOL_TAKEOFF}):
            ctx.add("sanity", "warn", name, f"item {i}: {describe_command(it.command)} in frame "
                    "2 (MISSION): ArduPilot flies its altitude as AMSL, and so does the "
                    "checker; give frame 0, 3 or 10", item=i)
        elif i > 0 and it.command in GOTO_COMMANDS and it.frame not in ALTITUDE_FRAMES:
            issue = (f"item {i}: {describe_command(it.command)} in frame {it.frame} has no "
                     "altitude reference; use frame 0, 3 or 10")
        elif i > 0 and it.command in GOTO_COMMANDS and not math.isfinite(it.alt_m):
            issue = f"item {i}: {describe_command(it.command)} has no altitude (NaN)"
        elif i > 0 and it.command in GOTO_COMMANDS and not it.has_position:
            ctx.add("sanity", "warn", name, f"item {i}: {describe_command(it.command)} has no "
                    "position (lat/lon 0, 0 or none): ArduPilot flies it where the vehicle "
                    "is, and so does the checker", item=i)
        if issue is not None:
            bad += 1
            ctx.add("sanity", "fail", name, issue, item=i,
                    latlon=(it.lat_deg, it.lon_deg) if it.has_position else None)
    capacity = getattr(vehicle, "capacity", None)
    if capacity is not None and len(vm.items) > capacity:
        bad += 1
        ctx.add("sanity", "fail", name, f"{len(vm.items)} items exceed the autopilot's capacity "
                f"of {capacity}; split the route or simplify it", value=len(vm.items),
                limit=capacity, unit="items")
    if not bad:
        ctx.add("sanity", "pass", name, f"{len(vm.items)} items, home at seq 0, flown as a "
                f"{describe_model(vm.model, vm.firmware)}"
                + (f", within capacity {capacity}" if capacity is not None else ""),
                value=len(vm.items), limit=capacity, unit="items",
                latlon=(vm.items[0].lat_deg, vm.items[0].lon_deg))
    return True


def _off_footprint(terrain: Terrain) -> np.ndarray:
    """Nodata cells connected to the grid's border: outside the DEM's data, not holes in it.

    A reprojected DEM has such margins (its old edges are slanted in the new grid).
    """
    labels, _ = scipy.ndimage.label(~terrain.valid)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    return np.isin(labels, border[border > 0])


def _require_coverage(terrain: Terrain, off: np.ndarray, vm: VehicleMission) -> None:
    """Bad input (exit 2) when a waypoint lies off the DEM or outside its data footprint."""
    pts = [it for it in vm.items if it.command in GOTO_COMMANDS | {mi.Command.NAV_LAND}
           and it.has_position]
    lat = np.array([it.lat_deg for it in pts])
    lon = np.array([it.lon_deg for it in pts])
    x, y = terrain.to_xy(lat, lon)
    inside = terrain.contains(x, y)
    row, col = terrain.rowcol(x, y)
    inside[inside] = ~off[row[inside], col[inside]]
    outside = np.flatnonzero(~inside)
    if outside.size:
        it = pts[outside[0]]
        dem = terrain.path or "the DEM"
        raise DemError(f"{dem} does not cover vehicle {vm.name} item {it.seq} at "
                       f"({it.lat_deg:.6f}, {it.lon_deg:.6f}); it covers "
                       f"{terrain.describe_extent()}: give the DEM of the mission's area")


# -- per-vehicle checks ---------------------------------------------------------------------

def _per_segment(path: FlownPath, values: np.ndarray, mask: np.ndarray, worst: str
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(worst value, sample index of it) per segment over masked samples (inf/-inf if none)."""
    fill = np.inf if worst == "min" else -np.inf
    v = np.where(mask & np.isfinite(values), values, fill)
    starts = path.seg_starts()
    red = np.minimum if worst == "min" else np.maximum
    best = red.reduceat(v, starts)
    # Index of the worst sample of each segment: the first sample attaining it.
    at = np.where(v == best[path.seg], np.arange(v.size), v.size)
    return best, np.minimum.reduceat(at, starts)


def _leg(path: FlownPath, g: int) -> str:
    kind = int(path.seg_kind[g])
    if kind == HOLD:
        return f"hold at item {path.seg_item[g]}"
    if kind in (CLIMB, DESCENT):
        return f"{'climb' if kind == CLIMB else 'descent'} to item {path.seg_item[g]}"
    if path.seg_from[g] < 0:
        return f"leg from the resume point to item {path.seg_item[g]}"
    return f"leg {path.seg_from[g]}->{path.seg_item[g]}"


def _home(ctx: _Context, vm: VehicleMission, path: FlownPath) -> None:
    """Item 0's altitude against the DEM ground under it.

    ArduPilot and PX4 measure relative altitudes from where the vehicle arms (its home is
    reset then), i.e. from the ground at the launch point, not from item 0 of the file.  When
    item 0 sits more than :data:`HOME_ALT_TOLERANCE_M` above the DEM ground, every
    relative-frame item will be flown that much lower than the file (and the other checks)
    assume: a failure.  Below the ground it will be flown higher: a warning (ceiling, max AGL).
    """
    home = vm.items[0]
    where = (home.lat_deg, home.lon_deg)
    # The path starts at home, unless the mission is picked up in the air (a re-plan).
    ground = path.ground_m[0] if vm.resume is None else float(ctx.terrain.height(
        *ctx.terrain.to_xy(np.array([home.lat_deg]), np.array([home.lon_deg])))[0])
    if not math.isfinite(ground):
        return  # coverage reports the hole under home
    diff = path.home_amsl_m - ground
    relative = any(it.frame in mi.RELATIVE_FRAMES for it in vm.items[1:])
    status = "pass"
    advice = ""
    if relative and abs(diff) > HOME_ALT_TOLERANCE_M:
        status = "fail" if diff > 0 else "warn"
        advice = (f": relative altitudes are measured from where the vehicle arms, so it will "
                  f"fly {abs(diff):.0f} m {'lower' if diff > 0 else 'higher'} than planned; set "
                  "item 0 to the ground altitude of the launch point")
    ctx.add("home", status, vm.name, f"home altitude {path.home_amsl_m:.1f} m AMSL, DEM ground "
            f"{ground:.1f} m ({diff:+.1f} m){advice}", item=0, latlon=where, value=diff,
            limit=HOME_ALT_TOLERANCE_M)


def _clearance(ctx: _Context, path: FlownPath, floor_m: float) -> None:
    """Terrain clearance along every leg (paper Sec. III: z = h + H_safety).

    Take-off climbs and landing descents are held to no floor, but one that moves over the
    ground (a plane's climb-out and approach) must not meet it.
    """
    agl = path.agl_m
    sloped = np.isin(path.seg_kind[path.seg], (CLIMB, DESCENT)) & path.airborne
    sloped &= np.isin(path.seg, np.flatnonzero(_horizontal_m(path) > 0))
    low, at = _per_segment(path, agl, sloped, "min")
    for g in np.flatnonzero(low < -GROUND_STRIKE_TOLERANCE_M):
        k = at[g]
        ctx.add("clearance", "fail", path.name,
                f"{_leg(path, g)} meets the terrain ({low[g]:.1f} m above it): the climb-out or "
                "approach flies into the ground; move the item or climb first",
                item=int(path.seg_item[g]), xy=(path.x_m[k], path.y_m[k]), value=low[g],
                limit=0.0)
    worst, idx = _per_segment(path, agl, _cruise_mask(path), "min")
    bad = np.flatnonzero(worst < floor_m)
    for g in bad:
        k = idx[g]
        ctx.add("clearance", "fail", path.name,
                f"{_leg(path, g)} clears the terrain by {worst[g]:.1f} m, below the "
                f"{floor_m:.1f} m minimum: raise item {path.seg_item[g]} or add a waypoint",
                item=int(path.seg_item[g]), xy=(path.x_m[k], path.y_m[k]), value=worst[g],
                limit=floor_m)
    if not bad.size and np.isfinite(worst).any():
        g = int(np.argmin(worst))
        k = idx[g]
        ctx.add("clearance", "pass", path.name,
                f"lowest clearance {worst[g]:.1f} m on {_leg(path, g)} (minimum {floor_m:.1f} m)",
                item=int(path.seg_item[g]), xy=(path.x_m[k], path.y_m[k]), value=worst[g],
                limit=floor_m)


def _horizontal_m(path: FlownPath) -> np.ndarray:
    """Horizontal distance between the ends of each segment."""
    a, b = _legs(path)
    return np.hypot(*(b - a).T)


def _low_agl(ctx: _Context, path: FlownPath) -> None:
    """Warn for a waypoint under 5 m above the ground (the end of each leg and climb)."""
    ends = path.seg_ends()
    kinds = path.seg_kind
    agl = path.agl_m[ends]
    pts = np.flatnonzero(((kinds == CRUISE) | (kinds == CLIMB)) & np.isfinite(agl))
    low = pts[agl[pts] < LOW_AGL_WARN_M]
    for g in low:
        k = ends[g]
        ctx.add("low_agl", "warn", path.name,
                f"item {path.seg_item[g]} is {agl[g]:.1f} m above the ground (under "
                f"{LOW_AGL_WARN_M:.0f} m)", item=int(path.seg_item[g]),
                xy=(path.x_m[k], path.y_m[k]), value=agl[g], limit=LOW_AGL_WARN_M)


def _ceiling_and_agl(ctx: _Context, path: FlownPath, amsl_known: bool = True) -> None:
    """Max altitude AMSL and max height above ground along every leg (the ceiling only when
    the AMSL altitudes are known: without a DEM, terrain-frame items have none)."""
    mission = ctx.mission
    # The tops of the takeoff climb and the landing descent are samples of the adjacent legs.
    cruise = _cruise_mask(path)
    limits = [("max_agl", path.agl_m, getattr(mission, "max_agl_m", DEFAULT_MAX_AGL_M),
               "above the ground")]
    ceiling = getattr(mission, "ceiling_amsl_m", None)
    if ceiling is not None and amsl_known:
        limits.append(("ceiling", path.z_m, ceiling, "AMSL"))
    elif ceiling is not None:
        ctx.add("ceiling", "warn", path.name, "not checked: terrain-frame altitudes have no "
                "AMSL value without a DEM")
    else:
        ctx.add("ceiling", "pass", path.name,
                "no ceiling_amsl_m in the mission" if mission is not None
                else "not checked: no mission file")
    for check, values, limit, what in limits:
        worst, idx = _per_segment(path, values, cruise, "max")
        bad = np.flatnonzero(worst > limit)
        for g in bad:
            k = idx[g]
            item = int(path.seg_item[g])
            ctx.add(check, "fail", path.name,
                    f"{_leg(path, g)} reaches {worst[g]:.1f} m {what}, above the "
                    f"{limit:.1f} m limit: lower item {item} or add a waypoint", item=item,
                    xy=(path.x_m[k], path.y_m[k]), value=worst[g], limit=limit)
        if not bad.size and np.isfinite(worst).any():
            g = int(np.argmax(worst))
            k = idx[g]
            ctx.add(check, "pass", path.name,
                    f"highest {worst[g]:.1f} m {what} on {_leg(path, g)} (limit {limit:.1f} m)",
                    item=int(path.seg_item[g]), xy=(path.x_m[k], path.y_m[k]),
                    value=worst[g], limit=limit)


def _holes(terrain: Terrain) -> np.ndarray:
    """Cells that are holes in the DEM: nodata, and voids filled with exact zeros.

    A connected run of exact 0 m cells whose rim (the cells around it) has a median height
    above :data:`ZERO_VOID_SURROUND_M` is a void, not sea level: DEMs such as early SRTM
    releases filled voids with 0, and aircraft have flown into hills through them.
    The mask is dilated by one cell, the reach of the bilinear interpolation.
    """
    zeros = terrain.valid & (terrain.elevation_m == 0.0)
    holes = ~terrain.valid
    if zeros.any():
        eight = np.ones((3, 3), dtype=bool)
        labels, n = scipy.ndimage.label(zeros, structure=eight)
        rim = scipy.ndimage.grey_dilation(labels, footprint=eight)
        rim = np.where(terrain.valid & ~zeros, rim, 0)
        medians = np.asarray(scipy.ndimage.median(terrain.elevation_m, labels=rim,
                                                  index=np.arange(1, n + 1)), dtype=float)
        voids = np.concatenate(([False], np.nan_to_num(medians, nan=0.0) > ZERO_VOID_SURROUND_M))
        holes = holes | (voids[labels] & zeros)
    return scipy.ndimage.binary_dilation(holes, structure=np.ones((3, 3), dtype=bool))


def _coverage(ctx: _Context, path: FlownPath, holes: np.ndarray) -> None:
    """Every sample over valid DEM data (no nodata, no zero-filled void)."""
    t = ctx.terrain
    row, col = t.rowcol(path.x_m, path.y_m)
    rows, cols = t.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    hole = ~inside | ~np.isfinite(path.ground_m)
    hole[inside] |= holes[row[inside], col[inside]]
    if not hole.any():
        ctx.add("coverage", "pass", path.name,
                f"every leg over valid DEM data ({path.seg.size} samples)")
        return
    for g in np.unique(path.seg[hole]):
        k = int(np.flatnonzero(hole & (path.seg == g))[0])
        gap = float(np.count_nonzero(hole & (path.seg == g)))
        ctx.add("coverage", "fail", path.name,
                f"{_leg(path, g)} crosses a hole in the DEM (nodata or a zero-filled void): "
                "its terrain is unknown; use a void-filled DEM or route around it",
                item=int(path.seg_item[g]), xy=(path.x_m[k], path.y_m[k]), value=gap,
                unit="samples")


def _inside(px: np.ndarray, py: np.ndarray, poly: ZoneShape) -> np.ndarray:
    """Even-odd point-in-polygon test (holes are outside), vectorised over points and edges."""
    return PolygonXY.of(poly).contains(px, py)


def _crossings(a: np.ndarray, b: np.ndarray, poly: ZoneShape) -> list[np.ndarray]:
    """Parameters t in [0, 1] where each segment a->b meets the polygon boundary.

    Exact segment-segment intersection (orientation tests) of every segment against every
    edge of every ring; touching counts, collinear overlaps give both ends of the overlap.
    Deliberately the checker's own, independent of the planner's segment test
    (:func:`gcs_planner.polygons.segments_touch`): the check verifies what the planner
    made, so a fault in one is not repeated in the other (see :mod:`gcs_planner.polygons`).
    """
    starts, ends = PolygonXY.of(poly).edges
    p, r = a[:, None, :], (b - a)[:, None, :]
    q = starts[None, :, :]
    s = (ends - starts)[None, :, :]
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]  # noqa: E731
    rxs = cross(r, s)
    qp = q - p
    with np.errstate(divide="ignore", invalid="ignore"):
        t = cross(qp, s) / rxs
        u = cross(qp, r) / rxs
    eps = 1e-9
    hit = (np.abs(rxs) > eps) & (t >= -eps) & (t <= 1 + eps) & (u >= -eps) & (u <= 1 + eps)
    # Collinear overlaps: project the edge's ends onto the segment.
    rr = np.sum(r * r, axis=-1)
    collinear = (np.abs(rxs) <= eps) & (np.abs(cross(qp, r)) <= eps) & (rr > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = np.sum(qp * r, axis=-1) / rr
        t1 = np.sum((qp + s) * r, axis=-1) / rr
    out = []
    for i in range(a.shape[0]):
        ts = [t[i][hit[i]]]
        if collinear[i].any():
            lo = np.minimum(t0[i], t1[i])[collinear[i]]
            hi = np.maximum(t0[i], t1[i])[collinear[i]]
            ok = (hi >= 0) & (lo <= 1)
            ts += [np.clip(lo[ok], 0, 1), np.clip(hi[ok], 0, 1)]
        out.append(np.clip(np.concatenate(ts), 0.0, 1.0))
    return out


def _circle_crossings(a: np.ndarray, b: np.ndarray, center: np.ndarray,
                      radius_m: float) -> list[np.ndarray]:
    """Parameters t in [0, 1] where each segment a->b meets the circle: the roots of
    ``|a + t (b - a) - c|^2 = r^2`` (a tangent touch gives its one point)."""
    d, f = b - a, a - center
    qa = np.sum(d * d, axis=1)
    qb = 2.0 * np.sum(f * d, axis=1)
    qc = np.sum(f * f, axis=1) - radius_m ** 2
    disc = qb * qb - 4.0 * qa * qc
    real = (qa > 0.0) & (disc >= 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.where(real, disc, 0.0))
        ts = np.column_stack([-qb - root, -qb + root]) / (2.0 * qa[:, None])
    keep = real[:, None] & (ts >= 0.0) & (ts <= 1.0)
    return [t[k] for t, k in zip(ts, keep)]


@dataclass(frozen=True)
class _Zone:
    """A zone in metres: a polygon (holes are outside it) or a circle (``center``, ``radius_m``).

    ``name`` is what messages show: the mission's zone name, or "geofence polygon 1" /
    "geofence circle 1" for a ``.plan``'s own fence (numbered in file order).
    """

    name: str
    polygon: PolygonXY | None = None
    center: np.ndarray | None = None
    radius_m: float = 0.0

    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        if self.polygon is not None:
            return self.polygon.bounds
        return self.center - self.radius_m, self.center + self.radius_m

    def inside(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        if self.polygon is not None:
            return _inside(px, py, self.polygon)
        return np.hypot(px - self.center[0], py - self.center[1]) <= self.radius_m

    def crossings(self, a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
        if self.polygon is not None:
            return _crossings(a, b, self.polygon)
        return _circle_crossings(a, b, self.center, self.radius_m)


def _pieces(a: np.ndarray, b: np.ndarray, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The segment a->b cut at the boundary crossings ``ts``: the cut parameters (ascending,
    0 and 1 included) and the midpoint (x, y) of each piece, which is wholly inside or
    outside each zone whose crossings are in ``ts``."""
    cuts = np.unique(np.concatenate(([0.0, 1.0], ts)))
    mids = 0.5 * (cuts[:-1] + cuts[1:])
    return cuts, a + mids[:, None] * (b - a)


def _inside_length(a: np.ndarray, b: np.ndarray, ts: np.ndarray,
                   inside: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> float:
    """Metres of the segment a->b inside a zone, given its boundary crossings ``ts`` and
    its point test ``inside(px, py)``."""
    cuts, mids = _pieces(a, b, ts)
    return float(np.sum(np.diff(cuts)[inside(mids[:, 0], mids[:, 1])]) * np.hypot(*(b - a)))


def _fence_zones(fence: GeoFence | None, terrain: Terrain,
                 mission: Mission | None) -> tuple[list[_Zone], list[_Zone]]:
    """A ``.plan``'s fence as (no-fly zones, inclusion zones) in metres.

    An exclusion polygon with the vertices of one of the mission's no-fly zones, or of one
    of the hole-free pieces of a holed zone (as ``write_plan`` writes them), is that zone,
    already checked: it is left out.
    """
    if fence is None or fence.empty:
        return [], []
    known = [piece for z in (mission.no_fly if mission else ())
             for piece in hole_free_pieces(z.polygon, z.holes)]
    exclusions: list[_Zone] = []
    inclusions: list[_Zone] = []
    for i, zone in enumerate(fence.polygons, start=1):
        latlon = np.array(zone.polygon, dtype=float)
        if not zone.inclusion and any(k.shape == latlon.shape and np.allclose(
                k, latlon, rtol=0.0, atol=1e-9) for k in known):
            continue
        x, y = terrain.to_xy(latlon[:, 0], latlon[:, 1])
        (inclusions if zone.inclusion else exclusions).append(
            _Zone(f"geofence polygon {i}", polygon=PolygonXY(np.column_stack([x, y]))))
    for i, circle in enumerate(fence.circles, start=1):
        lat, lon = circle.center
        # The radius in grid metres: the projected distance to the point radius_m north of
        # the centre along the WGS84 meridian (conformal UTM scales every direction alike).
        sin2 = math.sin(math.radians(lat)) ** 2
        meridian_m = WGS84_A_M * (1 - WGS84_E2) / (1 - WGS84_E2 * sin2) ** 1.5
        north = lat + math.degrees(circle.radius_m / meridian_m)
        x, y = terrain.to_xy(np.array([lat, north]), np.array([lon, lon]))
        radius = float(np.hypot(x[1] - x[0], y[1] - y[0]))
        (inclusions if circle.inclusion else exclusions).append(
            _Zone(f"geofence circle {i}", center=np.array([x[0], y[0]]), radius_m=radius))
    return exclusions, inclusions


def _legs(path: FlownPath) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (x, y) of every segment of the flown path, (S, 2) each."""
    starts, ends = path.seg_starts(), path.seg_ends()
    return (np.column_stack([path.x_m[starts], path.y_m[starts]]),
            np.column_stack([path.x_m[ends], path.y_m[ends]]))


def _no_fly(ctx: _Context, path: FlownPath, zones: list[_Zone], from_fence: int) -> None:
    """No waypoint inside a no-fly zone and no leg crossing one (segment-polygon test);
    ``from_fence`` of the ``zones`` (the last ones) come from the plan's geofence."""
    if ctx.mission is None and not zones:
        ctx.add("no_fly", "pass", path.name, "not checked: no mission file and no "
                "exclusion zone in the plan's geofence")
        return
    if not zones:
        ctx.add("no_fly", "pass", path.name, "no no-fly zones in the mission")
        return
    a, b = _legs(path)
    length = np.hypot(*(b - a).T)
    bad = 0
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    for zone in zones:
        # Exact tests only for the legs whose bounding box meets the zone's.
        zlo, zhi = zone.bbox()
        near = np.flatnonzero(np.all((hi >= zlo) & (lo <= zhi), axis=1))
        ts_near = zone.crossings(a[near], b[near])
        start_in = zone.inside(a[near, 0], a[near, 1])
        for g, ts_g, inside_start in zip(near, ts_near, start_in):
            if not (ts_g.size or inside_start):
                continue
            inside_m = _inside_length(a[g], b[g], ts_g, zone.inside)
            entry = 0.0 if inside_start else float(ts_g.min())
            bad += 1
            what = ("is inside" if length[g] == 0 else
                    f"enters ({inside_m:.0f} m inside)" if not inside_start else
                    f"starts inside ({inside_m:.0f} m inside)")
            ctx.add("no_fly", "fail", path.name,
                    f"{_leg(path, g)} {what} no-fly zone '{zone.name}': move or add "
                    "waypoints to fly around it", item=int(path.seg_item[g]),
                    xy=tuple(a[g] + entry * (b[g] - a[g])), value=inside_m)
    if not bad:
        source = f" ({from_fence} from the plan's geofence)" if from_fence else ""
        ctx.add("no_fly", "pass", path.name, f"no waypoint inside and no leg crossing any "
                f"of {len(zones)} no-fly zone(s){source}")


def _geofence(ctx: _Context, path: FlownPath, inclusions: list[_Zone], union: bool) -> None:
    """Every leg inside the plan's inclusion fence: inside each zone (ArduPilot), or inside
    at least one of them at every point (PX4, ``union``)."""
    if not inclusions:
        return
    groups = [inclusions] if union else [[z] for z in inclusions]
    a, b = _legs(path)
    length = np.hypot(*(b - a).T)
    bad = 0
    for group in groups:
        name = (group[0].name if len(group) == 1 else
                "the union of " + ", ".join(z.name for z in group))
        crossings = [z.crossings(a, b) for z in group]
        start_in = np.zeros(a.shape[0], dtype=bool)
        for z in group:
            start_in |= z.inside(a[:, 0], a[:, 1])
        crossed = np.zeros(a.shape[0], dtype=bool)
        for c in crossings:
            crossed |= np.array([ts.size > 0 for ts in c], dtype=bool)
        # A leg that meets no boundary is wholly where its start is: only the others are cut.
        for g in np.flatnonzero(crossed | ~start_in):
            cuts, mids = _pieces(a[g], b[g], np.concatenate([c[g] for c in crossings]))
            inside = np.zeros(mids.shape[0], dtype=bool)
            for z in group:
                inside |= z.inside(mids[:, 0], mids[:, 1])
            if inside.all():
                continue
            out = ~inside
            outside_m = float(np.sum(np.diff(cuts)[out]) * length[g])
            exit_t = float(cuts[:-1][out][0])
            bad += 1
            what = ("is outside" if length[g] == 0 else
                    f"starts outside ({outside_m:.0f} m outside)" if out[0] else
                    f"leaves ({outside_m:.0f} m outside)")
            ctx.add("geofence", "fail", path.name,
                    f"{_leg(path, g)} {what} the inclusion fence {name}: the autopilot "
                    "would take its fence action; move the waypoints inside or widen the "
                    "fence", item=int(path.seg_item[g]),
                    xy=tuple(a[g] + exit_t * (b[g] - a[g])), value=outside_m)
    if not bad:
        how = " (any one of them, PX4)" if union and len(inclusions) > 1 else ""
        ctx.add("geofence", "pass", path.name, f"every leg inside the plan's inclusion fence: "
                f"{len(inclusions)} zone(s){how}")


def _endurance(ctx: _Context, path: FlownPath, vehicle: Vehicle) -> None:
    """3D length and flight time against the vehicle's limits less the reserve."""
    reserve = float(vehicle.reserve)
    for what, value, limit, unit in (
        ("range", path.length_m, vehicle.max_range_m, "m"),
        ("flight time", path.duration_s, vehicle.max_flight_time_s, "s"),
    ):
        shown = f"{value / 1000:.2f} km" if unit == "m" else f"{value / 60:.1f} min"
        if limit is None:
            ctx.add("endurance", "pass", path.name, f"{what} {shown}: no limit given for "
                    f"vehicle {vehicle.name}", value=value, unit=unit)
            continue
        usable = (1.0 - reserve) * float(limit)
        ok = value <= usable
        ctx.add("endurance", "pass" if ok else "fail", path.name,
                f"{what} {shown} {'within' if ok else 'exceeds'} {usable:.0f} {unit} "
                f"({limit:.0f} {unit} less {reserve:.0%} reserve)"
                + ("" if ok else ": shorten the route or give it to another vehicle"),
                value=value, limit=usable, unit=unit)
    for note in path.notes:
        ctx.add("endurance", "warn", path.name, note)
    if path.ends_airborne and not path.notes:
        ctx.add("endurance", "warn", path.name,
                "the mission ends in the air (no RTL or LAND): the vehicle holds at its last "
                "waypoint until the pilot takes over")


def _tasks(ctx: _Context, flown: list[tuple[VehicleMission, FlownPath]],
           radius_m: float) -> None:
    """Every task within ``radius_m`` of a waypoint of some vehicle."""
    mission = ctx.mission
    if mission is None or not mission.tasks:
        return
    names, wx, wy = [], [], []
    for vm, path in flown:
        ends = path.seg_ends()[path.seg_kind == CRUISE]
        names += [vm.name] * ends.size
        wx.append(path.x_m[ends])
        wy.append(path.y_m[ends])
    tx, ty = ctx.terrain.to_xy(np.array([t.lat_deg for t in mission.tasks]),
                               np.array([t.lon_deg for t in mission.tasks]))
    if names:
        wx_a, wy_a = np.concatenate(wx), np.concatenate(wy)
        d = np.hypot(tx[:, None] - wx_a[None, :], ty[:, None] - wy_a[None, :])
        near = d.argmin(axis=1)
        dist = d[np.arange(len(tx)), near]
    else:
        near, dist = np.zeros(len(tx), int), np.full(len(tx), math.inf)
    for i, task in enumerate(mission.tasks):
        ok = dist[i] <= radius_m
        who = names[near[i]] if names else None
        msg = (f"task '{task.name}' visited by {who} ({dist[i]:.1f} m from its waypoint)" if ok
               else f"task '{task.name}' is not visited: nearest waypoint "
                    f"{dist[i]:.0f} m away ({who or 'no vehicle'}); plan it into a route")
        ctx.add("tasks", "pass" if ok else "fail", who, msg,
                latlon=(task.lat_deg, task.lon_deg), value=dist[i] if names else None,
                limit=radius_m)


def _separation(ctx: _Context, paths: list[FlownPath], vehicles: list[Vehicle],
                step_s: float) -> None:
    """Pairs of vehicles closer than both minima at the same time (common clock)."""
    if len(paths) < 2:
        return
    from .mission import Mission

    mission = ctx.mission
    source = ""
    if mission is None:  # the mission schema's defaults
        fields = Mission.__dataclass_fields__
        sep = float(fields["min_separation_m"].default)
        vert = float(fields["min_vertical_m"].default)
        source = " (the default minima without a mission file)"
    else:
        sep, vert = float(mission.min_separation_m), float(mission.min_vertical_m)
    conflicts = find_conflicts(paths, [float(v.start_delay_s) for v in vehicles],
                               min_separation_m=sep, min_vertical_m=vert, time_step_s=step_s)
    for c in conflicts:
        ctx.add("separation", "fail", c.a,
                f"{c.a} (to item {c.seq_a}) and {c.b} (to item {c.seq_b}) are "
                f"{c.horizontal_m:.1f} m apart horizontally, {c.vertical_m:.1f} m vertically "
                f"at t = {c.t_closest_s:.1f} s (closer than {sep:.0f} m / {vert:.0f} m from "
                f"t = {c.t_start_s:.1f} to {c.t_end_s:.1f} s): use plan --deconflict layers "
                "or delay", item=c.seq_a, xy=(c.x_m, c.y_m), value=c.horizontal_m, limit=sep,
                other=c.b, time_s=c.t_closest_s)
    if not conflicts:
        ctx.add("separation", "pass", None,
                f"{len(paths)} vehicles never closer than {sep:.0f} m horizontally while "
                f"within {vert:.0f} m vertically{source}", limit=sep)
