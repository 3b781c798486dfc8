"""What each vehicle last said: its MAVLink telemetry, read on the ground station's side.

:class:`Telemetry` keeps one vehicle's latest HEARTBEAT (mode, armed, state),
GLOBAL_POSITION_INT (position, velocity, the vehicle's clock), MISSION_CURRENT (current
item, mission length and state), SYS_STATUS (battery), EXTENDED_SYS_STATE (landed state),
and turns MISSION_ITEM_REACHED and STATUSTEXT into notes for whoever watches.  Item numbers
are kept as the mission files number them (home at 0): PX4 counts from its first item, so
its numbers are shifted up by one.

:class:`FleetLinks` holds the links to a team (the connection strings and system ids of
``gcs-planner upload``), each read by :class:`~gcs_planner.mavlink.upload.SharedLink`'s own
thread (which also sends the 1 Hz GCS heartbeat), and asks each vehicle for the streams a
monitor needs (MAV_CMD_SET_MESSAGE_INTERVAL) when it is first heard, and again when it is
heard after a silence.
"""

from __future__ import annotations

import math
import queue
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from ..mavlink.link import mavlink
from ..mavlink.modes import FlightMode, mode_of
from ..mavlink.upload import SharedLink, UploadOptions, firmware_of

__all__ = ["STREAMS", "FleetLinks", "Note", "Telemetry", "snapshot"]

#: Messages a monitor asks for, and their rates (Hz), once a vehicle is heard.
STREAMS = {
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 4.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
}
#: Wall seconds over which the vehicle's clock rate is measured (its speed-up, for ETAs).
_CLOCK_WINDOW_S = 2.0


@dataclass(frozen=True)
class Note:
    """Something a vehicle's telemetry told, for the monitor to turn into an event.

    ``kind``: ``heard`` (first heartbeat), ``mode`` (``value`` the new mode name),
    ``armed`` (``value`` True/False), ``reached`` (``value`` the item), ``current``
    (``value`` the item), ``text`` (``value`` the STATUSTEXT, ``severity``).
    """

    vehicle: str
    kind: str
    value: Any = None
    severity: int | None = None


@dataclass
class Telemetry:
    """One vehicle's latest telemetry (None: not reported yet).  Times are wall-clock
    ``time.monotonic()`` seconds; ``boot_s`` is the vehicle's own clock."""

    name: str
    sysid: int
    heard_s: float | None = None
    firmware: str | None = None
    mode: FlightMode | None = None
    custom_mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    landed_state: int | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_amsl_m: float | None = None
    relative_alt_m: float | None = None
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)   # east, north, up
    position_s: float | None = None
    boot_s: float | None = None
    current: int | None = None
    item_count: int | None = None      # items with home, as the file counts them
    mission_state: int | None = None
    battery_pct: float | None = None
    voltage_v: float | None = None
    clock_rate: float = 1.0            # vehicle seconds per wall second
    #: Every position reported since a consumer last took them: (lat, lon, alt AMSL).
    positions: list[tuple[float, float, float]] = field(default_factory=list, repr=False)
    _clock_ref: tuple[float, float] | None = field(default=None, repr=False)

    @property
    def offset(self) -> int:
        """What to add to the vehicle's item numbers for the file's (PX4: 1)."""
        return 0 if self.firmware in (None, "ardupilot") else 1

    @property
    def airborne(self) -> bool:
        """In the air: EXTENDED_SYS_STATE says so, else armed and ACTIVE."""
        if self.landed_state not in (None, mavlink.MAV_LANDED_STATE_UNDEFINED):
            return self.landed_state != mavlink.MAV_LANDED_STATE_ON_GROUND
        return self.armed and self.system_status == mavlink.MAV_STATE_ACTIVE

    @property
    def mode_name(self) -> str:
        if self.mode is not None:
            return self.mode.name
        return "-" if self.custom_mode is None else f"mode {self.custom_mode}"

    def age_s(self, now: float) -> float:
        """Wall seconds since the last HEARTBEAT (inf if never heard)."""
        return math.inf if self.heard_s is None else now - self.heard_s

    def apply(self, msg: Any, now: float) -> list[Note]:
        """Take one message from this vehicle; the notes it gives."""
        kind = msg.get_type()
        notes: list[Note] = []
        if kind == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                return notes
            first = self.heard_s is None
            self.heard_s = now
            self.firmware = firmware_of(msg.autopilot)
            mode = mode_of(self.firmware, msg.custom_mode) if self.firmware != "generic" else None
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if first:
                notes.append(Note(self.name, "heard"))
            if msg.custom_mode != self.custom_mode:
                self.custom_mode, self.mode = msg.custom_mode, mode
                notes.append(Note(self.name, "mode", self.mode_name))
            if armed != self.armed or first:
                self.armed = armed
                if not first or armed:
                    notes.append(Note(self.name, "armed", armed))
            self.system_status = msg.system_status
        elif kind == "GLOBAL_POSITION_INT":
            self.lat_deg, self.lon_deg = msg.lat / 1e7, msg.lon / 1e7
            self.alt_amsl_m, self.relative_alt_m = msg.alt / 1000.0, msg.relative_alt / 1000.0
            self.velocity_mps = (msg.vy / 100.0, msg.vx / 100.0, -msg.vz / 100.0)
            self.position_s = now
            if len(self.positions) < 10_000:  # nobody consuming them: do not grow forever
                self.positions.append((self.lat_deg, self.lon_deg, self.alt_amsl_m))
            self._clock(msg.time_boot_ms / 1000.0, now)
        elif kind == "MISSION_CURRENT":
            seq = msg.seq + self.offset
            self.item_count = msg.total + 1
            self.mission_state = getattr(msg, "mission_state", None)
            if seq != self.current:
                self.current = seq
                notes.append(Note(self.name, "current", seq))
        elif kind == "MISSION_ITEM_REACHED":
            notes.append(Note(self.name, "reached", msg.seq + self.offset))
        elif kind == "SYS_STATUS":
            if msg.battery_remaining >= 0:
                self.battery_pct = float(msg.battery_remaining)
            if msg.voltage_battery not in (0, 0xFFFF):
                self.voltage_v = msg.voltage_battery / 1000.0
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            notes.append(Note(self.name, "text", text.rstrip("\x00"), msg.severity))
        return notes

    def _clock(self, boot_s: float, now: float) -> None:
        """Measure the vehicle's clock against the wall (a simulator's speed-up)."""
        if self.boot_s is not None and boot_s < self.boot_s:
            self._clock_ref = None  # rebooted
        self.boot_s = boot_s
        if self._clock_ref is None:
            self._clock_ref = (now, boot_s)
            return
        wall0, boot0 = self._clock_ref
        if now - wall0 >= _CLOCK_WINDOW_S:
            self.clock_rate = max((boot_s - boot0) / (now - wall0), 1e-3)
            self._clock_ref = (now, boot_s)


