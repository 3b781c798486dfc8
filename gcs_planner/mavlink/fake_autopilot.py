"""A fake autopilot: a real MAVLink 2 endpoint that stores missions the way ArduPilot does.

It is what the uploader is tested against, and a stand-in for SITL when none is at hand.
Vehicle side of the MAVLink mission protocol (https://mavlink.io/en/services/mission.html),
following ArduPilot's ``MissionItemProtocol`` rather than the idealised protocol:

* upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) ... -> MISSION_ACK.  An item that is not
  the one requested gets ``MAV_MISSION_INVALID_SEQUENCE`` and the transfer carries on; the
  vehicle re-requests after 1 s of silence and gives up with
  ``MAV_MISSION_OPERATION_CANCELLED`` after 8 s without an item.  The final ``ACCEPTED`` is
  sent once: a repeated last item after the end gets no answer.  A second ground station
  (another sysid/compid) is ``DENIED`` while an upload runs; more items than ``capacity``
  gives ``MAV_MISSION_NO_SPACE``; unsupported frames or commands give
  ``MAV_MISSION_UNSUPPORTED_FRAME`` / ``MAV_MISSION_UNSUPPORTED`` and end the transfer, and so
  does what the firmware refuses of an item (:func:`gcs_planner.storage.refusal`: ArduPilot's
  NaN params, PX4's frames and commands).
* each mission item is stored as the firmware stores it (:func:`gcs_planner.storage.stored`:
  ArduPilot's 15-byte packing, e.g. a Copter waypoint's hold in whole seconds and no
  acceptance radius; PX4's re-encoded params), and a download returns that.
* all three mission types: MISSION, FENCE (NAV_FENCE_* items only) and RALLY (NAV_RALLY_POINT
  only), each uploaded, downloaded and cleared on its own (MISSION_CLEAR_ALL of type ALL
  clears the three), as ArduPilot and PX4 keep them.
* download: MISSION_REQUEST_LIST -> MISSION_COUNT, then any MISSION_REQUEST_INT / legacy
  MISSION_REQUEST in any order; seq 0 is the vehicle's own home, not the uploaded item 0.
  A download while an upload runs is ``DENIED``.
* MISSION_CLEAR_ALL, MISSION_SET_CURRENT and ``MAV_CMD_DO_SET_MISSION_CURRENT``,
  MISSION_CURRENT; AUTOPILOT_VERSION on request (MAVSDK asks for it); any other command gets
  ``MAV_RESULT_UNSUPPORTED``.
* It flies (:mod:`~gcs_planner.mavlink.fake_flight`): arming, SET_MODE / DO_SET_MODE,
  MAV_CMD_MISSION_START, RTL / LAND, the mission flown by the checker's flight model at
  ``FlightOptions.speedup``, a battery, flight faults.  HEARTBEAT (mode, armed), SYS_STATUS
  (battery), EXTENDED_SYS_STATE and MISSION_CURRENT at 1 Hz, GLOBAL_POSITION_INT once per
  vehicle second (4..100 Hz), MISSION_ITEM_REACHED and STATUSTEXT as things happen.
* ``outputs``: more links the vehicle serves at once, as ArduPilot serves a GCS on each of
  its telemetry ports (SITL ``--out``): telemetry and replies go out on every link, requests
  are taken from any.

``firmware="px4"`` behaves like PX4 instead: HEARTBEAT autopilot ``MAV_AUTOPILOT_PX4``, no
home item (seq 0 is the first mission item), 250 ms re-requests, 5 s transfer timeout, and the
final ACK repeated when the last item is sent again.

Fault injection (:class:`Faults`) acts on whole datagrams in both directions: loss,
duplication, reordering, fixed delay, and a vehicle that never answers mission or command
messages.  Everything runs on one background thread; :class:`FakeAutopilot` is a context
manager.
"""

from __future__ import annotations

import heapq
import math
import random
import select
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ..errors import GcsPlannerError
from ..items import (
    ALTITUDE_FRAMES,
    FAMILIES,
    POSITIONAL_COMMANDS,
    Command,
    Family,
    Firmware,
    Frame,
    MissionItem,
)
from ..storage import is_plane, refusal, stored
from .fake_flight import FakeFlight, FlightOptions
from .link import Link, item_from_msg, item_to_msg, mavlink

FIRMWARES = Firmware.names()

