"""`protean-mav patrol` against protean-sitl (issue 17): the campus patrol's endless key on a
rover that stores 60 items, one lap at 20x, judged from the SITL's own track.

The ring (58 slots, about 5 minutes of path) is refilled 1.6 times in the lap; the vehicle
must fly the key's timetable (replay error from the track's own timestamps: p95 <= 0.5 m;
a slot flown twice or skipped would put it tens of metres off), `patrol --resume`
on the same vehicle must find its place in the key's timetable and carry on, and another
key's `--resume` must be refused. The bad inputs (`--hours 0`, MAVSDK's MissionRawServer,
a vehicle too small) end `patrol` in one line with nothing written. The full 10 laps, the
kill and the loss runs are bench/bench_patrol_acceptance.py; the 8-hour soak
bench/bench_patrol_soak.py.
"""

from __future__ import annotations

import csv
import json
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from upload_helpers import REPO, MavsdkAutopilot, Sitl

from protean_mav.mission.frame import LocalFrame
from protean_mav.planning.key import load_key
from protean_mav.planning.replay import Replay

pytestmark = pytest.mark.xdist_group("patrol_sitl")

#: 20x, not 40x: at 40x on a 2-core machine at load 7-8 the law (run on at most 12 fixes a
#: wall second, every 3.3 s of the vehicle's time there) let the replay p95 reach 2.4 m;
#: at 20x 0.10 m (bench/bench_patrol_acceptance.py).
SPEEDUP = 20

#: The mission messages that change what a vehicle stores.
WRITES = ("MISSION_COUNT", "MISSION_WRITE_PARTIAL_LIST", "MISSION_ITEM_INT", "MISSION_ITEM",
          "MISSION_CLEAR_ALL")


def cli(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "protean_mav", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout_s)


