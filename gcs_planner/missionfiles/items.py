"""Stitched waypoints -> MAVLink mission items, and the value rules every mission file obeys.

Altitude frames and how the autopilots fly them
-----------------------------------------------
``relative`` (MAV_FRAME_GLOBAL_RELATIVE_ALT, 3)
    ``alt_m`` is metres above *home*.  ArduPilot measures it from the home position set at
    arming (the vehicle's own location then, not item 0 of the file); PX4 likewise.  Both
    autopilots use their barometric/EKF height, so this frame is the most robust and what
    most operators fly.  It is correct over terrain only if the vehicle arms where it was
    planned to start: ``alt_m = alt_amsl_m - home_amsl_m``.
``amsl`` (MAV_FRAME_GLOBAL, 0)
    ``alt_m`` is metres above mean sea level.  ArduPilot converts it with the AMSL altitude
    of its EKF origin (GPS altitude at arming), PX4 with its global position estimate, so
    an AMSL mission inherits the GPS vertical error (a few metres).
``terrain`` (MAV_FRAME_GLOBAL_TERRAIN_ALT, 10)
    ``alt_m`` is metres above the ground under the waypoint: ``alt_amsl_m - ground_m``.
    ArduPilot (``TERRAIN_ENABLE=1``) then keeps that height above its terrain database
    (SRTM tiles sent by the GCS or preloaded on the SD card) or a rangefinder, *along the
    whole leg*: the height above ground is interpolated between waypoints, so the flown
    path follows the terrain and fewer waypoints are needed.  Without terrain data for a
    leg ArduPilot refuses or aborts it (terrain failsafe).  PX4 does not accept frame 10
    in missions (it rejects the upload with MAV_MISSION_UNSUPPORTED_FRAME).

Heading (param4 of NAV_TAKEOFF, NAV_WAYPOINT and NAV_LAND)
----------------------------------------------------------
PX4 multicopters turn to param4 (yaw, degrees) at each item: 0 points them north at every
waypoint.  NaN means "no yaw given": PX4 then follows ``MPC_YAW_MODE`` (by default, face
the next waypoint), and QGroundControl writes NaN (``null`` in a ``.plan``) for PX4.
ArduPilot ignores param4 of these commands (``WP_YAW_BEHAVIOR`` decides) and QGroundControl
writes 0 for it, which every ArduPilot tool reads (Mission Planner's .NET parser may not
read ``nan``).  ``route_items(firmware=...)`` therefore writes NaN for PX4 and 0 for
ArduPilot (:data:`YAW_UNCHANGED`).  Readers keep NaN (``nan`` in ``.waypoints``, ``null`` in
``.plan``) as :data:`math.nan`, so written and read items compare equal.

Mission layout (the ArduPilot / QGroundControl ``.waypoints`` convention)
-------------------------------------------------------------------------
0. home: NAV_WAYPOINT, frame 0, the start with the AMSL altitude of the ground there.
   ArduPilot keeps seq 0 as home and overwrites it at arming; QGroundControl shows it as the
   planned home; PX4 has no home item (MAVSDK and QGC drop it on upload to PX4).
1. NAV_TAKEOFF at home to the first leg's altitude.  ArduCopter climbs vertically and ignores
   latitude/longitude; PX4 climbs at the current position.
2. optionally DO_CHANGE_SPEED to the vehicle's planned cruise speed, so that the autopilot
   flies the speed the endurance and separation checks assumed (ArduCopter otherwise flies
   ``WPNAV_SPEED``, 5 m/s by default).
3. one NAV_WAYPOINT per stitched waypoint after the start.
4. NAV_RETURN_TO_LAUNCH (``end="rtl"``), NAV_LAND at the last waypoint (``end="land"``) or
   nothing (``end="none"``).  RTL is flown by the autopilot in a straight line at
   ``max(current, RTL_ALT)`` (ArduPilot) / ``RTL_RETURN_ALT`` (PX4): it is terrain-safe only
   when the route was planned closed (``return_home``), which ends on a waypoint at home.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

from ..errors import MissionFileError, PlanningError
from ..items import (
    AMSL_FRAMES,
    CMD_DO_CHANGE_SPEED,
    CMD_DO_JUMP,
    CMD_NAV_LAND,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LOITER_TURNS,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_SPLINE_WAYPOINT,
    CMD_NAV_TAKEOFF,
    CMD_NAV_WAYPOINT,
    FRAME_GLOBAL,
    FRAME_GLOBAL_INT,
    FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT,
    FRAME_GLOBAL_TERRAIN_ALT,
    FRAME_GLOBAL_TERRAIN_ALT_INT,
    FRAME_MISSION,
    MissionItem,
)

#: ``--frame`` choice -> MAV_FRAME written on every positional item after home.
FRAMES: dict[str, int] = {
    "relative": FRAME_GLOBAL_RELATIVE_ALT,
    "amsl": FRAME_GLOBAL,
    "terrain": FRAME_GLOBAL_TERRAIN_ALT,
}
#: ``--end`` choices.
ENDS: tuple[str, ...] = ("rtl", "land", "none")
#: Target firmware -> param4 (yaw) written on NAV_TAKEOFF / NAV_WAYPOINT / NAV_LAND: the
#: value that leaves the heading to the autopilot (see "Heading" above).  The keys are
#: those of ``plan.FIRMWARE_TYPES``.
YAW_UNCHANGED: dict[str, float] = {"ardupilot": 0.0, "px4": math.nan}

#: MAV_FRAMEs the readers accept, with the name a message shows.
SUPPORTED_FRAMES: dict[int, str] = {
    FRAME_GLOBAL: "GLOBAL (AMSL)",
    FRAME_MISSION: "MISSION (no position)",
    FRAME_GLOBAL_RELATIVE_ALT: "GLOBAL_RELATIVE_ALT",
    FRAME_GLOBAL_INT: "GLOBAL_INT (AMSL)",
    FRAME_GLOBAL_RELATIVE_ALT_INT: "GLOBAL_RELATIVE_ALT_INT",
    FRAME_GLOBAL_TERRAIN_ALT: "GLOBAL_TERRAIN_ALT",
    FRAME_GLOBAL_TERRAIN_ALT_INT: "GLOBAL_TERRAIN_ALT_INT",
}
#: MAV_CMDs the readers accept (what the planner writes and the checker can fly).
SUPPORTED_COMMANDS: dict[int, str] = {
    CMD_NAV_WAYPOINT: "NAV_WAYPOINT",
    CMD_NAV_LOITER_UNLIM: "NAV_LOITER_UNLIM",
    CMD_NAV_LOITER_TURNS: "NAV_LOITER_TURNS",
    CMD_NAV_LOITER_TIME: "NAV_LOITER_TIME",
    CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
    CMD_NAV_LAND: "NAV_LAND",
    CMD_NAV_TAKEOFF: "NAV_TAKEOFF",
    CMD_NAV_SPLINE_WAYPOINT: "NAV_SPLINE_WAYPOINT",
    CMD_DO_JUMP: "DO_JUMP",
    CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
}
#: Commands whose latitude/longitude is a place the vehicle flies to (or over).
POSITIONAL_COMMANDS = frozenset({
    CMD_NAV_WAYPOINT, CMD_NAV_LOITER_UNLIM, CMD_NAV_LOITER_TURNS, CMD_NAV_LOITER_TIME,
    CMD_NAV_LAND, CMD_NAV_TAKEOFF, CMD_NAV_SPLINE_WAYPOINT,
})

# Decimal places kept in files: 1e-8 deg is ~1 mm, and rounding the items to what the
# writers print makes write -> read an exact round trip.
LATLON_DECIMALS = 8
ALT_DECIMALS = 3


class WaypointLike(Protocol):
    """What :func:`route_items` needs of a stitched waypoint (``stitch.Waypoint``)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ground_m: float
    task: str | None


