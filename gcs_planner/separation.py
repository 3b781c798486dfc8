"""How a vehicle flies its mission items, on a clock, and how far vehicles stay apart.

This is the flight model shared by every pre-flight check (:mod:`gcs_planner.checks`): a
mission item list is turned into the path the autopilot flies (ArduPilot Copter semantics),
sampled in space (<= half a DEM cell apart, and at every terrain extreme under a leg) and
parameterised in time:

- the vehicle starts on the ground at home (item 0) and climbs vertically at its home
  position to its first altitude (a NAV_TAKEOFF, or the first waypoint's altitude when the
  mission has no takeoff item);
- between positional items it flies a straight line (in the terrain's metric CRS) with the
  altitude interpolated linearly *in the frame of the item it flies to*: AMSL and
  relative-to-home altitudes are linear in AMSL, terrain-frame altitudes are linear above the
  ground, so the vehicle follows the DEM;
- NAV_LAND flies to its position (if given) at the current altitude and descends vertically;
  NAV_RETURN_TO_LAUNCH flies home at the current altitude and descends; the mission ends there;
- time on a leg is ``max(3D length / speed, |climb| / climb rate)``; DO_CHANGE_SPEED sets the
  speed of the following legs; waypoint hold times and loiters add time at the point;
- a mission picked up in the air (:class:`Resume`: a set-current while flying, a mission
  uploaded to a vehicle on its way, a re-plan) starts where the vehicle is, already airborne,
  and flies straight to the item it resumes at, then on through the items after it.

Separation flies every vehicle on a common clock (each takes off at its start delay) and finds
every pair closer than ``min_separation_m`` horizontally while closer than ``min_vertical_m``
vertically while both are airborne (a vehicle parked on its pad, before its start delay or
after landing, is no traffic: pad spacing is the launch crew's).  Positions are sampled on a
time grid (0.5 s by default) and, between two grid times, both vehicles move linearly, so the
closest horizontal approach within each step is solved exactly rather than sampled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from . import items as mi
from .errors import PlanningError

if TYPE_CHECKING:
    from .missionfiles import GeoFence
    from .mission import Mission, Vehicle
    from .terrain import Terrain

__all__ = [
    "Conflict",
    "FlownPath",
    "Resume",
    "VehicleMission",
    "deconflict",
    "find_conflicts",
    "fly_mission",
    "has_position",
    "resolve_vehicle",
    "CRUISE", "CLIMB", "DESCENT", "HOLD",
]

# Segment kinds.  Takeoff climbs and landing descents are vertical moves at a point where
# being near the ground is the point; the clearance checks exempt them.
CRUISE, CLIMB, DESCENT, HOLD = 0, 1, 2, 3

# Positional navigation commands flown as "go to this point".
GOTO_COMMANDS = frozenset({
    mi.Command.NAV_WAYPOINT, mi.Command.NAV_SPLINE_WAYPOINT, mi.Command.NAV_LOITER_UNLIM,
    mi.Command.NAV_LOITER_TURNS, mi.Command.NAV_LOITER_TIME,
})
# Every command the flight model understands (the sanity check fails any other).
FLOWN_COMMANDS = GOTO_COMMANDS | {
    mi.Command.NAV_TAKEOFF, mi.Command.NAV_LAND, mi.Command.NAV_RETURN_TO_LAUNCH, mi.Command.DO_CHANGE_SPEED,
}
ALTITUDE_FRAMES = mi.ALTITUDE_FRAMES


@dataclass(frozen=True)
class Resume:
    """Where a vehicle already in the air picks its mission up.

    ArduPilot, given MISSION_SET_CURRENT ``seq`` while flying in AUTO, flies straight from
    where it is to item ``seq`` and carries on from there (DO_ commands from ``seq`` up to the
    next navigation item run first).

    Attributes
    ----------
    seq : int
        The item it flies to next (0 restarts the mission at item 1, as ArduPilot does).
    lat_deg, lon_deg, alt_amsl_m : float
        Where it is now.
    speed_mps : float, optional
        Its speed setting now (a DO_CHANGE_SPEED run before ``seq``); default the vehicle's.
    """

    seq: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    speed_mps: float | None = None


@dataclass(frozen=True)
class VehicleMission:
    """One vehicle's mission items, as read from a file or built by the planner.

    Attributes
    ----------
    name : str
        The vehicle name (matched against the mission's vehicles when ``vehicle`` is None).
    items : sequence of MissionItem
        Item 0 is home (its altitude AMSL), as in ``.waypoints`` files and ``read_plan``.
    vehicle : Vehicle, optional
        Speeds, limits and start delay; None: looked up by name in the mission, else defaults.
    source : Path, optional
        The file the items came from, for messages and plots.
    fence : GeoFence, optional
        The geofence that goes with the items (a ``.plan``'s own): its exclusion zones are
        checked as no-fly zones, its inclusion zones as zones to stay inside.
    resume : Resume, optional
        The vehicle is already in the air and picks the mission up there (a re-plan
        uploaded while flying): it is flown from that point, not from the take-off at home.
    warnings : tuple of str
        What the file's reader interpreted (reported as sanity warnings).
    """

    name: str
    items: Sequence[mi.MissionItem]
    vehicle: Vehicle | None = None
    source: Path | None = None
    fence: GeoFence | None = None
    warnings: tuple[str, ...] = ()
    resume: Resume | None = None


@dataclass(frozen=True)
class FlownPath:
    """The path one vehicle flies, densely sampled (spacing <= the requested step).

    Samples are grouped by segment (a leg, a climb, a descent or a hold); consecutive
    segments share their joining point as a duplicated sample, so every sample belongs to
    exactly one segment.

    Attributes
    ----------
    name : str
    x_m, y_m, z_m : ndarray (S,)
        Metric position and altitude AMSL of each sample.
    ground_m : ndarray (S,)
        Terrain height under each sample (NaN outside the DEM or over nodata).
    t_s : ndarray (S,)
        Time since the vehicle's takeoff began (start delay not included), non-decreasing;
        for a resumed mission, since the resume.
    seg : ndarray (S,) int
        Segment index of each sample.
    seg_kind, seg_from, seg_item : ndarray (G,) int
        Kind (CRUISE, CLIMB, DESCENT, HOLD), the seq flown from (-1: the resume position) and
        the seq flown to.
    airborne : ndarray (S,) bool
        False on the ground before takeoff and after landing.
    length_m : float
        3D length flown, loiter circles included.
    duration_s : float
        From the start of the takeoff to the end of the last item.
    home_amsl_m : float
        The altitude that relative-frame items refer to.
    notes : tuple of str
        What the model assumed (e.g. an unlimited loiter ends the flight model).
    """

    name: str
    x_m: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    ground_m: np.ndarray
    t_s: np.ndarray
    seg: np.ndarray
    seg_kind: np.ndarray
    seg_from: np.ndarray
    seg_item: np.ndarray
    airborne: np.ndarray
    length_m: float
    duration_s: float
    home_amsl_m: float
    notes: tuple[str, ...] = field(default=())

    @property
    def agl_m(self) -> np.ndarray:
        """Height above the ground of each sample (NaN where the ground is unknown)."""
        return self.z_m - self.ground_m

    @property
    def ends_airborne(self) -> bool:
        """True when the mission ends in the air (no LAND / RTL)."""
        return bool(self.airborne[-1])

    def seg_starts(self) -> np.ndarray:
        """Index of the first sample of each segment (samples are ordered by segment)."""
        return np.searchsorted(self.seg, np.arange(self.seg_kind.size))

    def seg_ends(self) -> np.ndarray:
        """Index of the last sample of each segment."""
        return np.searchsorted(self.seg, np.arange(self.seg_kind.size), side="right") - 1


def resolve_vehicle(vm: VehicleMission, mission: Mission | None) -> Vehicle:
    """The vehicle flying ``vm``: its own, the mission's of the same name, or the defaults.

    The defaults are those of :class:`gcs_planner.mission.Vehicle` at the home position.
    """
    from .mission import Vehicle

    if vm.vehicle is not None:
        return vm.vehicle
    if mission is not None:
        for vehicle in mission.vehicles:
            if vehicle.name == vm.name:
                return vehicle
    home = vm.items[0] if vm.items else None
    return Vehicle(name=vm.name, lat_deg=home.lat_deg if home else 0.0,
                   lon_deg=home.lon_deg if home else 0.0)


def has_position(item: mi.MissionItem) -> bool:
    """True for an item with a usable position (finite, in range, not the 0/0 placeholder)."""
    lat, lon = item.lat_deg, item.lon_deg
    return (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180
            and not (lat == 0 and lon == 0))


def fly_mission(vm: VehicleMission, terrain: Terrain, vehicle: Vehicle,
                step_m: float | None = None) -> FlownPath:
    """Fly a mission item list through the flight model of this module.

    Parameters
    ----------
    vm : VehicleMission
        Items; item 0 is home.  Items the model does not fly (unknown commands, DO_JUMP,
        positions out of range) are skipped: the sanity check reports them.  With
        ``vm.resume`` the flight starts in the air at the resume point (see :class:`Resume`).
    terrain : Terrain
        Ground heights (for terrain-frame altitudes and the clearance under each sample).
    vehicle : Vehicle
        ``speed_mps`` and ``climb_rate_mps`` set the clock.
    step_m : float, optional
        Largest horizontal spacing of samples; default half the DEM cell (so every cell a
        leg crosses is sampled at least twice).

    Returns
    -------
    FlownPath

    Raises
    ------
    PlanningError
        Item 0 has no usable position (no home to fly from).
    """
    items = list(vm.items)
    if not items or not has_position(items[0]):
        raise PlanningError(f"vehicle {vm.name}: item 0 is not a home position; "
                            "the mission file must start with the home item")
    step = float(step_m) if step_m else terrain.cell_m / 2.0
    resume = vm.resume
    speed = float(resume.speed_mps if resume is not None and resume.speed_mps
                  else vehicle.speed_mps)
    climb = float(vehicle.climb_rate_mps)
    lat = [it.lat_deg if has_position(it) else items[0].lat_deg for it in items]
    lon = [it.lon_deg if has_position(it) else items[0].lon_deg for it in items]
    if resume is not None:  # one more position after the items': where the vehicle is
        lat.append(resume.lat_deg)
        lon.append(resume.lon_deg)
    xs, ys = terrain.to_xy(np.array(lat), np.array(lon))
    # The vehicle is only ever at home, at an item's position or at the resume point: one
    # height lookup for all.
    gs = terrain.height(xs, ys)

    home = items[0]
    if home.frame in mi.AMSL_FRAMES and math.isfinite(home.alt_m):
        home_amsl = float(home.alt_m)
    else:
        home_amsl = float(gs[0]) if math.isfinite(gs[0]) else 0.0

    # Segment table: kind, from, to, x0, y0, x1, y1, a0, a1, terrain_ref, z0, z1, speed, hold, extra.
    segs: list[tuple] = []
    notes: list[str] = []
    at, cz = 0, home_amsl          # index of the item whose position the vehicle is at, AMSL
    cur_seq = home.seq
    airborne = False
    if resume is not None:
        at, cz, cur_seq, airborne = len(items), float(resume.alt_amsl_m), -1, True

    def target_alt(it: mi.MissionItem, p: int) -> tuple[float, bool, float]:
        """(altitude in its reference, terrain-referenced?, AMSL) of ``it`` at position ``p``."""
        if it.frame in mi.TERRAIN_FRAMES:
            return float(it.alt_m), True, (gs[p] + it.alt_m) if math.isfinite(gs[p]) else cz
        if it.frame in mi.RELATIVE_FRAMES:
            return home_amsl + it.alt_m, False, home_amsl + it.alt_m
        return float(it.alt_m), False, float(it.alt_m)

    def add(kind: int, to_seq: int, p: int, a0: float, a1: float, terrain_ref: bool,
            z1: float, hold: float = 0.0, extra: float = 0.0) -> None:
        nonlocal at, cz, cur_seq
        segs.append((kind, cur_seq, to_seq, xs[at], ys[at], xs[p], ys[p], a0, a1, terrain_ref,
                     cz, z1, speed, hold, extra))
        at, cz, cur_seq = p, z1, to_seq

    def vertical(kind: int, to_seq: int, z1: float) -> None:
        add(kind, to_seq, at, cz, z1, False, z1)

    order, jump_notes = _execution_order(items, 1 if resume is None else resume.seq)
    notes += jump_notes
    for pos, idx in enumerate(order):
        it = items[idx]
        cmd = it.command
        if cmd == mi.Command.DO_CHANGE_SPEED:
            if math.isfinite(it.param2) and it.param2 > 0:
                speed = float(it.param2)
            continue
        if cmd not in FLOWN_COMMANDS or (cmd != mi.Command.NAV_RETURN_TO_LAUNCH
                                         and it.frame not in ALTITUDE_FRAMES):
            continue
        if not math.isfinite(it.alt_m):
            continue
        target = idx if has_position(it) else at
        if cmd == mi.Command.NAV_TAKEOFF:
            # Copter takes off where it stands, whatever the item's lat/lon say.
            _, _, z = target_alt(it, at)
            if not airborne:
                vertical(CLIMB, it.seq, z)
                airborne = True
            elif z > cz:
                vertical(CRUISE, it.seq, z)
            continue
        if cmd in GOTO_COMMANDS:
            if target != idx:
                continue
            a1, terrain_ref, z1 = target_alt(it, target)
            if not airborne:
                vertical(CLIMB, it.seq, target_alt(it, at)[2])
                airborne = True
            if terrain_ref:
                a0 = cz - gs[at] if math.isfinite(gs[at]) else a1
            else:
                a0 = cz
            add(CRUISE, it.seq, target, a0, a1, terrain_ref, z1)
            hold, extra = _hold(it, speed)
            if cmd == mi.Command.NAV_LOITER_UNLIM:
                notes.append(f"item {it.seq} loiters without limit: items after it are not flown")
                break
            if hold > 0:
                add(HOLD, it.seq, at, cz, cz, False, cz, hold=hold, extra=extra)
            continue
        # LAND or RTL: fly there at the current altitude, descend, and the mission ends.
        if not airborne:
            notes.append(f"item {it.seq} lands before any takeoff")
            break
        rtl = cmd == mi.Command.NAV_RETURN_TO_LAUNCH
        if rtl:
            target = 0
        if (xs[target], ys[target]) != (xs[at], ys[at]):
            add(CRUISE, it.seq, target, cz, cz, False, cz)
        h = gs[target]
        vertical(DESCENT, it.seq, home_amsl if rtl or not math.isfinite(h) else float(h))
        airborne = False
        if pos + 1 < len(order):
            notes.append(f"items after the {'RTL' if rtl else 'LAND'} at item {it.seq} "
                         "are never flown")
        break

    if resume is not None and not segs:  # nothing left to fly: it holds where it is
        add(HOLD, resume.seq, at, cz, cz, False, cz)
    return _sample(vm.name, segs, terrain, step, climb, home_amsl, airborne, tuple(notes),
                   (float(xs[0]), float(ys[0])), starts_airborne=resume is not None)


MAX_EXECUTED_ITEMS = 100_000


def _execution_order(items: Sequence[mi.MissionItem],
                     start: int = 1) -> tuple[list[int], list[str]]:
    """Indices of the items after home in the order the autopilot runs them, from ``start``.

    DO_JUMP (param1 = target seq, param2 = repeat count, -1 = forever) is unrolled as
    ArduPilot runs it; a loop that repeats forever is flown once more and noted.
    """
    by_seq = {it.seq: i for i, it in enumerate(items)}
    remaining: dict[int, int] = {}
    order: list[int] = []
    notes: list[str] = []
    pc = max(int(start), 1)
    while pc < len(items) and len(order) < MAX_EXECUTED_ITEMS:
        it = items[pc]
        if it.command != mi.Command.DO_JUMP:
            order.append(pc)
            pc += 1
            continue
        target = by_seq.get(int(it.param1)) if math.isfinite(it.param1) else None
        if target is None:
            notes.append(f"item {it.seq} jumps to missing item {it.param1:g}: jump ignored")
            pc += 1
            continue
        if pc not in remaining:
            repeat = int(it.param2) if math.isfinite(it.param2) else 0
            if repeat < 0:
                notes.append(f"item {it.seq} repeats forever: the checker flies the loop once")
                repeat = 1
            remaining[pc] = repeat
        if remaining[pc] > 0:
            remaining[pc] -= 1
            pc = max(target, 1)
        else:
            pc += 1
    if len(order) >= MAX_EXECUTED_ITEMS:
        notes.append(f"more than {MAX_EXECUTED_ITEMS} items executed: the rest is not flown")
    return order, notes


def _hold(it: mi.MissionItem, speed_mps: float) -> tuple[float, float]:
    """(seconds, metres) spent at a positional item before going on (ArduPilot Copter)."""
    if it.command in (mi.Command.NAV_WAYPOINT, mi.Command.NAV_LOITER_TIME):
        return (max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0), 0.0
    if it.command == mi.Command.NAV_LOITER_TURNS:
        turns = max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0
        radius = abs(float(it.param3)) if math.isfinite(it.param3) else 0.0
        circle = 2.0 * math.pi * radius * turns
        return circle / speed_mps, circle
    return 0.0, 0.0


def _ramp(lo: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flattened ``lo[i] + 0..count[i]-1`` for every i, with the owner index of each value."""
    owner = np.repeat(np.arange(count.size), count)
    start = np.repeat(np.cumsum(count) - count, count)
    return owner, lo[owner] + (np.arange(owner.size) - start)


def _leg_fractions(terrain: Terrain, cruise: np.ndarray, x0: np.ndarray, y0: np.ndarray,
                   x1: np.ndarray, y1: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Where to sample each segment: (segment index, fraction along it), sorted.

    Every segment gets both ends; a cruise leg gets samples at most ``step_m`` apart, plus
    every crossing of the lines through the DEM's cell centres and, between two such
    crossings, the turning point of the terrain profile.  Between cell-centre lines the
    bilinear DEM along a straight line is a quadratic, so the terrain's highest and lowest
    points under the leg are samples: the clearance, AGL and ceiling extremes of a leg flown
    at linearly interpolated altitude are exact, not merely sampled (a one-cell spike
    between two half-cell samples is not missed).
    """
    g = x0.size
    horiz = np.hypot(x1 - x0, y1 - y0)
    n = np.where(cruise, np.maximum(np.ceil(horiz / step_m).astype(np.int64) + 1, 2), 2)
    seg, k = _ramp(np.zeros(g, np.int64), n)
    parts_seg, parts_frac = [seg], [k / (n[seg] - 1)]
    cell = terrain.cell_m
    for a, b, origin, sign in ((x0, x1, terrain.transform.c, 1.0),
                               (y0, y1, terrain.transform.f, -1.0)):
        # Cell-centre lines: origin + sign * (j + 0.5) * cell for integer j.
        ja = sign * (a - origin) / cell - 0.5
        jb = sign * (b - origin) / cell - 0.5
        lo = np.ceil(np.minimum(ja, jb)).astype(np.int64)
        count = np.where(cruise & (ja != jb),
                         np.floor(np.maximum(ja, jb)).astype(np.int64) - lo + 1, 0).clip(0)
        owner, j = _ramp(lo, count)
        parts_seg.append(owner)
        parts_frac.append((j - ja[owner]) / (jb - ja)[owner])
    seg, frac = _sorted_unique(np.concatenate(parts_seg), np.concatenate(parts_frac))
    # The terrain's turning point between consecutive samples (within one quadratic piece).
    same = (seg[1:] == seg[:-1]) & cruise[seg[1:]] & (frac[1:] > frac[:-1])
    i = np.flatnonzero(same)
    s, f0, f1 = seg[i], frac[i], frac[i + 1]
    fm = 0.5 * (f0 + f1)
    dx, dy = (x1 - x0)[s], (y1 - y0)[s]
    h = terrain.height(x0[s][None, :] + np.stack([f0, fm, f1]) * dx,
                       y0[s][None, :] + np.stack([f0, fm, f1]) * dy)
    quad = 2.0 * h[0] - 4.0 * h[1] + 2.0 * h[2]
    lin = -3.0 * h[0] + 4.0 * h[1] - h[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(np.abs(quad) > 1e-9, -lin / (2.0 * quad), -1.0)
    turn = np.isfinite(u) & (u > 0.0) & (u < 1.0)
    return _sorted_unique(np.concatenate([seg, s[turn]]),
                          np.concatenate([frac, (f0 + u * (f1 - f0))[turn]]))


def _sorted_unique(seg: np.ndarray, frac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Samples ordered by segment then fraction, without repeats (fractions clipped to 0..1)."""
    frac = np.clip(frac, 0.0, 1.0)
    order = np.lexsort((frac, seg))
    seg, frac = seg[order], frac[order]
    keep = np.ones(seg.size, dtype=bool)
    keep[1:] = (seg[1:] != seg[:-1]) | (frac[1:] - frac[:-1] > 1e-12)
    return seg[keep], frac[keep]


def _sample(name: str, segs: list[tuple], terrain: Terrain, step_m: float, climb_mps: float,
            home_amsl: float, end_airborne: bool, notes: tuple[str, ...],
            home_xy: tuple[float, float], starts_airborne: bool = False) -> FlownPath:
    """Sample the segment table (vectorised over segments) and put it on the clock."""
    flown = bool(segs)
    if not flown:  # nothing flown: the vehicle sits at home
        segs = [(HOLD, 0, 0, *home_xy, *home_xy, home_amsl, home_amsl, False, home_amsl,
                 home_amsl, 1.0, 0.0, 0.0)]
    tab = np.array(segs, dtype=np.float64)
    kind, src, dst = tab[:, 0].astype(np.int64), tab[:, 1].astype(np.int64), tab[:, 2].astype(np.int64)
    x0, y0, x1, y1, a0, a1, tref, z0, z1, speed, hold, extra = tab[:, 3:].T
    seg, frac = _leg_fractions(terrain, kind == CRUISE, x0, y0, x1, y1, step_m)
    n = np.bincount(seg, minlength=len(segs))
    x = x0[seg] + frac * (x1 - x0)[seg]
    y = y0[seg] + frac * (y1 - y0)[seg]
    ground_m = terrain.height(x, y)
    alt = a0[seg] + frac * (a1 - a0)[seg]
    z_lin = z0[seg] + frac * (z1 - z0)[seg]
    on_terrain = tref[seg] > 0
    z = np.where(on_terrain, np.where(np.isfinite(ground_m), ground_m + alt, z_lin), alt)
    # Segment endpoints are exact (terrain-frame targets were computed at the point).
    ends = np.cumsum(n) - 1
    z[ends] = z1
    z[ends - n + 1] = z0

    dl = np.hypot(np.diff(x), np.diff(y))
    dz = np.diff(z)
    same = seg[1:] == seg[:-1]
    l3 = np.where(same, np.hypot(dl, dz), 0.0)
    sp = speed[seg[1:]]
    dt = np.where(same, np.maximum(l3 / sp, np.abs(dz) / climb_mps), 0.0)
    is_hold = same & (kind[seg[1:]] == HOLD)
    dt = np.where(is_hold, hold[seg[1:]], dt)
    t = np.concatenate(([0.0], np.cumsum(dt)))

    airborne = np.full(seg.size, flown)
    airborne[0] = starts_airborne
    if not end_airborne:
        airborne[-1] = False
    return FlownPath(
        name=name, x_m=x, y_m=y, z_m=z, ground_m=ground_m, t_s=t, seg=seg,
        seg_kind=kind, seg_from=src, seg_item=dst, airborne=airborne,
        length_m=float(l3.sum() + extra.sum()), duration_s=float(t[-1]),
        home_amsl_m=home_amsl, notes=notes,
    )


# -- separation on a common clock -------------------------------------------------------------

LAYER_MARGIN_M = 5.0   # default layer spacing = min_vertical_m + this


@dataclass(frozen=True)
class Conflict:
    """A loss of separation between two vehicles.

    Attributes
    ----------
    a, b : str
        The two vehicles.
    t_start_s, t_end_s : float
        The time interval (mission clock, takeoff of the earliest vehicle at 0) during which
        they are closer than both minima, to the time step.
    t_closest_s : float
        Time of the closest horizontal approach within the interval.
    x_m, y_m : float
        Midpoint between the two vehicles at that time (terrain CRS).
    horizontal_m, vertical_m : float
        Their horizontal and vertical distances at that time.
    seq_a, seq_b : int
        The items each vehicle is flying to at that time.
    """

    a: str
    b: str
    t_start_s: float
    t_end_s: float
    t_closest_s: float
    x_m: float
    y_m: float
    horizontal_m: float
    vertical_m: float
    seq_a: int
    seq_b: int


@dataclass(frozen=True)
class _State:
    """One vehicle's position on the common time grid."""

    name: str
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    airborne: np.ndarray
    seq: np.ndarray


def _state(path: FlownPath, delay_s: float, grid: np.ndarray) -> _State:
    """Where ``path`` is at each grid time when its takeoff starts at ``delay_s``.

    Before the takeoff the vehicle stands at home; after its last item it stays at the final
    point (on the ground after a landing, hovering otherwise).
    """
    tt = grid - delay_s
    x = np.interp(tt, path.t_s, path.x_m)
    y = np.interp(tt, path.t_s, path.y_m)
    z = np.interp(tt, path.t_s, path.z_m)
    idx = np.clip(np.searchsorted(path.t_s, tt, side="right") - 1, 0, path.t_s.size - 1)
    flying = path.airborne.any()
    started = (tt > 0) | (bool(path.airborne[0]) & (tt >= 0))  # a resumed flight is up at 0
    airborne = flying & started & ((tt < path.duration_s) | path.ends_airborne)
    return _State(path.name, x, y, z, airborne, path.seg_item[path.seg[idx]])


def _grid(paths: Sequence[FlownPath], delays_s: Sequence[float], step_s: float) -> np.ndarray:
    end = max((d + p.duration_s for p, d in zip(paths, delays_s)), default=0.0)
    return np.arange(0.0, end + 2 * step_s, step_s)


def _pair_conflicts(a: _State, b: _State, grid: np.ndarray, min_separation_m: float,
                    min_vertical_m: float) -> list[Conflict]:
    """Every loss of separation between two vehicles, solved exactly within each time step."""
    if grid.size < 2:
        return []
    rx, ry, rz = a.x - b.x, a.y - b.y, a.z - b.z
    dx, dy = np.diff(rx), np.diff(ry)
    dd = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0, -(rx[:-1] * dx + ry[:-1] * dy) / dd, 0.0)
    s = np.clip(s, 0.0, 1.0)
    hmin = np.hypot(rx[:-1] + s * dx, ry[:-1] + s * dy)
    vmin = np.where(rz[:-1] * rz[1:] <= 0, 0.0, np.minimum(np.abs(rz[:-1]), np.abs(rz[1:])))
    air = (a.airborne[:-1] | a.airborne[1:]) & (b.airborne[:-1] | b.airborne[1:])
    bad = (hmin < min_separation_m) & (vmin < min_vertical_m) & air
    if not bad.any():
        return []
    edges = np.diff(np.concatenate(([0], bad.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    out = []
    for k0, k1 in zip(starts, stops):
        k = k0 + int(np.argmin(hmin[k0:k1]))
        f = s[k]
        mid = lambda u, v: 0.5 * ((u[k] + f * (u[k + 1] - u[k])) + (v[k] + f * (v[k + 1] - v[k])))  # noqa: E731
        out.append(Conflict(
            a=a.name, b=b.name, t_start_s=float(grid[k0]), t_end_s=float(grid[k1]),
            t_closest_s=float(grid[k] + f * (grid[k + 1] - grid[k])),
            x_m=float(mid(a.x, b.x)), y_m=float(mid(a.y, b.y)),
            horizontal_m=float(hmin[k]), vertical_m=float(abs(rz[k] + f * (rz[k + 1] - rz[k]))),
            seq_a=int(a.seq[k + (f > 0.5)]), seq_b=int(b.seq[k + (f > 0.5)]),
        ))
    return out


def find_conflicts(paths: Sequence[FlownPath], delays_s: Sequence[float], *,
                   min_separation_m: float, min_vertical_m: float,
                   time_step_s: float = 0.5) -> list[Conflict]:
    """Every pair of vehicles closer than both minima at the same time.

    Parameters
    ----------
    paths : sequence of FlownPath
        One per vehicle (from :func:`fly_mission`).
    delays_s : sequence of float
        Start delay of each vehicle (its takeoff begins at this time).
    min_separation_m, min_vertical_m : float
        A conflict is a horizontal distance below ``min_separation_m`` *and* a vertical one
        below ``min_vertical_m``, with both airborne.
    time_step_s : float
        Grid step of the common clock.  Within a step both vehicles move linearly and the
        closest horizontal approach is solved in closed form, so fast crossings are not
        stepped over; a turn inside a step is cut by at most ``speed * step / 2``.

    Returns
    -------
    list of Conflict
        One per vehicle pair and contiguous interval, in pair order.
    """
    grid = _grid(paths, delays_s, time_step_s)
    states = [_state(p, d, grid) for p, d in zip(paths, delays_s)]
    out: list[Conflict] = []
    for i in range(len(states)):
        for j in range(i + 1, len(states)):
            out += _pair_conflicts(states[i], states[j], grid, min_separation_m, min_vertical_m)
    return out


# -- deconfliction ------------------------------------------------------------------------------

def _raised(vm: VehicleMission, offset_m: float) -> VehicleMission:
    """The mission with every flown altitude (takeoff and go-to items) raised by ``offset_m``."""
    if offset_m == 0:
        return vm
    moved = GOTO_COMMANDS | {mi.Command.NAV_TAKEOFF}
    items = [replace(it, alt_m=it.alt_m + offset_m)
             if i > 0 and it.command in moved and it.frame in ALTITUDE_FRAMES else it
             for i, it in enumerate(vm.items)]
    return replace(vm, items=items)


def _colour(n: int, edges: set[tuple[int, int]]) -> list[int]:
    """Greedy graph colouring in index order: the smallest layer no neighbour has."""
    colours = [0] * n
    for i in range(n):
        taken = {colours[j] for a, b in edges for j in (a, b) if i in (a, b) and j < i}
        colours[i] = next(c for c in range(n) if c not in taken)
    return colours


def deconflict(missions: Sequence[VehicleMission], terrain: Terrain, mission: Mission,
               mode: str = "layers", spacing_m: float | None = None, *,
               delay_step_s: float = 10.0, time_step_s: float = 0.5,
               ) -> tuple[list[VehicleMission], dict[str, float]]:
    """Remove separation conflicts by altitude layers or staggered start times, and re-check.

    ``layers`` gives vehicles that meet distinct altitude layers, every flown altitude raised
    by ``layer * spacing_m`` (issue 7: H_safety + i * spacing); layers come from a greedy
    colouring of the conflict graph, so vehicles that never meet share layer 0 and the
    fewest vehicles are raised.  ``delay`` keeps the altitudes and delays vehicles, in
    mission order, by the smallest multiple of ``delay_step_s`` that leaves them clear of
    every vehicle already scheduled.  The result is re-flown and checked for separation;
    the caller re-runs :func:`gcs_planner.checks.run_checks` for everything else (a raised
    layer may break ``max_agl_m`` or the ceiling).

    Parameters
    ----------
    missions : sequence of VehicleMission
    terrain : Terrain
    mission : Mission
        ``min_separation_m``, ``min_vertical_m`` and the vehicles (speeds, start delays).
    mode : {"layers", "delay"}
    spacing_m : float, optional
        Layer spacing; default ``mission.min_vertical_m + 5``.
    delay_step_s : float
        Granularity of the start delays.
    time_step_s : float
        Clock step of the separation check.

    Returns
    -------
    (missions, delays)
        The missions (with their vehicles resolved; for ``delay`` their
        ``vehicle.start_delay_s`` set) and the start delay of each vehicle by name.

    Raises
    ------
    PlanningError
        The conflicts cannot be removed (name the pair and what to try).
    """
    if mode not in ("layers", "delay"):
        raise ValueError(f"mode must be 'layers' or 'delay', got {mode!r}")
    sep, vert = float(mission.min_separation_m), float(mission.min_vertical_m)
    vms = [replace(vm, vehicle=resolve_vehicle(vm, mission)) for vm in missions]
    delays = [float(vm.vehicle.start_delay_s) for vm in vms]
    paths = [fly_mission(vm, terrain, vm.vehicle) for vm in vms]
    conflicts = find_conflicts(paths, delays, min_separation_m=sep, min_vertical_m=vert,
                               time_step_s=time_step_s)
    if conflicts and mode == "layers":
        vms = _layers(vms, paths, delays, conflicts, terrain, sep, vert, time_step_s,
                      spacing_m if spacing_m is not None else vert + LAYER_MARGIN_M)
    elif conflicts:
        delays = _delays(vms, paths, delays, sep, vert, time_step_s, delay_step_s)
        vms = [replace(vm, vehicle=replace(vm.vehicle, start_delay_s=d))
               for vm, d in zip(vms, delays)]
    return vms, {vm.name: d for vm, d in zip(vms, delays)}


def _layers(vms: list[VehicleMission], paths: list[FlownPath], delays: list[float],
            conflicts: list[Conflict], terrain: Terrain, sep: float, vert: float,
            step_s: float, spacing_m: float) -> list[VehicleMission]:
    index = {vm.name: i for i, vm in enumerate(vms)}
    edges: set[tuple[int, int]] = set()
    for _ in range(len(vms)):
        new = {(index[c.a], index[c.b]) for c in conflicts}
        if new <= edges:
            break  # every meeting pair already has distinct layers: the spacing is too small
        edges |= new
        colours = _colour(len(vms), edges)
        layered = [_raised(vm, c * spacing_m) for vm, c in zip(vms, colours)]
        paths = [fly_mission(vm, terrain, vm.vehicle) for vm in layered]
        conflicts = find_conflicts(paths, delays, min_separation_m=sep, min_vertical_m=vert,
                                   time_step_s=step_s)
        if not conflicts:
            return layered
    c = conflicts[0]
    raise PlanningError(
        f"vehicles {c.a} and {c.b} still come within {c.horizontal_m:.0f} m horizontally and "
        f"{c.vertical_m:.0f} m vertically at t = {c.t_closest_s:.0f} s after altitude layers "
        f"{spacing_m:.0f} m apart; try a larger layer spacing or --deconflict delay")


def _delays(vms: list[VehicleMission], paths: list[FlownPath], base: list[float], sep: float,
            vert: float, step_s: float, delay_step_s: float) -> list[float]:
    delays = list(base)
    for i in range(1, len(vms)):
        others = list(zip(paths[:i], delays[:i]))
        horizon = max(d + p.duration_s for p, d in others) + delay_step_s
        d = base[i]
        while True:
            grid = _grid([p for p, _ in others] + [paths[i]], [dj for _, dj in others] + [d],
                         step_s)
            me = _state(paths[i], d, grid)
            found = [c for p, dj in others
                     for c in _pair_conflicts(_state(p, dj, grid), me, grid, sep, vert)]
            if not found:
                break
            d += delay_step_s
            if d > horizon + base[i]:
                c = found[0]
                raise PlanningError(
                    f"vehicle {vms[i].name}: no start delay up to {horizon:.0f} s keeps it "
                    f"clear of {c.a}: they still meet {c.horizontal_m:.0f} m apart at "
                    f"t = {c.t_closest_s:.0f} s ({c.a} flying to item {c.seq_a}, "
                    f"{c.b} to item {c.seq_b}); move a start or try --deconflict layers")
        delays[i] = d
    return delays
