"""The fleet layer piece by piece: plan directories, telemetry, the monitor's alarms, the
re-plan, and their commands (the whole loop over UDP is tests/test_fleet_e2e.py)."""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
import yaml

from gcs_planner import items as mi
from gcs_planner.cli import main
from gcs_planner.errors import MissionError, MissionFileError
from gcs_planner.fleet.monitor import Monitor, MonitorOptions
from gcs_planner.fleet.plandir import child_plans, find_progress, load_plan_dir, task_items
from gcs_planner.fleet.replan import (
    Changes,
    VehicleNow,
    replan,
    state_from_progress,
    upload_changed,
    write_replan_dir,
)
from gcs_planner.fleet.telemetry import Telemetry
from gcs_planner.mavlink.link import mavlink
from gcs_planner.mavlink.modes import mode_named
from gcs_planner.mission import Task
from gcs_planner.terrain import load_terrain

AUTO = mode_named("ardupilot", "AUTO").custom_mode
RTL = mode_named("ardupilot", "RTL").custom_mode
TASKS = ("t04", "t05", "t09", "t10", "t13", "t16", "t19", "t22")


@pytest.fixture(scope="module")
def small(tmp_path_factory, repo_root, demo_variant):
    """Two of the demo's vehicles and eight of its valley tasks, planned."""
    tmp = tmp_path_factory.mktemp("small")
    path = demo_variant(tmp, 2, TASKS)
    out = tmp / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 0
    return tmp, out, load_terrain(repo_root / "dem/jacksboro.tif")


@pytest.fixture
def plan_copy(small, tmp_path):
    """A fresh copy of the small plan (and its mission file, named relative to it)."""
    tmp, out, _ = small
    shutil.copy(tmp / "demo2.yaml", tmp_path / "demo2.yaml")
    # without the progress.json a monitor test of this module may have left in it
    shutil.copytree(out, tmp_path / "out", ignore=shutil.ignore_patterns("progress.json"))
    return tmp_path / "out"


# -- plan directories ---------------------------------------------------------------------------

def test_plan_dir_knows_the_task_at_each_waypoint(small):
    _, out, _ = small
    plan = load_plan_dir(out)
    doc = json.loads((out / "plan.json").read_text())
    assert [v.name for v in plan.vehicles] == ["uav1", "uav2"]
    assert {t.name for t in plan.tasks} == set(TASKS) and plan.parent is None
    for v, entry in zip(plan.vehicles, doc["vehicles"]):
        assert v.sysid == entry["sysid"] and list(v.tasks) == entry["tasks"]
        assert list(v.task_at.values()) == entry["tasks"]   # in route order
        for seq, name in v.task_at.items():
            task = next(t for t in plan.tasks if t.name == name)
            it = v.items[seq]
            assert (it.lat_deg, it.lon_deg) == pytest.approx((task.lat_deg, task.lon_deg),
                                                             abs=1e-7)


def test_task_items_follow_the_route_order():
    a, b = Task("a", 36.6, -84.2), Task("b", 36.61, -84.21)
    wp = lambda seq, t: mi.MissionItem(seq, 3, 16, t.lat_deg, t.lon_deg, 40)  # noqa: E731
    home = mi.MissionItem(0, 0, 16, 36.5, -84.1, 300)
    # The route passes over b's position before it visits a, then b.
    items = [home, wp(1, b), wp(2, a), wp(3, b)]
    assert task_items(items, [a, b]) == {2: "a", 3: "b"}


def test_a_bad_plan_directory_is_named(tmp_path):
    with pytest.raises(MissionFileError, match="no plan.json"):
        load_plan_dir(tmp_path)
    (tmp_path / "plan.json").write_text("{broken")
    with pytest.raises(MissionFileError, match="plan.json: not valid JSON"):
        load_plan_dir(tmp_path)


def test_lineage_children_and_the_nearest_progress(small, tmp_path):
    _, out, _ = small
    shutil.copytree(out, tmp_path / "out")
    shutil.copy(out.parent / "demo2.yaml", tmp_path / "demo2.yaml")
    for child, parent in (("r1", "out"), ("r2", "r1"), ("other", "elsewhere")):
        (tmp_path / child).mkdir()
        (tmp_path / child / "plan.json").write_text(json.dumps(
            {"format": "gcs-planner-plan", "version": 1, "parent": f"../{parent}",
             "vehicles": [{"name": "uav1"}]}))
    assert child_plans(tmp_path / "out") == [(tmp_path / "r1").resolve()]
    (tmp_path / "out" / "progress.json").write_text("{}")
    plan = load_plan_dir(tmp_path / "out")
    assert find_progress(plan) == plan.path / "progress.json"


# -- telemetry ------------------------------------------------------------------------------

def hb(mode: int = AUTO, armed: bool = True, autopilot: int = 3, status: int = 4):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mavlink.MAVLink_heartbeat_message(2, autopilot, base, mode, status, 3)


