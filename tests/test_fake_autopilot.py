"""The fake autopilot, driven message by message by a raw MAVLink 2 client over UDP.

Each test checks one ArduPilot (or PX4) behaviour that the uploader relies on or must
survive; the vehicle's timers are shortened (re-request 0.2 s, cancel 1 s) to keep them fast.
"""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink import mavwp

from gcs_planner import storage
from gcs_planner.cli import main
from gcs_planner.missionfiles import read_waypoints, write_waypoints
from gcs_planner.items import MissionItem
from gcs_planner.mavlink import FakeAutopilot, Faults, Timing, UploadOptions, upload_mission
from gcs_planner.mavlink.link import Link, item_to_msg, mavlink

TIMING = Timing(rerequest_s=0.2, cancel_s=1.0, telemetry_s=0.2)
HOME = (33.2, -98.1, 330.25)


class RawGcs:
    """A bare MAVLink 2 ground station: send a message, wait for a given reply."""

    def __init__(self, vehicle: FakeAutopilot, sysid: int = 255, compid: int = 190) -> None:
        self.link = Link(vehicle.gcs_url, source_system=sysid, source_component=compid)
        self.target = (vehicle.sysid, vehicle.compid)
        self._pending: list = []
        self.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))

    def send(self, msg) -> None:
        self.link.send(msg)

    def expect(self, kind: str, timeout_s: float = 1.0, **fields):
        """The first message of ``kind`` whose fields equal ``fields``, or None."""
        end = time.monotonic() + timeout_s
        while True:
            for i, m in enumerate(self._pending):
                if m.get_type() == kind and all(getattr(m, k) == v for k, v in fields.items()):
                    del self._pending[i]
                    return m
            left = end - time.monotonic()
            if left <= 0:
                return None
            self._pending = [m for m in self._pending if m.get_type() != "HEARTBEAT"]
            self._pending.extend(self.link.read(min(left, 0.05)))

    def drain(self) -> None:
        self._pending.clear()
        self.link.read(0.05)

    def count(self, n: int) -> None:
        self.send(mavlink.MAVLink_mission_count_message(*self.target, n, 0))

    def item(self, it: MissionItem) -> None:
        self.send(item_to_msg(it, *self.target))

    def upload(self, its: list[MissionItem]) -> None:
        """A whole loss-free upload, item by item as requested, ending with ACCEPTED."""
        self.count(len(its))
        for it in its:
            assert self.expect("MISSION_REQUEST_INT", seq=it.seq)
            self.item(it)
        assert self.expect("MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)

    def close(self) -> None:
        self.link.close()


@pytest.fixture
def vehicle():
    with FakeAutopilot(timing=TIMING, home=HOME, capacity=50) as v:
        yield v


@pytest.fixture
def gcs(vehicle):
    g = RawGcs(vehicle)
    yield g
    g.close()


def items(n: int, frame: int = 3, command: int = 16) -> list[MissionItem]:
    home = MissionItem(seq=0, frame=0, command=16, lat_deg=40.0, lon_deg=-100.0, alt_m=10.0)
    return [home] + [MissionItem(seq=i, frame=frame, command=command,
                                 lat_deg=round(33.2 + i * 1e-4, 7),
                                 lon_deg=round(-98.1 - i * 1e-4, 7), alt_m=50.0 + i)
                     for i in range(1, n)]


def test_telemetry_names_ardupilot_and_reports_home(vehicle, gcs):
    hb = gcs.expect("HEARTBEAT", 1.0)
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.get_srcSystem() == 1
    pos = gcs.expect("GLOBAL_POSITION_INT", 1.0)
    assert (pos.lat, pos.lon, pos.alt) == (332000000, -981000000, 330250)
    assert gcs.expect("SYS_STATUS", 1.0) is not None
    assert gcs.expect("MISSION_CURRENT", 1.0) is not None


def test_upload_acks_repeats_with_invalid_sequence_and_accepts_once(vehicle, gcs):
    its = items(3)
    gcs.count(3)
    assert gcs.expect("MISSION_REQUEST_INT", seq=0)
    gcs.item(its[0])
    assert gcs.expect("MISSION_REQUEST_INT", seq=1)
    gcs.item(its[0])  # a repeat, as after a lost request
    assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_INVALID_SEQUENCE)
    gcs.item(its[1])
    assert gcs.expect("MISSION_REQUEST_INT", seq=2)
    gcs.item(its[2])
    assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)
    gcs.item(its[2])  # ArduPilot does not ACK again
    assert gcs.expect("MISSION_ACK", 0.5) is None
    assert vehicle.mission == its and vehicle.uploads_completed == 1


