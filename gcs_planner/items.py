"""The MAVLink mission vocabulary: the item, its frames and commands, their families and rules.

This module is the one owner of what a mission item *is*.  Exporters write
:class:`MissionItem` lists, readers parse them, the uploader sends them and the checker flies
them; every one of them asks this module what a frame or a command means:

- :class:`Frame` and :class:`Command`: MAV_FRAME and MAV_CMD values by name (common.xml and
  ardupilotmega.xml), with :func:`describe_frame` / :func:`describe_command` for messages;
- the command families (:class:`Family`, :func:`family`): what the checker does with each
  command: fly it (``MOVES``), wait (``HOLDS``), change the order of execution (``JUMPS``), or
  pass through it without motion (``PASSES``); fence and rally items belong to the other two
  mission types (``FENCE``, ``RALLY``);
- frame families (:data:`AMSL_FRAMES`, :data:`RELATIVE_FRAMES`, :data:`TERRAIN_FRAMES`) and the
  commands whose x/y are a latitude/longitude (:data:`POSITIONAL_COMMANDS`) or plain numbers
  (:data:`RAW_XY_COMMANDS`);
- the item rules every file obeys (:func:`item_problem`, :func:`home_problem`,
  :func:`check_items`) and what MISSION_ITEM_INT can carry (:func:`wire_problem`);
- :class:`Firmware`: the autopilots, with their QGroundControl ``firmwareType`` code and the
  yaw (param4) that leaves the heading to them.

Fields follow MAVLink's MISSION_ITEM_INT (x = latitude, y = longitude, z = altitude) but keep
degrees as floats; the wire conversion to int32 * 1e7 happens only in
:mod:`gcs_planner.mavlink.link`.  For the few commands whose x/y are not a position
(:data:`RAW_XY_COMMANDS`, e.g. DO_DIGICAM_CONTROL's shutter command in x) ``lat_deg`` and
``lon_deg`` hold those numbers as the file gives them, and they travel unscaled, as ArduPilot
(``AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT``) reads them.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, replace

from .errors import MissionFileError


class Frame(enum.IntEnum):
    """MAV_FRAME values a mission item may use (common.xml)."""

    GLOBAL = 0                      # altitude AMSL
    LOCAL_NED = 1
    MISSION = 2                     # no position (DO_ commands)
    GLOBAL_RELATIVE_ALT = 3         # altitude above home
    LOCAL_ENU = 4
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    LOCAL_OFFSET_NED = 7
    BODY_NED = 8
    BODY_OFFSET_NED = 9
    GLOBAL_TERRAIN_ALT = 10         # altitude above the ground (terrain following)
    GLOBAL_TERRAIN_ALT_INT = 11


class Command(enum.IntEnum):
    """MAV_CMD values of mission items (common.xml and ardupilotmega.xml)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_LAND_LOCAL = 23
    NAV_TAKEOFF_LOCAL = 24
    NAV_FOLLOW = 25
    NAV_CONTINUE_AND_CHANGE_ALT = 30
    NAV_LOITER_TO_ALT = 31
    DO_FOLLOW = 32
    DO_FOLLOW_REPOSITION = 33
    DO_ORBIT = 34
    DO_FIGURE_EIGHT = 35
    NAV_ARC_WAYPOINT = 36           # ArduCopter 4.7: an arc from the previous item to this one
    NAV_ROI = 80
    NAV_PATHPLANNING = 81
    NAV_SPLINE_WAYPOINT = 82
    NAV_ALTITUDE_WAIT = 83
    NAV_VTOL_TAKEOFF = 84
    NAV_VTOL_LAND = 85
    NAV_GUIDED_ENABLE = 92
    NAV_DELAY = 93
    NAV_PAYLOAD_PLACE = 94
    CONDITION_DELAY = 112
    CONDITION_CHANGE_ALT = 113
    CONDITION_DISTANCE = 114
    CONDITION_YAW = 115
    DO_SET_MODE = 176
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_SET_PARAMETER = 180
    DO_SET_RELAY = 181
    DO_REPEAT_RELAY = 182
    DO_SET_SERVO = 183
    DO_REPEAT_SERVO = 184
    DO_FLIGHTTERMINATION = 185
    DO_CHANGE_ALTITUDE = 186
    DO_SET_ACTUATOR = 187
    DO_RETURN_PATH_START = 188
    DO_LAND_START = 189
    DO_RALLY_LAND = 190
    DO_GO_AROUND = 191
    DO_REPOSITION = 192
    DO_PAUSE_CONTINUE = 193
    DO_SET_REVERSE = 194
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI_WPNEXT_OFFSET = 196
    DO_SET_ROI_NONE = 197
    DO_SET_ROI_SYSID = 198
    DO_CONTROL_VIDEO = 200
    DO_SET_ROI = 201
    DO_DIGICAM_CONFIGURE = 202
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONFIGURE = 204
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_FENCE_ENABLE = 207
    DO_PARACHUTE = 208
    DO_MOTOR_TEST = 209
    DO_INVERTED_FLIGHT = 210
    DO_GRIPPER = 211
    DO_AUTOTUNE_ENABLE = 212
    NAV_SET_YAW_SPEED = 213
    DO_SET_CAM_TRIGG_INTERVAL = 214
    DO_SET_RESUME_REPEAT_DIST = 215
    DO_SPRAYER = 216
    DO_SEND_SCRIPT_MESSAGE = 217
    DO_AUX_FUNCTION = 218
    DO_MOUNT_CONTROL_QUAT = 220
    DO_GUIDED_MASTER = 221
    DO_GUIDED_LIMITS = 222
    DO_ENGINE_CONTROL = 223
    DO_SET_MISSION_CURRENT = 224
    OBLIQUE_SURVEY = 260
    DO_SET_STANDARD_MODE = 262
    SET_CAMERA_MODE = 530
    SET_CAMERA_ZOOM = 531
    SET_CAMERA_FOCUS = 532
    SET_CAMERA_SOURCE = 534
    JUMP_TAG = 600
    DO_JUMP_TAG = 601
    DO_GIMBAL_MANAGER_PITCHYAW = 1000
    DO_GIMBAL_MANAGER_CONFIGURE = 1001
    IMAGE_START_CAPTURE = 2000
    IMAGE_STOP_CAPTURE = 2001
    DO_TRIGGER_CONTROL = 2003
    VIDEO_START_CAPTURE = 2500
    VIDEO_STOP_CAPTURE = 2501
    DO_VTOL_TRANSITION = 3000
    CONDITION_GATE = 4501
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100
    DO_WINCH = 42600
    NAV_SCRIPT_TIME = 42702
    NAV_ATTITUDE_TIME = 42703


