"""``gcs-planner upload``: send planned missions to vehicles over MAVLink and verify them.

::

    gcs-planner upload out/ --link uav1=udpout:127.0.0.1:14550 --link uav2=udpout:127.0.0.1:14560
    gcs-planner upload out/uav1.waypoints --link udpin:0.0.0.0:14550 --sysid 1

SOURCE is the ``plan`` output directory (``plan.json`` lists the vehicles with their system
ids; without it every ``<vehicle>.waypoints`` or ``.plan`` there is a vehicle, numbered 1, 2,
... in name order) or one mission file.  ``--link VEHICLE=CONN`` gives a vehicle its own
connection; a bare ``--link CONN`` serves every vehicle without one (several vehicles behind
one MAVProxy or SITL output, told apart by system id).  ``--sysid VEHICLE=N`` or, for one
file, ``--sysid N`` overrides the system id.

The firmware each mission was planned for (``plan.json``'s ``firmware``, else a ``.plan``'s
``firmwareType`` 3 or 12) is checked against the vehicle's HEARTBEAT: a vehicle running the
other firmware fails before anything is sent, unless ``--allow-firmware-mismatch``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import GcsPlannerError, LinkError, MissionFileError

HELP = "upload missions to vehicles over MAVLink 2 and verify them (one line per vehicle)"


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner upload``."""
    parser.add_argument("source", type=Path,
                        help="plan output directory (plan.json, <vehicle>.waypoints) or one "
                             ".waypoints / .plan file")
    parser.add_argument("--link", action="append", default=[], metavar="[VEHICLE=]CONN",
                        required=True,
                        help="pymavlink connection string (udpin:0.0.0.0:14550, "
                             "udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, /dev/ttyUSB0), "
                             "for one vehicle (VEHICLE=CONN) or for all others (repeatable)")
    parser.add_argument("--sysid", action="append", default=[], metavar="[VEHICLE=]N",
                        help="MAVLink system id of a vehicle (default: plan.json's, else 1, "
                             "2, ... in vehicle order)")
    parser.add_argument("--clear", action="store_true",
                        help="clear the vehicle's mission (MISSION_CLEAR_ALL) first")
    parser.add_argument("--no-fence", dest="fence", action="store_false",
                        help="do not upload the geofence (a .plan's, or a plan directory's "
                             "no-fly zones as exclusion fences; default: uploaded with "
                             "mission_type FENCE and verified)")
    parser.add_argument("--no-verify", dest="verify", action="store_false",
                        help="skip downloading the mission back to compare it")
    parser.add_argument("--set-current", action="store_true",
                        help="set the current mission item to 0 after the upload")
    parser.add_argument("--ack-timeout", type=float, default=1.5, metavar="S",
                        help="seconds of silence before a resend (default 1.5, as QGC)")
    parser.add_argument("--retries", type=int, default=5,
                        help="resends in a row before giving up (default 5, as QGC)")
    parser.add_argument("--attempts", type=int, default=2,
                        help="whole uploads tried when the vehicle cancels one (default 2)")
    parser.add_argument("--heartbeat-timeout", type=float, default=10.0, metavar="S",
                        help="seconds to wait for each vehicle's HEARTBEAT (default 10)")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="MAVLink 2 signing secret (32 bytes, raw or 64 hex digits)")
    parser.add_argument("--gcs-sysid", type=int, default=255,
                        help="our own MAVLink system id (default 255)")
    parser.add_argument("--allow-firmware-mismatch", action="store_true",
                        help="upload even to a vehicle whose HEARTBEAT names another firmware "
                             "than the mission was planned for (default: that vehicle fails)")
    parser.add_argument("--json", action="store_true",
                        help="print the results as JSON instead of one line per vehicle")


def _split_named(values: list[str], flag: str) -> tuple[dict[str, str], list[str]]:
    """``NAME=VALUE`` entries by name, and the bare ones."""
    named: dict[str, str] = {}
    bare: list[str] = []
    for v in values:
        name, sep, rest = v.partition("=")
        # "udpout:host:port" has no '='; a name never contains ':' or '/'.
        if sep and name and not any(c in name for c in ":/"):
            if name in named:
                raise GcsPlannerError(f"{flag} {name}= given twice")
            named[name] = rest
        else:
            bare.append(v)
    return named, bare


