"""GeoJSON mission input: parsing, validation messages, and the local ENU projection."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from protean_mav.errors import MissionInputError
from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.geojson import (
    DUPLICATE_TOL_DEG,
    load_mission,
    localize,
    mission_bbox_centre,
    parse_mission,
    validate_params,
)
from protean_mav.mission.spec import GeoMission, MissionParams

LON0, LAT0 = 8.545594, 47.397742


def square(lon0=LON0, lat0=LAT0, d=0.001, closed=True):
    pts = [[lon0, lat0], [lon0 + d, lat0], [lon0 + d, lat0 + d], [lon0, lat0 + d]]
    return pts + [pts[0]] if closed else pts


def feature(geom_type, coords, **props):
    return {"type": "Feature", "properties": props,
            "geometry": {"type": geom_type, "coordinates": coords}}


def patrol(coords=None, **props):
    return feature("LineString", coords if coords is not None else square(), role="patrol",
                   **props)


def fc(*features, **extra):
    return {"type": "FeatureCollection", "features": list(features), **extra}


def box(lon0, lat0, lon1, lat1):
    return [[[lon0, lat0], [lon1, lat0], [lon1, lat1], [lon0, lat1], [lon0, lat0]]]


def err(obj, match):
    with pytest.raises(MissionInputError, match=match) as exc:
        parse_mission(obj, "area.geojson")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("area.geojson")
    return msg


# ------------------------------------------------------------------------------ happy paths


def test_linestring_patrol_with_parameters():
    g = parse_mission(fc(patrol(tmax_s=120, alpha_m=1.7, laps=3, tau_s=0.5, altitude_m=12,
                                vehicle="copter", max_speed_mps=5, acceptance_radius_m=0.3,
                                safety_buffer_m=0.2, frame_origin=[LON0, LAT0],
                                home=[LON0 + 0.0001, LAT0], colour="red")), "a.geojson")
    assert g.closed is True
    assert g.patrol_lonlat[0] == g.patrol_lonlat[-1]
    assert len(g.patrol_lonlat) == 5
    p = g.params
    assert (p.tmax_s, p.alpha_m, p.laps, p.tau_s, p.altitude_m, p.vehicle) == (
        120.0, 1.7, 3, 0.5, 12.0, "copter")
    assert (p.max_speed_mps, p.acceptance_radius_m, p.safety_buffer_m) == (5.0, 0.3, 0.2)
    assert g.frame_origin_lonlat == (LON0, LAT0)
    assert g.home_lonlat == (LON0 + 0.0001, LAT0)


def test_open_linestring_is_not_closed():
    g = parse_mission(fc(patrol(square(closed=False))), "a")
    assert g.closed is False
    assert len(g.patrol_lonlat) == 4


def test_polygon_patrol_is_closed_ring_in_order():
    ring = square()
    g = parse_mission(fc(feature("Polygon", [ring], role="patrol")), "a")
    assert g.closed is True
    assert [list(p) for p in g.patrol_lonlat] == ring


def test_danger_obstacle_boundary_and_names():
    d = 0.001
    obj = fc(
        patrol(),
        feature("MultiPolygon", [box(LON0 + 0.0002, LAT0 - 0.0001, LON0 + 0.0004, LAT0 + 0.0001),
                                 box(LON0 + 0.0006, LAT0 - 0.0001, LON0 + 0.0008,
                                     LAT0 + 0.0001)], role="danger", name="road"),
        feature("Polygon", box(LON0 + 0.0003, LAT0 + 0.0003, LON0 + 0.0005, LAT0 + 0.0005),
                role="obstacle"),
        feature("Polygon", box(LON0 + 0.0006, LAT0 + 0.0003, LON0 + 0.0007, LAT0 + 0.0004),
                role="obstacle", name="shed", known=False),
        feature("Polygon", box(LON0 - d, LAT0 - d, LON0 + 2 * d, LAT0 + 2 * d), role="boundary"),
    )
    g = parse_mission(obj, "a")
    assert [z.name for z in g.danger] == ["road part 1", "road part 2"]
    assert [(o.name, o.known) for o in g.obstacles] == [("obstacle #1", True), ("shed", False)]
    assert g.boundary.name == "boundary"


def test_consecutive_duplicates_are_dropped():
    pts = square(closed=False)
    dup = [pts[0], pts[0], [pts[0][0] + DUPLICATE_TOL_DEG / 2, pts[0][1]], pts[1], pts[1],
           pts[2], pts[3]]
    g = parse_mission(fc(patrol(dup)), "a")
    assert [list(p) for p in g.patrol_lonlat] == pts


def test_laps_given_as_integral_float_is_accepted():
    assert parse_mission(fc(patrol(laps=3.0)), "a").params.laps == 3


def test_unknown_properties_ignored_and_name_from_feature_collection():
    g = parse_mission(fc(patrol(colour="red", foo={"x": 1}), name="north beat"), "a.geojson")
    assert g.name == "north beat"
    assert parse_mission(fc(patrol(name="gate loop")), "a").name == "gate loop"


def test_wgs84_crs_member_is_accepted():
    crs = {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}}
    parse_mission(fc(patrol(), crs=crs), "a")


def test_load_mission_reads_file_and_names_it(tmp_path):
    p = tmp_path / "north_gate.geojson"
    p.write_text(json.dumps(fc(patrol(tmax_s=60))), encoding="utf-8")
    g = load_mission(p)
    assert g.name == "north_gate"
    assert g.params.tmax_s == 60.0


# ------------------------------------------------------------------------------ bad input


def test_not_json_names_line_and_column(tmp_path):
    p = tmp_path / "bad.geojson"
    p.write_text('{"type": "FeatureCollection",\n "features": [,]}', encoding="utf-8")
    with pytest.raises(MissionInputError, match=r"not valid JSON.*line 2, column 15"):
        load_mission(p)


def test_nan_literal_rejected_with_position(tmp_path):
    p = tmp_path / "nan.geojson"
    p.write_text('{"type": "FeatureCollection", "features": [\n'
                 '{"type": "Feature", "properties": {"role": "patrol"},\n'
                 ' "geometry": {"type": "LineString", "coordinates": [[NaN, 1], [2, 3]]}}]}',
                 encoding="utf-8")
    with pytest.raises(MissionInputError, match=r"NaN is not a JSON number \(line 3, column 54\)"):
        load_mission(p)


def test_infinity_literal_rejected(tmp_path):
    p = tmp_path / "inf.geojson"
    p.write_text('{"type": "FeatureCollection", "features": [], "x": -Infinity}', encoding="utf-8")
    with pytest.raises(MissionInputError, match="-Infinity is not a JSON number"):
        load_mission(p)


def test_missing_file(tmp_path):
    with pytest.raises(MissionInputError, match="no such file"):
        load_mission(tmp_path / "nope.geojson")


def test_not_utf8(tmp_path):
    p = tmp_path / "latin1.geojson"
    p.write_bytes(b'{"name": "\xe9"}')
    with pytest.raises(MissionInputError, match="not UTF-8"):
        load_mission(p)


def test_not_a_feature_collection():
    err(patrol(), r"expected a GeoJSON FeatureCollection, got type 'Feature'")
    err([1, 2], r"FeatureCollection object, got a JSON array")
    err({"type": "FeatureCollection"}, "no 'features' list")


def test_projected_crs_rejected():
    crs = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::2056"}}
    err(fc(patrol(), crs=crs), r"CRS 'urn:ogc:def:crs:EPSG::2056'.*WGS84")


def test_no_patrol():
    err(fc(feature("Polygon", box(0, 0, 1, 1), role="danger")), "no feature with role 'patrol'")


def test_two_patrols():
    err(fc(patrol(), patrol()), r"2 patrol features \(#1, #2\); exactly one")


def test_missing_role():
    err(fc(patrol(), feature("Point", [0, 0])), r"feature #2 has no properties.role")


def test_unknown_role_is_named():
    err(fc(patrol(), feature("Point", [0, 0], role="checkpoint")), r"unknown role 'checkpoint'")


@pytest.mark.parametrize("role,gtype,coords,expected", [
    ("patrol", "Point", [0, 0], "a patrol must be a LineString or Polygon, got 'Point'"),
    ("danger", "LineString", [[0, 0], [1, 1]], "a danger area must be a Polygon or MultiPolygon"),
    ("obstacle", "Point", [0, 0], "an obstacle area must be a Polygon or MultiPolygon, got 'Point'"),
    # a single-part MultiPolygon is read as its part (QGIS exports so); two parts are not one
    ("boundary", "MultiPolygon", [box(0, 0, 1, 1), box(2, 0, 3, 1)],
     "MultiPolygon has 2 parts; the boundary must be one Polygon"),
    ("patrol", "MultiLineString", [[[0, 0], [1, 1]], [[2, 2], [3, 3]]],
     "MultiLineString has 2 parts; a patrol route must be one LineString"),
])
def test_wrong_geometry_for_role(role, gtype, coords, expected):
    feats = [] if role == "patrol" else [patrol()]
    err(fc(*feats, feature(gtype, coords, role=role)), expected)


def test_fewer_than_two_distinct_patrol_vertices():
    err(fc(patrol([[LON0, LAT0], [LON0, LAT0], [LON0, LAT0]])),
        r"the route has 1 distinct vertex\(es\), at least 2")
    err(fc(patrol([])), "at least 2")


@pytest.mark.parametrize("bad,expected", [
    ([[LON0, LAT0], [181.0, LAT0]], r"longitude 181.0 outside \[-180, 180\]"),
    ([[LON0, LAT0], [LON0, -90.5]], r"latitude -90.5 outside \[-90, 90\]"),
    ([[LON0, LAT0], [LON0, float("nan")]], "latitude nan is not a finite number"),
    ([[LON0, LAT0], [float("inf"), LAT0]], "longitude inf is not a finite number"),
    ([[LON0, LAT0], ["8.5", LAT0]], "longitude '8.5' is not a number"),
    ([[LON0, LAT0], [LON0]], r"a position must be \[longitude, latitude\]"),
])
def test_bad_coordinates(bad, expected):
    err(fc(patrol(bad)), expected)


def test_swapped_axes_hint():
    msg = err(fc(patrol([[47.39, 108.5], [47.40, 108.5]])), "latitude 108.5 outside")
    assert "swapped" in msg


def test_self_intersecting_polygon():
    bowtie = [[[LON0, LAT0], [LON0 + 0.001, LAT0 + 0.001], [LON0 + 0.001, LAT0],
               [LON0, LAT0 + 0.001], [LON0, LAT0]]]
    err(fc(patrol(), feature("Polygon", bowtie, role="obstacle", name="hut")),
        r"hut' \(feature #2\): invalid polygon: Self-intersection")


def test_polygon_with_too_few_vertices():
    tri = [[[LON0, LAT0], [LON0 + 0.001, LAT0], [LON0 + 0.001, LAT0], [LON0, LAT0]]]
    err(fc(patrol(), feature("Polygon", tri, role="danger")),
        r"danger zone #1 \(feature #2\): polygon has 2 distinct vertices, at least 3")


def test_unclosed_ring():
    ring = [square()[:-1]]
    err(fc(patrol(), feature("Polygon", ring, role="boundary")), "ring is not closed")


def test_boundary_with_hole_refused():
    outer = box(LON0 - 0.01, LAT0 - 0.01, LON0 + 0.01, LAT0 + 0.01)[0]
    hole = box(LON0 + 0.003, LAT0 + 0.003, LON0 + 0.004, LAT0 + 0.004)[0]
    err(fc(patrol(), feature("Polygon", [outer, hole], role="boundary")), r"1 hole\(s\)")


def test_two_boundaries():
    b = feature("Polygon", box(LON0 - 0.01, LAT0 - 0.01, LON0 + 0.01, LAT0 + 0.01),
                role="boundary")
    err(fc(patrol(), b, b), "2 boundary features")


def test_route_leaves_boundary():
    b = feature("Polygon", box(LON0 - 0.001, LAT0 - 0.001, LON0 + 0.0005, LAT0 + 0.002),
                role="boundary", name="campus fence")
    err(fc(patrol(), b), r"route leaves the boundary 'campus fence' \(near lon 8.546")


def test_home_outside_boundary():
    b = feature("Polygon", box(LON0 - 0.001, LAT0 - 0.001, LON0 + 0.002, LAT0 + 0.002),
                role="boundary")
    err(fc(patrol(home=[LON0 + 0.005, LAT0]), b), "home .* lies outside the boundary")


@pytest.mark.parametrize("props,expected", [
    ({"tmax_s": 120, "speed_mps": 0.4}, "either 'tmax_s' or 'speed_mps', not both"),
    ({"alpha_m": -1}, "property 'alpha_m' must be > 0, got -1"),
    ({"alpha_m": 0}, "property 'alpha_m' must be > 0"),
    ({"tmax_s": "120"}, "property 'tmax_s' must be a number, got '120'"),
    ({"speed_mps": True}, "property 'speed_mps' must be a number, got True"),
    ({"tau_s": 1e999}, "property 'tau_s' must be finite"),
    ({"laps": 0}, "property 'laps' must be an integer >= 1, got 0"),
    ({"laps": 2.5}, "property 'laps' must be an integer >= 1, got 2.5"),
    ({"laps": "3"}, "property 'laps' must be an integer >= 1"),
    ({"vehicle": "boat"}, "property 'vehicle' must be one of rover, copter, got 'boat'"),
    ({"altitude_m": -2}, "property 'altitude_m' must be >= 0"),
    ({"altitude_m": 0, "vehicle": "copter"}, "'altitude_m' must be > 0 for a copter"),
    ({"max_speed_mps": 0}, "property 'max_speed_mps' must be > 0"),
    ({"acceptance_radius_m": -0.1}, "property 'acceptance_radius_m' must be > 0"),
    ({"safety_buffer_m": -0.1}, "property 'safety_buffer_m' must be >= 0"),
    ({"frame_origin": [8.5]}, r"property 'frame_origin' must be \[longitude, latitude\]"),
    ({"home": [8.5, 95.0]}, r"property 'home'.*latitude 95.0 outside"),
])
def test_bad_parameters(props, expected):
    err(fc(patrol(**props)), expected)


def test_bad_known_flag():
    err(fc(patrol(), feature("Polygon", box(0, 0, 0.001, 0.001), role="obstacle",
                             known="yes")), "properties.known must be true or false")


def test_validate_params_checks_command_line_values():
    ok = validate_params(MissionParams(alpha_m=2.0, tmax_s=60.0, laps=2), "command line")
    assert ok == MissionParams(alpha_m=2.0, tmax_s=60.0, laps=2)
    with pytest.raises(MissionInputError, match="command line: parameter 'laps' must be"):
        validate_params(MissionParams(laps=0), "command line")
    with pytest.raises(MissionInputError, match="parameter 'alpha_m' must be finite"):
        validate_params(MissionParams(alpha_m=math.inf), "command line")
    with pytest.raises(MissionInputError, match="not both"):
        validate_params(MissionParams(tmax_s=1.0, speed_mps=1.0), "command line")


# ------------------------------------------------------------------------------ projection


def roundtrip_error_m(geo):
    """Largest distance (m) between the file's vertices and ENU -> lon/lat back-projection."""
    from pyproj import Geod

    local, frame = localize(geo)
    lon, lat = frame.to_lonlat(local.route_xy[:, 0], local.route_xy[:, 1])
    orig = np.asarray(geo.patrol_lonlat)
    _, _, dist = Geod(ellps="WGS84").inv(orig[:, 0], orig[:, 1], lon, lat)
    return float(np.max(np.abs(dist))), local, frame