class Family(enum.Enum):
    """What a command does to the vehicle's path (what the checker flies)."""

    MOVES = "moves the vehicle"
    HOLDS = "holds"
    JUMPS = "jumps"
    PASSES = "passes through"
    FENCE = "fence item"
    RALLY = "rally point"


_MOVES = frozenset({
    Command.NAV_WAYPOINT, Command.NAV_LOITER_UNLIM, Command.NAV_LOITER_TURNS,
    Command.NAV_LOITER_TIME, Command.NAV_RETURN_TO_LAUNCH, Command.NAV_LAND,
    Command.NAV_TAKEOFF, Command.NAV_CONTINUE_AND_CHANGE_ALT, Command.NAV_LOITER_TO_ALT,
    Command.NAV_SPLINE_WAYPOINT, Command.NAV_VTOL_TAKEOFF, Command.NAV_VTOL_LAND,
    Command.NAV_PAYLOAD_PLACE, Command.NAV_ARC_WAYPOINT,
})
# NAV_GUIDED_ENABLE hands the vehicle to a companion computer: held (bounded by
# DO_GUIDED_LIMITS' time), its motion not modelled.
_HOLDS = frozenset({
    Command.NAV_DELAY, Command.CONDITION_DELAY, Command.NAV_ALTITUDE_WAIT,
    Command.NAV_SCRIPT_TIME, Command.NAV_ATTITUDE_TIME, Command.NAV_GUIDED_ENABLE,
})
_JUMPS = frozenset({Command.DO_JUMP, Command.DO_JUMP_TAG})
_FENCE = frozenset({
    Command.NAV_FENCE_RETURN_POINT, Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION, Command.NAV_FENCE_CIRCLE_INCLUSION,
    Command.NAV_FENCE_CIRCLE_EXCLUSION,
})
#: Every known command by family (the README's command table is made from it).
FAMILIES: dict[Family, frozenset[Command]] = {
    Family.MOVES: _MOVES,
    Family.HOLDS: _HOLDS,
    Family.JUMPS: _JUMPS,
    Family.FENCE: _FENCE,
    Family.RALLY: frozenset({Command.NAV_RALLY_POINT}),
}
FAMILIES[Family.PASSES] = frozenset(Command) - frozenset().union(*FAMILIES.values())

