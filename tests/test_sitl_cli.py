"""protean-sitl as a program: startup line, udpout, clean shutdown with the track file."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest
from pymavlink import mavutil
from sitl_helpers import command, gcs, recv, sitl_process, upload, wait_heartbeat, zigzag_mission

ML = mavutil.mavlink


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_cleanly_and_completes_track(tmp_path, sig):
    track = tmp_path / "out" / "track.csv"
    with sitl_process("--speedup", "30", "--track", str(track)) as (proc, port):
        m = gcs(port)
        wait_heartbeat(m)
        assert upload(m, zigzag_mission(30, copter=False)) == ML.MAV_MISSION_ACCEPTED
        assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
        assert command(m, ML.MAV_CMD_MISSION_START) == ML.MAV_RESULT_ACCEPTED
        assert recv(m, "MISSION_ITEM_REACHED", 20.0, lambda r: r.seq >= 5) is not None
        assert not track.exists()  # written atomically: only complete files appear
        proc.send_signal(sig)
        assert proc.wait(10) == 0
        out = proc.stdout.read()
        m.close()
    assert "stopped at t=" in out
    rows = track.read_text().splitlines()
    assert rows[0] == "time_s,lat_deg,lon_deg,alt_m,speed_mps,current_item"
    cols = [r.split(",") for r in rows[1:]]
    assert len(cols) > 20 and all(len(c) == 6 for c in cols)
    t = [float(c[0]) for c in cols]
    assert t == sorted(t)
    assert max(int(c[5]) for c in cols) >= 5
    assert list(track.parent.iterdir()) == [track]  # no temporary file left behind


def test_udpout_sends_to_a_listening_ground_station():
    g = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    port = g.port.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "protean_mav.sitl", "--connect",
                             f"udpout:127.0.0.1:{port}", "--vehicle", "copter"],
                            stdout=subprocess.PIPE, text=True)
    try:
        first = proc.stdout.readline()
        assert first.startswith(f"sending to 127.0.0.1:{port} from port ")
        hb = recv(g, "HEARTBEAT", 10.0)
        assert hb is not None and hb.type == ML.MAV_TYPE_QUADROTOR
        assert hb.custom_mode == 0  # copter STABILIZE
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()
        g.close()


def test_help_and_one_line_errors():
    r = subprocess.run([sys.executable, "-m", "protean_mav.sitl", "--help"], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 0 and "Examples:" in r.stdout and "--connect" in r.stdout
    for args, code, text in [
        (["--connect", "tcp:127.0.0.1:5760"], 3, "expected udpin"),
        (["--connect", "udpin:127.0.0.1:0", "--loss", "1.5"], 3, "--loss"),
        (["--connect", "udpin:127.0.0.1:0", "--home", "95,0,0"], 2, "--home"),
        (["--connect", "udpin:127.0.0.1:0", "--capacity", "0"], 2, "--capacity"),
    ]:
        r = subprocess.run([sys.executable, "-m", "protean_mav.sitl", *args], capture_output=True,
                           text=True, timeout=30)
        assert r.returncode == code, (args, r.stderr)
        assert r.stderr.count("\n") == 1 and text in r.stderr and "Traceback" not in r.stderr