# MAV_FRAMEs ArduPilot accepts in a mission (AP_Mission::mavlink_int_to_mission_cmd).
SUPPORTED_FRAMES = ALTITUDE_FRAMES | {Frame.MISSION}
# A mission holds every command of the vocabulary but the fence and rally items, which
# belong to the other two mission types; an unknown command is refused, as ArduPilot does.
SUPPORTED_COMMANDS = frozenset(Command) - FAMILIES[Family.FENCE] - FAMILIES[Family.RALLY]
_CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET)
_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
_RALLY = mavlink.MAV_MISSION_TYPE_RALLY
# The commands each of the other two mission types holds.
_TYPE_COMMANDS = {_FENCE: FAMILIES[Family.FENCE], _RALLY: FAMILIES[Family.RALLY]}
_ALL_TYPES = mavlink.MAV_MISSION_TYPE_ALL


@dataclass(frozen=True)
class Timing:
    """Vehicle-side mission protocol timers, in seconds."""

    rerequest_s: float
    cancel_s: float
    telemetry_s: float = 1.0

    @classmethod
    def of(cls, firmware: str) -> Timing:
        """ArduPilot: re-request after 1 s, cancel after 8 s (``MissionItemProtocol``);
        PX4: 250 ms retry, 5 s protocol timeout (``MavlinkMissionManager``)."""
        return cls(1.0, 8.0) if firmware == Firmware.ARDUPILOT else cls(0.25, 5.0)

    def scaled(self, factor: float) -> Timing:
        """The same protocol with every timer multiplied by ``factor`` (fast tests)."""
        return Timing(self.rerequest_s * factor, self.cancel_s * factor, self.telemetry_s)


@dataclass(frozen=True)
class Faults:
    """Link faults, applied to every datagram in each direction independently.

    Attributes
    ----------
    loss : float
        Probability that a datagram is dropped (0.2 = 20 % each way).
    duplicate : float
        Probability that a datagram is delivered twice.
    reorder : float
        Probability that a datagram is held back 5-40 ms so that later ones overtake it.
    delay_s : float
        Fixed one-way latency added to every datagram.
    never_answer : bool
        Telemetry keeps flowing but mission and command messages get no reply.
    seed : int
        Seed of the fault generator (runs are reproducible up to thread timing).
    """

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_s: float = 0.0
    never_answer: bool = False
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise GcsPlannerError(f"fault {name}={v}: give a probability in [0, 1)")
        if not (math.isfinite(self.delay_s) and self.delay_s >= 0.0):
            raise GcsPlannerError(f"fault delay {self.delay_s} s: give a delay >= 0")

    @property
    def touches_datagrams(self) -> bool:
        return bool(self.loss or self.duplicate or self.reorder or self.delay_s)


class DatagramScheduler:
    """:class:`Faults` applied to datagrams: which copies go now, which are held back.

    Shared by :class:`FaultyLink` (the fake autopilot's own link) and
    :class:`~gcs_planner.mavlink.proxy.FaultyProxy` (a lossy hop in front of any vehicle).
    ``outbound`` tells the two directions apart when held datagrams fall due.
    """

    def __init__(self, faults: Faults) -> None:
        self.faults = faults
        self._rng = random.Random(faults.seed)
        self._queue: list[tuple[float, int, bool, bytes]] = []  # due, tie, outbound, data
        self._tie = 0
        self._qlock = threading.Lock()

    def schedule(self, data: bytes, outbound: bool) -> list[bytes]:
        """Apply the faults to one datagram; return the copies due now, queue the rest."""
        f, rng, now = self.faults, self._rng, time.monotonic()
        if rng.random() < f.loss:
            return []
        copies = 2 if rng.random() < f.duplicate else 1
        due_now: list[bytes] = []
        for _ in range(copies):
            delay = f.delay_s + (rng.uniform(0.005, 0.04) if rng.random() < f.reorder else 0.0)
            if delay <= 0.0:
                due_now.append(data)
                continue
            with self._qlock:
                self._tie += 1
                heapq.heappush(self._queue, (now + delay, self._tie, outbound, data))
        return due_now

    def due(self) -> list[tuple[bool, bytes]]:
        """The held datagrams whose time has come, as (outbound, data)."""
        now, out = time.monotonic(), []
        with self._qlock:
            while self._queue and self._queue[0][0] <= now:
                _, _, is_out, data = heapq.heappop(self._queue)
                out.append((is_out, data))
        return out

    def next_due_s(self) -> float:
        """Seconds until the next held datagram is due (inf when none)."""
        with self._qlock:
            return self._queue[0][0] - time.monotonic() if self._queue else math.inf


