"""Mission files: .plan (QGroundControl), .waypoints (WPL 110), path GeoJSON.

pymavlink's own ``mavwp.MAVWPLoader`` is the judge of the .waypoints file; MAVSDK's importers
and MAVProxy's conversion are exercised in test_formats_peers.py.
"""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protean_mav.errors import MissionInputError
from protean_mav.formats import e7_float, e7_text
from protean_mav.formats.geojson_out import path_geojson
from protean_mav.formats.qgc_plan import plan_json, read_plan
from protean_mav.formats.wpl import read_waypoints, waypoints_text
from protean_mav.mission import mavlink_enums as mi
from protean_mav.mission.item_builder import build_fence_items, build_mission_items
from protean_mav.mission.items import MissionItem, deg_to_e7, home_item
from protean_mav.mission.spec import NamedPolygon

HOME = (8.545594, 47.397742, 0.0)


def f32(v: float) -> int:
    return struct.unpack("<I", struct.pack("<f", float(v)))[0]


def sample_mission(vehicle="rover", n=60, seed=3):
    rng = np.random.default_rng(seed)
    wps = np.column_stack([HOME[0] + rng.uniform(-0.002, 0.002, n),
                           HOME[1] + rng.uniform(-0.002, 0.002, n)])
    items = build_mission_items(wps, altitude_m=0.0 if vehicle == "rover" else 12.5,
                                vehicle=vehicle, speed_mps=1.1301810375, acceptance_radius_m=0.8,
                                home_lonlat=HOME[:2])
    boundary = [(8.543, 47.396), (8.548, 47.396), (8.548, 47.399), (8.543, 47.399)]
    obstacles = [[(8.5456, 47.3978), (8.5458, 47.3978), (8.5458, 47.3979), (8.5456, 47.3979)],
                 [(8.5446, 47.3968), (8.5448, 47.3968), (8.5447, 47.3970)]]
    return items, build_fence_items(boundary, obstacles)


def keys(items):
    return [it.key() for it in items]


# ------------------------------------------------------------------------------ WPL 110


@pytest.mark.parametrize("vehicle", ["rover", "copter"])
def test_waypoints_load_in_pymavlink_mavwp(tmp_path, vehicle):
    from pymavlink import mavwp

    items, fence = sample_mission(vehicle)
    path = tmp_path / "mission.waypoints"
    path.write_text(waypoints_text(items, HOME), encoding="utf-8")
    plan = json.loads(plan_json(items, fence, HOME, vehicle))

    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(plan["mission"]["items"]) + 1
    assert loader.count() == len(items) + 1
    home = loader.wp(0)
    assert (home.seq, home.current, home.frame, home.command) == (0, 1, 0, 16)
    assert deg_to_e7(home.x) == 473977420 and deg_to_e7(home.y) == 85455940
    for i, (item, pj) in enumerate(zip(items, plan["mission"]["items"]), start=1):
        w = loader.wp(i)
        assert w.seq == i and w.current == 0
        assert (w.command, w.frame, w.autocontinue) == (item.command, item.frame,
                                                        item.autocontinue)
        assert (w.command, w.frame) == (pj["command"], pj["frame"])
        for got, want in zip((w.param1, w.param2, w.param3, w.param4, w.z),
                             (item.param1, item.param2, item.param3, item.param4, item.z)):
            assert f32(got) == f32(want)
        if item.command in (mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_TAKEOFF):
            # rounding (QGC, MAVSDK, us) and truncating (MAVProxy: int(x * 1e7)) readers agree
            assert deg_to_e7(w.x) == item.x == int(w.x * 1e7)
            assert deg_to_e7(w.y) == item.y == int(w.y * 1e7)
            assert deg_to_e7(w.x) == deg_to_e7(pj["params"][4])
            assert deg_to_e7(w.y) == deg_to_e7(pj["params"][5])
        else:
            assert (w.x, w.y) == (item.x, item.y) == (0, 0)


