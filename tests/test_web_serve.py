"""`protean-mav serve` against two protean-sitl vehicles flying missions started by
`upload --start`: the page in Debian's chromium (network blocked but for 127.0.0.1)
shows both vehicles' actual and predicted markers moving, /api/state agrees with the
SITLs' own track CSVs, and nothing the browser receives holds a key's secret. At speed-up
5 the page's error column stays under 1 m (issue 24: the timetable is read on each
vehicle's clock)."""

from __future__ import annotations

import json
import shutil
import socket
import time

import numpy as np
import pytest
from cli_helpers import run_cli_here
from upload_helpers import REPO, Sitl, run_cli
from web_helpers import Serve, browser_page, needs_chromium, one_line_error, secrets_of

from protean_mav.formats.qgc_plan import read_plan
from protean_mav.formats.track_csv import read_sitl_track

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = pytest.mark.xdist_group("web_serve")

TELEMETRY_PERIOD_S = 0.1  # protean-sitl's default --telemetry-hz 10
LOAD_JITTER_S = 1.0  # the server's reader behind the test's observer, loaded (see below)


@pytest.fixture(scope="module")
def planned_pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet")
    for name in ("alpha", "bravo"):  # in this process: the tests are about serve
        p = run_cli_here("plan", REPO / "missions" / "campus_patrol.geojson", "-o", d / name)
        assert p.returncode == 0, p.stderr
    return d


class VehicleStamps:
    """A ground station of its own on one SITL's stream: the newest GLOBAL_POSITION_INT
    ``time_boot_ms`` it has received (vehicle seconds), read without blocking."""

    def __init__(self, url: str):
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(url, source_system=252)
        self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # udpin answers the peers it has heard
        self.newest: float | None = None
        self.stamps: dict[tuple[int, int], float] = {}  # (lat, lon) in 1e-7 deg -> stamp
        end = time.monotonic() + 10.0
        while self.newest is None and time.monotonic() < end:
            m = self.conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
            if m is not None:
                self._add(m)

    def _add(self, m) -> None:
        t = m.time_boot_ms / 1000.0
        self.newest = max(self.newest or 0.0, t)
        self.stamps.setdefault((m.lat, m.lon), t)

    def newest_s(self) -> float | None:
        while (m := self.conn.recv_match(type="GLOBAL_POSITION_INT", blocking=False)):
            self._add(m)
        return self.newest

    def age_s(self, actual: dict, newest_s: float | None) -> float:
        """Vehicle seconds between ``newest_s`` and the fix ``actual`` (/api/state's); inf
        when this observer has not seen that fix."""
        t = self.stamps.get((round(actual["lat"] * 1e7), round(actual["lon"] * 1e7)))
        return float("inf") if t is None or newest_s is None else newest_s - t

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.conn.close()


def markers(page) -> dict:
    """{source name: {sysid: (x, y)}} of the live page's actual and predicted markers."""
    d = page.evaluate("""() => { const d = Bokeh.documents[0].get_model_by_name('vehicles')
        .data; return ['sysid', 'x', 'y', 'px', 'py'].map(k => Array.from(d[k])); }""")
    out = {"actual": {}, "predicted": {}}
    for s, x, y, px, py in zip(*d):
        if x is not None and x == x:  # NaN (no fix) comes as null or NaN
            out["actual"][int(s)] = (x, y)
        if px is not None and px == px:
            out["predicted"][int(s)] = (px, py)
    return out


