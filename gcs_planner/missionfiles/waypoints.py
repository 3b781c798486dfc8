"""The ``QGC WPL 110`` text format of ArduPilot, MAVProxy, Mission Planner and QGroundControl.

A header line ``QGC WPL 110`` then one item per line, 12 tab-separated columns::

    seq  current  frame  command  param1  param2  param3  param4  lat  lon  alt  autocontinue

Item 0 is home.  QGroundControl splits each line on tabs and refuses any line that does not
give exactly 12 fields ("The mission file is corrupted"); pymavlink's ``mavwp`` loader
splits on whitespace.  The writer therefore emits tabs only, no comments, no blank lines
(reference: QGroundControl ``MissionItem::load(QTextStream&)`` and
``MissionController::_loadTextMissionFile``; pymavlink ``mavwp.MAVWPLoader``; ArduPilot
"File Formats" developer page).
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ..atomic import write_text_atomic
from ..errors import MissionFileError
from ..items import (
    AMSL_FRAMES,
    Command,
    Family,
    Frame,
    MissionItem,
    check_items,
    describe_command,
    describe_frame,
    family,
    item_problem,
)
from .layout import LATLON_DECIMALS
from .record import MissionFile, RallyPoint, after_home, fence_from_items, made_home

HEADER = "QGC WPL 110"
#: Larger files are refused unread (10 000 items take about 1 MB as text, 6 MB as a plan).
MAX_FILE_BYTES = 64 * 2**20

# Column index of each MissionItem field, and the name a message shows for it.
_COLUMNS: tuple[tuple[str, str], ...] = (
    ("seq", "seq"), ("current", "current"), ("frame", "frame"), ("command", "command"),
    ("param1", "param1"), ("param2", "param2"), ("param3", "param3"), ("param4", "param4"),
    ("lat_deg", "latitude"), ("lon_deg", "longitude"), ("alt_m", "altitude"),
    ("autocontinue", "autocontinue"),
)
_INT_FIELDS = frozenset({"seq", "current", "frame", "command", "autocontinue"})
_COLUMN_OF = {field: i for i, (field, _) in enumerate(_COLUMNS)}


def _column(field: str) -> str:
    i = _COLUMN_OF[field]
    return f"column {i + 1} ({_COLUMNS[i][1]})"


def _param(value: float) -> str:
    """``%.6f`` as MAVProxy writes it, unless that would lose digits (then the shortest
    exact form), so that any item reads back identically.  NaN (MAVLink's "use the
    default" in param1..4) is written "nan", as MAVProxy does."""
    if math.isnan(value):
        return "nan"
    text = f"{value:.6f}"
    return text if float(text) == value else repr(float(value))


def format_waypoints(items: Sequence[MissionItem], where: str = "mission") -> str:
    """The text of a ``QGC WPL 110`` file holding ``items`` (validated, home first).

    Raises
    ------
    MissionFileError
        If an item breaks :func:`~gcs_planner.items.item_problem`, the sequence
        numbers are not 0..n-1 or there is no home item.
    """
    check_items(items, where)
    lines = [HEADER]
    for it in items:
        lines.append("\t".join((
            str(it.seq), str(it.current), str(it.frame), str(it.command),
            _param(it.param1), _param(it.param2), _param(it.param3), _param(it.param4),
            f"{it.lat_deg:.{LATLON_DECIMALS}f}", f"{it.lon_deg:.{LATLON_DECIMALS}f}",
            _param(it.alt_m), str(it.autocontinue))))
    return "\n".join(lines) + "\n"


def write_waypoints(path: str | os.PathLike[str], items: Sequence[MissionItem]) -> Path:
    """Write ``items`` as a ``QGC WPL 110`` file, atomically.

    Parameters
    ----------
    path : path-like
        Destination (conventionally ``<vehicle>.waypoints``); its directory must exist.
    items : sequence of MissionItem
        Home (seq 0) first, as :func:`~gcs_planner.missionfiles.layout.route_items` makes them.

    Returns
    -------
    Path
        The written file.
    """
    return write_text_atomic(path, format_waypoints(items, str(path)))


def read_text_file(path: str | os.PathLike[str], kind: str) -> tuple[Path, str]:
    """Read a mission file as UTF-8 text, refusing missing, empty and binary files.

    Shared by both readers so that both give the same messages for the same problem.

    Parameters
    ----------
    path : path-like
        The file.
    kind : str
        What it should be (``"QGC WPL 110 .waypoints"``), for the messages.

    Returns
    -------
    (Path, str)
        The path and its text (a UTF-8 byte-order mark removed).

    Raises
    ------
    MissionFileError
        Missing or unreadable, larger than :data:`MAX_FILE_BYTES`, empty, containing NUL
        bytes or not valid UTF-8.
    """
    p = Path(path)
    try:
        if p.is_file() and p.stat().st_size > MAX_FILE_BYTES:
            raise MissionFileError(f"{p}: {p.stat().st_size / 2**20:.0f} MiB is too large for "
                                   f"a {kind} file (limit {MAX_FILE_BYTES // 2**20} MiB)")
        data = p.read_bytes()
    except FileNotFoundError:
        raise MissionFileError(f"{p}: no such file; give the path of a {kind} file") from None
    except IsADirectoryError:
        raise MissionFileError(f"{p}: is a directory, not a {kind} file") from None
    except OSError as exc:
        raise MissionFileError(f"{p}: cannot read: {exc.strerror}") from None
    if not data.strip():
        raise MissionFileError(f"{p}: the file is empty; expected a {kind} file")
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        raise MissionFileError(f"{p}:{line}: binary data (NUL byte at offset {nul}); "
                               f"this is not a {kind} file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise MissionFileError(f"{p}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at "
                               f"offset {exc.start}); this is not a {kind} file") from None
    return p, text.removeprefix("\ufeff")


# ASCII numbers only: Python's int()/float() would also take "1_000" or non-ASCII digits,
# which QGroundControl reads as 0.
_INT = r"[+-]?[0-9]+"
_FLOAT = r"(?:[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?(?:nan|inf))"
_INT_RE = re.compile(_INT)
_FLOAT_RE = re.compile(_FLOAT, re.IGNORECASE)
# A whole well-formed line: one match instead of twelve on the common path.
_LINE_RE = re.compile("\t".join([_INT] * 4 + [_FLOAT] * 7 + [_INT]), re.IGNORECASE)


def _check_fields(fields: list[str], where: str) -> None:
    """Raise for the first field that is not the number its column needs."""
    for (field, _), raw in zip(_COLUMNS, fields):
        is_int = field in _INT_FIELDS
        if not (_INT_RE if is_int else _FLOAT_RE).fullmatch(raw):
            shown = repr(raw) if len(raw) <= 40 else repr(raw[:40]) + "..."
            raise MissionFileError(f"{where}: {_column(field)} is {shown}, expected "
                                   f"{'an integer' if is_int else 'a number'}")


def _param_value(text: str) -> float:
    """A number field; NaN as the one :data:`math.nan` object, so that items read back
    compare equal to those written (NaN != NaN, but equality of dataclass fields and of
    containers takes an identical object as equal)."""
    value = float(text)
    return math.nan if value != value else value


def _item(f: list[str]) -> MissionItem:
    return MissionItem(seq=int(f[0]), current=int(f[1]), frame=int(f[2]), command=int(f[3]),
                       param1=_param_value(f[4]), param2=_param_value(f[5]),
                       param3=_param_value(f[6]), param4=_param_value(f[7]),
                       lat_deg=_param_value(f[8]), lon_deg=_param_value(f[9]),
                       alt_m=_param_value(f[10]),
                       autocontinue=int(f[11]))


def read_waypoints(path: str | os.PathLike[str]) -> MissionFile:
    """Read a ``QGC WPL 110`` (or QGroundControl's older ``QGC WPL 120``) file.

    Accepts what the tools that write these files load again, with a warning for each
    oddity: ``#`` comment lines and blank lines (ArduPilot's autotest missions; MAVProxy skips
    them, QGroundControl refuses comments), CRLF line ends, no final newline, fields separated
    by spaces (MAVProxy splits on whitespace; QGroundControl needs tabs), sequence numbers that
    are not 0..n-1 (MAVProxy and QGroundControl renumber in file order), a file without a home
    row (seq 0 a NAV_TAKEOFF or any command but a waypoint: the PX4 / MAVSDK convention; and
    every ``QGC WPL 120`` file), a header-only file (an empty mission), Mission Planner's home
    with command 0, any command and frame that MAVLink can carry.  Fence items
    (NAV_FENCE_* 5000-5004, as MAVProxy saves a fence) and rally points (5100) become the
    file's :attr:`~MissionFile.fence` and :attr:`~MissionFile.rally`.

    Returns
    -------
    MissionFile
        Home (seq 0) first; a home made at the first position when the file has none.

    Raises
    ------
    MissionFileError
        One line, ``file:line: what is wrong``, for a missing, empty or binary file, a wrong
        header, a line without 12 fields, a non-numeric or infinite value, latitude/longitude
        out of range on a positional item, a frame or command that MAVLink cannot carry, or a
        DO_JUMP whose target is ambiguous (repeated sequence numbers).
    """
    p, text = read_text_file(path, "QGC WPL 110 .waypoints")
    lines = text.split("\n")  # not splitlines(): form feeds etc. are not line breaks here
    warnings: list[str] = []
    # PX4's integration-test missions put a comment above the header (their own loader skips
    # it; QGroundControl and MAVProxy do not).
    start = next((i for i, line in enumerate(lines)
                  if line.strip() and not line.lstrip().startswith("#")), 0)
    header = lines[start].rstrip("\r")
    version = header.strip()
    if version not in (HEADER, "QGC WPL 120"):
        shown = header if len(header) <= 40 else header[:40] + "..."
        raise MissionFileError(f"{p}:{start + 1}: wrong header {shown!r}; a .waypoints file "
                               f"starts with {HEADER!r} (convert other formats in "
                               "QGroundControl or Mission Planner)")
    if start:
        warnings.append(f"{p}: {start} comment or blank line(s) before the header "
                        "(QGroundControl and MAVProxy refuse such a file)")
    if version != header:
        warnings.append(f"{p}:{start + 1}: spaces around the header (QGroundControl refuses it)")
    rows: list[tuple[int, MissionItem]] = []   # (line number, item as the file gives it)
    comments = spaced = 0
    for lineno, line in enumerate(lines[start + 1:], start=start + 2):
        line = line.rstrip("\r")
        if not line.strip():
            continue
        where = f"{p}:{lineno}"
        if line.lstrip().startswith("#"):
            comments += 1
            continue
        fields = line.split("\t")  # exactly as QGroundControl splits
        if len(fields) != len(_COLUMNS) and len(line.split()) == len(_COLUMNS):
            fields = line.split()  # as MAVProxy (pymavlink mavwp) splits
            line = "\t".join(fields)
            spaced += 1
        if len(fields) != len(_COLUMNS):
            raise MissionFileError(f"{where}: {len(fields)} tab-separated fields, expected "
                                   f"{len(_COLUMNS)} (seq current frame command param1-4 lat "
                                   "lon alt autocontinue); the line is truncated or malformed")
        if not _LINE_RE.fullmatch(line):
            fields = [raw.strip() for raw in fields]  # spaces around a field are harmless
            _check_fields(fields, where)
        item = _item(fields)
        problem = item_problem(item)
        if problem is not None:
            raise MissionFileError(f"{where}: {_column(problem[0])}: {problem[1]}")
        rows.append((lineno, item))
    if comments:
        warnings.append(f"{p}: {comments} comment line(s) skipped (QGroundControl refuses "
                        "comments in QGC WPL 110 files)")
    if spaced:
        warnings.append(f"{p}: {spaced} line(s) not of 12 tab-separated fields but of 12 "
                        "separated by whitespace (MAVProxy reads them, QGroundControl refuses "
                        "them)")
    return _mission_file(p, version, rows, warnings)


def _mission_file(p: Path, version: str, rows: list[tuple[int, MissionItem]],
                  warnings: list[str]) -> MissionFile:
    """Home, renumbering, DO_JUMP targets, fence and rally items of the rows of a file."""
    seqs = [it.seq for _, it in rows]
    if seqs != list(range(len(rows))) and rows:
        lineno, it = next((r for i, r in enumerate(rows) if r[1].seq != i), rows[0])
        warnings.append(f"{p}:{lineno}: sequence number {it.seq} where {seqs.index(it.seq)} "
                        "was expected: items renumbered in file order (as MAVProxy and "
                        "QGroundControl do)")
    first = rows[0][1] if rows else None
    home_in_file = (version == HEADER and first is not None
                    and first.command in (0, Command.NAV_WAYPOINT))
    kinds = [family(it.command) for _, it in rows]
    fence_or_rally = bool(rows) and all(k in (Family.FENCE, Family.RALLY) for k in kinds)
    if not rows:
        warnings.append(f"{p}: no items after the header: an empty mission")
    elif fence_or_rally:
        warnings.append(f"{p}: only fence and rally items: a fence or rally file, no mission")
    elif not home_in_file:
        why = ("QGC WPL 120 files have none" if version != HEADER else
               f"seq 0 is {describe_command(first.command)}, the PX4 / MAVSDK convention")
        warnings.append(f"{p}:{rows[0][0]}: no home row ({why}): home taken at the first "
                        "position, on the ground where the vehicle arms")
    # DO_JUMP targets name sequence numbers as the file writes them.
    by_seq: dict[int, int] = {}
    repeated = {s for s, n in Counter(seqs).items() if n > 1}
    for i, s in enumerate(seqs):
        by_seq.setdefault(s, i)
    for lineno, it in rows:
        if it.command == Command.DO_JUMP and int(it.param1) in repeated:
            raise MissionFileError(f"{p}:{lineno}: DO_JUMP to seq {it.param1:g}, which "
                                   "several items have: renumber the file")
    body = [it for _, it in rows]
    offset = 1 if home_in_file else 0
    if home_in_file and body[0].latlon_unset:
        # Mission Planner and ArduPilot's autotest write home as 0, 0 when the vehicle is to
        # set its own: it is no position to fly from.
        warnings.append(f"{p}:{rows[0][0]}: home row at latitude/longitude 0, 0 (the vehicle "
                        "sets its own home): home taken at the first position, on the ground")
        home_in_file = False
    home = body[0] if home_in_file else made_home(body[offset:])
    if home_in_file and home.command == 0:
        home = replace(home, command=Command.NAV_WAYPOINT)  # Mission Planner's home
    if home_in_file and home.frame not in AMSL_FRAMES:
        # QGroundControl takes the home row's altitude as AMSL whatever its frame says.
        warnings.append(f"{p}:{rows[0][0]}: home row in frame {describe_frame(home.frame)}: "
                        "its altitude read as AMSL, as QGroundControl does")
        home = replace(home, frame=Frame.GLOBAL)
    rest = body[offset:]
    targets = {s: i - offset for s, i in by_seq.items() if i >= offset}
    kinds = kinds[offset:]
    mission = [it for it, k in zip(rest, kinds) if k not in (Family.FENCE, Family.RALLY)]
    fence_rows = [it for it, k in zip(rest, kinds) if k is Family.FENCE]
    rally = tuple(RallyPoint(it.lat_deg, it.lon_deg, it.alt_m)
                  for it, k in zip(rest, kinds) if k is Family.RALLY)
    if len(mission) != len(rest):
        kept = [i for i, k in enumerate(kinds) if k not in (Family.FENCE, Family.RALLY)]
        position = {old: new for new, old in enumerate(kept)}
        targets = {s: position[i] for s, i in targets.items() if i in position}
        warnings.append(f"{p}: {len(fence_rows)} fence and {len(rally)} rally item(s) read as "
                        "the file's geofence and rally points (mission types FENCE and RALLY)")
    fence, problems = fence_from_items(fence_rows)
    warnings += [f"{p}: {w}" for w in problems]
    return MissionFile(p, version, after_home(home, mission, targets), home_in_file,
                       fence=fence, rally=rally, warnings=tuple(warnings),
                       has_mission=not fence_or_rally)
