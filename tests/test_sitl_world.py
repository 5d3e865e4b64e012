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


def _fly_block(tmp_path, *, speed_mps: float, side_m: float, route: bool):
    """In-process SITL (unpaced): a zig-zag east whose item 5 is walled into an unknown
    square block (``side_m``) of the world file; ``route``: the file's patrol route is the
    mission's first and last waypoint, so every other item is an additional one (Sec. 4's
    time rule applies to them). Returns (vehicle, navigator, block, frame, track xy,
    STATUSTEXTs, items)."""
    import os

    os.environ.setdefault("MAVLINK20", "1")
    from shapely.geometry import box, mapping
    from sitl_helpers import HOME, zigzag_mission

    from protean_mav.sitl import SitlConfig, Vehicle
    from protean_mav.sitl.config import world_navigator, world_reference_xy
    from protean_mav.sitl.state import MissionState

    items = zigzag_mission(9, copter=False, spacing_m=5.0, speed_mps=speed_mps)
    frame = LocalFrame(HOME[1], HOME[0])

    def enu(it):
        return np.array(frame.to_enu(it.y / 1e7, it.x / 1e7), dtype=float)

    ek, nk = enu(items[5])
    h = side_m / 2.0
    block = box(ek - h, nk - h, ek + h, nk + h)
    ll = shapely.transform(block, lambda c: np.column_stack(frame.to_lonlat(c[:, 0], c[:, 1])))
    ends = [enu(items[2]), enu(items[-1])] if route else [(0.0, -5.0), (40.0, -5.0)]
    line = [list(map(float, frame.to_lonlat(*p))) for p in ends]
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"role": "patrol", "speed_mps": 1.0, "alpha_m": 1.0},
         "geometry": {"type": "LineString", "coordinates": line}},
        {"type": "Feature", "properties": {"role": "obstacle", "known": False, "name": "block"},
         "geometry": mapping(ll)}]}
    world_file = tmp_path / "world.geojson"
    world_file.write_text(json.dumps(doc))
    track_csv = tmp_path / "track.csv"
    nav = world_navigator(world_file, frame)
    ref = world_reference_xy(world_file, frame) if route else None
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=0, navigator=nav,
                           reference_xy=ref, track_path=str(track_csv)))
    assert nav.max_accel_mps2 == v.state.body.limits.max_accel_mps2  # braking told to TangentBug
    # ArduPilot (and the SITL) ignore the items' 1 m radius: WP_RADIUS rules, as `upload` sets it
    assert v.params.table.set("WP_RADIUS", 1.0)
    texts: list[str] = []
    send = v.mission._send

    def spy(msg) -> None:
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        send(msg)

    v.mission._send = spy
    v.open()
    try:
        v.mission.replace_plan(0, items)
        v.flight.arm()
        v.flight.set_mode(v.setup.modes["AUTO"])
        while v.state.mission_state != MissionState.COMPLETE and v.state.sim_t < 400.0:
            v.run(sim_seconds=5.0)
    finally:
        v.close()
    flown = read_sitl_track(track_csv)  # the SITL writes the track module's vehicle layout
    assert track_csv.read_text().startswith(sitl_header())
    x, y = frame.to_enu(flown.lon_deg, flown.lat_deg)
    return v, nav, block, frame, np.column_stack([x, y]), flown, texts, items


def test_item_inside_an_obstacle_is_skipped_not_reported_reached(tmp_path):
    """A waypoint walled into an unknown block is given up once TangentBug has gone round
    the block (STATUSTEXT, no MISSION_ITEM_REACHED), the mission goes on to the end, and the
    track never enters the block."""
    v, _nav, block, _frame, xy, _flown, _texts, _items = _fly_block(
        tmp_path, speed_mps=1.0, side_m=2.4, route=False)
    how = {e.seq: e.how for e in v.mission.reached}
    assert how[5] == "skipped"
    assert [s for s, h in how.items() if h == "reached"] == [1, 2, 3, 4, 6, 7, 8]
    assert not shapely.LineString(xy).intersects(block)


def test_world_fast_mission_never_enters_and_late_waypoint_is_given_up(tmp_path):
    """Asked for 2 m/s (a rover braking at 1 m/s/s needs 2 m to stop, four times the 0.5 m
    sensor's range), the SITL holds the speed at what it can stop in within the sensor's
    range (main's code drove through the block); the waypoint inside the 3 x 3 m block, an
    additional one, is given up by the paper's Sec. 4 rule after 2x its obstacle-free time,
    not after a lap round the block; every other waypoint is reached."""
    v, nav, block, frame, xy, flown, texts, items = _fly_block(
        tmp_path, speed_mps=2.0, side_m=3.0, route=True)
    assert not shapely.LineString(xy).intersects(block), "the track entered the unknown block"
    safe = nav.safe_speed_mps(v.setup.dt_s)
    assert safe < 1.0 and float(np.max(flown.speed_mps)) <= safe + 1e-3  # the CSV's mm/s
    assert f"Speed held at {safe:.2f} m/s to stop in sensor range" in texts, texts
    ev = {e.seq: e for e in v.mission.reached}
    assert ev[5].how == "skipped"
    assert [s for s, e in ev.items() if e.how == "reached"] == [1, 2, 3, 4, 6, 7, 8]
    assert "Item 5 late 2x (obstacle): skipped" in texts, texts
    # item 5's clock started where the vehicle was when item 4 was reached (within WP_RADIUS
    # of it): 2 x (straight distance / speed + the time to reach that speed)
    t4 = ev[4].t_s
    here = np.array([np.interp(t4, flown.t_s, xy[:, 0]), np.interp(t4, flown.t_s, xy[:, 1])])
    x5, y5 = frame.to_enu(items[5].y / 1e7, items[5].x / 1e7)
    d = float(np.hypot(x5 - here[0], y5 - here[1]))
    assert 4.0 < d < 6.0
    lim = v.state.body.limits
    budget = 2.0 * (d / safe + safe / lim.max_accel_mps2)  # plus 2x the turn to face it
    turn_s = 2.0 * np.radians(30.0) / np.radians(lim.max_yaw_rate_dps)  # the zig-zag: < 30 deg
    assert budget - 0.25 <= ev[5].t_s - t4 <= budget + turn_s + 0.25  # 10 Hz track
