"""MAVLink 2 links shared by the uploader (GCS side) and the fake autopilot (vehicle side).

A :class:`Link` wraps one pymavlink connection string (``udpin:``, ``udpout:``, ``udp:``,
``tcp:``, a serial device) and adds what both ends of the mission protocol need and pymavlink
leaves to the caller:

* always MAVLink 2 with the ``ardupilotmega`` dialect, whatever else the process imported;
* thread-safe sends (several uploads may share one link);
* per-datagram parsing on UDP, so a garbage datagram that announces a long frame cannot
  swallow the valid datagrams behind it (pymavlink's stream parser would wait for the
  announced length and then drop everything as one bad frame);
* malformed frames, bad CRCs and bad signatures are counted and dropped, never raised;
* MAVLink 2 signing with a 32-byte secret (``mavlink.signing`` of pymavlink), as ArduPilot
  and MAVProxy use it.

The wire conversion of :class:`~gcs_planner.items.MissionItem` (degrees as floats) to
MISSION_ITEM_INT (int32 degrees * 1e7, float32 altitude and params) lives here too, with
the comparison of what was sent against what a vehicle reports back.
"""

from __future__ import annotations

import math
import os
import select
import struct
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"  # pymavlink picks its wire protocol from this at dialect load

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from ..errors import GcsPlannerError, LinkError  # noqa: E402
from ..items import (  # noqa: E402
    POSITIONAL_COMMANDS,
    RAW_XY_COMMANDS,
    Frame,
    MissionItem,
    altitude_reference,
)

mavutil.set_dialect("ardupilotmega")

UDP_MAX_DATAGRAM = 65535
SIGNING_KEY_LEN = 32
# GCS identity: 255 is the conventional GCS sysid; 190 is MAV_COMP_ID_MISSIONPLANNER.
GCS_SYSID = 255
GCS_COMPID = mavlink.MAV_COMP_ID_MISSIONPLANNER

MISSION_MESSAGES = frozenset({
    "MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ITEM",
    "MISSION_ITEM_INT", "MISSION_ACK", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT", "MISSION_CURRENT",
})


def mission_result_name(code: int) -> str:
    """MAV_MISSION_RESULT name of ``code`` (``MAV_MISSION_NO_SPACE``), or the bare number."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {code}"


def mission_result_text(code: int) -> str:
    """``MAV_MISSION_NO_SPACE (Mission items exceed storage space.)``."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    if entry is None or not entry.description:
        return mission_result_name(code)
    return f"{entry.name} ({entry.description.rstrip('.')})"


