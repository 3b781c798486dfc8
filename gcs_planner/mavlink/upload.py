"""Mission upload over MAVLink 2: the ground-station side of the mission protocol.

For each vehicle: wait for its HEARTBEAT (which names the firmware), optionally clear the
mission, upload (MISSION_COUNT, answer each MISSION_REQUEST_INT or legacy MISSION_REQUEST
with MISSION_ITEM_INT, MISSION_ACK), download it back and compare item by item, optionally
set the current item to 0.  The behaviour follows what real autopilots and ground stations
do (https://mavlink.io/en/services/mission.html; QGroundControl ``PlanManager``; ArduPilot
``MissionItemProtocol``; MAVSDK ``MavlinkMissionTransferClient``):

* ArduPilot keeps home as item 0: it is sent, and on download seq 0 is the vehicle's own
  current home, so verification skips its position.  PX4 (and any other autopilot) has no
  home item: it is dropped and the sequence and DO_JUMP targets are shifted down by one,
  as QGroundControl does.
* Timeouts and retries default to QGroundControl's (1.5 s per ack, 5 retries).  The vehicle
  drives an upload; on silence we resend MISSION_COUNT (before the first request) or the
  item last requested.  Repeated and out-of-order requests are served as they come.
* ArduPilot answers a repeated item with MISSION_ACK INVALID_SEQUENCE and carries on: such
  ACKs are ignored while the upload runs.  Any other error ACK fails the upload by name.
* ArduPilot sends the final ACCEPTED once.  If it is lost the uploader does not resend items
  forever: it asks for the mission list; DENIED means the vehicle is still receiving (keep
  serving requests), a MISSION_COUNT means it has finished, and the download decides.
* A vehicle that cancels the transfer (OPERATION_CANCELLED after its own 8 s timeout, a
  likely event on a very lossy link with a long mission) gets the whole upload again, up to
  ``attempts`` times.
* Only messages from the vehicle's own system id are read and every message sent carries
  it as target: on a link that shows several vehicles, a mission reaches only its own.
* A job may name the firmware its mission was planned for (``plan.json``, a ``.plan``'s
  ``firmwareType``): the files differ per firmware (PX4: yaw NaN, no terrain frame), so a
  vehicle whose HEARTBEAT names the other one fails before anything is sent, unless
  :attr:`UploadOptions.allow_firmware_mismatch`.  A generic or unknown autopilot cannot be
  checked: a warning, and the upload goes on.

Several vehicles upload concurrently (:func:`upload_all`), one thread each; vehicles that
share a connection string share one :class:`~gcs_planner.mavlink.link.Link`, whose reader
thread routes messages by system id.  Their progress is one
:class:`~gcs_planner.progress.ProgressGroup` (one line for all vehicles).
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from ..errors import GcsPlannerError, LinkError, MissionFileError
from ..items import Command, Firmware, MissionItem, describe_command, wire_problem
from ..progress import ProgressGroup
from ..storage import is_plane, refusal, storage_changes, stored
from .link import (
    GCS_COMPID,
    GCS_SYSID,
    Link,
    Tolerance,
    compare_items,
    item_from_msg,
    item_to_msg,
    mavlink,
    mission_result_name,
    mission_result_text,
)

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_FENCE = mavlink.MAV_MISSION_TYPE_FENCE
_RALLY = mavlink.MAV_MISSION_TYPE_RALLY
_TYPE_NAMES = {_MISSION: "mission", _FENCE: "fence", _RALLY: "rally points"}
#: Seconds before an item of a download is asked for again (at most ``ack_timeout_s``).
DOWNLOAD_REREQUEST_S = 0.4
# How long a download waits for a vehicle that says it is still receiving (DENIED): past
# ArduPilot's 8 s upload timeout, after which it has given the transfer up.
BUSY_WAIT_S = 10.0
# Uploads with a mission at least this long show progress.
PROGRESS_MIN_ITEMS = 50
# Fields normalised by the vehicle's storage named in an upload's line (the rest counted).
NORMALISED_SHOWN = 3


@dataclass(frozen=True)
class UploadOptions:
    """How an upload behaves; defaults follow QGroundControl.

    Attributes
    ----------
    ack_timeout_s : float
        Silence after which a message is resent (QGroundControl: 1.5 s).
    retries : int
        Resends in a row without an answer before giving up (QGroundControl: 5).
    heartbeat_timeout_s : float
        How long to wait for the vehicle's HEARTBEAT.
    attempts : int
        Whole uploads tried when the vehicle cancels or the transfer stalls.
    clear_first : bool
        Send MISSION_CLEAR_ALL before the upload.
    verify : bool
        Download the mission afterwards and compare it item by item.
    set_current : bool
        Set the current mission item to 0 afterwards.
    download_window : int
        Item requests kept in flight during a download from ArduPilot (which answers them
        in any order, as MAVProxy relies on); PX4 and others get one at a time.
    gcs_sysid, gcs_compid : int
        Our MAVLink identity (255 / 190 MAV_COMP_ID_MISSIONPLANNER).
    signing_key : bytes, optional
        32-byte MAVLink 2 signing secret: everything sent is signed.
    tolerance : Tolerance
        How closely downloaded items must match.
    allow_firmware_mismatch : bool
        Upload a mission planned for one firmware to a vehicle running the other (with a
        warning) instead of failing that vehicle.
    """

    ack_timeout_s: float = 1.5
    retries: int = 5
    heartbeat_timeout_s: float = 10.0
    attempts: int = 2
    clear_first: bool = False
    verify: bool = True
    set_current: bool = False
    download_window: int = 8
    gcs_sysid: int = GCS_SYSID
    gcs_compid: int = GCS_COMPID
    signing_key: bytes | None = field(default=None, repr=False)
    tolerance: Tolerance = Tolerance()
    allow_firmware_mismatch: bool = False

    def __post_init__(self) -> None:
        if not (self.ack_timeout_s > 0 and self.heartbeat_timeout_s > 0):
            raise GcsPlannerError("timeouts must be positive numbers of seconds")
        if self.retries < 0 or self.attempts < 1 or self.download_window < 1:
            raise GcsPlannerError("retries must be >= 0, attempts and download window >= 1")


@dataclass(frozen=True)
class UploadJob:
    """One vehicle to upload: its name, link, system id and mission (item 0 = home).

    ``planned_firmware`` is the firmware the mission was planned for ("ardupilot" or
    "px4"), None when unknown (no cross-check against the vehicle's HEARTBEAT).  ``fence``
    and ``rally`` are FENCE and RALLY items (``missionfiles.fence_items`` / ``rally_items``,
    seq 0..n-1), uploaded after the mission with those mission types and verified alike.
    ``set_current`` is the item (numbered as ``items``, home at 0) made current once the
    mission is verified, overriding :attr:`UploadOptions.set_current`: a mission uploaded to
    a vehicle in flight carries on there (a re-plan).
    No ``items`` (a fence or rally file): the vehicle's mission is left as it is and only the
    fence and rally points are sent.
    """

    vehicle: str
    link: str
    sysid: int
    items: tuple[MissionItem, ...]
    planned_firmware: str | None = None
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    set_current: int | None = None

    def __post_init__(self) -> None:
        if self.planned_firmware is not None and self.planned_firmware not in Firmware.names():
            raise GcsPlannerError(f"vehicle {self.vehicle}: unknown planned firmware "
                                  f"{self.planned_firmware!r}; use one of "
                                  f"{', '.join(Firmware.names())}")


@dataclass(frozen=True)
class UploadResult:
    """What happened to one vehicle's upload.

    ``items`` counts the items the vehicle holds after the upload (PX4: without home);
    ``elapsed_s`` is the whole job (heartbeat wait included), ``transfer_s`` the
    MISSION_COUNT..MISSION_ACK transfer(s) and ``verify_s`` the download that checked it;
    ``firmware`` is the vehicle's (from its HEARTBEAT), ``planned_firmware`` the job's ("" when
    unknown); ``error`` is the one-line reason when ``ok`` is False; ``normalised`` the fields
    the vehicle stores otherwise than sent (``"item 3 param1 2.5 stored as 2"``,
    :func:`gcs_planner.storage.stored`), which verification compares as stored;
    ``centimetre_altitudes`` how many altitudes ArduPilot's whole centimetres changed, by at
    most ``max_altitude_change_m`` (compared as stored too).
    """

    vehicle: str
    link: str
    sysid: int
    ok: bool
    items: int = 0
    elapsed_s: float = 0.0
    transfer_s: float = 0.0
    verify_s: float = 0.0
    verified: bool = False
    firmware: str = ""
    planned_firmware: str = ""
    attempts: int = 0
    acked: bool = False
    error: str = ""
    fence_items: int = 0
    rally_items: int = 0
    mission_sent: bool = True
    normalised: tuple[str, ...] = ()
    centimetre_altitudes: int = 0
    max_altitude_change_m: float = 0.0

    def line(self) -> str:
        """The one line the CLI prints for this vehicle."""
        head = f"{self.vehicle}: sysid {self.sysid} on {self.link}:"
        if not self.ok:
            return f"{head} FAILED after {self.elapsed_s:.1f} s: {self.error}"
        check = "verified" if self.verified else "not verified"
        note = "" if self.acked else " (final ACK lost, mission confirmed by download)"
        if self.planned_firmware and self.planned_firmware != self.firmware:
            note += f" (mission planned for {self.planned_firmware})"
        parts = [f"{self.items} items"] if self.mission_sent else []
        parts += [f"{n} {what} items" for n, what in
                  ((self.fence_items, "fence"), (self.rally_items, "rally")) if n]
        kept = "" if self.mission_sent else " (no mission in the file: the vehicle's is kept)"
        if self.normalised:
            shown = "; ".join(self.normalised[:NORMALISED_SHOWN])
            more = len(self.normalised) - NORMALISED_SHOWN
            note += (f"; compared as {self.firmware} stores them: {shown}"
                     + (f" (+{more} more)" if more > 0 else ""))
        if self.centimetre_altitudes:
            note += (f"; {self.centimetre_altitudes} altitudes kept in whole centimetres "
                     f"(changed by up to {100 * self.max_altitude_change_m:.1f} cm)")
        return (f"{head} {' + '.join(parts)} uploaded to {self.firmware}{kept} in "
                f"{self.elapsed_s:.2f} s (transfer {self.transfer_s:.2f} s), {check}{note}")


def prepare_items(items: Sequence[MissionItem], firmware: str) -> list[MissionItem]:
    """The items to send to ``firmware``, as the file has them: ArduPilot keeps home, others
    drop it.

    Upload is a transport: every command, frame, param and NaN goes as it is, and only what
    MISSION_ITEM_INT cannot carry is refused (:func:`~gcs_planner.items.wire_problem`).
    Without the home item every seq and every DO_JUMP target (param1) moves down by one, as
    QGroundControl does for PX4; a jump to home cannot move and is refused.

    Raises
    ------
    MissionFileError
        No items, sequence numbers that are not 0..n-1, an item MISSION_ITEM_INT cannot
        carry, or (without home) a DO_JUMP to home.
    """
    items = list(items)
    if not items:
        raise MissionFileError("no mission items to upload (item 0 must be home)")
    for i, it in enumerate(items):
        if it.seq != i:
            raise MissionFileError(f"mission item {i} has seq {it.seq}; items must be "
                                   "numbered 0..n-1 with home at 0")
        problem = wire_problem(it)
        if problem is not None:
            raise MissionFileError(f"mission item {i} cannot be sent: {problem}")
    if firmware == Firmware.ARDUPILOT:
        return items
    out = []
    for it in items[1:]:
        param1 = it.param1
        if it.command == Command.DO_JUMP:
            if int(it.param1) < 1:
                raise MissionFileError(f"mission item {it.seq}: DO_JUMP to item "
                                       f"{it.param1:g}, the home item, which only ArduPilot "
                                       "keeps; jump to item 1 instead")
            param1 = it.param1 - 1
        out.append(replace(it, seq=it.seq - 1, param1=param1, current=int(it.seq == 1)))
    return out


def firmware_of(autopilot: int) -> str:
    """``ardupilot``, ``px4`` or ``generic`` from a HEARTBEAT's MAV_AUTOPILOT (the number
    QGroundControl writes as a ``.plan``'s ``firmwareType``: :attr:`Firmware.qgc_code`)."""
    firmware = Firmware.from_qgc(autopilot)
    return "generic" if firmware is None else firmware.value


# -- links shared by several vehicles -------------------------------------------------------

class SharedLink:
    """A :class:`Link` read by one thread that routes each message to its sender's queue."""

    def __init__(self, device: str, options: UploadOptions) -> None:
        # With a key, unsigned input is dropped too: a signed vehicle signs all it sends, and
        # an unsigned MISSION_ACK or MISSION_REQUEST could come from anyone.
        self.link = Link(device, source_system=options.gcs_sysid,
                         source_component=options.gcs_compid,
                         signing_key=options.signing_key, require_signed=True)
        self.device = device
        self._queues: dict[int, queue.Queue[Any]] = {}
        self._seen: dict[int, int] = {}  # sysid -> MAV_AUTOPILOT of its heartbeats
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pump, name=f"mavlink {device}",
                                        daemon=True)
        self._thread.start()

    def subscribe(self, sysid: int) -> queue.Queue[Any]:
        with self._lock:
            return self._queues.setdefault(sysid, queue.Queue())

    def seen_systems(self) -> dict[int, int]:
        """System ids heard on this link (vehicles and ground stations), with MAV_AUTOPILOT."""
        with self._lock:
            return dict(self._seen)

    def _pump(self) -> None:
        # A GCS heartbeat at 1 Hz, as QGroundControl and MAVProxy send: a vehicle listening
        # with udpin learns our address from it, and it tells the vehicle a GCS is there.
        heartbeat = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE, 3)
        next_heartbeat = 0.0
        while not self._stop.is_set():
            if time.monotonic() >= next_heartbeat:
                self.link.send(heartbeat)
                next_heartbeat = time.monotonic() + 1.0
            for msg in self.link.read(0.1):
                sysid = msg.get_srcSystem()
                with self._lock:
                    if msg.get_type() == "HEARTBEAT":
                        self._seen[sysid] = msg.autopilot
                    q = self._queues.get(sysid)
                if q is not None:
                    q.put(msg)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.link.close()


