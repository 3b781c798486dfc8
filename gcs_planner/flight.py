"""How a vehicle flies its mission items: the flight model, on a clock.

The flight model shared by every pre-flight check (:mod:`gcs_planner.checks`), the
separation check (:mod:`gcs_planner.separation`) and the fake autopilot's flight
(:mod:`gcs_planner.mavlink.fake_flight`): a mission item list is turned into the path the
autopilot flies, sampled in space (<= half a DEM cell apart, and at every terrain extreme
under a leg) and parameterised in time.  The commands are those of :mod:`gcs_planner.items`,
by family: those that move the vehicle are flown with the geometry the autopilot gives them,
holds add time where the vehicle is, jumps are unrolled, every other command passes through
without motion.  Three flight models (:data:`FLIGHT_MODELS`), each with ArduPilot's rules
(the table; ArduPilot's defaults where an item leaves a value to it) or PX4's where they
differ (:data:`AUTOPILOT_RULES`: a take-off flies on to its own lat/lon once up, RTL at 60 m,
a plane loiters at 30 m over home after RTL, 80 m loiter radius; arcs and frame-2 positions
are refused):

========================= ============================== ===================================
command                   copter (ArduCopter)            plane (ArduPlane); vtol (QuadPlane)
========================= ============================== ===================================
NAV_TAKEOFF               vertical climb where it stands climb-out along the bearing to the
                                                         next waypoint (climb rate, speed);
                                                         vtol: the same
NAV_VTOL_TAKEOFF          vertical climb                 vertical climb
(first move, no take-off) vertical climb                 climb-out toward it
NAV_WAYPOINT              straight leg; param1 hold      straight leg (no hold)
NAV_SPLINE_WAYPOINT       Catmull-Rom curve through the  straight leg (ArduPlane flies none)
                          neighbouring waypoints
NAV_ARC_WAYPOINT          circular arc of param1 degrees skipped (ArduPlane has none)
                          (+ clockwise) from where it is
NAV_LOITER_TIME           hold param1 s at the point     circle (param3, else 60 m) + hold
NAV_LOITER_TURNS          param1 circles of param3       the same (radius default 60 m)
NAV_LOITER_UNLIM          hover: the mission ends there  one circle: the mission ends there
NAV_LOITER_TO_ALT         fly there, climb/descend       fly there, circle (param2, else
                          in place                       60 m) changing altitude
NAV_CONTINUE_AND_CHANGE_  climb/descend in place         the same (noted)
ALT
NAV_PAYLOAD_PLACE         fly there, descend to the      as copter
                          ground, climb back
NAV_LAND                  fly there at the current       approach: straight descent to the
                          altitude, descend vertically   ground at the point; vtol: the same
NAV_VTOL_LAND             as NAV_LAND                    fly there, descend vertically
NAV_RETURN_TO_LAUNCH      climb to >= 15 m above home    fly home to 100 m above it and
                          (RTL_ALT), fly home, descend   loiter (ALT_HOLD_RTL; no landing;
                                                         a DO_LAND_START sequence is noted)
NAV_DELAY, CONDITION_     hold param1 s                  hold param1 s
DELAY
NAV_GUIDED_ENABLE         hold for DO_GUIDED_LIMITS' time (the companion's motion noted)
NAV_ATTITUDE_TIME         climb at its rate for param1 s (horizontal drift noted)
DO_JUMP, DO_JUMP_TAG      repeat param2 times; -1: flown once round, noted
DO_CHANGE_SPEED           param1 0/1: speed, 2/3: climb rate, from the next leg on
========================= ============================== ===================================

Between positional items the vehicle flies a straight line (in the terrain's metric CRS) with
the altitude interpolated linearly *in the frame of the item it flies to*: AMSL and
relative-to-home altitudes are linear in AMSL, terrain-frame altitudes are linear above the
ground, so the vehicle follows the DEM.  An item without a position (lat/lon 0, 0) is flown
where the vehicle is, as ArduPilot does; a positional item in frame 2 (MISSION) is flown at
its altitude as AMSL, as ArduPilot stores it.  Time on a leg is ``max(3D length / speed, |climb| /
climb rate)``.  A mission picked up in the air (:class:`Resume`: a set-current while flying, a
mission uploaded to a vehicle on its way, a re-plan) starts where the vehicle is, already
airborne, and flies straight to the item it resumes at, then on through the items after it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from . import items as mi
from .errors import PlanningError
from .items import FLIGHT_MODELS

if TYPE_CHECKING:
    from .missionfiles import GeoFence
    from .mission import Mission, Vehicle
    from .terrain import Terrain

__all__ = [
    "FLIGHT_MODELS",
    "FlownPath",
    "GOTO_COMMANDS",
    "Resume",
    "Segment",
    "VehicleMission",
    "flight_model_of",
    "fly_mission",
    "resolve_vehicle",
    "CRUISE", "CLIMB", "DESCENT", "HOLD",
]

# Segment kinds.  Takeoff climbs and landing descents are vertical moves at a point where
# being near the ground is the point; the clearance checks exempt them.
CRUISE, CLIMB, DESCENT, HOLD = 0, 1, 2, 3

# Moves flown to their own position at their own altitude (those the sanity check insists
# have an altitude reference); take-offs, landings and RTL take what the vehicle has.
GOTO_COMMANDS = mi.FAMILIES[mi.Family.MOVES] - {
    mi.Command.NAV_TAKEOFF, mi.Command.NAV_VTOL_TAKEOFF, mi.Command.NAV_LAND,
    mi.Command.NAV_VTOL_LAND, mi.Command.NAV_RETURN_TO_LAUNCH,
}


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
    model : {"copter", "plane", "vtol"}, optional
        The flight model (:data:`FLIGHT_MODELS`); None: copter.
    firmware : {"ardupilot", "px4"}, optional
        Whose rules the model follows (:data:`AUTOPILOT_RULES`: the file's ``firmwareType``,
        or the vehicle's); None: ArduPilot's.
    """

    name: str
    items: Sequence[mi.MissionItem]
    vehicle: Vehicle | None = None
    source: Path | None = None
    fence: GeoFence | None = None
    warnings: tuple[str, ...] = ()
    model: str | None = None
    resume: Resume | None = None
    firmware: str | None = None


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