def pos(lat: float, lon: float, alt: float, rel: float, boot_s: float, vn=0.0, ve=0.0):
    return mavlink.MAVLink_global_position_int_message(
        int(boot_s * 1000), round(lat * 1e7), round(lon * 1e7), round(alt * 1000),
        round(rel * 1000), round(vn * 100), round(ve * 100), 0, 0)


def test_telemetry_reads_what_a_vehicle_reports():
    t = Telemetry("uav1", 1)
    notes = t.apply(hb(), 10.0)
    assert [n.kind for n in notes] == ["heard", "mode", "armed"] and notes[1].value == "AUTO"
    assert t.firmware == "ardupilot" and t.armed and t.mode.behaviour == "mission"
    assert t.apply(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), 10.1) == []  # a GCS
    t.apply(pos(36.6, -84.2, 600.5, 40.25, 100.0, vn=3.0, ve=4.0), 10.2)
    assert (t.lat_deg, t.alt_amsl_m, t.relative_alt_m) == (36.6, 600.5, 40.25)
    assert t.velocity_mps == (4.0, 3.0, 0.0) and t.positions == [(36.6, -84.2, 600.5)]
    notes = t.apply(mavlink.MAVLink_mission_current_message(5, 40, 3, 1), 10.3)
    assert (t.current, t.item_count) == (5, 41) and notes[0].kind == "current"
    assert t.apply(mavlink.MAVLink_mission_item_reached_message(4), 10.4)[0].value == 4
    t.apply(mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 15_600, 500, 62, 0, 0, 0, 0, 0, 0),
            10.5)
    assert (t.battery_pct, t.voltage_v) == (62.0, 15.6)
    t.apply(mavlink.MAVLink_extended_sys_state_message(0, mavlink.MAV_LANDED_STATE_IN_AIR), 10.6)
    assert t.airborne and t.age_s(12.0) == pytest.approx(2.0)
    text = t.apply(mavlink.MAVLink_statustext_message(2, b"Battery 1 is low"), 10.7)[0]
    assert (text.kind, text.value, text.severity) == ("text", "Battery 1 is low", 2)
    # PX4 numbers items from its first one: seq + 1 in the files' numbering.
    p = Telemetry("px", 2)
    p.apply(hb(mode=mode_named("px4", "MISSION").custom_mode, autopilot=12), 0.0)
    p.apply(mavlink.MAVLink_mission_item_reached_message(0), 0.1)
    assert p.apply(mavlink.MAVLink_mission_current_message(2, 9, 3, 1), 0.2)[0].value == 3
    assert p.mode.name == "MISSION"


def test_the_vehicle_clock_rate_is_measured():
    t = Telemetry("uav1", 1)
    for k in range(40):  # 50 vehicle seconds per wall second
        t.apply(pos(36.6, -84.2, 600, 40, 50.0 * 0.1 * k), 0.1 * k)
    assert t.clock_rate == pytest.approx(50.0, rel=0.02)


# -- the monitor ------------------------------------------------------------------------------

class StubLinks:
    """What the monitor reads from FleetLinks, fed by hand."""

    def __init__(self, plan) -> None:
        self.telemetry = {v.name: Telemetry(v.name, v.sysid) for v in plan.vehicles}
        self.notes: list = []

    def feed(self, name: str, msg, now: float) -> None:
        self.notes += self.telemetry[name].apply(msg, now)

    def poll(self, now: float):
        out, self.notes = self.notes, []
        return out


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def flying(links: StubLinks, name: str, now: float, lat: float, lon: float, alt: float,
           boot_s: float, current: int, battery: int = 90, **kw) -> None:
    """One round of a flying vehicle's telemetry."""
    links.feed(name, hb(), now)
    links.feed(name, mavlink.MAVLink_extended_sys_state_message(0, 2), now)
    links.feed(name, mavlink.MAVLink_mission_current_message(
        current, len(links.plan.vehicle(name).items) - 1, 3, 1), now)
    links.feed(name, mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 15_000, 500, battery,
                                                        0, 0, 0, 0, 0, 0), now)
    links.feed(name, pos(lat, lon, alt, 40, boot_s, **kw), now)


@pytest.fixture
def watch(small):
    _, out, terrain = small
    plan = load_plan_dir(out)
    links = StubLinks(plan)
    links.plan = plan
    clock = Clock()
    events: list = []
    opts = MonitorOptions(lost_after_s=3.0, stuck_after_s=30.0, max_cross_track_m=50.0)
    monitor = Monitor(plan, links, terrain, opts, events.append, clock=clock)
    return plan, links, clock, monitor, events


def kinds(events, alarm=None) -> list[tuple[str, str]]:
    return [(e.vehicle, e.kind) for e in events if alarm is None or e.alarm is alarm]


