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
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ..atomic import write_text_atomic
from ..errors import MissionFileError
from ..items import Command, MissionItem, check_items, home_problem, item_problem
from .layout import LATLON_DECIMALS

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
    """A param1-4 field; NaN as the one :data:`math.nan` object, so that items read back
    compare equal to those written (NaN != NaN, but equality of dataclass fields and of
    containers takes an identical object as equal)."""
    value = float(text)
    return math.nan if math.isnan(value) else value


def _item(f: list[str]) -> MissionItem:
    return MissionItem(seq=int(f[0]), current=int(f[1]), frame=int(f[2]), command=int(f[3]),
                       param1=_param_value(f[4]), param2=_param_value(f[5]),
                       param3=_param_value(f[6]), param4=_param_value(f[7]),
                       lat_deg=float(f[8]), lon_deg=float(f[9]), alt_m=float(f[10]),
                       autocontinue=int(f[11]))


def read_waypoints(path: str | os.PathLike[str]) -> list[MissionItem]:
    """Parse a ``QGC WPL 110`` file strictly.

    Blank lines are skipped (MAVProxy does the same); everything else must be an item
    QGroundControl would load and the planner's checker can fly.

    Parameters
    ----------
    path : path-like
        The ``.waypoints`` file.

    Returns
    -------
    list of MissionItem
        Home (seq 0) first.  Mission Planner's home with command 0 is read as
        NAV_WAYPOINT, as pymavlink does.

    Raises
    ------
    MissionFileError
        One line, ``file:line: what is wrong``, for a missing, empty or binary file, a wrong
        header, a line without 12 tab-separated fields, a non-numeric, NaN or infinite
        value, latitude/longitude out of range, an unknown frame, an unsupported command,
        sequence numbers other than 0..n-1, or no home item.
    """
    p, text = read_text_file(path, "QGC WPL 110 .waypoints")
    lines = text.split("\n")  # not splitlines(): form feeds etc. are not line breaks here
    header = lines[0].rstrip("\r")
    if header != HEADER:
        shown = header if len(header) <= 40 else header[:40] + "..."
        raise MissionFileError(f"{p}:1: wrong header {shown!r}; a .waypoints file starts "
                               f"with {HEADER!r} (convert other formats in QGroundControl "
                               "or Mission Planner)")
    items: list[MissionItem] = []
    home_line = 0
    for lineno, line in enumerate(lines[1:], start=2):
        line = line.rstrip("\r")
        if not line.strip():
            continue
        where = f"{p}:{lineno}"
        if line.lstrip().startswith("#"):
            raise MissionFileError(f"{where}: comment line; QGroundControl rejects comments "
                                   "in QGC WPL 110 files, remove it")
        fields = line.split("\t")  # exactly as QGroundControl splits
        if len(fields) != len(_COLUMNS):
            if " " in line and len(line.split()) == len(_COLUMNS):
                raise MissionFileError(f"{where}: fields are separated by spaces; QGC WPL 110 "
                                       "needs tabs (QGroundControl rejects the line)")
            raise MissionFileError(f"{where}: {len(fields)} tab-separated fields, expected "
                                   f"{len(_COLUMNS)} (seq current frame command param1-4 lat "
                                   "lon alt autocontinue); the line is truncated or malformed")
        if not _LINE_RE.fullmatch(line):
            fields = [raw.strip() for raw in fields]  # spaces around a field are harmless
            _check_fields(fields, where)
        item = _item(fields)
        if item.seq != len(items):
            raise MissionFileError(f"{where}: sequence number {item.seq}, expected "
                                   f"{len(items)}; items must be numbered 0..n-1 in order")
        if item.seq == 0 and item.command == 0:
            item = replace(item, command=Command.NAV_WAYPOINT)  # Mission Planner's home
        problem = item_problem(item)
        if problem is not None:
            raise MissionFileError(f"{where}: {_column(problem[0])}: {problem[1]}")
        items.append(item)
        home_line = home_line or lineno
    problem = home_problem(items)
    if problem is not None:
        raise MissionFileError(f"{p}:{home_line}: {problem}" if items else f"{p}: {problem}")
    return items
