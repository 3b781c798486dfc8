"""Flight modes as MAVLink carries them: HEARTBEAT ``custom_mode`` of ArduPilot Copter and PX4.

One table for both ends: the fake autopilot flies by it (which modes arm, which fly the
mission, which go home) and the fleet layer reads telemetry with it (the mode a vehicle
reports, whether it is still working its mission).  Mode numbers and names are pymavlink's
(``mavutil.mode_mapping_acm`` for ArduCopter, ``mavutil.px4_map`` for PX4).

Behaviours:

``mission``  flies the stored mission (ArduPilot AUTO, PX4 MISSION)
``return``   flies home and lands (RTL, SMART_RTL, AUTO_RTL)
``land``     descends where it is and lands (LAND)
``hold``     any other mode: in the air the vehicle holds where it is (no pilot input)
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import GcsPlannerError
from .link import mavlink as _F
from .link import mavutil

__all__ = ["FlightMode", "mode_named", "mode_of", "modes"]


@dataclass(frozen=True)
class FlightMode:
    """One flight mode of one firmware.

    Attributes
    ----------
    name : str
        As the firmware and pymavlink name it (``AUTO``, ``GUIDED``, ``MISSION``).
    custom_mode : int
        HEARTBEAT ``custom_mode`` (PX4: main mode << 16 | sub mode << 24).
    behaviour : str
        ``mission``, ``return``, ``land`` or ``hold`` (module notes).
    armable : bool
        The firmware arms in this mode on a GCS request (ArduCopter: not in AUTO unless
        AUTO_OPTIONS allows it, never in RTL, LAND, CIRCLE or BRAKE).
    base_mode : int
        HEARTBEAT ``base_mode`` flags the firmware sends in this mode, disarmed.
    """

    name: str
    custom_mode: int
    behaviour: str
    armable: bool
    base_mode: int


_COPTER_BEHAVIOUR = {"AUTO": "mission", "RTL": "return", "SMART_RTL": "return",
                     "AUTO_RTL": "return", "LAND": "land"}
_COPTER_NOT_ARMABLE = {"AUTO", "RTL", "SMART_RTL", "AUTO_RTL", "LAND", "CIRCLE", "BRAKE",
                       "AVOID_ADSB", "FOLLOW", "SYSTEMID", "AUTOROTATE", "TURTLE"}
_PX4_BEHAVIOUR = {"MISSION": "mission", "RTL": "return", "RTGS": "return", "LAND": "land"}

# ArduCopter: custom mode, stabilised, pilot input mixed in; "guided" where position control
# runs (GCS_MAVLINK_Copter::base_mode).
_COPTER_BASE = (_F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _F.MAV_MODE_FLAG_STABILIZE_ENABLED
                | _F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
_COPTER_POSITION = {"AUTO", "GUIDED", "LOITER", "RTL", "SMART_RTL", "AUTO_RTL", "LAND",
                    "POSHOLD", "BRAKE", "CIRCLE"}

_MODES: dict[str, dict[str, FlightMode]] = {
    "ardupilot": {name: FlightMode(name, number, _COPTER_BEHAVIOUR.get(name, "hold"),
                                   name not in _COPTER_NOT_ARMABLE,
                                   _COPTER_BASE | (_F.MAV_MODE_FLAG_GUIDED_ENABLED
                                                   if name in _COPTER_POSITION else 0))
                  for number, name in mavutil.mode_mapping_acm.items()},
    "px4": {name: FlightMode(name, (main << 16) | (sub << 24), _PX4_BEHAVIOUR.get(name, "hold"),
                             _PX4_BEHAVIOUR.get(name, "hold") in ("hold", "mission"), base)
            for name, (base, main, sub) in mavutil.px4_map.items()},
}


def modes(firmware: str) -> dict[str, FlightMode]:
    """Every mode of ``firmware`` ("ardupilot" or "px4"), by name."""
    try:
        return _MODES[firmware]
    except KeyError:
        raise GcsPlannerError(f"no flight modes known for firmware {firmware!r}; use "
                              f"{' or '.join(_MODES)}") from None


def mode_of(firmware: str, custom_mode: int) -> FlightMode | None:
    """The mode a HEARTBEAT's ``custom_mode`` names, or None for an unknown number."""
    for mode in modes(firmware).values():
        if mode.custom_mode == custom_mode:
            return mode
    return None


def mode_named(firmware: str, name: str) -> FlightMode:
    """The mode called ``name`` (any case).

    Raises
    ------
    GcsPlannerError
        No such mode for the firmware (the message lists them).
    """
    table = modes(firmware)
    try:
        return table[name.upper()]
    except KeyError:
        raise GcsPlannerError(f"{firmware} has no flight mode {name!r}; use one of "
                              f"{', '.join(sorted(table))}") from None
