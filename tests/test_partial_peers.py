"""Partial mission writes against the independent peers.

* MAVProxy writes into protean-sitl: ``wp update FILE N`` (mavproxy_wp /
  lib/mission_item_protocol.py ``update_waypoints``: MISSION_WRITE_PARTIAL_LIST(N, N), then
  it answers the vehicle's request for item N from FILE), and ``wp list`` reads the
  replaced item back as written, the other items untouched.
* MAVSDK's MissionRawServer (the autopilot role) has no partial write: our PartialWrite gets
  a distinguishable "unsupported" from it (a one-line PartialWriteUnsupported), after it took
  a whole upload on the same link.
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from conftest import mavproxy_path
from upload_helpers import mavsdk_autopilot, sample_items

from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.link import open_link
from protean_mav.mavlink.mission_client import MissionClient, PartialWriteUnsupported
from protean_mav.sitl import SitlConfig, Vehicle

pytestmark = pytest.mark.slow

WPL = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.0\t1
1\t0\t3\t16\t0\t0\t0\t0\t47.3978\t8.5457\t0.0\t1
2\t0\t3\t16\t0\t0\t0\t0\t47.3979\t8.5458\t0.0\t1
3\t0\t3\t16\t0\t0\t0\t0\t47.3980\t8.5459\t0.0\t1
4\t0\t3\t177\t1\t-1\t0\t0\t0\t0\t0\t1
"""
#: the same mission with item 2 moved (and a hold time): what ``wp update FILE 2`` sends
UPDATED_2 = "2\t0\t3\t16\t4\t0\t0\t0\t47.3985\t8.5465\t0.0\t1"


class Console:
    """MAVProxy with its interactive console on a pipe (commands one at a time, each
    after the vehicle shows the last one done), its output in a file."""

    def __init__(self, port: int, tmp_path):
        self.out_path = tmp_path / "mavproxy.out"
        self.out = open(self.out_path, "w")
        self.proc = subprocess.Popen(
            [sys.executable, mavproxy_path(), f"--master=udpout:127.0.0.1:{port}",
             "--target-system=1", "--target-component=1"],
            cwd=tmp_path, stdin=subprocess.PIPE, stdout=self.out, stderr=subprocess.STDOUT,
            text=True)

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def log(self) -> str:
        return self.out_path.read_text(errors="replace")

    def wait_log(self, text: str, count: int, timeout_s: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.log().count(text) >= count:
                return True
            time.sleep(0.05)  # polling a file another process writes: no event to wait on
        return False

    def close(self) -> None:
        # an interactive MAVProxy outlives "exit" and SIGTERM (conftest.stop waits 10 s for
        # it): everything it had to do is done and in the log, so end it at once
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.kill()
        self.proc.wait()
        self.out.close()


def test_mavproxy_wp_update_writes_one_item_in_place_and_wp_list_reads_it_back(tmp_path):
    full = tmp_path / "ring.waypoints"
    full.write_text(WPL)
    lines = WPL.splitlines()
    changed = tmp_path / "ring2.waypoints"
    changed.write_text("\n".join(lines[:3] + [UPDATED_2] + lines[4:]) + "\n")
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=1)) as v:
        con = Console(v.port, tmp_path)
        try:
            con.send(f"wp load {full}")
            assert v.wait_for(lambda s: len(s.mission.plans[0]) == 5, 30.0), con.log()[-2000:]
            before = list(v.mission.plans[0])
            plan_id = v.mission.store.ids[0]
            con.send("wp list")  # MAVProxy's wp update wants a list first
            assert con.wait_log("Saved 5 waypoints", 1), con.log()[-2000:]
            con.send(f"wp update {changed} 2")
            assert v.wait_for(lambda s: s.mission.store.ids[0] != plan_id, 30.0), \
                con.log()[-2000:]
            con.send("wp list")
            assert con.wait_log("Saved 5 waypoints", 2), con.log()[-2000:]
        finally:
            con.close()
        after = list(v.mission.plans[0])
        log = con.log()
    assert "MISSION_WRITE_PARTIAL_LIST" not in log  # (no error echo of it)
    assert [a.key() for i, a in enumerate(after) if i != 2] == \
        [b.key() for i, b in enumerate(before) if i != 2]
    got = after[2]
    assert (got.seq, got.command, got.param1) == (2, 16, 4.0)
    assert abs(got.x - 473985000) <= 1 and abs(got.y - 85465000) <= 1
    # what the second ``wp list`` printed for item 2: "16 3 47.3985000000 8.5465000000 0.0 p1=4.0"
    rows = [ln for ln in log.split("Saved 5 waypoints")[1].splitlines()
            if ln.startswith("16 3 ")]
    assert any(r.startswith("16 3 47.3985000000 8.5465000000") and "p1=4.0" in r
               for r in rows), rows


def test_mavsdk_mission_raw_server_has_no_partial_write():
    with mavsdk_autopilot() as ap:
        link = open_link(ap.url)
        try:
            veh = find_autopilot(link, timeout_s=10.0)
            client = MissionClient(link, veh, deadline=time.monotonic() + 60, retries=3)
            items = sample_items(6)
            client.upload(items)  # MAVSDK takes a whole upload on this link
            assert len(ap.wait_missions(1)) == 1
            t0 = time.monotonic()
            with pytest.raises(PartialWriteUnsupported) as err:
                client.write_partial(items[2:3], 2)
            took = time.monotonic() - t0
        finally:
            link.close()
    text = str(err.value)
    assert "\n" not in text and "does not support partial mission writes" in text
    assert "heartbeat still came" in text  # it ignores the message (MAVSDK 4.x)
    assert len(ap.missions) == 1  # nothing more reached it
    assert took < 20.0
