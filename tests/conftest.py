"""Helpers shared by several test modules; pytest loads this file before them.

A test module never imports another test module (tests/test_architecture.py checks): what
two of them share lives here (``from conftest import ...``: tests/ is on sys.path, pytest's
default rootdir-relative import) or, for one topic, in its helper module (cli_helpers,
sitl_helpers, upload_helpers, web_helpers, tangentbug_helpers).
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from protean_mav.planning.key import load_key
from protean_mav.planning.key_binding import planned_from_key

#: The schedule cache (protean_mav.planning.schedule_cache) of this test run, for the
#: library and every CLI it starts: never the user's ~/.cache, fresh for each run.
SCHEDULE_CACHE = tempfile.mkdtemp(prefix="protean-mav-cache-")
os.environ["PROTEAN_MAV_CACHE_DIR"] = SCHEDULE_CACHE
atexit.register(shutil.rmtree, SCHEDULE_CACHE, True)

#: A fixed 256-bit keyed secret for the vectors (never a real patrol's).
KEYED_SECRET = bytes.fromhex("5f0e3b2a9c4d71e8a6b5c4d3e2f10987" "1a2b3c4d5e6f708192a3b4c5d6e7f801")


#: A version 1 key file (cat map, the paper's state, no mission): what earlier releases wrote.
V1_KEY = {"format": "protean-mav-key", "version": 1,
          "secret": {"x0": (0.4).hex(), "y0": (0.644).hex()}, "mission": None, "start_utc": None}


def pytest_collection_modifyitems(config, items):
    """The long tests (marked ``slow``: flights, lossy uploads, installs, mypy) first. Under
    ``--dist loadgroup`` (Makefile) xdist hands out the xdist groups largest first and then
    the other tests in this order, so a long test started last no longer sets the suite's
    end while the other workers idle. A stable sort: the order is otherwise pytest's."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(scope="session")
def quick_evaluation(tmp_path_factory):
    """`protean-mav evaluate --quick` run once per worker: (its folder, its stderr). The
    tests that read it (tests/test_evaluate.py, tests/test_wheel.py) share an xdist group,
    so the checkout's quick tables are computed once in the suite."""
    import cli_helpers

    out = tmp_path_factory.mktemp("evaluate_quick")
    proc = cli_helpers.run_cli("evaluate", "-o", out, "--quick", check=True)
    return out, proc.stderr


def yard_mission(vehicle: str = "rover", laps: int = 2) -> dict:
    """The issue's new-user patrol: a 60 x 40 m rectangle, t_max 200 s, alpha 2 m."""
    lon0, lat0, dlon, dlat = 8.5456, 47.3977, 60 / 75_300.0, 40 / 111_200.0
    ring = [[lon0, lat0], [lon0 + dlon, lat0], [lon0 + dlon, lat0 + dlat], [lon0, lat0 + dlat],
            [lon0, lat0]]
    props = {"role": "patrol", "name": "yard", "tmax_s": 200, "alpha_m": 2.0, "laps": laps,
             "vehicle": vehicle}
    return {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": props,
            "geometry": {"type": "LineString", "coordinates": ring}}]}


def plan_yard(tmp_path, vehicle="rover", laps=2, name="o", state="0.4,0.644"):
    """Plan the yard patrol with a key of cat-map state ``state`` (fixed, so every run flies
    the same zig-zag; None: a new random key). keygen and plan run in this process (the
    tests that use it are about the flight, not about the planning process): two Python
    start-ups less per mission, 1-3 s under the suite's load."""
    from cli_helpers import run_cli_here

    src = tmp_path / f"yard_{vehicle}.geojson"
    src.write_text(json.dumps(yard_mission(vehicle, laps)))
    out = tmp_path / name
    extra = []
    if state:
        out.mkdir()
        key = out / "patrol.key"  # where upload --keep-time looks for it
        assert run_cli_here("keygen", key, "--state", state).returncode == 0
        extra = ["--key", str(key)]
    proc = run_cli_here("plan", src, "-o", out, "--json", *extra)
    assert proc.returncode == 0, proc.stderr
    planned = planned_from_key(load_key(out / "patrol.key"))
    return out, planned


def wait_mission_end(url_port: int, last_seq: int, timeout_s: float) -> None:
    """A pymavlink GCS that waits for MISSION_ITEM_REACHED of the last item, or for
    MISSION_CURRENT saying the mission is complete (its mission_state; ArduPilot's
    GCS_MAVLink sends it too): at a high speed-up the mission can end before this ground
    station is heard, and MISSION_ITEM_REACHED is sent once."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil  # after MAVLINK20 is set (protean_mav.mavlink.link)

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{url_port}", source_system=250)
    try:
        deadline = time.monotonic() + timeout_s
        next_hb = 0.0
        while time.monotonic() < deadline:
            if time.monotonic() >= next_hb:
                conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # GCS heartbeat: "I am here"
                next_hb = time.monotonic() + 0.5
            m = conn.recv_match(type=["MISSION_ITEM_REACHED", "MISSION_CURRENT"],
                                blocking=True, timeout=0.5)
            if m is None:
                continue
            if m.get_type() == "MISSION_ITEM_REACHED" and m.seq >= last_seq:
                return
            if (m.get_type() == "MISSION_CURRENT"
                    and getattr(m, "mission_state", 0) == mavutil.mavlink.MISSION_STATE_COMPLETE):
                return
        raise AssertionError(f"mission did not reach item {last_seq} within {timeout_s} s")
    finally:
        conn.close()


def mavproxy_path() -> str:
    """mavproxy.py of this venv (or on PATH); the test is skipped without it."""
    exe = Path(sys.executable).with_name("mavproxy.py")
    if exe.exists():
        return str(exe)
    found = shutil.which("mavproxy.py")
    if not found:
        pytest.skip("mavproxy.py is not installed")
    return found


def stop(proc) -> None:
    """End a MAVProxy we started (terminate, then kill if it lingers)."""
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
