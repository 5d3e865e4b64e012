"""MAVProxy (headless) loads a QGC WPL 110 file into the SITL over the mission protocol."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import mavproxy_path, stop

from protean_mav.sitl import SitlConfig, Vehicle

pytestmark = pytest.mark.slow

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t16\t0\t1.5\t0\t0\t47.3978\t8.5457\t5.0\t1
2\t0\t3\t178\t1\t3\t-1\t0\t0\t0\t0\t1
3\t0\t3\t16\t0\t1.5\t0\t0\t47.3979\t8.5458\t5.0\t1
4\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1
"""


def test_mavproxy_wp_load_headless(tmp_path):
    wpfile = tmp_path / "patrol.waypoints"
    wpfile.write_text(WPL)
    rows = [ln.split("\t") for ln in WPL.splitlines()[1:]]
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=1)) as v:
        # --target-system: without it MAVProxy loads the file for system 0 and then, once
        # it has seen the vehicle, answers the vehicle's requests from an empty list.
        cmd = [sys.executable, mavproxy_path(), f"--master=udpout:127.0.0.1:{v.port}",
               "--target-system=1", "--target-component=1", "--daemon", "--non-interactive",
               f"--cmd=wp load {wpfile}"]
        with open(tmp_path / "mavproxy.out", "w") as out:
            proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=out, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL)
            try:
                ok = v.wait_for(lambda s: len(s.mission.plans[0]) == 5, 60.0)
            finally:
                stop(proc)
        log = (tmp_path / "mavproxy.out").read_text(errors="replace")
        assert ok, f"SITL holds {len(v.mission.plans[0])} items; MAVProxy said:\n{log[-2000:]}"
        assert "MISSION_ACK: TYPE_MISSION: ACCEPTED" in log
        stored = v.mission.plans[0]
    for r, got in zip(rows, stored, strict=True):
        assert (got.seq, got.frame, got.command) == (int(r[0]), int(r[2]), int(r[3]))
        assert got.param2 == pytest.approx(float(r[5]))
        # MAVProxy converts float degrees to degE7 itself: allow 1 unit (1 cm)
        assert abs(got.x - float(r[8]) * 1e7) <= 1 and abs(got.y - float(r[9]) * 1e7) <= 1
        assert got.z == pytest.approx(float(r[10]))