def load_signing_key(path: str | os.PathLike[str]) -> bytes:
    """Read a MAVLink 2 signing secret: 32 raw bytes, or 64 hex digits in a text file.

    ArduPilot keeps the 32-byte secret itself (``SETUP_SIGNING``); MAVProxy's
    ``signing setup PASSPHRASE`` derives it as SHA-256 of the passphrase.  Either way the
    file given here must hold the 32 bytes, raw or hex-encoded.

    Raises
    ------
    GcsPlannerError
        The file is missing or holds anything else (exit code 2).
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise GcsPlannerError(f"signing key {p}: cannot read it ({exc.strerror})") from None
    if len(data) == SIGNING_KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * SIGNING_KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise GcsPlannerError(
        f"signing key {p}: expected 32 raw bytes or 64 hex digits, found {len(data)} bytes; "
        "write the vehicle's 32-byte secret into the file")


class Link:
    """One MAVLink 2 connection, shared safely between threads for sending.

    Parameters
    ----------
    device : str
        pymavlink connection string: ``udpin:0.0.0.0:14550`` (listen), ``udpout:HOST:PORT``
        (send first), ``udp:HOST:PORT`` (listen, as ArduPilot SITL/MAVProxy outputs use it),
        ``tcp:HOST:PORT``, ``/dev/ttyUSB0`` (serial).
    source_system, source_component : int
        Our own MAVLink identity.
    signing_key : bytes, optional
        32-byte secret: sign everything sent and, if ``require_signed``, drop every
        incoming message that is unsigned or wrongly signed.
    require_signed : bool
        Only with ``signing_key``: refuse unsigned input (a signed vehicle does this).

    Raises
    ------
    LinkError
        The connection string cannot be opened.
    """

    def __init__(self, device: str, *, source_system: int, source_component: int,
                 signing_key: bytes | None = None, require_signed: bool = True) -> None:
        self.device = device
        try:
            conn = mavutil.mavlink_connection(
                device, source_system=source_system, source_component=source_component,
                robust_parsing=True)
        except (OSError, ValueError) as exc:
            raise LinkError(
                f"cannot open link {device!r}: {exc}; give a pymavlink connection string such "
                "as udpin:0.0.0.0:14550, udpout:HOST:PORT, tcp:HOST:PORT or a serial device"
            ) from None
        # Pin MAVLink 2 and our dialect on this connection even if another part of the
        # process switched pymavlink's global dialect, and stop pymavlink switching it back.
        conn.mav = mavlink.MAVLink(conn, srcSystem=source_system, srcComponent=source_component)
        conn.mav.robust_parsing = True
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        conn.first_byte = False
        self.conn = conn
        self.mav: mavlink.MAVLink = conn.mav
        self.is_udp = isinstance(conn, mavutil.mavudp)
        self.bad_frames = 0
        self._send_lock = threading.Lock()
        self._closed = False
        if signing_key is not None:
            if len(signing_key) != SIGNING_KEY_LEN:
                raise GcsPlannerError("signing key must be 32 bytes")
            conn.setup_signing(
                signing_key, sign_outgoing=True,
                allow_unsigned_callback=None if require_signed else (lambda _mav, _msgid: True))

    # -- identity -------------------------------------------------------------------------

    @property
    def local_address(self) -> tuple[str, int] | None:
        """``(host, port)`` a UDP link is bound to (tests bind port 0 and read it here)."""
        if not self.is_udp:
            return None
        return self.conn.port.getsockname()[:2]

    # -- sending --------------------------------------------------------------------------

    def send(self, msg: Any) -> None:
        """Pack ``msg`` (signing it if set up) and write it; safe from any thread."""
        with self._send_lock:
            if self._closed:
                return
            buf = bytes(msg.pack(self.mav))
            self.mav.seq = (self.mav.seq + 1) % 256
            self.mav.total_packets_sent += 1
            self._write(buf)

    def _write(self, buf: bytes) -> None:
        """Hand one packed frame to the transport (fault injection hooks in here)."""
        self.conn.write(buf)

    def write_raw(self, buf: bytes) -> None:
        """Write bytes as they are (used to inject garbage in tests)."""
        with self._send_lock:
            if not self._closed:
                self.conn.write(buf)

    # -- receiving ------------------------------------------------------------------------

    def read(self, timeout_s: float) -> list[Any]:
        """Wait up to ``timeout_s`` for input and return the valid messages it held.

        Only one thread may read a link.  Bad frames (garbage, CRC, signature, unknown
        header flags) are counted in :attr:`bad_frames` and dropped.
        """
        chunks = self._receive(timeout_s)
        msgs: list[Any] = []
        for chunk in chunks:
            msgs.extend(self._parse(chunk))
        return msgs

    def _wait_readable(self, timeout_s: float) -> bool:
        fd = getattr(self.conn, "fd", None)
        if fd is None:  # transports without a selectable descriptor
            return True
        try:
            ready, _, _ = select.select([fd], [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return False
        return bool(ready)

    def _receive(self, timeout_s: float) -> list[bytes]:
        """Raw input: every pending datagram (UDP) or the bytes available (streams)."""
        if self._closed or not self._wait_readable(timeout_s):
            return []
        chunks: list[bytes] = []
        while len(chunks) < 256:
            try:
                # Under the send lock: a udpin recv adds the sender to the client set that
                # a concurrent write iterates over.
                with self._send_lock:
                    data = self.conn.recv(UDP_MAX_DATAGRAM if self.is_udp else 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(bytes(data) if not isinstance(data, bytes) else data)
            if not self.is_udp:
                break
        return chunks

    def _parse(self, chunk: bytes) -> list[Any]:
        mav = self.mav
        out: list[Any] = []
        try:
            m = mav.parse_char(chunk)
            while m is not None:
                if m.get_type() == "BAD_DATA":
                    self.bad_frames += 1
                else:
                    out.append(m)
                m = mav.parse_char(b"")
        except (mavlink.MAVError, struct.error, ValueError, IndexError, TypeError):
            # robust_parsing turns bad frames into BAD_DATA; this is for what slips through.
            self.bad_frames += 1
            mav.buf, mav.buf_index = bytearray(), 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
            return out
        if self.is_udp:
            # A datagram carries whole frames; leftovers are garbage, not a frame's start.
            if mav.buf_len():
                self.bad_frames += 1
            mav.buf = bytearray()
            mav.buf_index = 0
            mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return out

    def close(self) -> None:
        """Close the connection (idempotent)."""
        with self._send_lock:
            if self._closed:
                return
            self._closed = True
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- mission items on the wire ----------------------------------------------------------

def deg_to_e7(value_deg: float) -> int:
    """WGS84 degrees to MISSION_ITEM_INT's int32 degrees * 1e7 (rounded, not truncated)."""
    return int(round(value_deg * 1e7))


