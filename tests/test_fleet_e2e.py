"""Fleet operations end to end on loopback: three fake vehicles fly the demo at x50 (x100).

Real UDP on 127.0.0.1: the vehicles are :class:`FakeAutopilot` threads of this process,
``gcs-planner monitor`` and ``gcs-planner replan`` run as the operator runs them (their own
processes, talking to the same vehicles at the same time), and an observer of the test's own
reads every position the vehicles report, to judge the outcome independently of the tools:
every task reached by some vehicle (its track of reported positions within 20 m of it), no
two vehicles closer than the mission's separation minima.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcs_planner.mavlink import FakeAutopilot, UploadJob, upload_all
from gcs_planner.mavlink.fake_flight import Battery, FlightFaults, FlightOptions
from gcs_planner.mavlink.link import Link, mavlink
from gcs_planner.mavlink.modes import mode_named
from gcs_planner.mission import load_mission
from gcs_planner.missionfiles import read_mission_file
from gcs_planner.terrain import load_terrain

pytestmark = pytest.mark.slow

SPEEDUP = 50.0           # the lost-vehicle test; the added-tasks one flies at twice that
LOST_AFTER_S = 2.0
#: Reports are one vehicle second (15 m) apart, further where the loaded machine delays a
#: vehicle's thread; where a vehicle turns back at a task, its nearest report lies half that
#: gap or more from the task it flew through (9.7 m measured). Tasks are 222 m apart or more.
REACHED_M = 20.0
#: Reports further apart than this (a silent vehicle heard again) are not joined into a track.
TRACK_GAP_M = 60.0


#: The added-tasks test flies a third of the demo's tasks (and those it adds tasks beside).
PART = tuple(sorted({f"t{k:02d}" for k in range(1, 41) if k % 3 == 1}
                    | {"t04", "t13", "t22", "t29", "t37"}))


def _planned(tmp_path_factory, repo_root, demo_variant, tasks=None):
    """The demo's first three vehicles (endurance raised to 2 h) and ``tasks``, planned."""
    from gcs_planner.cli import main

    tmp = tmp_path_factory.mktemp("demo3")
    path = demo_variant(tmp, 3, tasks, max_flight_time_s=7200)
    out = tmp / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 0
    return path, out, load_terrain(repo_root / "dem/jacksboro.tif")


@pytest.fixture(scope="module")
def demo3(tmp_path_factory, repo_root, demo_variant):
    """The demo's 40 tasks for its first three vehicles."""
    return _planned(tmp_path_factory, repo_root, demo_variant)


@pytest.fixture(scope="module")
def demo3_part(tmp_path_factory, repo_root, demo_variant):
    """15 of the demo's tasks for its first three vehicles (a shorter flight)."""
    return _planned(tmp_path_factory, repo_root, demo_variant, PART)


def _to_polyline(x: np.ndarray, y: np.ndarray, px: float, py: float) -> tuple[float, float]:
    """(distance from (px, py) to the polyline through (x, y), length of the nearest
    segment); a segment longer than TRACK_GAP_M counts by its ends alone."""
    ax, ay, dx, dy = x[:-1], y[:-1], np.diff(x), np.diff(y)
    seg2 = dx * dx + dy * dy
    joined = (seg2 > 0) & (seg2 <= TRACK_GAP_M ** 2)
    u = np.clip(np.divide((px - ax) * dx + (py - ay) * dy, seg2, out=np.zeros_like(seg2),
                          where=joined), 0.0, 1.0)
    d = np.append(np.hypot(ax + u * dx - px, ay + u * dy - py), np.hypot(x[-1] - px, y[-1] - py))
    k = int(d.argmin())
    return float(d[k]), float(np.sqrt(seg2[k])) if k < seg2.size else 0.0


