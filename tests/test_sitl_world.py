"""`protean-sitl --world`: the SITL meets a mission file's obstacles (here an unknown wall
lying across the route) with TangentBug and its range sensor. A mission planned from that
file is uploaded with `protean-mav upload --start`; the flown --track must never enter
the wall (judged by shapely) and every reference waypoint must be reached."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import shapely
from conftest import wait_mission_end
from upload_helpers import REPO, Sitl, run_cli

from protean_mav.formats.track_csv import read_sitl_track, sitl_header
from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.geojson import load_mission
from protean_mav.planning.key import load_key
from protean_mav.planning.key_binding import planned_from_key
from protean_mav.planning.planned import uploaded_items
from protean_mav.planning.track_vs_plan import reference_misses

SPEEDUP = 20.0
SCENE = REPO / "missions" / "scene_unknown.geojson"


@pytest.mark.slow
def test_world_unknown_wall_never_entered(tmp_path):
    out = tmp_path / "m"
    plan = run_cli("plan", str(SCENE), "-o", str(out), "--json")
    assert plan.returncode == 0, plan.stderr
    info = json.loads(plan.stdout)
    planned = planned_from_key(load_key(out / "patrol.key"))
    items = uploaded_items(planned)
    lon0, lat0 = planned.home_lonlat
    frame = LocalFrame(lon0, lat0)
    wall = [o for o in load_mission(SCENE).obstacles if not o.known]
    assert len(wall) == 1
    wall_xy = shapely.transform(
        wall[0].geometry, lambda c: np.column_stack(frame.to_enu(c[:, 0], c[:, 1])))
    ref = planned.lonlat[planned.plan.is_reference]
    rx, ry = frame.to_enu(ref[:, 0], ref[:, 1])
    # the wall lies across the reference route: a vehicle without --world would hit it
    assert shapely.LineString(np.column_stack([rx, ry])).intersects(wall_xy)

    track_csv = tmp_path / "track.csv"
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(SPEEDUP), "--track",
              str(track_csv), "--world", str(SCENE)) as sitl:
        up = run_cli("upload", str(out), "--connect", sitl.url, "--start", "--timeout", "30")
        assert up.returncode == 0, up.stderr
        wait_mission_end(sitl.port, len(items) - 1,
                          timeout_s=info["duration_s"] * 4 / SPEEDUP + 30)
    rows = list(csv.DictReader(track_csv.open()))
    lat = np.array([float(r["lat_deg"]) for r in rows])
    lon = np.array([float(r["lon_deg"]) for r in rows])
    x, y = frame.to_enu(lon, lat)
    xy = np.column_stack([x, y])
    assert len(xy) > 100
    track = shapely.LineString(xy)
    assert not track.intersects(wall_xy), "the flown track entered the unknown wall"
    assert shapely.distance(track, wall_xy) > 0.02
    # it did meet the wall: it came within the sensor's range of it
    assert shapely.distance(track, wall_xy) < 0.5
    radius = planned.geo.params.acceptance_radius_m
    misses = reference_misses(np.column_stack([rx, ry]), x, y, radius + 0.15)
    assert not misses, f"reference waypoints missed (index, distance m): {misses}"


def test_world_without_obstacles_is_one_line_error(tmp_path):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "protean_mav.sitl", "--connect", "udpin:127.0.0.1:0",
                        "--world", str(REPO / "missions" / "case2_square.geojson")],
                       capture_output=True, text=True, timeout=30, cwd=REPO)
    assert p.returncode != 0
    assert p.stderr.strip().splitlines() == [
        f"protean-sitl: --world {REPO / 'missions' / 'case2_square.geojson'}: "
        "the mission has no obstacle"]
    p = subprocess.run([sys.executable, "-m", "protean_mav.sitl", "--connect", "udpin:127.0.0.1:0",
                        "--world", str(SCENE), "--sensor-range-m", "0.1"],
                       capture_output=True, text=True, timeout=30, cwd=REPO)
    assert p.returncode != 0 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "--sensor-range-m 0.1" in p.stderr


def test_item_inside_an_obstacle_is_skipped_not_reported_reached(tmp_path):
    """In-process SITL (unpaced): a waypoint walled into an unknown block is given up once
    TangentBug has gone round the block (STATUSTEXT, no MISSION_ITEM_REACHED), the mission
    goes on to the end, and the track never enters the block."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from shapely.geometry import box, mapping
    from sitl_helpers import HOME, zigzag_mission

    from protean_mav.sitl import SitlConfig, Vehicle
    from protean_mav.sitl.config import world_navigator

    items = zigzag_mission(9, copter=False, spacing_m=5.0, speed_mps=1.0)
    frame = LocalFrame(HOME[1], HOME[0])
    lon_k, lat_k = items[5].y / 1e7, items[5].x / 1e7
    ek, nk = frame.to_enu(lon_k, lat_k)
    block = box(ek - 1.2, nk - 1.2, ek + 1.2, nk + 1.2)
    ll = shapely.transform(block, lambda c: np.column_stack(frame.to_lonlat(c[:, 0], c[:, 1])))
    route = [frame.to_lonlat(0.0, -5.0), frame.to_lonlat(40.0, -5.0)]
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "patrol", "speed_mps": 1.0, "alpha_m": 1.0},
         "geometry": {"type": "LineString", "coordinates": [list(map(float, p)) for p in route]}},
        {"type": "Feature", "properties": {"role": "obstacle", "known": False, "name": "block"},
         "geometry": mapping(ll)}]}
    world_file = tmp_path / "world.geojson"
    world_file.write_text(json.dumps(doc))
    track_csv = tmp_path / "track.csv"
    nav = world_navigator(world_file, frame)
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=0, navigator=nav,
                               track_path=str(track_csv)))
    assert nav.max_accel_mps2 == v.state.body.limits.max_accel_mps2  # braking told to TangentBug
    # ArduPilot (and the SITL) ignore the items' 1 m radius: WP_RADIUS rules, as `upload` sets it
    assert v.params.table.set("WP_RADIUS", 1.0)
    v.open()
    try:
        v.mission.replace_plan(0, items)
        v.flight.arm()
        v.flight.set_mode(v.setup.modes["AUTO"])
        v.run(sim_seconds=400.0)
    finally:
        v.close()
    how = {e.seq: e.how for e in v.mission.reached}
    assert how[5] == "skipped"
    assert [s for s, h in how.items() if h == "reached"] == [1, 2, 3, 4, 6, 7, 8]
    flown = read_sitl_track(track_csv)  # the SITL writes the track module's vehicle layout
    assert track_csv.read_text().startswith(sitl_header())
    x, y = frame.to_enu(flown.lon_deg, flown.lat_deg)
    assert not shapely.LineString(np.column_stack([x, y])).intersects(block)