def test_waypoints_text_layout():
    items, _ = sample_mission("copter", n=2)
    lines = waypoints_text(items, HOME).splitlines()
    assert lines[0] == "QGC WPL 110"
    assert lines[1].split("\t") == ["0", "1", "0", "16", "0", "0", "0", "0", "47.397742025",
                                    "8.545594025", "0", "1"]
    assert lines[2].split("\t")[:4] == ["1", "0", "3", "22"]
    assert lines[2].split("\t")[7] == "0"
    assert all(len(ln.split("\t")) == 12 for ln in lines[1:])
    assert [ln.split("\t")[0] for ln in lines[1:]] == [str(i) for i in range(len(items) + 1)]


def test_waypoints_round_trip_and_determinism():
    items, _ = sample_mission("copter")
    text = waypoints_text(items, HOME)
    assert text == waypoints_text(list(items), HOME)
    home, back = read_waypoints(text)
    assert keys(back) == keys(items)
    assert home.key() == home_item(HOME[:2], HOME[2]).key()


def test_read_waypoints_accepts_mission_planner_home_and_comments():
    text = ("QGC WPL 110\r\n# written by Mission Planner\r\n"
            "0\t1\t0\t0\t0\t0\t0\t0\t47.3977420\t8.5455940\t488.5\t1\r\n"
            "1\t0\t3\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t47.39780000"
            "\t8.54560000\t10.000000\t1\r\n")
    home, items = read_waypoints(text)
    assert (home.command, home.x, home.y, home.z) == (16, 473977420, 85455940, 488.5)
    assert (items[0].seq, items[0].frame, items[0].x, items[0].y) == (0, 3, 473978000, 85456000)


def test_files_use_the_one_frame_rule_for_x_y():
    """x/y are lat/lon exactly when the frame is global and the command has a location
    (mission_protocol.constants.xy_is_latlon): a Mission Planner LOITER_UNLIM (17) or
    DO_SET_ROI (201) in frame 3 carries degrees (it was read as an integer when the rule
    was a list of six commands), DO_CHANGE_SPEED in frame 3 carries plain params."""
    text = ("QGC WPL 110\n"
            "0\t1\t0\t16\t0\t0\t0\t0\t47.3977420\t8.5455940\t488.5\t1\n"
            "1\t0\t3\t17\t0\t0\t5\t0\t47.39780000\t8.54560000\t10\t1\n"
            "2\t0\t3\t201\t0\t0\t0\t0\t47.39790000\t8.54570000\t0\t1\n"
            "3\t0\t3\t178\t1\t2.5\t-1\t0\t0\t0\t0\t1\n")
    home, items = read_waypoints(text)
    assert [(it.x, it.y) for it in items] == [(473978000, 85456000), (473979000, 85457000),
                                              (0, 0)]
    back = read_waypoints(waypoints_text(items, home))[1]
    assert [it.key() for it in back] == [it.key() for it in items]
    assert read_plan(plan_json(items, [], (8.5455940, 47.3977420, 488.5), "rover"))[0] == items


@pytest.mark.parametrize("text,match", [
    ("", "not a QGC WPL 110 file"),
    ("QGC WPL 100\n", r"not a QGC WPL 110 file \(first line 'QGC WPL 100'\)"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\n", "line 2 has 7 fields, a WPL 110 item has 12"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t8.5\t0\t1\n", "line 2: could not convert"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47\t8.5\t0\t1\n2\t0\t3\t16\t0\t0\t0\t0\t47\t8\t0\t1\n",
     "line 3 has index 2, expected 1"),
    ("QGC WPL 110\n", "no items"),
])
def test_read_waypoints_errors(text, match):
    with pytest.raises(MissionInputError, match=match):
        read_waypoints(text, source="m.waypoints")


# ------------------------------------------------------------------------------ .plan