#: Commands whose x/y are a latitude/longitude (range-checked; a target the checker may use).
POSITIONAL_COMMANDS: frozenset[Command] = _MOVES | _FENCE | frozenset({
    Command.NAV_RALLY_POINT, Command.NAV_ROI, Command.DO_ORBIT, Command.DO_FIGURE_EIGHT,
    Command.DO_SET_HOME, Command.DO_RETURN_PATH_START, Command.DO_LAND_START,
    Command.DO_RALLY_LAND, Command.DO_GO_AROUND, Command.DO_REPOSITION,
    Command.DO_SET_ROI_LOCATION, Command.DO_SET_ROI, Command.CONDITION_GATE,
})
#: Commands whose x/y are plain numbers on the wire, not degrees * 1e7 (ArduPilot
#: ``AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT``; NAV_SCRIPT_TIME's arguments 3 and
#: 4, which AP_Mission keeps as int16 and MAVProxy sends unscaled).
RAW_XY_COMMANDS: frozenset[Command] = frozenset({
    Command.DO_DIGICAM_CONFIGURE, Command.DO_DIGICAM_CONTROL, Command.NAV_ATTITUDE_TIME,
    Command.DO_GIMBAL_MANAGER_PITCHYAW, Command.NAV_SCRIPT_TIME,
})

# Frame families: the altitude reference of an item, whichever int/float variant it uses.
AMSL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT})
RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT})
#: Frames with a latitude/longitude and an altitude reference.
ALTITUDE_FRAMES = AMSL_FRAMES | RELATIVE_FRAMES | TERRAIN_FRAMES


def family(command: int) -> Family | None:
    """The :class:`Family` of ``command``; None for a command this vocabulary does not know."""
    for fam, members in FAMILIES.items():
        if command in members:
            return fam
    return None


def altitude_reference(frame: int) -> str | None:
    """``"amsl"``, ``"relative"`` (to home) or ``"terrain"`` for a global frame, else None."""
    if frame in AMSL_FRAMES:
        return "amsl"
    if frame in RELATIVE_FRAMES:
        return "relative"
    if frame in TERRAIN_FRAMES:
        return "terrain"
    return None


def describe_command(command: int) -> str:
    """``"16 NAV_WAYPOINT"``, or ``"31000 (unknown command)"``."""
    try:
        return f"{int(command)} {Command(command).name}"
    except ValueError:
        return f"{command} (unknown command)"


def describe_frame(frame: int) -> str:
    """``"3 GLOBAL_RELATIVE_ALT"``, or ``"42 (unknown frame)"``."""
    try:
        return f"{int(frame)} {Frame(frame).name}"
    except ValueError:
        return f"{frame} (unknown frame)"


#: How a vehicle flies each command, in the checker and the fake autopilot (ArduCopter,
#: ArduPlane and QuadPlane semantics).
FLIGHT_MODELS: tuple[str, ...] = ("copter", "plane", "vtol")
#: What the fake autopilot does when its battery runs low (ArduPilot ``BATT_FS_LOW_ACT``).
FAILSAFE_ACTIONS: tuple[str, ...] = ("none", "land", "rtl")


