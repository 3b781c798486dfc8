"""Stitched waypoints -> MAVLink mission items: the layout of the missions the planner writes.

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
ArduPilot (:attr:`gcs_planner.items.Firmware.yaw_unchanged`).  Readers keep NaN (``nan`` in ``.waypoints``, ``null`` in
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

from ..errors import PlanningError
from ..items import Command, Firmware, Frame, MissionItem, item_problem

#: ``--frame`` choice -> MAV_FRAME written on every positional item after home.
FRAMES: dict[str, Frame] = {
    "relative": Frame.GLOBAL_RELATIVE_ALT,
    "amsl": Frame.GLOBAL,
    "terrain": Frame.GLOBAL_TERRAIN_ALT,
}
#: ``--end`` choices.
ENDS: tuple[str, ...] = ("rtl", "land", "none")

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
    if firmware not in Firmware.names():
        raise PlanningError(f"unknown firmware {firmware!r}; use one of "
                            f"{', '.join(Firmware.names())}")
    yaw = Firmware(firmware).yaw_unchanged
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
    items.append(item(Command.NAV_WAYPOINT, Frame.GLOBAL, lat0, lon0, home_amsl, current=1))
    if len(waypoints) == 1:
        return items  # nothing to fly: no task for this vehicle
    items.append(item(Command.NAV_TAKEOFF, mav_frame, lat0, lon0,
                      alt_in_frame(home_amsl + climb_m, home_amsl), 0.0, 0.0, 0.0, yaw))
    if speed_mps is not None:
        # param1 1 = ground speed, param3 -1 = leave the throttle alone (ArduPilot/PX4).
        items.append(item(Command.DO_CHANGE_SPEED, Frame.MISSION, 0.0, 0.0, 0.0,
                          1.0, float(speed_mps), -1.0, 0.0))
    for wp in waypoints[1:]:
        # stitch labels the start and a closed route's return to it "home": not a task.
        hold = hold_s if wp.task is not None and wp.task != start.task else 0.0
        items.append(item(Command.NAV_WAYPOINT, mav_frame, wp.lat_deg, wp.lon_deg,
                          alt_in_frame(wp.alt_amsl_m, wp.ground_m), hold, acceptance_radius_m,
                          0.0, yaw))
    last = waypoints[-1]
    if end == "rtl":
        items.append(item(Command.NAV_RETURN_TO_LAUNCH, Frame.MISSION))
    elif end == "land":
        items.append(item(Command.NAV_LAND, mav_frame, last.lat_deg, last.lon_deg, 0.0,
                          0.0, 0.0, 0.0, yaw))
    for it in items:
        problem = item_problem(it)
        if problem is not None:
            raise PlanningError(f"mission item {it.seq} field {problem[0]}: {problem[1]}")
    return items