def describe_supported_commands() -> str:
    """``"16 NAV_WAYPOINT, 17 NAV_LOITER_UNLIM, ..."`` for error messages."""
    return ", ".join(f"{c} {n}" for c, n in sorted(SUPPORTED_COMMANDS.items()))


def item_problem(item: MissionItem) -> tuple[str, str] | None:
    """The first rule ``item`` breaks, as ``(field, message)``, or None when it is valid.

    Rules (shared by both readers and checked by both writers): frame and command are
    supported; lat/lon/alt are finite; param1..4 are finite or NaN (MAVLink's "use the
    default"); a positional command in a global frame has lat in [-90, 90] and lon in
    [-180, 180]; ``current`` and ``autocontinue`` are 0 or 1.

    Parameters
    ----------
    item : MissionItem
        The item to check.

    Returns
    -------
    (str, str) or None
        ``field`` is a :class:`~gcs_planner.items.MissionItem` attribute name, so that a
        reader can translate it to its own column or JSON key.
    """
    if item.frame not in SUPPORTED_FRAMES:
        return "frame", (f"unknown or unsupported frame {item.frame}; supported: "
                         f"{', '.join(f'{f} {n}' for f, n in SUPPORTED_FRAMES.items())}")
    if item.command not in SUPPORTED_COMMANDS:
        return "command", (f"unsupported command {item.command}; supported: "
                           f"{describe_supported_commands()}")
    for name in ("lat_deg", "lon_deg", "alt_m"):
        if not math.isfinite(getattr(item, name)):
            return name, f"{getattr(item, name)} is not a finite number"
    for name in ("param1", "param2", "param3", "param4"):
        if math.isinf(getattr(item, name)):
            return name, f"{getattr(item, name)} is infinite"
    for name in ("current", "autocontinue"):
        if getattr(item, name) not in (0, 1):
            return name, f"{getattr(item, name)} must be 0 or 1"
    if item.command in POSITIONAL_COMMANDS and item.frame != FRAME_MISSION:
        if not -90.0 <= item.lat_deg <= 90.0:
            return "lat_deg", f"latitude {item.lat_deg} is outside [-90, 90]"
        if not -180.0 <= item.lon_deg <= 180.0:
            return "lon_deg", f"longitude {item.lon_deg} is outside [-180, 180]"
    return None


