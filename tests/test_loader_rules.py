"""Our mission files, read by the rules of the programs users open them in.

The rules below are our own re-implementation of what each loader's source checks (read in
those sources; docs/formats.md cites the file for every rule). pymavlink is installed here,
so its ``MAVWPLoader`` is run itself rather than re-implemented.

* QGroundControl: ``PlanMasterController`` header (``JsonHelper::validateExternalQGCJsonFile``),
  ``MissionController::_loadJsonMissionFileV2`` (root keys and types), ``MissionItem::load``
  (item keys, 7 params, params 1-4 number or null), ``SimpleMissionItem::load`` (altitude keys:
  all three or none; without them the mode follows the frame, relative only for frame 3),
  ``SimpleMissionItem::friendlyEditAllowed`` (frames 0 and 3 get normal editing), the
  geofence polygons (``QGCFencePolygon``: version, inclusion, [lat, lon] vertices).
* Mission Planner: ``MissionFile.cs`` reads the .plan with Newtonsoft.Json into C# classes
  whose ``cruiseSpeed``, ``hoverSpeed``, ``firmwareType``, ``vehicleType``, ``version``,
  ``command``, ``doJumpId`` and ``frame`` are ``int`` (a number with a fraction or exponent
  cannot be read into one), ``plannedHomePosition`` is ``List<double>`` (no null), ``params``
  ``List<double?>`` turned into the item with ``?? 0`` (``Locationwp``); its frame column
  (``FlightPlanner.altmode``) knows 3 Relative, 0 Absolute, 10 Terrain. Its .waypoints reader
  (``WaypointFile.ReadWaypointFile``) splits on tab/space/comma, skips lines of <= 9 fields,
  and takes frame 3 as relative, 10 as terrain, anything else as absolute.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest
from cli_helpers import MISSIONS

from protean_mav.mission.geojson import load_mission
from protean_mav.planning.outputs import render_outputs
from protean_mav.planning.plan_mission import plan_geo_mission

STATE = (0.4, 0.644)
BUNDLED = sorted(p.stem for p in MISSIONS.glob("*.geojson"))
COPTER_ALT_M = 17.5
#: Commands whose item "specifies a coordinate" (QGC's MavCmdInfo) among those we write.
LOCATED = {16, 21, 22}


class LoaderRefused(Exception):
    """The loader would refuse the file (its error, in our words)."""


# --------------------------------------------------------------------------- QGroundControl

ALT_MODE_RELATIVE, ALT_MODE_ABSOLUTE = 1, 2


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _qgc_keys(obj: dict, spec: list[tuple[str, str, bool]], where: str) -> None:
    """JsonHelper::validateKeys: required keys present, present keys of the given type.
    'Double' takes a number; 'Null' (a possible NaN) takes a number or null."""
    for key, kind, required in spec:
        if key not in obj:
            if required:
                raise LoaderRefused(f"{where}: required key {key} missing")
            continue
        v = obj[key]
        ok = {"Double": _is_number(v), "Null": v is None or _is_number(v),
              "String": isinstance(v, str), "Bool": isinstance(v, bool),
              "Array": isinstance(v, list), "Object": isinstance(v, dict)}[kind]
        if not ok:
            raise LoaderRefused(f"{where}: key {key} is {v!r}, expected {kind}")


def qgc_load_plan(text: str) -> dict:
    """What QGroundControl reads from a .plan, or LoaderRefused."""
    doc = json.loads(text)  # QJsonDocument: strict JSON (no NaN literal either)
    _qgc_keys(doc, [("groundStation", "String", True), ("fileType", "String", True),
                    ("version", "Double", True)], "plan")
    if doc["fileType"] != "Plan" or doc["version"] != 1:
        raise LoaderRefused("not a version 1 Plan file")
    mission = doc.get("mission")
    if not isinstance(mission, dict):
        raise LoaderRefused("no mission object")
    _qgc_keys(mission, [("version", "Double", True)], "mission")
    if mission["version"] != 2:
        raise LoaderRefused("mission version is not 2")
    _qgc_keys(mission, [("plannedHomePosition", "Array", True), ("items", "Array", True),
                        ("firmwareType", "Double", True), ("vehicleType", "Double", False),
                        ("cruiseSpeed", "Double", False), ("hoverSpeed", "Double", False),
                        ("globalPlanAltitudeMode", "Double", False)], "mission")
    home = mission["plannedHomePosition"]
    if len(home) != 3 or not all(v is None or _is_number(v) for v in home):
        raise LoaderRefused("plannedHomePosition must hold 3 numbers or nulls")
    items = []
    for i, it in enumerate(mission["items"]):
        where = f"mission item {i}"
        if not isinstance(it, dict):
            raise LoaderRefused(f"{where} is not an object")
        _qgc_keys(it, [("type", "String", True)], where)
        if it["type"] != "SimpleItem":
            raise LoaderRefused(f"{where}: not a SimpleItem")
        _qgc_keys(it, [("frame", "Double", True), ("command", "Double", True),
                       ("params", "Array", True), ("autoContinue", "Bool", True),
                       ("doJumpId", "Double", False)], where)
        params = it["params"]
        if len(params) != 7:
            raise LoaderRefused(f"{where}: params must contain 7 values")
        if not all(v is None or _is_number(v) for v in params[:4]):
            raise LoaderRefused(f"{where}: param 1-4 must be double or null")
        nan = [math.nan if v is None else float(v) for v in params]
        frame, command = int(it["frame"]), int(it["command"])
        mode = altitude = None
        if command in LOCATED:  # specifiesAltitude()
            keys = ("AltitudeMode", "Altitude", "AMSLAltAboveTerrain")
            if any(k in it for k in keys):
                _qgc_keys(it, [("AltitudeMode", "Double", True), ("Altitude", "Double", True),
                               ("AMSLAltAboveTerrain", "Null", True)], where)
                mode, altitude = int(it["AltitudeMode"]), float(it["Altitude"])
            else:  # the mode follows the frame: relative only for frame 3
                mode = ALT_MODE_RELATIVE if frame == 3 else ALT_MODE_ABSOLUTE
                altitude = nan[6]
        raw_edit = (not it["autoContinue"]) or (command in LOCATED and frame not in (0, 3))
        items.append({"command": command, "frame": frame, "params": nan, "mode": mode,
                      "altitude": altitude, "raw_edit": raw_edit})
    fence = doc.get("geoFence", {})
    _qgc_keys(fence, [("version", "Double", True), ("polygons", "Array", False),
                      ("circles", "Array", False)], "geoFence")
    polygons = []
    for k, poly in enumerate(fence.get("polygons", [])):
        _qgc_keys(poly, [("version", "Double", True), ("inclusion", "Bool", True),
                         ("polygon", "Array", True)], f"fence polygon {k}")
        if not all(isinstance(v, list) and len(v) == 2 and all(_is_number(c) for c in v)
                   for v in poly["polygon"]):
            raise LoaderRefused(f"fence polygon {k}: a vertex is not [lat, lon]")
        polygons.append((poly["inclusion"], poly["polygon"]))
    return {"items": items, "home": home, "fence": polygons,
            "vehicle_type": mission.get("vehicleType")}


def qgc_load_waypoints(text: str) -> list[dict]:
    """MissionController::_loadTextMissionFile with MissionItem::load(QTextStream&): a header
    "QGC WPL 110" (three space-separated words), then every line split on tabs into exactly
    12 fields ("The mission file is corrupted" otherwise); line 0 is the planned home.
    Stricter than QGC in one point, on purpose: every field must be a plain decimal number.
    QGC converts with QString::toDouble and ignores failures (a field it cannot read becomes
    0); whether Qt takes "NaN" is Qt's business, so our files must not need it."""
    import re

    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines = lines[:-1]  # QTextStream is at its end after the last newline
    if not lines or lines[0].split(" ") != ["QGC", "WPL", "110"]:
        raise LoaderRefused("not compatible with this version of QGroundControl")
    number = re.compile(r"^-?\d+(\.\d+)?$")  # what QString::toDouble/toInt surely take
    items = []
    for line in lines[1:]:
        f = line.split("\t")
        if len(f) != 12 or not all(number.match(v) for v in f):
            raise LoaderRefused("The mission file is corrupted.")
        items.append({"command": int(f[3]), "frame": int(f[2]), "alt": float(f[10])})
    return items


