"""The hardening review of issue 22, one test (or a few) per numbered finding, each run as
a user would (the CLI as a subprocess, real files). The upload transaction (finding 3) is
tests/test_upload_transaction.py, the command post (finding 5) tests/test_web_guard.py,
the fuzz suite over the readers tests/test_reader_fuzz.py.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import stat
import subprocess
import sys

import numpy as np
import pytest
from cli_helpers import MISSIONS, run_cli, snapshot

CAMPUS = MISSIONS / "campus_patrol.geojson"
OCT = MISSIONS / "case1_octagon.geojson"


def one_line(proc, *words) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode not in (0, None), proc.stdout
    assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("protean-mav: error: "), lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def mission_with(tmp_path, base=OCT, name="m.geojson", **props):
    doc = json.loads(base.read_text())
    doc["features"][0]["properties"].update(props)
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def run_limited(args, *, memory_mib: int, cpu_s: int, cwd=None):
    """The CLI in a process whose address space and CPU time are capped: a run that needs
    more ends in MemoryError or SIGXCPU, not a slow machine."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (memory_mib * 2**20,) * 2)
        resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s))

    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "protean_mav", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=600,
                          preexec_fn=limit)


@pytest.fixture(scope="module")
def campus_out(tmp_path_factory):
    """The campus patrol planned once for the tests that only read its files."""
    out = tmp_path_factory.mktemp("campus") / "out"
    run_cli("plan", CAMPUS, "-o", out, check=True)
    return out


# -- finding 4: outputs that reveal the future path are private -------------------------------


def _mode(path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_outputs_that_show_the_future_path_are_0600(tmp_path, campus_out):
    out = campus_out
    for name in ("mission.plan", "mission.waypoints", "path.geojson", "patrol.key"):
        assert _mode(out / name) == 0o600, name
    series = tmp_path / "series.jsonl"
    run_cli("replay", out / "patrol.key", "--from", "0", "--to", "5", "-o", series, check=True)
    assert _mode(series) == 0o600 and len(series.read_text().splitlines()) == 6
    png = tmp_path / "plan.png"
    run_cli("plot", out, "-o", png, check=True)
    assert _mode(png) == 0o600
    pytest.importorskip("bokeh")
    page = tmp_path / "preview.html"
    run_cli("preview", out, "-o", page, check=True)
    assert _mode(page) == 0o600


def test_the_sitl_track_is_0600(tmp_path):
    """protean-sitl --track records the path a mission flies: the future path of the real
    vehicle flying the same mission (main wrote it 0644 whatever the umask)."""
    from protean_mav.sitl.track import TrackWriter

    w = TrackWriter(str(tmp_path / "flown.csv"))
    w.row(0.0, 47.3977, 8.5456, 0.0, 1.0, 1)
    w.finish()
    assert _mode(tmp_path / "flown.csv") == 0o600


def test_a_stricter_umask_is_honoured_and_other_files_follow_it(tmp_path):
    """Under umask 0277 a secret is 0400; a file that reveals nothing (import's mission
    GeoJSON) gets 0666 less the umask (0640 under 027), not a forced 0644."""
    def umask(mask):
        return lambda: os.umask(mask)

    env = dict(os.environ, MPLBACKEND="Agg")
    out = tmp_path / "strict"
    subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(CAMPUS), "-o", str(out)],
                   check=True, capture_output=True, env=env, preexec_fn=umask(0o277))
    assert _mode(out / "mission.plan") == 0o400 and _mode(out / "patrol.key") == 0o400
    area = tmp_path / "area.geojson"
    subprocess.run([sys.executable, "-m", "protean_mav", "import", str(out / "mission.plan"),
                    "-o", str(area)], check=True, capture_output=True, env=env,
                   preexec_fn=umask(0o027))
    assert _mode(area) == 0o640


# -- finding 6: an unsigned upload says so --------------------------------------------------