def home_problem(items: Sequence[MissionItem]) -> str | None:
    """Why ``items`` has no usable home item (seq 0, NAV_WAYPOINT, frame AMSL), or None."""
    if not items:
        return ("no mission items: the file must start with the home item "
                "(seq 0, command 16 NAV_WAYPOINT, frame 0 AMSL)")
    home = items[0]
    if home.command != CMD_NAV_WAYPOINT:
        cmd = SUPPORTED_COMMANDS.get(home.command, "")
        return (f"no home item: item 0 is command {home.command} {cmd}, expected "
                "16 NAV_WAYPOINT at the launch position (ArduPilot/QGC put home at seq 0)")
    if home.frame not in AMSL_FRAMES:
        return (f"home item (seq 0) has frame {home.frame}; it must be 0 (altitude AMSL) so "
                "that relative altitudes can be resolved")
    return None


def check_items(items: Sequence[MissionItem], where: str = "mission") -> None:
    """Writer-side validation: refuse to write a file that the readers would reject.

    ``where`` (the file being written) starts the message.

    Raises
    ------
    MissionFileError
        Naming the first item whose seq is not its index, that breaks :func:`item_problem`,
        or the missing home item (:func:`home_problem`).
    """
    for i, it in enumerate(items):
        if it.seq != i:
            raise MissionFileError(f"{where}: item {i} has seq {it.seq}; items must be "
                                   "numbered 0..n-1 in order")
        problem = item_problem(it)
        if problem is not None:
            raise MissionFileError(f"{where}: item {i} {problem[0]}: {problem[1]}")
    problem = home_problem(items)
    if problem is not None:
        raise MissionFileError(f"{where}: {problem}")


def _rounded(value: float, decimals: int) -> float:
    return round(float(value), decimals) + 0.0  # + 0.0 turns -0.0 into 0.0