def on_leg(pv, seq: int, frac: float, off_m: float = 0.0):
    """lat, lon a fraction of the way along the leg to item ``seq``, ``off_m`` to its side."""
    a = pv.items[seq - 1] if pv.items[seq - 1].lat_deg else pv.items[0]
    b = pv.items[seq]
    lat = a.lat_deg + frac * (b.lat_deg - a.lat_deg)
    lon = a.lon_deg + frac * (b.lon_deg - a.lon_deg)
    # Perpendicular offset, roughly: metres to degrees.
    dlat, dlon = b.lat_deg - a.lat_deg, (b.lon_deg - a.lon_deg) * math.cos(math.radians(lat))
    norm = math.hypot(dlat, dlon) or 1.0
    return (lat - dlon / norm * off_m / 111_320.0,
            lon + dlat / norm * off_m / 111_320.0 / math.cos(math.radians(lat)))


def test_monitor_lost_and_heard_again(watch):
    plan, links, clock, monitor, events = watch
    for k in range(3):
        clock.t += 1.0
        for v in plan.vehicles:
            flying(links, v.name, clock.t, *on_leg(v, 4, 0.1 * k), 600, 10.0 * k, 4)
        monitor.step()
    assert kinds(events).count(("uav1", "heard")) == 1 and ("uav1", "takeoff") in kinds(events)
    clock.t += 3.5   # uav2 goes on talking, uav1 is silent
    flying(links, "uav2", clock.t, *on_leg(plan.vehicles[1], 4, 0.5), 600, 40.0, 4)
    monitor.step()
    lost = [e for e in events if e.kind == "lost" and e.alarm]
    assert [e.vehicle for e in lost] == ["uav1"] and "no heartbeat for 3.5 s" in lost[0].message
    monitor.step()
    assert len([e for e in events if e.kind == "lost" and e.alarm]) == 1   # raised once
    assert monitor.progress()["vehicles"][0]["state"] == "lost"
    clock.t += 1.0
    flying(links, "uav1", clock.t, *on_leg(plan.vehicles[0], 4, 0.5), 600, 60.0, 4)
    monitor.step()
    assert ("uav1", "lost") in kinds(events, alarm=False)


def test_monitor_stuck_off_route_and_visits(watch):
    plan, links, clock, monitor, events = watch
    pv = plan.vehicles[0]
    seq = next(iter(pv.task_at))  # its first task's waypoint
    for k in range(4):
        clock.t += 1.0
        flying(links, "uav1", clock.t, *on_leg(pv, seq, 0.2 + 0.1 * k), 600, 10.0 * k, seq)
        monitor.step()
    assert not [k for k in kinds(events, alarm=True) if k[0] == "uav1"]
    # Drifting 120 m off the leg: off route, then back on it.
    clock.t += 1.0
    flying(links, "uav1", clock.t, *on_leg(pv, seq, 0.7, off_m=120), 600, 50.0, seq)
    monitor.step()
    off = [e for e in events if e.kind == "off_route" and e.alarm]
    assert off and 100 < off[0].data["cross_track_m"] < 140
    clock.t += 1.0
    flying(links, "uav1", clock.t, *on_leg(pv, seq, 0.8), 600, 60.0, seq)
    monitor.step()
    assert ("uav1", "off_route") in kinds(events, alarm=False)
    # Reaching the task's item visits it.
    links.feed("uav1", mavlink.MAVLink_mission_item_reached_message(seq), clock.t)
    monitor.step()
    visited = [e for e in events if e.kind == "visited"]
    assert visited[0].data["task"] == pv.task_at[seq] and visited[0].data["how"] == "item"
    # Holding still for 40 s of its clock (and 3 s of ours): stuck; moving again clears it.
    here = on_leg(pv, seq + 1, 0.3)
    for k in range(6):
        clock.t += 1.0
        flying(links, "uav1", clock.t, *here, 600, 70.0 + 8 * k, seq + 1)
        monitor.step()
    assert ("uav1", "stuck") in kinds(events, alarm=True)
    clock.t += 1.0
    flying(links, "uav1", clock.t, *on_leg(pv, seq + 1, 0.9), 600, 130.0, seq + 1)
    monitor.step()
    assert ("uav1", "stuck") in kinds(events, alarm=False)


def test_monitor_battery_that_will_not_last(watch):
    plan, links, clock, monitor, events = watch
    pv = plan.vehicles[0]
    seq = next(iter(pv.task_at))
    for k, battery in enumerate((90, 30, 30)):
        clock.t += 1.0
        flying(links, "uav1", clock.t, *on_leg(pv, seq, 0.1 * k), 600, 10.0 * k, seq,
               battery=battery)
        monitor.step()
    alarm = [e for e in events if e.kind == "battery" and e.alarm]
    assert alarm and alarm[0].data["battery_pct"] == 30 and alarm[0].data["reserve_pct"] == 20
    # The mission's remaining flight at 3300 s per 100 %.
    togo_s = monitor.tracks["uav1"].to_go()[1]
    assert alarm[0].data["needed_pct"] == pytest.approx(100 * togo_s / 3300, abs=0.1)


