"""A plan directory as the operations layer reads it.

``gcs-planner plan`` and ``gcs-planner replan`` write a directory with ``plan.json`` and one
mission file per vehicle.  For operations it is also:

* the **tasks** it plans for: the mission file's, or for a re-plan the list its
  ``replan.json`` keeps (every task of the lineage: added tasks in, cancelled ones out,
  visited ones too; ``plan.json``'s own ``tasks`` are those the re-plan still visits);
* for each vehicle, the **task at each waypoint** (the stitcher puts every task exactly at
  a waypoint; matched here on position, in the route's order);
* for a re-plan, where it **picks each vehicle up** (``resume``, as the checker flies it)
  and the item it sets current after the upload;
* what a re-plan did (``replan.json``, :data:`REPLAN_JSON`: vehicles dropped and why, tasks
  added, cancelled, visited and remaining, where each state came from, endurance left);
* its **lineage**: a re-plan's ``parent``, the children a re-plan made of it (sibling
  directories whose ``plan.json`` names it), ``upload.json`` (what a ``replan --upload`` has
  put on which vehicle), and the ``progress.json`` that ``monitor`` keeps.

``plan.json`` is read through :class:`gcs_planner.plan_record.PlanRecord` (the one reader of
its keys); the three files above are this layer's own.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import MissionFileError
from ..items import MissionItem
from ..mission import Mission, Task, load_mission
from ..plan_record import PLAN_JSON, PlanRecord
from ..flight import Resume

__all__ = ["PLAN_JSON", "PROGRESS_JSON", "REPLAN_JSON", "UPLOAD_JSON", "PlanDir", "PlanVehicle",
           "PROGRESS_FORMAT", "PROGRESS_VERSION", "child_plans", "find_progress",
           "load_plan_dir", "read_json", "read_progress", "task_items"]

PROGRESS_JSON = "progress.json"
PROGRESS_FORMAT = "gcs-planner-progress"
PROGRESS_VERSION = 1
REPLAN_JSON = "replan.json"
UPLOAD_JSON = "upload.json"
#: A waypoint visits a task at this distance or less, in 1e-7 degrees (the wire's unit):
#: files keep 1e-8, so a task's waypoint matches exactly; 2 units is ~2 cm.
_SAME_POSITION_E7 = 2


@dataclass
class PlanVehicle:
    """One vehicle of a plan directory.

    Attributes
    ----------
    name, sysid, firmware
        As ``plan.json`` gives them (sysid: the mission's, else index + 1).
    path : Path
        Its mission file.
    items : list of MissionItem
        The mission, home first.
    tasks : tuple of str
        The tasks it visits, in order.
    task_at : dict of int to str
        Mission item seq -> the task visited there.
    resume : Resume, optional
        A re-plan's: where the vehicle was picked up (the checker flies it from there).
    set_current : int, optional
        A re-plan's: the item made current after the upload (file numbering, home at 0).
    changed : bool
        A re-plan's: its mission differs from the parent's (only those are uploaded).
    """

    name: str
    sysid: int
    firmware: str
    path: Path
    items: list[MissionItem]
    tasks: tuple[str, ...]
    task_at: dict[int, str]
    resume: Resume | None = None
    set_current: int | None = None
    changed: bool = True


@dataclass
class PlanDir:
    """A plan directory: ``plan.json``, its mission, its vehicles, its place in the lineage.

    Attributes
    ----------
    path : Path
        The directory, resolved.
    record : PlanRecord
        Its ``plan.json``.
    replan : dict, optional
        A re-plan's ``replan.json`` (what it did), None for a plan.
    mission : Mission
        The mission file it was planned from.
    tasks : tuple of Task
        The tasks it plans for (a re-plan's own list, else the mission's).
    vehicles : list of PlanVehicle
    parent : Path, optional
        The plan a re-plan was made from.
    """

    path: Path
    record: PlanRecord
    replan: dict[str, Any] | None
    mission: Mission
    tasks: tuple[Task, ...]
    vehicles: list[PlanVehicle]
    parent: Path | None = None
    _by_name: dict[str, PlanVehicle] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._by_name = {v.name: v for v in self.vehicles}

    def vehicle(self, name: str) -> PlanVehicle | None:
        """The vehicle called ``name``, or None."""
        return self._by_name.get(name)

    def ancestors(self) -> list[Path]:
        """This directory, then its parent, grandparent, ... (as far as they exist)."""
        out, path = [self.path], self.parent
        while path is not None and path not in out and (path / PLAN_JSON).is_file():
            out.append(path)
            path = _parent_of(path)
        return out

    def uploaded(self) -> dict[str, dict[str, Any]]:
        """``upload.json`` of a ``replan --upload``: vehicle -> its result (ok, items, ...)."""
        doc = read_json(self.path / UPLOAD_JSON, missing_ok=True)
        vehicles = doc.get("vehicles") if isinstance(doc, dict) else None
        if not isinstance(vehicles, list):
            return {}
        return {v["vehicle"]: v for v in vehicles if isinstance(v, dict) and "vehicle" in v}

    @property
    def uploaded_at(self) -> float | None:
        """Unix time of the ``replan --upload`` (``upload.json``), None if none."""
        doc = read_json(self.path / UPLOAD_JSON, missing_ok=True)
        t = doc.get("time_unix") if isinstance(doc, dict) else None
        return float(t) if isinstance(t, (int, float)) else None


def read_json(path: Path, *, missing_ok: bool = False) -> Any:
    """A JSON file, or None when missing and ``missing_ok``.

    Raises
    ------
    MissionFileError
        Missing (unless ``missing_ok``), unreadable or not JSON, naming the file.
    """
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        if missing_ok:
            return None
        raise MissionFileError(f"{path}: not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MissionFileError(f"{path}: cannot read it as JSON ({exc})") from None


def task_items(items: list[MissionItem], tasks: list[Task]) -> dict[int, str]:
    """Mission item seq -> task, for the waypoints at the tasks' positions, in route order.

    ``tasks`` in the order the route visits them; each is matched to the first positional
    item after the previous task's whose position is the task's (to 1e-7 degrees).
    """
    out: dict[int, str] = {}
    start = 1
    for task in tasks:
        lat, lon = round(task.lat_deg * 1e7), round(task.lon_deg * 1e7)
        for it in items[start:]:
            if (abs(round(it.lat_deg * 1e7) - lat) <= _SAME_POSITION_E7
                    and abs(round(it.lon_deg * 1e7) - lon) <= _SAME_POSITION_E7):
                out[it.seq] = task.name
                start = it.seq + 1
                break
    return out


def _parent_of(directory: Path) -> Path | None:
    """The plan a re-plan's ``plan.json`` names as parent (None: none, or unreadable)."""
    try:
        record = PlanRecord.read(directory)
    except MissionFileError:
        return None
    return None if record.parent is None else record.path(record.parent).resolve()


def _tasks_of(replan: dict[str, Any] | None, record: PlanRecord, mission: Mission,
              where: Path) -> tuple[Task, ...]:
    """The lineage's tasks (``replan.json``'s ``tasks``), else plan.json's, else the
    mission's."""
    listed = replan.get("tasks") if isinstance(replan, dict) else None
    if listed is None:
        if record.tasks is not None:
            return tuple(Task(t.name, t.lat, t.lon) for t in record.tasks)
        return mission.tasks
    out = []
    for i, t in enumerate(listed if isinstance(listed, list) else [None]):
        try:
            task = Task(str(t["name"]), float(t["lat"]), float(t["lon"]))
        except (KeyError, TypeError, ValueError):
            raise MissionFileError(f"{where}: tasks[{i}] needs name, lat and lon; "
                                   "re-run gcs-planner replan") from None
        if not (math.isfinite(task.lat_deg) and math.isfinite(task.lon_deg)):
            raise MissionFileError(f"{where}: tasks[{i}] has no finite position; "
                                   "re-run gcs-planner replan")
        out.append(task)
    return tuple(out)


def load_plan_dir(path: str | Path) -> PlanDir:
    """Read a plan directory (``plan`` or ``replan`` output).

    Raises
    ------
    MissionFileError
        No ``plan.json``, a malformed one, a missing or unreadable mission file (naming the
        file and the field, and saying to re-run ``plan``).
    MissionError
        The mission file it names cannot be read.
    """
    from ..missionfiles import read_mission_file

    directory = Path(path)
    if not (directory / PLAN_JSON).is_file():
        raise MissionFileError(f"{directory}: no {PLAN_JSON}; give a directory written by "
                               "'gcs-planner plan' or 'gcs-planner replan'")
    record = PlanRecord.read(directory)
    if record.mission_path is None:
        raise MissionFileError(f"{record.source}: no 'mission' file named; re-run "
                               "gcs-planner plan")
    mission = load_mission(record.mission_path)
    replan = read_json(directory / REPLAN_JSON, missing_ok=True)
    if replan is not None and not isinstance(replan, dict):
        raise MissionFileError(f"{directory / REPLAN_JSON}: not a JSON object; re-run "
                               "gcs-planner replan")
    tasks = _tasks_of(replan, record, mission, directory / REPLAN_JSON)
    by_name = {t.name: t for t in tasks}
    vehicles = []
    for i, entry in enumerate(record.vehicles):
        file = record.mission_file(entry)
        items = read_mission_file(file).items
        route = [by_name[t] for t in entry.tasks or () if t in by_name]
        vehicles.append(PlanVehicle(
            name=entry.name, sysid=record.sysid(i), firmware=entry.firmware or "ardupilot",
            path=file, items=items, tasks=tuple(t.name for t in route),
            task_at=task_items(items, route), resume=entry.resume,
            set_current=entry.set_current,
            changed=True if entry.changed is None else entry.changed))
    return PlanDir(path=directory.resolve(), record=record, replan=replan, mission=mission,
                   tasks=tasks, vehicles=vehicles,
                   parent=None if record.parent is None
                   else record.path(record.parent).resolve())


def find_progress(plan: PlanDir) -> Path | None:
    """The ``progress.json`` of this plan or of the nearest ancestor that has one.

    ``monitor`` keeps it in the directory it was started on; a re-plan of a re-plan finds
    it up the lineage.
    """
    for directory in plan.ancestors():
        candidate = directory / PROGRESS_JSON
        if candidate.is_file():
            return candidate
    return None


def _is_number(value: Any) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def read_progress(path: Path) -> list[dict[str, Any]]:
    """The vehicle entries of a ``progress.json`` written by ``monitor``, checked: the
    format and version, each entry's name, and the type of every value a re-plan uses.

    Raises
    ------
    MissionFileError
        Not JSON, not a progress file, a newer version, or an entry of the wrong shape,
        naming the file, the vehicle and the key.
    """
    doc = read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != PROGRESS_FORMAT:
        raise MissionFileError(f"{path}: not a progress file (its 'format' is not "
                               f"{PROGRESS_FORMAT!r}); give the progress.json that "
                               "gcs-planner monitor writes")
    version = doc.get("version")
    if not isinstance(version, int) or isinstance(version, bool) \
            or not 1 <= version <= PROGRESS_VERSION:
        raise MissionFileError(f"{path}: progress version {version!r}; this gcs-planner reads "
                               f"version {PROGRESS_VERSION}: upgrade gcs-planner or let this "
                               "one's monitor write it")
    vehicles = doc.get("vehicles")
    if not isinstance(vehicles, list):
        raise MissionFileError(f"{path}: 'vehicles' must be a list")
    for i, entry in enumerate(vehicles):
        if not isinstance(entry, dict) or not isinstance(entry.get("name"), str) \
                or not entry["name"]:
            raise MissionFileError(f"{path}: vehicles[{i}] needs a 'name'")
        where = f"{path}: vehicle {entry['name']}"
        pos = entry.get("position")
        if pos is not None and not (
                isinstance(pos, dict) and _is_number(pos.get("lat_deg"))
                and _is_number(pos.get("lon_deg"))
                and (pos.get("alt_amsl_m") is None or _is_number(pos["alt_amsl_m"]))):
            raise MissionFileError(f"{where}: 'position' must be null or lat_deg, lon_deg "
                                   "(and alt_amsl_m) numbers")
        for key in ("current", "items_on_vehicle", "battery_pct", "clock_rate"):
            if entry.get(key) is not None and not _is_number(entry[key]):
                raise MissionFileError(f"{where}: {key!r} must be a number or null, "
                                       f"not {entry[key]!r}")
        for key in ("airborne", "armed"):
            if entry.get(key) is not None and not isinstance(entry[key], bool):
                raise MissionFileError(f"{where}: {key!r} must be true or false")
        for key in ("state", "mode", "plan", "last_heard_utc"):
            if entry.get(key) is not None and not isinstance(entry[key], str):
                raise MissionFileError(f"{where}: {key!r} must be text or null")
        visited = entry.get("visited", [])
        if not isinstance(visited, list) or not all(
                isinstance(v, dict) and isinstance(v.get("task"), str) for v in visited):
            raise MissionFileError(f"{where}: 'visited' must be a list of {{task: NAME, ...}}")
    return vehicles


def child_plans(path: Path) -> list[Path]:
    """Re-plans made of ``path``: sibling directories whose ``plan.json`` names it as
    parent, oldest first."""
    path = path.resolve()
    out = []
    try:
        siblings = [p for p in path.parent.iterdir() if p.is_dir() and p != path]
    except OSError:
        return []
    for sib in siblings:
        index = sib / PLAN_JSON
        if index.is_file() and _parent_of(sib) == path:
            out.append((index.stat().st_mtime, sib.resolve()))
    return [p for _, p in sorted(out)]