class FaultyLink(Link):
    """A :class:`Link` whose datagrams, in and out, go through :class:`Faults`."""

    def __init__(self, device: str, faults: Faults, **kwargs: Any) -> None:
        if faults.touches_datagrams and not device.startswith(("udp:", "udpin:", "udpout:")):
            raise GcsPlannerError(f"fault injection needs a UDP link, not {device!r}")
        super().__init__(device, **kwargs)
        self.faults = faults
        self._sched = DatagramScheduler(faults)

    def _write(self, buf: bytes) -> None:
        for data in self._sched.schedule(buf, outbound=True):
            self.conn.write(data)

    def next_due_s(self) -> float:
        """Seconds until the next held datagram is due (inf when none)."""
        return self._sched.next_due_s()

    def _receive(self, timeout_s: float) -> list[bytes]:
        raw = super()._receive(min(timeout_s, max(self.next_due_s(), 0.0)))
        inbound: list[bytes] = []
        for data in raw:
            inbound.extend(self._sched.schedule(data, outbound=False))
        for is_out, data in self._sched.due():
            if is_out:
                with self._send_lock:
                    if not self._closed:
                        self.conn.write(data)
            else:
                inbound.append(data)
        return inbound


@dataclass
class _Upload:
    """An upload in progress (ArduPilot's ``receiving`` state)."""

    gcs: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    use_int: bool = True
    mission_type: int = _MISSION
    last_request_t: float = 0.0
    last_receive_t: float = 0.0

    @property
    def next_seq(self) -> int:
        return len(self.items)