def route_items(
    waypoints: Sequence[WaypointLike],
    *,
    home_lat_deg: float | None = None,
    home_lon_deg: float | None = None,
    home_amsl_m: float | None = None,
    frame: str = "relative",
    end: str = "rtl",
    takeoff_alt_m: float | None = None,
    speed_mps: float | None = None,
    hold_s: float = 0.0,
    acceptance_radius_m: float = 0.0,
    firmware: str = "ardupilot",
) -> list[MissionItem]:
    """Mission items for one vehicle's stitched route (see the module docstring for layout).

    Parameters
    ----------
    waypoints : sequence of WaypointLike
        The stitched waypoints (``stitch.Waypoint``), the first being the start (home).
        Any object with ``lat_deg, lon_deg, alt_amsl_m, ground_m, task`` will do.
    home_lat_deg, home_lon_deg : float, optional
        Home position; default the first waypoint's.
    home_amsl_m : float, optional
        AMSL altitude of the ground at home; default the first waypoint's ``ground_m``.
        Relative altitudes are measured from it.
    frame : {"relative", "amsl", "terrain"}
        Altitude frame of every item after home: relative = AMSL - home AMSL (MAV_FRAME 3),
        amsl = AMSL (0), terrain = AMSL - ground under the waypoint (10).
    end : {"rtl", "land", "none"}
        Last item: NAV_RETURN_TO_LAUNCH, NAV_LAND at the last waypoint, or nothing.
    takeoff_alt_m : float, optional
        Take-off altitude above home; default the altitude of the first leg at the start
        (``waypoints[0].alt_amsl_m - home_amsl_m``, i.e. H_safety).
    speed_mps : float, optional
        When given, a DO_CHANGE_SPEED (ground speed) follows the take-off.
    hold_s : float
        Hold time (param1) at task waypoints (those with a ``task`` other than the
        start's label, which a closed route's final waypoint repeats).
    acceptance_radius_m : float
        Acceptance radius (param2) of every waypoint; 0 = the autopilot's default
        (ArduPilot ``WPNAV_RADIUS``, PX4 ``NAV_ACC_RAD``).
    firmware : {"ardupilot", "px4"}
        The autopilot the items are for; it decides param4 (yaw) of the take-off, the
        waypoints and the landing: 0 for ArduPilot (ignored), NaN for PX4 (keep the yaw
        mode, i.e. face the next waypoint, instead of turning north).  Write the items of
        a PX4 vehicle with ``write_plan(..., firmware="px4")``.

    Returns
    -------
    list of MissionItem
        seq 0..n-1; lat/lon rounded to 1e-8 deg, altitudes to 1 mm (what the files hold).

    Raises
    ------
    PlanningError
        On an unknown ``frame``/``end``/``firmware``, no waypoints, a take-off altitude
        <= 0 or a speed <= 0.
    """
    if firmware not in YAW_UNCHANGED:
        raise PlanningError(f"unknown firmware {firmware!r}; use one of "
                            f"{', '.join(YAW_UNCHANGED)}")
    yaw = YAW_UNCHANGED[firmware]
    if frame not in FRAMES:
        raise PlanningError(f"unknown altitude frame {frame!r}; use one of {', '.join(FRAMES)}")
    if end not in ENDS:
        raise PlanningError(f"unknown mission end {end!r}; use one of {', '.join(ENDS)}")
    if not waypoints:
        raise PlanningError("a route needs at least its start waypoint to become a mission")
    start = waypoints[0]
    lat0 = start.lat_deg if home_lat_deg is None else home_lat_deg
    lon0 = start.lon_deg if home_lon_deg is None else home_lon_deg
    home_amsl = start.ground_m if home_amsl_m is None else home_amsl_m
    climb_m = start.alt_amsl_m - home_amsl if takeoff_alt_m is None else takeoff_alt_m
    if not (math.isfinite(climb_m) and climb_m > 0):
        raise PlanningError(f"take-off altitude {climb_m:.1f} m above home must be positive; "
                            "check the start altitude or pass a take-off altitude")
    if speed_mps is not None and not (math.isfinite(speed_mps) and speed_mps > 0):
        raise PlanningError(f"cruise speed {speed_mps} m/s must be positive")
    mav_frame = FRAMES[frame]

    def alt_in_frame(alt_amsl_m: float, ground_m: float) -> float:
        if frame == "relative":
            return alt_amsl_m - home_amsl
        if frame == "terrain":
            return alt_amsl_m - ground_m
        return alt_amsl_m

    def item(command: int, item_frame: int, lat: float = 0.0, lon: float = 0.0,
             alt: float = 0.0, *params: float, current: int = 0) -> MissionItem:
        p = [float(v) for v in params] + [0.0] * (4 - len(params))
        return MissionItem(
            seq=len(items), frame=item_frame, command=command,
            lat_deg=_rounded(lat, LATLON_DECIMALS), lon_deg=_rounded(lon, LATLON_DECIMALS),
            alt_m=_rounded(alt, ALT_DECIMALS), param1=p[0], param2=p[1], param3=p[2],
            param4=p[3], current=current, autocontinue=1)

    items: list[MissionItem] = []
    items.append(item(CMD_NAV_WAYPOINT, FRAME_GLOBAL, lat0, lon0, home_amsl, current=1))
    if len(waypoints) == 1:
        return items  # nothing to fly: no task for this vehicle
    items.append(item(CMD_NAV_TAKEOFF, mav_frame, lat0, lon0,
                      alt_in_frame(home_amsl + climb_m, home_amsl), 0.0, 0.0, 0.0, yaw))
    if speed_mps is not None:
        # param1 1 = ground speed, param3 -1 = leave the throttle alone (ArduPilot/PX4).
        items.append(item(CMD_DO_CHANGE_SPEED, FRAME_MISSION, 0.0, 0.0, 0.0,
                          1.0, float(speed_mps), -1.0, 0.0))
    for wp in waypoints[1:]:
        # stitch labels the start and a closed route's return to it "home": not a task.
        hold = hold_s if wp.task is not None and wp.task != start.task else 0.0
        items.append(item(CMD_NAV_WAYPOINT, mav_frame, wp.lat_deg, wp.lon_deg,
                          alt_in_frame(wp.alt_amsl_m, wp.ground_m), hold, acceptance_radius_m,
                          0.0, yaw))
    last = waypoints[-1]
    if end == "rtl":
        items.append(item(CMD_NAV_RETURN_TO_LAUNCH, FRAME_MISSION))
    elif end == "land":
        items.append(item(CMD_NAV_LAND, mav_frame, last.lat_deg, last.lon_deg, 0.0,
                          0.0, 0.0, 0.0, yaw))
    for it in items:
        problem = item_problem(it)
        if problem is not None:
            raise PlanningError(f"mission item {it.seq} field {problem[0]}: {problem[1]}")
    return items
