"""protean-mav simulate, run as a subprocess on real mission files."""

from __future__ import annotations

import csv
import json

import numpy as np
import shapely
from cli_helpers import MISSIONS, paper_key, run_cli

from protean_mav.paper.evaluate import load_planned


def test_help_has_examples():
    from protean_mav.cli.simulate import METHODS as CLI_METHODS
    from protean_mav.paper.evaluate import METHODS

    p = run_cli("simulate", "--help", check=True)
    assert "Examples:" in p.stdout and "--method" in p.stdout
    assert CLI_METHODS == METHODS


def test_hybrid_track_csv_never_enters_an_obstacle(tmp_path):
    track = tmp_path / "t.csv"
    p = run_cli("simulate", MISSIONS / "scene_large.geojson", "--method", "hybrid",
                "--track", track, "--json", check=True)
    s = json.loads(p.stdout)
    assert s["reference_in_order"] and s["reference_reached"] == s["reference_waypoints"] == 5
    assert s["enters_obstacle"] == 0 and s["fictive_obstacles"] > 0
    assert sum(s["dropped"].values()) > 0
    with open(track, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["t_s", "x_m", "y_m", "lat", "lon", "clearance_m"]
    xy = np.array([(float(r["x_m"]), float(r["y_m"])) for r in rows])
    assert abs(float(rows[-1]["t_s"]) - s["time_s"]) < 1e-3
    planned = load_planned(MISSIONS / "scene_large.geojson")
    line = shapely.LineString(xy)
    for o in planned.local.obstacles:
        assert not line.intersects(o.geometry)
    # lat/lon agree with the mission's own frame
    lon, lat = planned.frame.to_lonlat(xy[-1, 0], xy[-1, 1])
    assert abs(float(rows[-1]["lat"]) - float(lat)) < 1e-8
    assert min(float(r["clearance_m"]) for r in rows) > 0.0


def test_methods_and_progress(tmp_path):
    for method in ("none", "awg", "fto"):
        p = run_cli("simulate", MISSIONS / "scene_unknown.geojson", "--method", method)
        assert p.returncode == 0, p.stderr
        assert "5/5 reference waypoints reached in order" in p.stdout
        assert "simulate: t =" in p.stderr  # progress
    q = run_cli("simulate", MISSIONS / "scene_unknown.geojson", "-q")
    assert q.stderr == ""


def test_key_state_changes_the_path(tmp_path):
    key = paper_key(tmp_path)
    a = json.loads(run_cli("simulate", MISSIONS / "case2_square.geojson", "--json",
                           check=True).stdout)
    b = json.loads(run_cli("simulate", MISSIONS / "case2_square.geojson", "--json",
                           "--key", key, check=True).stdout)
    assert a["metrics"] == b["metrics"]  # no key = the paper's state
    run_cli("keygen", tmp_path / "other.key", check=True)
    c = json.loads(run_cli("simulate", MISSIONS / "case2_square.geojson", "--json",
                           "--key", tmp_path / "other.key", check=True).stdout)
    assert c["metrics"]["mae_m"] != a["metrics"]["mae_m"]


def test_laps(tmp_path):
    s = json.loads(run_cli("simulate", MISSIONS / "case2_square.geojson", "--laps", "2",
                           "--json", "--method", "none", check=True).stdout)
    assert s["laps"] == 2 and s["reference_waypoints"] == 9 and s["metrics"]["L"] == 240


def test_unreachable_reference_waypoint_fails_in_one_line(tmp_path):
    # a copy of the square whose first corner is walled in by an unknown obstacle
    doc = json.loads((MISSIONS / "case2_square.geojson").read_text())
    planned = load_planned(MISSIONS / "case2_square.geojson")
    ring = shapely.Point(1.0, 11.0).buffer(0.8).difference(shapely.Point(1.0, 11.0).buffer(0.5))
    lon, lat = planned.frame.to_lonlat(*np.asarray(ring.exterior.coords).T)
    ilon, ilat = planned.frame.to_lonlat(*np.asarray(ring.interiors[0].coords).T)
    doc["features"].append({"type": "Feature", "properties": {
        "role": "obstacle", "name": "ring", "known": False}, "geometry": {
        "type": "Polygon", "coordinates": [list(map(list, zip(lon, lat))),
                                           list(map(list, zip(ilon, ilat)))]}})
    m = tmp_path / "walled.geojson"
    m.write_text(json.dumps(doc))
    track = tmp_path / "t.csv"
    p = run_cli("simulate", m, "--method", "none", "-q", "--track", track)
    assert p.returncode != 0
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("protean-mav: error:") and "not reached" in err[0]
    assert track.exists()  # the track is kept for diagnosis, written whole


def test_bad_inputs_one_line_no_output(tmp_path):
    out = tmp_path / "t.csv"
    for args in (["simulate", tmp_path / "missing.geojson", "--track", out],
                 ["simulate", MISSIONS / "scene_small.geojson", "--key", tmp_path / "no.key",
                  "--track", out]):
        p = run_cli(*args)
        assert p.returncode != 0
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert not out.exists()