@pytest.mark.parametrize("lon0,lat0", [(LON0, LAT0), (-73.9665, 40.7812), (16.0, 85.0),
                                       (-179.9995, -45.0)])
def test_roundtrip_below_a_millimetre(lon0, lat0):
    g = parse_mission(fc(patrol(square(lon0, lat0, d=0.003))), "a")
    worst, local, _ = roundtrip_error_m(g)
    assert worst < 1e-3
    assert local.route_xy.dtype == np.float64 and local.route_xy.shape == (5, 2)
    assert np.array_equal(local.route_xy[0], local.route_xy[-1])


def test_antimeridian_patrol_is_local_and_round_trips():
    coords = [[179.9990, -16.5], [-179.9990, -16.5], [-179.9990, -16.4990], [179.9990, -16.4990],
              [179.9990, -16.5]]
    b = feature("Polygon", [[[179.998, -16.501], [-179.998, -16.501], [-179.998, -16.498],
                             [179.998, -16.498], [179.998, -16.501]]], role="boundary")
    obstacle = feature("Polygon", [[[179.9999, -16.4996], [-179.9999, -16.4996],
                                    [-179.9999, -16.4994], [179.9999, -16.4994],
                                    [179.9999, -16.4996]]], role="obstacle")
    g = parse_mission(fc(patrol(coords), obstacle, b), "fiji.geojson")
    centre = mission_bbox_centre(g)
    assert abs(abs(centre[0]) - 180.0) < 1e-9 and abs(centre[1] - (-16.4995)) < 1e-9
    worst, local, frame = roundtrip_error_m(g)
    assert worst < 1e-3
    # The legs are the ~213 m sides of the square, not a trip around the world.
    legs = np.hypot(*np.diff(local.route_xy, axis=0).T)
    assert np.all(legs < 250.0), legs
    assert local.boundary.geometry.contains(local.obstacles[0].geometry)
    minx, miny, maxx, maxy = local.obstacles[0].geometry.bounds
    assert 21.0 < maxx - minx < 21.7 and 21.9 < maxy - miny < 22.3  # 0.0002 deg at 16.5 S


