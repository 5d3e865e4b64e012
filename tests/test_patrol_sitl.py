"""`protean-mav patrol` against protean-sitl (issue 17): the campus patrol's endless key on a
rover that stores 60 items, one lap at 40x, judged from the SITL's own track.

The ring (58 slots, about 5 minutes of path) is refilled 1.6 times in the lap; the vehicle
must fly the key's timetable (replay error from the track's own timestamps: p95 <= 0.5 m;
a slot flown twice or skipped would put it tens of metres off), and `patrol --resume`
on the same vehicle must find its place in the key's timetable and carry on. The full
10 laps, the loss runs and the 8-hour soak are benchmarks (bench/bench_endless.py's
follow-up), not tests.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from upload_helpers import REPO, Sitl

from protean_mav.mission.frame import LocalFrame
from protean_mav.planning.key import load_key
from protean_mav.planning.replay import Replay

pytestmark = pytest.mark.xdist_group("patrol_sitl")

#: Writes that failed and were written again (the ring does: docs/patrol.md). None on a
#: quiet machine (6 patrol runs by hand); 1 and 2 seen when this ran beside the rest of the suite at
#: 40x, cause not yet established (their texts are in the summary). More means refills
#: are failing, not a stray exchange; the flown track is judged on its own below.
MAX_REWRITTEN = 2


def cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "protean_mav", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    out = tmp_path_factory.mktemp("patrol")
    proc = cli("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(out),
               "--endless")
    assert proc.returncode == 0, proc.stderr
    track = out / "track.csv"
    sitl = Sitl("--capacity", "60", "--speedup", "40", "--track", str(track))
    try:
        first = cli("patrol", str(out), "--connect", sitl.url, "--laps", "1", "--slots", "58")
        again = cli("patrol", str(out), "--connect", sitl.url, "--resume", "--hours",
                    str(900 / 3600))  # on to 900 s of mission time, from where it is
    finally:
        sitl.close()
    return out, track, first, again


def summary(proc) -> dict:
    return json.loads(proc.stdout.strip().splitlines()[-1])["summary"]


def test_one_lap_flies_the_keys_timetable(flown):
    out, track, first, _ = flown
    assert first.returncode == 0, first.stderr
    s = summary(first)
    assert s["items_written"] > 58 and not s["exhausted"], s
    assert s["write_failures"] <= MAX_REWRITTEN, s["write_failure_texts"]
    assert s["min_lead_s"] >= 30.0
    assert "ring of 58 slots" in first.stderr
    replay = Replay.from_key(load_key(out / "patrol.key"))
    rows = list(csv.DictReader(track.open()))
    t = np.array([float(r["time_s"]) for r in rows])
    lat = np.array([float(r["lat_deg"]) for r in rows])
    lon = np.array([float(r["lon_deg"]) for r in rows])
    t0 = json.loads((out / "start.json").read_text())["start_time_boot_ms"] / 1000.0
    sel = (t >= t0) & (t <= t0 + 500.0)
    frame = LocalFrame(*replay.patrol.home_lonlat)
    x, y = frame.to_enu(lon[sel], lat[sel])
    px, py = replay.patrol.enu_at(t[sel] - t0)
    err = np.hypot(x - px, y - py)
    assert sel.sum() > 4000 and float(np.percentile(err, 95)) <= 0.5, np.percentile(err, 95)


def test_resume_carries_on_without_a_new_upload(flown):
    _, _, _, again = flown
    assert again.returncode == 0, again.stderr
    assert "resumed: the vehicle flies slot" in again.stderr
    assert "patrol started at" not in again.stderr  # no upload, no new start
    s = summary(again)
    assert s["items_written"] > 0 and not s["exhausted"] and s["min_lead_s"] >= 30.0, s
    assert s["write_failures"] <= MAX_REWRITTEN, s["write_failure_texts"]