@needs_chromium
@pytest.mark.slow
def test_serve_two_sitl_vehicles_live(planned_pair, tmp_path):
    alpha, bravo = tmp_path / "alpha", tmp_path / "bravo"
    shutil.copytree(planned_pair / "alpha", alpha)
    shutil.copytree(planned_pair / "bravo", bravo)
    _i, _f, (lon, lat, alt) = read_plan((alpha / "mission.plan").read_text())
    tracks = {1: tmp_path / "t1.csv", 2: tmp_path / "t2.csv"}
    samples = []  # (wall time of the request, /api/state document)
    with Sitl("--home", f"{lat},{lon},{alt}", "--sysid", "1", "--track", str(tracks[1])) as s1, \
            Sitl("--home", f"{lat},{lon},{alt}", "--sysid", "2", "--track",
                 str(tracks[2])) as s2:
        # both uploads at once, in this process (as tests/test_web_serve_fleet.py does):
        # the CLI's start-up is paid once, and the second vehicle does not wait for the first
        from concurrent.futures import ThreadPoolExecutor

        from protean_mav.cli import main

        with ThreadPoolExecutor(2) as pool:
            assert list(pool.map(lambda so: main([
                "upload", str(so[1]), "--connect", so[0].url, "--verify", "--start",
                "--timeout", "30"]), ((s1, alpha), (s2, bravo)))) == [0, 0]
        # keys matched by the system id in each start.json
        with Serve("--connect", s1.url, "--connect", s2.url, "--key", str(alpha),
                   "--key", str(bravo / "patrol.key")) as srv:
            assert srv.url.startswith("http://127.0.0.1:") and "loopback" in srv.banner
            html = srv.get("/")
            with browser_page() as P:
                page = P.page
                page.goto(srv.url)
                page.wait_for_function(
                    """() => { if (!window.Bokeh || Bokeh.documents.length == 0) return false;
                       const d = Bokeh.documents[0].get_model_by_name('vehicles').data;
                       return d.sysid.length == 2 && ['x', 'px'].every(k =>
                         Array.from(d[k]).every(v => Number.isFinite(v))); }""",
                    timeout=20000)
                first = markers(page)
                with VehicleStamps(s1.url) as m1, VehicleStamps(s2.url) as m2:
                    # The server, busy with the page it has just served, may be behind the
                    # streams for a moment (1.06 s of the vehicle's time once, at load 5):
                    # the samples begin once it has caught up (a server that never does
                    # fails here), and then it must stay caught up.
                    end = time.monotonic() + 15.0
                    while True:
                        before = (m1.newest_s(), m2.newest_s())
                        vs = json.loads(srv.get("/api/state"))["vehicles"]
                        if all(m.age_s(v["actual"], b) <= 2 * TELEMETRY_PERIOD_S
                               for m, v, b in zip((m1, m2), vs, before, strict=True)):
                            break
                        assert time.monotonic() < end, ("the server never caught up", vs)
                        time.sleep(0.1)
                    t_end = time.monotonic() + 3.0
                    while time.monotonic() < t_end:
                        # each vehicle's newest stamp this observer of its stream has,
                        # read just before the request went out
                        before = (m1.newest_s(), m2.newest_s())
                        doc = srv.get("/api/state")
                        samples.append((before, doc))
                        time.sleep(0.1)
                later = markers(page)
                page_html = page.content()
                frames = list(P.websocket_frames)
    assert P.console_errors == [] and P.blocked == []
    # Both vehicles, both markers, moved over 3 s (the campus rover flies ~1.1 m/s).
    for kind in ("actual", "predicted"):
        assert set(first[kind]) == set(later[kind]) == {1, 2}
        for s in (1, 2):
            (x0, y0), (x1, y1) = first[kind][s], later[kind][s]
            assert np.hypot(x1 - x0, y1 - y0) > 1.0, (kind, s, first, later)
    assert len(frames) > 20  # updates came over Bokeh's WebSocket, not by reloading
    # Nothing the browser received holds either key's secret.
    received = [html, page_html, *frames, *(d for _, d in samples)]
    for key in (alpha / "patrol.key", bravo / "patrol.key"):
        for secret in secrets_of(key):
            assert not any(secret in r for r in received), secret
    # /api/state: the exact shape, and each fix is a sample of that SITL's own track, at
    # most one telemetry period older than the newest fix of that vehicle an observer of
    # its stream (VehicleStamps) held when the request went out, as a rule (the median),
    # and never more than LOAD_JITTER_S behind: judged on the vehicle's own clock (the
    # track's time_s is its time_boot_ms), not on the wall clock, which a SITL starved on
    # a loaded 2-core machine fell behind by 0.7 s (the fixes it then sent were fresh, and
    # older than the wall clock said). LOAD_JITTER_S: the server's reader thread may take
    # that much longer than the observer to read the same datagram (0.6 s once at load 9,
    # two busy loops beside the suite's two workers). A server that answered from a stale
    # snapshot would be behind in every answer.
    states = [(b, json.loads(d)) for b, d in samples]  # b: the observer's stamps (s)
    assert len(states) >= 10
    for _b, st in states:
        assert set(st) == {"vehicles", "t_utc"}
        assert [v["sysid"] for v in st["vehicles"]] == [1, 2]
        for v in st["vehicles"]:
            assert set(v) == {"sysid", "actual", "predicted", "error_m", "schedule_s",
                              "current_item", "link_ok", "clock"}
            assert set(v["actual"]) == {"lat", "lon", "alt_m"}
            assert set(v["predicted"]) == {"lat", "lon"}
            assert v["link_ok"] is True and v["current_item"] >= 1
            assert v["error_m"] < 1.0 and abs(v["schedule_s"]) < 0.5
            assert v["clock"] in ("vehicle GPS time", "vehicle boot clock")
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    for s in (1, 2):
        tr = read_sitl_track(tracks[s])
        ages, misses = [], []
        for before, st in states:
            a = st["vehicles"][s - 1]["actual"]
            _, _, d = geod.inv(np.full(len(tr.t_s), a["lon"]), np.full(len(tr.t_s), a["lat"]),
                               tr.lon_deg, tr.lat_deg)
            k = int(np.argmin(d))
            misses.append(_off_track_m(tr, k, a["lon"], a["lat"]))
            assert abs(tr.alt_m[k] - a["alt_m"]) < 0.01
            assert before[s - 1] is not None, "the observer heard no fix of the vehicle"
            ages.append(before[s - 1] - tr.t_s[k])  # vehicle seconds the fix is behind
        # the fix is on the flown track (1e-7 deg rounding): a track row, or between two
        # when the position stream's phase differs from the track's (seen in a clean clone:
        # 0.045-0.050 m from the nearest row, one row's travel)
        assert max(misses) < 0.05, misses
        ages_s = np.array(ages)
        print(f"system {s}: {len(states)} states, fix misses the track by <= "
              f"{max(misses):.3f} m, behind the observer's newest by <= {ages_s.max():.3f} s "
              f"of the vehicle's time (median {np.median(ages_s):.3f} s)")
        # typically within a telemetry period; now and then (load 9: 0.6 s) as far behind
        # as the machine lets the server's reader fall behind the observer
        assert np.median(ages_s) <= 2 * TELEMETRY_PERIOD_S, ages_s.round(3).tolist()
        assert np.all(ages_s <= LOAD_JITTER_S), ages_s.round(3).tolist()