class Observer:
    """A ground station of the test's own: every GLOBAL_POSITION_INT, by vehicle; and where
    the simulated vehicles truly are (a silent one too), sampled at 50 Hz."""

    def __init__(self, vehicles: dict[str, FakeAutopilot]) -> None:
        self.vehicles = vehicles
        self.links = {n: Link(v.gcs_url, source_system=250, source_component=190)
                      for n, v in vehicles.items()}
        self.positions: dict[str, list[tuple[float, float, float, float, float]]] = {
            n: [] for n in vehicles}
        self.truth: dict[str, list[tuple[float, float, float, float, bool]]] = {
            n: [] for n in vehicles}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        beat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
        next_beat = next_truth = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_beat:
                for link in self.links.values():
                    link.send(beat)
                next_beat = now + 1.0
            if now >= next_truth:
                for name, f in self.vehicles.items():
                    st = f.state()
                    self.truth[name].append((now, st["lat_deg"], st["lon_deg"],
                                             st["alt_amsl_m"], st["airborne"]))
                next_truth = now + 0.02
            for name, link in self.links.items():
                for m in link.read(0.005):
                    if m.get_type() == "GLOBAL_POSITION_INT":
                        self.positions[name].append((time.monotonic(), m.lat / 1e7,
                                                     m.lon / 1e7, m.alt / 1e3,
                                                     m.relative_alt / 1e3))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for link in self.links.values():
            link.close()


