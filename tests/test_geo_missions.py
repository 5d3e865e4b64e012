"""The bundled example missions: the paper's case studies keep their metres, the campus
patrol is what its README says, and every example plans as it is."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString

from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.geojson import load_mission, localize

REPO = Path(__file__).resolve().parents[1]
MISSIONS = REPO / "missions"

# Curiac et al., Entropy 2018, Sec. 5.1 and 5.2 (metres).
CASE1 = [(5, 0), (0, 5), (0, 10), (5, 15), (10, 15), (15, 10), (15, 5), (10, 0), (5, 0)]
CASE2 = [(1, 1), (1, 11), (11, 11), (11, 1), (1, 1)]


@pytest.mark.parametrize("name,metres", [("case1_octagon", CASE1), ("case2_square", CASE2)])
def test_case_studies_localize_to_the_papers_metres(name, metres):
    geo = load_mission(MISSIONS / f"{name}.geojson")
    local, frame = localize(geo)
    assert geo.closed
    assert geo.frame_origin_lonlat is not None
    assert np.max(np.abs(local.route_xy - np.asarray(metres, dtype=float))) < 1e-3
    # ... and the file's vertices are LocalFrame.to_lonlat of those metres.
    lon, lat = LocalFrame(*geo.frame_origin_lonlat).to_lonlat(*np.asarray(metres, float).T)
    assert np.max(np.abs(np.column_stack([lon, lat]) - np.asarray(geo.patrol_lonlat))) < 1e-9


def test_case1_parameters_are_the_papers():
    p = load_mission(MISSIONS / "case1_octagon.geojson").params
    assert (p.tmax_s, p.alpha_m, p.max_speed_mps, p.vehicle, p.acceptance_radius_m) == (
        120.0, 1.7, 1.0, "rover", 0.2)
    d = sum(np.hypot(*np.subtract(b, a)) for a, b in zip(CASE1, CASE1[1:]))
    assert round(d / p.tmax_s, 4) == 0.4024  # eq. (9), as the paper reports


def test_case2_parameters_are_the_papers():
    p = load_mission(MISSIONS / "case2_square.geojson").params
    assert (p.alpha_m, p.speed_mps, p.max_speed_mps, p.tmax_s) == (1.3, 0.4024, 1.0, None)


def test_campus_patrol_is_a_realistic_beat():
    geo = load_mission(MISSIONS / "campus_patrol.geojson")
    local, _ = localize(geo)
    p = local.params
    assert geo.closed and 8 <= len(local.route_xy) - 1 <= 12
    route = LineString(local.route_xy)
    assert 200.0 < route.length < 1000.0
    assert (p.vehicle, p.max_speed_mps, p.laps, p.alpha_m) == ("rover", 2.0, 3, 3.0)
    assert route.length / p.tmax_s < p.max_speed_mps  # eq. (9) leaves room for the zig-zag
    (zone,) = local.danger
    inside = route.intersection(zone.geometry).length
    assert 0.1 * route.length < inside < 0.9 * route.length  # covers part of the route
    assert len(local.obstacles) == 2
    for ob in local.obstacles:
        gap = route.distance(ob.geometry)
        assert p.alpha_m / 2 + p.safety_buffer_m < gap < 15.0, (ob.name, gap)
    b = local.boundary.geometry
    assert b.contains(route) and b.exterior.distance(route) >= 20.0
    for poly in (zone, *local.obstacles):
        assert b.contains(poly.geometry), poly.name


@pytest.mark.parametrize("name", ["case1_octagon", "case2_square", "campus_patrol"])
def test_examples_plan_as_they_are(name, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "protean_mav", "plan",
                           str(MISSIONS / f"{name}.geojson"), "-o", str(tmp_path), "--json"],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["required_speed_mps"] <= info["max_speed_mps"]
    for f in ("mission.plan", "mission.waypoints", "path.geojson", "patrol.key"):
        assert (tmp_path / f).stat().st_size > 0
    doc = json.loads((tmp_path / "path.geojson").read_text())
    roles = {f["properties"]["role"] for f in doc["features"]}
    assert {"reference", "altered", "waypoint"} <= roles


@pytest.mark.parametrize("name", ["case1_octagon", "case2_square", "campus_patrol"])
def test_mission_document_in_a_key_parses_back_to_the_same_mission(name):
    """Allies re-plan from the GeoJSON a key stores: parse_mission must reproduce it exactly."""
    from protean_mav.mission.geojson import mission_document, parse_mission

    geo = load_mission(MISSIONS / f"{name}.geojson")
    doc = json.loads(json.dumps(mission_document(geo)))
    assert parse_mission(doc, "key") == geo
