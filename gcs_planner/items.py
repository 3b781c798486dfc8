"""The mission item: one row of a .waypoints file, one SimpleItem of a .plan, one MISSION_ITEM_INT.

Exporters write them, readers parse them, the uploader sends them and the checker flies them,
so this is the one representation that every edge of the tool agrees on.  Fields follow
MAVLink's MISSION_ITEM_INT (x = latitude, y = longitude, z = altitude) but keep degrees as
floats; the wire conversion to int32 * 1e7 happens only in :mod:`gcs_planner.mavlink`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

# MAV_FRAME values used by missions (common.xml).
FRAME_GLOBAL = 0                    # altitude AMSL
FRAME_MISSION = 2                   # no position (e.g. DO_ commands)
FRAME_GLOBAL_RELATIVE_ALT = 3       # altitude above home
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_GLOBAL_TERRAIN_ALT = 10       # altitude above ground (terrain following)
FRAME_GLOBAL_TERRAIN_ALT_INT = 11

# MAV_CMD values the planner writes and the checker understands.
CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_UNLIM = 17
CMD_NAV_LOITER_TURNS = 18
CMD_NAV_LOITER_TIME = 19
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_NAV_SPLINE_WAYPOINT = 82
CMD_DO_CHANGE_SPEED = 178
CMD_DO_JUMP = 177

# Frame families: the altitude reference of an item, whichever int/float variant it uses.
AMSL_FRAMES = frozenset({FRAME_GLOBAL, FRAME_GLOBAL_INT})
RELATIVE_FRAMES = frozenset({FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({FRAME_GLOBAL_TERRAIN_ALT, FRAME_GLOBAL_TERRAIN_ALT_INT})


@dataclass(frozen=True)
class MissionItem:
    """One mission item in MAVLink terms (MISSION_ITEM_INT fields, degrees as floats).

    Attributes
    ----------
    seq : int
        Sequence number; 0 is home in ArduPilot/QGC ``.waypoints`` files.
    frame : int
        MAV_FRAME of ``alt_m`` (0 AMSL, 3 relative to home, 10 above terrain, ...).
    command : int
        MAV_CMD (16 waypoint, 22 takeoff, 20 RTL, 21 land, ...).
    current : int
        1 for the item the vehicle should start at (QGC writes 1 on home).
    autocontinue : int
        1 to continue to the next item automatically.
    param1..param4 : float
        Command parameters (hold time, acceptance radius, ... per MAV_CMD).
    lat_deg, lon_deg : float
        WGS84 position (x, y of MISSION_ITEM_INT).
    alt_m : float
        Altitude in ``frame`` (z of MISSION_ITEM_INT).
    """

    seq: int
    frame: int
    command: int
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    current: int = 0
    autocontinue: int = 1

    def with_seq(self, seq: int) -> MissionItem:
        """A copy renumbered to ``seq``."""
        return replace(self, seq=seq)