def test_monitor_separation_now_and_ahead(watch):
    plan, links, clock, monitor, events = watch
    lat, lon = 36.58, -84.20
    east = 0.0005 / math.cos(math.radians(lat))   # ~45 m of longitude
    for k in range(3):
        clock.t += 1.0
        # Converging at 10 m/s each from 90 m apart: within 30 m in ~3 s of their clocks.
        flying(links, "uav1", clock.t, lat, lon - east, 600, 10.0 + k, 5, ve=10.0)
        flying(links, "uav2", clock.t, lat, lon + east, 605, 10.0 + k, 5, ve=-10.0)
        monitor.step()
    assert ("uav1", "conflict_ahead") in kinds(events, alarm=True)
    clock.t += 1.0
    flying(links, "uav1", clock.t, lat, lon - east / 5, 600, 14.0, 5, ve=10.0)
    flying(links, "uav2", clock.t, lat, lon + east / 5, 605, 14.0, 5, ve=-10.0)
    monitor.step()
    conflict = [e for e in events if e.kind == "conflict" and e.alarm]
    assert conflict and conflict[0].data["other"] == "uav2"
    assert conflict[0].data["horizontal_m"] < 30 and conflict[0].data["vertical_m"] == 5


def test_monitor_progress_json_and_live_lines(watch):
    plan, links, clock, monitor, events = watch
    pv = plan.vehicles[0]
    clock.t += 1.0
    flying(links, "uav1", clock.t, *on_leg(pv, 4, 0.5), 600, 10.0, 4)
    monitor.step()
    path = monitor.write_progress()
    doc = json.loads(path.read_text())
    assert doc["format"] == "gcs-planner-progress" and doc["plan"] == str(plan.path)
    v = doc["vehicles"][0]
    assert v["name"] == "uav1" and v["state"] == "flying" and v["current"] == 4
    assert v["position"]["relative_alt_m"] == 40 and v["battery_pct"] == 90
    assert v["distance_to_go_m"] > 1000 and v["eta_s"] > 0
    assert doc["tasks"]["total"] == len(TASKS) and doc["tasks"]["visited"] == []
    line = monitor.status_lines()[0]
    for part in ("uav1", "flying", "AUTO", "armed", "item   4/", "to go", "ETA", "bat 90%"):
        assert part in line, part
    assert not list(plan.path.glob(".progress.json*"))   # no temporary left behind
    state = state_from_progress(v)
    assert state.airborne and state.current == 4 and state.behaviour == "mission"


# -- the re-plan ------------------------------------------------------------------------------

def mid_flight(plan, *, battery: float = 80.0) -> dict[str, VehicleNow]:
    """Both vehicles in the air in AUTO, a third of the way to their second task."""
    out = {}
    for v in plan.vehicles:
        seqs = sorted(v.task_at)
        lat, lon = on_leg(v, seqs[1], 0.3)
        out[v.name] = VehicleNow(v.name, "test", airborne=True, armed=True, mode="AUTO",
                                 behaviour="mission", lat_deg=lat, lon_deg=lon,
                                 alt_amsl_m=None, current=seqs[1], item_count=len(v.items),
                                 battery_pct=battery)
    return out


def _alt(plan, terrain, states):
    for v in states.values():
        x, y = terrain.to_xy(np.array([v.lat_deg]), np.array([v.lon_deg]))
        v.alt_amsl_m = float(terrain.height(x, y)[0]) + 40.0
    return states


PROGRESS_HEAD = {"format": "gcs-planner-progress", "version": 1}


def write_progress(path, states: dict[str, VehicleNow]) -> None:
    """A progress.json as monitor writes it, of vehicles flying in AUTO."""
    path.write_text(json.dumps({**PROGRESS_HEAD, "vehicles": [
        {"name": n, "state": "flying", "airborne": True, "mode": "AUTO", "current": s.current,
         "battery_pct": s.battery_pct, "position": {"lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
                                                    "alt_amsl_m": s.alt_amsl_m}}
        for n, s in states.items()]}))