@dataclass(frozen=True)
class AutopilotRules:
    """What one autopilot does where an item leaves a value to it, and how it is named.

    Attributes
    ----------
    names : dict
        The report's name of each flight model's semantics.
    copter_rtl_alt_m : float
        A multicopter's RTL climbs to at least this above home (ArduCopter RTL_ALT 15 m, PX4
        RTL_RETURN_ALT 60 m).
    plane_rtl_alt_m : float
        A plane's RTL altitude above home (ArduPlane ALT_HOLD_RTL 100 m, PX4 RTL_RETURN_ALT).
    plane_rtl_loiter_m : float or None
        PX4: after the return a plane descends to this above home and loiters there
        (RTL_DESCEND_ALT 30 m); ArduPlane loiters at its RTL altitude (None).
    loiter_radius_m : float
        A plane's default loiter radius (ArduPlane WP_LOITER_RAD 60 m, PX4 NAV_LOITER_RAD 80 m).
    takeoff_to_position : bool
        A take-off flies on to its own lat/lon once up (PX4); ArduPilot ignores them and climbs
        where it stands (a plane climbs out toward the next waypoint).
    """

    names: dict[str, str]
    copter_rtl_alt_m: float
    plane_rtl_alt_m: float
    plane_rtl_loiter_m: float | None
    loiter_radius_m: float
    takeoff_to_position: bool


#: The rules of each :class:`~gcs_planner.items.Firmware` (ArduPilot's and PX4's defaults).
AUTOPILOT_RULES: dict[str, AutopilotRules] = {
    mi.Firmware.ARDUPILOT.value: AutopilotRules(
        names={"copter": "ArduCopter semantics", "plane": "ArduPlane semantics",
               "vtol": "ArduPlane QuadPlane semantics"},
        copter_rtl_alt_m=15.0, plane_rtl_alt_m=100.0, plane_rtl_loiter_m=None,
        loiter_radius_m=60.0, takeoff_to_position=False),
    mi.Firmware.PX4.value: AutopilotRules(
        names={"copter": "PX4 multicopter semantics", "plane": "PX4 fixed-wing semantics",
               "vtol": "PX4 VTOL semantics"},
        copter_rtl_alt_m=60.0, plane_rtl_alt_m=60.0, plane_rtl_loiter_m=30.0,
        loiter_radius_m=80.0, takeoff_to_position=True),
}
SPLINE_PIECES = 16               # straight pieces a spline leg is flown as
CIRCLE_PIECES = 36               # pieces of a loiter circle (vertices on the circle)
ARC_STEP_DEG = 10.0              # an arc waypoint is flown as pieces of at most this angle


def describe_model(model: str | None, firmware: str | None) -> str:
    """``"copter (ArduCopter semantics)"``, ``"plane (PX4 fixed-wing semantics)"``, ...; a
    file that names no firmware is flown with ArduPilot's rules."""
    model = model or "copter"
    rules = AUTOPILOT_RULES[firmware or mi.Firmware.ARDUPILOT.value]
    return f"{model} ({rules.names[model]})"


def flight_model_of(mav_type: int | None) -> str | None:
    """The flight model of a MAV_TYPE (a ``.plan``'s ``vehicleType``); None when unknown.

    1 FIXED_WING -> plane; 19-25 VTOL_* -> vtol; the rotorcraft (2 quad, 3 coaxial, 4
    helicopter, 13 hexa, 14 octa, 15 tricopter, 29 dodeca) -> copter.
    """
    if mav_type == 1:
        return "plane"
    if mav_type is not None and 19 <= mav_type <= 25:
        return "vtol"
    if mav_type in (2, 3, 4, 13, 14, 15, 29):
        return "copter"
    return None