@pytest.mark.parametrize("vehicle,vtype", [("rover", 10), ("copter", 2)])
def test_plan_has_qgc_structure(vehicle, vtype):
    items, fence = sample_mission(vehicle)
    doc = json.loads(plan_json(items, fence, HOME, vehicle))
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "protean-mav")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 3, vtype)
    assert m["globalPlanAltitudeMode"] == 1
    # no cruiseSpeed/hoverSpeed: Mission Planner reads them as C# ints (docs/formats.md)
    assert "cruiseSpeed" not in m and "hoverSpeed" not in m
    assert m["plannedHomePosition"] == [47.397742025, 8.545594025, 0.0]
    assert len(m["items"]) == len(items)
    for k, (pj, item) in enumerate(zip(m["items"], items), start=1):
        base = {"autoContinue", "command", "doJumpId", "frame", "params", "type"}
        if item.command in (16, 22):  # positioned: QGC's three altitude keys
            assert set(pj) == base | {"AltitudeMode", "Altitude", "AMSLAltAboveTerrain"}
            assert (pj["AltitudeMode"], pj["Altitude"], pj["AMSLAltAboveTerrain"]) == (
                1, item.z, None)
        else:
            assert set(pj) == base
        assert pj["type"] == "SimpleItem" and pj["doJumpId"] == k
        assert pj["autoContinue"] is True
        assert (pj["command"], pj["frame"]) == (item.command, item.frame)
        assert len(pj["params"]) == 7
        if math.isnan(item.param4):
            assert pj["params"][3] is None
    fence_doc = doc["geoFence"]
    assert fence_doc["version"] == 2 and fence_doc["circles"] == []
    polys = fence_doc["polygons"]
    assert [(p["inclusion"], len(p["polygon"]), p["version"]) for p in polys] == [
        (True, 4, 1), (False, 4, 1), (False, 3, 1)]
    assert polys[0]["polygon"][0] == [47.396000025, 8.543000025]  # [lat, lon]
    assert doc["rallyPoints"] == {"points": [], "version": 2}


def test_plan_round_trip_and_determinism():
    items, fence = sample_mission("copter")
    text = plan_json(items, fence, HOME, "copter")
    assert text == plan_json(list(items), list(fence), HOME, "copter")
    assert "NaN" not in text and "Infinity" not in text
    back, fence_back, home = read_plan(text)
    assert keys(back) == keys(items)
    assert keys(fence_back) == keys(fence)
    assert home == (8.545594, 47.397742, 0.0)


def test_plan_without_fence():
    items, _ = sample_mission("rover", n=3)
    back, fence_back, _ = read_plan(plan_json(items, [], HOME, "rover"))
    assert keys(back) == keys(items) and fence_back == []


def test_plan_writer_refuses_bad_input():
    items, fence = sample_mission("rover", n=3)
    with pytest.raises(ValueError, match="vehicle"):
        plan_json(items, fence, HOME, "boat")
    with pytest.raises(ValueError, match="at least one"):
        plan_json([], fence, HOME, "rover")
    with pytest.raises(ValueError, match="not a mission item"):
        plan_json(fence, [], HOME, "rover")
    with pytest.raises(ValueError, match="do not form a 4-vertex polygon"):
        plan_json(items, fence[:3], HOME, "rover")


def _plan_doc():
    items, fence = sample_mission("rover", n=3)
    return json.loads(plan_json(items, fence, HOME, "rover"))


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.update(fileType="Mission"), "not a QGroundControl plan"),
    (lambda d: d.update(version=2), "unsupported plan version 2"),
    (lambda d: d["mission"].update(version=1), "unsupported mission version 1"),
    (lambda d: d["mission"].update(items=[]), "mission has no items"),
    (lambda d: d["mission"]["items"][1].update(type="ComplexItem"),
     "mission item 2 is a 'ComplexItem'; only SimpleItem"),
    (lambda d: d["mission"]["items"][0].update(params=[0, 0]), "params must be a list of 7"),
    (lambda d: d["mission"]["items"][0].update(command="16"), "command must be an integer"),
    (lambda d: d["mission"]["items"][1]["params"].__setitem__(4, None),
     "mission item 2 param5 must be a number"),
    (lambda d: d["mission"].update(plannedHomePosition=[47.0]), "plannedHomePosition must be"),
    (lambda d: d["geoFence"]["circles"].append({"circle": {}}), "circles are not supported"),
    (lambda d: d["geoFence"]["polygons"][0].update(polygon=[[47, 8], [47.1, 8]]),
     "geoFence polygon 1 does not close: it has 2 vertices"),
    (lambda d: d["rallyPoints"]["points"].append([47, 8, 10]), "rally points are not supported"),
])
def test_read_plan_errors(mutate, match):
    doc = _plan_doc()
    mutate(doc)
    with pytest.raises(MissionInputError, match=match):
        read_plan(json.dumps(doc), source="m.plan")


