"""`protean-mav plot` on every input kind: a plan folder, patrol.key, path.geojson, a
track flown by protean-sitl (real SITL, real upload), an x/y track of the offline robot;
junk fails in one line and writes nothing."""

from __future__ import annotations

import time

import numpy as np
import pytest
from cli_helpers import MISSIONS, run_cli
from sitl_helpers import gcs, recv, wait_heartbeat
from upload_helpers import Sitl

from protean_mav.plot.scene import load_scene, read_track_xy, track_over_plan

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = pytest.mark.xdist_group("plot")

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def campus(tmp_path_factory):
    out = tmp_path_factory.mktemp("campus")
    proc = run_cli("plan", MISSIONS / "campus_patrol.geojson", "-o", out)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def octagon_flown(tmp_path_factory):
    """The paper's octagon planned, uploaded to protean-sitl and flown; its --track CSV."""
    from protean_mav.formats.qgc_plan import read_plan

    out = tmp_path_factory.mktemp("oct")
    proc = run_cli("plan", MISSIONS / "case1_octagon.geojson", "-o", out)
    assert proc.returncode == 0, proc.stderr
    _items, _fence, (lon, lat, alt) = read_plan((out / "mission.plan").read_text())
    track = out / "flown.csv"
    with Sitl("--home", f"{lat},{lon},{alt}", "--speedup", "0", "--track", str(track)) as sitl:
        up = run_cli("upload", out, "--connect", sitl.url, "--start", "--timeout", "30")
        assert up.returncode == 0, up.stderr
        m = gcs(sitl.port)
        wait_heartbeat(m)
        assert recv(m, "MISSION_ITEM_REACHED", 30.0, lambda r: r.seq >= 40) is not None
        m.close()
    deadline = time.monotonic() + 10.0
    while not track.exists() and time.monotonic() < deadline:  # written on shutdown
        time.sleep(0.05)
    assert track.exists()
    return out, track


def _png_ok(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC and len(data) > 10_000


def _shape(xy):
    """Pairwise distances: the same shape in any local frame."""
    xy = np.asarray(xy)
    return np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))


@pytest.mark.parametrize("what", ["folder", "patrol.key", "path.geojson"])
def test_plot_plan_inputs(campus, tmp_path, what):
    src = campus if what == "folder" else campus / what
    png = tmp_path / "p.png"
    proc = run_cli("plot", src, "-o", png)
    assert proc.returncode == 0, proc.stderr
    _png_ok(png)
    assert list(tmp_path.iterdir()) == [png]


def test_plan_scene_is_the_same_from_key_and_from_geojson(campus):
    a = load_scene(campus)  # re-planned from patrol.key
    b = load_scene(campus / "path.geojson")
    assert len(a.altered_xy) == len(b.altered_xy) and len(a.awg_xy) == len(b.awg_xy) > 100
    assert np.allclose(_shape(a.reference_xy), _shape(b.reference_xy), atol=0.01)
    assert np.allclose(_shape(a.altered_xy[::7]), _shape(b.altered_xy[::7]), atol=0.01)
    assert len(a.danger) == len(b.danger) == 1 and len(b.obstacles) == 2
    assert b.boundary is not None
    assert abs(a.boundary.area - b.boundary.area) < 1e-3 * a.boundary.area


def test_plot_sitl_track_alone_and_over_its_plan(octagon_flown, tmp_path):
    out, track = octagon_flown
    t, xy, _ = read_track_xy(track)
    assert len(xy) > 20 and np.all(np.diff(t) >= 0)
    for args in ((track,), (track, "--plan", out)):
        png = tmp_path / f"t{len(args)}.png"
        proc = run_cli("plot", *args, "-o", png)
        assert proc.returncode == 0, proc.stderr
        _png_ok(png)
    # in the plan's frame the flown track lies on the planned path (the paper's metres)
    scene = track_over_plan(track, out)
    from shapely.geometry import LineString, Point

    planned = LineString(scene.altered_xy)
    far = max(planned.distance(Point(p)) for p in scene.track_xy[::5])
    assert far < 1.0, far
    assert scene.track_xy[:, 0].min() > -2 and scene.track_xy[:, 0].max() < 17


def test_plot_xy_track_of_the_offline_robot(tmp_path):
    from protean_mav.paper.figures import fly_awg

    run = fly_awg()
    csv = tmp_path / "sim.csv"
    t = np.arange(len(run.xy)) * 0.05
    csv.write_text("t_s,x_m,y_m\n" + "".join(f"{a:.2f},{x:.4f},{y:.4f}\n"
                                             for a, (x, y) in zip(t, run.xy)))
    tt, xy, frame = read_track_xy(csv)
    assert frame is None and np.allclose(xy, run.xy, atol=1e-4)
    png = tmp_path / "sim.png"
    proc = run_cli("plot", csv, "-o", png)
    assert proc.returncode == 0, proc.stderr
    _png_ok(png)


JUNK = {
    "binary.csv": b"\x00\x01\x02\x89PNG",
    "empty.csv": b"",
    "notes.txt": b"hello world\n",
    "nohead.csv": b"a,b,c\n1,2,3\n",
    "badnum.csv": b"time_s,lat_deg,lon_deg\n0,47.3,8.5\n1,x,8.5\n",
    "feature.geojson": b'{"type": "FeatureCollection", "features": [{"type": "Feature", '
                       b'"properties": {"role": "patrol"}, "geometry": null}]}',
    "broken.json": b"{not json",
    "fake.key": b'{"format": "protean-mav-key", "version": 1}',
}


@pytest.mark.parametrize("name", sorted(JUNK) + ["missing.csv", "emptydir"])
def test_junk_fails_in_one_line_and_writes_nothing(tmp_path, name):
    src = tmp_path / name
    if name == "emptydir":
        src.mkdir()
    elif name in JUNK:
        src.write_bytes(JUNK[name])
        if name.endswith(".key"):
            src.chmod(0o600)
    png = tmp_path / "out.png"
    proc = run_cli("plot", src, "-o", png)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("protean-mav: error: "), proc.stderr
    assert not png.exists()


def test_output_must_be_png(campus, tmp_path):
    proc = run_cli("plot", campus, "-o", tmp_path / "x.jpg")
    assert proc.returncode == 2 and "png" in proc.stderr


def test_plot_help_has_examples():
    proc = run_cli("plot", "--help")
    assert proc.returncode == 0 and "protean-mav plot out/campus -o campus.png" in proc.stdout