# --------------------------------------------------------------------------- Mission Planner

MP_INT_FIELDS_MISSION = ("cruiseSpeed", "firmwareType", "hoverSpeed", "vehicleType", "version")
MP_INT_FIELDS_ITEM = ("command", "doJumpId", "frame")
MP_FRAME_COLUMN = {3: "Relative", 0: "Absolute", 10: "Terrain"}


class _Fraction(float):
    """A JSON number written with a fraction or an exponent (json's parse_float hook)."""


def _mp_int(v, where: str) -> int:
    """Newtonsoft.Json reading a JSON value into a C# int property."""
    if v is None:
        raise LoaderRefused(f"{where}: null into int")
    if isinstance(v, _Fraction) or isinstance(v, bool) or not isinstance(v, int):
        raise LoaderRefused(f"{where}: {v!r} is not a valid integer")
    if not -2**31 <= v < 2**31:
        raise LoaderRefused(f"{where}: {v} does not fit an Int32")
    return v


def mp_load_plan(text: str) -> list[dict]:
    """Mission Planner's .plan import: the home then one Locationwp per SimpleItem."""
    doc = json.loads(text, parse_float=_Fraction)
    mission = doc["mission"]
    for key in MP_INT_FIELDS_MISSION:
        if key in mission:
            _mp_int(mission[key], f"mission.{key}")
    _mp_int(doc.get("version", 0), "version")
    home = mission["plannedHomePosition"]
    if any(v is None for v in home):
        raise LoaderRefused("plannedHomePosition: null into double")
    cmds = [{"id": 16, "frame": 0, "lat": home[0], "lng": home[1], "alt": home[2],
             "p": [0.0] * 4}]
    for i, it in enumerate(mission["items"]):
        if it.get("type") != "SimpleItem":
            continue  # MP skips complex items
        for key in MP_INT_FIELDS_ITEM:
            if key in it:
                _mp_int(it[key], f"items[{i}].{key}")
        params = [0.0 if v is None else float(v) for v in it["params"]]  # ?? 0 (Locationwp)
        cmds.append({"id": it["command"], "frame": it["frame"], "p": params[:4],
                     "lat": params[4], "lng": params[5], "alt": params[6],
                     "nulls": [j + 1 for j, v in enumerate(it["params"]) if v is None]})
    return cmds