def test_replan_drop_hands_the_tasks_on_from_where_they_are(small, plan_copy, tmp_path):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    result = replan(plan, states, Changes(drop=("uav2",)))
    first = {v.name: v.tasks[0] for v in plan.vehicles}
    visited = {first["uav1"], first["uav2"]}    # items before their current ones
    assert set(result.visited) == visited
    assert result.dropped == {"uav2": "dropped (--drop)"}
    (v,) = result.vehicles
    assert v.name == "uav1" and v.changed and set(v.tasks) == set(TASKS) - visited
    # Its new mission: home, take-off, speed, the position it was found at, the route, RTL.
    assert v.set_current == 2 and v.items[2].command == mi.Command.DO_CHANGE_SPEED
    assert (v.items[3].lat_deg, v.items[3].lon_deg) == pytest.approx(
        (states["uav1"].lat_deg, states["uav1"].lon_deg), abs=1e-7)
    assert v.items[-1].command == mi.Command.NAV_RETURN_TO_LAUNCH
    assert v.resume.seq == 2 and v.resume.alt_amsl_m == states["uav1"].alt_amsl_m
    # Checked as flown from there, against the endurance its 80 % battery leaves.
    assert result.report.passed
    assert v.vehicle.max_flight_time_s == pytest.approx(0.8 * 3300)
    assert v.vehicle.reserve == pytest.approx(0.2 / 0.8)
    record = write_replan_dir(result, tmp_path / "r1")
    assert record.parent == "../out" and record.vehicles[0].set_current == 2
    assert [t.name for t in record.tasks] == result.remaining
    done = json.loads((tmp_path / "r1" / "replan.json").read_text())
    assert done["remaining"] == result.remaining and done["dropped"] == {"uav2": "dropped (--drop)"}
    assert {t["name"] for t in done["tasks"]} == set(TASKS)
    # plan.json is one PlanRecord: read back the same, a plan's keys as a plan writes them.
    from gcs_planner.plan_record import PlanRecord
    back = PlanRecord.read(tmp_path / "r1")
    assert back.vehicles == record.vehicles and back.tasks == record.tasks
    assert back.vehicles[0].resume == v.resume
    for name in ("uav1.waypoints", "uav1.plan", "checks.txt", "routes.geojson", "replan.png"):
        assert (tmp_path / "r1" / name).is_file(), name
    assert not (tmp_path / "r1" / "uav2.waypoints").exists()
    # `check` of the new directory flies it the same way, and it passes.
    assert main(["check", str(tmp_path / "r1"), "--no-plots"]) == 0
    new = load_plan_dir(tmp_path / "r1")
    assert new.parent == plan.path and new.vehicles[0].resume == v.resume


def test_replan_without_change_keeps_every_mission(small, plan_copy):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = {v.name: VehicleNow(v.name, "test", lat_deg=v.items[0].lat_deg,
                                 lon_deg=v.items[0].lon_deg, battery_pct=100.0)
              for v in plan.vehicles}
    result = replan(plan, states)
    assert not result.changed and result.report.passed
    assert [v.items for v in result.vehicles] == [v.items for v in plan.vehicles]


def test_replan_cancels_and_adds_tasks(small, plan_copy):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    base = next(t for t in plan.tasks if t.name == "t13")
    new = Task("n1", base.lat_deg + 0.002, base.lon_deg)
    cancel = [t for t in TASKS if t not in set(replan(plan, states).visited)][-1]
    result = replan(plan, states, Changes(add_tasks=(new,), cancel=(cancel,)))
    given = [t for v in result.vehicles for t in v.tasks]
    assert "n1" in given and cancel not in given and result.report.passed
    assert [t.name for t in result.tasks if t.name == "n1"] == ["n1"]


def test_replan_refuses_what_it_cannot_do(small, plan_copy):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    with pytest.raises(MissionError, match="--drop uav9: .* has no such vehicle"):
        replan(plan, states, Changes(drop=("uav9",)))
    with pytest.raises(MissionError, match="--cancel t99: .* has no such task"):
        replan(plan, states, Changes(cancel=("t99",)))
    with pytest.raises(MissionError, match="added task t04: the plan already has"):
        replan(plan, states, Changes(add_tasks=(Task("t04", 36.6, -84.2),)))
    lost = dict(states, uav2=VehicleNow("uav2", "link", lost=True))
    with pytest.raises(MissionError, match="vehicle uav2 is lost .*give --drop uav2"):
        replan(plan, lost)
    other = dict(states)
    other["uav1"].item_count = 99
    with pytest.raises(MissionError, match="uav1 holds a 99-item mission"):
        replan(plan, other)


def test_a_vehicle_on_its_way_home_is_left_out(small, plan_copy):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    states["uav2"].mode, states["uav2"].behaviour = "RTL", "return"
    result = replan(plan, states)
    assert "uav2" in result.dropped and "RTL" in result.dropped["uav2"]
    assert [v.name for v in result.vehicles] == ["uav1"]


def test_the_changed_missions_are_uploaded_with_their_set_current(small, plan_copy, tmp_path):
    from gcs_planner.mavlink import FakeAutopilot, UploadOptions

    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    result = replan(plan, states, Changes(drop=("uav2",)))
    write_replan_dir(result, tmp_path / "r1")
    with FakeAutopilot(sysid=1) as uav1:
        results = upload_changed(result, tmp_path / "r1", {"uav1": (uav1.gcs_url, 1)},
                                 UploadOptions(ack_timeout_s=0.5, heartbeat_timeout_s=5))
        assert [r.ok for r in results] == [True]
        assert uav1.current == 2 and len(uav1.mission) == len(result.vehicles[0].items)
    doc = json.loads((tmp_path / "r1" / "upload.json").read_text())
    assert doc["vehicles"][0]["vehicle"] == "uav1" and doc["vehicles"][0]["set_current"] == 2
    assert load_plan_dir(tmp_path / "r1").uploaded()["uav1"]["ok"]


