"""What each firmware keeps of a mission item (gcs_planner.storage), and that verification
compares a download with it: the facts below are AP_Mission's and PX4's, as their code packs
each command."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs_planner import storage
from gcs_planner.items import Command, Frame, MissionItem
from gcs_planner.mavlink.link import compare_items, item_from_msg, item_to_msg

C = Command
LAT, LON = 33.2185, -98.158


def _item(command: int, *params: float, frame: int = Frame.GLOBAL_RELATIVE_ALT,
          alt_m: float = 40.0, lat: float = LAT, lon: float = LON, **kw) -> MissionItem:
    p = (list(params) + [0.0] * 4)[:4]
    return MissionItem(3, frame, command, lat, lon, alt_m, *p, **kw)


def test_ardupilot_copter_waypoint_keeps_a_whole_second_hold_only():
    kept = storage.stored(_item(C.NAV_WAYPOINT, 2.7, 5.0, 3.0, 90.0, alt_m=345.478),
                          "ardupilot")
    assert (kept.item.param1, kept.item.param2, kept.item.param3, kept.item.param4) == \
        (2.0, 0.0, 0.0, 0.0)
    assert kept.item.alt_m == pytest.approx(345.47, abs=1e-5)  # truncated centimetres
    assert "param1 2.7 stored as 2" in kept.notes
    # the centimetres are a count of the upload line, not a note per item
    assert kept.alt_change_m == pytest.approx(-0.008, abs=1e-5)
    assert not any("altitude" in n for n in kept.notes)
    assert storage.stored(_item(C.NAV_WAYPOINT, alt_m=40.0), "ardupilot").alt_change_m == 0.0
    assert storage.stored(_item(C.NAV_WAYPOINT, alt_m=345.478), "px4").alt_change_m == 0.0


def test_ardupilot_plane_waypoint_keeps_radii_up_to_255_m():
    kept = storage.stored(_item(C.NAV_WAYPOINT, 2.0, 300.0, 40.5), "ardupilot", plane=True)
    assert (kept.item.param1, kept.item.param2, kept.item.param3) == (0.0, 255.0, 40.0)
    assert storage.is_plane(1) and storage.is_plane(20) and not storage.is_plane(2)


def test_ardupilot_commands_without_a_location_lose_their_frame_and_autocontinue():
    kept = storage.stored(_item(C.DO_CHANGE_SPEED, 1, 12.5, -1, 7, frame=Frame.MISSION,
                                autocontinue=0), "ardupilot").item
    assert (kept.frame, kept.autocontinue, kept.param1, kept.param2, kept.param3,
            kept.param4) == (Frame.GLOBAL, 1, 1.0, 12.5, -1.0, 0.0)
    assert (kept.lat_deg, kept.lon_deg, kept.alt_m) == (0.0, 0.0, 0.0)


def test_ardupilot_loiter_turns_radius_over_255_m_is_kept_in_tens():
    kept = storage.stored(_item(C.NAV_LOITER_TURNS, 3.5, 0, -437.0, 1), "ardupilot").item
    assert (kept.param1, kept.param3, kept.param4) == (3.0, -430.0, 1.0)


def test_out_of_range_integers_are_not_predicted_and_not_compared():
    kept = storage.stored(_item(C.DO_SET_SERVO, 300.0, 1500.0, frame=Frame.MISSION),
                          "ardupilot")
    assert kept.loose == {"param1"} and "not predictable" in kept.notes[0]
    wire = item_from_msg(item_to_msg(kept.item, 1, 1))
    other = wire.__class__(**{**wire.__dict__, "param1": 44.0})
    assert compare_items(kept.item, other, loose=kept.loose) is None
    assert compare_items(kept.item, other) is not None


@pytest.mark.parametrize("item, result", [
    (_item(C.NAV_WAYPOINT, math.nan), "MAV_MISSION_INVALID_PARAM1"),
    (_item(C.NAV_RETURN_TO_LAUNCH, math.nan, frame=Frame.MISSION), "MAV_MISSION_INVALID_PARAM1"),
    (_item(C.NAV_WAYPOINT, alt_m=math.nan), "MAV_MISSION_INVALID_PARAM7"),
    (_item(C.NAV_WAYPOINT, frame=Frame.LOCAL_NED), "MAV_MISSION_UNSUPPORTED_FRAME"),
    (_item(116), "MAV_MISSION_UNSUPPORTED"),   # CONDITION_LOCATION: proposed, not in this dialect
])
def test_ardupilot_refusals(item, result):
    assert storage.refusal(item, "ardupilot")[0] == result
    assert storage.refusal(_item(C.NAV_WAYPOINT, 0, 0, 0, math.nan), "ardupilot") is None
    assert storage.refusal(item, "generic") is None


def test_px4_refusals_and_yaw():
    assert storage.refusal(_item(C.NAV_SPLINE_WAYPOINT), "px4")[0] == "MAV_MISSION_UNSUPPORTED"
    assert storage.refusal(_item(C.NAV_WAYPOINT, frame=Frame.LOCAL_NED), "px4")[0] == \
        "MAV_MISSION_UNSUPPORTED_FRAME"
    assert storage.refusal(_item(C.DO_JUMP, 2, 3, frame=Frame.MISSION), "px4") is None
    kept = storage.stored(_item(C.NAV_WAYPOINT, 1.5, 2.0, 7.0, -90.0), "px4").item
    assert (kept.param1, kept.param2, kept.param3) == (1.5, 2.0, 0.0)
    assert kept.param4 == pytest.approx(270.0)


_COMMANDS = sorted(int(c) for c in storage._AP_FIELDS)   # every command the model packs
_num = st.one_of(st.floats(-1e5, 1e5, allow_nan=False), st.integers(-300, 70000).map(float),
                 st.just(math.nan))


@settings(max_examples=300, deadline=None)
@given(command=st.sampled_from(_COMMANDS), params=st.lists(_num, min_size=4, max_size=4),
       frame=st.sampled_from([0, 2, 3, 5, 6, 10, 11]), plane=st.booleans(),
       firmware=st.sampled_from(["ardupilot", "px4", "generic"]),
       alt=st.floats(-1000, 20000))
def test_a_stored_item_verifies_against_its_own_download(command, params, frame, plane,
                                                         firmware, alt):
    """Whatever the item, what the model says is stored passes verification once it has
    crossed the wire as MISSION_ITEM_INT: the uploader never fails a vehicle that stores an
    item the way the model says."""
    item = _item(command, *params, frame=frame, alt_m=alt)
    if storage.refusal(item, firmware, plane) is not None:
        return
    kept = storage.stored(item, firmware, plane)
    back = item_from_msg(item_to_msg(kept.item, 1, 1))
    assert compare_items(kept.item, back, loose=kept.loose, rel_tol=kept.rel_tol) is None
    assert all("\n" not in n for n in kept.notes)


def test_ardupilot_frame_note_only_where_the_item_has_a_position():
    # RTL as QGC and our writer write it (frame MISSION, 0/0): its frame means nothing
    rtl = MissionItem(5, Frame.MISSION, C.NAV_RETURN_TO_LAUNCH, 0.0, 0.0, 0.0)
    assert storage.stored(rtl, "ardupilot").notes == ()
    # a waypoint at a real position in frame MISSION is flown in AMSL by ArduPilot: said
    waypoint = _item(C.NAV_WAYPOINT, frame=Frame.MISSION)
    assert "frame 2 stored as 0" in storage.stored(waypoint, "ardupilot").notes