class Segment(NamedTuple):
    """One piece of a flight, from where the vehicle is to where the item sends it.

    The flight model appends them in flying order; :func:`_sample` samples them all at once
    (as one table: a segment is a row, a field a column).
    """

    kind: int               # CRUISE, CLIMB, DESCENT or HOLD
    from_seq: int           # the item flown from (-1: the resume point)
    to_seq: int             # the item flown to
    x0_m: float             # metric ends (the terrain's CRS)
    y0_m: float
    x1_m: float
    y1_m: float
    a0_m: float             # altitude at both ends in its reference: AMSL, or above the
    a1_m: float             # ground when terrain_ref (linear in that reference between them)
    terrain_ref: bool       # a terrain-frame leg: the vehicle follows the DEM
    z0_m: float             # AMSL at both ends (exact, terrain-frame ends computed there)
    z1_m: float
    speed_mps: float        # the speed setting it is flown at
    hold_s: float           # seconds held where it is (HOLD)
    extra_m: float          # flown but not drawn: loiter turns after the first


class _Flight:
    """The state of one vehicle flying its items: where it is, how high, and the segments."""

    def __init__(self, terrain: Terrain, home_xy: tuple[float, float], home_amsl: float,
                 speed: float, climb_rate: float, model: str, rules: AutopilotRules) -> None:
        self.terrain, self.model, self.rules = terrain, model, rules
        self.climb_rate = climb_rate
        self.home_xy, self.home_amsl = home_xy, home_amsl
        self.x, self.y = home_xy
        self.prev_xy = home_xy
        self.z = home_amsl
        self.seq = 0
        self.speed = speed
        self.airborne = False
        self.segs: list[Segment] = []
        self.notes: list[str] = []

    @property
    def winged(self) -> bool:
        return self.model != "copter"

    def ground(self, x: float, y: float) -> float:
        return float(self.terrain.height(np.array([x]), np.array([y]))[0])

    def alt(self, it: mi.MissionItem, x: float, y: float) -> tuple[float, bool, float]:
        """(altitude in its reference, terrain-referenced?, AMSL) of ``it`` at (x, y)."""
        if it.frame in mi.TERRAIN_FRAMES:
            g = self.ground(x, y)
            return float(it.alt_m), True, g + it.alt_m if math.isfinite(g) else self.z
        if it.frame in mi.RELATIVE_FRAMES:
            return self.home_amsl + it.alt_m, False, self.home_amsl + it.alt_m
        return float(it.alt_m), False, float(it.alt_m)  # AMSL (ArduPilot: frame 2 too)

    def add(self, kind: int, to_seq: int, x1: float, y1: float, z1: float, *,
            a: tuple[float, float] | None = None, terrain_ref: bool = False,
            hold: float = 0.0, extra: float = 0.0) -> None:
        """A segment from where the vehicle is to (x1, y1, z1 AMSL); ``a`` the altitudes in
        the terrain reference at both ends when ``terrain_ref``."""
        a0, a1 = a if a is not None else (self.z, z1)
        self.segs.append(Segment(kind, self.seq, to_seq, self.x, self.y, x1, y1, a0, a1,
                                 terrain_ref, self.z, z1, self.speed, hold, extra))
        if (x1, y1) != (self.x, self.y):
            self.prev_xy = (self.x, self.y)
        self.x, self.y, self.z, self.seq = x1, y1, z1, to_seq

    def go(self, it: mi.MissionItem, x1: float, y1: float) -> None:
        """A straight leg to (x1, y1) at ``it``'s altitude, interpolated in its frame."""
        a1, terrain_ref, z1 = self.alt(it, x1, y1)
        a0 = self.z
        if terrain_ref:
            g = self.ground(self.x, self.y)
            a0 = self.z - g if math.isfinite(g) else a1
        self.add(CRUISE, it.seq, x1, y1, z1, a=(a0, a1), terrain_ref=terrain_ref)

    def take_off(self, it: mi.MissionItem, z1: float, toward: tuple[float, float] | None,
                 vertical: bool) -> None:
        """From the ground to ``z1``: straight up (copter, VTOL), or a climb-out along the
        bearing to the next waypoint at the climb rate and cruise speed (plane)."""
        if vertical or toward is None or toward == (self.x, self.y):
            self.add(CLIMB, it.seq, self.x, self.y, z1)
        else:
            dx, dy = toward[0] - self.x, toward[1] - self.y
            run = max(z1 - self.z, 0.0) / self.climb_rate * self.speed
            scale = run / math.hypot(dx, dy)
            self.add(CLIMB, it.seq, self.x + dx * scale, self.y + dy * scale, z1)
        self.airborne = True

    def circle(self, seq: int, radius_m: float, z1: float | None = None) -> float:
        """One loiter circle of ``radius_m`` round the current point (out along +x, round,
        back to the centre), the altitude going linearly to ``z1``; returns its length."""
        cx, cy, z0 = self.x, self.y, self.z
        z1 = z0 if z1 is None else z1
        angles = np.linspace(0.0, 2.0 * math.pi, CIRCLE_PIECES + 1)
        for k, t in enumerate(angles):
            z = z0 + (z1 - z0) * k / CIRCLE_PIECES
            self.add(CRUISE, seq, cx + radius_m * math.cos(t), cy + radius_m * math.sin(t), z)
        self.add(CRUISE, seq, cx, cy, z1)
        return 2.0 * math.pi * radius_m

    def spline(self, it: mi.MissionItem, x1: float, y1: float,
               after: tuple[float, float]) -> None:
        """A spline leg to (x1, y1): a Catmull-Rom curve through the point before, the start,
        the target and the point after (ArduCopter's spline takes its tangents from the
        neighbouring waypoints the same way), flown as :data:`SPLINE_PIECES` straight pieces
        with the altitude interpolated along them in the target's frame."""
        p0, p1 = np.array(self.prev_xy), np.array((self.x, self.y))
        p2, p3 = np.array((x1, y1)), np.array(after)
        t = np.arange(1, SPLINE_PIECES + 1)[:, None] / SPLINE_PIECES
        pts = 0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t * t
                     + (3 * p1 - p0 - 3 * p2 + p3) * t ** 3)
        self.through(it, pts, x1, y1)

    def arc(self, it: mi.MissionItem, x1: float, y1: float, angle_deg: float) -> None:
        """An arc waypoint (ArduCopter ``NAV_ARC_WAYPOINT``): from where the vehicle is round a
        circular arc that turns ``angle_deg`` (positive clockwise seen from above) to (x1, y1),
        flown as pieces of at most :data:`ARC_STEP_DEG` with the altitude changing linearly
        along it in the target's frame.  A zero angle (or a zero chord) is a straight leg."""
        dx, dy = x1 - self.x, y1 - self.y
        chord = math.hypot(dx, dy)
        theta = math.radians(angle_deg) if math.isfinite(angle_deg) else 0.0
        if chord == 0.0 or abs(math.sin(theta / 2.0)) < 1e-6:
            self.go(it, x1, y1)
            return
        # The centre is on the chord's perpendicular bisector, to the right of the chord for a
        # clockwise arc of less than 180 degrees (to the left for more).
        h = 0.5 * chord / math.tan(theta / 2.0)
        cx, cy = 0.5 * (self.x + x1) + h * dy / chord, 0.5 * (self.y + y1) - h * dx / chord
        radius = 0.5 * chord / abs(math.sin(theta / 2.0))
        start = math.atan2(self.y - cy, self.x - cx)
        pieces = max(2, math.ceil(abs(angle_deg) / ARC_STEP_DEG))
        a = start - theta * np.arange(1, pieces + 1) / pieces   # clockwise: the angle falls
        pts = np.column_stack((cx + radius * np.cos(a), cy + radius * np.sin(a)))
        pts[-1] = (x1, y1)  # exactly on the item, not a rounding error away
        self.through(it, pts, x1, y1)

    def through(self, it: mi.MissionItem, pts: np.ndarray, x1: float, y1: float) -> None:
        """Straight pieces through ``pts`` (K x 2, ending at (x1, y1), the target of ``it``)
        with the altitude interpolated piece by piece in the target's frame."""
        n = len(pts)
        a1, terrain_ref, z_end = self.alt(it, x1, y1)
        g0 = self.ground(self.x, self.y)
        a0 = (self.z - g0 if math.isfinite(g0) else a1) if terrain_ref else self.z
        for k in range(1, n + 1):
            pt = pts[k - 1]
            a_prev = a0 + (a1 - a0) * (k - 1) / n
            a_next = a0 + (a1 - a0) * (k / n)
            if terrain_ref:
                g = self.ground(*pt)
                z = g + a_next if math.isfinite(g) else z_end
            else:
                z = a_next
            self.add(CRUISE, it.seq, float(pt[0]), float(pt[1]), z_end if k == n else z,
                     a=(a_prev, a_next), terrain_ref=terrain_ref)