def test_frame_origin_is_respected():
    g = parse_mission(fc(patrol(frame_origin=[LON0, LAT0])), "a")
    local, frame = localize(g)
    # LocalFrame normalises the longitude with a modulo (error ~1e-15 degrees).
    assert (frame.lon0_deg, frame.lat0_deg) == pytest.approx((LON0, LAT0), abs=1e-12)
    assert np.allclose(local.route_xy[0], [0.0, 0.0], atol=1e-6)
    assert local.origin_lonlat == (frame.lon0_deg, frame.lat0_deg)


def test_default_origin_is_bbox_centre_and_home_defaults_to_first_vertex():
    g = parse_mission(fc(patrol(square(d=0.002))), "a")
    local, frame = localize(g)
    assert frame.lon0_deg == pytest.approx(LON0 + 0.001, abs=1e-12)
    assert frame.lat0_deg == pytest.approx(LAT0 + 0.001, abs=1e-12)
    assert local.home_xy == tuple(local.route_xy[0])


def test_local_polygons_are_metres():
    d = 0.001
    obj = fc(patrol(square(d=d)),
             feature("Polygon", box(LON0 - d, LAT0 - d, LON0 + 2 * d, LAT0 + 2 * d),
                     role="boundary"))
    local, frame = localize(parse_mission(obj, "a"))
    e, n = frame.to_enu([LON0 - d, LON0 + 2 * d], [LAT0, LAT0])
    width = float(e[1] - e[0])
    minx, miny, maxx, maxy = local.boundary.geometry.bounds
    assert maxx - minx == pytest.approx(width, rel=1e-3)
    assert 200 < width < 250  # 0.003 deg of longitude at 47.4 N