def test_read_plan_rejects_non_json_and_nan():
    with pytest.raises(MissionInputError, match=r"m.plan: not valid JSON.*line 1, column 2"):
        read_plan("{,}", source="m.plan")
    with pytest.raises(MissionInputError, match="NaN is not a JSON number"):
        read_plan('{"fileType": "Plan", "x": NaN}', source="m.plan")


def test_read_plan_of_a_qgc_written_file():
    """The example from QGC's "Plan File Format" page (values, not its text)."""
    doc = {"fileType": "Plan", "geoFence": {"circles": [], "polygons": [], "version": 2},
           "groundStation": "QGroundControl", "version": 1,
           "mission": {"cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1,
                       "hoverSpeed": 5, "version": 2, "vehicleType": 2,
                       "plannedHomePosition": [47.3977419, 8.545594, 487.989],
                       "items": [{"AMSLAltAboveTerrain": None, "Altitude": 50, "AltitudeMode": 0,
                                  "autoContinue": True, "command": 22, "doJumpId": 1,
                                  "frame": 3, "params": [15, 0, 0, None, 47.3985099,
                                                         8.5451002, 50],
                                  "type": "SimpleItem"}]},
           "rallyPoints": {"points": [], "version": 2}}
    items, fence, home = read_plan(json.dumps(doc))
    (it,) = items
    assert (it.command, it.frame, it.x, it.y, it.z, it.param1) == (22, 3, 473985099, 85451002,
                                                                   50.0, 15.0)
    assert math.isnan(it.param4)
    assert home == (8.545594, 47.3977419, 487.989)


# ------------------------------------------------------------------------------ properties

E7_LAT = st.integers(-900000000, 900000000)
E7_LON = st.integers(-1800000000, 1799999999)
PARAM = st.one_of(st.floats(width=32, allow_nan=False, allow_infinity=False),
                  st.just(math.nan))


@st.composite
def mission_item(draw, seq):
    cmd = draw(st.sampled_from([mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_TAKEOFF,
                                mi.MAV_CMD_DO_CHANGE_SPEED, mi.MAV_CMD_NAV_RETURN_TO_LAUNCH]))
    located = cmd in (mi.MAV_CMD_NAV_WAYPOINT, mi.MAV_CMD_NAV_TAKEOFF)
    return MissionItem(
        seq=seq,
        frame=draw(st.sampled_from([0, 3, 5, 6])) if located else mi.MAV_FRAME_MISSION,
        command=cmd, autocontinue=draw(st.sampled_from([0, 1])),
        param1=draw(PARAM), param2=draw(PARAM), param3=draw(PARAM), param4=draw(PARAM),
        x=draw(E7_LAT) if located else draw(st.integers(-1000, 1000)),
        y=draw(E7_LON) if located else draw(st.integers(-1000, 1000)),
        z=draw(st.floats(-1000, 10000, width=32)),
    )


@st.composite
def missions(draw):
    n = draw(st.integers(1, 12))
    return [draw(mission_item(i)) for i in range(n)]


@st.composite
def fences(draw):
    polys = []
    for _ in range(draw(st.integers(0, 3))):
        verts = draw(st.lists(st.tuples(E7_LON, E7_LAT), min_size=3, max_size=6, unique=True))
        polys.append([(lon / 1e7, lat / 1e7) for lon, lat in verts])
    return polys


@settings(max_examples=150, deadline=None)
@given(missions(), st.tuples(st.integers(-1800000000, 1799999999).map(lambda v: v / 1e7),
                             st.integers(-900000000, 900000000).map(lambda v: v / 1e7),
                             st.floats(-500, 9000)))
def test_waypoints_round_trip_exact(items, home):
    h, back = read_waypoints(waypoints_text(items, home))
    assert keys(back) == keys(items)
    assert (h.x, h.y) == (deg_to_e7(home[1]), deg_to_e7(home[0]))


@settings(max_examples=150, deadline=None)
@given(missions(), fences(), st.sampled_from(["rover", "copter"]))
def test_plan_round_trip_exact(items, polys, vehicle):
    fence = build_fence_items(polys[0], polys[1:]) if polys else []
    back, fence_back, _ = read_plan(plan_json(items, fence, HOME, vehicle))
    assert keys(back) == keys(items)
    assert keys(fence_back) == keys(fence)