def _target_xy(it: mi.MissionItem, xs: np.ndarray, ys: np.ndarray, idx: int,
               here: tuple[float, float]) -> tuple[float, float]:
    """Where a positional item sends the vehicle: its position, or where it is (lat/lon 0, 0 or
    NaN: ArduPilot flies "here")."""
    return (float(xs[idx]), float(ys[idx])) if it.has_position else here


def fly_mission(vm: VehicleMission, terrain: Terrain, vehicle: Vehicle,
                step_m: float | None = None, model: str = "copter",
                firmware: str | None = None) -> FlownPath:
    """Fly a mission item list through the flight model of this module.

    Parameters
    ----------
    vm : VehicleMission
        Items; item 0 is home.  Items that do not move the vehicle pass through (DO_ and
        CONDITION_ commands, camera, gripper, servo, mount); holds add time; DO_JUMP and
        DO_JUMP_TAG are unrolled.  With ``vm.resume`` the flight starts in the air at the
        resume point (see :class:`Resume`).
    terrain : Terrain
        Ground heights (for terrain-frame altitudes and the clearance under each sample).
    vehicle : Vehicle
        ``speed_mps`` and ``climb_rate_mps`` set the clock.
    step_m : float, optional
        Largest horizontal spacing of samples; default half the DEM cell (so every cell a
        leg crosses is sampled at least twice).
    model : {"copter", "plane", "vtol"}
        How the autopilot flies the items (:data:`FLIGHT_MODELS`, module docstring).
    firmware : {"ardupilot", "px4"}, optional
        Whose rules (:data:`AUTOPILOT_RULES`); default ``vm.firmware``, else ArduPilot's.

    Returns
    -------
    FlownPath

    Raises
    ------
    PlanningError
        Item 0 has no usable position (no home to fly from), or an unknown model.
    """
    if model not in FLIGHT_MODELS:
        raise PlanningError(f"unknown flight model {model!r}; use one of {', '.join(FLIGHT_MODELS)}")
    firmware = firmware or vm.firmware or mi.Firmware.ARDUPILOT.value
    if firmware not in AUTOPILOT_RULES:
        raise PlanningError(f"unknown firmware {firmware!r}; use one of "
                            f"{', '.join(AUTOPILOT_RULES)}")
    rules = AUTOPILOT_RULES[firmware]
    px4 = firmware == mi.Firmware.PX4.value
    items = list(vm.items)
    if not items or not items[0].has_position:
        raise PlanningError(f"vehicle {vm.name}: item 0 is not a home position; "
                            "the mission file must start with the home item")
    step = float(step_m) if step_m else terrain.cell_m / 2.0
    resume = vm.resume
    speed = float(resume.speed_mps if resume is not None and resume.speed_mps
                  else vehicle.speed_mps)
    lat = [it.lat_deg if it.has_position else items[0].lat_deg for it in items]
    lon = [it.lon_deg if it.has_position else items[0].lon_deg for it in items]
    if resume is not None:  # one more position after the items': where the vehicle is
        lat.append(resume.lat_deg)
        lon.append(resume.lon_deg)
    xs, ys = terrain.to_xy(np.array(lat), np.array(lon))
    g0 = float(terrain.height(xs[:1], ys[:1])[0])
    home = items[0]
    if home.frame in mi.AMSL_FRAMES and math.isfinite(home.alt_m):
        home_amsl = float(home.alt_m)
    else:
        home_amsl = g0 if math.isfinite(g0) else 0.0

    f = _Flight(terrain, (float(xs[0]), float(ys[0])), home_amsl, speed,
                float(vehicle.climb_rate_mps), model, rules)
    if resume is not None:
        f.x, f.y, f.z, f.seq, f.airborne = float(xs[-1]), float(ys[-1]), float(resume.alt_amsl_m), -1, True
    order, jump_notes = _execution_order(items, 1 if resume is None else resume.seq)
    f.notes += jump_notes
    land_start = next((it.seq for it in items if it.command == mi.Command.DO_LAND_START), None)
    moves = mi.FAMILIES[mi.Family.MOVES]
    # ArduPilot flies a positional item in frame 2 (MISSION) at its altitude as AMSL
    # (AP_Mission::mavlink_int_to_mission_cmd); PX4 refuses it.
    flyable = mi.ALTITUDE_FRAMES if px4 else mi.ALTITUDE_FRAMES | {mi.Frame.MISSION}
    guided_limit_s = 0.0  # DO_GUIDED_LIMITS' time: how long NAV_GUIDED_ENABLE may hold

    def next_target(pos: int) -> tuple[float, float] | None:
        """Where the next item that moves the vehicle somewhere goes (for climb-outs, splines)."""
        for j in order[pos + 1:]:
            if items[j].command in moves and items[j].has_position:
                return float(xs[j]), float(ys[j])
        return None

    C = mi.Command
    for pos, idx in enumerate(order):
        it = items[idx]
        cmd = it.command
        fam = mi.family(cmd)
        if cmd == C.DO_CHANGE_SPEED:
            if math.isfinite(it.param2) and it.param2 > 0:
                if it.param1 in (2, 3):   # climb / descent speed
                    f.climb_rate = float(it.param2)
                else:                     # 0 airspeed, 1 ground speed
                    f.speed = float(it.param2)
            continue
        if cmd == C.DO_GUIDED_LIMITS:
            guided_limit_s = max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0
            continue
        if fam is mi.Family.HOLDS:
            _hold(f, it, guided_limit_s)
            continue
        if cmd not in moves:
            continue  # passes through: no motion (unknown commands are the sanity check's)
        landing = cmd in (C.NAV_LAND, C.NAV_VTOL_LAND, C.NAV_RETURN_TO_LAUNCH)
        if not landing and (it.frame not in flyable or not math.isfinite(it.alt_m)):
            continue  # no altitude reference: the sanity check reports it
        if cmd == C.NAV_ARC_WAYPOINT and (f.winged or px4):
            f.notes.append(f"item {it.seq} NAV_ARC_WAYPOINT: "
                           + ("PX4 has no arc waypoint (it refuses the item)" if px4 else
                              "ArduPlane has no arc waypoint: it skips the item")
                           + "; not flown")
            continue
        here = (f.x, f.y)
        tx, ty = _target_xy(it, xs, ys, idx, here)
        vertical_takeoff = model == "copter" or cmd == C.NAV_VTOL_TAKEOFF
        if cmd in (C.NAV_TAKEOFF, C.NAV_VTOL_TAKEOFF):
            # ArduCopter takes off where it stands, whatever the item's lat/lon say; PX4 climbs
            # there and then flies on to them.
            z = f.alt(it, f.x, f.y)[2]
            own = (tx, ty) if rules.takeoff_to_position and it.has_position else None
            if not f.airborne:
                f.take_off(it, z, own if own and not vertical_takeoff else next_target(pos),
                           vertical_takeoff)
            elif z > f.z:
                f.add(CRUISE, it.seq, f.x, f.y, z)
            if own is not None and vertical_takeoff and own != (f.x, f.y):
                f.add(CRUISE, it.seq, own[0], own[1], f.z)
            continue
        if landing:
            if not f.airborne:
                f.notes.append(f"item {it.seq} lands before any takeoff")
                break
            _land(f, it, (tx, ty), land_start)
            if pos + 1 < len(order):
                what = "RTL" if cmd == C.NAV_RETURN_TO_LAUNCH else "LAND"
                f.notes.append(f"items after the {what} at item {it.seq} are never flown")
            break
        # Every other move starts with an implicit take-off when the vehicle is on the ground.
        if not f.airborne:
            f.take_off(it, f.alt(it, f.x, f.y)[2], (tx, ty), model == "copter")
        if cmd == C.NAV_SPLINE_WAYPOINT and model == "copter":
            f.spline(it, tx, ty, next_target(pos) or (tx, ty))
        elif cmd == C.NAV_ARC_WAYPOINT:
            f.arc(it, tx, ty, float(it.param1))
        elif cmd == C.NAV_LOITER_TO_ALT:
            # Fly there at the current altitude, then climb or descend to the item's.
            z1 = f.alt(it, tx, ty)[2]
            f.add(CRUISE, it.seq, tx, ty, f.z)
            if f.winged:
                f.circle(it.seq, _radius(it.param2, f), z1)
            else:
                f.add(CRUISE, it.seq, tx, ty, z1)
        elif cmd == C.NAV_CONTINUE_AND_CHANGE_ALT:
            f.add(CRUISE, it.seq, f.x, f.y, f.alt(it, f.x, f.y)[2])
            if f.winged:
                f.notes.append(f"item {it.seq} NAV_CONTINUE_AND_CHANGE_ALT: flown as a climb or "
                               "descent in place (a plane holds its course meanwhile)")
        else:
            f.go(it, tx, ty)
        if cmd == C.NAV_PAYLOAD_PLACE:
            g = f.ground(f.x, f.y)
            if math.isfinite(g):
                z_air = f.z
                f.add(DESCENT, it.seq, f.x, f.y, g)
                f.add(CLIMB, it.seq, f.x, f.y, z_air)
        elif cmd in (C.NAV_WAYPOINT, C.NAV_SPLINE_WAYPOINT):
            hold = max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0
            if hold > 0 and not f.winged:   # a plane cannot hold at a waypoint
                f.add(HOLD, it.seq, f.x, f.y, f.z, hold=hold)
        elif cmd == C.NAV_LOITER_TIME:
            seconds = max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0
            if f.winged:
                f.circle(it.seq, _radius(it.param3, f))
            if seconds > 0:
                f.add(HOLD, it.seq, f.x, f.y, f.z, hold=seconds)
        elif cmd == C.NAV_LOITER_TURNS:
            turns = max(float(it.param1), 0.0) if math.isfinite(it.param1) else 0.0
            radius = _radius(it.param3, f)
            if turns > 0 and radius > 0:
                length = f.circle(it.seq, radius)
                more = (turns - 1.0) * length   # further turns: same ground, more time
                if more > 0:
                    f.add(HOLD, it.seq, f.x, f.y, f.z, hold=more / f.speed, extra=more)
        elif cmd == C.NAV_LOITER_UNLIM:
            if f.winged:
                f.circle(it.seq, _radius(it.param3, f))
            f.notes.append(f"item {it.seq} loiters without limit: items after it are not flown")
            break
    if resume is not None and not f.segs:  # nothing left to fly: it holds where it is
        f.add(HOLD, resume.seq, f.x, f.y, f.z)
    return _sample(vm.name, f.segs, terrain, step, f.climb_rate, home_amsl, f.airborne,
                   tuple(f.notes), f.home_xy, starts_airborne=resume is not None)