def mp_load_waypoints(text: str) -> list[dict]:
    """Mission Planner's WaypointFile.ReadWaypointFile, rule for rule."""
    import re

    lines = text.splitlines()
    if not lines or "QGC WPL" not in lines[0]:
        raise LoaderRefused("Invalid Waypoint file")
    cmds = []
    for line in lines[1:]:
        if line.startswith("#"):
            continue
        f = [x for x in re.split(r"[\t ,]", line) if x]
        if len(f) <= 9:
            continue  # skipped silently: a short line is lost, so we check 12 below
        if len(f) != 12:
            raise LoaderRefused(f"line with {len(f)} fields")
        frame = int(f[2])
        option = {"3": "relative", "10": "terrain"}.get(f[2], "absolute")
        p = [float(v) for v in f[4:8]]  # .NET parses "NaN" too
        cmds.append({"id": int(f[3]), "frame": frame, "altmode": option, "p": p,
                     "lat": float(f[8]), "lng": float(f[9]), "alt": float(f[10])})
    return cmds


# --------------------------------------------------------------------------- the files


@pytest.fixture(scope="module", params=[(m, v) for m in BUNDLED for v in ("rover", "copter")],
                ids=lambda mv: f"{mv[0]}-{mv[1]}")
def planned_files(request):
    name, vehicle = request.param
    geo = load_mission(MISSIONS / f"{name}.geojson")
    params = replace(geo.params, vehicle=vehicle)
    if vehicle == "copter":
        params = replace(params, altitude_m=COPTER_ALT_M, max_yaw_rate_dps=None)
    planned = plan_geo_mission(replace(geo, params=params), *STATE)
    return planned, render_outputs(planned)


