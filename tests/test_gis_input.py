"""Missions as GIS tools write them plan exactly like the GeoJSON original.

The campus mission is written here with pyogrio (GDAL) the way a field team keeps it: as
QGIS exports GeoJSON (every geometry a single-part Multi*, a CRS84 ``crs`` member), as a
GeoPackage with a ``role`` attribute, as KML with one folder (layer) per role or with a
``role`` field, and as
Shapefiles, one per role, whose field names the format cuts at 10 characters. Each is planned
by the real CLI with a key made by ``keygen --state``; the files must be byte-identical to the
plan of the original GeoJSON with the same state.
"""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest
from cli_helpers import MISSIONS, run_cli

pyogrio = pytest.importorskip("pyogrio")  # the gis extra; in the test extra, so CI has it
shapely = pytest.importorskip("shapely")

CAMPUS = MISSIONS / "campus_patrol.geojson"
#: GDAL says so when it cuts a Shapefile field name, which is what these tests want.
# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = [pytest.mark.filterwarnings("ignore:Normalized/laundered field name"), pytest.mark.xdist_group("gis_input")]


def _features():
    return json.loads(CAMPUS.read_text())["features"]


def _multi(geom: dict) -> dict:
    return {"type": "Multi" + geom["type"], "coordinates": [geom["coordinates"]]}


def _column(values):
    if all(isinstance(v, bool) or v is None for v in values):
        return np.array([bool(v) if v is not None else False for v in values])
    if all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
           for v in values):
        return np.array([np.nan if v is None else float(v) for v in values])
    return np.array([None if v is None else str(v) for v in values], dtype=object)


def write_layer(path, driver, layer, feats, *, drop=(), crs="EPSG:4326", multi=True,
                transform=None, append=False):
    """One GDAL layer of ``feats`` (GeoJSON features), attributes as typed columns."""
    keys: list[str] = []
    for f in feats:
        keys += [k for k in f["properties"] if k not in keys and k not in drop]
    geoms = []
    for f in feats:
        g = shapely.geometry.shape(_multi(f["geometry"]) if multi else f["geometry"])
        if transform is not None:
            g = shapely.transform(g, transform)
        geoms.append(shapely.to_wkb(g))
    columns = [_column([f["properties"].get(k) for f in feats]) for k in keys]
    kinds = {f["geometry"]["type"] for f in feats}
    gtype = (("Multi" if multi else "") + kinds.pop()) if len(kinds) == 1 else "Unknown"
    pyogrio.raw.write(str(path), np.array(geoms, dtype=object), columns, keys, driver=driver,
                      layer=layer, crs=crs, geometry_type=gtype, append=append)


def by_role(feats):
    out: dict[str, list] = {}
    for f in feats:
        out.setdefault(f["properties"]["role"], []).append(f)
    return out


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gis")
    feats = _features()
    made = {}
    # QGIS "Export > Save Features As... GeoJSON": single-part Multi*, CRS84 named
    qgis = {"type": "FeatureCollection", "name": "campus_patrol",
            "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:OGC:1.3:CRS84"}},
            "features": [{**f, "geometry": _multi(f["geometry"])} for f in feats]}
    made["qgis.geojson"] = tmp / "campus_patrol.geojson"
    made["qgis.geojson"].write_text(json.dumps(qgis))
    # GeoPackage, one layer, roles in the `role` attribute
    gpkg = tmp / "gpkg" / "campus_patrol.gpkg"
    gpkg.parent.mkdir()
    write_layer(gpkg, "GPKG", "campus_patrol", feats)
    made["gpkg"] = gpkg
    # KML, one folder per role, no role attribute
    kml = tmp / "kml" / "campus_patrol.kml"
    kml.parent.mkdir()
    for k, (role, fs) in enumerate(by_role(feats).items()):
        write_layer(kml, "KML", role, fs, drop=("role",), append=k > 0)
    made["kml"] = kml
    # KML, one folder, roles in a `role` field (ExtendedData)
    kml_role = tmp / "kml_role" / "campus_patrol.kml"
    kml_role.parent.mkdir()
    write_layer(kml_role, "KML", "campus", feats)
    made["kml_role"] = kml_role
    # Shapefiles, one per role (a .shp holds one geometry type), 10-character field names
    shp = tmp / "shp"
    shp.mkdir()
    for role, fs in by_role(feats).items():
        write_layer(shp / f"{role}.shp", "ESRI Shapefile", role, fs, drop=("role",))
    made["shp"] = shp / "patrol.shp"
    return made