def _radius(param: float, f: _Flight) -> float:
    """A loiter radius from its param (sign = direction), or the plane's default; 0 for a
    copter that hovers."""
    r = abs(float(param)) if math.isfinite(param) else 0.0
    return r if r > 0 else (f.rules.loiter_radius_m if f.winged else 0.0)


def _hold(f: _Flight, it: mi.MissionItem, guided_limit_s: float) -> None:
    """A hold command where the vehicle is: the seconds it waits in the air (on the ground
    it is no flight time), and the climb of a NAV_ATTITUDE_TIME; what cannot be timed is
    noted."""
    C = mi.Command
    p1, p2 = it.param1, it.param2
    seconds = max(float(p1), 0.0) if math.isfinite(p1) else 0.0
    if it.command == C.NAV_DELAY and not (math.isfinite(p1) and p1 >= 0):
        f.notes.append(f"item {it.seq} NAV_DELAY waits for a time of day: not timed here")
        seconds = 0.0
    elif it.command == C.NAV_SCRIPT_TIME:
        f.notes.append(f"item {it.seq} NAV_SCRIPT_TIME: the script's motion is not modelled, "
                       "held in place up to its timeout")
        seconds = max(float(p2), 0.0) if math.isfinite(p2) else 0.0
    elif it.command == C.NAV_ATTITUDE_TIME:
        # The climb rate travels in x (ArduPilot nav_attitude_time.climb_rate).
        rate = float(it.lat_deg) if math.isfinite(it.lat_deg) else 0.0
        f.notes.append(f"item {it.seq} NAV_ATTITUDE_TIME: its attitude flight is not modelled "
                       f"(no horizontal drift), held {seconds:g} s climbing at {rate:g} m/s")
        if rate and seconds and f.airborne:
            f.add(CRUISE, it.seq, f.x, f.y, f.z + rate * seconds)
            seconds = max(seconds - abs(rate * seconds) / f.climb_rate, 0.0)
    elif it.command == C.NAV_GUIDED_ENABLE:
        if not (math.isfinite(p1) and p1 > 0.5):
            return  # guided off
        f.notes.append(f"item {it.seq} NAV_GUIDED_ENABLE: a companion computer flies the vehicle "
                       "meanwhile; its motion is not modelled, held in place "
                       + (f"for DO_GUIDED_LIMITS' {guided_limit_s:g} s" if guided_limit_s
                          else "(no DO_GUIDED_LIMITS time: not timed)"))
        seconds = guided_limit_s
    elif it.command not in (C.NAV_DELAY, C.CONDITION_DELAY):
        f.notes.append(f"item {it.seq} {mi.describe_command(it.command)}: waits for a condition "
                       "the checker cannot time")
        seconds = 0.0
    if seconds > 0 and f.airborne:
        f.add(HOLD, it.seq, f.x, f.y, f.z, hold=seconds)