@needs_chromium
@pytest.mark.slow
def test_serve_page_error_column_at_speedup_5(planned_pair, tmp_path):
    """The issue's new-user run: a vehicle on its timetable in a SITL at 5x; the page's
    table (as the browser renders it) shows an error under 1 m and the vehicle's clock."""
    out = tmp_path / "alpha"
    shutil.copytree(planned_pair / "alpha", out)
    _i, _f, (lon, lat, alt) = read_plan((out / "mission.plan").read_text())
    with Sitl("--home", f"{lat},{lon},{alt}", "--speedup", "5") as sitl:
        up = run_cli("upload", str(out), "--connect", sitl.url, "--start", "--timeout", "30")
        assert up.returncode == 0, up.stderr
        with Serve("--connect", sitl.url, "--key", str(out)) as srv, browser_page() as P:
            P.page.goto(srv.url)
            P.page.wait_for_function(
                """() => { if (!window.Bokeh || Bokeh.documents.length == 0) return false;
                   const d = Bokeh.documents[0].get_model_by_name('vehicles').data;
                   return d.error.length == 1 && d.error[0] !== ''; }""", timeout=30000)
            rows = []
            for _ in range(10):  # the cells of the table's columns, as shown
                cells = P.page.locator(".slick-row .slick-cell")
                rows.append(cells.all_inner_texts())
                time.sleep(0.3)
    assert P.console_errors == [] and P.blocked == []
    # columns: system, link, error (m), behind schedule (s), mission item, clock, lat, lon
    errors = [float(r[2]) for r in rows if len(r) == 8 and r[2]]
    print(f"page at 5x: error column {errors}")
    assert len(errors) >= 8 and max(errors) < 1.0, rows
    assert all(abs(float(r[3])) < 0.5 for r in rows if len(r) == 8 and r[3]), rows
    assert {r[5] for r in rows if len(r) == 8} <= {"vehicle GPS time", "vehicle boot clock"}


def free_tcp_port_in_use():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    return s, s.getsockname()[1]