def _f32(value: float) -> float:
    """The float32 the wire carries for ``value``."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


#: MISSION_ITEM_INT's "no value" for its int32 x / y (NaN in the file).
INT32_UNSET = 2**31 - 1


def wire_xy(item: MissionItem) -> tuple[int, int]:
    """x and y of MISSION_ITEM_INT for ``item``: degrees * 1e7, the plain number for
    :data:`~gcs_planner.items.RAW_XY_COMMANDS`, INT32_MAX for NaN."""
    raw = item.command in RAW_XY_COMMANDS

    def one(v: float) -> int:
        if math.isnan(v):
            return INT32_UNSET
        return int(round(v)) if raw else deg_to_e7(v)

    return one(item.lat_deg), one(item.lon_deg)


def xy_from_wire(command: int, x: int, y: int) -> tuple[float, float]:
    """``lat_deg``, ``lon_deg`` from MISSION_ITEM_INT's x and y (the inverse of
    :func:`wire_xy`)."""
    div = 1.0 if command in RAW_XY_COMMANDS else 1e7  # x / 1e7 rounds as files do
    return tuple(math.nan if v == INT32_UNSET else v / div for v in (x, y))  # type: ignore


def item_to_msg(item: MissionItem, target_system: int, target_component: int,
                mission_type: int = 0) -> Any:
    """MISSION_ITEM_INT for ``item`` addressed to ``target_system``/``target_component``."""
    x, y = wire_xy(item)
    return mavlink.MAVLink_mission_item_int_message(
        target_system, target_component, item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4, x, y,
        item.alt_m, mission_type)


def item_from_msg(msg: Any) -> MissionItem:
    """MissionItem from a MISSION_ITEM_INT or a legacy (float degrees) MISSION_ITEM."""
    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = xy_from_wire(msg.command, msg.x, msg.y)
    else:
        lat, lon = float(msg.x), float(msg.y)
    return MissionItem(
        seq=msg.seq, frame=msg.frame, command=msg.command, lat_deg=lat, lon_deg=lon,
        alt_m=float(msg.z), param1=float(msg.param1), param2=float(msg.param2),
        param3=float(msg.param3), param4=float(msg.param4), current=msg.current,
        autocontinue=msg.autocontinue)


def _frame_family(frame: int) -> str:
    reference = altitude_reference(frame)
    if reference is not None:
        return reference
    return f"frame {frame}" if frame != Frame.MISSION else "mission"


@dataclass(frozen=True)
class Tolerance:
    """How closely a downloaded item must match the uploaded one.

    Positions are exact on the wire (int32 * 1e7), so they must match exactly.  Altitude
    and params travel as float32 and ArduPilot stores altitude in centimetres, hence 1 cm;
    params are compared to float32 precision (NaN, "unset", matches NaN or 0).
    """

    alt_m: float = 0.01
    param_rel: float = 1e-6


def compare_items(sent: MissionItem, got: MissionItem, *, skip_position: bool = False,
                  tol: Tolerance = Tolerance(), loose: frozenset[str] = frozenset(),
                  rel_tol: Mapping[str, float] | None = None) -> str | None:
    """The first difference between an uploaded and a downloaded item, or ``None``.

    ``sent`` is best the item as the vehicle stores it (:func:`gcs_planner.storage.stored`);
    the comparison then allows for what storage cannot say: frames by family (ArduPilot
    reports ``GLOBAL_RELATIVE_ALT`` for an item sent as ``GLOBAL_RELATIVE_ALT_INT``) and only
    for commands with a position; x and y as the wire carries them, and only where they mean
    something (a position, or the numbers of :data:`~gcs_planner.items.RAW_XY_COMMANDS`);
    NaN as MAVLink's "unset" (NaN, or 0 from a vehicle that stores none).  ``skip_position``
    is for ArduPilot's item 0, which the vehicle replaces by its own current home; ``loose``
    names fields not compared and ``rel_tol`` coarser relative tolerances by field (both from
    :class:`~gcs_planner.storage.Stored`).
    """
    if sent.command != got.command:
        return f"command {sent.command} sent, vehicle has {got.command}"
    if skip_position:
        return None
    positional = sent.command in POSITIONAL_COMMANDS
    if positional and _frame_family(sent.frame) != _frame_family(got.frame):
        return f"frame {sent.frame} sent, vehicle has {got.frame}"
    if got.autocontinue != sent.autocontinue:
        return f"autocontinue {sent.autocontinue} sent, vehicle has {got.autocontinue}"
    if positional or sent.command in RAW_XY_COMMANDS:
        for field, name, a, b in zip(("lat_deg", "lon_deg"), ("latitude", "longitude"),
                                     wire_xy(sent), wire_xy(got)):
            if a != b and field not in loose:
                return f"{name} (x/y {a}) sent, vehicle has {b}"
    if "alt_m" not in loose:
        if math.isnan(sent.alt_m):
            if not (math.isnan(got.alt_m) or got.alt_m == 0.0):
                return f"altitude NaN sent, vehicle has {got.alt_m:.3f} m"
        elif abs(_f32(sent.alt_m) - got.alt_m) > tol.alt_m:
            return f"altitude {sent.alt_m:.3f} m sent, vehicle has {got.alt_m:.3f} m"
    for k in (1, 2, 3, 4):
        field = f"param{k}"
        if field in loose:
            continue
        a, b = _f32(getattr(sent, field)), getattr(got, field)
        if math.isnan(a) and (math.isnan(b) or b == 0.0):
            continue
        rel = (rel_tol or {}).get(field, tol.param_rel)
        if math.isnan(b) or abs(a - b) > rel * max(abs(a), 1.0):
            return f"param{k} {a:g} sent, vehicle has {b:g}"
    return None