def background(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "protean_mav", *args], cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def heard_all(sitl: Sitl) -> None:
    """Return once the SITL has read every datagram sent to it before this call: a new
    ground station is answered only after the SITL has read its heartbeat (udpin answers
    the peers it has heard), and its socket hands datagrams over in the order they came.
    A patrol that has just exited may have sent writes the SITL, behind on its physics
    at 20x under load, had not read yet: counted after another key's `--resume`, they
    looked like its own (MISSION_WRITE_PARTIAL_LIST 122 -> 126)."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(sitl.url, source_system=251)
    try:
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                 mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if m.recv_match(blocking=True, timeout=0.5) is not None:
                return
        raise AssertionError("protean-sitl answered no new ground station in 30 s")
    finally:
        m.close()


def writes_received(sitl: Sitl, stats) -> dict[str, int]:
    """The WRITES frames the SITL has received so far (its SIGUSR1 snapshot), once it has
    read all that was sent to it (``heard_all``)."""
    heard_all(sitl)
    before = stats.stat().st_mtime_ns if stats.exists() else None
    sitl.proc.send_signal(signal.SIGUSR1)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and (
            not stats.exists() or stats.stat().st_mtime_ns == before):
        time.sleep(0.02)
    rx = json.loads(stats.read_text()).get("rx_air", {})
    return {n: rx.get(n, [0, 0])[0] for n in WRITES}


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """One flight shared by the module: a lap on a ring the vehicle was asked the size of,
    `--resume`, then another key's `--resume`; the bad inputs that need a peer of their own
    (MAVSDK's MissionRawServer, a vehicle storing 10 items) run beside it."""
    out = tmp_path_factory.mktemp("patrol")
    other = tmp_path_factory.mktemp("other")
    plans = [background("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o",
                        str(d), "--endless") for d in (out, other)]  # side by side
    for p in plans:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, err
    track, stats = out / "track.csv", out / "stats.json"
    small_stats = other / "small-stats.json"
    ap, small = MavsdkAutopilot(), Sitl("--capacity", "10", "--stats-file", str(small_stats))
    sitl = Sitl("--capacity", "60", "--speedup", str(SPEEDUP), "--track", str(track),
                "--stats-file", str(stats))
    try:
        bad = {"mavsdk": background("patrol", str(out), "--connect", ap.url, "--laps", "1"),
               "small": background("patrol", str(out), "--connect", small.url, "--laps", "1"),
               "hours0": background("patrol", str(out), "--connect", sitl.url, "--hours", "0")}
        first = cli("patrol", str(out), "--connect", sitl.url, "--laps", "1")
        again = cli("patrol", str(out), "--connect", sitl.url, "--resume", "--hours",
                    str(720 / 3600))  # on to 720 s of mission time, from where it is
        # another patrol's folder: its key, and a start record (here this vehicle's own)
        shutil.copy(out / "start.json", other / "start.json")
        before = writes_received(sitl, stats)
        wrong = cli("patrol", str(other), "--connect", sitl.url, "--resume")
        after = writes_received(sitl, stats)
        refused = {k: subprocess.CompletedProcess(p.args, p.wait(timeout=120), *p.communicate())
                   for k, p in bad.items()}
        small_writes = writes_received(small, small_stats)
        mavsdk_missions = len(ap.missions)
    finally:
        sitl.close()
        small.close()
        ap.close()
        for p in bad.values():
            if p.poll() is None:
                p.kill()
    return {"out": out, "track": track, "first": first, "again": again,
            "hours0": refused["hours0"],
            "wrong": (wrong, before, after), "mavsdk": (refused["mavsdk"], mavsdk_missions),
            "small": (refused["small"], small_writes)}


def summary(proc) -> dict:
    return json.loads(proc.stdout.strip().splitlines()[-1])["summary"]


def test_one_lap_flies_the_keys_timetable(flown):
    out, track, first = flown["out"], flown["track"], flown["first"]
    assert first.returncode == 0, first.stderr
    s = summary(first)
    assert s["items_written"] > 58 and not s["exhausted"], s
    # none written again: the vehicle's ACK repeated into the next write ended it early,
    # until a partial write told the SITL the ground station had moved on
    assert s["write_failures"] == 0, s["write_failure_texts"]
    assert s["min_lead_s"] >= 30.0
    # asked of the vehicle: a late NO_SPACE once made this 60-item SITL "store at most 42"
    assert "the vehicle stores at most 60 mission items: ring of 58 slots" in first.stderr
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
    again = flown["again"]
    assert again.returncode == 0, again.stderr
    assert "resumed: the vehicle flies slot" in again.stderr
    assert "patrol started at" not in again.stderr  # no upload, no new start
    s = summary(again)
    assert s["items_written"] > 0 and not s["exhausted"] and s["min_lead_s"] >= 30.0, s
    assert s["write_failures"] == 0, s["write_failure_texts"]


def one_line(proc) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode != 0 and len(lines) == 1, proc.stderr
    return lines[0]


def test_bad_input_ends_patrol_in_one_line_and_writes_nothing(flown):
    assert "--hours must be more than 0" in one_line(flown["hours0"])
    wrong, before, after = flown["wrong"]
    # the item flown may be a route vertex, which every key of the mission shares: then the
    # ring's next items tell the keys apart ("item N is not the key's next item")
    assert "another mission" in one_line(wrong)
    assert after == before  # nothing written by the refused resume
    proc, missions = flown["mavsdk"]
    assert "does not accept a partial mission write" in one_line(proc)
    assert missions == 0
    proc, writes = flown["small"]
    assert "stores fewer than 11 mission items" in one_line(proc)
    # its own last item written again as it was (the probe), two MISSION_COUNTs it refused
    # (NO_SPACE): no count it accepted, which would have truncated an ArduPilot mission
    assert writes["MISSION_WRITE_PARTIAL_LIST"] == 1 and writes["MISSION_ITEM_INT"] == 1
    assert writes["MISSION_COUNT"] >= 2 and writes["MISSION_CLEAR_ALL"] == 0
