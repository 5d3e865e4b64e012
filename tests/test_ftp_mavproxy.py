"""MAVProxy is the independent FTP peer of protean-mav, both ways, through protean-sitl.

* `protean-mav upload` (MAVLink FTP) -> protean-sitl -> MAVProxy `wp ftp` downloads the
  @MISSION file (its own FTP client and its own decoder, mission_item_protocol.py) and
  prints and saves the same items.
* MAVProxy `wp ftpload FILE.waypoints` -> protean-sitl -> `protean-mav download` (FTP)
  returns that file's items.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import mavproxy_path, stop
from upload_helpers import run_cli, sample_items

from protean_mav.formats.qgc_plan import plan_json, read_plan
from protean_mav.formats.wpl import read_waypoints
from protean_mav.sitl import SitlConfig, Vehicle

pytestmark = pytest.mark.slow

SITL_HOME = (8.545594, 47.397742, 488.0)

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t16\t0\t1.5\t0\t0\t47.3978000\t8.5457000\t5.0\t1
2\t0\t3\t178\t1\t3\t-1\t0\t0\t0\t0\t1
3\t0\t3\t16\t0\t1.5\t0\t0\t47.3979123\t8.5458456\t5.5\t1
4\t0\t3\t16\t2\t0\t0\t0\t47.3980001\t8.5459999\t6.0\t1
5\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


def _run_mavproxy(v, tmp_path, command: str, until, timeout_s=60.0) -> str:
    cmd = [sys.executable, mavproxy_path(), f"--master=udpout:127.0.0.1:{v.port}",
           "--target-system=1", "--target-component=1", "--daemon", "--non-interactive",
           f"--cmd=module load ftp; {command}"]
    log_path = tmp_path / "mavproxy.out"
    with open(log_path, "w") as out:
        proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        try:
            ok = v.wait_for(lambda s: until(s, log_path.read_text(errors="replace")), timeout_s)
        finally:
            stop(proc)
    log = log_path.read_text(errors="replace")
    assert ok, f"MAVProxy did not finish '{command}':\n{log[-2000:]}"
    return log


def test_protean_ftp_upload_then_mavproxy_wp_ftp(tmp_path):
    outdir = tmp_path / "m"
    outdir.mkdir()
    text = plan_json(sample_items(60), [], SITL_HOME, "rover")
    (outdir / "mission.plan").write_text(text)
    planned, _fence, _home = read_plan(text)
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=1)) as v:
        proc = run_cli("upload", str(outdir), "--connect", f"udpout:127.0.0.1:{v.port}",
                       "--via", "ftp", "--verify", "--timeout", "60")
        assert proc.returncode == 0, proc.stderr
        assert "path: MAVLink FTP" in proc.stdout
        assert v.ftp.server.counters["requests"] > 0
        log = _run_mavproxy(v, tmp_path, "wp ftp",
                            lambda s, text: "Saved 61 waypoints" in text)
    # the items MAVProxy printed ("command frame lat lon alt p1=.. p2=.. ...")
    rows = [ln.split() for ln in log.splitlines()
            if ln[:1].isdigit() and " p1=" in ln and len(ln.split()) == 11]
    assert len(rows) == 61
    home, items = rows[0], rows[1:]
    assert float(home[2]) == pytest.approx(SITL_HOME[1], abs=1e-7)
    for r, it in zip(items, planned, strict=True):
        assert (int(r[0]), int(r[1])) == (it.command, it.frame)
        assert abs(float(r[2]) - it.x / 1e7) <= 1e-7 and abs(float(r[3]) - it.y / 1e7) <= 1e-7
        assert float(r[4]) == pytest.approx(it.z, abs=1e-4)
        assert float(r[6].split("=")[1]) == pytest.approx(it.param2, abs=0.05)
    # ... and the WPL file MAVProxy saved from that download has the plan's items (its
    # writer keeps 6 decimals of a degree: within 5 degE7 units)
    _home, saved = read_waypoints((tmp_path / "way.txt").read_text())
    assert len(saved) == len(planned)
    for s_, p in zip(saved, planned, strict=True):
        assert s_.key()[:8] == p.key()[:8] and s_.key()[10:] == p.key()[10:]
        assert abs(s_.x - p.x) <= 5 and abs(s_.y - p.y) <= 5


def test_mavproxy_wp_ftpload_then_protean_download(tmp_path):
    wpfile = tmp_path / "patrol.waypoints"
    wpfile.write_text(WPL)
    _home, want = read_waypoints(WPL)
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=1)) as v:
        log = _run_mavproxy(v, tmp_path, f"wp ftpload {wpfile}",
                            lambda s, text: len(s.mission.plans[0]) == 6)
        assert "Sent waypoint of length 6" in log
        out = tmp_path / "onboard.waypoints"
        proc = run_cli("download", "--connect", f"udpout:127.0.0.1:{v.port}", "-o", str(out),
                       "--via", "ftp", "--timeout", "60")
        assert proc.returncode == 0, proc.stderr
        assert "path: MAVLink FTP" in proc.stdout
    home, got = read_waypoints(out.read_text())
    assert (home.x, home.y) == (473977420, 85455940)
    # MAVProxy converts the file's float degrees to degE7 itself: within 1 unit (1 cm)
    assert len(got) == len(want) == 5
    for g, w in zip(got, want, strict=True):
        assert (g.command, g.frame, g.autocontinue) == (w.command, w.frame, w.autocontinue)
        assert abs(g.x - w.x) <= 1 and abs(g.y - w.y) <= 1
        assert g.key()[4:8] == w.key()[4:8] and g.key()[10] == w.key()[10]  # params, z