def test_qgroundcontrol_reads_every_waypoint_relative_at_the_planned_altitude(planned_files):
    planned, files = planned_files
    got = qgc_load_plan(files["mission.plan"])
    alt = planned.altitude_m
    wps = [it for it in got["items"] if it["command"] == 16]
    assert len(wps) == len(planned.lonlat)
    for it in wps:
        assert it["mode"] == ALT_MODE_RELATIVE and it["altitude"] == alt == it["params"][6]
        assert not it["raw_edit"]  # QGC offers its normal editor, not raw fields
    if planned.geo.params.vehicle == "copter":
        assert alt == COPTER_ALT_M
        takeoff = got["items"][0]
        assert (takeoff["command"], takeoff["mode"], takeoff["altitude"]) == (
            22, ALT_MODE_RELATIVE, COPTER_ALT_M)
    assert got["vehicle_type"] == {"rover": 10, "copter": 2}[planned.geo.params.vehicle]
    text_items = qgc_load_waypoints(files["mission.waypoints"])[1:]  # after the home line
    assert [(t["command"], t["frame"]) for t in text_items] == [
        (it["command"], it["frame"]) for it in got["items"]]
    assert all(t["alt"] == alt for t in text_items if t["command"] == 16)
    n_fence = (planned.geo.boundary is not None) + sum(o.known for o in planned.geo.obstacles)
    assert len(got["fence"]) == n_fence


def test_mission_planner_reads_plan_and_waypoints_as_planned(planned_files):
    planned, files = planned_files
    for cmds in (mp_load_plan(files["mission.plan"]), mp_load_waypoints(files["mission.waypoints"])):
        wps = [c for c in cmds[1:] if c["id"] == 16]
        assert len(wps) == len(planned.lonlat)
        for c in cmds[1:]:
            assert not c.get("nulls"), "a null param that Mission Planner would read as 0"
            if c["id"] in LOCATED:
                assert MP_FRAME_COLUMN.get(c["frame"]) == "Relative"
                assert c.get("altmode", "relative") == "relative"
                assert c["alt"] == planned.altitude_m
        for c, (lon, lat) in zip(wps, planned.lonlat):
            assert abs(c["lat"] - lat) < 2e-7 and abs(c["lng"] - lon) < 2e-7


def test_pymavlink_mavwploader_reads_every_item(planned_files, tmp_path):
    from pymavlink import mavwp

    planned, files = planned_files
    path = tmp_path / "mission.waypoints"
    path.write_text(files["mission.waypoints"])
    loader = mavwp.MAVWPLoader()
    n_lines = len(files["mission.waypoints"].splitlines()) - 1
    assert loader.load(str(path)) == n_lines
    wps = [loader.wp(i) for i in range(1, loader.count()) if loader.wp(i).command == 16]
    assert len(wps) == len(planned.lonlat)
    assert all(w.frame == 3 and w.z == planned.altitude_m for w in wps)
    assert all(math.isfinite(p) for i in range(loader.count())
               for p in (loader.wp(i).param1, loader.wp(i).param4))


# --------------------------------------------------------------------------- the checks bite


def _qgc_style_plan(items: list[dict], **mission) -> str:
    doc = {"fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
           "geoFence": {"circles": [], "polygons": [], "version": 2},
           "rallyPoints": {"points": [], "version": 2},
           "mission": {"firmwareType": 3, "globalPlanAltitudeMode": 1, "vehicleType": 2,
                       "items": items, "plannedHomePosition": [47.3977, 8.5456, 488.0],
                       "version": 2, **mission}}
    return json.dumps(doc)


def _wp(frame: int, alt: float, **keys) -> dict:
    return {"autoContinue": True, "command": 16, "doJumpId": 1, "frame": frame,
            "params": [0, 0, 0, None, 47.3978, 8.5457, alt], "type": "SimpleItem", **keys}


def test_qgc_rules_misread_a_frame6_item_without_altitude_keys():
    got = qgc_load_plan(_qgc_style_plan([_wp(6, 20.0)]))["items"][0]
    assert got["mode"] == ALT_MODE_ABSOLUTE and got["raw_edit"]  # the bug issue 12 fixes
    got = qgc_load_plan(_qgc_style_plan([_wp(3, 20.0)]))["items"][0]
    assert got["mode"] == ALT_MODE_RELATIVE and not got["raw_edit"]


@pytest.mark.parametrize("keys", [
    {"AltitudeMode": 1, "Altitude": 20.0},  # one of the three missing
    {"AltitudeMode": 1, "Altitude": None, "AMSLAltAboveTerrain": None},  # Altitude null
    {"AltitudeMode": "1", "Altitude": 20.0, "AMSLAltAboveTerrain": None},
])
def test_qgc_rules_refuse_incomplete_altitude_keys(keys):
    with pytest.raises(LoaderRefused):
        qgc_load_plan(_qgc_style_plan([_wp(3, 20.0, **keys)]))


