"""Pre-flight check speed on the demo plan, beside plain-Python references of the same checks.

    .venv/bin/python benchmarks/bench_checks.py [--repeat 5]

Plans the demo mission (missions/jacksboro_demo.yaml, ``lpt_balanced``: a fast plan of the
same shape as the default one) without writing anything, then times

* ``run_checks`` on the 4 vehicles (every check, separation included);
* the flight model + terrain clearance against a per-sample Python loop (scalar
  ``Terrain.height`` per sample, the way a first version would be written);
* the separation check against a per-time-step Python loop over vehicle pairs on the same
  0.5 s clock, on the demo and on a stress case (each vehicle doubled by a copy 1 s behind,
  so that every copy is in conflict all along its route).

Each reference is checked to give the same answer before its time is reported.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from itertools import combinations
from pathlib import Path

import numpy as np
from benchlib import best_of

from gcs_planner.checks import run_checks
from gcs_planner.mission import load_mission
from gcs_planner.pipeline import plan_mission
from gcs_planner.flight import CLIMB, DESCENT, fly_mission
from gcs_planner.separation import find_conflicts

ROOT = Path(__file__).resolve().parent.parent


def naive_min_clearance(path, terrain) -> float:
    """Reference: the lowest cruise clearance, one scalar height lookup per sample."""
    low = math.inf
    for k in range(path.x_m.size):
        if path.seg_kind[path.seg[k]] in (CLIMB, DESCENT):
            continue
        h = float(terrain.height(np.array([path.x_m[k]]), np.array([path.y_m[k]]))[0])
        low = min(low, path.z_m[k] - h)
    return low


def naive_conflict_pairs(paths, delays, sep, vert, step=0.5) -> set[tuple[str, str]]:
    """Reference: at every clock tick, every pair, scalar positions by np.interp."""
    end = max(d + p.duration_s for p, d in zip(paths, delays))
    out = set()
    t = 0.0
    while t <= end + step:
        pos = []
        for p, d in zip(paths, delays):
            tt = t - d
            air = p.airborne.any() and tt > 0 and (tt < p.duration_s or p.ends_airborne)
            pos.append((float(np.interp(tt, p.t_s, p.x_m)), float(np.interp(tt, p.t_s, p.y_m)),
                        float(np.interp(tt, p.t_s, p.z_m)), air))
        for i, j in combinations(range(len(paths)), 2):
            a, b = pos[i], pos[j]
            if (a[3] and b[3] and math.hypot(a[0] - b[0], a[1] - b[1]) < sep
                    and abs(a[2] - b[2]) < vert):
                out.add((paths[i].name, paths[j].name))
        t += step
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    mission = load_mission(ROOT / "missions" / "jacksboro_demo.yaml")
    result = plan_mission(mission, method="lpt_balanced")
    terrain, missions = result.terrain, result.missions
    n_items = sum(len(vm.items) for vm in missions)

    t_all, report = best_of(args.repeat, lambda: run_checks(missions, terrain, mission))
    assert report.passed
    paths = list(report.paths.values())
    samples = sum(p.x_m.size for p in paths)
    print(f"demo plan: {len(missions)} vehicles, {n_items} items, {samples} samples at "
          f"<= {terrain.cell_m / 2:.1f} m, flights up to {max(p.duration_s for p in paths):.0f} s")
    print(f"run_checks (all checks)                 {t_all * 1e3:8.1f} ms")

    t_fly, flown = best_of(args.repeat, lambda: [fly_mission(vm, terrain, vm.vehicle)
                                                 for vm in missions])
    t_ref, lows = best_of(1, lambda: [naive_min_clearance(p, terrain) for p in flown])
    ours = [float(np.min(np.where(np.isin(p.seg_kind[p.seg], (CLIMB, DESCENT)), np.inf,
                                  p.agl_m))) for p in flown]
    assert np.allclose(ours, lows), (ours, lows)
    print(f"fly_mission + heights, 4 vehicles       {t_fly * 1e3:8.1f} ms   "
          f"reference per-sample loop {t_ref * 1e3:8.1f} ms  ({t_ref / t_fly:.0f}x)")

    sep, vert = mission.min_separation_m, mission.min_vertical_m
    for label, ps, ds in (
        ("separation, demo (4 vehicles)", flown, [0.0] * len(flown)),
        ("separation, stress (8, copies 1 s late)",
         flown + [replace(p, name=p.name + "b") for p in flown],
         [0.0] * len(flown) + [1.0] * len(flown)),
    ):
        t_ours, conflicts = best_of(args.repeat, lambda: find_conflicts(
            ps, ds, min_separation_m=sep, min_vertical_m=vert, time_step_s=0.5))
        t_naive, pairs = best_of(1, lambda: naive_conflict_pairs(ps, ds, sep, vert))
        assert {(c.a, c.b) for c in conflicts} == pairs, (conflicts, pairs)
        print(f"{label:<40}{t_ours * 1e3:8.1f} ms   reference per-tick loop "
              f"{t_naive * 1e3:8.1f} ms  ({t_naive / t_ours:.0f}x), {len(pairs)} pairs")


if __name__ == "__main__":
    main()
