"""`protean-mav watch` against the SITL flying a planned mission started by `upload --start`.

The real planner writes the mission and key, the uploader starts it on the SITL and records
start.json, and watch compares the SITL's GLOBAL_POSITION_INT with ally replay from the key
alone; the ghost vehicle's messages are received by an independent pymavlink listener.
"""

from __future__ import annotations

import json
import shutil
import threading

import pytest
from upload_helpers import REPO, Sitl, free_udp_port, run_cli, stderr_lines

from protean_mav.formats.qgc_plan import read_plan


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    out = tmp_path_factory.mktemp("campus")
    proc = run_cli("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


class GhostListener(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        from pymavlink import mavutil

        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}")
        self.msgs = []
        self.halt = threading.Event()

    def run(self):
        while not self.halt.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)

    def stop(self):
        self.halt.set()
        self.join(timeout=5)
        self.conn.close()


def test_watch_follows_started_mission_and_sends_ghost(planned, tmp_path):
    out = tmp_path / "campus"
    shutil.copytree(planned, out)
    _items, fence, (lon, lat, alt) = read_plan((out / "mission.plan").read_text())
    assert fence  # the campus example has a boundary and obstacles
    ghost = GhostListener()
    ghost.start()
    try:
        with Sitl("--home", f"{lat},{lon},{alt}") as sitl:
            up = run_cli("upload", str(out), "--connect", sitl.url, "--verify", "--start",
                         "--timeout", "30")
            assert up.returncode == 0, up.stderr
            assert f"and {len(fence)} fence items" in up.stdout  # verified on the vehicle
            proc = run_cli("watch", "--connect", sitl.url, "--key", str(out / "patrol.key"),
                           "--start-file", str(out), "--duration", "4", "--rate", "4",
                           "--ghost", f"udpout:127.0.0.1:{ghost.port}")
    finally:
        ghost.stop()
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(ln) for ln in proc.stdout.splitlines()]
    summary = rows.pop()["summary"]
    assert len(rows) >= 10 and summary["fixes"] >= 8
    with_fix = [r for r in rows if "error_m" in r]
    # The SITL flies the uploaded mission; ally replay from the key alone predicts it.
    assert max(r["error_m"] for r in with_fix) < 5.0, with_fix
    # beside the error in metres, the schedule error in seconds (issue 9); a vehicle within
    # 5 m of the prediction at ~1 m/s is within a few seconds of its timetable
    assert all(abs(r["behind_s"]) < 6.0 for r in with_fix), with_fix
    assert summary["max_abs_behind_s"] is not None
    assert all(r["t_s"] > 0 for r in rows)
    ghost_pos = [m for m in ghost.msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    ghost_hb = [m for m in ghost.msgs if m.get_type() == "HEARTBEAT"]
    assert ghost_hb and all(m.get_srcSystem() == 241 for m in ghost_hb)
    assert len(ghost_pos) >= 10
    predicted = {(round(r["predicted"]["lat"], 6), round(r["predicted"]["lon"], 6))
                 for r in rows}
    sent = {(round(m.lat / 1e7, 6), round(m.lon / 1e7, 6)) for m in ghost_pos}
    assert len(predicted & sent) >= len(ghost_pos) // 2


def test_watch_without_start_time_is_one_line(planned):
    proc = run_cli("watch", "--connect", "udpout:127.0.0.1:9", "--key",
                   str(planned / "patrol.key"), "--duration", "1")
    lines = stderr_lines(proc)
    assert proc.returncode != 0 and len(lines) == 1 and "start" in lines[0]
    assert "Traceback" not in proc.stderr


def test_watch_help_has_examples():
    proc = run_cli("watch", "--help")
    assert proc.returncode == 0 and "Examples:" in proc.stdout