def test_qgc_text_rules_refuse_a_short_line_and_a_nan_field():
    good = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n"
    assert len(qgc_load_waypoints(good)) == 1
    for bad in (good.replace("\t488", ""), good.replace("\t0\t47", "\tNaN\t47")):
        with pytest.raises(LoaderRefused):
            qgc_load_waypoints(bad)


@pytest.mark.parametrize("speed", ["5.0", "1.1319441739430034", "5e0"])
def test_mission_planner_rules_refuse_a_float_speed(speed):
    text = _qgc_style_plan([_wp(3, 20.0)], cruiseSpeed=0).replace('"cruiseSpeed": 0',
                                                                 f'"cruiseSpeed": {speed}')
    qgc_load_plan(text)  # QGroundControl takes it
    with pytest.raises(LoaderRefused, match="not a valid integer"):
        mp_load_plan(text)
    assert mp_load_plan(text.replace(f'"cruiseSpeed": {speed}', '"cruiseSpeed": 15'))


def test_mission_planner_rules_turn_null_yaw_into_zero_and_frame6_into_absolute():
    cmds = mp_load_plan(_qgc_style_plan([_wp(3, 20.0)]))
    assert cmds[1]["p"][3] == 0.0 and cmds[1]["nulls"] == [4]
    wpl = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t488\t1\n" \
          "1\t0\t6\t16\t0\t0\t0\t0\t47.3978\t8.5457\t20\t1\n"
    assert mp_load_waypoints(wpl)[1]["altmode"] == "absolute"  # 20 m AMSL, not above home
    assert MP_FRAME_COLUMN.get(6) is None  # a blank cell in its frame column


def test_our_plan_parses_with_strict_integer_reading():
    """Every number of an int field of Mission Planner's classes is an integer literal."""
    planned = plan_geo_mission(load_mission(MISSIONS / "campus_patrol.geojson"), *STATE)
    text = render_outputs(planned)["mission.plan"]
    doc = json.loads(text, parse_float=_Fraction)
    for key in ("cruiseSpeed", "hoverSpeed"):
        assert key not in doc["mission"]  # left out; the speed is the DO_CHANGE_SPEED item
    assert len(mp_load_plan(text)) == len(doc["mission"]["items"]) + 1  # home + items


@pytest.mark.parametrize("vehicle", ["rover", "copter"])
def test_frame3_and_yaw0_fly_bit_identically_to_the_old_frame6_and_nan(vehicle):
    """The replay's kinematic schedule comes from flying the uploaded items: the encoding
    issue 12 changed (frame 6 -> 3, yaw NaN -> 0) must not move it by one bit."""
    import numpy as np

    from protean_mav.mission.frame import LocalFrame
    from protean_mav.planning.parameters import vehicle_limits
    from protean_mav.planning.planned import uploaded_items
    from protean_mav.planning.schedule import KINEMATIC_DT_S
    from protean_mav.sim.simulate import simulate_items

    geo = load_mission(MISSIONS / "campus_patrol.geojson")
    params = replace(geo.params, vehicle=vehicle, laps=1, max_accel_mps2=1.5,
                     max_yaw_rate_dps=60.0 if vehicle == "rover" else None,
                     altitude_m=COPTER_ALT_M if vehicle == "copter" else None)
    planned = plan_geo_mission(replace(geo, params=params), *STATE)
    items = uploaded_items(planned)
    old = [replace(it, frame=6, param4=math.nan) if it.frame == 3 else it for it in items]
    assert sum(it.frame == 6 for it in old) >= len(planned.lonlat)
    kw = dict(frame=LocalFrame(*planned.home_lonlat), acceptance_radius_m=0.8,
              cruise_speed_mps=planned.plan.speed_mps, tmax_s=2000.0)
    limits = vehicle_limits(params)
    new_track = simulate_items(items, limits, KINEMATIC_DT_S, **kw)
    old_track = simulate_items(old, limits, KINEMATIC_DT_S, **kw)
    assert new_track.finished
    for field in ("t_s", "x", "y", "z", "speed_mps", "current_seq"):
        assert np.array_equal(getattr(new_track, field), getattr(old_track, field)), field
    assert new_track.events == old_track.events