class Fleet:
    """Three fake vehicles at the starts of a plan, its missions uploaded, a monitor, an
    observer."""

    def __init__(self, mission_path: Path, plan: Path, terrain, tmp: Path,
                 faults: dict[str, FlightFaults], speedup: float) -> None:
        self.tmp, self.plan, self.terrain, self.speedup = tmp, plan, terrain, speedup
        self.mission = load_mission(mission_path)
        self.vehicles: dict[str, FakeAutopilot] = {}
        for v in self.mission.vehicles:
            x, y = terrain.to_xy(np.array([v.lat_deg]), np.array([v.lon_deg]))
            ground = float(terrain.height(x, y)[0])
            self.vehicles[v.name] = FakeAutopilot(
                sysid=v.sysid, home=(v.lat_deg, v.lon_deg, ground),
                flight=FlightOptions(speedup=speedup, terrain=terrain, speed_mps=v.speed_mps,
                                     climb_rate_mps=v.climb_rate_mps,
                                     battery=Battery(endurance_s=v.max_flight_time_s),
                                     faults=faults.get(v.name, FlightFaults()))).start()
        jobs = [UploadJob(n, f.gcs_url, f.sysid,
                          tuple(read_mission_file(plan / f"{n}.waypoints").items))
                for n, f in self.vehicles.items()]
        assert all(r.ok for r in upload_all(jobs))
        self.observer = Observer(self.vehicles)
        self.events_path = tmp / "monitor.jsonl"
        self.monitor = self.cli(["monitor", str(plan), *self.links(), "--json", "--until-done",
                                 "--lost-after", str(LOST_AFTER_S), "--duration", "300"],
                                stdout=self.events_path.open("w"), wait=False)
        end = time.monotonic() + 30
        while {e["vehicle"] for e in self.events() if e["kind"] == "heard"} != set(
                self.vehicles) and time.monotonic() < end:
            time.sleep(0.05)

    def links(self, names=None) -> list[str]:
        return [f"--link={n}={f.gcs_url}" for n, f in self.vehicles.items()
                if names is None or n in names]

    def cli(self, argv: list[str], *, stdout=subprocess.PIPE, wait: bool = True):
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
        cmd = [sys.executable, "-m", "gcs_planner", *argv]
        if wait:
            return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
        return subprocess.Popen(cmd, stdout=stdout, stderr=(self.tmp / "monitor.err").open("w"),
                                env=env)

    def start(self, names=None) -> None:
        """QGroundControl's "Start Mission": GUIDED, arm, MAV_CMD_MISSION_START."""
        guided = mode_named("ardupilot", "GUIDED").custom_mode
        for f in (f for n, f in self.vehicles.items() if names is None or n in names):
            with Link(f.gcs_url, source_system=255, source_component=190) as gcs:
                gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
                gcs.send(mavlink.MAVLink_set_mode_message(f.sysid, 1, guided))
                for cmd, p1 in ((mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                                (mavlink.MAV_CMD_MISSION_START, 0)):
                    gcs.send(mavlink.MAVLink_command_long_message(f.sysid, 1, cmd, 0, p1,
                                                                  0, 0, 0, 0, 0, 0))
                gcs.read(0.2)
        end = time.monotonic() + 5.0     # the vehicles' threads share two busy cores
        while True:
            down = [n for n, f in self.vehicles.items()
                    if (names is None or n in names) and not f.state()["airborne"]]
            if not down or time.monotonic() > end:
                break
            time.sleep(0.05)
        assert not down, f"not started: {down}: " + "; ".join(
            e["message"] for e in (self.events() if self.events_path.exists() else [])
            if e["vehicle"] in down and e["kind"] in ("statustext", "mode", "armed"))

    def events(self) -> list[dict]:
        return [json.loads(line) for line in self.events_path.read_text().splitlines()
                if line.strip()]

    def wait_event(self, kind: str, timeout_s: float, vehicle: str | None = None) -> dict:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            found = [e for e in self.events() if e["kind"] == kind and e.get("alarm", True)
                     and vehicle in (None, e["vehicle"])]
            if found:
                return found[0]
            time.sleep(0.05)
        raise AssertionError(f"no {kind} event{'' if vehicle is None else ' of ' + vehicle} "
                             f"within {timeout_s} s; events: {self.events()}")

    def finish(self, timeout_s: float = 240.0) -> int:
        try:
            rc = self.monitor.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            last = [(e["vehicle"], e["kind"], e["message"]) for e in self.events()
                    if e["kind"] != "status"][-15:]
            raise AssertionError(f"monitor not done in {timeout_s} s: {last}; states "
                                 f"{ {n: f.state() for n, f in self.vehicles.items()} }")
        self.observer.close()
        return rc

    def close(self) -> None:
        if self.monitor.poll() is None:
            self.monitor.kill()
            self.monitor.wait()
        self.observer.close()
        for f in self.vehicles.values():
            f.stop()

    # -- judged from the observer's positions --------------------------------------------

    def unreached(self, tasks) -> list[str]:
        """The tasks no vehicle's reported track (the polyline through its reports) passed
        within REACHED_M of, each with how close the nearest track came and how far apart
        its reports were there."""
        tracks = {name: self.terrain.to_xy(np.array([p[1] for p in ps]),
                                           np.array([p[2] for p in ps]))
                  for name, ps in self.observer.positions.items() if ps}
        out = []
        for t in tasks:
            (tx,), (ty,) = self.terrain.to_xy(np.array([t.lat_deg]), np.array([t.lon_deg]))
            d, gap, name = min((*_to_polyline(x, y, tx, ty), name)
                               for name, (x, y) in tracks.items())
            if d > REACHED_M:
                out.append(f"{t.name} ({name} within {d:.1f} m, its reports {gap:.0f} m apart "
                           "there)")
        return out

    def track(self, name: str, *, truth: bool = False):
        """(wall time, x, y, z AMSL, in the air) arrays of one vehicle: as it reported
        itself, or where it truly was."""
        a = np.array(self.observer.truth[name] if truth else self.observer.positions[name],
                     dtype=float)
        x, y = self.terrain.to_xy(a[:, 1], a[:, 2])
        return a[:, 0], x, y, a[:, 3], a[:, 4] > (0.5 if truth else 2.0)

    @staticmethod
    def closest(ta, tb) -> tuple[float, float]:
        """(horizontal, vertical) metres of two tracks' closest approach while both are in
        the air, on a common wall-clock grid (where both have positions)."""
        grid = np.arange(max(ta[0][0], tb[0][0]), min(ta[0][-1], tb[0][-1]), 0.01)
        if grid.size == 0:
            return np.inf, np.inf
        up = (np.interp(grid, ta[0], ta[4].astype(float)) > 0.5) & (
            np.interp(grid, tb[0], tb[4].astype(float)) > 0.5)
        h = np.hypot(np.interp(grid, ta[0], ta[1]) - np.interp(grid, tb[0], tb[1]),
                     np.interp(grid, ta[0], ta[2]) - np.interp(grid, tb[0], tb[2]))
        v = np.abs(np.interp(grid, ta[0], ta[3]) - np.interp(grid, tb[0], tb[3]))
        if not up.any():
            return np.inf, np.inf
        k = int(np.argmin(np.where(up, h, np.inf)))
        return float(h[k]), float(v[k])

    def closest_approach(self) -> tuple[float, float]:
        """The closest pair of reported tracks (a lost vehicle's ends when it went silent)."""
        names = list(self.observer.positions)
        pairs = [self.closest(self.track(a), self.track(b))
                 for i, a in enumerate(names) for b in names[i + 1:]]
        return min(pairs)


@pytest.fixture
def fleet(tmp_path):
    made = []

    def make(planned, faults=None, speedup: float = SPEEDUP) -> Fleet:
        path, out, terrain = planned
        plan = tmp_path / "out"
        shutil.copytree(out, plan)
        shutil.copy(path, tmp_path / path.name)  # plan.json names it relative to the plan
        f = Fleet(path, plan, terrain, tmp_path, faults or {}, speedup)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def _flight_times(plan: Path) -> dict[str, float]:
    doc = json.loads((plan / "plan.json").read_text())
    return {v["name"]: v["flight_time_s"] for v in doc["vehicles"]}


def test_a_vehicle_lost_halfway_is_dropped_and_its_tasks_flown_by_the_others(fleet, demo3):
    from gcs_planner.fleet.plandir import load_plan_dir

    # uav3 goes silent halfway through its flight (and flies on, as ArduPilot does).
    halfway = _flight_times(demo3[1])["uav3"] / 2
    f = fleet(demo3, faults={"uav3": FlightFaults(lost_at_s=halfway)})
    plan = load_plan_dir(f.plan)
    f.start()
    lost = f.vehicles["uav3"]
    while not lost.state()["lost"]:
        time.sleep(0.02)
    t_lost, t_lost_mono = time.time(), time.monotonic()
    event = f.wait_event("lost", 2 * LOST_AFTER_S + 3, vehicle="uav3")
    assert event["time_unix"] - t_lost <= LOST_AFTER_S + 1.5, (
        f"uav3 reported lost {event['time_unix'] - t_lost:.2f} s after it went silent")
    # The operator re-plans while the others fly: uav3 dropped, the others uploaded.
    r = f.cli(["replan", str(f.plan), "--out", str(f.tmp / "out-r1"), "--drop", "uav3",
               *f.links(["uav1", "uav2"]), "--upload"])
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((f.tmp / "out-r1" / "plan.json").read_text())
    done = json.loads((f.tmp / "out-r1" / "replan.json").read_text())
    assert doc["parent"] == "../out" and done["dropped"] == {"uav3": "dropped (--drop)"}
    assert {v["name"] for v in doc["vehicles"]} == {"uav1", "uav2"}
    uploaded = json.loads((f.tmp / "out-r1" / "upload.json").read_text())
    assert sorted(v["vehicle"] for v in uploaded["vehicles"] if v["ok"]) == sorted(
        done["changed"])
    lost_tasks = [t for t in plan.vehicle("uav3").tasks if t in done["remaining"]]
    assert lost_tasks, "uav3 had tasks left when it was lost"
    given = {t for v in doc["vehicles"] for t in v["tasks"]}
    assert set(lost_tasks) <= given
    assert (f.tmp / "out-r1" / "replan.png").stat().st_size > 10_000
    # The others fly it all; the monitor follows their new missions to the end.
    assert f.finish() == 0, (f.tmp / "monitor.err").read_text()
    events = f.events()
    assert {e["vehicle"] for e in events if e["kind"] == "mission_changed"} == set(
        done["changed"])
    assert not [e for e in events if e["kind"].startswith("conflict")], events
    # No false alarm: only uav3 was ever reported lost.
    assert {e["vehicle"] for e in events if e["kind"] == "lost" and e.get("alarm", True)} == {
        "uav3"}, [e for e in events if e["kind"] == "lost"]
    assert f.unreached(plan.tasks) == []
    horizontal, vertical = f.closest_approach()
    m = plan.mission
    assert horizontal >= m.min_separation_m or vertical >= m.min_vertical_m
    assert lost.heard_while_lost == 0          # nothing was sent to the lost vehicle
    # uav3 flew on, silent (ArduPilot's GCS failsafe is off by default): wherever it truly
    # came too close to another vehicle, the re-plan had warned of it.
    truth = f.track("uav3", truth=True)
    assert truth[0][truth[4]][-1] > t_lost_mono + 1.0, "uav3 flew on after it went silent"
    for other in ("uav1", "uav2"):
        h, v = f.closest(truth, f.track(other))
        if h < m.min_separation_m and v < m.min_vertical_m:
            assert any(f"from {other} " in w for w in done["possible_traffic"]), (
                other, h, v, done["possible_traffic"])
    progress = json.loads((f.plan / "progress.json").read_text())
    assert progress["tasks"]["unvisited"] == [] and progress["tasks"]["total"] == 40
    assert {v["name"]: v["state"] for v in progress["vehicles"]}["uav3"] == "lost"


def test_five_tasks_added_mid_flight_are_flown_too(fleet, demo3_part):
    from gcs_planner.fleet.plandir import load_plan_dir

    f = fleet(demo3_part, speedup=2 * SPEEDUP)
    plan = load_plan_dir(f.plan)
    tasks = {t.name: t for t in plan.tasks}
    # Five new points in the valleys, a few hundred metres off existing tasks.
    added = [{"name": f"n{k}", "lat": round(tasks[t].lat_deg + dlat, 6),
              "lon": round(tasks[t].lon_deg + dlon, 6)}
             for k, (t, dlat, dlon) in enumerate([("t04", 0.002, 0.0), ("t13", -0.002, 0.001),
                                                  ("t22", 0.002, -0.002), ("t29", -0.002, 0.0),
                                                  ("t37", 0.002, 0.002)], start=1)]
    new_file = f.tmp / "new.yaml"
    new_file.write_text(yaml.safe_dump({"tasks": added}))
    times = _flight_times(f.plan)
    first, *_, last = sorted(times, key=times.get)
    assert times[first] < 0.5 * times[last]
    f.start()
    # Re-planned once the shortest flight is over (a vehicle back home, battery left) and
    # well before the others end: the new tasks go to vehicles in the air and on the ground.
    while f.vehicles[first].state()["airborne"]:
        time.sleep(0.05)
    time.sleep(0.1 * times[last] / f.speedup)
    assert all(f.vehicles[n].state()["airborne"] for n in times if n != first)
    r = f.cli(["replan", str(f.plan), "--out", str(f.tmp / "out-r1"), "--add-tasks",
               str(new_file), *f.links(), "--upload"])
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((f.tmp / "out-r1" / "plan.json").read_text())
    done = json.loads((f.tmp / "out-r1" / "replan.json").read_text())
    assert [t["name"] for t in done["added"]] == [t["name"] for t in added]
    given = {t for v in doc["vehicles"] for t in v["tasks"]}
    assert {t["name"] for t in added} <= given
    # A vehicle back on the ground with new tasks waits for the operator's "Start Mission",
    # as the re-plan's note says.
    landed = [v["name"] for v in doc["vehicles"] if v.get("changed") and v.get("resume") is None
              and v["tasks"]]
    for name in landed:
        assert "on the ground: arm it and start the mission" in done["vehicles"][name]["note"]
    f.start(landed)
    assert f.finish() == 0, (f.tmp / "monitor.err").read_text()
    new = load_plan_dir(f.tmp / "out-r1")
    assert len(new.tasks) == len(PART) + 5
    assert f.unreached(new.tasks) == []
    assert not [e for e in f.events() if e["kind"].startswith("conflict")]
    horizontal, vertical = f.closest_approach()
    assert horizontal >= plan.mission.min_separation_m or vertical >= plan.mission.min_vertical_m
    progress = json.loads((f.plan / "progress.json").read_text())
    assert progress["tasks"]["total"] == len(new.tasks) and progress["tasks"]["unvisited"] == []