def test_too_large_area_refused():
    """Refused when read, naming the file (issue 22, finding 7); ``localize`` still refuses
    a mission built in code."""
    coords = [[LON0, LAT0], [LON0 + 0.5, LAT0], [LON0 + 0.5, LAT0 + 0.5]]
    with pytest.raises(MissionInputError,
                       match=r"^a: the mission spans .* km from its centre.*at most 25 km"):
        parse_mission(fc(patrol(coords)), "a")
    g = GeoMission(name="big", patrol_lonlat=tuple(map(tuple, coords)), closed=False)
    with pytest.raises(MissionInputError, match=r"spans .* km from its centre.*at most 25 km"):
        localize(g)


def test_far_frame_origin_refused():
    with pytest.raises(MissionInputError, match="^a: .*at most 25 km"):
        parse_mission(fc(patrol(frame_origin=[LON0 + 1.0, LAT0])), "a")


def test_localize_matches_local_frame_directly():
    g = parse_mission(fc(patrol(frame_origin=[LON0, LAT0])), "a")
    local, _ = localize(g)
    e, n = LocalFrame(LON0, LAT0).to_enu(*np.asarray(g.patrol_lonlat).T)
    assert np.array_equal(local.route_xy, np.column_stack([e, n]))


def test_integer_too_large_for_a_float():
    err(fc(patrol([[LON0, LAT0], [10**400, LAT0]])), "longitude 1000.*is not a finite number")
    err(fc(patrol(tmax_s=10**400)), "property 'tmax_s' must be finite")


