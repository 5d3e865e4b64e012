"""`protean-mav serve --fleet`: the command post of a fleet of three (issue 19, item 6).

Three protean-sitl vehicles fly the three missions of one fleet (`plan --vehicles 3` on a
60 m square, each started by `upload --start`); the page in Debian's chromium shows all
three vehicles' actual and predicted markers and the idleness marker, /api/state gives
each vehicle's gaps ahead and behind along the route (they add up to the route) and the
point unvisited longest, which no vehicle is near. One flight for every assertion."""

from __future__ import annotations

import json
import shutil
from concurrent.futures import ThreadPoolExecutor
from contextlib import ExitStack

import pytest
from fleet_helpers import SQUARE, mission
from upload_helpers import Sitl
from web_helpers import Serve, browser_page, needs_chromium, secrets_of

from protean_mav.cli import main
from protean_mav.formats.qgc_plan import read_plan

pytestmark = pytest.mark.xdist_group("web_serve")


@pytest.fixture(scope="module")
def fleet_of_three(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fleet3")
    src = mission(tmp, "square", SQUARE, laps=2)
    out = tmp / "out"
    assert main(["plan", src, "-o", str(out), "--vehicles", "3", "--system-ids", "1,2,3"]) == 0
    return out


def _upload_all(doc, out, sitls):
    """`upload --start` of every vehicle to its SITL at once (seconds apart at most, as an
    operator starts them), in-process: the CLI's imports are paid once."""
    def upload(v):
        return main(["upload", str(out / v["folder"]), "--connect", sitls[v["system_id"]].url,
                     "--start", "--timeout", "30"])

    with ThreadPoolExecutor(3) as pool:
        assert list(pool.map(upload, doc["vehicles"])) == [0, 0, 0]


def _fly_and_serve(doc, out, homes, stack):
    """Three SITLs (started at once), every vehicle uploaded and started, then `serve
    --fleet` on their links; everything stopped by ``stack``."""
    with ThreadPoolExecutor(3) as pool:
        started = list(pool.map(lambda s: (s, Sitl("--home", "{1},{0},{2}".format(*homes[s]),
                                                    "--sysid", str(s))), sorted(homes)))
    sitls = {}
    for s, sitl in started:
        stack.callback(sitl.close)
        sitls[s] = sitl
    _upload_all(doc, out, sitls)
    srv = Serve("--fleet", str(out / "fleet.json"),
                *(a for s in sorted(sitls) for a in ("--connect", sitls[s].url)))
    stack.callback(srv.close)
    return srv


@needs_chromium
@pytest.mark.slow
def test_serve_fleet_shows_every_vehicle_gaps_and_the_idlest_point(fleet_of_three):
    out = fleet_of_three
    doc = json.loads((out / "fleet.json").read_text())
    homes = {}
    for v in doc["vehicles"]:
        _i, _f, home = read_plan((out / v["folder"] / "mission.plan").read_text())
        homes[v["system_id"]] = home
    with ExitStack() as stack, ThreadPoolExecutor(1) as bg:
        # the vehicles and the server come up while chromium starts (playwright's sync API
        # stays on this thread)
        serving = bg.submit(_fly_and_serve, doc, out, homes, stack)
        with browser_page() as P:
            srv = serving.result()
            P.page.goto(srv.url)
            P.page.wait_for_function(
                """() => { if (!window.Bokeh || Bokeh.documents.length == 0) return false;
                   const doc = Bokeh.documents[0];
                   const d = doc.get_model_by_name('vehicles').data;
                   const i = doc.get_model_by_name('idlest').data;
                   return d.sysid.length == 3 && ['x', 'px'].every(k =>
                     Array.from(d[k]).every(v => Number.isFinite(v)))
                     && d.gap_ahead.every(g => g !== '') && i.x.length == 1; }""",
                timeout=30000)
            page = P.page.evaluate("""() => { const doc = Bokeh.documents[0];
                const d = doc.get_model_by_name('vehicles').data;
                const i = doc.get_model_by_name('idlest').data;
                return {sysid: Array.from(d.sysid), gap: Array.from(d.gap_ahead),
                        x: Array.from(i.x), label: Array.from(i.label)}; }""")
            marker_drawn = P.page.evaluate("""() => Bokeh.documents[0]
                .get_model_by_name('idlest_marker').visible""")
            rows = P.page.locator(".slick-row").count()
            html = P.page.content()
            st = json.loads(srv.get("/api/state"))
            frames = list(P.websocket_frames)
    assert P.console_errors == [] and P.blocked == []
    assert page["sysid"] == [1, 2, 3] and rows == 3 and marker_drawn
    assert page["label"][0].startswith("idle ")
    # /api/state: every vehicle heard, predicted from the fleet key, with its gaps
    assert [v["sysid"] for v in st["vehicles"]] == [1, 2, 3]
    length = doc["route_length_m"]
    for v in st["vehicles"]:
        assert v["actual"] is not None and v["predicted"] is not None and v["link_ok"]
        assert v["clock"] in ("vehicle GPS time", "vehicle boot clock")
        # started seconds apart and flying their own schedules (no time-keeper here), the
        # vehicles are within a few metres of the fleet timetable's positions
        assert v["error_m"] < 10.0, v
    ahead = [v["gap_ahead_m"] for v in st["vehicles"]]
    behind = [v["gap_behind_m"] for v in st["vehicles"]]
    assert sum(ahead) == pytest.approx(length, abs=0.5) and sorted(ahead) == sorted(behind)
    # about a third of the route apart (equal phase; the zig-zag moves them a little)
    assert min(ahead) > length / 3 - 20 and max(ahead) < length / 3 + 20, ahead
    assert sum(v["gap_ahead_s"] for v in st["vehicles"]) == pytest.approx(doc["lap_s"], abs=1)
    f = st["fleet"]
    assert f["lap_s"] == doc["lap_s"] and f["route_length_m"] == pytest.approx(length, abs=0.01)
    idle = f["idlest"]
    assert 0.0 < idle["idle_s"] <= f["mission_s"] + 0.5
    # the idlest point is not being watched: no vehicle within the sensor range of it
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    for v in st["vehicles"]:
        _, _, d = geod.inv(v["actual"]["lon"], v["actual"]["lat"], idle["lon"], idle["lat"])
        assert d > f["sensor_range_m"], (v, idle)
    assert len(frames) > 10  # pushed over Bokeh's WebSocket
    for v in doc["vehicles"]:  # the page never receives a key's secret
        for secret in secrets_of(out / v["key"]):
            assert secret not in html and not any(secret in fr for fr in frames)


def _serve_error(capsys, *args) -> str:
    """`serve` in-process, refused: its one line (nothing is served)."""
    rc = main(["serve", "--connect", "udpout:127.0.0.1:9", "--port", "0", "--duration", "1",
               *map(str, args)])
    err = capsys.readouterr().err.strip()
    assert rc != 0 and len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def test_serve_fleet_bad_input_is_one_line(fleet_of_three, tmp_path, capsys):
    out = fleet_of_three
    assert "without --key" in _serve_error(capsys, "--fleet", out / "fleet.json", "--key",
                                           out / "vehicle-1")
    assert "--fleet" in _serve_error(capsys)
    assert "--fleet" in _serve_error(capsys, "--fleet-key", out / "fleet.key")
    edited = tmp_path / "fleet"
    shutil.copytree(out, edited)
    doc = json.loads((edited / "fleet.json").read_text())
    doc["vehicles"][0]["system_id"] = 9
    (edited / "fleet.json").write_text(json.dumps(doc))
    assert "MAC" in _serve_error(capsys, "--fleet", edited / "fleet.json")