class FakeAutopilot:
    """A simulated vehicle that answers the MAVLink mission protocol like ArduPilot (or PX4).

    Parameters
    ----------
    listen : str
        pymavlink connection string.  ``udpin:127.0.0.1:0`` listens on a port the OS picks
        (see :attr:`port`); ``udpout:HOST:PORT`` sends to a ground station first, as SITL's
        ``--out`` does.
    sysid, compid : int
        The vehicle's MAVLink identity (compid 1 = autopilot).
    firmware : {"ardupilot", "px4"}
        Whose mission behaviour to copy.
    mav_type : int
        MAV_TYPE in the HEARTBEAT (2 quadrotor, 1 fixed wing, ...).
    home : (lat_deg, lon_deg, alt_amsl_m)
        Where the vehicle is; returned as item 0 on an ArduPilot download.
    capacity : int
        Most items the vehicle stores (ArduPilot: including home).
    faults : Faults
        Link faults to inject.
    signing_key : bytes, optional
        32-byte MAVLink 2 signing secret; when set, unsigned or wrongly signed input is
        dropped, as a vehicle with signing enabled does.
    timing : Timing, optional
        Re-request and cancel timers (default: the firmware's).
    autopilot : int, optional
        MAV_AUTOPILOT sent in the HEARTBEAT (default: the firmware's); e.g.
        MAV_AUTOPILOT_GENERIC for a vehicle a ground station cannot identify, with the
        mission protocol of ``firmware``.
    flight : FlightOptions
        How it flies: speed-up, DEM, speeds, battery, flight faults, AUTO_OPTIONS.
    outputs : sequence of str
        More connection strings served at once (``udpout:HOST:PORT`` to a ground station
        listening there), with the faults of ``faults``.
    """

    def __init__(self, listen: str = "udpin:127.0.0.1:0", *, sysid: int = 1, compid: int = 1,
                 firmware: str = "ardupilot", mav_type: int = mavlink.MAV_TYPE_QUADROTOR,
                 home: tuple[float, float, float] = (33.2185, -98.1580, 320.0),
                 capacity: int = 1000, faults: Faults = Faults(),
                 signing_key: bytes | None = None, timing: Timing | None = None,
                 autopilot: int | None = None, flight: FlightOptions = FlightOptions(),
                 outputs: Sequence[str] = ()) -> None:
        if firmware not in FIRMWARES:
            raise GcsPlannerError(f"firmware {firmware!r}: use one of {', '.join(FIRMWARES)}")
        if not 1 <= sysid <= 255:
            raise GcsPlannerError(f"sysid {sysid}: give a MAVLink system id in 1..255")
        if capacity < 1:
            raise GcsPlannerError(f"capacity {capacity}: give at least 1 item")
        self.sysid, self.compid, self.firmware = sysid, compid, firmware
        self.mav_type, self.capacity, self.faults = mav_type, capacity, faults
        self.timing = timing or Timing.of(firmware)
        if autopilot is None:
            autopilot = Firmware(firmware).qgc_code  # QGC's firmwareType is MAV_AUTOPILOT
        self.autopilot = autopilot
        self.links = [FaultyLink(device, faults, source_system=sysid, source_component=compid,
                                 signing_key=signing_key, require_signed=True)
                      for device in (listen, *outputs)]
        self.link = self.links[0]
        self._lock = threading.Lock()
        self._mission: list[MissionItem] = []
        self.flight = FakeFlight(firmware=firmware, home=home, options=flight,
                                 now=time.monotonic())
        self.heard_while_lost = 0  # messages addressed to it after its radio went silent
        self._upload: _Upload | None = None
        # The FENCE and RALLY mission types, stored as uploaded (seq 0..n-1, no home).
        self._others: dict[int, list[MissionItem]] = {_FENCE: [], _RALLY: []}
        self._last_gcs: tuple[int, int] | None = None  # who completed the last upload
        self.uploads_completed = 0
        # The last MISSION_ACKs sent, (gcs, result name), for tests and the CLI log.
        self.acks_sent: deque[tuple[tuple[int, int], str]] = deque(maxlen=1000)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._next_telemetry = self._next_position = 0.0

    # -- public ---------------------------------------------------------------------------

    @property
    def port(self) -> int | None:
        """UDP port the vehicle is bound to (None for other transports)."""
        addr = self.link.local_address
        return addr[1] if addr else None

    @property
    def gcs_url(self) -> str:
        """The connection string a ground station on this host uses to reach the vehicle."""
        return f"udpout:127.0.0.1:{self.port}"

    @property
    def mission(self) -> list[MissionItem]:
        """The stored mission as uploaded (ArduPilot: item 0 is the uploaded home)."""
        with self._lock:
            return list(self._mission)

    @property
    def fence(self) -> list[MissionItem]:
        """The stored FENCE items."""
        with self._lock:
            return list(self._others[_FENCE])

    @property
    def rally(self) -> list[MissionItem]:
        """The stored RALLY items."""
        with self._lock:
            return list(self._others[_RALLY])

    def downloadable(self) -> list[MissionItem]:
        """The mission as a download returns it (ArduPilot: item 0 = the vehicle's home)."""
        with self._lock:
            return self._download_items()

    @property
    def current(self) -> int:
        """The current mission item, as the firmware numbers it."""
        with self._lock:
            return self._current

    @property
    def _current(self) -> int:
        return max(self.flight.current - self.flight.seq_offset, 0)

    @property
    def home_lat_deg(self) -> float:
        return self.flight.home[0]

    @property
    def home_lon_deg(self) -> float:
        return self.flight.home[1]

    @property
    def home_amsl_m(self) -> float:
        return self.flight.home[2]

    def state(self) -> dict[str, Any]:
        """A snapshot of the simulated flight (tests, the CLI log)."""
        with self._lock:
            f = self.flight
            lat, lon = f.reported_latlon()
            return {"mode": f.mode.name, "armed": f.armed, "airborne": f.airborne,
                    "lost": f.lost, "crashed": f.crashed, "lat_deg": lat, "lon_deg": lon,
                    "alt_amsl_m": f.z, "current": self._current, "battery_pct": f.battery_pct,
                    "flight_s": f.flight_s, "sim_s": f.sim_s,
                    "mission_complete": f.mission_complete}

    @property
    def bad_frames(self) -> int:
        """Frames dropped as malformed or wrongly signed so far."""
        return self.link.bad_frames

    def write_waypoints(self, path: str | Path) -> Path:
        """Write the stored mission (as a download returns it) as a QGC WPL 110 file."""
        from ..missionfiles import write_waypoints

        items = self.downloadable()
        if self.firmware == Firmware.PX4:  # .waypoints files need a home item first
            home = self._home_item()
            items = [home] + [it.with_seq(i + 1) for i, it in enumerate(items)]
        return write_waypoints(path, items)

    def start(self) -> FakeAutopilot:
        """Start the vehicle thread (idempotent); returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"fake-autopilot-{self.sysid}",
                                            daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close the links."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        for link in self.links:
            link.close()

    def __enter__(self) -> FakeAutopilot:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait_uploads(self, n: int, timeout_s: float) -> bool:
        """Wait until ``n`` uploads have completed (tests)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.uploads_completed >= n:
                return True
            time.sleep(0.01)
        return self.uploads_completed >= n

    # -- loop -----------------------------------------------------------------------------

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            with self._lock:
                self.flight.update(now)
                events = self.flight.take_messages()
                lost = self.flight.lost
            for msg in events:
                self._send(msg)
            if now >= self._next_telemetry:
                self._send_telemetry()
                self._next_telemetry = now + self.timing.telemetry_s
            if now >= self._next_position:
                with self._lock:
                    msg = self.flight.global_position()
                    self._next_position = now + self.flight.position_period_s()
                self._send(msg)
            with self._lock:
                if not lost:
                    self._upload_timers(now)
            wait = min(self._next_telemetry - now, self._next_position - now, 0.05,
                       *(max(link.next_due_s(), 0.0) for link in self.links))
            for msg in self._read(max(wait, 0.0)):
                if lost:  # the radio is dead: nothing is heard (but count what was sent to it)
                    if hasattr(msg, "target_system") and self._for_me(msg):
                        self.heard_while_lost += 1
                    continue
                try:
                    with self._lock:
                        self._handle(msg)
                except (AttributeError, TypeError, ValueError, OverflowError):
                    # A frame with a valid CRC but nonsense fields must not kill the vehicle.
                    self.link.bad_frames += 1

    def _read(self, timeout_s: float) -> list[Any]:
        """Input from every link, waiting up to ``timeout_s`` for the first."""
        if len(self.links) == 1:
            return self.link.read(timeout_s)
        fds = [fd for link in self.links if (fd := getattr(link.conn, "fd", None)) is not None]
        try:
            select.select(fds, [], [], timeout_s)
        except (OSError, ValueError):
            pass
        return [msg for link in self.links for msg in link.read(0.0)]

    def _send(self, msg: Any) -> None:
        if self.flight.lost:
            return
        for link in self.links:
            link.send(msg)

    def _send_telemetry(self) -> None:
        with self._lock:
            f = self.flight
            msgs = [f.heartbeat(self.mav_type, self.autopilot), f.sys_status(),
                    f.extended_sys_state(), f.mission_current()]
        for msg in msgs:
            self._send(msg)

    # -- mission store --------------------------------------------------------------------

    def _home_item(self) -> MissionItem:
        return self.flight.home_item()

    def _flight_items(self) -> list[MissionItem]:
        """The stored mission as it is flown: home at 0, ArduPilot's numbering."""
        if self.firmware == Firmware.PX4:
            return [self._home_item()] + [it.with_seq(i + 1) for i, it in enumerate(self._mission)]
        return self._download_items()

    def _download_items(self) -> list[MissionItem]:
        if self.firmware == Firmware.PX4:
            return list(self._mission)
        # ArduPilot always holds a home at seq 0 and reports its own current home there.
        return [self._home_item()] + list(self._mission[1:])

    def _download_count(self) -> int:
        return len(self._download_items())

    # -- protocol -------------------------------------------------------------------------

    def _ack(self, gcs: tuple[int, int], result: int, mission_type: int = _MISSION) -> None:
        self.acks_sent.append((gcs, mavlink.enums["MAV_MISSION_RESULT"][result].name))
        self._send(mavlink.MAVLink_mission_ack_message(gcs[0], gcs[1], result, mission_type))

    def _request(self, up: _Upload, now: float) -> None:
        cls = (mavlink.MAVLink_mission_request_int_message if up.use_int
               else mavlink.MAVLink_mission_request_message)
        self._send(cls(up.gcs[0], up.gcs[1], up.next_seq, up.mission_type))
        up.last_request_t = now

    def _upload_timers(self, now: float) -> None:
        up = self._upload
        if up is None or self.faults.never_answer:
            return
        if now - up.last_receive_t > self.timing.cancel_s:
            self._upload = None
            self._ack(up.gcs, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
        elif now - up.last_request_t > self.timing.rerequest_s:
            self._request(up, now)

    def _for_me(self, msg: Any) -> bool:
        return (getattr(msg, "target_system", self.sysid) in (0, self.sysid)
                and getattr(msg, "target_component", self.compid) in (0, self.compid))

    def _handle(self, msg: Any) -> None:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if src[0] == self.sysid or self.faults.never_answer or not self._for_me(msg):
            return
        handler = _HANDLERS.get(msg.get_type())
        if handler is not None:
            handler(self, msg, src, time.monotonic())

    def _on_count(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        kind = msg.mission_type
        if kind not in (_MISSION, _FENCE, _RALLY):
            self._ack(gcs, mavlink.MAV_MISSION_UNSUPPORTED, kind)
            return
        up = self._upload
        if up is not None and up.gcs != gcs:
            self._ack(gcs, mavlink.MAV_MISSION_DENIED, kind)
            return
        if msg.count > self.capacity:
            self._upload = None
            self._ack(gcs, mavlink.MAV_MISSION_NO_SPACE, kind)
            return
        if msg.count == 0:
            self._upload = None
            self._commit([], gcs, kind)
            return
        # A new MISSION_COUNT from the same GCS restarts its transfer (ArduPilot does too).
        self._upload = _Upload(gcs, msg.count, last_receive_t=now, mission_type=kind)
        self._request(self._upload, now)

    def _item_problem(self, item: MissionItem, kind: int = _MISSION) -> int | None:
        if item.command not in _TYPE_COMMANDS.get(kind, SUPPORTED_COMMANDS):
            return mavlink.MAV_MISSION_UNSUPPORTED
        if kind == _MISSION:
            refused = refusal(item, self.firmware, is_plane(self.mav_type))
            if refused is not None:
                return int(getattr(mavlink, refused[0]))
        elif item.frame not in SUPPORTED_FRAMES:
            return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
        if any(math.isinf(v) for v in (item.lat_deg, item.lon_deg, item.alt_m)):
            return mavlink.MAV_MISSION_INVALID
        if item.frame != Frame.MISSION and item.command in POSITIONAL_COMMANDS:
            if not -90.0 <= item.lat_deg <= 90.0:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X
            if not -180.0 <= item.lon_deg <= 180.0:
                return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        return None

    def _on_item(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        up = self._upload
        if up is not None and msg.mission_type != up.mission_type:
            return
        if up is None:
            if msg.mission_type != _MISSION:
                return
            # The final ACK is not repeated by ArduPilot; PX4 re-acks the last item.
            if (self.firmware == Firmware.PX4 and gcs == self._last_gcs
                    and msg.seq == len(self._mission) - 1):
                self._ack(gcs, mavlink.MAV_MISSION_ACCEPTED)
            return
        kind = up.mission_type
        if gcs != up.gcs:
            self._ack(gcs, mavlink.MAV_MISSION_DENIED, kind)
            return
        if msg.seq != up.next_seq:
            self._ack(gcs, mavlink.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        item = item_from_msg(msg)
        problem = self._item_problem(item, kind)
        if problem is not None:
            self._upload = None
            self._ack(gcs, problem, kind)
            return
        if msg.get_type() == "MISSION_ITEM":
            up.use_int = False
        if kind == _MISSION:  # kept as the firmware keeps it
            item = stored(item, self.firmware, is_plane(self.mav_type)).item
        up.items.append(item)
        up.last_receive_t = now
        if up.next_seq == up.count:
            self._upload = None
            self._commit(up.items, gcs, kind)
        else:
            self._request(up, now)

    def _commit(self, items: Sequence[MissionItem], gcs: tuple[int, int],
                kind: int = _MISSION) -> None:
        if kind != _MISSION:
            self._others[kind] = list(items)
            self._ack(gcs, mavlink.MAV_MISSION_ACCEPTED, kind)
            return
        self._mission = list(items)
        self.flight.set_mission(self._flight_items())  # keeps a current that fits
        self._last_gcs = gcs
        self.uploads_completed += 1
        self._ack(gcs, mavlink.MAV_MISSION_ACCEPTED)

    def _on_request_list(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        kind = msg.mission_type
        if kind not in (_MISSION, _FENCE, _RALLY):
            self._ack(gcs, mavlink.MAV_MISSION_UNSUPPORTED, kind)
            return
        if self._upload is not None:
            self._ack(gcs, mavlink.MAV_MISSION_DENIED, kind)
            return
        self._send(mavlink.MAVLink_mission_count_message(
            gcs[0], gcs[1], len(self._stored(kind)), kind))

    def _stored(self, kind: int) -> list[MissionItem]:
        """What a download of ``kind`` returns."""
        return self._download_items() if kind == _MISSION else self._others[kind]

    def _on_request(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        kind = msg.mission_type
        if kind not in (_MISSION, _FENCE, _RALLY):
            return
        items = self._stored(kind)
        if not 0 <= msg.seq < len(items):
            self._ack(gcs, mavlink.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        it = items[msg.seq]
        if kind == _MISSION:
            it = replace(it, current=int(msg.seq == self._current))
        if msg.get_type() == "MISSION_REQUEST_INT":
            self._send(item_to_msg(it, gcs[0], gcs[1], kind))
        else:
            self._send(mavlink.MAVLink_mission_item_message(
                gcs[0], gcs[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.lat_deg, it.lon_deg, it.alt_m,
                kind))

    def _on_clear(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        kind = msg.mission_type
        if kind not in (_MISSION, _FENCE, _RALLY, _ALL_TYPES):
            self._ack(gcs, mavlink.MAV_MISSION_UNSUPPORTED, kind)
            return
        if self._upload is not None and self._upload.gcs != gcs:
            self._ack(gcs, mavlink.MAV_MISSION_DENIED, kind)
            return
        self._upload = None
        for other in self._others:
            if kind in (other, _ALL_TYPES):
                self._others[other] = []
        if kind in (_MISSION, _ALL_TYPES):
            self._mission = []
            self.flight.set_mission(self._flight_items())
        self._ack(gcs, mavlink.MAV_MISSION_ACCEPTED, kind)

    def _on_set_current(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        ok = self.flight.set_current(msg.seq)
        current = self.flight.mission_current()
        if ok:  # ArduPilot echoes the seq asked for, even 0 (GCSs take it as the ACK)
            current.seq = msg.seq
        self._send(current)

    def _on_set_mode(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.flight.set_mode(msg.custom_mode)

    def _on_command(self, msg: Any, gcs: tuple[int, int], now: float) -> None:
        cmd, result = msg.command, mavlink.MAV_RESULT_UNSUPPORTED
        flown = self.flight.command(cmd, [msg.param1, msg.param2, msg.param3, msg.param4])
        if flown is not None:
            result = flown
        elif cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self.flight.set_current(int(msg.param1))
            result = mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_DENIED
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES or (
                cmd == mavlink.MAV_CMD_REQUEST_MESSAGE
                and int(msg.param1) == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
            result = mavlink.MAV_RESULT_ACCEPTED
            self._send_command_ack(cmd, result, gcs)
            self._send(mavlink.MAVLink_autopilot_version_message(
                _CAPABILITIES, 0x04050000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                self.sysid))
            return
        elif cmd in (mavlink.MAV_CMD_GET_HOME_POSITION,) or (
                cmd == mavlink.MAV_CMD_REQUEST_MESSAGE
                and int(msg.param1) == mavlink.MAVLINK_MSG_ID_HOME_POSITION):
            result = mavlink.MAV_RESULT_ACCEPTED
            self._send_command_ack(cmd, result, gcs)
            self._send(mavlink.MAVLink_home_position_message(
                round(self.home_lat_deg * 1e7), round(self.home_lon_deg * 1e7),
                round(self.home_amsl_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                0.0, 0.0, 0.0))
            return
        self._send_command_ack(cmd, result, gcs)

    def _send_command_ack(self, cmd: int, result: int, gcs: tuple[int, int]) -> None:
        self._send(mavlink.MAVLink_command_ack_message(cmd, result, 0, 0, gcs[0], gcs[1]))


_HANDLERS = {
    "MISSION_COUNT": FakeAutopilot._on_count,
    "MISSION_ITEM_INT": FakeAutopilot._on_item,
    "MISSION_ITEM": FakeAutopilot._on_item,
    "MISSION_REQUEST_LIST": FakeAutopilot._on_request_list,
    "MISSION_REQUEST_INT": FakeAutopilot._on_request,
    "MISSION_REQUEST": FakeAutopilot._on_request,
    "MISSION_CLEAR_ALL": FakeAutopilot._on_clear,
    "MISSION_SET_CURRENT": FakeAutopilot._on_set_current,
    "SET_MODE": FakeAutopilot._on_set_mode,
    "COMMAND_LONG": FakeAutopilot._on_command,
    "COMMAND_INT": FakeAutopilot._on_command,
}
