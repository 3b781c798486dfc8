"""Mission upload over real UDP on 127.0.0.1 against fake autopilots (ports chosen by the OS).

The fake vehicles run ArduPilot's protocol with its timers scaled by 0.2 (re-request after
0.2 s, cancel after 1.6 s, heartbeat at 5 Hz) and the uploader's ack timeout is 0.3 s, so
lossy links finish in seconds; the protocol paths exercised are the same as with the real
timings.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import random
import socket
import threading
import time
from dataclasses import replace

import pytest

from gcs_planner import storage
from gcs_planner.cli import main
from gcs_planner.errors import GcsPlannerError, LinkError, MissionFileError
from gcs_planner.missionfiles import read_mission_file, read_waypoints, write_plan, write_waypoints
from gcs_planner.items import Command, Frame, MissionItem
from gcs_planner.mavlink import (
    FakeAutopilot,
    Faults,
    Timing,
    UploadJob,
    UploadOptions,
    download_mission,
    prepare_items,
    upload_all,
    upload_mission,
)
from gcs_planner.mavlink.fake_autopilot import FaultyLink
from gcs_planner.mavlink.link import Link, compare_items, mavlink
from gcs_planner.plan_record import PlanRecord, VehicleRecord
from gcs_planner.progress import ProgressGroup

FAST = Timing(rerequest_s=0.2, cancel_s=1.6, telemetry_s=0.2)
OPT = UploadOptions(ack_timeout_s=0.3, retries=5, heartbeat_timeout_s=3.0)


def fake(**kw) -> FakeAutopilot:
    kw.setdefault("timing", FAST)
    return FakeAutopilot("udpin:127.0.0.1:0", **kw)


def assert_stored(vehicle: FakeAutopilot, items: list[MissionItem]) -> None:
    """The vehicle stores every item as its firmware keeps it (:mod:`gcs_planner.storage`):
    lat/lon to 1e-7 deg, altitude to 0.01 mm, the same params."""
    got = vehicle.mission
    assert len(got) == len(items)
    kept = storage.stored_items(items, vehicle.firmware, storage.is_plane(vehicle.mav_type))
    for a, b in zip(kept, got):
        assert (a.seq, a.frame, a.command, a.autocontinue) == (b.seq, b.frame, b.command,
                                                                b.autocontinue)
        assert abs(a.lat_deg - b.lat_deg) <= 0.5e-7 + 1e-12
        assert abs(a.lon_deg - b.lon_deg) <= 0.5e-7 + 1e-12
        assert abs(a.alt_m - b.alt_m) <= 1e-5
        for k in (1, 2, 3, 4):
            assert getattr(b, f"param{k}") == pytest.approx(getattr(a, f"param{k}"), rel=1e-6,
                                                            nan_ok=True)


# -- preparing items ------------------------------------------------------------------------

def test_px4_drops_home_and_shifts_sequence_and_jumps(make_mission):
    items = make_mission(4)
    jump = MissionItem(seq=len(items), frame=Frame.MISSION, command=Command.DO_JUMP,
                       param1=2.0, param2=3.0)
    items = items + [jump]
    px4 = prepare_items(items, "px4")
    assert len(px4) == len(items) - 1
    assert [it.seq for it in px4] == list(range(len(px4)))
    assert px4[0].command == items[1].command and px4[0].lat_deg == items[1].lat_deg
    assert px4[-1].command == Command.DO_JUMP and px4[-1].param1 == 1.0 and px4[-1].param2 == 3.0
    assert prepare_items(items, "ardupilot") == items


def test_prepare_rejects_bad_sequences_and_jumps(make_mission):
    items = make_mission(3)
    with pytest.raises(MissionFileError, match="seq"):
        prepare_items([items[0], items[2]], "ardupilot")
    bad_jump = MissionItem(seq=len(items), frame=Frame.MISSION, command=Command.DO_JUMP, param1=0)
    with pytest.raises(MissionFileError, match="DO_JUMP"):
        prepare_items(items + [bad_jump], "px4")
    with pytest.raises(MissionFileError, match="no mission items"):
        prepare_items([], "ardupilot")


def test_compare_items_precision():
    a = MissionItem(seq=1, frame=3, command=16, lat_deg=33.12345678, lon_deg=-98.1, alt_m=60.5)
    assert compare_items(a, MissionItem(seq=1, frame=6, command=16, lat_deg=33.1234568,
                                        lon_deg=-98.1, alt_m=60.504)) is None
    assert "latitude" in compare_items(a, MissionItem(seq=1, frame=3, command=16,
                                                      lat_deg=33.1234569, lon_deg=-98.1,
                                                      alt_m=60.5))
    assert "altitude" in compare_items(a, MissionItem(seq=1, frame=3, command=16,
                                                      lat_deg=33.12345678, lon_deg=-98.1,
                                                      alt_m=60.52))
    assert "frame" in compare_items(a, MissionItem(seq=1, frame=0, command=16,
                                                   lat_deg=33.12345678, lon_deg=-98.1,
                                                   alt_m=60.5))


# -- loopback uploads -----------------------------------------------------------------------

def _upload_k(make_mission, k: int, faults: Faults, n_waypoints: int = 20):
    vehicles = [fake(sysid=i + 1, faults=Faults(**{**faults.__dict__, "seed": i}))
                for i in range(k)]
    missions = [make_mission(n_waypoints, vehicle=i) for i in range(k)]
    with contextlib.ExitStack() as stack:
        for v in vehicles:
            stack.enter_context(v)
        jobs = [UploadJob(f"uav{i + 1}", v.gcs_url, v.sysid, tuple(m))
                for i, (v, m) in enumerate(zip(vehicles, missions))]
        t0 = time.monotonic()
        results = upload_all(jobs, OPT, progress=False)
        elapsed = time.monotonic() - t0
        for r, v, m in zip(results, vehicles, missions):
            assert r.ok, r.error
            assert r.verified and r.firmware == "ardupilot" and r.items == len(m)
            assert_stored(v, m)
        # An independent download reads the same mission back (home = the vehicle's own).
        got = download_mission(vehicles[0].gcs_url, sysid=1, options=OPT)
        assert got[0].lat_deg == pytest.approx(vehicles[0].home_lat_deg, abs=1e-7)
        m = storage.stored_items(missions[0], "ardupilot")
        assert [compare_items(a, b) for a, b in zip(m[1:], got[1:])] == [None] * (len(m) - 1)
    return results, elapsed


def test_three_vehicles_at_once_read_back_identical(make_mission):
    results, elapsed = _upload_k(make_mission, 3, Faults())
    assert all(r.acked for r in results)
    assert elapsed < 5.0  # concurrent: about one heartbeat wait, not three


def test_over_capacity_is_a_clear_no_space_error(make_mission):
    items = make_mission(30)
    with fake(capacity=10) as v:
        with pytest.raises(LinkError) as err:
            upload_mission(v.gcs_url, items, sysid=1, vehicle="uav1", options=OPT)
    msg = str(err.value)
    assert "MAV_MISSION_NO_SPACE" in msg and "uav1" in msg and f"{len(items)} items" in msg
    assert v.mission == []


def _free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port the OS just handed out (and took back) on 127.0.0.1."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dead_link_times_out_in_the_configured_time(make_mission):
    link = f"udpout:127.0.0.1:{_free_port()}"
    opt = UploadOptions(heartbeat_timeout_s=0.8)
    t0 = time.monotonic()
    with pytest.raises(LinkError) as err:
        upload_mission(link, make_mission(3), sysid=1, vehicle="uav1", options=opt)
    assert 0.8 <= time.monotonic() - t0 < 2.5
    assert "no HEARTBEAT" in str(err.value) and link in str(err.value)


def test_vehicle_that_never_answers_times_out_with_a_message(make_mission):
    opt = UploadOptions(ack_timeout_s=0.2, retries=2, attempts=2, heartbeat_timeout_s=3)
    with fake(faults=Faults(never_answer=True)) as v:
        t0 = time.monotonic()
        with pytest.raises(LinkError) as err:
            upload_mission(v.gcs_url, make_mission(3), sysid=1, vehicle="uav1", options=opt)
        waited = time.monotonic() - t0
    # heartbeat (<= 1 s) + 2 attempts x 3 tries x 0.2 s
    assert waited < 1.2 + 2 * 3 * 0.2 + 1.0
    assert "MISSION_COUNT" in str(err.value) and "uav1" in str(err.value)


def test_lost_final_ack_is_confirmed_by_download(make_mission):
    class LosesFinalAck(FakeAutopilot):
        def _ack(self, gcs, result, mission_type=0):
            if result == mavlink.MAV_MISSION_ACCEPTED and self.uploads_completed == 1:
                return  # the one ACCEPTED ArduPilot sends never arrives
            super()._ack(gcs, result, mission_type)

    items = make_mission(6)
    with LosesFinalAck("udpin:127.0.0.1:0", timing=FAST) as v:
        r = upload_mission(v.gcs_url, items, options=OPT)
    assert r.ok and r.verified and not r.acked
    assert_stored(v, items)


def test_late_copy_of_our_count_restarting_the_upload_is_served(make_mission, monkeypatch):
    """A duplicated MISSION_COUNT delivered after the final ACK restarts the transfer on the
    vehicle (ArduPilot does), which then answers the verification download with DENIED: the
    uploader serves the items it requests again and verifies the mission it ends with."""
    from gcs_planner.mavlink.upload import VehicleSession, prepare_items

    items = make_mission(12)
    sent = len(prepare_items(items, "ardupilot"))
    download = VehicleSession.download

    def after_a_late_count(self, *args, **kw):
        self._send(mavlink.MAVLink_mission_count_message(self.sysid, self.compid, sent, 0))
        time.sleep(0.1)  # the vehicle is receiving again when the list request comes
        return download(self, *args, **kw)

    monkeypatch.setattr(VehicleSession, "download", after_a_late_count)
    with fake() as v:
        r = upload_mission(v.gcs_url, items, options=OPT)
        assert r.ok and r.verified
        assert v.uploads_completed == 2  # ours, then the one its late count started
        assert_stored(v, items)


def test_px4_vehicle_gets_the_mission_without_home(make_mission):
    items = make_mission(8)
    with fake(firmware="px4") as v:
        r = upload_mission(v.gcs_url, items, options=OPT)
        assert r.firmware == "px4" and r.items == len(items) - 1 and r.verified
        assert_stored(v, prepare_items(items, "px4"))


def test_ardupilot_centimetre_altitudes_are_one_count_in_the_upload_line(make_mission):
    # make_mission writes millimetres (60.123 m above ground): ArduPilot keeps whole cm
    items = make_mission(30)
    with fake(firmware="ardupilot") as v:
        r = upload_mission(v.gcs_url, items, options=OPT)
    assert r.verified
    changed = [it for it in items[1:]
               if abs(storage.stored(it, "ardupilot").item.alt_m - it.alt_m) > 1e-4]
    assert r.centimetre_altitudes == len(changed) > 10
    assert 0.0 < r.max_altitude_change_m < 0.01
    assert not any("altitude" in n for n in r.normalised)
    assert (f"{len(changed)} altitudes kept in whole centimetres (changed by up to "
            f"{100 * r.max_altitude_change_m:.1f} cm)") in r.line()
    assert "stored as" not in r.line()
    with fake(firmware="px4") as v:
        r = upload_mission(v.gcs_url, items, options=OPT)
    assert r.verified and r.centimetre_altitudes == 0 and "centimetres" not in r.line()


def test_clear_and_set_current(make_mission):
    items = make_mission(5)
    opt = UploadOptions(ack_timeout_s=0.3, heartbeat_timeout_s=3, clear_first=True,
                        set_current=True)
    with fake() as v:
        upload_mission(v.gcs_url, items, options=OPT)
        with Link(v.gcs_url, source_system=255, source_component=190) as gcs:
            gcs.send(mavlink.MAVLink_mission_set_current_message(1, 1, 3))
            deadline = time.monotonic() + 2
            while v.current != 3 and time.monotonic() < deadline:
                gcs.read(0.05)
        assert v.current == 3
        r = upload_mission(v.gcs_url, items[:4], options=opt)
        # Asked for item 0 (home), ArduPilot restarts the mission at item 1.
        assert r.ok and v.current == 1 and len(v.mission) == 4


def test_shared_link_reaches_only_the_named_sysid(make_mission):
    """Two vehicles behind one GCS port (as behind MAVProxy): each gets only its mission."""
    port = _free_port()
    link = f"udpin:127.0.0.1:{port}"
    m1, m2 = make_mission(5, vehicle=0), make_mission(7, vehicle=1)
    v1 = FakeAutopilot(f"udpout:127.0.0.1:{port}", sysid=1, timing=FAST)
    v2 = FakeAutopilot(f"udpout:127.0.0.1:{port}", sysid=2, timing=FAST)
    with v1, v2:
        r = upload_mission(link, m2, sysid=2, vehicle="uav2", options=OPT)
        assert r.ok
        assert v1.mission == [] and len(v2.mission) == len(m2)
        results = upload_all([UploadJob("uav1", link, 1, tuple(m1)),
                              UploadJob("uav2", link, 2, tuple(m2))], OPT, progress=False)
        assert [x.ok for x in results] == [True, True]
        assert_stored(v1, m1)
        assert_stored(v2, m2)


def test_wrong_sysid_names_the_vehicles_heard(make_mission):
    with fake(sysid=7) as v:
        with pytest.raises(LinkError, match="sysid 7"):
            upload_mission(v.gcs_url, make_mission(2), sysid=3, vehicle="uav3",
                           options=UploadOptions(heartbeat_timeout_s=1.5))


# -- signing --------------------------------------------------------------------------------

def test_signed_vehicle_accepts_signed_uploader_and_refuses_others(make_mission):
    key, other = bytes(range(32)), bytes(range(1, 33))
    items = make_mission(5)
    quick = dict(ack_timeout_s=0.2, retries=2, attempts=1, heartbeat_timeout_s=3)
    with fake(signing_key=key) as v:
        with pytest.raises(LinkError, match="MISSION_COUNT"):
            upload_mission(v.gcs_url, items, options=UploadOptions(**quick))
        with pytest.raises(LinkError):
            upload_mission(v.gcs_url, items, options=UploadOptions(**quick, signing_key=other))
        assert v.mission == [] and v.bad_frames > 0
        r = upload_mission(v.gcs_url, items, options=UploadOptions(**quick, signing_key=key))
        assert r.ok and r.verified
        assert_stored(v, items)
    # A signing uploader does not trust an unsigned vehicle either.
    with fake() as v:
        with pytest.raises(LinkError, match="same key"):
            upload_mission(v.gcs_url, items, options=UploadOptions(
                **{**quick, "heartbeat_timeout_s": 1.0}, signing_key=key))


# -- garbage --------------------------------------------------------------------------------

def _garbage(rng: random.Random, mav: mavlink.MAVLink) -> bytes:
    """Random bytes, truncated or corrupted frames, and valid frames from strangers."""
    kind = rng.randrange(4)
    if kind == 0:
        return rng.randbytes(rng.randrange(1, 300))
    frame = bytearray(mavlink.MAVLink_mission_item_int_message(
        rng.randrange(256), 1, rng.randrange(2000), rng.randrange(50), rng.randrange(65536),
        0, 1, rng.random(), math.nan, 0, 0, rng.randrange(-2**31, 2**31),
        rng.randrange(-2**31, 2**31), rng.random() * 1e6).pack(mav))
    if kind == 1:
        return bytes(frame[:rng.randrange(1, len(frame))])
    if kind == 2:
        frame[rng.randrange(len(frame))] ^= 0xFF
        return bytes(frame) + rng.randbytes(rng.randrange(20))
    return bytes(frame)  # valid CRC, from a random system to a random target


def test_random_datagrams_leave_both_sides_working(make_mission):
    rng = random.Random(5)
    items = make_mission(15)
    with fake() as v:
        r0 = upload_mission(v.gcs_url, items, options=OPT)
        assert r0.ok
        # 1,000 datagrams at the vehicle from a stranger (sysid 77).
        stranger = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(1000):
                s.sendto(_garbage(rng, stranger), ("127.0.0.1", v.port))
                time.sleep(0.0002)  # paced so the kernel delivers them, not drops them
            time.sleep(0.2)
        assert v.bad_frames > 500
        # 1,000 at an uploader listening with udpin, while it uploads to a vehicle.
        port = _free_port()
        v2 = FakeAutopilot(f"udpout:127.0.0.1:{port}", sysid=2, timing=FAST)
        with v2, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            def spray() -> None:
                for _ in range(1000):
                    s.sendto(_garbage(rng, stranger), ("127.0.0.1", port))
                    time.sleep(0.0005)

            t = threading.Thread(target=spray)
            t.start()
            r2 = upload_mission(f"udpin:127.0.0.1:{port}", items, sysid=2, options=OPT)
            t.join()
            assert r2.ok and r2.verified
            assert_stored(v2, items)
        # The first vehicle still answers, and counted the garbage it dropped.
        r1 = upload_mission(v.gcs_url, items[:5], options=OPT)
        assert r1.ok and len(v.mission) == 5


def test_faulty_link_drops_about_the_asked_fraction():
    a = FaultyLink("udpin:127.0.0.1:0", Faults(loss=0.2, seed=3), source_system=1,
                   source_component=1)
    with a, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(
            mavlink.MAVLink(None, srcSystem=9, srcComponent=1))
        got = 0
        for _ in range(20):  # in bursts the socket buffer holds
            for _ in range(50):
                s.sendto(bytes(hb), a.local_address)
            while n := len(a.read(0.02)):
                got += n
    assert 740 <= got <= 860


# -- command line ---------------------------------------------------------------------------

def test_cli_uploads_a_plan_directory_and_names_failures(tmp_path, make_mission, capsys):
    out = tmp_path / "out"
    out.mkdir()
    m1, m2 = make_mission(6, vehicle=0), make_mission(40, vehicle=1)
    write_waypoints(out / "uav1.waypoints", m1)
    write_waypoints(out / "uav2.waypoints", m2)
    (out / "plan.json").write_text(PlanRecord(
        vehicles=(VehicleRecord("uav1", sysid=4), VehicleRecord("uav2"))).to_json())
    quick = ["--ack-timeout", "0.3", "--heartbeat-timeout", "3"]
    with fake(sysid=4) as v1, fake(sysid=2, capacity=20) as v2:
        code = main(["upload", str(out), "--link", f"uav1={v1.gcs_url}",
                     "--link", f"uav2={v2.gcs_url}", *quick])
        captured = capsys.readouterr()
        assert code == 1
        lines = captured.out.strip().splitlines()
        assert len(lines) == 2
        assert lines[0].startswith("uav1: sysid 4") and "verified" in lines[0]
        assert lines[1].startswith("uav2: sysid 2") and "NO_SPACE" in lines[1]
        assert "upload failed for uav2" in captured.err
        assert_stored(v1, m1)
        # One file, one vehicle, JSON output.
        code = main(["upload", str(out / "uav1.waypoints"), "--link", v2.gcs_url,
                     "--sysid", "2", "--json", *quick])
        assert code == 0
        (res,) = json.loads(capsys.readouterr().out)
        assert res["ok"] and res["sysid"] == 2 and res["items"] == len(m1)
        assert_stored(v2, m1)


def test_cli_bad_input_exits_2(tmp_path, capsys):
    assert main(["upload", str(tmp_path / "missing"), "--link", "udpout:127.0.0.1:9"]) == 2
    assert "no such file" in capsys.readouterr().err
    key = tmp_path / "key"
    key.write_bytes(b"short")
    wp = tmp_path / "a.waypoints"
    wp.write_text("QGC WPL 110\n")
    assert main(["upload", str(wp), "--link", "udpout:127.0.0.1:9", "--signing-key",
                 str(key)]) == 2
    assert "32 raw bytes" in capsys.readouterr().err


def test_signing_key_file_formats(tmp_path):
    from gcs_planner.mavlink import load_signing_key

    raw = os.urandom(32)
    (tmp_path / "raw").write_bytes(raw)
    (tmp_path / "hex").write_text(raw.hex() + "\n")
    assert load_signing_key(tmp_path / "raw") == raw == load_signing_key(tmp_path / "hex")


@pytest.fixture(scope="module")
def demo_out(repo_root, tmp_path_factory):
    """``gcs-planner plan`` of the shipped demo mission (4 vehicles, 36-70 items each)."""
    out = tmp_path_factory.mktemp("demo") / "out"
    assert main(["plan", str(repo_root / "missions" / "jacksboro_demo.yaml"),
                 "--out", str(out)]) == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize("faults", [Faults(), Faults(loss=0.2), Faults(duplicate=0.3,
                                                                       reorder=0.3)],
                         ids=["clean", "20pct-loss", "duplicated-reordered"])
def test_demo_plan_uploads_to_four_vehicles_at_once(demo_out, faults, capsys):
    """Upload the planned demo to 4 fake vehicles at once through the CLI; read back."""
    names = [v["name"] for v in json.loads((demo_out / "plan.json").read_text())["vehicles"]]
    capsys.readouterr()
    vehicles = [fake(sysid=i + 1, faults=Faults(**{**faults.__dict__, "seed": i}))
                for i in range(len(names))]
    with contextlib.ExitStack() as stack:
        for v in vehicles:
            stack.enter_context(v)
        links = [a for n, v in zip(names, vehicles) for a in ("--link", f"{n}={v.gcs_url}")]
        code = main(["upload", str(demo_out), *links, "--ack-timeout", "0.3"])
        captured = capsys.readouterr()
        lines = captured.out.strip().splitlines()
        assert code == 0 and len(lines) == len(names), captured.out + captured.err
        for name, v, line in zip(names, vehicles, lines):
            assert line.startswith(f"{name}: sysid {v.sysid}") and "verified" in line
            assert_stored(v, read_waypoints(demo_out / f"{name}.waypoints").items)


def test_cli_uploads_only_the_vehicles_given_a_link(tmp_path, make_mission, capsys):
    out = tmp_path / "out"
    out.mkdir()
    for i in range(3):
        write_waypoints(out / f"uav{i + 1}.waypoints", make_mission(4, vehicle=i))
    with fake(sysid=2) as v:
        code = main(["upload", str(out), "--link", f"uav2={v.gcs_url}", "--ack-timeout", "0.3",
                     "--heartbeat-timeout", "3"])
        captured = capsys.readouterr()
        assert code == 0 and captured.out.startswith("uav2: sysid 2")
        assert "not uploading uav1, uav3" in captured.err
        assert len(v.mission) == len(make_mission(4, vehicle=1))
    assert main(["upload", str(out), "--link", "uav9=udpout:127.0.0.1:9"]) == 2
    assert "unknown vehicle(s) uav9" in capsys.readouterr().err


def test_unopenable_link_fails_only_its_vehicle(make_mission):
    items = make_mission(3)
    with fake() as v:
        results = upload_all([UploadJob("good", v.gcs_url, 1, tuple(items)),
                              UploadJob("bad", "udpin:no-such-host.invalid:14550", 1,
                                        tuple(items))], OPT, progress=False)
    assert results[0].ok
    assert not results[1].ok and "cannot open link" in results[1].error


def test_progress_bar_per_vehicle_on_stderr(make_mission, capsys):
    items = make_mission(60)
    with fake() as v:
        upload_mission(v.gcs_url, items, vehicle="uav7", options=OPT, progress=True)
    err = capsys.readouterr().err
    assert "uav7" in err and f"{2 * len(items)}/{2 * len(items)}" in err


@pytest.mark.parametrize("scheme", ["udp", "tcp"])
def test_sitl_style_connection_strings(scheme, make_mission):
    """``udp:HOST:PORT`` (listen, as for MAVProxy/SITL --out) and ``tcp:`` (SITL's 5760)."""
    port = _free_port(socket.SOCK_DGRAM if scheme == "udp" else socket.SOCK_STREAM)
    items = make_mission(10)
    vehicle_side = (f"udpout:127.0.0.1:{port}" if scheme == "udp"
                    else f"tcpin:127.0.0.1:{port}")
    with FakeAutopilot(vehicle_side, timing=FAST) as v:
        r = upload_mission(f"{scheme}:127.0.0.1:{port}", items, options=OPT)
        assert r.ok and r.verified
        assert_stored(v, items)


def test_cli_uploads_a_qgc_plan_file_to_px4(tmp_path, make_mission, capsys):
    items = make_mission(6)
    plan = tmp_path / "uav1.plan"
    write_plan(plan, items, firmware="px4")
    with fake(firmware="px4", sysid=3) as v:
        code = main(["upload", str(plan), "--link", v.gcs_url, "--sysid", "3",
                     "--ack-timeout", "0.3", "--heartbeat-timeout", "3"])
        out = capsys.readouterr().out
        assert code == 0 and f"{len(items) - 1} items uploaded to px4" in out
        assert_stored(v, prepare_items(read_mission_file(plan).items, "px4"))


# -- planned firmware against the HEARTBEAT ----------------------------------------------------

class RecordingAutopilot(FakeAutopilot):
    """A fake vehicle that records the type of every message addressed to it."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.received: list[str] = []

    def _handle(self, msg) -> None:
        if msg.get_srcSystem() != self.sysid and msg.get_type() != "HEARTBEAT":
            self.received.append(msg.get_type())
        super()._handle(msg)


def _plan_dir(tmp_path, missions, firmwares):
    out = tmp_path / "out"
    out.mkdir()
    entries = []
    for i, (m, fw) in enumerate(zip(missions, firmwares)):
        write_waypoints(out / f"uav{i + 1}.waypoints", m)
        entries.append(VehicleRecord(f"uav{i + 1}", sysid=i + 1, firmware=fw))
    (out / "plan.json").write_text(PlanRecord(vehicles=tuple(entries)).to_json())
    return out


def test_firmware_mismatch_fails_that_vehicle_and_sends_it_nothing(tmp_path, make_mission,
                                                                  capsys):
    m1, m2, old = make_mission(6, vehicle=0), make_mission(5, vehicle=1), make_mission(3)
    out = _plan_dir(tmp_path, [m1, m2], ["px4", "ardupilot"])
    quick = ["--ack-timeout", "0.3", "--heartbeat-timeout", "3", "--clear"]
    with RecordingAutopilot("udpin:127.0.0.1:0", sysid=1, timing=FAST) as v1, \
            fake(sysid=2) as v2:
        upload_mission(v1.gcs_url, old, options=OPT)  # what the vehicle holds before
        v1.received.clear()
        code = main(["upload", str(out), "--link", f"uav1={v1.gcs_url}",
                     "--link", f"uav2={v2.gcs_url}", *quick])
        captured = capsys.readouterr()
        assert code == 1
        line1, line2 = captured.out.strip().splitlines()
        assert line1.startswith("uav1: sysid 1") and "FAILED" in line1
        for part in ("runs ardupilot", "planned for px4", "nothing uploaded",
                     "'firmware: ardupilot' for uav1", "--allow-firmware-mismatch"):
            assert part in line1
        assert "verified" in line2 and "FAILED" not in line2
        assert "upload failed for uav1 (1 of 2" in captured.err
        # Not even the clear: the vehicle keeps its mission and saw no mission message.
        assert v1.received == [] and v1.uploads_completed == 1
        assert_stored(v1, old)
        assert_stored(v2, m2)

        code = main(["upload", str(out), "--link", f"uav1={v1.gcs_url}",
                     "--link", f"uav2={v2.gcs_url}", *quick, "--allow-firmware-mismatch"])
        captured = capsys.readouterr()
        assert code == 0, captured.out + captured.err
        line1 = captured.out.splitlines()[0]
        assert "verified" in line1 and "(mission planned for px4)" in line1
        assert "warning: vehicle uav1" in captured.err and "uploading it anyway" in captured.err
        assert_stored(v1, m1)  # as ArduPilot takes it: with home


def test_planned_firmware_matching_the_vehicle_uploads(make_mission):
    items = make_mission(6)
    with fake(firmware="px4") as v:
        r = upload_mission(v.gcs_url, items, options=OPT, planned_firmware="px4")
        assert r.ok and r.verified and r.planned_firmware == "px4"
        assert "planned for" not in r.line()
        assert_stored(v, prepare_items(items, "px4"))
    with fake() as v, pytest.raises(LinkError, match="runs ardupilot but its mission was "
                                                      "planned for px4"):
        upload_mission(v.gcs_url, items, options=OPT, planned_firmware="px4")
    with pytest.raises(GcsPlannerError, match="unknown planned firmware 'inav'"):
        UploadJob("uav1", "udpout:127.0.0.1:9", 1, tuple(items), "inav")


def test_generic_autopilot_is_a_warning_not_a_failure(make_mission):
    items = make_mission(5)
    notes: list[str] = []
    with fake(firmware="px4", autopilot=mavlink.MAV_AUTOPILOT_GENERIC) as v:
        (r,) = upload_all([UploadJob("uav1", v.gcs_url, 1, tuple(items), "ardupilot")], OPT,
                          progress=False, log=notes.append)
        assert r.ok and r.verified and r.firmware == "generic"
        assert_stored(v, prepare_items(items, "generic"))
    (note,) = notes
    assert "uav1" in note and "MAV_AUTOPILOT_GENERIC" in note and "ardupilot" in note


def test_plan_file_firmware_type_is_checked_for_one_file(tmp_path, make_mission, capsys):
    items = make_mission(6)
    quick = ["--ack-timeout", "0.3", "--heartbeat-timeout", "3"]
    ardu = tmp_path / "uav1.plan"
    write_plan(ardu, items, firmware="ardupilot")
    wp = tmp_path / "uav1.waypoints"
    write_waypoints(wp, items)
    with RecordingAutopilot("udpin:127.0.0.1:0", firmware="px4", timing=FAST) as v:
        assert main(["upload", str(ardu), "--link", v.gcs_url, *quick]) == 1
        out = capsys.readouterr().out
        assert "runs px4 but its mission was planned for ardupilot" in out
        assert "'firmware: px4'" in out and v.received == [] and v.mission == []
        # A .waypoints file does not say which firmware it is for: no check.
        assert main(["upload", str(wp), "--link", v.gcs_url, *quick]) == 0
        assert "items uploaded to px4" in capsys.readouterr().out


def test_plan_json_with_an_unknown_firmware_exits_2(tmp_path, make_mission, capsys):
    out = _plan_dir(tmp_path, [make_mission(3)], ["inav"])
    assert main(["upload", str(out), "--link", "udpout:127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert "plan.json" in err and "vehicles[0].firmware 'inav'" in err


# -- progress of concurrent uploads -------------------------------------------------------------

def test_concurrent_progress_names_each_vehicle_and_ends_complete(make_mission, capsys,
                                                                  monkeypatch):
    monkeypatch.setenv("GCS_PLANNER_PROGRESS", "1")
    missions = [make_mission(60 + 10 * i, vehicle=i) for i in range(3)]
    vehicles = [fake(sysid=i + 1) for i in range(3)]
    with contextlib.ExitStack() as stack:
        for v in vehicles:
            stack.enter_context(v)
        jobs = [UploadJob(f"uav{i + 1}", v.gcs_url, v.sysid, tuple(m))
                for i, (v, m) in enumerate(zip(vehicles, missions))]
        results = upload_all(jobs, OPT)
    assert all(r.ok for r in results)
    err = capsys.readouterr().err
    assert "\r" not in err  # not a terminal: whole lines only, none overwriting another
    lines = err.splitlines()
    complete = [f"uav{i + 1} {2 * len(m)}/{2 * len(m)}" for i, m in enumerate(missions)]
    for i, name in enumerate(complete):
        half = f"uav{i + 1} {len(missions[i])}/{2 * len(missions[i])} (50%)"
        assert any(line.startswith(f"upload {half}") for line in lines), err
    total = sum(2 * len(m) for m in missions)
    assert lines[-1].startswith(f"upload [{'#' * 20}] {total}/{total}")
    assert all(name in lines[-1] for name in complete) and "FAILED" not in lines[-1]


def test_progress_line_on_a_terminal_is_one_line_for_all():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Tty()
    with ProgressGroup("upload", stream=stream) as group:
        for name in ("a", "b", "c"):
            group.add(name)
        group.set_total("a", 50)
        group.set_total("b", 80)

        def advance(name: str, n: int) -> None:
            for _ in range(n):
                group.update(name)
                time.sleep(0.001)

        threads = [threading.Thread(target=advance, args=(n, k)) for n, k in (("a", 50),
                                                                               ("b", 80))]
        for t in threads:
            t.start()
        group.note("a note")
        for t in threads:
            t.join()
        group.fail("c")
    text = stream.getvalue()
    assert "\n" not in text.split("a note")[0]  # the bar redraws in place until the note
    assert text.count("\n") == 2  # the note and the final line
    final = text.split("\r")[-1]
    assert final.startswith(f"upload [{'#' * 20}] 130/130")
    assert "a 50/50  b 80/80  c FAILED" in final


# -- upload is a transport; fences and rally points reach the vehicle ---------------------------

def _any_items(home: MissionItem) -> list[MissionItem]:
    """Items of the wider vocabulary as other tools write them (camera, gripper, NaN params,
    a spline, a DO_JUMP_TAG loop)."""
    lat, lon = home.lat_deg, home.lon_deg
    return [home,
            MissionItem(1, Frame.GLOBAL_RELATIVE_ALT, Command.NAV_TAKEOFF, lat, lon, 30.0,
                        param4=math.nan),
            MissionItem(2, Frame.MISSION, Command.DO_DIGICAM_CONTROL, 1.0, 7.0, 0.0, 0, 2, 0,
                        0),
            MissionItem(3, Frame.GLOBAL_RELATIVE_ALT, Command.NAV_SPLINE_WAYPOINT,
                        lat + 1e-3, lon + 2e-3, 45.5, 3.0),
            MissionItem(4, Frame.MISSION, Command.DO_GRIPPER, 0.0, 0.0, 0.0, 1, 0),
            MissionItem(5, Frame.MISSION, Command.JUMP_TAG, 0.0, 0.0, 0.0, 4),
            MissionItem(6, Frame.GLOBAL_RELATIVE_ALT, Command.NAV_WAYPOINT, lat + 2e-3, lon,
                        math.nan, math.nan, math.nan),
            MissionItem(7, Frame.MISSION, Command.DO_JUMP_TAG, 0.0, 0.0, 0.0, 4, 2),
            MissionItem(8, Frame.MISSION, Command.NAV_RETURN_TO_LAUNCH)]


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_any_command_frame_and_nan_travels_as_the_file_has_it(make_mission, firmware):
    items = _any_items(make_mission(1)[0])
    if firmware == "ardupilot":  # no NaN hold, radius or altitude (sanity_check_params)
        items[6] = replace(items[6], alt_m=50.0, param1=2.5, param2=0.0, param3=0.0)
    else:  # PX4 has no spline waypoint and no jump tags
        items[3] = replace(items[3], command=Command.NAV_WAYPOINT)
        items = [replace(it, seq=i) for i, it in enumerate(
            it for it in items if it.command not in (Command.JUMP_TAG, Command.DO_JUMP_TAG))]
    with fake(firmware=firmware) as v:
        result = upload_mission(v.gcs_url, items, options=OPT)
        assert result.verified
        wire = storage.stored_items(prepare_items(items, firmware), firmware)
        assert [compare_items(a, b) for a, b in zip(wire, v.mission)] == [None] * len(wire)
        kept = {it.command: it for it in v.mission}
        # DO_DIGICAM_CONTROL's x/y are numbers on the wire, not degrees * 1e7.
        assert kept[Command.DO_DIGICAM_CONTROL].lat_deg == 1.0
        waypoint = kept[Command.NAV_WAYPOINT]
        if firmware == "ardupilot":  # a Copter's hold is whole seconds, and said so
            assert waypoint.param1 == 2.0
            assert "item 6 param1 2.5 stored as 2" in result.line()
        else:
            assert math.isnan(waypoint.alt_m)


def test_ardupilot_refuses_nan_params_and_the_error_says_why(make_mission):
    items = _any_items(make_mission(1)[0])
    with fake(firmware="ardupilot") as v, pytest.raises(LinkError) as err:
        upload_mission(v.gcs_url, items, options=OPT)
    assert "refused mission at item 6 (16 NAV_WAYPOINT)" in str(err.value)
    assert "sanity_check_params" in str(err.value) and "\n" not in str(err.value)


def test_a_px4_refusal_names_the_files_item(make_mission):
    items = _any_items(make_mission(1)[0])   # item 3 a spline: PX4 has none
    with fake(firmware="px4") as v, pytest.raises(LinkError) as err:
        upload_mission(v.gcs_url, items, options=OPT)
    assert "at item 2 (the file's 3) (82 NAV_SPLINE_WAYPOINT)" in str(err.value)
    assert "PX4 refuses 82 NAV_SPLINE_WAYPOINT" in str(err.value)


def test_what_mission_item_int_cannot_carry_is_refused_before_sending(make_mission):
    items = make_mission(2)
    items[2] = MissionItem(2, Frame.MISSION, Command.DO_DIGICAM_CONTROL, lat_deg=5e9)
    with pytest.raises(MissionFileError, match="mission item 2 cannot be sent.*int32"):
        prepare_items(items, "ardupilot")


def test_fence_and_rally_go_up_as_their_mission_types_and_are_verified(make_mission):
    from gcs_planner.missionfiles import (FenceCircle, FencePolygon, GeoFence, RallyPoint,
                                          fence_from_items, fence_items, rally_items)

    items = make_mission(4)
    lat, lon = items[0].lat_deg, items[0].lon_deg
    zones = GeoFence((FencePolygon(True, ((lat - 0.01, lon - 0.01), (lat - 0.01, lon + 0.01),
                                          (lat + 0.01, lon + 0.01), (lat + 0.01, lon - 0.01))),
                      FencePolygon(False, ((lat, lon + 0.002), (lat + 0.001, lon + 0.003),
                                           (lat - 0.001, lon + 0.003)))),
                     (FenceCircle(False, (lat + 0.004, lon), 75.0),))
    fence = fence_items(zones)
    rally = rally_items([RallyPoint(lat + 0.003, lon, 40.0)])
    for firmware in ("ardupilot", "px4"):
        with fake(firmware=firmware) as v:
            (r,) = upload_all([UploadJob("uav1", v.gcs_url, 1, tuple(items), fence=tuple(fence),
                                         rally=tuple(rally))], OPT)
            assert r.ok and r.verified, r.error
            assert (r.fence_items, r.rally_items) == (8, 1) and "+ 8 fence items" in r.line()
            assert [compare_items(a, b) for a, b in zip(fence, v.fence)] == [None] * 8
            back, problems = fence_from_items(v.fence)
            assert not problems and len(back.polygons) == 2 and back.circles[0].radius_m == 75
            assert [compare_items(a, b) for a, b in zip(rally, v.rally)] == [None]
            assert len(v.mission) == len(items) - (firmware == "px4")


def test_plan_dir_no_fly_zones_go_up_as_exclusion_fences(tmp_path, make_mission, capsys):
    items = make_mission(4)
    lat, lon = items[2].lat_deg, items[2].lon_deg
    zone = [(lat + 0.01, lon), (lat + 0.011, lon + 0.001), (lat + 0.009, lon + 0.001)]
    out = tmp_path / "out"
    out.mkdir()
    write_waypoints(out / "uav1.waypoints", items)
    write_plan(out / "uav1.plan", items, no_fly=[zone])
    quick = ["--ack-timeout", "0.3", "--heartbeat-timeout", "3"]
    with fake() as v:
        assert main(["upload", str(out), "--link", v.gcs_url, *quick]) == 0
        assert "+ 3 fence items" in capsys.readouterr().out
        assert [c.command for c in v.fence] == [Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 3
    with fake() as v:
        assert main(["upload", str(out), "--link", v.gcs_url, "--no-fence", *quick]) == 0
        assert v.fence == [] and "fence" not in capsys.readouterr().out


def test_a_fence_file_uploads_its_fence_and_keeps_the_vehicles_mission(tmp_path, make_mission,
                                                                      capsys):
    items = make_mission(3)
    lat, lon = items[0].lat_deg, items[0].lon_deg
    ring = [(lat - 0.01, lon - 0.01), (lat - 0.01, lon + 0.01), (lat + 0.01, lon + 0.01)]
    path = tmp_path / "fence.txt"   # MAVProxy's fence file: return point, closed ring
    path.write_text("\n".join(f"{a:.7f} {b:.7f}" for a, b in [(lat, lon), *ring, ring[0]]))
    quick = ["--ack-timeout", "0.3", "--heartbeat-timeout", "3"]
    with fake() as v:
        assert upload_mission(v.gcs_url, items, options=OPT).verified
        assert main(["upload", str(path), "--link", v.gcs_url, *quick]) == 0
        out = capsys.readouterr().out
        assert "4 fence items uploaded" in out and "the vehicle's is kept" in out, out
        assert [c.command for c in v.fence] == [Command.NAV_FENCE_RETURN_POINT] + \
            [Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 3
        assert len(v.mission) == len(items)   # untouched
        assert main(["upload", str(path), "--link", v.gcs_url, "--no-fence", *quick]) == 2
        assert "nothing to upload" in capsys.readouterr().err


def test_files_of_other_tools_upload_and_read_back(tmp_path, make_mission):
    """A WPL without a home row (PX4 / MAVSDK), with comments and spaces; a .plan with a
    rally point: read, uploaded to both firmwares, read back identical."""
    items = make_mission(3)
    rows = [f"{i}\t0\t{it.frame}\t{it.command}\t0\t0\t0\t0\t{it.lat_deg:.8f}\t{it.lon_deg:.8f}"
            f"\t{it.alt_m}\t1" for i, it in enumerate(items[1:])]
    path = tmp_path / "px4.txt"
    path.write_text("QGC WPL 110\r\n# exported by another tool\r\n" + "\r\n".join(rows))
    read = read_mission_file(path)
    assert not read.home_in_file and read.warnings
    for firmware in ("ardupilot", "px4"):
        with fake(firmware=firmware) as v:
            assert upload_mission(v.gcs_url, read.items, options=OPT).verified
            sent = [it for it in v.mission if it.command != Command.NAV_WAYPOINT or it.seq]
            assert [it.command for it in sent][-len(rows):] == [it.command for it in items[1:]]


def test_a_mission_written_by_pymavlinks_own_writer_reads_checks_and_uploads(tmp_path):
    """MAVProxy's ``wp save`` (pymavlink ``MAVWPLoader.save``): comments, ``%f`` columns."""
    from pymavlink import mavwp

    from gcs_planner.checks import VehicleMission, run_checks

    loader = mavwp.MAVWPLoader()
    rows = [(0, 16, 0, 33.2185, -98.158, 320.0, ()), (3, 22, 0, 0, 0, 30.0, ()),
            (3, 16, 0, 33.2195, -98.157, 40.0, (2.0,)), (2, 203, 0, 1, 0, 0, (0, 0, 0, 0)),
            (3, 18, 0, 33.2200, -98.156, 40.0, (2, 0, 30)), (2, 177, 0, 0, 0, 0, (2, 1)),
            (3, 21, 0, 33.2185, -98.158, 0, ())]
    for seq, (frame, cmd, _, x, y, z, p) in enumerate(rows):
        p = tuple(p) + (0,) * (4 - len(p))
        w = mavlink.MAVLink_mission_item_message(1, 1, seq, frame, cmd, int(seq == 0), 1,
                                                  *p, x, y, z)
        if cmd == 203:
            w.comment = "take a photo"
        loader.add(w)
    path = tmp_path / "mavproxy.txt"
    loader.save(str(path))
    read = read_mission_file(path)
    assert [it.command for it in read.items] == [16, 22, 16, 203, 18, 177, 21]
    assert any("comment" in w for w in read.warnings)
    report = run_checks([VehicleMission("uav1", read.items)], None, None)
    assert report.passed and report.paths["uav1"].length_m > 300, report.to_text()
    with fake() as v:
        assert upload_mission(v.gcs_url, read.items, options=OPT).verified
        assert [it.command for it in v.mission] == [16, 22, 16, 203, 18, 177, 21]