def test_rerequests_after_silence_and_cancels(vehicle, gcs):
    gcs.count(2)
    t0 = time.monotonic()
    assert gcs.expect("MISSION_REQUEST_INT", seq=0)
    assert gcs.expect("MISSION_REQUEST_INT", 1.0, seq=0)
    assert 0.15 < time.monotonic() - t0 < 0.6
    ack = gcs.expect("MISSION_ACK", 2.0)
    assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert 0.9 < time.monotonic() - t0 < 1.6
    assert vehicle.mission == []


def test_second_gcs_is_denied_during_an_upload(vehicle, gcs):
    other = RawGcs(vehicle, sysid=250, compid=190)
    try:
        its = items(2)
        gcs.count(2)
        assert gcs.expect("MISSION_REQUEST_INT", seq=0)
        other.count(5)
        assert other.expect("MISSION_ACK", type=mavlink.MAV_MISSION_DENIED)
        other.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
        assert other.expect("MISSION_ACK", type=mavlink.MAV_MISSION_DENIED)
        gcs.item(its[0])
        assert gcs.expect("MISSION_REQUEST_INT", seq=1)
        gcs.item(its[1])
        assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)
        other.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
        assert other.expect("MISSION_COUNT", count=2)
    finally:
        other.close()


def test_download_returns_own_home_as_item_zero(vehicle, gcs):
    its = items(3)
    gcs.upload(its)
    gcs.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    assert gcs.expect("MISSION_COUNT", count=3)
    for seq in (2, 0, 1):  # ArduPilot answers in any order
        gcs.send(mavlink.MAVLink_mission_request_int_message(1, 1, seq, 0))
        got = gcs.expect("MISSION_ITEM_INT", seq=seq)
        ref = its[seq] if seq else MissionItem(seq=0, frame=0, command=16, lat_deg=HOME[0],
                                               lon_deg=HOME[1], alt_m=HOME[2])
        assert (got.x, got.y) == (round(ref.lat_deg * 1e7), round(ref.lon_deg * 1e7))
        assert got.z == pytest.approx(ref.alt_m, abs=1e-3)
    gcs.send(mavlink.MAVLink_mission_request_int_message(1, 1, 3, 0))
    assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_INVALID_SEQUENCE)


def test_capacity_and_unsupported_items_are_refused(vehicle, gcs):
    gcs.count(51)
    assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_NO_SPACE)
    for bad, result in ((items(2, frame=1), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
                        (items(2, command=31999), mavlink.MAV_MISSION_UNSUPPORTED)):
        gcs.count(2)
        assert gcs.expect("MISSION_REQUEST_INT", seq=0)
        gcs.item(bad[0])
        assert gcs.expect("MISSION_REQUEST_INT", seq=1)
        gcs.item(bad[1])
        assert gcs.expect("MISSION_ACK", type=result)
    assert vehicle.mission == []


def test_messages_for_another_system_are_ignored(vehicle, gcs):
    gcs.send(mavlink.MAVLink_mission_count_message(9, 1, 3, 0))
    assert gcs.expect("MISSION_REQUEST_INT", 0.5) is None


def test_clear_set_current_and_commands(vehicle, gcs):
    gcs.upload(items(4))
    gcs.send(mavlink.MAVLink_mission_set_current_message(1, 1, 2))
    assert gcs.expect("MISSION_CURRENT", seq=2)
    gcs.send(mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 0, 3, 0, 0, 0, 0, 0, 0))
    assert gcs.expect("COMMAND_ACK", command=mavlink.MAV_CMD_DO_SET_MISSION_CURRENT,
                      result=mavlink.MAV_RESULT_ACCEPTED)
    assert vehicle.current == 3
    gcs.send(mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        0, 0, 0, 0, 0, 0))
    ver = gcs.expect("AUTOPILOT_VERSION")
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    gcs.send(mavlink.MAVLink_command_long_message(
        1, 1, mavlink.MAV_CMD_DO_GRIPPER, 0, 1, 0, 0, 0, 0, 0, 0))
    assert gcs.expect("COMMAND_ACK", command=mavlink.MAV_CMD_DO_GRIPPER,
                      result=mavlink.MAV_RESULT_UNSUPPORTED)
    gcs.send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))
    assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)
    assert vehicle.mission == [] and vehicle.current == 0
    gcs.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    assert gcs.expect("MISSION_COUNT", count=1)  # ArduPilot always has its home


