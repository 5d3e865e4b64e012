"""Mission items built from planned positions: shapes per vehicle, fence items, home item."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from protean_mav.errors import InfeasibleMissionError, MissionInputError
from protean_mav.mission import mavlink_enums as mi
from protean_mav.mission.item_builder import (
    MAX_MISSION_ITEMS,
    build_fence_items,
    build_mission_items,
)
from protean_mav.mission.items import deg_to_e7, home_item

HOME = (8.545594, 47.397742)
WPS = np.array([[8.5456, 47.39775], [8.54561, 47.39776], [8.545621, 47.397771]])


def build(vehicle="rover", **kw):
    args = dict(altitude_m=0.0 if vehicle == "rover" else 15.0, vehicle=vehicle,
                speed_mps=1.25, acceptance_radius_m=0.4, home_lonlat=HOME)
    args.update(kw)
    return build_mission_items(WPS, **args)


def test_rover_items():
    items = build("rover")
    assert [it.seq for it in items] == list(range(len(items)))
    assert len(items) == 1 + len(WPS)
    speed = items[0]
    assert (speed.command, speed.frame) == (mi.MAV_CMD_DO_CHANGE_SPEED, mi.MAV_FRAME_MISSION)
    assert (speed.param1, speed.param2, speed.param3) == (1.0, 1.25, -1.0)
    for it, (lon, lat) in zip(items[1:], WPS):
        assert it.command == mi.MAV_CMD_NAV_WAYPOINT
        assert it.frame == mi.MAV_FRAME_GLOBAL_RELATIVE_ALT  # 3, as QGC and MP edit it
        # yaw 0: ArduPilot keeps only param1 of NAV_WAYPOINT, and a null in a .plan would be
        # read as 0 by Mission Planner anyway (docs/formats.md)
        assert (it.param1, it.param2, it.param3, it.param4) == (0.0, 0.4, 0.0, 0.0)
        assert (it.x, it.y) == (deg_to_e7(lat), deg_to_e7(lon))
        assert it.z == 0.0 and it.mission_type == mi.MAV_MISSION_TYPE_MISSION
        assert it.current == 0 and it.autocontinue == 1
    assert items[1].x == 473977500 and items[1].y == 85456000


def test_copter_items():
    items = build("copter")
    cmds = [it.command for it in items]
    assert cmds == [mi.MAV_CMD_NAV_TAKEOFF, mi.MAV_CMD_DO_CHANGE_SPEED] + \
        [mi.MAV_CMD_NAV_WAYPOINT] * len(WPS) + [mi.MAV_CMD_NAV_RETURN_TO_LAUNCH]
    takeoff = items[0]
    assert takeoff.frame == mi.MAV_FRAME_GLOBAL_RELATIVE_ALT and takeoff.param4 == 0.0
    assert (takeoff.x, takeoff.y, takeoff.z) == (deg_to_e7(HOME[1]), deg_to_e7(HOME[0]),
                                                 15.0)
    assert all(it.z == 15.0 for it in items[2:-1])
    assert items[-1].frame == mi.MAV_FRAME_MISSION
    assert [it.seq for it in items] == list(range(len(items)))


def test_antimeridian_longitudes_fit_int32():
    items = build_mission_items([[180.0, -16.5], [-179.9999999, -16.5]], altitude_m=0.0,
                                vehicle="rover", speed_mps=1.0, acceptance_radius_m=0.5,
                                home_lonlat=(180.0, -16.5))
    assert items[1].y == -1800000000 and items[2].y == -1799999999


@pytest.mark.parametrize("kw,exc,match", [
    ({"vehicle": "boat"}, MissionInputError, "vehicle must be one of"),
    ({"speed_mps": 0.0}, MissionInputError, "speed_mps must be a positive"),
    ({"speed_mps": math.nan}, MissionInputError, "speed_mps must be a positive"),
    ({"acceptance_radius_m": -1.0}, MissionInputError, "acceptance_radius_m must be"),
    ({"altitude_m": -1.0}, MissionInputError, "altitude_m must be a finite number >= 0"),
    ({"home_lonlat": (8.5, 95.0)}, MissionInputError, "latitude outside"),
])
def test_bad_arguments(kw, exc, match):
    with pytest.raises(exc, match=match):
        build(**kw)


def test_copter_needs_altitude():
    with pytest.raises(MissionInputError, match="copter patrol needs altitude_m > 0"):
        build("copter", altitude_m=0.0)


def test_empty_and_non_finite_waypoints():
    with pytest.raises(InfeasibleMissionError, match="no waypoints"):
        build_mission_items(np.zeros((0, 2)), altitude_m=0, vehicle="rover", speed_mps=1,
                            acceptance_radius_m=1, home_lonlat=HOME)
    with pytest.raises(MissionInputError, match="non-finite"):
        build_mission_items([[math.nan, 1.0]], altitude_m=0, vehicle="rover", speed_mps=1,
                            acceptance_radius_m=1, home_lonlat=HOME)


def test_too_many_items_for_mavlink():
    many = np.tile(WPS[:1], (MAX_MISSION_ITEMS, 1))
    with pytest.raises(InfeasibleMissionError, match="MAVLink allows at most 65535"):
        build_mission_items(many, altitude_m=0, vehicle="rover", speed_mps=1,
                            acceptance_radius_m=1, home_lonlat=HOME)


def test_home_item():
    h = home_item(HOME, 488.5)
    assert (h.seq, h.frame, h.command, h.current, h.autocontinue) == (
        0, mi.MAV_FRAME_GLOBAL, mi.MAV_CMD_NAV_WAYPOINT, 1, 1)
    assert (h.x, h.y, h.z) == (473977420, 85455940, 488.5)


def test_fence_items():
    boundary = [(8.544, 47.397), (8.547, 47.397), (8.547, 47.399), (8.544, 47.399),
                (8.544, 47.397)]
    obstacle_a = Polygon([(8.5455, 47.3975), (8.5457, 47.3975), (8.5456, 47.3977)])
    obstacle_b = [(8.5460, 47.3980), (8.5462, 47.3980), (8.5462, 47.3982), (8.5460, 47.3982)]
    items = build_fence_items(boundary, [obstacle_a, obstacle_b])
    assert [it.seq for it in items] == list(range(4 + 3 + 4))
    assert all(it.mission_type == mi.MAV_MISSION_TYPE_FENCE for it in items)
    assert [it.command for it in items] == (
        [mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
        + [mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 7)
    assert [it.param1 for it in items] == [4.0] * 4 + [3.0] * 3 + [4.0] * 4
    assert (items[0].x, items[0].y) == (473970000, 85440000)
    assert (items[4].x, items[4].y) == (473975000, 85455000)


def test_fence_without_boundary_and_bad_ring():
    assert build_fence_items(None, []) == []
    items = build_fence_items(None, [[(0.0, 0.0), (0.001, 0.0), (0.0, 0.001)]])
    assert [it.command for it in items] == [mi.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION] * 3
    with pytest.raises(MissionInputError, match="obstacle #1 has 2 vertices"):
        build_fence_items(None, [[(0.0, 0.0), (0.001, 0.0), (0.0, 0.0)]])


def test_vectorised_degE7_matches_deg_to_e7_bit_for_bit():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from protean_mav.mission.item_builder import _deg_to_e7_array

    @settings(max_examples=300, deadline=None)
    @given(st.lists(st.floats(-180.0, 180.0), min_size=1, max_size=50))
    def check(values):
        got = _deg_to_e7_array(np.array(values)).tolist()
        assert got == [deg_to_e7(v) for v in values]

    check()
    halves = np.array([0.00000005, -0.00000005, 0.00000015, -47.39774205, 8.54559395])
    assert _deg_to_e7_array(halves).tolist() == [deg_to_e7(v) for v in halves]