def _land(f: _Flight, it: mi.MissionItem, target: tuple[float, float],
          land_start: int | None) -> None:
    """LAND, VTOL_LAND or RTL as the flight model flies them; the mission ends there.

    Copter (and VTOL for VTOL_LAND): fly to the point at the current altitude and descend
    vertically; RTL first climbs to the autopilot's RTL altitude above home if lower
    (:attr:`AutopilotRules.copter_rtl_alt_m`) and lands at home.  Plane: LAND is the approach,
    a straight descent from where it is to the ground at the point; RTL flies home at its RTL
    altitude and loiters there (ArduPlane at that altitude, PX4 descending to RTL_DESCEND_ALT):
    it does not land.  A PX4 VTOL returns as a plane and lands vertically at home.
    """
    C = mi.Command
    rules = f.rules
    rtl = it.command == C.NAV_RETURN_TO_LAUNCH
    px4_vtol_rtl = rtl and f.model == "vtol" and rules.plane_rtl_loiter_m is not None
    vertical = f.model == "copter" or it.command == C.NAV_VTOL_LAND or px4_vtol_rtl
    hx, hy = f.home_xy
    if rtl and f.winged and not px4_vtol_rtl:
        z = max(f.z, f.home_amsl + rules.plane_rtl_alt_m)
        f.add(CRUISE, it.seq, hx, hy, z)
        loiter = (z if rules.plane_rtl_loiter_m is None
                  else min(z, f.home_amsl + rules.plane_rtl_loiter_m))
        f.circle(it.seq, rules.loiter_radius_m, loiter)
        f.notes.append(f"item {it.seq} RTL: a plane loiters over home at "
                       f"{loiter - f.home_amsl:.0f} m and does not land"
                       + (f"; with an RTL landing option it flies the landing sequence of "
                          f"DO_LAND_START item {land_start} instead" if land_start is not None
                          else ""))
        f.airborne = True
        return
    if rtl:
        target = (hx, hy)
        floor = f.home_amsl + (rules.plane_rtl_alt_m if px4_vtol_rtl else rules.copter_rtl_alt_m)
        if f.z < floor:
            f.add(CRUISE, it.seq, f.x, f.y, floor)
    g = f.ground(*target)
    ground = f.home_amsl if rtl or not math.isfinite(g) else g
    if vertical:
        if target != (f.x, f.y):
            f.add(CRUISE, it.seq, target[0], target[1], f.z)
        f.add(DESCENT, it.seq, target[0], target[1], ground)
    else:
        f.add(DESCENT, it.seq, target[0], target[1], ground)
    f.airborne = False