@given(st.integers(-1800000000, 1800000000))
def test_latlon_text_survives_rounding_and_truncating_readers(v):
    value = float(e7_text(v))
    assert deg_to_e7(value) == v  # QGC, MAVSDK, protean-mav
    assert int(value * 1e7) == v  # MAVProxy, Mission Planner
    assert abs(value * 1e7 - v) <= 0.25 + 1e-6


def test_the_float_is_the_texts_value():
    """e7_float skips the text; JSON writers' bytes rest on it giving the very same double."""
    rng = np.random.default_rng(7)
    vs = [int(v) for v in rng.integers(-1800000000, 1800000001, 40_000)]
    vs += [k * 10**7 + d for k in range(-180, 181) for d in (-1, 0, 1)] + list(range(-999, 1000))
    bad = [v for v in vs if repr(e7_float(v)) != repr(float(e7_text(v)))]
    assert bad == []


# ------------------------------------------------------------------------------ GeoJSON out


def test_path_geojson_structure_and_rounding():
    from shapely.geometry import Polygon, shape

    ref = [[8.5455940, 47.397742], [8.5462, 47.397742], [8.5462, 47.3982], [8.5455940, 47.397742]]
    wps = np.array([[8.545594, 47.397742], [8.54580001234567, 47.39775000987654],
                    [8.5462, 47.397742], [8.5462, 47.3982]])
    danger = [NamedPolygon("road", Polygon([(8.5457, 47.3976), (8.5461, 47.3976),
                                            (8.5461, 47.3979)]))]
    obstacles = [NamedPolygon("shed", Polygon([(8.5470, 47.3990), (8.5471, 47.3990),
                                               (8.5471, 47.3991)]), known=False)]
    boundary = [(8.544, 47.396), (8.548, 47.396), (8.548, 47.399), (8.544, 47.399)]
    text = path_geojson(reference_lonlat=ref, waypoints_lonlat=wps, t_s=[0, 1, 2.5, 3.25],
                        is_awg=[False, True, False, False], lap=[1, 1, 1, 1], name="demo",
                        speed_mps=0.9651, alpha_m=1.7, danger=danger, obstacles=obstacles,
                        boundary=boundary, altered_properties={"tmax_s": 120.0})
    doc = json.loads(text)
    assert doc["type"] == "FeatureCollection" and doc["name"] == "demo"
    roles = [f["properties"]["role"] for f in doc["features"]]
    assert roles == ["reference", "altered"] + ["waypoint"] * 4 + ["danger", "obstacle",
                                                                   "boundary"]
    for f in doc["features"]:
        assert shape(f["geometry"]).is_valid
    altered = doc["features"][1]
    assert altered["geometry"]["coordinates"][1] == [8.54580001, 47.39775001]
    p = altered["properties"]
    assert (p["speed_mps"], p["alpha_m"], p["waypoints"], p["duration_s"], p["tmax_s"]) == (
        0.9651, 1.7, 4, 3.25, 120.0)
    assert 80.0 < p["length_m"] < 130.0  # geodesic length of the four points
    pts = doc["features"][2:6]
    assert [(q["properties"]["seq"], q["properties"]["t_s"], q["properties"]["awg"],
             q["properties"]["lap"]) for q in pts] == [(0, 0.0, False, 1), (1, 1.0, True, 1),
                                                       (2, 2.5, False, 1), (3, 3.25, False, 1)]
    assert doc["features"][7]["properties"] == {"role": "obstacle", "name": "shed",
                                                "known": False}
    ring = doc["features"][8]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and len(ring) == 5
    again = path_geojson(reference_lonlat=ref, waypoints_lonlat=wps.copy(),
                         t_s=[0, 1, 2.5, 3.25], is_awg=[False, True, False, False],
                         lap=[1, 1, 1, 1], name="demo", speed_mps=0.9651, alpha_m=1.7,
                         danger=danger, obstacles=obstacles, boundary=boundary,
                         altered_properties={"tmax_s": 120.0})
    assert again == text


def test_path_geojson_rejects_mismatched_arrays():
    with pytest.raises(ValueError, match="differ in length"):
        path_geojson(reference_lonlat=[[0, 0], [0, 1]], waypoints_lonlat=[[0, 0], [0, 1]],
                     t_s=[0], is_awg=[True, False], lap=[1, 1])
