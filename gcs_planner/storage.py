"""What an autopilot keeps of a mission item: its refusals and its stored form, per firmware.

A vehicle does not store every field of MISSION_ITEM_INT.  ArduPilot packs each command into
the 15 bytes of ``AP_Mission::Mission_Command`` (a uint16 ``p1`` and 12 bytes of content: a
``Location``, or a small per-command struct) and rebuilds MISSION_ITEM_INT from them on
download; PX4 keeps floats in ``mission_item_s`` but drops or re-encodes some params; a generic
autopilot (MAVSDK's MissionRawServer) keeps the item as sent.  This module says, for an item
about to be uploaded:

* :func:`refusal`: the MAV_MISSION_RESULT the autopilot answers it with (NaN where ArduPilot
  takes no NaN, a frame or a command PX4 does not take), or None;
* :func:`stored`: the item as the vehicle will hand it back (:class:`Stored`), with one note per
  field that storage changes ("param1 2.5 stored as 2 (uint16)"), and apart from them the
  change of an altitude that ArduPilot keeps in whole centimetres (most altitudes of any file
  that writes millimetres: a count, not a note each).

The fake autopilot stores what :func:`stored` returns, so it behaves as the real one does; the
uploader verifies a download against :func:`stored`, so an upload to a real ArduPilot of a
foreign file verifies while a wrong position, altitude, command or item count still fails.

Written from a reading of ArduPilot ``libraries/AP_Mission/AP_Mission.cpp``
(``sanity_check_params``, ``mavlink_int_to_mission_cmd``, ``mission_cmd_to_mavlink_int``,
``stored_in_location``; the 4.4-4.5 layout with NAV_SCRIPT_TIME's half-float arguments) and
``AP_Mission.h`` (the content structs' field types), ArduPilot PR 31139 for
NAV_ARC_WAYPOINT (Copter 4.7), and PX4 ``src/modules/mavlink/mavlink_mission.cpp``
(``parse_mavlink_mission_item`` / ``format_mavlink_mission_item``, v1.14).  Commands the model
does not know for a firmware are kept as sent (a mismatch then names the field).  C++ turns an
out-of-range float into an integer type as undefined behaviour (wrapping in SITL, saturating on
ARM boards): such a field is not predicted and is left out of the comparison, with a note.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega

from .items import (
    AMSL_FRAMES,
    POSITIONAL_COMMANDS,
    RELATIVE_FRAMES,
    TERRAIN_FRAMES,
    Command,
    Firmware,
    Frame,
    MissionItem,
    describe_command,
)

__all__ = ["Stored", "StorageChanges", "refusal", "stored", "stored_items",
           "storage_changes", "is_plane"]

C = Command
_PARAMS = ("param1", "param2", "param3", "param4")
# Every MAV_CMD of pymavlink's ardupilotmega dialect (ArduPilot is built with that dialect).
_KNOWN = frozenset(k for k, entry in ardupilotmega.enums["MAV_CMD"].items()
                   if not entry.name.endswith("ENUM_END"))
_LOCATION_ALT_MAX_M = 83000.0   # ArduPilot LOCATION_ALT_MAX_M: |alt| beyond is refused


def is_plane(mav_type: int | None) -> bool:
    """True for the MAV_TYPEs ArduPlane flies (1 fixed wing, 19-25 VTOL), whose AP_Mission
    packs NAV_WAYPOINT differently from Copter, Rover and Sub."""
    return mav_type == 1 or (mav_type is not None and 19 <= mav_type <= 25)


@dataclass(frozen=True)
class Stored:
    """An item as the vehicle stores it and hands it back on download.

    Attributes
    ----------
    item : MissionItem
        The item a download returns (seq and current as sent).
    notes : tuple of str
        One line per field that storage changes, e.g. ``"param1 2.5 stored as 2 (uint16)"``.
    loose : frozenset of str
        MissionItem fields whose stored value cannot be predicted (a value out of the range of
        the integer type that holds it); they are not compared.
    rel_tol : dict of str to float
        Fields compared with a coarser relative tolerance (half-float arguments, degrees
        that went through radians).
    alt_change_m : float
        Stored minus sent altitude where ArduPilot's whole centimetres change it (under 1 cm;
        0.0 otherwise).
    """

    item: MissionItem
    notes: tuple[str, ...] = ()
    loose: frozenset[str] = frozenset()
    rel_tol: dict[str, float] | None = None
    alt_change_m: float = 0.0


def _f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


# -- field codecs: what a float becomes in the type that stores it ----------------------------

@dataclass(frozen=True)
class _Int:
    """A C++ integer field the float is converted to (truncated toward zero)."""

    name: str
    lo: int
    hi: int

    def __call__(self, v: float) -> float | None:
        """The stored value, or None when it cannot be predicted (NaN or out of range)."""
        if not math.isfinite(v):
            return None
        t = math.trunc(v)
        return float(t) if self.lo <= t <= self.hi else None


U8, I8 = _Int("uint8", 0, 255), _Int("int8", -128, 127)
U16, I16 = _Int("uint16", 0, 65535), _Int("int16", -32768, 32767)


def _float(v: float) -> float | None:
    return _f32(v)


def _half(v: float) -> float | None:
    return float(np.float16(v)) if math.isfinite(v) and abs(v) <= 65504 else None


def _flag(v: float) -> float | None:
    return 1.0 if v > 0 else 0.0


def _clamped(codec: _Int, top: float) -> Callable[[float], float | None]:
    """``MIN(top, value)`` into ``codec`` (LOITER_TURNS' turns, ArduPlane's radii)."""
    return lambda v: codec(min(top, v)) if math.isfinite(v) else None


def _signed_magnitude(codec: _Int) -> Callable[[float], float | None]:
    """|value| in ``codec`` with the sign kept as a direction bit (loiter radii, arc angle)."""
    def conv(v: float) -> float | None:
        m = codec(abs(v)) if math.isfinite(v) else None
        return None if m is None else (-m if v < 0 else m)
    return conv


def _direction(v: float) -> float | None:
    return -1.0 if v < 0 else 1.0


def _land_direction(v: float) -> float | None:
    return -1.0 if (not math.isnan(v) and v <= -1.1920929e-07) else 1.0


def _turns_radius(v: float) -> float | None:
    # Radii up to 255 m in a byte; larger ones divided by 10 (a flag bit says so).
    if not math.isfinite(v):
        return None
    r = abs(v)
    stored = U8(r) if r <= 255 else (lambda t: None if t is None else t * 10.0)(
        U8(min(255.0, _f32(r * 0.1))))
    return None if stored is None else (-stored if v < 0 else stored)


def _centimetres(codec: _Int) -> Callable[[float], float | None]:
    """Metres kept as integer centimetres (PAYLOAD_PLACE's descent, ENGINE_CONTROL's delay)."""
    def conv(v: float) -> float | None:
        cm = codec(_f32(v * 100.0)) if math.isfinite(v) else None
        return None if cm is None else _f32(cm / 100.0)
    return conv


# -- ArduPilot -------------------------------------------------------------------------------

# The commands whose content is a Location (AP_Mission::stored_in_location): lat, lon and
# altitude kept, the frame reduced to AMSL / relative / terrain.
_AP_LOCATION = frozenset({
    C.NAV_WAYPOINT, C.NAV_LOITER_UNLIM, C.NAV_LOITER_TURNS, C.NAV_LOITER_TIME, C.NAV_LAND,
    C.NAV_TAKEOFF, C.NAV_CONTINUE_AND_CHANGE_ALT, C.NAV_LOITER_TO_ALT, C.NAV_SPLINE_WAYPOINT,
    C.NAV_GUIDED_ENABLE, C.DO_SET_HOME, C.DO_LAND_START, C.DO_GO_AROUND, C.DO_SET_ROI,
    C.NAV_VTOL_TAKEOFF, C.NAV_VTOL_LAND, C.NAV_PAYLOAD_PLACE, C.NAV_ARC_WAYPOINT,
})
_Codecs = dict[str, Callable[[float], "float | None"]]
_P1_U16: _Codecs = {"param1": U16}
# What ArduPilot keeps of each command; a field not named comes back as 0.
_AP_FIELDS: dict[int, _Codecs] = {
    C.NAV_WAYPOINT: _P1_U16,     # Copter, Rover, Sub: the hold in seconds (ArduPlane: below)
    C.NAV_LOITER_UNLIM: {"param3": _signed_magnitude(U16)},
    C.NAV_LOITER_TURNS: {"param1": _clamped(U16, 255.0), "param3": _turns_radius,
                         "param4": _flag},
    C.NAV_LOITER_TIME: {"param1": U16, "param3": _direction, "param4": _flag},
    C.NAV_RETURN_TO_LAUNCH: {},
    C.NAV_LAND: {"param1": U16, "param4": _land_direction},
    C.NAV_TAKEOFF: _P1_U16,
    C.NAV_CONTINUE_AND_CHANGE_ALT: _P1_U16,
    C.NAV_LOITER_TO_ALT: {"param2": _signed_magnitude(U16), "param4": _flag},
    C.NAV_ARC_WAYPOINT: {"param1": _signed_magnitude(U16)},
    C.NAV_SPLINE_WAYPOINT: _P1_U16,
    C.NAV_GUIDED_ENABLE: _P1_U16,
    C.NAV_DELAY: {"param1": _float, "param2": I8, "param3": I8, "param4": I8},
    C.CONDITION_DELAY: {"param1": _float},
    C.CONDITION_DISTANCE: {"param1": _float},
    C.CONDITION_YAW: {"param1": _float, "param2": _float, "param3": I8, "param4": U8},
    C.DO_JUMP: {"param1": U16, "param2": I16},
    C.DO_CHANGE_SPEED: {"param1": U8, "param2": _float, "param3": _float},
    C.DO_SET_HOME: _P1_U16,
    C.DO_SET_RELAY: {"param1": U8, "param2": U8},
    C.DO_REPEAT_RELAY: {"param1": U8, "param2": I16, "param3": _float},
    C.DO_SET_SERVO: {"param1": U8, "param2": U16},
    C.DO_REPEAT_SERVO: {"param1": U8, "param2": U16, "param3": I16, "param4": _float},
    C.DO_LAND_START: {},
    C.DO_GO_AROUND: {},
    C.DO_SET_ROI: _P1_U16,
    C.DO_DIGICAM_CONFIGURE: {"param1": U8, "param2": U16, "param3": U8, "param4": U16,
                             "lat_deg": U8, "lon_deg": U8, "alt_m": _float},
    C.DO_DIGICAM_CONTROL: {"param1": U8, "param2": U8, "param3": I8, "param4": U8,
                           "lat_deg": U8, "lon_deg": U8},
    C.DO_MOUNT_CONTROL: {"param1": _float, "param2": _float, "param3": _float},
    C.DO_SET_CAM_TRIGG_DIST: {"param1": _float, "param3": U8},
    C.DO_FENCE_ENABLE: _P1_U16,
    C.DO_AUX_FUNCTION: {"param1": U16, "param2": U8},
    C.DO_PARACHUTE: _P1_U16,
    C.DO_INVERTED_FLIGHT: _P1_U16,
    C.DO_GRIPPER: {"param1": U8, "param2": U8},
    C.DO_GUIDED_LIMITS: {"param1": U16, "param2": _float, "param3": _float, "param4": _float},
    C.DO_AUTOTUNE_ENABLE: _P1_U16,
    C.NAV_ALTITUDE_WAIT: {"param1": _float, "param2": _float, "param3": U8},
    C.NAV_VTOL_TAKEOFF: {},
    C.NAV_VTOL_LAND: _P1_U16,
    C.DO_VTOL_TRANSITION: {"param1": U8},
    C.DO_SET_REVERSE: _P1_U16,
    C.DO_ENGINE_CONTROL: {"param1": _flag, "param2": _flag, "param3": _centimetres(U16)},
    C.NAV_PAYLOAD_PLACE: {"param1": _centimetres(U16)},
    C.NAV_SET_YAW_SPEED: {"param1": _float, "param2": _float, "param3": U8},
    C.DO_WINCH: {"param1": U8, "param2": U8, "param3": _float, "param4": _float},
    C.DO_SET_RESUME_REPEAT_DIST: _P1_U16,
    C.DO_SPRAYER: _P1_U16,
    C.DO_SEND_SCRIPT_MESSAGE: {"param1": U16, "param2": _float, "param3": _float,
                               "param4": _float},
    C.NAV_SCRIPT_TIME: {"param1": U8, "param2": U8, "param3": _half, "param4": _half,
                        "lat_deg": I16, "lon_deg": I16},
    C.DO_PAUSE_CONTINUE: _P1_U16,
    C.DO_GIMBAL_MANAGER_PITCHYAW: {"param1": I8, "param2": I16, "param3": I8, "param4": I8,
                                   "lat_deg": U8, "alt_m": U8},
}
# NAV_ATTITUDE_TIME: ranges checked before the ints are kept (out of range -> 0).
_AP_FIELDS[C.NAV_ATTITUDE_TIME] = {
    "param1": lambda v: U16(min(max(v, 0.0), 65535.0)) if math.isfinite(v) else None,
    "param2": lambda v: I16(v) if abs(v) <= 180 else 0.0,
    "param3": lambda v: I8(v) if abs(v) <= 90 else 0.0,
    "param4": lambda v: I16(v) if -180 <= v <= 360 else 0.0,
    "lat_deg": I16,
}
_AP_PLANE_WAYPOINT: _Codecs = {"param2": _clamped(U16, 255.0), "param3": _clamped(U16, 255.0)}
# Params that may be NaN (AP_Mission::sanity_check_params); any other NaN is refused.
_AP_NAN_OK = {C.NAV_WAYPOINT: {"param4"}, C.NAV_LAND: {"param4"}, C.NAV_TAKEOFF: {"param4"},
              C.NAV_VTOL_TAKEOFF: {"param4"}, C.NAV_VTOL_LAND: {"param3", "param4"}}
_PARAM_RESULT = {"param1": "MAV_MISSION_INVALID_PARAM1", "param2": "MAV_MISSION_INVALID_PARAM2",
                 "param3": "MAV_MISSION_INVALID_PARAM3", "param4": "MAV_MISSION_INVALID_PARAM4"}


def _ardupilot_refusal(item: MissionItem, plane: bool) -> tuple[str, str] | None:
    if item.command not in _KNOWN:
        return ("MAV_MISSION_UNSUPPORTED", f"{describe_command(item.command)} is not in the "
                "ardupilotmega dialect known here: an ArduPilot built with that dialect refuses "
                "a command it does not know (a newer one may take it)")
    for name in _PARAMS:
        v = getattr(item, name)
        if math.isinf(v) or (math.isnan(v) and name not in _AP_NAN_OK.get(item.command, ())):
            return (_PARAM_RESULT[name], f"ArduPilot refuses {v} in {name} of "
                    f"{describe_command(item.command)} (AP_Mission::sanity_check_params): "
                    "give a number")
    if plane and item.command == C.NAV_SPLINE_WAYPOINT:
        return "MAV_MISSION_UNSUPPORTED", "ArduPlane refuses NAV_SPLINE_WAYPOINT"
    if item.command in _AP_LOCATION:
        frame = _ap_frame(item.frame)
        if frame is None:
            return ("MAV_MISSION_UNSUPPORTED_FRAME", f"ArduPilot refuses frame {item.frame} "
                    f"for {describe_command(item.command)}")
        if math.isnan(item.alt_m) or abs(item.alt_m) >= _LOCATION_ALT_MAX_M:
            return ("MAV_MISSION_INVALID_PARAM7", f"ArduPilot refuses altitude {item.alt_m} "
                    f"of {describe_command(item.command)}")
    return None


def _ap_frame(frame: int) -> int | None:
    """The frame ArduPilot reports for a stored Location: AMSL (frame 2 counted as AMSL),
    relative or terrain; None for one it refuses."""
    if frame in AMSL_FRAMES or frame == Frame.MISSION:
        return Frame.GLOBAL
    if frame in RELATIVE_FRAMES:
        return Frame.GLOBAL_RELATIVE_ALT
    if frame in TERRAIN_FRAMES:
        return Frame.GLOBAL_TERRAIN_ALT
    return None


def _ap_altitude(alt_m: float) -> float:
    """A Location keeps its altitude in integer centimetres (``alt = z * 100.0f``, truncated)
    and hands it back as ``alt * 0.01f``."""
    return _f32(math.trunc(_f32(_f32(alt_m) * 100.0)) * _f32(0.01))


def _ardupilot_stored(item: MissionItem, plane: bool) -> Stored:
    fields = _AP_FIELDS.get(item.command)
    if fields is None:  # not in the AP_Mission read here: kept as sent
        return Stored(item)
    if plane and item.command == C.NAV_WAYPOINT:
        fields = _AP_PLANE_WAYPOINT
    location = item.command in _AP_LOCATION
    values: dict[str, float] = {}
    loose: set[str] = set()
    rel_tol: dict[str, float] = {}
    keys = _PARAMS + (() if location else ("lat_deg", "lon_deg", "alt_m"))
    for name in keys:
        codec = fields.get(name)
        v = getattr(item, name)
        if codec is None:
            values[name] = 0.0
            continue
        out = codec(v)
        if out is None:
            loose.add(name)
            values[name] = v
        else:
            values[name] = out
        if codec is _half:
            rel_tol[name] = 1e-3
    if location:
        frame = _ap_frame(item.frame)
        values["frame"] = frame if frame is not None else item.frame
        values["alt_m"] = _ap_altitude(item.alt_m) if math.isfinite(item.alt_m) else item.alt_m
    else:
        values["frame"] = Frame.GLOBAL   # the frame of a download when there is no Location
    values["autocontinue"] = 1           # ArduPilot keeps none: every item continues
    kept = replace(item, **values)
    change = kept.alt_m - item.alt_m if location and math.isfinite(item.alt_m) else 0.0
    return Stored(kept, tuple(_notes(item, kept, loose, "ArduPilot")), frozenset(loose),
                  rel_tol or None, change if abs(change) > 1e-4 else 0.0)


# -- PX4 ------------------------------------------------------------------------------------

_PX4_GLOBAL = frozenset(AMSL_FRAMES | RELATIVE_FRAMES)
# Commands PX4 takes with a position (global frame), and what it keeps of their params.
_YAW = "yaw"   # param4 kept as a heading: radians wrapped to [0, 2 pi), back to degrees
_PX4_POSITIONAL: dict[int, dict[str, object]] = {
    C.NAV_WAYPOINT: {"param1": _float, "param2": _float, "param4": _YAW},
    C.NAV_LOITER_UNLIM: {"param3": _float, "param4": _YAW},
    C.NAV_LOITER_TIME: {"param1": _float, "param2": _flag, "param3": _float, "param4": _flag},
    C.NAV_LAND: {"param2": U8, "param4": _YAW},
    C.NAV_TAKEOFF: {"param4": _YAW},
    C.NAV_LOITER_TO_ALT: {"param1": _flag, "param2": _float, "param4": _flag},
    C.NAV_VTOL_TAKEOFF: {"param4": _YAW},
    C.NAV_VTOL_LAND: {"param4": _YAW},
}
# Taken with a position but not modelled (kept as sent).
_PX4_POSITIONAL_AS_SENT = frozenset({C.NAV_ROI, C.DO_SET_ROI, C.DO_SET_ROI_LOCATION,
                                     C.CONDITION_GATE})
# Commands PX4 takes in frame 2 (MISSION): params, x, y and z kept as sent.
_PX4_MISSION = frozenset({
    C.DO_JUMP, C.NAV_ROI, C.DO_SET_ROI, C.DO_WINCH, C.DO_GRIPPER, C.DO_CHANGE_SPEED,
    C.DO_SET_HOME, C.DO_LAND_START, C.DO_TRIGGER_CONTROL, C.DO_DIGICAM_CONTROL,
    C.DO_MOUNT_CONFIGURE, C.DO_MOUNT_CONTROL, C.DO_GIMBAL_MANAGER_PITCHYAW, C.SET_CAMERA_FOCUS,
    C.DO_GIMBAL_MANAGER_CONFIGURE, C.IMAGE_START_CAPTURE, C.IMAGE_STOP_CAPTURE,
    C.VIDEO_START_CAPTURE, C.VIDEO_STOP_CAPTURE, C.DO_CONTROL_VIDEO, C.DO_SET_CAM_TRIGG_DIST,
    C.OBLIQUE_SURVEY, C.DO_SET_CAM_TRIGG_INTERVAL, C.SET_CAMERA_MODE, C.DO_VTOL_TRANSITION,
    C.NAV_DELAY, C.NAV_RETURN_TO_LAUNCH, C.DO_SET_ROI_WPNEXT_OFFSET, C.DO_SET_ROI_NONE,
    C.CONDITION_DELAY, C.CONDITION_DISTANCE, C.DO_SET_ACTUATOR,
})


def _px4_refusal(item: MissionItem) -> tuple[str, str] | None:
    cmd = describe_command(item.command)
    if item.frame in _PX4_GLOBAL:
        if item.command not in _PX4_POSITIONAL and item.command not in _PX4_POSITIONAL_AS_SENT:
            return ("MAV_MISSION_UNSUPPORTED", f"PX4 refuses {cmd} in frame {item.frame} (it "
                    "takes it, if at all, in frame 2)" if item.command in _PX4_MISSION else
                    f"PX4 refuses {cmd} (no such mission command)")
        if item.command in (C.NAV_ROI, C.DO_SET_ROI) and item.param1 not in (0, 3):
            return ("MAV_MISSION_INVALID_PARAM1", f"PX4 takes {cmd} with a position only as "
                    "ROI mode 3 (location) or 0 (none)")
        return None
    if item.frame == Frame.MISSION:
        if item.command not in _PX4_MISSION:
            return ("MAV_MISSION_UNSUPPORTED", f"PX4 refuses {cmd} in frame 2 (MISSION)"
                    + (": give it a global frame" if item.command in _PX4_POSITIONAL else ""))
        return None
    return ("MAV_MISSION_UNSUPPORTED_FRAME", f"PX4 refuses frame {item.frame} (it takes 0, 3, "
            "5, 6 and 2)")


def _px4_yaw(v: float) -> float | None:
    if not math.isfinite(v):
        return v
    return math.degrees(math.radians(v) % (2.0 * math.pi))


def _px4_stored(item: MissionItem) -> Stored:
    fields = _PX4_POSITIONAL.get(item.command)
    if item.frame not in _PX4_GLOBAL or fields is None:
        if item.command == C.DO_JUMP and item.frame == Frame.MISSION:
            kept = replace(item, param1=U16(item.param1) or 0.0, param2=U16(item.param2) or 0.0)
            return Stored(kept, tuple(_notes(item, kept, set(), "PX4")))
        return Stored(item)
    values: dict[str, float] = {}
    rel_tol: dict[str, float] = {}
    for name in _PARAMS:
        codec = fields.get(name)
        v = getattr(item, name)
        if codec is None:
            values[name] = 0.0
        elif codec == _YAW:
            values[name] = _px4_yaw(v)
            rel_tol[name] = 1e-5
        else:
            out = codec(v)  # type: ignore[operator]
            values[name] = v if out is None else out
    kept = replace(item, **values)
    return Stored(kept, tuple(_notes(item, kept, set(), "PX4")), rel_tol=rel_tol or None)


# -- both ------------------------------------------------------------------------------------

def _notes(sent: MissionItem, kept: MissionItem, loose: set[str], who: str) -> list[str]:
    """One line per field the vehicle stores differently from what was sent."""
    out = []
    for name in (*_PARAMS, "lat_deg", "lon_deg", "alt_m", "frame", "autocontinue"):
        a, b = getattr(sent, name), getattr(kept, name)
        label = {"lat_deg": "x", "lon_deg": "y", "alt_m": "z"}.get(name, name)
        if name in loose:
            out.append(f"{label} {a:g} does not fit the integer {who} keeps it in: its stored "
                       "value is not predictable and is not compared")
        elif name == "alt_m" and sent.command in _AP_LOCATION and who == "ArduPilot":
            continue    # whole centimetres: Stored.alt_change_m, not a note
        elif name == "frame":  # the frame of an item without a position means nothing
            if (a != b and sent.command in POSITIONAL_COMMANDS
                    and not sent.latlon_unset  # as RTL is written
                    and not (a in AMSL_FRAMES and b in AMSL_FRAMES)):
                out.append(f"frame {a} stored as {b}")
        elif not (a == b or (math.isnan(a) and (math.isnan(b) or b == 0.0))  # NaN: unset
                  or (math.isfinite(a) and math.isfinite(b) and abs(_f32(a) - b) <= 1e-6
                      * max(1.0, abs(a)))):
            out.append(f"{label} {a:g} stored as {b:g}")
    return out


def refusal(item: MissionItem, firmware: str, plane: bool = False) -> tuple[str, str] | None:
    """The MAV_MISSION_RESULT name and a one-line reason with which ``firmware`` refuses
    ``item`` in a mission upload, or None when it takes it.

    ``firmware`` is ``"ardupilot"``, ``"px4"`` or anything else (a generic autopilot that
    takes what MISSION_ITEM_INT carries); ``plane`` selects ArduPlane's rules (:func:`is_plane`).
    """
    if firmware == Firmware.ARDUPILOT.value:
        return _ardupilot_refusal(item, plane)
    if firmware == Firmware.PX4.value:
        return _px4_refusal(item)
    return None


def stored(item: MissionItem, firmware: str, plane: bool = False) -> Stored:
    """``item`` as ``firmware`` stores it and hands it back on download (see the module
    docstring; an item it refuses is returned as sent)."""
    if firmware == Firmware.ARDUPILOT.value:
        return _ardupilot_stored(item, plane)
    if firmware == Firmware.PX4.value:
        return _px4_stored(item)
    return Stored(item)


@dataclass(frozen=True)
class StorageChanges:
    """What ``firmware`` stores of a mission otherwise than sent: ``notes`` one line per field
    (``"item 3 param1 2.5 stored as 2"``), ``centimetre_altitudes`` how many altitudes
    ArduPilot's whole centimetres changed, by at most ``max_altitude_change_m``."""

    notes: tuple[str, ...] = ()
    centimetre_altitudes: int = 0
    max_altitude_change_m: float = 0.0


def storage_changes(items: Sequence[MissionItem], firmware: str,
                    plane: bool = False) -> StorageChanges:
    """The :class:`StorageChanges` of ``items`` stored by ``firmware`` (:func:`stored`)."""
    kept = [(it.seq, stored(it, firmware, plane)) for it in items]
    changes = [abs(k.alt_change_m) for _, k in kept if k.alt_change_m]
    return StorageChanges(tuple(f"item {seq} {note}" for seq, k in kept for note in k.notes),
                          len(changes), max(changes, default=0.0))


def stored_items(items: Sequence[MissionItem], firmware: str,
                 plane: bool = False) -> list[MissionItem]:
    """Every item of ``items`` as ``firmware`` stores it (:func:`stored`)."""
    return [stored(it, firmware, plane).item for it in items]