def test_unsigned_upload_warns_once_and_the_flag_silences_it(tmp_path):
    from upload_helpers import ScriptedVehicle, sample_items

    from protean_mav.formats.qgc_plan import plan_json

    out = tmp_path / "m"
    out.mkdir()
    (out / "mission.plan").write_text(plan_json(sample_items(8), [], (8.5456, 47.3977, 408.0),
                                                "rover"))
    with ScriptedVehicle() as v:
        loud = run_cli("upload", out, "--connect", v.url, "--via", "mission", "--timeout", "20")
        quiet = run_cli("upload", out, "--connect", v.url, "--via", "mission", "--timeout",
                        "20", "--no-signing-warning")
    assert loud.returncode == 0 and quiet.returncode == 0, loud.stderr + quiet.stderr
    warned = [ln for ln in (loud.stdout + loud.stderr).splitlines() if "unsigned link" in ln]
    assert len(warned) == 1, loud.stdout
    assert "--signing-key" in warned[0] and "does not encrypt" in warned[0]
    assert "unsigned" not in quiet.stdout + quiet.stderr


def test_signed_upload_does_not_warn(tmp_path):
    from upload_helpers import ScriptedVehicle, sample_items

    from protean_mav.formats.qgc_plan import plan_json
    from protean_mav.mavlink.signing import create_signing_key, load_signing_key

    key = tmp_path / "link.key"
    create_signing_key(key)
    out = tmp_path / "m"
    out.mkdir()
    (out / "mission.plan").write_text(plan_json(sample_items(8), [], (8.5456, 47.3977, 408.0),
                                                "rover"))
    with ScriptedVehicle(signing_key=load_signing_key(key)) as v:
        proc = run_cli("upload", out, "--connect", v.url, "--via", "mission", "--timeout",
                       "20", "--signing-key", key)
    assert proc.returncode == 0, proc.stderr
    assert "unsigned" not in proc.stdout + proc.stderr


# -- finding 7: a line where a line is promised ---------------------------------------------


@pytest.fixture(scope="module")
def a_plan(campus_out):
    return json.loads((campus_out / "mission.plan").read_text())


def _import_plan(tmp_path, doc, raw=None):
    src = tmp_path / "bad.plan"
    src.write_text(raw if raw is not None else json.dumps(doc))
    out = tmp_path / "area.geojson"
    proc = run_cli("import", src, "-o", out)
    assert not out.exists()
    return proc, str(src)


@pytest.mark.parametrize("case, words", [
    ("400-digit parameter", ("mission item 3 param1", "too large")),
    ("polygons 5", ("geoFence.polygons must be a list",)),
    ("home 1e999", ("plannedHomePosition", "finite")),
    ("1e999 in a non-position command", ("mission item 1 param2", "finite")),
    ("rallyPoints [1, 2]", ("rallyPoints must be an object",)),
    ("rally points 1", ("rallyPoints.points must be a list",)),  # found by bench_fuzz
])
def test_broken_plan_files_are_one_line(tmp_path, a_plan, case, words):
    doc = json.loads(json.dumps(a_plan))
    raw = None  # a JSON token json.dumps cannot write, put in place of "RAW"
    if case == "400-digit parameter":  # item 3 is a NAV_WAYPOINT
        doc["mission"]["items"][2]["params"][0], raw = "RAW", "9" * 400
    elif case == "polygons 5":
        doc["geoFence"]["polygons"] = 5
    elif case == "home 1e999":
        doc["mission"]["plannedHomePosition"][0], raw = "RAW", "1e999"
    elif case == "1e999 in a non-position command":  # item 1 is DO_CHANGE_SPEED
        doc["mission"]["items"][0]["params"][1], raw = "RAW", "1e999"
    elif case == "rally points 1":
        doc["rallyPoints"] = {"points": 1, "version": 2}
    else:
        doc["rallyPoints"] = [1, 2]
    text = json.dumps(doc).replace('"RAW"', raw) if raw else None
    proc, src = _import_plan(tmp_path, doc, text)
    one_line(proc, src, *words)


