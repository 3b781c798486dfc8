"""Third-party interop: MAVSDK's mission_raw against the fake autopilot and our uploader."""

from __future__ import annotations

import pytest

from gcs_planner import storage
from gcs_planner.mavlink import FakeAutopilot, Faults, Timing, UploadOptions, upload_mission
from gcs_planner.mavlink.link import compare_items

pytest.importorskip("mavsdk.plugins.mission_raw")

from gcs_planner.mavlink.mavsdk_ref import MavsdkClient  # noqa: E402

TIMING = Timing(rerequest_s=0.2, cancel_s=1.6, telemetry_s=0.2)


def _same(sent, got, skip_home: bool, firmware: str = "ardupilot") -> list[str | None]:
    """compare_items of each item as ``firmware`` stores it against what came back."""
    return [compare_items(a, b, skip_position=skip_home and a.seq == 0)
            for a, b in zip(storage.stored_items(sent, firmware), got, strict=True)]


def test_mavsdk_uploads_to_and_downloads_from_the_fake_autopilot(make_mission):
    items = make_mission(25)
    with FakeAutopilot(timing=TIMING) as v, MavsdkClient(v.gcs_url) as sdk:
        sdk.upload(items)
        assert v.uploads_completed == 1
        assert _same(items, v.mission, skip_home=False) == [None] * len(items)
        got = sdk.download()
        assert got[0].lat_deg == pytest.approx(v.home_lat_deg, abs=1e-7)  # vehicle's home
        assert _same(items, got, skip_home=True) == [None] * len(items)


def test_mavsdk_reads_back_what_our_uploader_sent(make_mission):
    items = make_mission(25)
    opt = UploadOptions(ack_timeout_s=0.3, heartbeat_timeout_s=3)
    with FakeAutopilot(timing=TIMING, faults=Faults(duplicate=0.2, reorder=0.2, seed=1)) as v:
        assert upload_mission(v.gcs_url, items, options=opt).verified
        with MavsdkClient(v.gcs_url) as sdk:
            got = sdk.download()
    assert _same(items, got, skip_home=True) == [None] * len(items)


def test_mavsdk_sees_px4_missions_without_home(make_mission):
    """Uploaded to a PX4-style vehicle, the mission reads back in MAVSDK minus the home item."""
    from gcs_planner.mavlink import prepare_items

    items = make_mission(10)
    opt = UploadOptions(ack_timeout_s=0.3, heartbeat_timeout_s=3)
    with FakeAutopilot(firmware="px4", timing=TIMING) as v:
        assert upload_mission(v.gcs_url, items, options=opt).items == len(items) - 1
        with MavsdkClient(v.gcs_url) as sdk:
            got = sdk.download()
    assert _same(prepare_items(items, "px4"), got, skip_home=False, firmware="px4") == \
        [None] * (len(items) - 1)


# -- our uploader against MAVSDK's MissionRawServer (an independent vehicle) -----------------

from gcs_planner.mavlink.mavsdk_ref import MavsdkVehicle  # noqa: E402
from gcs_planner.mavlink.proxy import FaultyProxy  # noqa: E402


def test_upload_to_mavsdk_mission_raw_server_sends_the_file_as_it_is(make_mission):
    from gcs_planner.mavlink import prepare_items

    items = make_mission(8)
    with MavsdkVehicle() as v:
        result = upload_mission(v.gcs_url, items, options=UploadOptions(heartbeat_timeout_s=5))
        assert result.verified and result.firmware == "generic"
        wire = prepare_items(items, "generic")
        assert _same(wire, v.missions[-1], skip_home=False, firmware="generic") == \
            [None] * len(wire)


@pytest.mark.slow
@pytest.mark.parametrize("faults", [Faults(loss=0.2, seed=3),
                                    Faults(duplicate=0.15, reorder=0.15, seed=4)],
                         ids=["20% loss", "15% duplication + 15% reordering"])
def test_verification_survives_mavsdk_server_behind_a_faulty_proxy(make_mission, faults):
    """MAVSDK's server gives a download up after its own retries: the verification starts
    it again whole and succeeds (the issue's "stalled at item 1 of 24")."""
    items = make_mission(21)  # 24 items with home, take-off, speed and RTL
    with MavsdkVehicle() as v, FaultyProxy(v.port, faults) as proxy:
        result = upload_mission(proxy.gcs_url, items,
                                options=UploadOptions(heartbeat_timeout_s=5, attempts=3))
        assert result.ok and result.verified
        assert len(v.missions[-1]) == len(items) - 1