def test_serve_bad_input_is_one_line(planned_pair, tmp_path):
    key = str(planned_pair / "alpha")
    one_line_error(run_cli_here("serve", "--connect", "udpout:127.0.0.1:9", "--key",
                                str(tmp_path / "nope"), "--duration", "1"), "no such")
    holder, port = free_tcp_port_in_use()
    try:
        one_line_error(run_cli_here("serve", "--connect", "udpout:127.0.0.1:9", "--key", key,
                                    "--port", str(port), "--duration", "1"), "cannot listen",
                       str(port))
    finally:
        holder.close()
    # a folder whose patrol.key is the key of another mission than its mission.plan
    mixed = tmp_path / "mixed"
    shutil.copytree(planned_pair / "alpha", mixed)
    shutil.copy2(planned_pair / "bravo" / "patrol.key", mixed / "patrol.key")
    one_line_error(run_cli_here("serve", "--connect", "udpout:127.0.0.1:9", "--key", mixed,
                                "--duration", "1"), "another mission")
    # a key started on another vehicle than the one named
    started = tmp_path / "started"
    shutil.copytree(planned_pair / "alpha", started)
    (started / "start.json").write_text(json.dumps({
        "format": "protean-mav start", "version": 1, "start_utc": "2026-12-13T10:00:00Z",
        "vehicle": {"system_id": 7}}))
    one_line_error(run_cli_here("serve", "--connect", "udpout:127.0.0.1:9", "--key",
                                f"3={started}", "--duration", "1"), "system 7")
    one_line_error(run_cli_here("serve", "--connect", "bogus:1", "--key", key, "--duration",
                                "1"), "bogus")


def test_serve_says_it_binds_loopback_and_answers_api_without_vehicles(planned_pair):
    with Serve("--connect", "udpout:127.0.0.1:9", "--key", str(planned_pair / "alpha"),
               "--duration", "30") as srv:
        assert "127.0.0.1" in srv.banner and "loopback only" in srv.banner
        st = json.loads(srv.get("/api/state"))
    # no start time (never uploaded): a key-only vehicle with nothing known yet
    assert st["vehicles"] == [] or all(v["actual"] is None for v in st["vehicles"])
    assert st["t_utc"].endswith("Z")


def test_serve_help_has_examples():
    proc = run_cli_here("serve", "--help")  # a help text: in this process
    assert proc.returncode == 0 and "Examples:" in proc.stdout and "/api/state" in proc.stdout


def test_serve_with_signing_hears_only_a_vehicle_with_its_key(planned_pair, tmp_path):
    from protean_mav.mavlink.signing import create_signing_key

    good, bad = tmp_path / "good.key", tmp_path / "bad.key"
    create_signing_key(good)
    create_signing_key(bad)
    key = f"1={planned_pair / 'alpha'}"
    with Sitl("--signing-key", str(good)) as sitl:
        for sign, heard in ((good, True), (bad, False)):
            with Serve("--connect", sitl.url, "--key", key, "--signing-key", str(sign)) as srv:
                deadline = time.monotonic() + 10.0
                st = json.loads(srv.get("/api/state"))
                while time.monotonic() < deadline and not (
                        st["vehicles"][0]["link_ok"] and st["vehicles"][0]["actual"]):
                    time.sleep(0.2)
                    st = json.loads(srv.get("/api/state"))
                    if not heard and time.monotonic() > deadline - 7.0:
                        break  # 3 s of silence is enough to call it unheard
            v = st["vehicles"][0]
            assert (v["link_ok"] and v["actual"] is not None) is heard, (sign, v)


def _off_track_m(tr, k: int, lon: float, lat: float) -> float:
    """Metres from (lon, lat) to the track's polyline next to its row k (the segments
    k-1..k and k..k+1; local flat-earth metres, exact to well under a millimetre here)."""
    m_lat = 111_132.0
    m_lon = m_lat * np.cos(np.radians(lat))
    best = np.inf
    for i, j in ((k - 1, k), (k, k + 1)):
        if i < 0 or j >= len(tr.t_s):
            continue
        ax, ay = (tr.lon_deg[i] - lon) * m_lon, (tr.lat_deg[i] - lat) * m_lat
        bx, by = (tr.lon_deg[j] - lon) * m_lon, (tr.lat_deg[j] - lat) * m_lat
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        u = 0.0 if L2 == 0 else min(1.0, max(0.0, -(ax * dx + ay * dy) / L2))
        best = min(best, float(np.hypot(ax + u * dx, ay + u * dy)))
    return best
