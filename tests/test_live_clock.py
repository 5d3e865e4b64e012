"""Issue 24, run as a user would: `watch` and `serve` against protean-sitl at speed-up 5,
0.5 and 1, the campus rover on its timetable (flying the uploaded mission, which ally
replay predicts), judged over 30 s of simulated flight at 5x and over 20 s of wall time at
1x and 0.5x (20 and 10 s of flight: a view on the ground station's clock would be 0.5 s of
mission time off after 1 s of wall time at 0.5x, so the window decides; the issue's 30 s at
every speed-up is `python -m bench.bench_suite_soaks live-clock`); then both views with the
ground station's clock an hour wrong (the views' clock seam), in-process.

The SITL's own track CSV is the independent record: every compared fix must be one of its
samples, and the key's prediction for a row's mission time must be where the track was at
that time of the vehicle's clock (start.json's start_time_boot_ms + t_s).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from pyproj import Geod
from upload_helpers import REPO, Sitl, plan_campus, run_cli
from web_helpers import Serve

from protean_mav.formats.qgc_plan import read_plan
from protean_mav.formats.track_csv import read_sitl_track
from protean_mav.mission.frame import LocalFrame
from protean_mav.planning.vehicle_clock import BOOT, GPS

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("live_clock")]

FLIGHT_S = 30.0  # simulated seconds of flight judged (the window)
#: At 1x and 0.5x the flight is cut to this many seconds of wall time (the soak: 60)
SLOW_WALL_S = float(os.environ.get("PROTEAN_MAV_LIVE_CLOCK_WALL_S", "20"))
ERROR_P95_M = 0.5
BEHIND_S = 0.5
GEOD = Geod(ellps="WGS84")
VEHICLE_CLOCK = {GPS, BOOT}


@pytest.fixture(scope="module")
def campus(tmp_path_factory):
    return plan_campus(tmp_path_factory.mktemp("campus") / "campus")


def started_sitl(campus, tmp_path, speedup: float):
    """A fresh copy of the plan, a SITL at ``speedup`` with a track CSV, and the mission
    started by `upload --start`. -> (Sitl, outdir, track path)."""
    out = tmp_path / "campus"
    shutil.copytree(campus, out)
    _items, _fence, (lon, lat, alt) = read_plan((out / "mission.plan").read_text())
    track = tmp_path / "track.csv"
    sitl = Sitl("--home", f"{lat},{lon},{alt}", "--speedup", f"{speedup:g}", "--track",
                str(track))
    up = run_cli("upload", str(out), "--connect", sitl.url, "--start", "--timeout", "60",
                 timeout_s=120)
    if up.returncode != 0:
        sitl.close()
        raise AssertionError(up.stderr)
    assert "(vehicle GPS time;" in up.stdout  # the start was taken on the vehicle's clock
    return sitl, out, track


def distance_m(lat1, lon1, lat2, lon2) -> float:
    return float(GEOD.inv(lon1, lat1, lon2, lat2)[2])


def check_against_track(samples, out, track_csv):
    """samples: [(t_s mission, predicted (lat, lon), actual (lat, lon))]. Each actual fix is
    a sample of the SITL's track; each prediction is where the track was at that mission
    time on the vehicle's clock. -> worst (fix miss, prediction miss) in metres."""
    tr = read_sitl_track(track_csv)
    boot0_s = json.loads((out / "start.json").read_text())["start_time_boot_ms"] / 1000.0
    frame = LocalFrame(float(tr.lon_deg[0]), float(tr.lat_deg[0]))
    x, y = frame.to_enu(tr.lon_deg, tr.lat_deg)
    a = np.column_stack([x[:-1], y[:-1]])
    d = np.column_stack([np.diff(x), np.diff(y)])
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    fix_miss = pred_miss = 0.0
    for t_s, (plat, plon), (alat, alon) in samples:
        # distance from the fix to the track's polyline (a fix can fall between samples)
        q = np.array(frame.to_enu(np.array([alon]), np.array([alat]))).ravel()
        u = np.clip(np.einsum("ij,ij->i", q - a, d) / dd, 0.0, 1.0)
        fix_miss = max(fix_miss, float(np.hypot(*(a + u[:, None] * d - q).T).min()))
        t = boot0_s + t_s
        tlat = float(np.interp(t, tr.t_s, tr.lat_deg))
        tlon = float(np.interp(t, tr.t_s, tr.lon_deg))
        pred_miss = max(pred_miss, distance_m(plat, plon, tlat, tlon))
    return fix_miss, pred_miss