class FleetLinks:
    """The links to a team, read in the background; :meth:`poll` applies what came in.

    Parameters
    ----------
    vehicles : sequence of (name, connection string, sysid)
    options : UploadOptions
        The GCS identity and signing key (as ``upload``).
    request_streams : bool
        Ask each vehicle for :data:`STREAMS` when it is heard (first, or after a silence of
        ``lost_after_s``).
    lost_after_s : float
        Silence after which a vehicle is asked for its streams again when it comes back.
    """

    def __init__(self, vehicles: Sequence[tuple[str, str, int]],
                 options: UploadOptions = UploadOptions(), *, request_streams: bool = True,
                 lost_after_s: float = 5.0) -> None:
        self.options, self._request, self._lost_after = options, request_streams, lost_after_s
        self.links: dict[str, SharedLink] = {}
        self.telemetry: dict[str, Telemetry] = {}
        self._queues: dict[str, queue.Queue[Any]] = {}
        self._route: dict[str, tuple[SharedLink, int]] = {}
        try:
            for name, device, sysid in vehicles:
                if device not in self.links:
                    self.links[device] = SharedLink(device, options)
                shared = self.links[device]
                self._route[name] = (shared, sysid)
                self._queues[name] = shared.subscribe(sysid)
                self.telemetry[name] = Telemetry(name, sysid)
        except BaseException:
            self.close()
            raise

    def poll(self, now: float | None = None) -> list[Note]:
        """Apply every message received since the last call; the notes they gave."""
        now = time.monotonic() if now is None else now
        notes: list[Note] = []
        for name, q in self._queues.items():
            tel = self.telemetry[name]
            silent = tel.age_s(now) > self._lost_after
            while True:
                try:
                    msg = q.get_nowait()
                except queue.Empty:
                    break
                notes += tel.apply(msg, now)
                if self._request and msg.get_type() == "HEARTBEAT" and silent \
                        and msg.type != mavlink.MAV_TYPE_GCS:
                    self.request_streams(name)
                    silent = False
        return notes

    def send(self, name: str, msg: Any) -> None:
        """Send one message on the vehicle's link."""
        shared, _ = self._route[name]
        shared.link.send(msg)

    def request_streams(self, name: str) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for each of :data:`STREAMS` (ArduPilot and PX4 take
        it; a vehicle already streaming them just acknowledges)."""
        shared, sysid = self._route[name]
        for msg_id, hz in STREAMS.items():
            self.send(name, mavlink.MAVLink_command_long_message(
                sysid, 0, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz,
                0, 0, 0, 0, 0))

    def close(self) -> None:
        for shared in self.links.values():
            shared.close()
        self.links.clear()

    def __enter__(self) -> FleetLinks:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def snapshot(vehicles: Sequence[tuple[str, str, int]], options: UploadOptions = UploadOptions(),
             *, timeout_s: float = 10.0) -> dict[str, Telemetry]:
    """The telemetry of each vehicle once it has reported its heartbeat, position, battery
    and mission state (or ``timeout_s`` has passed: a vehicle not heard has ``heard_s``
    None)."""
    with FleetLinks(vehicles, options) as links:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            links.poll()
            if all(t.heard_s is not None and t.position_s is not None
                   and t.battery_pct is not None and t.current is not None
                   for t in links.telemetry.values()):
                break
            time.sleep(0.05)
        links.poll()
        return dict(links.telemetry)