def _parse_sysid(text: str, where: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 1 <= value <= 255:
        raise GcsPlannerError(f"{where}: system id {text!r} must be an integer in 1..255")
    return value


def _plan_vehicles(directory: Path) -> list[tuple[str, Path, int, str | None]]:
    """Vehicles of a plan output directory: (name, mission file, sysid, planned firmware).

    The firmware is plan.json's; None without one (older plan.json files, no plan.json).
    """
    from ..plan_record import MISSION_SUFFIXES, PLAN_JSON, PlanRecord

    if (directory / PLAN_JSON).is_file():
        record = PlanRecord.read(directory)
        return [(v.name, record.mission_file(v), record.sysid(i), v.firmware)
                for i, v in enumerate(record.vehicles)]
    for suffix in MISSION_SUFFIXES:
        files = sorted(p for p in directory.iterdir() if p.suffix == suffix)
        if files:
            return [(p.stem, p, i + 1, None) for i, p in enumerate(files)]
    raise MissionFileError(f"{directory}: no plan.json, .waypoints or .plan files; run "
                           "'gcs-planner plan MISSION --out DIR' first")


def resolve_jobs(source: Path, links: list[str], sysids: list[str],
                 fence: bool = True) -> tuple[list[Any], list[str]]:
    """The upload jobs for ``source`` and the ``--link`` / ``--sysid`` options.

    Each job carries its file's geofence (a ``.plan``'s, or a ``.waypoints`` file's fence
    items) as FENCE items and its rally points as RALLY items (a fence or rally file carries no
    mission: the vehicle's is left as it is); a plan directory's
    ``<vehicle>.waypoints`` takes the fence of the ``<vehicle>.plan`` beside it (the mission's
    no-fly zones as exclusion polygons), so the autopilot itself refuses to fly into them.
    ``fence=False`` (``--no-fence``) leaves the fence out.

    Returns
    -------
    (jobs, skipped)
        ``UploadJob`` per vehicle with a link, and the vehicles left out: when every
        ``--link`` names a vehicle, only those vehicles are uploaded.

    Raises
    ------
    GcsPlannerError
        A link or sysid naming an unknown vehicle, or more than one bare ``--link``.
    MissionFileError
        A mission file that cannot be read.
    """
    from ..missionfiles import fence_items, rally_items, read_mission_file
    from .upload import UploadJob

    if not source.exists():
        raise MissionFileError(f"{source}: no such file or directory; give the plan output "
                               "directory or a .waypoints / .plan file")
    named_links, bare_links = _split_named(links, "--link")
    named_ids, bare_ids = _split_named(sysids, "--sysid")
    if len(bare_links) > 1:
        raise GcsPlannerError("more than one --link without a vehicle name; write "
                              "--link VEHICLE=CONN for each vehicle")
    if source.is_dir():
        vehicles = _plan_vehicles(source)
        if bare_ids:
            raise GcsPlannerError("--sysid N without a vehicle name needs a single mission "
                                  "file; write --sysid VEHICLE=N")
    else:
        if len(bare_ids) > 1:
            raise GcsPlannerError("more than one --sysid for a single mission file")
        sysid = _parse_sysid(bare_ids[0], "--sysid") if bare_ids else 1
        vehicles = [(source.stem, source, sysid, None)]
    names = {v[0] for v in vehicles}
    for flag, named in (("--link", named_links), ("--sysid", named_ids)):
        unknown = sorted(set(named) - names)
        if unknown:
            raise GcsPlannerError(f"{flag} names unknown vehicle(s) {', '.join(unknown)}; "
                                  f"the vehicles are {', '.join(sorted(names))}")
    jobs, skipped = [], []
    for name, path, sysid, firmware in vehicles:
        link = named_links.get(name) or (bare_links[0] if bare_links else None)
        if link is None:  # every --link names a vehicle, and not this one
            skipped.append(name)
            continue
        if name in named_ids:
            sysid = _parse_sysid(named_ids[name], f"--sysid {name}")
        read = read_mission_file(path)
        for warning in read.warnings:
            print(f"gcs-planner upload: warning: {warning}", file=sys.stderr)
        if firmware is None and read.firmware is not None:
            firmware = read.firmware.value
        zones = read.fence
        sibling = path.with_suffix(".plan")
        if source.is_dir() and zones.empty and path.suffix != ".plan" and sibling.is_file():
            zones = read_mission_file(sibling).fence
        job = UploadJob(name, link, sysid, tuple(read.items) if read.has_mission else (),
                        firmware, fence=tuple(fence_items(zones)) if fence else (),
                        rally=tuple(rally_items(read.rally)))
        if not (job.items or job.fence or job.rally):
            raise MissionFileError(f"{path}: a fence file and --no-fence: nothing to upload")
        jobs.append(job)
    return jobs, skipped


def run(args: argparse.Namespace) -> int:
    """Upload every vehicle concurrently; exit 1 naming the vehicles that failed."""
    from .link import load_signing_key
    from .upload import UploadOptions, upload_all

    key = load_signing_key(args.signing_key) if args.signing_key else None
    options = UploadOptions(
        ack_timeout_s=args.ack_timeout, retries=args.retries, attempts=args.attempts,
        heartbeat_timeout_s=args.heartbeat_timeout, clear_first=args.clear,
        verify=args.verify, set_current=args.set_current, gcs_sysid=args.gcs_sysid,
        signing_key=key, allow_firmware_mismatch=args.allow_firmware_mismatch)
    jobs, skipped = resolve_jobs(args.source, args.link, args.sysid, fence=args.fence)
    if skipped:
        print(f"gcs-planner upload: not uploading {', '.join(skipped)} (no --link for them)",
              file=sys.stderr)
    results = upload_all(jobs, options)
    if args.json:
        print(json.dumps([r.__dict__ for r in results], indent=2))
    else:
        for r in results:
            print(r.line())
    failed = [r.vehicle for r in results if not r.ok]
    if failed:
        raise LinkError(f"upload failed for {', '.join(failed)} "
                        f"({len(failed)} of {len(results)} vehicles)")
    return 0
