"""`protean-mav upload` through the project's SITL stand-in (ArduPilot flavour).

* 5 consecutive `upload --verify --via mission` runs (20 and more in
  `bench.bench_suite_soaks lossy-uploads`) over a link losing 20 % of datagrams
  each way (the same through MAVLink FTP: tests/test_upload_ftp.py), each run three lossy
  transfers of 51 items (the backup read, the upload, the verify read; ~35-70 re-sent
  in the upload alone),
  each mission bit-identical to the plan (checked by --verify, and independently by a
  pymavlink download of our own afterwards). Mission size is kept modest (50 items +
  home) so the runs stay within the suite's time budget; the FTP test uploads 200.
* `upload --start`: AUTO, arm, MISSION_START acknowledged, OUTDIR/start.json written.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime, timedelta

import pytest
from upload_helpers import (
    Sitl,
    consecutive_lossy_runs,
    run_cli,
    sample_items,
    stderr_lines,
    stored_mission,
)

from protean_mav.formats.qgc_plan import plan_json, read_plan

SITL_HOME = (8.545594, 47.397742, 488.0)  # protean-sitl's default home (lon, lat, alt)
N_ITEMS = 100
LOSSY_ITEMS = 50  # upload + verify at 20 % loss: about 3-6 s a run
#: consecutive lossy uploads: 5 in the suite (10 before 2026-12-17: 53 s of the suite's
#: time); the soak sets PROTEAN_MAV_LOSSY_RUNS (20, as for the FTP path)
MISSION_LOSSY_RUNS = int(os.environ.get("PROTEAN_MAV_LOSSY_RUNS", "5"))


def _plan(tmp_path, n=N_ITEMS, vehicle="rover"):
    out = tmp_path / "m"
    out.mkdir(exist_ok=True)
    text = plan_json(sample_items(n, copter=vehicle == "copter"), [], SITL_HOME, vehicle)
    (out / "mission.plan").write_text(text)
    return out, read_plan(text)[0]


@pytest.mark.slow
def test_consecutive_lossy_verified_uploads(tmp_path, capsys):
    outdir, items = _plan(tmp_path, n=LOSSY_ITEMS)
    stored = consecutive_lossy_runs(capsys, outdir, items, seed=11, via="mission",
                               said="path: mission protocol (--via mission)",
                               runs=MISSION_LOSSY_RUNS)
    assert (stored[0].x, stored[0].y) == (473977420, 85455940)


def test_start_records_acknowledged_time(tmp_path):
    outdir, _items = _plan(tmp_path, n=20)
    with Sitl("--speedup", "1") as sitl:
        before = datetime.now(UTC)
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--start",
                       "--timeout", "30")
        after = datetime.now(UTC)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((outdir / "start.json").read_text())
    started = datetime.fromisoformat(doc["start_utc"].replace("Z", "+00:00"))
    assert before - timedelta(seconds=1) <= started <= after
    assert doc["first_item"] == 1 and doc["vehicle"]["autopilot"] == "ArduPilot"
    assert doc["mission_items"] == 21
    assert "mission started at" in proc.stdout


def test_copter_mission_without_takeoff_is_not_started(tmp_path):
    outdir, _ = _plan(tmp_path, n=10, vehicle="rover")  # no NAV_TAKEOFF
    with Sitl("--vehicle", "copter") as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--start",
                       "--timeout", "20")
    lines = stderr_lines(proc)
    assert proc.returncode != 0 and len(lines) == 1 and "NAV_TAKEOFF" in lines[0]
    assert not (outdir / "start.json").exists()


def test_no_space_from_sitl_capacity(tmp_path):
    outdir, _ = _plan(tmp_path, n=40)
    with Sitl("--capacity", "25") as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--timeout", "20")
    lines = stderr_lines(proc)
    assert proc.returncode != 0 and len(lines) == 1 and "Traceback" not in proc.stderr
    # 41 items (home + 40) against a capacity of 25, learnt by asking the vehicle
    assert "no room for 41 items" in lines[0] and "at most 25" in lines[0], lines[0]


def test_mavsdk_backend_verify_and_start_on_ardupilot_flavour(tmp_path):
    outdir, items = _plan(tmp_path, n=30)
    with Sitl() as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--backend", "mavsdk",
                       "--verify", "--start", "--timeout", "30")
        assert proc.returncode == 0, proc.stderr
        stored = stored_mission(sitl.url)
    assert "found ArduPilot rover" in proc.stdout and "home goes in item 0" in proc.stdout
    assert [s.key()[1:] for s in stored[1:]] == [i.key()[1:] for i in items]
    assert json.loads((outdir / "start.json").read_text())["first_item"] == 1


def test_copter_mission_with_takeoff_starts(tmp_path):
    outdir, _items = _plan(tmp_path, n=15, vehicle="copter")  # item 0 is NAV_TAKEOFF
    with Sitl("--vehicle", "copter") as sitl:
        proc = run_cli("upload", str(outdir), "--connect", sitl.url, "--verify", "--start",
                       "--timeout", "30")
    assert proc.returncode == 0, proc.stderr
    assert "found ArduPilot copter" in proc.stdout and "mission started at" in proc.stdout
    assert json.loads((outdir / "start.json").read_text())["vehicle"]["type"] == "copter"


def test_upload_listening_udpin_while_vehicle_sends(tmp_path):
    """The vehicle (or a router) sends to us: `--connect udpin:HOST:PORT`."""
    import subprocess
    import sys

    from upload_helpers import REPO, free_udp_port

    outdir, items = _plan(tmp_path, n=25)
    port = free_udp_port()
    sitl = subprocess.Popen([sys.executable, "-m", "protean_mav.sitl", "--connect",
                             f"udpout:127.0.0.1:{port}"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc = run_cli("upload", str(outdir), "--connect", f"udpin:127.0.0.1:{port}",
                       "--verify", "--timeout", "30")
    finally:
        sitl.terminate()
        sitl.wait(timeout=10)
    assert proc.returncode == 0, proc.stderr
    assert f"exactly the planned {len(items) + 1} items" in proc.stdout