MAX_EXECUTED_ITEMS = 100_000


def _execution_order(items: Sequence[mi.MissionItem],
                     start: int = 1) -> tuple[list[int], list[str]]:
    """Indices of the items after home in the order the autopilot runs them, from ``start``.

    DO_JUMP (param1 = target seq, param2 = repeat count, -1 = forever) and DO_JUMP_TAG
    (param1 = the tag of a JUMP_TAG item, param2 = repeat count) are unrolled as ArduPilot
    runs them; a loop that repeats forever is flown once round and noted.
    """
    C = mi.Command
    by_seq = {it.seq: i for i, it in enumerate(items)}
    tags: dict[int, int] = {}
    for i, it in enumerate(items):
        if it.command == C.JUMP_TAG and math.isfinite(it.param1):
            tags.setdefault(int(it.param1), i)
    remaining: dict[int, int] = {}
    order: list[int] = []
    notes: list[str] = []
    pc = max(int(start), 1)
    while pc < len(items) and len(order) < MAX_EXECUTED_ITEMS:
        it = items[pc]
        if it.command not in (C.DO_JUMP, C.DO_JUMP_TAG):
            order.append(pc)
            pc += 1
            continue
        where = by_seq if it.command == C.DO_JUMP else tags
        target = where.get(int(it.param1)) if math.isfinite(it.param1) else None
        if target is None:
            what = "item" if it.command == C.DO_JUMP else "tag"
            notes.append(f"item {it.seq} jumps to missing {what} {it.param1:g}: jump ignored")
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