def judge(name, errors, behinds, clocks):
    e, b = np.array(errors), np.array(behinds)
    p95 = float(np.percentile(e, 95))
    figures = {"n": len(e), "error_p95_m": round(p95, 3), "error_max_m": round(float(e.max()), 3),
               "behind_min_s": round(float(b.min()), 3), "behind_max_s": round(float(b.max()), 3)}
    print(json.dumps({name: figures}))
    assert set(clocks) <= VEHICLE_CLOCK, clocks
    assert p95 <= ERROR_P95_M, figures
    assert np.abs(b).max() <= BEHIND_S, figures
    return figures


def fly_watch_and_serve(campus, tmp_path, speedup: float) -> dict:
    """`watch` (a process) and `serve` against one SITL at ``speedup`` for FLIGHT_S of
    simulated flight (at most SLOW_WALL_S of wall time). -> {watch rows, watch's exit,
    serve's states, outdir, track}."""
    wall_s = min(FLIGHT_S / speedup, SLOW_WALL_S)
    sitl, out, track = started_sitl(campus, tmp_path, speedup)
    states = []
    try:
        with Serve("--connect", sitl.url, "--key", str(out)) as srv:
            watch = subprocess.Popen(
                [sys.executable, "-m", "protean_mav", "watch", "--connect", sitl.url, "--key",
                 str(out / "patrol.key"), "--start-file", str(out), "--duration", f"{wall_s:g}",
                 "--rate", "4"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True)
            while watch.poll() is None:
                states.append(json.loads(srv.get("/api/state"))["vehicles"][0])
                time.sleep(0.25)
            w_out, w_err = watch.communicate(timeout=30)
    finally:
        sitl.close()
    return dict(returncode=watch.returncode, out=w_out, err=w_err, states=states,
                outdir=out, track=track, wall_s=wall_s)


SPEEDUPS = (5.0, 0.5, 1.0)


@pytest.fixture(scope="module")
def flights(campus, tmp_path_factory):
    """The 5x, 0.5x and 1x flights flown side by side, each with its own SITL, serve and
    watch: the module waits once (SLOW_WALL_S, nearly all of it on the simulators' clocks;
    the 5x one's 6 s lie inside it), not three times. Each is judged on its own SITL's
    track."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(len(SPEEDUPS)) as pool:
        runs = {s: pool.submit(fly_watch_and_serve, campus, tmp_path_factory.mktemp(f"x{s:g}"),
                               s) for s in SPEEDUPS}
        return {s: f.result() for s, f in runs.items()}


@pytest.mark.parametrize("speedup", SPEEDUPS)
def test_watch_and_serve_on_the_vehicle_clock(flights, speedup):
    run = flights[speedup]
    wall_s, out, track, states = run["wall_s"], run["outdir"], run["track"], run["states"]
    assert run["returncode"] == 0, run["err"]
    rows = [json.loads(ln) for ln in run["out"].splitlines()]
    summary = rows.pop()["summary"]
    seen = [r for r in rows if "error_m" in r]
    assert summary["clock"] in VEHICLE_CLOCK and len(seen) >= 0.8 * 4 * wall_s
    judge(f"watch at {speedup:g}x", [r["error_m"] for r in seen],
          [r["behind_s"] for r in seen], {r["clock"] for r in seen})
    fresh = [s for s in states if s["error_m"] is not None]
    assert len(fresh) >= 0.8 * len(states) and len(states) >= 10
    judge(f"serve at {speedup:g}x", [s["error_m"] for s in fresh],
          [s["schedule_s"] for s in fresh], {s["clock"] for s in fresh})
    samples = [(r["t_s"], (r["predicted"]["lat"], r["predicted"]["lon"]),
                (r["actual"]["lat"], r["actual"]["lon"])) for r in seen]
    fix_miss, pred_miss = check_against_track(samples, out, track)
    print(json.dumps({f"track at {speedup:g}x": {"fix_miss_m": round(fix_miss, 3),
                                                  "prediction_miss_m": round(pred_miss, 3)}}))
    assert fix_miss < 0.03  # a fix lies on the SITL's own track (1e-7 degree rounding)
    assert pred_miss <= ERROR_P95_M  # the key's prediction is where the vehicle was then


def test_a_wrong_ground_station_clock_changes_nothing_but_is_said(campus, tmp_path):
    """Both views in-process, their clock an hour ahead of the machine's (the seam: the
    ``clock`` each takes, never the real clock), against a SITL at 5x."""
    import io

    from protean_mav.mavlink.autopilot import find_autopilot
    from protean_mav.mavlink.link import open_link
    from protean_mav.mavlink.watch import MissionWatch
    from protean_mav.planning.replay import replay_for_flight
    from protean_mav.web.fleet import Fleet, FleetReader
    from protean_mav.web.sources import load_mission

    speedup, wrong_s = 5.0, 3600.0
    def wrong_clock():
        return time.time() + wrong_s

    sitl, out, track = started_sitl(campus, tmp_path, speedup)
    notes, states = [], []
    try:
        m = load_mission(out)
        fleet = Fleet({m.system_id: m}, clock=wrong_clock)
        fleet.on_note = lambda sysid, line: notes.append((sysid, line))
        reader = FleetReader(fleet, [open_link(sitl.url)])
        reader.start()
        halt = threading.Event()

        def sample():
            while not halt.wait(0.1):
                states.append(fleet.state()["vehicles"][0])

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        link = open_link(sitl.url)
        try:
            vehicle = find_autopilot(link, timeout_s=10)
            stream, err = io.StringIO(), io.StringIO()
            watch = MissionWatch(link, vehicle, replay_for_flight(out / "patrol.key", None, out),
                                 stream=stream, err=err, tty=False, rate_hz=4, clock=wrong_clock)
            summary = watch.run(duration_s=FLIGHT_S / speedup)
        finally:
            link.close()
            halt.set()
            sampler.join(5)
            reader.stop()
    finally:
        sitl.close()
    # said once, in one line, by each view
    assert len(watch.notes) == 1 and err.getvalue().count("\n") == 1
    assert "ahead of the vehicle's GPS time" in watch.notes[0]
    assert len(notes) == 1 and "ahead of the vehicle's GPS time" in notes[0][1]
    skew = summary["ground_station_skew_s"]
    assert wrong_s - 120.0 < skew < wrong_s  # an hour, less the 5x simulator's head start
    rows = [json.loads(ln) for ln in stream.getvalue().splitlines()]
    seen = [r for r in rows if "error_m" in r]
    judge("watch, clock 1 h wrong", [r["error_m"] for r in seen],
          [r["behind_s"] for r in seen], {r["clock"] for r in seen})
    fresh = [s for s in states if s["error_m"] is not None]
    assert len(fresh) >= 10
    judge("serve, clock 1 h wrong", [s["error_m"] for s in fresh],
          [s["schedule_s"] for s in fresh], {s["clock"] for s in fresh})
    samples = [(r["t_s"], (r["predicted"]["lat"], r["predicted"]["lon"]),
                (r["actual"]["lat"], r["actual"]["lon"])) for r in seen]
    fix_miss, pred_miss = check_against_track(samples, out, track)
    assert fix_miss < 0.03 and pred_miss <= ERROR_P95_M, (fix_miss, pred_miss)