def test_unwritable_outputs_are_one_line_and_write_nothing(tmp_path, campus_out):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    before = snapshot(tmp_path)
    one_line(run_cli("plan", CAMPUS, "-o", blocker / "out"), "cannot write", "is a file")
    one_line(run_cli("keygen", blocker / "k.key"), "cannot write", "is a file")
    one_line(run_cli("import", campus_out / "mission.plan", "-o", blocker / "area.geojson",
                     "--tmax", "600"), "cannot write", "is a file")
    # plan --key into a folder that cannot exist: no mission without its key, no folder
    fresh = tmp_path / "fresh"
    one_line(run_cli("plan", CAMPUS, "-o", fresh, "--key", blocker / "x.key"),
             "cannot write", "is a file")
    assert not fresh.exists()
    assert snapshot(tmp_path) == before


def test_a_huge_bad_value_is_quoted_short(tmp_path):
    path = mission_with(tmp_path, vehicle="x" * 5_000_000)
    line = one_line(run_cli("plan", path, "-o", tmp_path / "o"), str(path), "'vehicle'")
    assert len(line) < 400 and "5000002 characters" in line


def test_a_fake_geopackage_is_one_line_without_gdal_warnings(tmp_path):
    pytest.importorskip("pyogrio")
    import sqlite3

    fake = tmp_path / "area.gpkg"
    sqlite3.connect(fake).execute("create table t(a)")  # SQLite, but no GeoPackage
    proc = run_cli("plan", fake, "-o", tmp_path / "o")
    one_line(proc, str(fake), "cannot read")
    assert "Warning" not in proc.stderr and "application_id" not in proc.stderr


def test_a_route_vertex_at_the_pole_names_the_file(tmp_path):
    doc = json.loads(OCT.read_text())
    doc["features"][0]["geometry"]["coordinates"][1] = [8.5456, 90.0]
    path = tmp_path / "pole.geojson"
    path.write_text(json.dumps(doc))
    one_line(run_cli("plan", path, "-o", tmp_path / "o"), f"{path}: the mission spans",
             "at most 25 km")


# -- finding 8: GIS booleans as GIS tools write them ----------------------------------------


