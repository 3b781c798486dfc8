"""``gcs-planner fake-autopilot``: a simulated vehicle that stores uploaded missions and flies them.

::

    gcs-planner fake-autopilot --listen udpin:127.0.0.1:14550 --sysid 1 [--loss 0.2] [--capacity 700]
    gcs-planner fake-autopilot --listen udpin:127.0.0.1:14551 --sysid 2 --speedup 50 \
        --dem dem/jacksboro.tif --home 36.635,-84.205 --lost-at 900

It speaks the MAVLink 2 mission protocol the way ArduPilot does (``--firmware px4`` for
PX4), so ``gcs-planner upload``, MAVSDK, MAVProxy or QGroundControl can upload to it, and it
flies what it holds once armed and started (GUIDED, arm, MAV_CMD_MISSION_START, as
QGroundControl's "Start Mission" does).  Each completed upload is logged on stderr and, with
``--save FILE``, written as a .waypoints file; so are arming, mode changes, take-off,
landing and the faults.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..errors import GcsPlannerError
from ..items import FAILSAFE_ACTIONS, Firmware

HELP = ("run a fake MAVLink autopilot that stores uploaded missions and flies them "
        "(ArduPilot or PX4 style)")


def _home(text: str) -> tuple[float, float, float | None]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) not in (2, 3):
        raise argparse.ArgumentTypeError(f"{text!r}: write LAT,LON[,ALT_AMSL_M]")
    lat, lon = values[:2]
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r}: latitude or longitude out of range")
    return lat, lon, values[2] if len(values) == 3 else None


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner fake-autopilot``."""
    parser.add_argument("--listen", default="udpin:127.0.0.1:14550", metavar="CONN",
                        help="pymavlink connection string (default udpin:127.0.0.1:14550; "
                             "udpout:HOST:PORT to send to a ground station first)")
    parser.add_argument("--sysid", type=int, default=1, help="system id (default 1)")
    parser.add_argument("--compid", type=int, default=1, help="component id (default 1)")
    parser.add_argument("--firmware", choices=Firmware.names(), default="ardupilot",
                        help="whose mission behaviour to copy (default ardupilot)")
    parser.add_argument("--type", dest="mav_type", type=int, default=2, metavar="MAV_TYPE",
                        help="MAV_TYPE in the heartbeat (2 quadrotor, 1 fixed wing; default 2)")
    parser.add_argument("--home", type=_home, default=(33.2185, -98.1580, 320.0),
                        metavar="LAT,LON[,ALT]",
                        help="where the vehicle stands; ALT (AMSL, m) defaults to the DEM's "
                             "ground there (needs --dem)")
    parser.add_argument("--out", action="append", default=[], metavar="CONN",
                        help="one more link served at once, e.g. udpout:127.0.0.1:14551 to "
                             "a ground station listening there (repeatable; as SITL --out)")
    parser.add_argument("--capacity", type=int, default=1000,
                        help="most mission items stored, home included (default 1000)")
    parser.add_argument("--loss", type=float, default=0.0,
                        help="drop each datagram with this probability, each way (0..1)")
    parser.add_argument("--duplicate", type=float, default=0.0,
                        help="deliver a datagram twice with this probability")
    parser.add_argument("--reorder", type=float, default=0.0,
                        help="hold a datagram back 5-40 ms with this probability")
    parser.add_argument("--delay", type=float, default=0.0, metavar="S",
                        help="one-way latency added to every datagram")
    parser.add_argument("--never-answer", action="store_true",
                        help="send telemetry but never answer mission or command messages")
    parser.add_argument("--seed", type=int, default=0, help="fault generator seed")
    parser.add_argument("--signing-key", type=Path, metavar="FILE",
                        help="require MAVLink 2 signing with this 32-byte secret")
    parser.add_argument("--save", type=Path, metavar="FILE",
                        help="write each received mission to FILE (.waypoints)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after S seconds (default: run until Ctrl-C)")
    fly = parser.add_argument_group("flight (vehicle clock: --speedup times the wall clock; "
                                    "fault times are seconds of flight after take-off)")
    fly.add_argument("--speedup", type=float, default=1.0, metavar="X",
                     help="run the flight and battery X times faster than real time "
                          "(telemetry stamps that clock; the link keeps real time)")
    fly.add_argument("--dem", type=Path, metavar="DEM",
                     help="fly terrain-frame items over this DEM (default: level ground)")
    fly.add_argument("--speed", type=float, default=12.0, metavar="MPS",
                     help="cruise speed until the mission's DO_CHANGE_SPEED (default 12)")
    fly.add_argument("--climb-rate", type=float, default=3.0, metavar="MPS",
                     help="climb and descent rate (default 3)")
    fly.add_argument("--endurance", type=float, default=3600.0, metavar="S",
                     help="flight time from a full to an empty battery (default 3600)")
    fly.add_argument("--battery-low", type=float, default=15.0, metavar="PCT",
                     help="charge at which the low-battery failsafe acts (default 15)")
    fly.add_argument("--battery-failsafe", choices=FAILSAFE_ACTIONS, default="rtl",
                     help="what it does then (ArduPilot BATT_FS_LOW_ACT; default rtl)")
    fly.add_argument("--auto-options", type=int, default=0, metavar="BITS",
                     help="ArduCopter AUTO_OPTIONS: 1 allow arming in AUTO, 2 take off in AUTO "
                          "without raising the throttle (default 0, as ArduPilot)")
    fly.add_argument("--lost-at", type=float, metavar="S",
                     help="fault: the radio goes silent both ways after S s of flight")
    fly.add_argument("--battery-fail-at", type=float, metavar="S",
                     help="fault: the battery loses half its charge and drains 3x faster")
    fly.add_argument("--gps-drift", type=float, default=0.0, metavar="MPS",
                     help="fault: the reported position drifts off at this speed")
    fly.add_argument("--gps-drift-at", type=float, default=0.0, metavar="S",
                     help="when the GPS drift starts (default at take-off)")