# -- the commands -------------------------------------------------------------------------------

def test_replan_command_from_progress_json(small, plan_copy, capsys, tmp_path):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    progress = {**PROGRESS_HEAD, "vehicles": [{"name": n, "state": "flying", "airborne": True, "armed": True,
                              "mode": "AUTO", "current": s.current, "battery_pct": 80,
                              "items_on_vehicle": s.item_count, "plan": str(plan.path),
                              "position": {"lat_deg": s.lat_deg, "lon_deg": s.lon_deg,
                                           "alt_amsl_m": s.alt_amsl_m},
                              "visited": []} for n, s in states.items()]}
    (plan_copy / "progress.json").write_text(json.dumps(progress))
    new = tmp_path / "more.yaml"
    base = next(t for t in plan.tasks if t.name == "t13")
    new.write_text(yaml.safe_dump({"tasks": [{"name": "n1", "lat": base.lat_deg + 0.002,
                                              "lon": base.lon_deg}]}))
    assert main(["replan", str(plan_copy), "--out", str(tmp_path / "r1"), "--drop", "uav2",
                 "--add-tasks", str(new)]) == 0
    out = capsys.readouterr()
    assert "uav2       out" in out.out and "dropped uav2; added n1" in out.out
    assert "re-plan" in out.err and (tmp_path / "r1" / "plan.json").is_file()
    # Bad input: one line, exit 2, nothing written.
    assert main(["replan", str(plan_copy), "--out", str(tmp_path / "r2"), "--upload"]) == 2
    assert "--upload needs --link" in capsys.readouterr().err
    assert main(["replan", str(plan_copy), "--out", str(plan_copy)]) == 2
    assert not (tmp_path / "r2").exists()


def test_a_vehicle_short_of_battery_is_planned_again_with_a_shorter_route(small, plan_copy,
                                                                          capsys):
    # As `plan` does for endurance: its route capped at what its battery has left.
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    states["uav1"].battery_pct = 40.0
    result = replan(plan, states)
    assert result.report.passed
    assert "endurance: planning again with the route length of uav1 at most" in (
        capsys.readouterr().err)
    before = {v.name: v.remaining_before for v in result.vehicles}
    after = {v.name: v.tasks for v in result.vehicles}
    assert len(after["uav1"]) < len(before["uav1"]) and len(after["uav2"]) > len(before["uav2"])


def test_when_the_batteries_left_cannot_last_every_task(small, plan_copy, capsys, tmp_path):
    # uav2 dropped, uav1 at 50 %: however its route is cut, not all six tasks left fit.
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan, battery=50.0))
    failing = replan(plan, states, Changes(drop=("uav2",)))
    assert failing.report.failed("endurance") and not failing.left_out
    out = failing.fits_without
    assert out and set(out) < set(failing.remaining)
    # Partial: flown without them (they stay unvisited), every check passes.
    fitting = replan(plan, states, Changes(drop=("uav2",)), partial=True)
    assert fitting.report.passed and fitting.left_out == out
    (v,) = fitting.vehicles
    assert sorted(v.tasks + out) == sorted(failing.remaining)
    assert "the batteries left do not last every task; trying without" in capsys.readouterr().err
    # No more than needed: with the first of them put back, it fails again.
    back = replan(plan, states, Changes(drop=("uav2",), cancel=tuple(out[1:])))
    assert not back.report.passed
    # The command names them; --partial writes the plan, replan.json lists them.
    write_progress(tmp_path / "p.json", states)
    argv = ["replan", str(plan_copy), "--out", str(tmp_path / "r1"), "--drop", "uav2",
            "--progress", str(tmp_path / "p.json")]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert f"--cancel {','.join(out)}, or --partial" in err and not (tmp_path / "r1").exists()
    assert main([*argv, "--partial"]) == 0
    cap = capsys.readouterr()
    assert f"{len(out)} left out ({', '.join(out)})" in cap.out
    assert f"left out (no battery for them): {', '.join(out)}" in cap.err
    done = json.loads((tmp_path / "r1" / "replan.json").read_text())
    assert done["left_out"] == out
    assert main(["check", str(tmp_path / "r1"), "--no-plots"]) == 0