def test_integer_literal_with_thousands_of_digits(tmp_path):
    p = tmp_path / "big.geojson"
    p.write_text('{"type": "FeatureCollection", "features": [], "x": ' + "9" * 5000 + "}",
                 encoding="utf-8")
    with pytest.raises(MissionInputError, match="not valid JSON: Exceeds the limit"):
        load_mission(p)


def test_feature_without_geometry():
    err(fc(patrol(), {"type": "Feature", "properties": {"role": "danger"}, "geometry": None}),
        r"feature #2 \(danger\) has no geometry")


def test_third_coordinate_is_ignored():
    g = parse_mission(fc(patrol([[LON0, LAT0, 488.0], [LON0 + 0.001, LAT0, 489.5]])), "a")
    assert g.patrol_lonlat == ((LON0, LAT0), (LON0 + 0.001, LAT0))


def test_gis_attribute_conveniences():
    """What QGIS attribute tables produce: nulls, 0/1 flags, coordinates as text."""
    obj = fc(patrol(frame_origin="8.545594, 47.397742", home="[8.545594, 47.397742]",
                    alpha_m=None, laps=None),
             feature("Polygon", box(LON0, LAT0, LON0 + 0.001, LAT0 + 0.001), role="obstacle", known=None),
             feature("Polygon", box(LON0, LAT0, LON0 + 0.001, LAT0 + 0.001), role="obstacle", known=0))
    g = parse_mission(obj, "a")
    assert g.frame_origin_lonlat == (LON0, LAT0) and g.home_lonlat == (LON0, LAT0)
    assert g.params.alpha_m is None and g.params.laps == 1
    assert [o.known for o in g.obstacles] == [True, False]
    err(fc(patrol(home="north gate")), r"property 'home' must be \[longitude, latitude\]")
    err(fc(patrol(), feature("Polygon", box(LON0, LAT0, LON0 + 0.001, LAT0 + 0.001), role="obstacle", known=2)),
        "properties.known must be true or false, got 2")