def _flight_options(args: argparse.Namespace) -> tuple[tuple[float, float, float], object]:
    """(home, FlightOptions) from the command line; the DEM is read here."""
    from .fake_flight import Battery, FlightFaults, FlightOptions

    lat, lon, alt = args.home
    terrain = None
    if args.dem is not None:
        import numpy as np

        from ..terrain import load_terrain

        terrain = load_terrain(args.dem)
        if alt is None:
            x, y = terrain.to_xy(np.array([lat]), np.array([lon]))
            ground = float(terrain.height(x, y)[0])
            if not np.isfinite(ground):
                raise GcsPlannerError(f"--home {lat},{lon}: outside {args.dem} or on nodata; "
                                      f"it covers {terrain.describe_extent()}")
            alt = ground
    if alt is None:
        raise GcsPlannerError("--home LAT,LON without an altitude needs --dem (the ground "
                              "height there); or write LAT,LON,ALT_AMSL_M")
    options = FlightOptions(
        speedup=args.speedup, terrain=terrain, speed_mps=args.speed,
        climb_rate_mps=args.climb_rate, auto_options=args.auto_options,
        battery=Battery(endurance_s=args.endurance, low_pct=args.battery_low,
                        failsafe=args.battery_failsafe),
        faults=FlightFaults(lost_at_s=args.lost_at, battery_fail_at_s=args.battery_fail_at,
                            gps_drift_mps=args.gps_drift, gps_drift_at_s=args.gps_drift_at,
                            seed=args.seed))
    return (lat, lon, alt), options


def _log(text: str) -> None:
    print(f"fake-autopilot: {text}", file=sys.stderr, flush=True)


def _changes(before: dict | None, now: dict) -> list[str]:
    """What a log line should say about the flight since the last look."""
    if before is None:
        return []
    out = []
    if now["mode"] != before["mode"]:
        out.append(f"mode {now['mode']}")
    if now["armed"] != before["armed"]:
        out.append("armed" if now["armed"] else "disarmed")
    if now["airborne"] != before["airborne"]:
        out.append("took off" if now["airborne"] else
                   "crashed" if now["crashed"] else "landed")
    if now["lost"] and not before["lost"]:
        out.append(f"fault: radio silent after {now['flight_s']:.0f} s of flight (it flies on)")
    if now["current"] != before["current"] and now["airborne"]:
        out.append(f"item {now['current']}")
    if now["mission_complete"] and not before["mission_complete"]:
        out.append("mission complete")
    return out


def run(args: argparse.Namespace) -> int:
    """Run the vehicle until Ctrl-C or ``--duration``."""
    from .fake_autopilot import FakeAutopilot, Faults
    from .link import load_signing_key

    if args.duration is not None and args.duration <= 0:
        raise GcsPlannerError("--duration must be a positive number of seconds")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    faults = Faults(loss=args.loss, duplicate=args.duplicate, reorder=args.reorder,
                    delay_s=args.delay, never_answer=args.never_answer, seed=args.seed)
    home, flight = _flight_options(args)
    vehicle = FakeAutopilot(args.listen, sysid=args.sysid, compid=args.compid,
                            firmware=args.firmware, mav_type=args.mav_type, home=home,
                            capacity=args.capacity, faults=faults, signing_key=key,
                            flight=flight, outputs=args.out)
    where = f" (port {vehicle.port})" if vehicle.port is not None else ""
    outs = "".join(f", out {o}" for o in args.out)
    _log(f"sysid {args.sysid} ({args.firmware}) on {args.listen}{where}{outs}, capacity "
         f"{args.capacity}" + (", signed" if key else "")
         + (f", x{args.speedup:g}" if args.speedup != 1 else ""))
    end = None if args.duration is None else time.monotonic() + args.duration
    done = 0
    last = None
    with vehicle:
        while end is None or time.monotonic() < end:
            time.sleep(0.1)
            if vehicle.uploads_completed != done:
                done = vehicle.uploads_completed
                items = vehicle.mission
                _log(f"mission received ({len(items)} items, upload {done})")
                if args.save is not None:
                    vehicle.write_waypoints(args.save)
            state = vehicle.state()
            for change in _changes(last, state):
                _log(f"{change} (t {state['sim_s']:.0f} s, battery {state['battery_pct']:.0f} %)")
            last = state
    print(f"fake-autopilot: {done} uploads received, {len(vehicle.mission)} items stored",
          flush=True)
    return 0