class Firmware(str, enum.Enum):
    """The autopilots a mission is written for.

    ``qgc_code`` is MAV_AUTOPILOT as QGroundControl writes ``firmwareType`` in a ``.plan``;
    ``yaw_unchanged`` the param4 of NAV_TAKEOFF / NAV_WAYPOINT / NAV_LAND that leaves the heading
    to the autopilot: ArduPilot ignores it (``WP_YAW_BEHAVIOR`` decides) and QGroundControl writes
    0; PX4 turns to a given yaw at every item, NaN keeps ``MPC_YAW_MODE`` (face the next
    waypoint), which QGroundControl writes as ``null``.
    """

    ARDUPILOT = "ardupilot"
    PX4 = "px4"

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)

    @property
    def qgc_code(self) -> int:
        """``firmwareType`` of a ``.plan`` (MAV_AUTOPILOT_ARDUPILOTMEGA 3, MAV_AUTOPILOT_PX4 12)."""
        return 3 if self is Firmware.ARDUPILOT else 12

    @property
    def yaw_unchanged(self) -> float:
        """param4 that leaves the heading to the autopilot (0 for ArduPilot, NaN for PX4)."""
        return 0.0 if self is Firmware.ARDUPILOT else math.nan

    @classmethod
    def from_qgc(cls, code: object) -> Firmware | None:
        """The firmware of a ``firmwareType``; None for 0 (generic) and anything else."""
        return next((f for f in cls if f.qgc_code == code), None)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """``("ardupilot", "px4")`` for messages and CLI choices."""
        return tuple(f.value for f in cls)