def _ramp(lo: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flattened ``lo[i] + 0..count[i]-1`` for every i, with the owner index of each value."""
    owner = np.repeat(np.arange(count.size), count)
    start = np.repeat(np.cumsum(count) - count, count)
    return owner, lo[owner] + (np.arange(owner.size) - start)


def _leg_fractions(terrain: Terrain, cruise: np.ndarray, x0: np.ndarray, y0: np.ndarray,
                   x1: np.ndarray, y1: np.ndarray, step_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Where to sample each segment: (segment index, fraction along it), sorted.

    Every segment gets both ends; a cruise leg gets samples at most ``step_m`` apart, plus
    every crossing of the lines through the DEM's pixel centres (:meth:`Terrain.crossings`)
    and, between two such crossings, the turning point of the terrain profile.  Between those
    lines the bilinear DEM along a straight line is a quadratic, so the terrain's highest and lowest
    points under the leg are samples: the clearance, AGL and ceiling extremes of a leg flown
    at linearly interpolated altitude are exact, not merely sampled (a one-cell spike
    between two half-cell samples is not missed).
    """
    g = x0.size
    horiz = np.hypot(x1 - x0, y1 - y0)
    n = np.where(cruise, np.maximum(np.ceil(horiz / step_m).astype(np.int64) + 1, 2), 2)
    seg, k = _ramp(np.zeros(g, np.int64), n)
    # The lines between which the terrain is quadratic along a leg (the DEM's own pixel-centre
    # lines for a resampled grid: Terrain.crossings), for the cruise legs.
    legs = np.flatnonzero(cruise)
    owner, frac = terrain.crossings(x0[legs], y0[legs], x1[legs], y1[legs])
    seg, frac = _sorted_unique(np.concatenate([seg, legs[owner]]),
                               np.concatenate([k / (n[seg] - 1), frac]))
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


def _sample(name: str, segs: list[Segment], terrain: Terrain, step_m: float, climb_mps: float,
            home_amsl: float, end_airborne: bool, notes: tuple[str, ...],
            home_xy: tuple[float, float], starts_airborne: bool = False) -> FlownPath:
    """Sample the segment table (vectorised over segments) and put it on the clock."""
    flown = bool(segs)
    if not flown:  # nothing flown: the vehicle sits at home
        segs = [Segment(HOLD, 0, 0, *home_xy, *home_xy, home_amsl, home_amsl, False, home_amsl,
                        home_amsl, 1.0, 0.0, 0.0)]
    col = Segment(*np.array(segs, dtype=np.float64).T)   # one array per field
    kind, src, dst = (c.astype(np.int64) for c in (col.kind, col.from_seq, col.to_seq))
    x0, y0, x1, y1 = col.x0_m, col.y0_m, col.x1_m, col.y1_m
    a0, a1, tref, z0, z1 = col.a0_m, col.a1_m, col.terrain_ref, col.z0_m, col.z1_m
    speed, hold, extra = col.speed_mps, col.hold_s, col.extra_m
    # Every segment with a horizontal extent is sampled densely (a plane's climb-out and
    # approach too); vertical ones and holds keep their two ends.
    seg, frac = _leg_fractions(terrain, kind != HOLD, x0, y0, x1, y1, step_m)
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