class _Cancelled(Exception):
    """The vehicle cancelled or the transfer stalled: worth another whole attempt."""


class _Stalled(Exception):
    """A download made no progress or the vehicle ended it: worth a whole new download."""


class _FinalAckLost(Exception):
    """Every item was served but no ACCEPTED came: the download has to decide."""


# -- one vehicle ----------------------------------------------------------------------------

class VehicleSession:
    """The mission protocol with one vehicle (one system id) on a :class:`SharedLink`.

    Parameters
    ----------
    shared : SharedLink
        The link the vehicle is on.
    sysid : int
        The vehicle's system id; nothing is sent to or read from any other.
    name : str
        Vehicle name used in messages.
    options : UploadOptions
        Timeouts, retries and what to do.
    progress : ProgressGroup, optional
        Where the upload and verification steps are counted, under ``name``.
    """

    def __init__(self, shared: SharedLink, sysid: int, name: str, options: UploadOptions,
                 progress: ProgressGroup | None = None) -> None:
        self.shared, self.sysid, self.name, self.opt = shared, sysid, name, options
        self._queue = shared.subscribe(sysid)
        self.compid = 0
        self.autopilot = mavlink.MAV_AUTOPILOT_INVALID
        self.mav_type: int | None = None
        self.firmware = ""
        self._progress = progress
        self._type = _MISSION  # the mission type of the transfer under way
        self._seq_shift = 0    # the file's seq minus the wire's (1 where home is dropped)

    # -- plumbing -------------------------------------------------------------------------

    def _where(self) -> str:
        return f"vehicle {self.name} (sysid {self.sysid}) on {self.shared.device}"

    def _send(self, msg: Any) -> None:
        self.shared.link.send(msg)

    def _for_us(self, msg: Any) -> bool:
        return (getattr(msg, "target_system", 0) in (0, self.opt.gcs_sysid)
                and getattr(msg, "target_component", 0) in (0, self.opt.gcs_compid)
                and getattr(msg, "mission_type", self._type) == self._type)

    def _recv(self, deadline: float, types: frozenset[str]) -> Any | None:
        """The next message of one of ``types`` addressed to us, or None at ``deadline``."""
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = self._queue.get(timeout=left)
            except queue.Empty:
                return None
            if msg.get_type() in types and self._for_us(msg):
                return msg

    def _tick(self, n: int = 1) -> None:
        if self._progress is not None:
            self._progress.update(self.name, n)

    # -- steps ----------------------------------------------------------------------------

    def wait_heartbeat(self) -> str:
        """Wait for the vehicle's HEARTBEAT; sets :attr:`firmware` and :attr:`compid`.

        Raises
        ------
        LinkError
            No autopilot heartbeat from this system id in time (names the ids heard).
        """
        deadline = time.monotonic() + self.opt.heartbeat_timeout_s
        while True:
            msg = self._recv(deadline, frozenset({"HEARTBEAT"}))
            if msg is None:
                others = sorted(s for s, ap in self.shared.seen_systems().items()
                                if s != self.sysid and ap != mavlink.MAV_AUTOPILOT_INVALID)
                heard = (f"; heard vehicles with sysid {', '.join(map(str, others))} instead "
                         "(check --sysid)" if others else
                         "; check the connection string, that the vehicle is on and, for "
                         "udpout:, that the address and port are the vehicle's")
                if self.opt.signing_key is not None:
                    heard += ("; with a signing key, unsigned or wrongly signed messages are "
                              "dropped: check that the vehicle signs with the same key")
                raise LinkError(f"no HEARTBEAT from {self._where()} within "
                                f"{self.opt.heartbeat_timeout_s:g} s{heard}")
            if msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:  # not a GCS or a gimbal
                self.compid = msg.get_srcComponent()
                self.autopilot = msg.autopilot
                self.mav_type = msg.type
                self.firmware = firmware_of(msg.autopilot)
                return self.firmware

    def check_firmware(self, planned: str | None, log: Callable[[str], None]) -> None:
        """Compare the HEARTBEAT's firmware with the one the mission was planned for.

        A generic or unknown autopilot cannot be told apart: ``log`` gets a warning.  A
        mismatch allowed by the options is logged too.

        Raises
        ------
        LinkError
            The vehicle runs the other firmware (nothing has been sent yet).
        """
        if planned is None or planned == self.firmware:
            return
        if self.firmware not in Firmware.names():
            entry = mavlink.enums["MAV_AUTOPILOT"].get(self.autopilot)
            name = entry.name if entry is not None else "an unknown MAV_AUTOPILOT"
            log(f"warning: {self._where()} reports autopilot {name} ({self.autopilot}), so "
                f"its firmware cannot be checked against the {planned} the mission was "
                "planned for; uploading it without a home item, as to any autopilot but "
                "ArduPilot")
            return
        if self.opt.allow_firmware_mismatch:
            log(f"warning: {self._where()} runs {self.firmware} but its mission was planned "
                f"for {planned}; uploading it anyway (firmware mismatch allowed)")
            return
        raise LinkError(f"{self._where()} runs {self.firmware} but its mission was planned "
                        f"for {planned}; nothing uploaded: re-plan with 'firmware: "
                        f"{self.firmware}' for {self.name} in the mission file, or pass "
                        "--allow-firmware-mismatch to upload it anyway")

    def _refused(self, what: str, result: int, n: int | None = None,
                 item: MissionItem | None = None) -> LinkError:
        text = f"{self._where()} refused {what}"
        if item is not None:
            shift = self._seq_shift if self._type == _MISSION else 0
            text += (f" at item {item.seq}" + (f" (the file's {item.seq + shift})" if shift else "")
                     + f" ({describe_command(item.command)})")
        text += f": {mission_result_text(result)}"
        why = refusal(item, self.firmware, is_plane(self.mav_type)) if item is not None else None
        if why is not None and why[0] == mission_result_name(result):
            return LinkError(f"{text}; {why[1]}")
        if result == mavlink.MAV_MISSION_NO_SPACE and n is not None:
            text += (f"; the mission has {n} items, more than the vehicle stores: shorten it "
                     "(fewer waypoints) or split the tasks over more vehicles")
        elif result == mavlink.MAV_MISSION_DENIED:
            text += "; another ground station may be transferring a mission: retry when done"
        elif result in (mavlink.MAV_MISSION_UNSUPPORTED, mavlink.MAV_MISSION_UNSUPPORTED_FRAME):
            text += "; the firmware does not support a command or frame of this mission"
        return LinkError(text)

    def clear(self) -> None:
        """MISSION_CLEAR_ALL and wait for its ACK (retried on timeout)."""
        msg = mavlink.MAVLink_mission_clear_all_message(self.sysid, self.compid, _MISSION)
        for _ in range(self.opt.retries + 1):
            self._send(msg)
            ack = self._recv(time.monotonic() + self.opt.ack_timeout_s,
                             frozenset({"MISSION_ACK"}))
            if ack is None:
                continue
            if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                raise self._refused("to clear its mission", ack.type)
            return
        raise LinkError(f"no MISSION_ACK to MISSION_CLEAR_ALL from {self._where()} after "
                        f"{self.opt.retries + 1} tries")

    def _upload_once(self, items: Sequence[MissionItem], mission_type: int = _MISSION) -> bool:
        """One MISSION_COUNT..MISSION_ACK transaction of ``mission_type``; True when the final
        ACK came.

        Raises
        ------
        _Cancelled
            The vehicle cancelled, or no request came after the retries.
        _FinalAckLost
            All items were served but the transfer end was not confirmed.
        LinkError
            The vehicle refused the mission (error ACK other than INVALID_SEQUENCE).
        """
        n, opt = len(items), self.opt
        self._type = mission_type
        wanted = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK",
                            "MISSION_COUNT"})
        count_msg = mavlink.MAVLink_mission_count_message(self.sysid, self.compid, n,
                                                          mission_type)
        self._send(count_msg)
        served: set[int] = set()
        last_sent: int | None = None
        confirming = False  # all items served, the final ACK missing: asking for the list
        misses = 0
        deadline = time.monotonic() + opt.ack_timeout_s
        while True:
            msg = self._recv(deadline, wanted)
            now = time.monotonic()
            if msg is None:
                misses += 1
                if misses > opt.retries:
                    if len(served) == n:
                        raise _FinalAckLost()
                    what = ("MISSION_COUNT" if last_sent is None else f"item {last_sent}")
                    raise _Cancelled(f"no answer to {what} after {opt.retries + 1} tries of "
                                     f"{opt.ack_timeout_s:g} s")
                if len(served) == n:
                    confirming = True
                    self._send(mavlink.MAVLink_mission_request_list_message(
                        self.sysid, self.compid, mission_type))
                elif last_sent is None:
                    self._send(count_msg)
                else:
                    self._send(item_to_msg(items[last_sent], self.sysid, self.compid,
                                           mission_type))
                deadline = now + opt.ack_timeout_s
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if not 0 <= msg.seq < n:
                    continue  # a request for an item we do not have: not ours to answer
                self._send(item_to_msg(items[msg.seq], self.sysid, self.compid, mission_type))
                if msg.seq not in served:
                    served.add(msg.seq)
                    self._tick()
                last_sent, misses, confirming = msg.seq, 0, False
                deadline = now + opt.ack_timeout_s
            elif kind == "MISSION_COUNT":
                if confirming:  # the vehicle answers the list request: it is done receiving
                    raise _FinalAckLost()
            elif msg.type == mavlink.MAV_MISSION_ACCEPTED:
                if len(served) == n:
                    return True
                # An ACCEPTED before the last item is a stale or duplicated earlier ACK.
            elif msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                continue  # ArduPilot's answer to a repeated item; the transfer goes on
            elif msg.type == mavlink.MAV_MISSION_DENIED and confirming:
                confirming = False  # still receiving: it will request what it misses
                deadline = now + opt.ack_timeout_s
            elif msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED:
                raise _Cancelled("the vehicle cancelled the transfer "
                                 f"({mission_result_name(msg.type)})")
            else:
                raise self._refused(_TYPE_NAMES[mission_type], msg.type, n,
                                    items[last_sent] if last_sent is not None else None)

    def download(self, mission_type: int = _MISSION,
                 serving: Sequence[MissionItem] = ()) -> list[MissionItem]:
        """MISSION_REQUEST_LIST then every item of ``mission_type``; returns them in seq order.

        A vehicle that is still receiving answers the list with DENIED.  Right after our own
        upload that is a late copy of our MISSION_COUNT (duplicated or delayed on the link)
        that restarted the transfer: the vehicle requests the items again, and ``serving``
        (the items just sent) answers them, so that it ends holding the same mission.  The
        list is asked again until the vehicle is done, for up to :data:`BUSY_WAIT_S`.

        ArduPilot gets up to ``download_window`` requests in flight (it answers in any
        order); others one at a time.  Missing items are re-requested after
        :data:`DOWNLOAD_REREQUEST_S` (or ``ack_timeout_s`` if shorter).

        Raises
        ------
        LinkError
            No MISSION_COUNT, DENIED.
        _Stalled
            No item for ``retries + 1`` timeouts, or the vehicle ended the transfer with an
            error ACK (MAVSDK's MissionRawServer gives a download up after its own retries):
            worth a whole new download.
        """
        opt = self.opt
        self._type = mission_type
        list_msg = mavlink.MAVLink_mission_request_list_message(self.sysid, self.compid,
                                                                mission_type)
        count = None
        tries, busy_until = 0, None
        answers = frozenset({"MISSION_COUNT", "MISSION_ACK", "MISSION_REQUEST_INT",
                             "MISSION_REQUEST"})
        while count is None and (tries <= opt.retries or (busy_until is not None
                                                          and time.monotonic() < busy_until)):
            self._send(list_msg)
            tries += 1
            deadline = time.monotonic() + opt.ack_timeout_s
            while count is None:
                msg = self._recv(deadline, answers)
                if msg is None:
                    break
                kind = msg.get_type()
                if kind == "MISSION_COUNT":
                    count = msg.count
                elif kind != "MISSION_ACK":  # the vehicle receiving: a request of an item
                    if 0 <= msg.seq < len(serving):
                        self._send(item_to_msg(serving[msg.seq], self.sysid, self.compid,
                                               mission_type))
                elif msg.type == mavlink.MAV_MISSION_DENIED:
                    if busy_until is None:
                        busy_until = time.monotonic() + BUSY_WAIT_S
                    elif time.monotonic() >= busy_until:
                        raise self._refused("the mission download", msg.type)
                elif msg.type not in (mavlink.MAV_MISSION_ACCEPTED,
                                      mavlink.MAV_MISSION_INVALID_SEQUENCE):
                    raise self._refused("the mission download", msg.type)
        if count is None:
            raise LinkError(f"no MISSION_COUNT from {self._where()} after {opt.retries + 1} "
                            "MISSION_REQUEST_LIST tries")
        window = opt.download_window if self.firmware == Firmware.ARDUPILOT else 1
        got: dict[int, MissionItem] = {}
        pending: dict[int, float] = {}  # seq -> when requested
        next_seq = 0
        # Items are asked again sooner than an upload waits: MAVSDK's MissionRawServer gives
        # a download up after 5 of its 0.5 s timeouts without a request, which 1.5 s
        # re-requests miss about once in 25 items at 20 % loss each way.  Stalled (no item
        # at all for retries + 1 of these), the download is restarted whole by the caller.
        rerequest_s = min(opt.ack_timeout_s, DOWNLOAD_REREQUEST_S)
        stall_s = (opt.retries + 1) * rerequest_s
        last_progress = time.monotonic()
        wanted = frozenset({"MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"})
        while len(got) < count:
            now = time.monotonic()
            while len(pending) < window and next_seq < count:
                self._request_item(next_seq)
                pending[next_seq] = now
                next_seq += 1
            msg = self._recv(min(pending.values()) + rerequest_s, wanted)
            if msg is None:
                now = time.monotonic()
                if now - last_progress > stall_s:
                    raise _Stalled(f"download from {self._where()} stalled at item "
                                   f"{min(pending)} of {count}: nothing for {stall_s:g} s "
                                   f"({opt.retries + 1} timeouts)")
                for seq, t in list(pending.items()):
                    if now - t >= rerequest_s:
                        self._request_item(seq)
                        pending[seq] = now
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type not in (mavlink.MAV_MISSION_ACCEPTED,
                                    mavlink.MAV_MISSION_INVALID_SEQUENCE):
                    raise _Stalled(f"{self._where()} ended the download at item {len(got)} of "
                                   f"{count}: {mission_result_name(msg.type)}")
                continue
            if msg.seq in pending:
                got[msg.seq] = item_from_msg(msg)
                del pending[msg.seq]
                last_progress = time.monotonic()
                self._tick()
        self._send(mavlink.MAVLink_mission_ack_message(
            self.sysid, self.compid, mavlink.MAV_MISSION_ACCEPTED, mission_type))
        return [got[i] for i in range(count)]

    def _request_item(self, seq: int) -> None:
        self._send(mavlink.MAVLink_mission_request_int_message(
            self.sysid, self.compid, seq, self._type))

    def verify(self, sent: Sequence[MissionItem], got: Sequence[MissionItem],
               skip_home: bool = True) -> str | None:
        """The first difference between the sent and downloaded items, or None.

        Mission items (``skip_home``) are compared as the vehicle stores them
        (:func:`gcs_planner.storage.stored`: ArduPilot's packing, PX4's params); ArduPilot's
        item 0 is its own home, whose position is not compared.  Fence and rally items are
        compared as sent.
        """
        if len(got) != len(sent):
            return f"the vehicle holds {len(got)} items, {len(sent)} were sent"
        plane = is_plane(self.mav_type)
        for a, b in zip(sent, got):
            kept = stored(a, self.firmware if skip_home else "", plane)
            diff = compare_items(kept.item, b,
                                 skip_position=(skip_home and self.firmware == Firmware.ARDUPILOT
                                                and a.seq == 0),
                                 tol=self.opt.tolerance, loose=kept.loose, rel_tol=kept.rel_tol)
            if diff is not None:
                return f"item {a.seq}: {diff}"
        return None

    def set_current(self, seq: int = 0) -> None:
        """MISSION_SET_CURRENT and wait for MISSION_CURRENT to report it."""
        msg = mavlink.MAVLink_mission_set_current_message(self.sysid, self.compid, seq)
        # ArduPilot's item 0 is home, not a command it runs: asked for 0 it may report 1.
        accepted = {0, 1} if seq == 0 and self.firmware == Firmware.ARDUPILOT else {seq}
        for _ in range(self.opt.retries + 1):
            self._send(msg)
            deadline = time.monotonic() + self.opt.ack_timeout_s
            while (cur := self._recv(deadline, frozenset({"MISSION_CURRENT"}))) is not None:
                if cur.seq in accepted:
                    return
        raise LinkError(f"{self._where()} did not report current item {seq} after "
                        f"{self.opt.retries + 1} MISSION_SET_CURRENT tries")

    # -- the whole job --------------------------------------------------------------------

    def _restart_progress(self, steps: int) -> None:
        # A transfer (and its verification, or the download a lost final ACK needs, as many
        # steps again) counts from the start on each attempt.
        if self._progress is not None:
            self._progress.set_total(self.name, steps)

    def _send_whole(self, wire: Sequence[MissionItem], mission_type: int,
                    log: Callable[[str], None]) -> tuple[bool, int]:
        """Upload ``wire`` of ``mission_type``, whole again when the vehicle cancels, up to
        ``attempts`` times; returns (final ACK received, attempts made)."""
        what, attempt = _TYPE_NAMES[mission_type], 0
        while True:
            attempt += 1
            self._restart_progress(len(wire) * (2 if self.opt.verify else 1))
            try:
                return self._upload_once(wire, mission_type), attempt
            except _FinalAckLost:
                return False, attempt
            except _Cancelled as exc:
                if attempt >= self.opt.attempts:
                    raise LinkError(f"{what} upload to {self._where()} failed: {exc} "
                                    f"({attempt} attempts)") from None
                log(f"{self.name}: {exc}; uploading the {what} again "
                    f"(attempt {attempt + 1}/{self.opt.attempts})")

    def _verify_whole(self, wire: Sequence[MissionItem], mission_type: int, acked: bool,
                      log: Callable[[str], None]) -> None:
        """Download ``mission_type`` and compare it with ``wire``; a stalled download (the
        vehicle gave it up, items lost) is started again whole with a new
        MISSION_REQUEST_LIST, up to ``attempts`` downloads.

        Raises
        ------
        LinkError
            Every download stalled, or the vehicle holds something else.
        """
        what = _TYPE_NAMES[mission_type]
        for attempt in range(1, self.opt.attempts + 1):
            try:
                got = self.download(mission_type, serving=wire)
                break
            except _Stalled as exc:
                if attempt == self.opt.attempts:
                    raise LinkError(f"{exc} ({attempt} downloads of the {what}; the upload "
                                    "itself may have succeeded: check the vehicle)") from None
                log(f"{self.name}: {exc}; downloading the {what} again "
                    f"(attempt {attempt + 1}/{self.opt.attempts})")
        diff = self.verify(wire, got, skip_home=mission_type == _MISSION)
        if diff is not None:
            why = "" if acked else " (its final ACK was lost)"
            raise LinkError(f"{self._where()} holds a different {what} after the "
                            f"upload{why}: {diff}")

    def run(self, items: Sequence[MissionItem], log: Callable[[str], None],
            planned_firmware: str | None = None, fence: Sequence[MissionItem] = (),
            rally: Sequence[MissionItem] = (), set_current: int | None = None) -> UploadResult:
        """Heartbeat, firmware check, clear, upload (with whole retries), verify (with whole
        re-downloads), then the fence and the rally points likewise, set current."""
        t0 = time.monotonic()
        if not (items or fence or rally):
            raise MissionFileError("nothing to upload: no mission items, fence or rally points")
        self.wait_heartbeat()
        self.check_firmware(planned_firmware, log)
        wire = prepare_items(items, self.firmware) if items else []
        self._seq_shift = len(items) - len(wire)
        for kind, extra in (("fence", fence), ("rally", rally)):
            for it in extra:
                problem = wire_problem(it)
                if problem is not None:
                    raise MissionFileError(f"{kind} item {it.seq} cannot be sent: {problem}")
        if self.opt.clear_first:
            self.clear()
        t_transfer = time.monotonic()
        acked, attempt = self._send_whole(wire, _MISSION, log) if items else (True, 0)
        verified = False
        t_verify = time.monotonic()
        if self.opt.verify or not acked:
            if items:
                self._verify_whole(wire, _MISSION, acked, log)
            verified = True
        for mission_type, extra in ((_FENCE, fence), (_RALLY, rally)):
            if extra:
                extra_acked, _ = self._send_whole(list(extra), mission_type, log)
                if self.opt.verify or not extra_acked:
                    self._verify_whole(list(extra), mission_type, extra_acked, log)
        t_end = time.monotonic()
        if set_current is not None:  # numbered as the items: shifted without a home item
            self.set_current(set_current if self.firmware == Firmware.ARDUPILOT
                             else max(set_current - 1, 0))
        elif self.opt.set_current:
            self.set_current(0)
        first = 1 if self.firmware == Firmware.ARDUPILOT else 0  # ArduPilot's home is its own
        changes = storage_changes(wire[first:], self.firmware, is_plane(self.mav_type))
        return UploadResult(
            vehicle=self.name, link=self.shared.device, sysid=self.sysid, ok=True,
            items=len(wire), elapsed_s=time.monotonic() - t0, transfer_s=t_verify - t_transfer,
            verify_s=t_end - t_verify, verified=verified, firmware=self.firmware,
            planned_firmware=planned_firmware or "", attempts=attempt, acked=acked,
            fence_items=len(fence), rally_items=len(rally), mission_sent=bool(items),
            normalised=changes.notes, centimetre_altitudes=changes.centimetre_altitudes,
            max_altitude_change_m=changes.max_altitude_change_m)