@dataclass(frozen=True)
class MissionItem:
    """One mission item in MAVLink terms (MISSION_ITEM_INT fields, degrees as floats).

    Attributes
    ----------
    seq : int
        Sequence number; 0 is home in ArduPilot/QGC ``.waypoints`` files.
    frame : int
        MAV_FRAME of ``alt_m`` (:class:`Frame`: 0 AMSL, 3 relative to home, 10 above terrain).
    command : int
        MAV_CMD (:class:`Command`: 16 waypoint, 22 takeoff, 20 RTL, 21 land, ...).
    current : int
        1 for the item the vehicle should start at (QGC writes 1 on home).
    autocontinue : int
        1 to continue to the next item automatically.
    param1..param4 : float
        Command parameters (hold time, acceptance radius, ... per MAV_CMD); NaN = default.
    lat_deg, lon_deg : float
        WGS84 position (x, y of MISSION_ITEM_INT); NaN = none given.  For
        :data:`RAW_XY_COMMANDS` the plain numbers of x and y.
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

    @property
    def latlon_unset(self) -> bool:
        """True at latitude/longitude 0, 0: what writers put where the vehicle supplies the
        position (RTL, LAND here, a home the vehicle sets itself), never a place to fly to."""
        return self.lat_deg == 0 and self.lon_deg == 0

    @property
    def has_position(self) -> bool:
        """True for a positional command at a usable lat/lon (finite, in range, not 0/0)."""
        lat, lon = self.lat_deg, self.lon_deg
        return (self.command in POSITIONAL_COMMANDS and self.frame != Frame.MISSION
                and math.isfinite(lat) and math.isfinite(lon)
                and -90 <= lat <= 90 and -180 <= lon <= 180 and not self.latlon_unset)


# -- the item rules --------------------------------------------------------------------------

_FLOAT32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
_INT32_MAX = 2**31 - 1


def item_problem(item: MissionItem) -> tuple[str, str] | None:
    """The first rule ``item`` breaks, as ``(field, message)``, or None when it is valid.

    Rules (shared by every reader and checked by every writer): frame in 0..255 and command
    in 0..65535 (unknown ones are valid items: the checker warns about them); no infinite
    value; a positional command (:data:`POSITIONAL_COMMANDS`) outside frame MISSION has a
    latitude in [-90, 90] and a longitude in [-180, 180] (NaN: none given); ``current`` and
    ``autocontinue`` are 0 or 1.

    Returns
    -------
    (str, str) or None
        ``field`` is a :class:`MissionItem` attribute name, so that a reader can translate it
        to its own column or JSON key.
    """
    if not 0 <= item.frame <= 255:
        return "frame", f"{item.frame} is not a MAV_FRAME (0..255)"
    if not 0 <= item.command <= 65535:
        return "command", f"{item.command} is not a MAV_CMD (0..65535)"
    # One sum on the common path: it is finite unless a value is infinite or NaN.
    if not math.isfinite(item.lat_deg + item.lon_deg + item.alt_m + item.param1 + item.param2
                         + item.param3 + item.param4):
        for name in ("lat_deg", "lon_deg", "alt_m", "param1", "param2", "param3", "param4"):
            if math.isinf(getattr(item, name)):
                return name, f"{getattr(item, name)} is not a finite number"
    for name in ("current", "autocontinue"):
        if getattr(item, name) not in (0, 1):
            return name, f"{getattr(item, name)} must be 0 or 1"
    if item.command in POSITIONAL_COMMANDS and item.frame != Frame.MISSION:
        if not -90.0 <= item.lat_deg <= 90.0:
            return "lat_deg", f"latitude {item.lat_deg} is outside [-90, 90]"
        if not -180.0 <= item.lon_deg <= 180.0:
            return "lon_deg", f"longitude {item.lon_deg} is outside [-180, 180]"
    return None


def wire_problem(item: MissionItem) -> str | None:
    """Why MISSION_ITEM_INT cannot carry ``item`` as it is, or None.

    x and y are int32 (degrees * 1e7, or the plain number for :data:`RAW_XY_COMMANDS`; NaN
    travels as INT32_MAX, MAVLink's "unset"), z and the params float32 (NaN travels as it is),
    seq and command uint16, frame, current and autocontinue uint8.
    """
    if not 0 <= item.seq <= 65535:
        return f"seq {item.seq} does not fit MISSION_ITEM_INT (0..65535)"
    problem = item_problem(item)
    if problem is not None:
        return f"{problem[0]}: {problem[1]}"
    scale = 1.0 if item.command in RAW_XY_COMMANDS else 1e7
    for name in ("lat_deg", "lon_deg"):
        v = getattr(item, name)
        if not math.isnan(v) and abs(round(v * scale)) > _INT32_MAX:
            what = "x" if name == "lat_deg" else "y"
            return f"{name} {v} does not fit MISSION_ITEM_INT's int32 {what}"
    for name in ("alt_m", "param1", "param2", "param3", "param4"):
        v = getattr(item, name)
        if abs(v) > _FLOAT32_MAX:
            return f"{name} {v} does not fit a float32"
    return None


def home_problem(items: Sequence[MissionItem]) -> str | None:
    """Why ``items`` has no usable home item, or None.

    Home is seq 0, a NAV_WAYPOINT in an AMSL frame (the ArduPilot / QGroundControl convention)
    or in a relative frame at 0 m (a home made by a reader for a file without a home row: on
    the ground where the vehicle arms), at a position other than 0, 0.
    """
    if not items:
        return ("no mission items: the file must start with the home item "
                "(seq 0, command 16 NAV_WAYPOINT, frame 0 AMSL)")
    home = items[0]
    if home.command != Command.NAV_WAYPOINT:
        return (f"no home item: item 0 is command {describe_command(home.command)}, expected "
                "16 NAV_WAYPOINT at the launch position (ArduPilot/QGC put home at seq 0)")
    if home.frame not in AMSL_FRAMES and not (home.frame in RELATIVE_FRAMES and home.alt_m == 0):
        return (f"home item (seq 0) has frame {describe_frame(home.frame)}; it must be 0 "
                "(altitude AMSL) so that relative altitudes can be resolved")
    if not (math.isfinite(home.lat_deg) and math.isfinite(home.lon_deg)
            and math.isfinite(home.alt_m)):
        return "home item (seq 0) has no position (NaN latitude, longitude or altitude)"
    if home.latlon_unset:
        return ("home item (seq 0) has no position (latitude/longitude 0, 0, which readers "
                "take as a home the vehicle sets itself)")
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
