"""`protean-mav import`: a patrol drawn in QGroundControl (or Mission Planner) becomes our
mission GeoJSON, ready to plan.

The test .plan is built the way QGroundControl saves a hand-drawn patrol (the structure of
QGC's own ``test/plans/*.plan``): ``groundStation`` "QGroundControl", integral
``cruiseSpeed``/``hoverSpeed``, ``SimpleItem`` waypoints in frame 3 with the three altitude keys
and a null yaw, map-click doubles for positions; the fence as geoFence version 2 with one
inclusion and one exclusion polygon (``[lat, lon]`` vertices, not closed, ``version`` 1).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from cli_helpers import run_cli
from pyproj import Geod

from protean_mav.cli import main
from protean_mav.mission.geojson import load_mission

GEOD = Geod(ellps="WGS84")
# Drawn by "clicking": a closed loop of plain waypoints (lon, lat), full doubles as QGC writes
ROUTE = [(8.545602173912345, 47.39775321987654), (8.546703519283746, 47.39765812736451),
         (8.547618273645192, 47.39801937465102), (8.547401928374655, 47.39860128374651),
         (8.546291827364519, 47.39881736451928), (8.545404918273645, 47.39834519283746),
         (8.545602173912345, 47.39775321987654)]
INCLUSION = [(8.544912837465192, 47.39731928374651), (8.548091827364519, 47.39731827364519),
             (8.548102938475611, 47.39921928374655), (8.544901928374655, 47.39922837465192)]
EXCLUSION = [(8.546391827364519, 47.39810192837465), (8.546701928374655, 47.39810291827364),
             (8.546703827364519, 47.39832918273645), (8.546390192837465, 47.39832819283746)]
HOME = (8.545602173912345, 47.39775321987654, 488.0)


def qgc_plan(route=ROUTE, polygons=((True, INCLUSION), (False, EXCLUSION)), vehicle_type=10,
             altitude=0.0, extra_items=()) -> dict:
    items = []
    for k, (lon, lat) in enumerate(route, start=1):
        items.append({"AMSLAltAboveTerrain": None, "Altitude": altitude, "AltitudeMode": 1,
                      "autoContinue": True, "command": 16, "doJumpId": k, "frame": 3,
                      "params": [0, 0, 0, None, lat, lon, altitude], "type": "SimpleItem"})
    items += list(extra_items)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "version": 2, "polygons": [
            {"inclusion": inc, "polygon": [[lat, lon] for lon, lat in ring], "version": 1}
            for inc, ring in polygons]},
        "groundStation": "QGroundControl",
        "mission": {"cruiseSpeed": 15, "firmwareType": 3, "globalPlanAltitudeMode": 1,
                    "hoverSpeed": 5, "items": items,
                    "plannedHomePosition": [HOME[1], HOME[0], HOME[2]],
                    "vehicleType": vehicle_type, "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def _max_error_m(got, want) -> float:
    got, want = np.asarray(got, dtype=float), np.asarray(want, dtype=float)
    assert got.shape == want.shape
    _, _, d = GEOD.inv(got[:, 0], got[:, 1], want[:, 0], want[:, 1])
    return float(np.max(d))


def test_a_qgc_drawn_patrol_imports_as_drawn_and_plans(tmp_path):
    plan = tmp_path / "drawn.plan"
    plan.write_text(json.dumps(qgc_plan(), indent=4))
    out = tmp_path / "area.geojson"
    proc = run_cli("import", plan, "-o", out, "--tmax", "400", "--alpha", "2",
                   "--max-speed", "2.5", check=True)
    assert "patrol route: 7 waypoints" in proc.stderr and "vehicle: rover" in proc.stderr
    geo = load_mission(out)
    assert geo.closed and geo.params.vehicle == "rover" and geo.params.tmax_s == 400
    assert _max_error_m(geo.patrol_lonlat, ROUTE) < 0.01
    assert geo.home_lonlat == HOME[:2]
    boundary = list(geo.boundary.geometry.exterior.coords)
    assert _max_error_m(boundary, INCLUSION + INCLUSION[:1]) < 0.01
    (obstacle,) = geo.obstacles
    assert obstacle.known
    assert _max_error_m(list(obstacle.geometry.exterior.coords), EXCLUSION + EXCLUSION[:1]) < 0.01
    # ready to plan as it is
    summary = json.loads(run_cli("plan", out, "-o", tmp_path / "plan", "--json",
                                 check=True).stdout)
    assert summary["waypoints"] > len(ROUTE) and summary["vehicle"] == "rover"
    back = json.loads((tmp_path / "plan" / "mission.plan").read_text())
    assert [p["inclusion"] for p in back["geoFence"]["polygons"]] == [True, False]


def test_copter_plan_gives_vehicle_and_altitude(tmp_path):
    from protean_mav.formats.gcs_import import import_mission

    takeoff = {"AMSLAltAboveTerrain": None, "Altitude": 25, "AltitudeMode": 1,
               "autoContinue": True, "command": 22, "doJumpId": 0, "frame": 3,
               "params": [0, 0, 0, None, HOME[1], HOME[0], 25], "type": "SimpleItem"}
    doc = qgc_plan(vehicle_type=2, altitude=25.0)
    doc["mission"]["items"].insert(0, takeoff)
    doc["rallyPoints"]["points"] = [[HOME[1], HOME[0], 30.0]]
    path = tmp_path / "copter.plan"
    path.write_text(json.dumps(doc))
    mission, notes = import_mission(path, {"tmax_s": 300.0})
    props = mission["features"][0]["properties"]
    assert (props["vehicle"], props["altitude_m"], props["tmax_s"]) == ("copter", 25.0, 300.0)
    assert any("altitude: 25 m above home" in n for n in notes)
    assert "rally points: 1 ignored (a patrol has no use for them)" in notes


def test_mission_planner_waypoints_import(tmp_path):
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME[1]:.8f}\t{HOME[0]:.8f}\t488.0\t1"]
    for k, (lon, lat) in enumerate(ROUTE[:-1], start=1):
        lines.append(f"{k}\t0\t3\t16\t0.00000000\t0.00000000\t0.00000000\t0.00000000\t"
                     f"{lat:.8f}\t{lon:.8f}\t10.000000\t1")
    path = tmp_path / "mp.waypoints"
    path.write_text("\r\n".join(lines) + "\r\n")
    out = tmp_path / "mp.geojson"
    assert main(["import", str(path), "-o", str(out), "--speed", "1.0", "--alpha", "1.5"]) == 0
    geo = load_mission(out)
    assert not geo.closed and _max_error_m(geo.patrol_lonlat, ROUTE[:-1]) < 0.01
    assert geo.boundary is None and geo.obstacles == ()


def _bad(tmp_path, name, text, capsys, match):
    path = tmp_path / name
    path.write_text(text)
    out = tmp_path / "never.geojson"
    code = main(["import", str(path), "-o", str(out)])
    err = capsys.readouterr().err
    assert code != 0 and not out.exists()
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert match in err, err


def test_not_a_plan(tmp_path, capsys):
    _bad(tmp_path, "area.plan", json.dumps({"type": "FeatureCollection", "features": []}),
         capsys, 'not a QGroundControl plan (fileType is not "Plan")')
    _bad(tmp_path, "notes.plan", "patrol the campus twice\n", capsys, "not valid JSON")
    _bad(tmp_path, "photo.jpg", "\u00ff\u00d8 binary", capsys,
         "not a QGroundControl .plan nor a QGC WPL 110 .waypoints file")


def test_no_waypoints(tmp_path, capsys):
    speed = {"autoContinue": True, "command": 178, "doJumpId": 1, "frame": 2,
             "params": [1, 2, -1, 0, 0, 0, 0], "type": "SimpleItem"}
    _bad(tmp_path, "empty.plan", json.dumps(qgc_plan(route=[], extra_items=[speed])), capsys,
         "no waypoints (NAV_WAYPOINT items) to take as the patrol route")
    _bad(tmp_path, "one.plan", json.dumps(qgc_plan(route=ROUTE[:1])), capsys,
         "only 1 waypoint; a patrol route needs at least 2")


@pytest.mark.parametrize("ring", [EXCLUSION[:2], EXCLUSION[:2] + EXCLUSION[:1],
                                  [EXCLUSION[0]] * 4])
def test_a_fence_polygon_that_does_not_close(tmp_path, capsys, ring):
    doc = qgc_plan(polygons=((True, INCLUSION), (False, ring)))
    _bad(tmp_path, "open.plan", json.dumps(doc), capsys, "geoFence polygon 2")
    _bad(tmp_path, "open2.plan", json.dumps(doc), capsys, "does not close")