# -- public entry points ----------------------------------------------------------------------

def upload_all(jobs: Sequence[UploadJob], options: UploadOptions = UploadOptions(), *,
               progress: bool | None = None,
               log: Callable[[str], None] | None = None) -> list[UploadResult]:
    """Upload every job concurrently (one thread per vehicle); never raises for one vehicle.

    Parameters
    ----------
    jobs : sequence of UploadJob
        Vehicles with their link, system id and items (item 0 = home).
    options : UploadOptions
        Shared by all vehicles.
    progress : bool, optional
        Force the progress display on or off: one line for all vehicles on a TTY, a line
        per vehicle at each quarter otherwise (see :class:`~gcs_planner.progress.ProgressGroup`).
        Default: when a mission has at least 50 items and stderr is a TTY or
        ``GCS_PLANNER_PROGRESS=1``.
    log : callable, optional
        Where warnings and notes such as "uploading again" go (default: stderr, printed
        above the progress line).

    Returns
    -------
    list of UploadResult
        In the order of ``jobs``; failed ones have ``ok=False`` and ``error`` set.

    Raises
    ------
    GcsPlannerError
        Two jobs for the same system id on the same link.  (A link that cannot be opened
        fails the vehicles on it, with the reason.)
    """
    seen: dict[tuple[str, int], str] = {}
    for job in jobs:
        key = (job.link, job.sysid)
        if key in seen:
            raise GcsPlannerError(f"vehicles {seen[key]} and {job.vehicle} both map to sysid "
                                  f"{job.sysid} on {job.link}; give each vehicle its own "
                                  "--sysid")
        seen[key] = job.vehicle
    if progress is None and all(len(job.items) < PROGRESS_MIN_ITEMS for job in jobs):
        progress = False
    group = ProgressGroup("upload", enabled=progress)
    for job in jobs:
        group.add(job.vehicle)
    say = log or group.note
    links: dict[str, SharedLink | LinkError] = {}
    results: list[UploadResult | None] = [None] * len(jobs)
    try:
        for job in jobs:
            if job.link not in links:
                try:
                    links[job.link] = SharedLink(job.link, options)
                except LinkError as exc:  # fails the vehicles on this link, not the others
                    links[job.link] = exc

        def work(i: int, job: UploadJob) -> None:
            t0 = time.monotonic()
            try:
                shared = links[job.link]
                if isinstance(shared, LinkError):
                    raise shared
                session = VehicleSession(shared, job.sysid, job.vehicle, options, group)
                results[i] = session.run(job.items, say, job.planned_firmware, job.fence,
                                         job.rally, job.set_current)
            except GcsPlannerError as exc:
                group.fail(job.vehicle)
                results[i] = UploadResult(
                    vehicle=job.vehicle, link=job.link, sysid=job.sysid, ok=False,
                    elapsed_s=time.monotonic() - t0, error=str(exc))

        threads = [threading.Thread(target=work, args=(i, job), name=f"upload {job.vehicle}")
                   for i, job in enumerate(jobs)]
        with group:
            for t in threads:
                t.start()
            for t in threads:
                t.join()
    finally:
        for shared in links.values():
            if isinstance(shared, SharedLink):
                shared.close()
    return [r for r in results if r is not None]


def upload_mission(link: str, items: Sequence[MissionItem], *, sysid: int = 1,
                   vehicle: str = "vehicle", options: UploadOptions = UploadOptions(),
                   progress: bool | None = None,
                   planned_firmware: str | None = None) -> UploadResult:
    """Upload one mission to one vehicle and return the result.

    ``planned_firmware`` ("ardupilot" / "px4") is checked against the vehicle's HEARTBEAT as
    in :class:`UploadJob`.

    Raises
    ------
    LinkError
        The upload failed (no heartbeat, firmware mismatch, refused, timed out,
        verification mismatch).
    """
    job = UploadJob(vehicle, link, sysid, tuple(items), planned_firmware)
    (result,) = upload_all([job], options, progress=progress)
    if not result.ok:
        raise LinkError(result.error)
    return result


def download_mission(link: str, *, sysid: int = 1, vehicle: str = "vehicle",
                     options: UploadOptions = UploadOptions()) -> list[MissionItem]:
    """Download the mission a vehicle holds (ArduPilot: item 0 is its current home)."""
    shared = SharedLink(link, options)
    try:
        session = VehicleSession(shared, sysid, vehicle, options)
        session.wait_heartbeat()
        return session.download()
    finally:
        shared.close()
