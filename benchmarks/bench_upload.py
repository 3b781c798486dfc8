"""Mission upload time over UDP on 127.0.0.1: ``gcs-planner upload`` against MAVSDK.

For 100 and 700 items at 0 % and 20 % datagram loss (each way) it uploads the same survey
mission to a fresh fake autopilot with ArduPilot's real timers (re-request after 1 s, cancel
after 8 s), once with our uploader (QGroundControl's 1.5 s / 5 retries, then verification by
download) and once with MAVSDK's ``mission_raw.upload_mission`` (MAVSDK 4, its defaults).
The heartbeat wait and MAVSDK's connection set-up are not timed.

The lossy runs are dominated by timers, not CPU, so ours run concurrently (one vehicle each)
while the MAVSDK ones run one at a time; the loss-free ones run one after another,
``--repeat`` times, and the median is shown.
Run from the project root::

    .venv/bin/python benchmarks/bench_upload.py                 # the full table (~8 min)
    .venv/bin/python benchmarks/bench_upload.py --sizes 100 --losses 0 0.2
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import threading
import time
from dataclasses import dataclass

from gcs_planner.missionfiles import route_items
from gcs_planner.items import MissionItem
from gcs_planner.mavlink import FakeAutopilot, Faults, UploadOptions, upload_mission
from gcs_planner.mavlink.mavsdk_ref import MavsdkClient
from gcs_planner.stitch import Waypoint


def survey_mission(n_items: int) -> list[MissionItem]:
    """A lawn-mower survey of exactly ``n_items`` items (home, take-off, speed, legs, RTL)."""
    n_wp = n_items - 4  # route_items adds home, take-off, DO_CHANGE_SPEED and RTL
    lat0, lon0, step = 33.2185, -98.1580, 2.5e-4
    # Stitched waypoints as stitch.py makes them (the metric x/y play no part in items).
    wps = [Waypoint(0.0, 0.0, lat0, lon0, 380.0, 320.0, "home")]
    for i in range(n_wp):
        row, col = divmod(i, 20)
        col = col if row % 2 == 0 else 19 - col
        wps.append(Waypoint(0.0, 0.0, lat0 + row * step, lon0 + col * step,
                            380.0 + 0.001 * i, 320.0, None))
    items = route_items(wps, frame="relative", end="rtl", speed_mps=12.0)
    assert len(items) == n_items
    return items


@dataclass
class Run:
    client: str
    n_items: int
    loss: float
    ok: bool
    transfer_s: float = math.nan
    verify_s: float = math.nan
    note: str = ""


def _faults(loss: float, seed: int) -> Faults:
    """Negative ``loss`` stands for the duplication row: 30 % of datagrams sent twice."""
    return Faults(duplicate=0.3, seed=seed) if loss < 0 else Faults(loss=loss, seed=seed)


def run_ours(n_items: int, loss: float, seed: int) -> Run:
    items = survey_mission(n_items)
    with FakeAutopilot(faults=_faults(loss, seed)) as v:
        try:
            r = upload_mission(v.gcs_url, items, options=UploadOptions(), progress=False)
        except Exception as exc:  # noqa: BLE001 - a failed run is a result here
            return Run("gcs-planner", n_items, loss, False, note=str(exc)[:80])
        ok = r.ok and len(v.mission) == n_items
        note = f"{r.attempts} attempt(s)" + ("" if r.acked else ", final ACK lost")
        return Run("gcs-planner", n_items, loss, ok, r.transfer_s, r.verify_s, note)


def run_mavsdk(n_items: int, loss: float, seed: int) -> Run:
    items = survey_mission(n_items)
    with FakeAutopilot(faults=_faults(loss, seed)) as v, \
            MavsdkClient(v.gcs_url, timeout_s=10.0) as sdk:
        t0 = time.perf_counter()
        try:
            sdk.upload(items)
        except Exception as exc:  # noqa: BLE001 - MissionRawError: a result here
            result = getattr(exc, "result", None)
            name = result.name if result is not None else type(exc).__name__
            return Run("MAVSDK", n_items, loss, False, time.perf_counter() - t0, note=name)
        dt = time.perf_counter() - t0
        ok = v.uploads_completed == 1 and len(v.mission) == n_items
        return Run("MAVSDK", n_items, loss, ok, dt)


def median_run(fn, n_items: int, loss: float, repeat: int) -> Run:
    runs = [fn(n_items, loss, seed) for seed in range(repeat)]
    good = [r for r in runs if r.ok]
    if not good:
        return runs[0]
    best = sorted(good, key=lambda r: r.transfer_s)[len(good) // 2]
    best.transfer_s = statistics.median(r.transfer_s for r in good)
    if len(good) < len(runs):
        best.note = (best.note + f"; {len(runs) - len(good)}/{len(runs)} failed").lstrip("; ")
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 700])
    ap.add_argument("--losses", type=float, nargs="*", default=[0.0, 0.2])
    ap.add_argument("--repeat", type=int, default=3, help="runs per loss-free configuration")
    ap.add_argument("--duplicates", action="store_true",
                    help="also upload with 30 %% of datagrams duplicated (no loss)")
    args = ap.parse_args(argv)
    if args.duplicates:
        args.losses = [*args.losses, -1.0]

    runs: list[Run] = []
    for loss in args.losses:
        if loss <= 0.0:
            for n in args.sizes:
                runs.append(median_run(run_ours, n, loss, args.repeat))
                runs.append(median_run(run_mavsdk, n, loss, args.repeat))
            continue
        lock = threading.Lock()

        def one(fn, n: int, loss: float = loss) -> None:
            r = fn(n, loss, 1)
            with lock:
                runs.append(r)

        # Ours on threads; MAVSDK (one native instance at a time) meanwhile on this one.
        threads = [threading.Thread(target=one, args=(run_ours, n)) for n in args.sizes]
        for t in threads:
            t.start()
        for n in args.sizes:
            one(run_mavsdk, n)
        for t in threads:
            t.join()

    runs.sort(key=lambda r: (r.n_items, r.loss, r.client != "gcs-planner"))
    print("| items | datagrams, each way | client | upload s | verify s | result |")
    print("|---:|---:|---|---:|---:|---|")
    for r in runs:
        verify = "" if math.isnan(r.verify_s) else f"{r.verify_s:.2f}"
        up = "" if math.isnan(r.transfer_s) else f"{r.transfer_s:.2f}"
        result = ("ok" if r.ok else "FAILED") + (f" ({r.note})" if r.note else "")
        link = "30% duplicated" if r.loss < 0 else f"{r.loss:.0%} lost"
        print(f"| {r.n_items} | {link} | {r.client} | {up} | {verify} | {result} |")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