def test_a_dropped_vehicle_that_may_still_fly_is_traffic(small, plan_copy):
    # Nothing is sent to a dropped vehicle: one still in the air is flown on as it was last
    # seen (holding, here, at the last task it had left) against the new missions.
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    pv2 = plan.vehicle("uav2")
    seq = sorted(pv2.task_at)[-1]
    lost = states["uav2"]
    lost.mode, lost.behaviour, lost.lost, lost.silent_s = "LOITER", "hold", True, 30.0
    lost.lat_deg, lost.lon_deg = pv2.items[seq].lat_deg, pv2.items[seq].lon_deg
    _alt(plan, terrain, {"uav2": lost})
    result = replan(plan, states, Changes(drop=("uav2",)))
    assert pv2.task_at[seq] in result.vehicles[0].tasks and result.report.passed
    (warn, *_) = result.traffic
    assert warn.status == "warn" and (warn.vehicle, warn.other) == ("uav1", "uav2")
    assert warn.value < plan.mission.min_separation_m and warn.time_s > 0
    assert "if uav2 (dropped (--drop); last heard 30 s ago in LOITER) holds where it is" in (
        warn.message)
    assert warn in result.report.findings
    # On the ground when last heard: no traffic; never heard of: a warning without a place.
    lost.airborne = False
    assert replan(plan, states, Changes(drop=("uav2",))).traffic == []
    del states["uav2"]
    (unknown,) = replan(plan, states, Changes(drop=("uav2",))).traffic
    assert unknown.vehicle == "uav2" and "where it is is not known" in unknown.message


@pytest.mark.parametrize("doc, message", [
    ({"hello": 1}, "not a progress file"),
    ({**PROGRESS_HEAD, "version": 2, "vehicles": []}, "progress version 2"),
    ({**PROGRESS_HEAD, "vehicles": [{"state": "lost"}]}, "vehicles[0] needs a 'name'"),
    ({**PROGRESS_HEAD, "vehicles": [{"name": "uav1", "position": {"lat_deg": "33.2"}}]},
     "vehicle uav1: 'position'"),
    ({**PROGRESS_HEAD, "vehicles": [{"name": "uav1", "battery_pct": "full"}]},
     "'battery_pct' must be a number"),
    ({**PROGRESS_HEAD, "vehicles": [{"name": "uav1", "visited": ["t01"]}]}, "'visited'"),
])
def test_replan_refuses_a_progress_file_it_cannot_trust(plan_copy, tmp_path, capsys, doc,
                                                        message):
    """A file given as progress.json that monitor did not write is a one-line error, not
    vehicles taken as lost or at a made-up position."""
    bad = tmp_path / "other.json"
    bad.write_text(json.dumps(doc))
    assert main(["replan", str(plan_copy), "--out", str(tmp_path / "r"), "--drop", "uav2",
                 "--progress", str(bad)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(bad) in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_how_long_ago_progress_json_heard_a_vehicle():
    entry = {"name": "uav1", "last_heard_utc": "2026-01-01T00:00:00.000+00:00",
             "clock_rate": 50.0, "airborne": True, "mode": "AUTO"}
    now = state_from_progress(entry, now_unix=1767225602.0)   # 2 s later
    assert now.silent_s == pytest.approx(100.0) and now.behaviour == "mission"
    assert state_from_progress({"name": "uav1"}).silent_s is None


def test_a_leg_the_stitcher_cannot_fly_is_planned_around(small, plan_copy, monkeypatch,
                                                         capsys):
    # The planning grid may join two points through a gap the stitcher finds no safe leg
    # in; the re-plan then allocates again without that leg (here: uav1's way home from
    # the last task it was given).
    import gcs_planner.stitch as stitch
    from gcs_planner.errors import PlanningError
    from gcs_planner.fleet.replan import _penalised

    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan))
    first = replan(plan, states, Changes(drop=("uav2",)))
    last = first.vehicles[0].tasks[-1]
    home = next(v for v in plan.mission.vehicles if v.name == "uav1")
    real = stitch.stitch_routes

    def refusing(oracle, space, solution, mission, **kw):
        for k, route in enumerate(solution.routes):
            nodes = [k, *route, kw["ends"][k]]
            for a, b in zip(nodes[:-1], nodes[1:]):
                if (oracle.names[a] == f"task {last}"
                        and oracle.names[b] == f"start of vehicle {home.name}"):
                    raise PlanningError("vehicle 'uav1': no safe straight leg near ...")
        return real(oracle, space, solution, mission, **kw)

    monkeypatch.setattr(stitch, "stitch_routes", refusing)
    again = replan(plan, states, Changes(drop=("uav2",)))
    assert f"no safe straight legs along {last} -> home of uav1: planning again without " \
           "them" in capsys.readouterr().err
    assert again.vehicles[0].tasks[-1] != last and again.report.passed
    assert sorted(again.vehicles[0].tasks) == sorted(first.vehicles[0].tasks)
    # How: open routes' legs home count nowhere, so a forbidden one makes a closed problem
    # whose other legs home are free.
    d = np.arange(16.0).reshape(4, 4)
    p = _penalised(d, {(2, 1 + 4)}, K=2, closed=False)
    assert p[2, 1] >= 1e3 * d.max() and p[3, 0] == p[3, 1] == p[2, 0] == 0.0
    assert (p[:, 2:] == d[:, 2:]).all() and _penalised(d, set(), 2, False) is d
    assert _penalised(d, {(0, 3)}, 2, False)[0, 3] >= 1e3 * d.max()