def test_mavproxy_style_legacy_messages(vehicle, gcs, tmp_path):
    """Upload as MAVProxy's wp module does: pymavlink's MAVWPLoader, legacy MISSION_ITEM."""
    its = items(5)
    path = tmp_path / "m.waypoints"
    write_waypoints(path, its)
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    assert loader.load(str(path)) == 5
    gcs.count(loader.count())
    seq = 0
    while seq < loader.count():
        req = gcs.expect("MISSION_REQUEST", 1.0) or gcs.expect("MISSION_REQUEST_INT", 0.1)
        assert req is not None
        gcs.send(loader.wp(req.seq))
        seq = req.seq + 1
    assert gcs.expect("MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)
    gcs.send(mavlink.MAVLink_mission_request_message(1, 1, 3, 0))
    legacy = gcs.expect("MISSION_ITEM", seq=3)
    assert legacy.x == pytest.approx(its[3].lat_deg, abs=4e-6)  # float32 degrees: ~0.4 m
    assert [a.lat_deg for a in vehicle.mission] == pytest.approx(
        [a.lat_deg for a in its], abs=4e-6)


def test_px4_mode_has_no_home_and_reacks_the_last_item():
    with FakeAutopilot(firmware="px4", timing=TIMING) as v:
        g = RawGcs(v)
        try:
            assert g.expect("HEARTBEAT").autopilot == mavlink.MAV_AUTOPILOT_PX4
            its = items(3)[1:]
            its = [it.with_seq(i) for i, it in enumerate(its)]
            g.upload(its)
            g.item(its[-1])
            assert g.expect("MISSION_ACK", type=mavlink.MAV_MISSION_ACCEPTED)
            g.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
            assert g.expect("MISSION_COUNT", count=2)
            g.send(mavlink.MAVLink_mission_request_int_message(1, 1, 0, 0))
            assert g.expect("MISSION_ITEM_INT", seq=0).x == round(its[0].lat_deg * 1e7)
        finally:
            g.close()


def test_never_answer_keeps_telemetry_only():
    with FakeAutopilot(timing=TIMING, faults=Faults(never_answer=True)) as v:
        g = RawGcs(v)
        try:
            assert g.expect("HEARTBEAT") is not None
            g.count(2)
            assert g.expect("MISSION_REQUEST_INT", 0.6) is None
        finally:
            g.close()


def test_stored_mission_written_as_waypoints(vehicle, tmp_path):
    its = items(4)
    opt = UploadOptions(ack_timeout_s=0.3, heartbeat_timeout_s=2)
    upload_mission(vehicle.gcs_url, its, options=opt)
    out = vehicle.write_waypoints(tmp_path / "got.waypoints")
    back = read_waypoints(out).items
    assert len(back) == 4
    assert (back[0].lat_deg, back[0].lon_deg, back[0].alt_m) == HOME
    assert [b.lat_deg for b in back[1:]] == pytest.approx([a.lat_deg for a in its[1:]],
                                                          abs=1e-9)
    assert [b.alt_m for b in back[1:]] == pytest.approx([a.alt_m for a in its[1:]], abs=1e-3)


def test_bad_settings_are_refused():
    from gcs_planner.errors import GcsPlannerError

    with pytest.raises(GcsPlannerError, match="firmware"):
        FakeAutopilot(firmware="inav")
    with pytest.raises(GcsPlannerError, match="loss"):
        Faults(loss=1.5)
    with pytest.raises(GcsPlannerError, match="UDP"):
        FakeAutopilot("tcp:127.0.0.1:1", faults=Faults(loss=0.1))


def test_cli_fake_autopilot_receives_and_saves(tmp_path, capsys, make_mission):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    save = tmp_path / "received.waypoints"
    mission = make_mission(5)
    result: dict = {}

    def upload() -> None:
        time.sleep(0.3)
        result["r"] = upload_mission(f"udpout:127.0.0.1:{port}", mission,
                                     options=UploadOptions(ack_timeout_s=0.3,
                                                           heartbeat_timeout_s=3))

    t = threading.Thread(target=upload)
    t.start()
    code = main(["fake-autopilot", "--listen", f"udpin:127.0.0.1:{port}", "--sysid", "1",
                 "--duration", "3", "--save", str(save)])
    t.join()
    assert code == 0 and result["r"].ok
    out = capsys.readouterr()
    assert "1 uploads received" in out.out and "mission received" in out.err
    assert len(read_waypoints(save).items) == len(mission)


def test_real_mavproxy_uploads_and_downloads(tmp_path, make_mission):
    """MAVProxy's own console (``wp load``, ``wp list``) against the fake autopilot."""
    import queue
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("mavproxy.py")
    if not exe.exists() and shutil.which("mavproxy.py") is None:
        pytest.skip("MAVProxy is not installed (pip install MAVProxy)")
    mission = make_mission(8)
    wp = tmp_path / "m.waypoints"
    write_waypoints(wp, mission)
    with FakeAutopilot(timing=TIMING) as v:
        proc = subprocess.Popen(
            [sys.executable, str(exe) if exe.exists() else shutil.which("mavproxy.py"),
             f"--master={v.gcs_url}", "--default-modules=wp"],
            cwd=tmp_path, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, bufsize=1)
        lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout],
                         daemon=True).start()

        def wait_for(text: str, timeout_s: float = 8.0) -> None:
            end = time.monotonic() + timeout_s
            while time.monotonic() < end:
                try:
                    if text in lines.get(timeout=0.1):
                        return
                except queue.Empty:
                    pass
            raise AssertionError(f"MAVProxy never printed {text!r}")

        try:
            wait_for("online system 1")
            time.sleep(1.5)  # let MAVProxy finish its own start-up requests
            proc.stdin.write(f"wp load {wp}\n")
            proc.stdin.flush()
            wait_for("MISSION_ACK: TYPE_MISSION: ACCEPTED")
            assert v.uploads_completed == 1
            proc.stdin.write("wp list\n")
            proc.stdin.flush()
            wait_for(f"Saved {len(mission)} waypoints")
        finally:
            proc.stdin.close()
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:  # MAVProxy at times outlives SIGTERM
                proc.kill()
                proc.wait(timeout=5)
        stored = v.mission
    assert [a.command for a in stored] == [b.command for b in mission]
    # pymavlink's loader truncates degrees * 1e7 to an int (we round): within 1e-7 deg.
    assert [a.lat_deg for a in stored] == pytest.approx([b.lat_deg for b in mission],
                                                        abs=1.01e-7)
    back = read_waypoints(tmp_path / "way.txt").items  # what MAVProxy downloaded and saved
    assert back[0].lat_deg == pytest.approx(v.home_lat_deg, abs=1e-6)
    # ArduPilot keeps altitudes in whole centimetres (truncated), and so does the fake.
    kept = [storage.stored(a, "ardupilot").item.alt_m for a in mission[1:]]
    assert [b.alt_m for b in back[1:]] == pytest.approx(kept, abs=1e-5)
    assert kept != pytest.approx([a.alt_m for a in mission[1:]], abs=1e-3)
