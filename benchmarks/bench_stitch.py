"""Waypoint stitching on the demo: our stitcher against simpler ways of getting waypoints.

On the demo plan (missions/jacksboro_demo.yaml, exchange, RTL home leg) each vehicle's dense
oracle path is turned into waypoints by:

* ``ours``: :func:`gcs_planner.stitch.stitch_routes` (exact envelope, galloping greedy,
  lift/raise), and its terrain-following variant (MAV_FRAME 10);
* ``dense``: every grid cell of the oracle path is a waypoint (the safe, bloated reference);
* ``dp-5m``: 3D Douglas-Peucker with a 5 m tolerance, no terrain test (what a generic
  polyline simplifier gives);
* ``greedy-sampled``: the plain method: extend each leg one dense point at a time while a
  check sampled every half cell (bilinear, fixed altitudes h + H) passes.

Every result is measured by the same yardstick: the exact minimum clearance and maximum
height above ground of its straight legs over the bilinear DEM.  Usage::

    .venv/bin/python benchmarks/bench_stitch.py
"""

from __future__ import annotations

import time

import numpy as np

from gcs_planner.mission import load_mission
from gcs_planner.pipeline import plan_mission
from gcs_planner.stitch import CLEARANCE_TOLERANCE_M, FlightEnvelope, stitch_routes


def douglas_peucker(p: np.ndarray, eps: float) -> list[int]:
    """Indices kept by 3D Douglas-Peucker (Douglas & Peucker 1973), iterative."""
    keep = {0, len(p) - 1}
    stack = [(0, len(p) - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        a, b = p[i], p[j]
        ab = b - a
        t = np.clip(((p[i + 1:j] - a) @ ab) / max(ab @ ab, 1e-12), 0, 1)
        d = np.linalg.norm(p[i + 1:j] - (a + t[:, None] * ab), axis=1)
        k = int(np.argmax(d))
        if d[k] > eps:
            m = i + 1 + k
            keep.add(m)
            stack += [(i, m), (m, j)]
    return sorted(keep)


def greedy_sampled(p: np.ndarray, terrain, floor_m: float, max_agl_m: float) -> list[int]:
    """Extend each leg one point at a time while half-cell samples keep the envelope."""
    keep, a = [0], 0
    while a < len(p) - 1:
        j = a + 1
        while j + 1 < len(p):
            b = p[j + 1]
            n = int(np.ceil(np.hypot(*(b[:2] - p[a, :2])) / (terrain.cell_m / 2))) + 1
            s = np.linspace(0, 1, max(n, 2))[:, None]
            q = p[a] + s * (b - p[a])
            agl = q[:, 2] - terrain.height(q[:, 0], q[:, 1])
            if agl.min() < floor_m or agl.max() > max_agl_m:
                break
            j += 1
        keep.append(j)
        a = j
    return keep


def measure(env: FlightEnvelope, xyz: np.ndarray) -> tuple[float, float]:
    """Exact (min clearance, max AGL) of the straight legs through ``xyz``."""
    p = env.profile(xyz[:-1, :2], xyz[:-1, 2], xyz[1:, :2], xyz[1:, 2])
    return float(p.clearance_m.min()), float(p.agl_m.max())


def main() -> None:
    mission = load_mission("missions/jacksboro_demo.yaml")
    result = plan_mission(mission)
    env = FlightEnvelope(result.space, max_agl_m=mission.max_agl_m + 0.5)  # report, not limit
    rows: dict[str, list[tuple[int, float, float, float]]] = {}

    def timed(name: str, fn) -> None:
        t0 = time.perf_counter()
        out = fn()
        rows.setdefault(name, []).extend((n, c, g, time.perf_counter() - t0) for n, c, g in out)

    args = (result.oracle, result.space, result.solution, mission)
    for follow, name in ((False, "ours"), (True, "ours, terrain frame")):
        timed(name, lambda f=follow: [(len(r.waypoints), r.min_clearance_m, r.max_agl_m)
                                      for r in stitch_routes(*args, closed=True,
                                                             follow_terrain=f)])
    dense = [r.path_xyz for r in result.routes]
    timed("dense (every cell)", lambda: [(len(p), *measure(env, p)) for p in dense])
    timed("dp-5m (no terrain test)",
          lambda: [(len(i), *measure(env, p[i])) for p in dense
                   for i in [douglas_peucker(p, 5.0)]])
    floor = mission.safety_height_m - CLEARANCE_TOLERANCE_M
    timed("greedy-sampled",
          lambda: [(len(i), *measure(env, p[i])) for p in dense
                   for i in [greedy_sampled(p, result.space.terrain, floor,
                                            mission.max_agl_m - 0.5)]])
    print(f"demo: {len(mission.vehicles)} vehicles, {len(mission.tasks)} tasks, "
          f"{sum(len(p) for p in dense)} dense points; floor {floor} m, max AGL "
          f"{mission.max_agl_m} m")
    print("| method | waypoints per vehicle | min clearance m | max AGL m | time s |")
    print("| --- | --- | ---: | ---: | ---: |")
    for name, r in rows.items():
        counts = ", ".join(str(n) for n, *_ in r)
        clear = min(c for _, c, _, _ in r if np.isfinite(c))
        agl = max(g for _, _, g, _ in r if np.isfinite(g))
        print(f"| {name} | {counts} | {clear:.1f} | {agl:.1f} | {r[-1][3]:.2f} |")


if __name__ == "__main__":
    main()
