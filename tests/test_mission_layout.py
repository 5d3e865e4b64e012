"""The one mission layout (where home, the take-off, the speed item, the patrol and the fence
sit) and the one answer to "does this key belong to this mission"."""

from __future__ import annotations

from dataclasses import replace

import pytest
from conftest import yard_mission

from protean_mav.errors import KeyFileError
from protean_mav.mission.geojson import parse_mission
from protean_mav.mission.item_builder import patrol_layout
from protean_mav.mission.layout import MissionLayout
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)
from protean_mav.planning.key import MissionKey
from protean_mav.planning.key_binding import bind_key, key_mismatch
from protean_mav.planning.plan_mission import plan_geo_mission
from protean_mav.planning.planned import item_count, mission_items, uploaded_items

STATE = (0.4, 0.644)


def _planned(vehicle="rover", **props):
    doc = yard_mission(vehicle, laps=1)
    doc["features"][0]["properties"].update(props)
    return plan_geo_mission(parse_mission(doc, source="yard"), *STATE)


@pytest.mark.parametrize("vehicle", ["rover", "copter"])
def test_the_layout_says_where_the_built_items_are(vehicle):
    planned = _planned(vehicle)
    items, fence = mission_items(planned)
    lay = planned.layout
    assert lay == patrol_layout(vehicle, len(planned.plan.path), fence_items=len(fence))
    assert lay.items == len(items) and lay.home is None and lay.first_item == 0
    assert items[lay.speed].command == MAV_CMD_DO_CHANGE_SPEED
    wps = items[lay.first_waypoint:lay.first_waypoint + lay.waypoints]
    assert {it.command for it in wps} == {MAV_CMD_NAV_WAYPOINT} and lay.waypoints == len(wps)
    if vehicle == "copter":
        assert items[lay.takeoff].command == MAV_CMD_NAV_TAKEOFF
        assert items[lay.rtl].command == MAV_CMD_NAV_RETURN_TO_LAUNCH == items[-1].command
    else:
        assert lay.takeoff is None and lay.rtl is None and wps[-1] is items[-1]
    # as ArduPilot stores it: home in front, everything one on
    up = uploaded_items(planned)
    st = lay.stored(home_is_item0=True)
    assert (st.items, st.home, st.first_item) == (len(up), 0, 1) == (item_count(planned), 0, 1)
    assert up[st.waypoint_seq(0)].key()[1:] == items[lay.first_waypoint].key()[1:]
    assert st.waypoint_index(st.waypoint_seq(7)) == 7
    assert lay.stored(home_is_item0=False) is lay and st.stored(True) is st
    assert item_count(planned, home_item=False) == len(items)


def test_a_plain_layout_knows_home_but_no_patrol():
    lay = MissionLayout.plain(5, home=True)
    assert (lay.home, lay.first_item, lay.last_item) == (0, 1, 4)
    assert lay.without_home("abcde") == ("a", list("bcde"))
    assert MissionLayout.plain(5).without_home("abcde") == (None, list("abcde"))
    assert MissionLayout.plain(0, home=True).home is None
    with pytest.raises(ValueError, match="not planned here"):
        lay.waypoint_index(3)


def test_the_key_of_this_mission_belongs_to_it_whatever_the_autopilot_reports():
    planned = _planned("copter")
    items, _ = mission_items(planned)
    assert key_mismatch(planned, items) is None
    up = uploaded_items(planned)
    assert key_mismatch(planned, up, layout=MissionLayout.plain(len(up), home=True)) is None
    # what an autopilot changes on the way (frame 6 reported as 3, ArduPilot's own home,
    # NAV_WAYPOINT's radius dropped, altitude in cm) is not another mission
    back = [replace(it, frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param2=0.0, z=round(it.z, 2))
            for it in up]
    back[0] = replace(back[0], x=back[0].x + 5000)
    home = MissionLayout.plain(len(back), home=True)
    assert key_mismatch(planned, back, layout=home, exact=False) is None
    # a mission file is the key's only as it was written: another speed is another mission
    assert key_mismatch(planned, back, layout=home) == (
        f"{len(back)} items where the key's mission has {len(back)}; the first difference "
        "is at item 1")
    slower = [replace(it, param2=1.5) if it.command == MAV_CMD_DO_CHANGE_SPEED else it
              for it in items]
    assert key_mismatch(planned, slower).endswith(f"item {planned.layout.speed}")
    assert key_mismatch(planned, slower, exact=False) is None


def test_another_key_or_another_mission_is_refused_with_the_first_difference():
    planned = _planned("rover")
    items, _ = mission_items(planned)
    other = plan_geo_mission(planned.geo, 0.3, 0.7)  # another key, the same mission
    theirs, _ = mission_items(other)
    # a file: the first item the other key changes is its speed (another zig-zag, another
    # length in the same t_max); a vehicle: the first waypoint it moves
    why = key_mismatch(other, items)
    assert items[0].param2 != theirs[0].param2
    assert why == (f"{len(items)} items where the key's mission has {len(theirs)}; the first "
                   "difference is at item 0")
    k = next(i for i, (a, b) in enumerate(zip(items, theirs)) if (a.x, a.y) != (b.x, b.y))
    assert k >= planned.layout.first_waypoint
    assert key_mismatch(other, items, exact=False).endswith(f"is at item {k}")
    up = uploaded_items(planned)
    why = key_mismatch(other, up, layout=MissionLayout.plain(len(up), home=True), exact=False)
    assert why is not None and why.endswith(f"item {k + 1}")  # numbered as the vehicle does
    assert key_mismatch(planned, items[:-1]).endswith(f"item {len(items) - 1}")


def test_a_key_bound_to_another_mission_document_is_refused():
    planned = _planned("rover")
    key, changed = bind_key(MissionKey(*STATE), planned)
    assert changed and key_mismatch(key, planned.geo) is None
    assert bind_key(key, planned) == (key, False)
    assert key_mismatch(MissionKey(*STATE), planned.geo) is None  # not bound yet: any mission
    faster = _planned("rover", alpha_m=2.5)  # the same route, other parameters
    assert key_mismatch(key, faster.geo) == "the key's mission is 'yard', or has other parameters"
    assert key_mismatch(planned, faster.geo) == key_mismatch(key, faster.geo)
    with pytest.raises(KeyFileError, match="belongs to another mission: the key's mission is"):
        bind_key(key, faster)