def _origins(n: int):
    """Origins as missions give them: full doubles, short decimals, poles, the antimeridian,
    subnormal-small values (PROJ writes those as 0)."""
    rng = np.random.default_rng(2026)
    fixed = [(90.0, 179.99999999999997), (-89.99999999999999, -180.0), (1e-20, -1e-300),
             (40.4168, -3.7038), (0.0, 0.0)]
    for lat, lon in fixed:
        yield lat, lon
    for k in range(n):
        lat, lon = float(rng.uniform(-90, 90)), float(rng.uniform(-180, 180))
        if k % 3 == 0:
            lat, lon = round(lat, int(rng.integers(0, 8))), round(lon, int(rng.integers(0, 8)))
        yield lat, lon


def test_frame_pipelines_are_what_from_crs_picks_bit_for_bit():
    """LocalFrame builds its pipelines directly (from_crs's database search cost 0.18 s per
    frame); the waypoints of every key depend on them, so they must be from_crs's own."""
    from pyproj import CRS, Transformer

    rng = np.random.default_rng(7)
    wgs84 = CRS.from_epsg(4326)
    for lat0, lon0 in _origins(8):  # 400 origins checked once by hand the same way
        frame = LocalFrame(lon0, lat0)
        fwd, inv = frame._transformers
        local = CRS.from_proj4(f"+proj=aeqd +lat_0={frame.lat0_deg!r} +lon_0={frame.lon0_deg!r}"
                               " +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs")
        ref_fwd = Transformer.from_crs(wgs84, local, always_xy=True)
        ref_inv = Transformer.from_crs(local, wgs84, always_xy=True)
        assert (fwd.definition, inv.definition) == (ref_fwd.definition, ref_inv.definition)
        lon = lon0 + rng.uniform(-0.2, 0.2, 500)
        lat = np.clip(lat0 + rng.uniform(-0.2, 0.2, 500), -90, 90)
        for got, want in zip(fwd.transform(lon, lat), ref_fwd.transform(lon, lat)):
            np.testing.assert_array_equal(got, want)
        e, n = rng.uniform(-3e4, 3e4, 500), rng.uniform(-3e4, 3e4, 500)
        for got, want in zip(inv.transform(e, n), ref_inv.transform(e, n)):
            np.testing.assert_array_equal(got, want)
