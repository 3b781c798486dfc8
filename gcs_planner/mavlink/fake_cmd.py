"""``gcs-planner fake-autopilot``: a simulated vehicle that stores uploaded missions.

::

    gcs-planner fake-autopilot --listen udpin:127.0.0.1:14550 --sysid 1 [--loss 0.2] [--capacity 700]

It speaks the MAVLink 2 mission protocol the way ArduPilot does (``--firmware px4`` for
PX4), so ``gcs-planner upload``, MAVSDK, MAVProxy or QGroundControl can upload to it.  Each
completed upload is logged on stderr and, with ``--save FILE``, written as a .waypoints file.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..errors import GcsPlannerError

HELP = "run a fake MAVLink autopilot that stores uploaded missions (ArduPilot or PX4 style)"


def _home(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: write LAT,LON,ALT_AMSL_M") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r}: latitude or longitude out of range")
    return lat, lon, alt


def configure(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``gcs-planner fake-autopilot``."""
    parser.add_argument("--listen", default="udpin:127.0.0.1:14550", metavar="CONN",
                        help="pymavlink connection string (default udpin:127.0.0.1:14550; "
                             "udpout:HOST:PORT to send to a ground station first)")
    parser.add_argument("--sysid", type=int, default=1, help="system id (default 1)")
    parser.add_argument("--compid", type=int, default=1, help="component id (default 1)")
    parser.add_argument("--firmware", choices=("ardupilot", "px4"), default="ardupilot",
                        help="whose mission behaviour to copy (default ardupilot)")
    parser.add_argument("--type", dest="mav_type", type=int, default=2, metavar="MAV_TYPE",
                        help="MAV_TYPE in the heartbeat (2 quadrotor, 1 fixed wing; default 2)")
    parser.add_argument("--home", type=_home, default=(33.2185, -98.1580, 320.0),
                        metavar="LAT,LON,ALT", help="vehicle position, altitude AMSL in m")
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


def run(args: argparse.Namespace) -> int:
    """Run the vehicle until Ctrl-C or ``--duration``."""
    from .fake_autopilot import FakeAutopilot, Faults
    from .link import load_signing_key

    if args.duration is not None and args.duration <= 0:
        raise GcsPlannerError("--duration must be a positive number of seconds")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    faults = Faults(loss=args.loss, duplicate=args.duplicate, reorder=args.reorder,
                    delay_s=args.delay, never_answer=args.never_answer, seed=args.seed)
    vehicle = FakeAutopilot(args.listen, sysid=args.sysid, compid=args.compid,
                            firmware=args.firmware, mav_type=args.mav_type, home=args.home,
                            capacity=args.capacity, faults=faults, signing_key=key)
    where = f" (port {vehicle.port})" if vehicle.port is not None else ""
    print(f"fake-autopilot: sysid {args.sysid} ({args.firmware}) on {args.listen}{where}, "
          f"capacity {args.capacity}" + (", signed" if key else ""), file=sys.stderr, flush=True)
    end = None if args.duration is None else time.monotonic() + args.duration
    done = 0
    with vehicle:
        while end is None or time.monotonic() < end:
            time.sleep(0.1)
            if vehicle.uploads_completed != done:
                done = vehicle.uploads_completed
                items = vehicle.mission
                print(f"fake-autopilot: mission received ({len(items)} items, upload {done})",
                      file=sys.stderr, flush=True)
                if args.save is not None:
                    vehicle.write_waypoints(args.save)
    print(f"fake-autopilot: {done} uploads received, {len(vehicle.mission)} items stored",
          flush=True)
    return 0