@pytest.fixture(scope="module")
def planned(inputs, tmp_path_factory):
    """Mission files planned from each input with a key from `keygen --state`."""
    tmp = tmp_path_factory.mktemp("plans")
    key = tmp / "unbound.key"
    run_cli("keygen", key, "--state", "0.4,0.644", check=True)
    out = {}
    for name, path in [("original", CAMPUS), *inputs.items()]:
        outdir = tmp / name.replace(".", "_")
        outdir.mkdir()
        shutil.copy2(key, outdir / "patrol.key")
        run_cli("plan", path, "-o", outdir, check=True)
        out[name] = {f: (outdir / f).read_bytes()
                     for f in ("mission.plan", "mission.waypoints", "path.geojson")}
    return out


def test_shapefile_fields_are_cut_to_ten_characters(inputs):
    fields = list(pyogrio.read_info(str(inputs["shp"]))["fields"])
    assert "max_speed_" in fields and "acceptance" in fields and "safety_buf" in fields


@pytest.mark.parametrize("name", ["qgis.geojson", "gpkg", "kml", "kml_role", "shp"])
def test_gis_input_plans_the_same_waypoints_as_the_geojson(planned, name):
    assert planned[name] == planned["original"]


def test_several_parts_are_one_clear_error(tmp_path):
    doc = json.loads(CAMPUS.read_text())
    line = doc["features"][0]["geometry"]["coordinates"]
    doc["features"][0]["geometry"] = {"type": "MultiLineString", "coordinates": [line, line]}
    bad = tmp_path / "two_parts.geojson"
    bad.write_text(json.dumps(doc))
    proc = run_cli("plan", bad, "-o", tmp_path / "out")
    assert proc.returncode != 0 and not (tmp_path / "out").exists()
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "patrol 'Irchel campus loop' (feature #1): MultiLineString has 2 parts" in proc.stderr


def test_boundary_of_several_parts_is_refused(tmp_path):
    from protean_mav.errors import MissionInputError
    from protean_mav.mission.geojson import parse_mission

    doc = json.loads(CAMPUS.read_text())
    ring = doc["features"][-1]["geometry"]["coordinates"]
    doc["features"][-1]["geometry"] = {"type": "MultiPolygon", "coordinates": [ring, ring, ring]}
    with pytest.raises(MissionInputError, match=r"boundary 'patrol area' \(feature #5\): "
                                                r"MultiPolygon has 3 parts"):
        parse_mission(doc, "m.geojson")


def test_a_layer_without_role_is_named_in_the_error(tmp_path):
    from protean_mav.errors import MissionInputError
    from protean_mav.mission.geojson import load_mission

    path = tmp_path / "areas.gpkg"
    write_layer(path, "GPKG", "areas", _features()[1:], drop=("role",))
    with pytest.raises(MissionInputError, match=r"layer 'areas' \(the only one\), feature 1 "
                                                r"has no 'role' attribute"):
        load_mission(path)


def test_projected_geopackage_is_reprojected(tmp_path):
    """A layer in Swiss LV95 (EPSG:2056) reads back to the WGS84 coordinates within 1 cm."""
    from pyproj import Transformer

    from protean_mav.mission.geojson import load_mission

    t = Transformer.from_crs("EPSG:4326", "EPSG:2056", always_xy=True)

    def to_lv95(xy):
        e, n = t.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([e, n])

    path = tmp_path / "lv95.gpkg"
    write_layer(path, "GPKG", "campus", _features(), crs="EPSG:2056",
                transform=to_lv95)
    got, want = load_mission(path), load_mission(CAMPUS)
    err_deg = np.abs(np.array(got.patrol_lonlat) - np.array(want.patrol_lonlat)).max()
    assert err_deg < 1e-7  # ~1 cm (seen: 1.0e-8, the datum shift round trip)
    assert got.params == want.params and got.boundary.geometry.equals_exact(
        want.boundary.geometry, 1e-7)


def test_without_pyogrio_one_line_says_what_to_install(inputs, monkeypatch, capsys):
    from protean_mav.cli import main

    monkeypatch.setitem(sys.modules, "pyogrio", None)  # import pyogrio -> ImportError
    code = main(["plan", str(inputs["gpkg"]), "-o", "/nonexistent/never-written"])
    err = capsys.readouterr().err
    assert code != 0 and err.count("\n") == 1
    assert "needs the GIS extra: pip install 'protean-mav[gis]'" in err