@pytest.mark.parametrize("suffix, driver", [(".gpkg", "GPKG"), (".kml", "KML")])
def test_geopandas_round_trip_plans_byte_identically(tmp_path, campus_out, suffix, driver):
    """The campus mission saved by geopandas/pyogrio (known: float 1.0/NaN in a column
    with nulls; KML text) plans exactly what the GeoJSON plans, with the same key."""
    gpd = pytest.importorskip("geopandas")
    gdf = gpd.read_file(CAMPUS)
    assert str(gdf["known"].dtype) == "float64"  # what made it fail: 1.0, not true
    gis = tmp_path / f"campus{suffix}"
    gdf.to_file(gis, driver=driver, engine="pyogrio")
    # the key `plan` drew for the GeoJSON (one that fits), bound to its mission; the GIS
    # file's mission must be the same one, or the key would refuse it
    a = campus_out
    shutil.copy(a / "patrol.key", tmp_path / "b.key")
    proc = run_cli("plan", gis, "-o", tmp_path / "b", "--key", tmp_path / "b.key")
    assert proc.returncode == 0, proc.stderr
    for name in ("mission.plan", "mission.waypoints", "path.geojson"):
        assert (a / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert (a / "patrol.key").read_bytes() == (tmp_path / "b.key").read_bytes()


def test_gis_boolean_spellings():
    from protean_mav.mission.gis import _flag

    for v in (True, 1, 1.0, "1", "true", "TRUE", " yes ", "t", "y"):
        assert _flag(v) is True, v
    for v in (False, 0, 0.0, "0", "false", "No", "f", "n"):
        assert _flag(v) is False, v
    for v in (2, 0.5, "maybe", ""):
        assert not isinstance(_flag(v), bool), v


# -- finding 9: key files: owner and folder ---------------------------------------------------


@pytest.fixture(scope="module")
def bound_key(tmp_path_factory):
    out = tmp_path_factory.mktemp("bound") / "out"
    run_cli("plan", OCT, "-o", out, check=True)
    return out / "patrol.key"


@pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")
def test_a_key_owned_by_another_user_is_refused(tmp_path, bound_key):
    os.chown(bound_key, 65534, 65534)  # nobody
    try:
        one_line(run_cli("replay", bound_key, "--at", "1"), "belongs to another user",
                 "uid 65534")
    finally:
        os.chown(bound_key, 0, 0)  # root may own it: root can change any file anyway
    assert run_cli("replay", bound_key, "--at", "1").returncode == 0


def test_a_key_in_a_folder_anyone_may_write_is_refused(tmp_path, bound_key):
    shared = tmp_path / "shared"
    shared.mkdir()
    key = shared / "patrol.key"
    shutil.copy2(bound_key, key)
    key.chmod(0o600)
    shared.chmod(0o777)
    line = one_line(run_cli("replay", key, "--at", "1"), "anyone may write", "chmod o-w")
    assert str(shared) in line
    shared.chmod(0o1777)  # the sticky bit, as /tmp: others cannot rename the key away
    assert run_cli("replay", key, "--at", "1").returncode == 0
    shared.chmod(0o700)
    assert run_cli("replay", key, "--at", "1").returncode == 0


def test_an_encrypted_key_may_be_read_by_others_but_not_swapped(tmp_path, bound_key):
    """A key sealed with age (issue 20) is made to travel, so its mode is free; but anyone
    can seal a key of their own to the user's recipient, so it too must not sit in a folder
    another user may write to; nor may the identity that opens it."""
    import pyrage

    me = pyrage.x25519.Identity.generate()
    private = tmp_path / "private"
    private.mkdir(mode=0o700)
    ident = private / "me.age-identity"
    ident.write_text(f"{me}\n")
    ident.chmod(0o600)
    shared = tmp_path / "shared"
    shared.mkdir()
    key = shared / "patrol.key.age"
    key.write_bytes(pyrage.encrypt(bound_key.read_bytes(), [me.to_public()]))
    key.chmod(0o644)
    assert run_cli("replay", key, "--at", "1", "--identity", ident).returncode == 0
    shared.chmod(0o777)
    try:
        line = one_line(run_cli("replay", key, "--at", "1", "--identity", ident),
                        "anyone may write", "chmod o-w")
        assert str(shared) in line and line.startswith(f"protean-mav: error: key {key}")
        shared.chmod(0o755)
        private.chmod(0o777)
        one_line(run_cli("replay", key, "--at", "1", "--identity", ident),
                 f"identity {ident}", "anyone may write")
    finally:
        shared.chmod(0o755)
        private.chmod(0o700)


def test_the_owner_and_folder_rule(tmp_path):
    from protean_mav.fileio import secret_file_problem

    f = tmp_path / "s"
    f.write_text("x")
    f.chmod(0o600)
    assert secret_file_problem(f) is None
    f.chmod(0o640)
    assert "readable by others" in secret_file_problem(f)
    f.chmod(0o600)
    tmp_path.chmod(0o777)
    try:
        assert "anyone may write" in secret_file_problem(f)
    finally:
        tmp_path.chmod(0o700)


# -- finding 1: a small mission file cannot exhaust the host --------------------------------


@pytest.mark.parametrize("props, words", [
    ({"laps": 1_000_000_000}, ("path points", "1,000,000,000 laps", "--limit-path-points")),
    ({"tau_s": 1e-9}, ("path points", "--limit-path-points")),
])
def test_a_small_file_asking_for_billions_of_points_is_one_line(tmp_path, props, words):
    """Main reached 8.4 GB for laps 1e9 (1.8 GB for tau 1e-9) and ended in MemoryError
    under a memory limit: here 1 GiB of address space and 60 s of CPU are plenty to
    refuse it, and nothing is written."""
    path = mission_with(tmp_path, **props)
    proc = run_limited(["plan", path, "-o", tmp_path / "o"], memory_mib=1024, cpu_s=60)
    one_line(proc, str(path), *words)
    assert not (tmp_path / "o").exists()


def test_laps_on_the_command_line_too(tmp_path):
    proc = run_limited(["plan", OCT, "-o", tmp_path / "o", "--laps", "1000000000"],
                       memory_mib=1024, cpu_s=60)
    one_line(proc, str(OCT), "--limit-path-points")
    assert proc.stderr.count(str(OCT)) == 1, proc.stderr  # the file named once


def test_raising_a_limit_lets_a_large_plan_through(tmp_path):
    path = mission_with(tmp_path, laps=40)  # 40 x 121 points: above a limit of 2,000
    one_line(run_cli("plan", path, "-o", tmp_path / "o", "--limit-path-points", "2000"),
             "--limit-path-points")
    # constant-speed timing: the limit is the point, not 40 laps of kinematic schedule
    proc = run_cli("plan", path, "-o", tmp_path / "o", "--limit-path-points", "2000000",
                   "--json", "--timing", "constant-speed")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["laps"] == 40


def test_items_over_the_limit_are_refused_with_a_word(tmp_path):
    path = mission_with(tmp_path, laps=12)
    line = one_line(run_cli("plan", path, "-o", tmp_path / "o", "--limit-items", "500"),
                    "mission items", "--limit-items", "--max-items")
    assert str(path) in line
    proc = run_cli("plan", path, "-o", tmp_path / "o", "--max-items", "500", "--json",
                   "--timing", "constant-speed")
    assert proc.returncode == 0 and json.loads(proc.stdout)["laps"] < 12, proc.stderr


def test_a_file_over_the_size_limit_is_not_read(tmp_path):
    path = mission_with(tmp_path, name="padded.geojson", note="x" * (2 * 2**20))
    one_line(run_cli("plan", path, "-o", tmp_path / "o", "--limit-input-mb", "1"),
             str(path), "MiB", "--limit-input-mb")


def test_a_waypoints_file_holds_at_most_65535_items_counted_before_parsing(tmp_path):
    """Home and 65,535 items pass the count; one more is one line, counted before any row
    is parsed (a 70,000-row file was parsed to its 65,537th row first). Every row but home
    is damaged, so reading stops at the first one when the count lets the file through."""
    from protean_mav.errors import MissionInputError
    from protean_mav.formats.wpl import read_waypoints

    home = "0\t1\t0\t16\t0\t0\t0\t0\t47.3977\t8.5456\t408\t1"
    row = "\t0\t3\t16\t0\t0.5\t0\t0\t47.3978\t8.5457\t0\t1"

    def text(n_items):
        return "\n".join(["QGC WPL 110", home, *(f"{k}{row}" for k in range(1, n_items + 1))])

    def damaged(n_items):
        return text(n_items).replace("\t0.5\t", "\tbad\t")

    with pytest.raises(MissionInputError, match=r"^full.waypoints: line 3: "):
        read_waypoints(damaged(65_535), source="full.waypoints")
    with pytest.raises(MissionInputError, match=r"^big.waypoints: more than 65,535 items"):
        read_waypoints(damaged(65_536), source="big.waypoints")
    assert len(read_waypoints(text(3), source="small.waypoints")[1]) == 3


# -- finding 2 (and 3's boundary): vertices -----------------------------------------------------


def _lawnmower(n: int):
    """n route vertices 3 m apart around Zurich, as lon/lat."""
    from protean_mav.mission.frame import LocalFrame

    k = np.arange(n)
    per_row = 1000
    x = np.where((k // per_row) % 2 == 0, (k % per_row) * 3.0, (per_row - 1 - k % per_row) * 3.0)
    lon, lat = LocalFrame(8.5456, 47.3977).to_lonlat(x - 1500.0, (k // per_row) * 20.0)
    return [[float(a), float(b)] for a, b in zip(lon, lat)]


def test_twenty_thousand_route_vertices_plan_within_a_cpu_bound(tmp_path):
    """Main compared every route vertex with every other (10^4 vertices took 6 s, 2 x 10^4
    take four times that); the planner is linear now: 20,000 vertices, with a danger zone
    to split at, plan within 20 s of CPU on a loaded machine (a few seconds here)."""
    doc = json.loads(OCT.read_text())
    doc["features"][0]["geometry"]["coordinates"] = _lawnmower(20_000)
    doc["features"][0]["properties"].update(
        {"speed_mps": 1.0, "alpha_m": 0.5, "frame_origin": [8.5456, 47.3977],
         "timing": "constant-speed", "tmax_s": None, "max_speed_mps": 3.0})
    west = [[8.5, 47.39], [8.5456, 47.39], [8.5456, 47.41], [8.5, 47.41], [8.5, 47.39]]
    doc["features"].append({"type": "Feature", "properties": {"role": "danger"},
                            "geometry": {"type": "Polygon", "coordinates": [west]}})
    path = tmp_path / "long.geojson"
    path.write_text(json.dumps(doc))
    # within the default route limit it is refused for its items, with a word (main wrote
    # a 30,003-item mission silently)
    one_line(run_limited(["plan", path, "-o", tmp_path / "a", "--limit-route-vertices",
                          "20000"], memory_mib=2048, cpu_s=60),
             "mission items", "--limit-items")
    # limits raised: the library path of `plan` (read, project, plan) within the CPU bound
    code = ("import sys; from protean_mav.mission.geojson import load_mission; "
            "from protean_mav.planning.plan_mission import plan_geo_mission; "
            "from protean_mav.mission.limits import Limits; "
            f"L = Limits(route_vertices=20000, items=100000); g = load_mission({str(path)!r}, L); "
            "p = plan_geo_mission(g, 0.4, 0.644, limits=L); print(len(p.plan.path))")

    def limit():
        resource.setrlimit(resource.RLIMIT_CPU, (20, 20))

    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, preexec_fn=limit)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert int(proc.stdout) > 20_000


def test_route_and_area_vertex_limits(tmp_path):
    doc = json.loads(CAMPUS.read_text())
    doc["features"][0]["geometry"]["coordinates"] = _lawnmower(10_001)
    path = tmp_path / "long.geojson"
    path.write_text(json.dumps(doc))
    one_line(run_cli("plan", path, "-o", tmp_path / "o"), str(path), "10,001 route vertices",
             "--limit-route-vertices")
    # a boundary of a million vertices (main wrote a 119 MB .plan and a 72 MB key)
    doc = json.loads(CAMPUS.read_text())
    ring = np.array(doc["features"][4]["geometry"]["coordinates"][0])
    t = np.linspace(0.0, 1.0, 250_000, endpoint=False)[:, None]
    dense = np.vstack([a + (b - a) * t for a, b in zip(ring[:-1], ring[1:])] + [ring[:1]])
    doc["features"][4]["geometry"]["coordinates"] = [dense.tolist()]
    path = tmp_path / "dense.geojson"
    path.write_text(json.dumps(doc))
    one_line(run_limited(["plan", path, "-o", tmp_path / "o", "--limit-input-mb", "64"],
                         memory_mib=2048, cpu_s=60),
             str(path), "area vertices to 1,000,016", "--limit-area-vertices")
    assert not (tmp_path / "o").exists()
