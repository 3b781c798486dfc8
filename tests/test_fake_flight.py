"""The fake autopilot flies: arming, modes, AUTO along the checker's flight model, battery,
faults (gcs_planner.mavlink.fake_flight), first on an explicit clock, then over UDP."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

from gcs_planner import items as mi
from gcs_planner.mavlink import FakeAutopilot, Timing
from gcs_planner.mavlink.fake_flight import (
    AUTO_ALLOW_TAKEOFF,
    Battery,
    FakeFlight,
    FlightFaults,
    FlightOptions,
)
from gcs_planner.mavlink.link import Link, mavlink
from gcs_planner.mavlink.modes import mode_named
from gcs_planner.mission import Vehicle
from gcs_planner.missionfiles import route_items
from gcs_planner.flight import VehicleMission, fly_mission

HOME = (33.2185, -98.1580, 320.0)
SPEED, CLIMB = 10.0, 2.0


class Wp:
    def __init__(self, lat: float, lon: float, alt: float) -> None:
        self.lat_deg, self.lon_deg, self.alt_amsl_m, self.ground_m = lat, lon, alt, HOME[2]
        self.task = None


def square(side_deg: float = 0.004, alt_m: float = 40.0) -> list[mi.MissionItem]:
    """Home, take-off, speed, a square of four waypoints ~400 m a side, RTL."""
    lat, lon, g = HOME
    corners = [(lat, lon), (lat + side_deg, lon), (lat + side_deg, lon + side_deg),
               (lat, lon + side_deg), (lat, lon + side_deg / 2)]
    return route_items([Wp(a, b, g + alt_m) for a, b in corners], speed_mps=SPEED)


def flight(**kw) -> FakeFlight:
    opts = dict(speed_mps=SPEED, climb_rate_mps=CLIMB)
    opts.update(kw)
    f = FakeFlight(home=HOME, options=FlightOptions(**opts), now=0.0)
    f.set_mission(square())
    return f


def mode(name: str) -> int:
    return mode_named("ardupilot", name).custom_mode


def run(f: FakeFlight, until_s: float, step_s: float = 0.5) -> list:
    """Advance the clock (speed-up 1) to ``until_s``; every message the flight emitted."""
    out = []
    t = f._wall
    while t < until_s:
        t = min(t + step_s, until_s)
        f.update(t)
        out += f.take_messages()
    return out


def reached(msgs) -> list[int]:
    return [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]


def texts(msgs) -> list[str]:
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def checker_path(items):
    return fly_mission(VehicleMission("u", items), FakeFlight(home=HOME).terrain,
                       Vehicle("u", HOME[0], HOME[1], speed_mps=SPEED, climb_rate_mps=CLIMB))


def test_qgc_start_sequence_flies_the_checkers_path_and_lands():
    f = flight()
    assert f.set_mode(mode("GUIDED")) and f.arm(True) and f.armed and not f.airborne
    assert f.mission_start() and f.mode.name == "AUTO" and f.airborne
    path = checker_path(f.items)
    msgs = []
    for t in np.linspace(0, path.duration_s * 0.9, 25)[1:]:
        msgs += run(f, t)
        want = (np.interp(t, path.t_s, path.x_m), np.interp(t, path.t_s, path.y_m),
                np.interp(t, path.t_s, path.z_m))
        assert (f.x, f.y, f.z) == pytest.approx(want, abs=1e-6)
    msgs += run(f, path.duration_s + 2)
    # Every item reached once, in order, DO_CHANGE_SPEED (2) as it is passed.
    assert reached(msgs) == list(range(1, len(f.items)))
    assert not f.airborne and not f.armed and f.mission_complete
    assert "Mission complete" in texts(msgs)
    assert f.current == len(f.items) - 1
    mc = f.mission_current()
    assert (mc.total, mc.mission_state) == (len(f.items) - 1, mavlink.MISSION_STATE_COMPLETE)
    assert (f.x, f.y) == pytest.approx((path.x_m[-1], path.y_m[-1]))
    assert f.flight_s == pytest.approx(path.duration_s, abs=0.6)


def test_arming_and_auto_follow_ardupilot():
    f = flight()
    assert f.set_mode(mode("AUTO"))
    assert not f.arm(True) and "Arm: Mode not armable" in texts(f.take_messages())
    assert f.set_mode(mode("LOITER")) and f.arm(True)
    # Armed on the ground, AUTO waits for the throttle (MISSION_START here) ...
    assert f.set_mode(mode("AUTO")) and not f.airborne
    run(f, 5.0)
    assert not f.airborne and f.current == 0
    # ... unless AUTO_OPTIONS lets it take off without.
    g = flight(auto_options=AUTO_ALLOW_TAKEOFF)
    assert g.arm(True) and g.set_mode(mode("AUTO")) and g.airborne
    # A mission without a take-off item is refused on the ground when armed.
    h = FakeFlight(home=HOME, now=0.0)
    items = square()
    h.set_mission([items[0]] + [it.with_seq(i) for i, it in enumerate(items[2:], start=1)])
    assert h.arm(True) and not h.mission_start()
    assert "Auto: Missing Takeoff Cmd" in texts(h.take_messages())
    # No mission at all: AUTO refused; unknown mode numbers refused.
    assert not FakeFlight(home=HOME).set_mode(mode("AUTO")) and not f.set_mode(99)


def test_disarm_in_the_air_needs_the_force_code_and_drops_it():
    f = flight()
    f.arm(True)
    f.mission_start()
    run(f, 60.0)
    assert not f.arm(False) and f.armed
    assert f.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0, 21196, 0, 0]) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert f.crashed and not f.airborne and f.z == HOME[2]


def test_set_current_while_flying_goes_straight_there():
    f = flight()
    f.arm(True)
    f.mission_start()
    run(f, 40.0)                                  # on the way to item 3
    here = (f.x, f.y)
    assert f.current == 3 and f.set_current(6)
    assert f.current == 6
    target = f.terrain.to_xy(np.array([f.items[6].lat_deg]), np.array([f.items[6].lon_deg]))
    run(f, 41.0)
    heading = np.arctan2(f.y - here[1], f.x - here[0])
    want = np.arctan2(target[1][0] - here[1], target[0][0] - here[0])
    assert heading == pytest.approx(want, abs=1e-3)
    msgs = run(f, 400.0)
    assert reached(msgs)[0] == 6 and 3 not in reached(msgs)


def test_mission_uploaded_in_flight_finishes_the_current_item_first():
    f = flight()
    f.arm(True)
    f.mission_start()
    run(f, 40.0)
    old_target = f.items[3]
    assert f.current == 3
    # A new mission: item 3 moved 2 km east.
    new = list(f.items)
    new[3] = mi.MissionItem(3, 3, 16, HOME[0] + 0.001, HOME[1] + 0.02, 40.0)
    f.set_mission(new)
    assert f.items == new
    t, at_reached = 40.0, None
    while at_reached is None and t < 200:
        t += 0.1
        f.update(t)
        if 3 in reached(f.take_messages()):
            at_reached = (f.x, f.y)
    # It reached the old item 3 (the command in progress), not the new one ...
    ox, oy = f.terrain.to_xy(np.array([old_target.lat_deg]), np.array([old_target.lon_deg]))
    assert at_reached == pytest.approx((ox[0], oy[0]), abs=SPEED * 0.1 + 1e-6)
    assert f.current == 4                      # ... then carries on with the new items
    # A set-current to 3 turns it to the new item 3 at once.
    here = f.x
    f.set_current(3)
    run(f, t + 10.0)
    nx, _ = f.terrain.to_xy(np.array([new[3].lat_deg]), np.array([new[3].lon_deg]))
    assert f.current == 3 and f.x > here and nx[0] > ox[0] + 1000


def test_rtl_land_and_loiter_modes():
    f = flight()
    f.arm(True)
    f.mission_start()
    run(f, 60.0)
    assert f.set_mode(mode("LOITER"))
    held = (f.x, f.y, f.z)
    run(f, 80.0)
    assert (f.x, f.y, f.z) == held and f.airborne and not f.mission_running
    assert f.set_mode(mode("AUTO"))           # resumes at the current item
    msgs = run(f, 90.0)
    assert f.mission_running and (f.x, f.y) != held[:2]
    assert f.command(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, [0] * 4) == mavlink.MAV_RESULT_ACCEPTED
    msgs = run(f, 400.0)
    assert not reached(msgs)                  # RTL mode is not the mission
    hx, hy = f.terrain.to_xy(np.array([HOME[0]]), np.array([HOME[1]]))
    assert (f.x, f.y) == pytest.approx((hx[0], hy[0]), abs=0.01) and not f.armed
    g = flight()
    g.arm(True)
    g.mission_start()
    run(g, 60.0)
    spot = (g.x, g.y)
    assert g.set_mode(mode("LAND"))
    run(g, 200.0)
    assert (g.x, g.y) == pytest.approx(spot, abs=0.01) and not g.airborne and not g.armed


def test_battery_drains_with_flight_time_and_the_failsafe_returns_home():
    f = flight(battery=Battery(endurance_s=200.0, low_pct=20.0))
    f.arm(True)
    f.mission_start()
    run(f, 100.0)
    assert f.battery_pct == pytest.approx(100 - 100 * f.flight_s / 200.0, abs=0.6)
    st = f.sys_status()
    assert st.battery_remaining == round(f.battery_pct) and 14_000 < st.voltage_battery < 16_800
    assert st.current_battery > 0
    msgs = run(f, 170.0)
    assert f.mode.name == "RTL" and any("Battery 1 is low" in t for t in texts(msgs))
    assert f.heartbeat(2, 3).system_status == mavlink.MAV_STATE_CRITICAL


def test_battery_failure_halves_the_charge_and_triples_the_drain():
    f = flight(battery=Battery(endurance_s=1000.0, low_pct=5.0),
               faults=FlightFaults(battery_fail_at_s=50.0))
    f.arm(True)
    f.mission_start()
    run(f, 40.0)
    before, t0 = f.battery_pct, f.flight_s
    run(f, 60.0)
    left_at_fail = before - 100 * (50.0 - t0) / 1000
    want = left_at_fail * 0.5 - 3 * 100 * (f.flight_s - 50.0) / 1000
    assert f.battery_pct == pytest.approx(want, abs=0.3)


def test_lost_link_and_gps_drift_faults():
    f = flight(faults=FlightFaults(lost_at_s=30.0, gps_drift_mps=2.0, gps_drift_at_s=10.0))
    clean = flight()
    for v in (f, clean):
        v.arm(True)
        v.mission_start()
        run(v, 25.0)
    assert not f.lost
    run(f, 40.0)
    run(clean, 40.0)
    assert f.lost and (f.x, f.y) == (clean.x, clean.y)   # it flies on, silent
    lat, lon = f.reported_latlon()
    x, y = f.terrain.to_xy(np.array([lat]), np.array([lon]))
    drift = math.hypot(x[0] - f.x, y[0] - f.y)
    assert drift == pytest.approx(2.0 * (f.flight_s - 10.0), rel=1e-6)


def test_speedup_runs_the_vehicle_clock_faster():
    f = flight(speedup=50.0)
    f.arm(True)
    f.mission_start()
    f.update(2.0)
    assert f.sim_s == pytest.approx(100.0)
    assert f.global_position().time_boot_ms == 100_000
    assert f.position_period_s() == pytest.approx(1 / 50)


def test_px4_takes_off_when_armed_in_mission_and_numbers_without_home():
    f = FakeFlight(firmware="px4", home=HOME, options=FlightOptions(speed_mps=SPEED), now=0.0)
    f.set_mission(square())
    assert f.set_mode(mode_named("px4", "MISSION").custom_mode) and f.arm(True) and f.airborne
    msgs = run(f, 20.0)
    assert reached(msgs)[0] == 0          # the take-off is PX4's item 0
    assert f.mission_current().seq == f.current - 1


# -- over UDP ---------------------------------------------------------------------------------

TIMING = Timing(rerequest_s=0.2, cancel_s=1.0, telemetry_s=0.2)


def command(link: Link, target: int, cmd: int, *params: float) -> None:
    p = list(params) + [0.0] * (7 - len(params))
    link.send(mavlink.MAVLink_command_long_message(target, 1, cmd, 0, *p))


def test_flies_over_udp_at_x50_and_serves_a_second_output():
    from gcs_planner.mavlink import upload_mission

    out = Link("udpin:127.0.0.1:0", source_system=254, source_component=190)
    port = out.local_address[1]
    with FakeAutopilot(timing=TIMING, home=HOME, flight=FlightOptions(
            speedup=50.0, speed_mps=SPEED, climb_rate_mps=CLIMB),
            outputs=[f"udpout:127.0.0.1:{port}"]) as v:
        items = square()
        upload_mission(v.gcs_url, items)
        with Link(v.gcs_url, source_system=255, source_component=190) as gcs:
            gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            gcs.send(mavlink.MAVLink_set_mode_message(1, 1, mode("GUIDED")))
            command(gcs, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            command(gcs, 1, mavlink.MAV_CMD_MISSION_START)
            seen, acks, positions = [], [], []
            end = time.monotonic() + 15.0
            while time.monotonic() < end and not (seen and seen[-1] == len(items) - 1):
                for m in gcs.read(0.05):
                    kind = m.get_type()
                    if kind == "MISSION_ITEM_REACHED":
                        seen.append(m.seq)
                    elif kind == "COMMAND_ACK":
                        acks.append((m.command, m.result))
                    elif kind == "GLOBAL_POSITION_INT":
                        positions.append(m)
        assert (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED) in acks
        assert (mavlink.MAV_CMD_MISSION_START, mavlink.MAV_RESULT_ACCEPTED) in acks
        assert seen == list(range(1, len(items)))
        # Positions about one per vehicle second, and they moved along the square.
        times = np.array([p.time_boot_ms for p in positions]) / 1000.0
        assert np.median(np.diff(times)) == pytest.approx(1.0, rel=0.5)
        assert max(p.relative_alt for p in positions) == pytest.approx(40_000, abs=50)
        # The second output heard the same vehicle without ever sending to it.
        other = [m for m in out.read(0.5) if m.get_srcSystem() == 1]
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT"} <= {m.get_type() for m in other}
        state = v.state()
        assert not state["armed"] and state["mission_complete"]
    out.close()


def test_a_lost_vehicle_goes_silent_and_counts_what_is_sent_to_it():
    with FakeAutopilot(timing=TIMING, home=HOME, flight=FlightOptions(
            speedup=50.0, faults=FlightFaults(lost_at_s=20.0))) as v:
        from gcs_planner.mavlink import upload_mission

        upload_mission(v.gcs_url, square())
        with Link(v.gcs_url, source_system=255, source_component=190) as gcs:
            gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            command(gcs, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            command(gcs, 1, mavlink.MAV_CMD_MISSION_START)
            end = time.monotonic() + 5.0
            while not v.state()["lost"] and time.monotonic() < end:
                gcs.read(0.05)
            assert v.state()["lost"]
            gcs.read(0.2)
            assert gcs.read(0.5) == []                      # silent
            command(gcs, 1, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # not addressed
            time.sleep(0.3)
        assert v.heard_while_lost == 1 and v.state()["mode"] == "AUTO"


def test_cli_flies_logs_and_loses_its_radio(capsys):
    import socket
    import threading

    from gcs_planner.cli import main
    from gcs_planner.mavlink import upload_mission

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"udpout:127.0.0.1:{port}"

    def fly() -> None:
        upload_mission(url, square())
        with Link(url, source_system=255, source_component=190) as gcs:
            gcs.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            gcs.send(mavlink.MAVLink_set_mode_message(1, 1, mode("GUIDED")))
            command(gcs, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            command(gcs, 1, mavlink.MAV_CMD_MISSION_START)
            gcs.read(0.5)

    t = threading.Thread(target=fly)
    t.start()
    code = main(["fake-autopilot", "--listen", f"udpin:127.0.0.1:{port}", "--duration", "5",
                 "--home", f"{HOME[0]},{HOME[1]},{HOME[2]}", "--speedup", "100",
                 "--speed", "10", "--lost-at", "30"])
    t.join()
    err = capsys.readouterr().err
    assert code == 0
    for line in ("x100", "mission received", "armed", "mode AUTO", "took off",
                 "item 3", "landed", "mission complete"):
        assert line in err, line
    assert re.search(r"fault: radio silent after (\d+) s of flight", err)


def test_mavsdk_arms_starts_and_follows_the_flight():
    """MAVSDK (an independent client) arms, starts the mission and reads the flight back:
    flight mode, in-air, mission progress, position, battery."""
    pytest.importorskip("mavsdk.plugins.mission_raw")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import FlightMode, Telemetry

    from gcs_planner.mavlink.mavsdk_ref import MavsdkClient

    # MAVSDK's start_mission switches to AUTO only: ArduCopter then waits for the throttle
    # unless AUTO_OPTIONS lets it take off without (bit 1), as on a vehicle flown this way.
    with FakeAutopilot(home=HOME, flight=FlightOptions(
            speedup=50.0, speed_mps=SPEED, climb_rate_mps=CLIMB,
            auto_options=AUTO_ALLOW_TAKEOFF)) as v, MavsdkClient(v.gcs_url) as sdk:
        items = square()
        sdk.upload(items)
        action, tel = Action(sdk._system), Telemetry(sdk._system)
        action.arm()
        sdk.mission_raw.start_mission()
        seen, end = [], time.monotonic() + 15.0
        while time.monotonic() < end:
            progress = sdk.mission_raw.mission_progress()
            seen.append((tel.flight_mode(), tel.in_air(), progress.current,
                         tel.position().relative_altitude_m, tel.battery().remaining_percent))
            if seen[-1][2] == progress.total and not seen[-1][1]:
                break
            time.sleep(0.1)
    flying = [s for s in seen if s[1]]
    assert flying and all(s[0] == FlightMode.MISSION for s in flying)
    assert max(s[3] for s in flying) == pytest.approx(40.0, abs=0.1)
    currents = [s[2] for s in seen]
    assert currents == sorted(currents) and currents[-1] == len(items)   # finished
    assert flying[-1][4] < flying[0][4] <= 100