def test_replan_command_writes_nothing_when_a_check_fails(small, plan_copy, capsys, tmp_path):
    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    states = _alt(plan, terrain, mid_flight(plan, battery=22.0))   # 2 % above the reserve
    write_progress(tmp_path / "p.json", states)
    rc = main(["replan", str(plan_copy), "--out", str(tmp_path / "r1"), "--drop", "uav2",
               "--progress", str(tmp_path / "p.json")])
    out = capsys.readouterr()
    assert rc == 1 and "FAIL   endurance  uav1" in out.out and "nothing written" in out.err
    assert not (tmp_path / "r1").exists()


def test_replan_command_refuses_an_out_dir_it_would_destroy(plan_copy, capsys, tmp_path):
    # OUT is replaced whole: an earlier plan directory holding the mission file of the plan
    # being re-planned would take the mission with it.
    keeper = tmp_path / "keeper"
    shutil.copytree(plan_copy, keeper)
    shutil.copy(tmp_path / "demo2.yaml", keeper / "demo2.yaml")
    doc = json.loads((plan_copy / "plan.json").read_text())
    doc["mission"] = str(keeper / "demo2.yaml")
    (plan_copy / "plan.json").write_text(json.dumps(doc))
    assert main(["replan", str(plan_copy), "--out", str(keeper)]) == 2
    assert "contains the input" in capsys.readouterr().err
    assert (keeper / "demo2.yaml").is_file()
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("mine")
    assert main(["replan", str(plan_copy), "--out", str(tmp_path / "notes")]) == 2
    assert "holds no plan.json" in capsys.readouterr().err
    assert (tmp_path / "notes" / "mine.txt").read_text() == "mine"


def test_replan_upload_sends_nothing_when_a_check_fails(small, plan_copy, capsys, tmp_path):
    # Read over the link from the vehicle itself (on the ground at its start, the plan's
    # mission on it, its battery at 24 %: 4 % above the reserve), uav2 dropped: the new
    # mission fails endurance, so nothing is written and nothing reaches the vehicle.
    from gcs_planner.mavlink import FakeAutopilot, UploadJob, upload_all

    _, _, terrain = small
    plan = load_plan_dir(plan_copy)
    pv = plan.vehicle("uav1")
    home = pv.items[0]
    with FakeAutopilot(sysid=1, home=(home.lat_deg, home.lon_deg, home.alt_m)) as uav1:
        assert all(r.ok for r in upload_all([UploadJob("uav1", uav1.gcs_url, 1,
                                                       tuple(pv.items))]))
        uav1.flight.battery_pct = 24.0
        before = list(uav1.mission)
        rc = main(["replan", str(plan_copy), "--out", str(tmp_path / "r1"), "--drop", "uav2",
                   f"--link=uav1={uav1.gcs_url}", "--upload"])
        out = capsys.readouterr()
        assert rc == 1 and "FAIL   endurance  uav1" in out.out, out.err
        assert "nothing written" in out.err and "nothing uploaded" in out.err
        assert "the batteries left last none of the 8 tasks left" in out.err
        assert not (tmp_path / "r1").exists()
        assert list(uav1.mission) == before
        # --partial: none of them flown; the mission on the ground is cleared to home.
        assert main(["replan", str(plan_copy), "--out", str(tmp_path / "r1"), "--drop",
                     "uav2", f"--link=uav1={uav1.gcs_url}", "--upload", "--partial"]) == 0
        assert "no tasks left: its mission is cleared" in capsys.readouterr().out
        assert len(uav1.mission) == 1 and uav1.mission[0].lat_deg == pytest.approx(
            home.lat_deg)


def test_monitor_command_watches_a_vehicle_and_keeps_progress(small, plan_copy, capsys):
    from gcs_planner.mavlink import FakeAutopilot

    with FakeAutopilot(sysid=1) as uav1, FakeAutopilot(sysid=2) as uav2:
        rc = main(["monitor", str(plan_copy), "--link", f"uav1={uav1.gcs_url}",
                   "--link", f"uav2={uav2.gcs_url}", "--duration", "2.5", "--json"])
    assert rc == 0
    out = capsys.readouterr()
    events = [json.loads(line) for line in out.out.splitlines()]
    assert {(e["vehicle"], e["kind"]) for e in events} >= {("uav1", "heard"), ("uav2", "heard")}
    doc = json.loads((plan_copy / "progress.json").read_text())
    assert [v["state"] for v in doc["vehicles"]] == ["waiting", "waiting"]
    assert "0/8 tasks visited" in out.err
    assert main(["monitor", str(plan_copy), "--link", "udpout:127.0.0.1:9",
                 "--lost-after", "-1"]) == 2
