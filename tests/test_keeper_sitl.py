"""Issue 9 on protean-sitl, run as a user would: the acceptance radius reaches the vehicle,
replay is right out of the box, and keep-time holds a disturbed vehicle to the timetable.

Missions are the 60 x 40 m yard patrol of tests/test_timekeeper.py (t_max 200 s, alpha 2 m,
acceptance radius 0.5 m), flown at 40x. Figures are printed as JSON lines (pytest -s).
"""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest
from cli_helpers import run_cli_here
from conftest import plan_yard, wait_mission_end
from flight_judge import error, read_param
from upload_helpers import REPO, ScriptedVehicle, Sitl, free_udp_port, run_cli, stderr_lines

from protean_mav.formats.track_csv import read_sitl_track
from protean_mav.mission.frame import LocalFrame
from protean_mav.planning.key import load_key
from protean_mav.planning.key_binding import planned_from_key
from protean_mav.planning.planned import uploaded_items
from protean_mav.planning.replay import Replay

SPEEDUP = 40.0  # a flight with the time-keeper (a ground station on the wall clock)
#: A flight without it: protean-sitl steps fixed-dt physics on simulated time, and the track
#: and replay_error are on the vehicle's clock (aligned at the motion's start), so such a
#: flight is the same track at any speed-up; only the wall time it takes differs.
FREE_SPEEDUP = 200.0
pytestmark = pytest.mark.slow


def fly(tmp_path, out, planned, sitl_args=(), upload_args=(), track="track.csv",
        kept_speedup=SPEEDUP):
    """Upload --start on a fresh SITL and fly to the end; (track, upload's stdout)."""
    lon0, lat0 = planned.home_lonlat
    csv = tmp_path / track
    kept = "--keep-time" in upload_args
    speedup = kept_speedup if kept else FREE_SPEEDUP
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(speedup), "--track", str(csv),
              "--vehicle", planned.geo.params.vehicle, *sitl_args) as sitl:
        up = run_cli("upload", str(out), "--connect", sitl.url, "--start", "--timeout", "60",
                     *upload_args, timeout_s=90)
        assert up.returncode == 0, up.stderr
        if not kept:
            wait_mission_end(sitl.port, len(uploaded_items(planned)) - 1,
                              timeout_s=Replay(planned).duration_s / SPEEDUP * 3 + 20)
    return read_sitl_track(csv), up.stdout


def awg_misses(planned, flown, slack_m):
    """Waypoints the flown track never came within the acceptance radius (+ slack) of:
    [(index, closest distance m)]."""
    frame = LocalFrame(*planned.home_lonlat)
    x, y = frame.to_enu(flown.lon_deg, flown.lat_deg)
    wx, wy = frame.to_enu(planned.lonlat[:, 0], planned.lonlat[:, 1])
    d = np.hypot(x[None, :] - wx[:, None], y[None, :] - wy[:, None]).min(axis=1)
    limit = planned.geo.params.acceptance_radius_m + slack_m
    return [(int(k), float(d[k])) for k in np.flatnonzero(d > limit)]


# ---- 0. the acceptance radius reaches the vehicle -----------------------------------------


def test_radius_cut_without_set_params_set_by_default_and_restored(tmp_path):
    out, planned = plan_yard(tmp_path, laps=1)
    # 10 Hz track samples lie up to ~0.15 m apart at this speed
    flown, said = fly(tmp_path, out, planned, upload_args=("--no-set-params",), track="cut.csv")
    assert "warning: WP_RADIUS is 2" in said and "zig-zag will be cut" in said
    cut = awg_misses(planned, flown, 0.15)
    print(json.dumps({"no_set_params_waypoints_missed": len(cut), "of": len(planned.lonlat)}))
    assert len(cut) > len(planned.lonlat) // 4  # WP_RADIUS 2 m cuts the 1-2 m zig-zag

    lon0, lat0 = planned.home_lonlat
    csv = tmp_path / "set.csv"
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(FREE_SPEEDUP), "--track",
              str(csv)) as s:
        up = run_cli("upload", str(out), "--connect", s.url, "--start", "--timeout", "60")
        assert up.returncode == 0, up.stderr
        assert "WP_RADIUS set from 2 to 0.5 (0.5 m, confirmed)" in up.stdout
        assert read_param(s.port, "WP_RADIUS") == 0.5
        wait_mission_end(s.port, len(uploaded_items(planned)) - 1, timeout_s=30)
        assert (out / "params-restore.json").exists()
        back = run_cli("upload", str(out), "--connect", s.url, "--restore-params")
        assert back.returncode == 0, back.stderr
        assert "restored WP_RADIUS = 2 (confirmed)" in back.stdout
        assert read_param(s.port, "WP_RADIUS") == 2.0
        assert not (out / "params-restore.json").exists()
    flown = read_sitl_track(csv)
    assert awg_misses(planned, flown, 0.15) == []  # every zig-zag waypoint flown


# ---- 1. right by default ----------------------------------------------------------------


@pytest.mark.parametrize("vehicle", ["rover", "copter"])
def test_out_of_the_box_replay_matches_the_flight(tmp_path, vehicle):
    out, planned = plan_yard(tmp_path, vehicle, laps=1)
    flown, _ = fly(tmp_path, out, planned)
    err = error(planned, flown)
    print(json.dumps({f"out_of_the_box_{vehicle}": {"p95_m": err.p95_m, "median_m": err.median_m}}))
    assert err.p95_m <= 2 * planned.geo.params.acceptance_radius_m, str(err)


def test_out_of_the_box_bundled_campus_patrol_as_a_copter(tmp_path):
    """The bundled campus patrol (its rover flight is tests/test_e2e_flight.py) planned for
    a copter with nothing but --vehicle copter --laps 1."""
    out = tmp_path / "campus"
    proc = run_cli("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(out),
                   "--vehicle", "copter", "--laps", "1", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["timing"] == "kinematic"
    planned = planned_from_key(load_key(out / "patrol.key"))
    flown, _ = fly(tmp_path, out, planned)
    err = error(planned, flown)
    print(json.dumps({"out_of_the_box_campus_copter": {"p95_m": err.p95_m}}))
    assert err.p95_m <= 2 * planned.geo.params.acceptance_radius_m, str(err)


# ---- 3./4. disturbances and the time-keeper ---------------------------------------------


# The copter in wind at 20x, not 40x: the keeper steers by fixes it reads on the wall clock,
# so a host that starves it for 25 ms costs the vehicle 1 s of simulated control at 40x.
# At 40x its p95 was 0.64 m alone (3 runs) but 1.10 m in a loaded full suite (clean clone,
# 2026-12-18); the wind's gusts are what the law must catch in time, the rover's steady
# 0.9 speed factor is not.
@pytest.mark.parametrize("vehicle,disturbance,speedup", [
    ("rover", ("--speed-factor", "0.9"), SPEEDUP),
    ("copter", ("--wind", "4,270,1.5", "--seed", "1"), 20.0),
])
def test_keep_time_holds_a_disturbed_vehicle(tmp_path, vehicle, disturbance, speedup):
    out, planned = plan_yard(tmp_path, vehicle, laps=2)
    lap_s = Replay(planned).duration_s / 2
    flown, _ = fly(tmp_path, out, planned, sitl_args=disturbance, track="free.csv")
    without = error(planned, flown, from_s=lap_s)
    flown, said = fly(tmp_path, out, planned, sitl_args=disturbance,
                      upload_args=("--keep-time",), track="kept.csv", kept_speedup=speedup)
    summary = json.loads(said.strip().splitlines()[-1])["summary"]
    kept = error(planned, flown, from_s=lap_s)
    print(json.dumps({f"{vehicle} {' '.join(disturbance)}": {
        "p95_without_m": round(without.p95_m, 2), "p95_with_m": round(kept.p95_m, 2),
        "keeper": summary}}))
    radius = planned.geo.params.acceptance_radius_m
    assert summary["finished"] and summary["commands_acknowledged"] > 0
    assert without.p95_m > 2 * radius  # the disturbance matters
    assert kept.p95_m <= 2 * radius, str(kept)


def test_keep_time_on_its_own_after_upload_start(tmp_path):
    """keep-time as a separate process (a ground station joining a started mission): the
    clock comes from start.json (the start on the vehicle's clock); the vehicle is on time
    over the last of three laps. The new process takes seconds to start (imports, the
    re-plan from the key, the mission download): at 40x on a loaded 2-core machine that
    was most of the first lap (seen: joined 190 s into a 200 s lap, 8-14 s behind, on main
    as on this branch), and at 20x with two laps the catching up still ran into the second
    (p95 3.1 m over it in one full-suite run). At 20x, judged on lap 3."""
    out, planned = plan_yard(tmp_path, "rover", laps=3)
    lon0, lat0 = planned.home_lonlat
    csv = tmp_path / "own.csv"
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", "20", "--track", str(csv),
              "--speed-factor", "0.9") as sitl:
        up = run_cli("upload", str(out), "--connect", sitl.url, "--start")
        assert up.returncode == 0, up.stderr
        kt = run_cli("keep-time", "--connect", sitl.url, "--key", str(out / "patrol.key"),
                     "--start-file", str(out), timeout_s=120)
    assert kt.returncode == 0, kt.stderr
    summary = json.loads(kt.stdout.strip().splitlines()[-1])["summary"]
    kept = error(planned, read_sitl_track(csv), from_s=Replay(planned).duration_s * 2 / 3)
    print(json.dumps({"keep_time_alone": {"p95_lap3_m": kept.p95_m, "keeper": summary}}))
    assert summary["finished"] and summary["commands_acknowledged"] > 0
    assert kept.p95_m <= 2 * planned.geo.params.acceptance_radius_m, str(kept)


class DropProxy(threading.Thread):
    """A UDP relay between a ground station and protean-sitl that drops every datagram,
    both ways, during [start_s, start_s + length_s) of wall time after its first one."""

    def __init__(self, sitl_port: int, start_s: float, length_s: float):
        super().__init__(daemon=True)
        self.port = free_udp_port()
        self.gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs.bind(("127.0.0.1", self.port))
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.up.connect(("127.0.0.1", sitl_port))
        self.start_s, self.length_s = start_s, length_s
        self.t0 = None
        self.dropped = 0
        self.halt = threading.Event()
        self.peer = None

    def _dropping(self) -> bool:
        if self.t0 is None:
            self.t0 = time.monotonic()
        dt = time.monotonic() - self.t0
        return self.start_s <= dt < self.start_s + self.length_s

    def run(self):
        import select

        while not self.halt.is_set():
            ready, _, _ = select.select([self.gcs, self.up], [], [], 0.05)
            for s in ready:
                if s is self.gcs:
                    data, self.peer = s.recvfrom(65536)
                    if self._dropping():
                        self.dropped += 1
                    else:
                        self.up.send(data)
                else:
                    data = s.recv(65536)
                    if self.peer is None or self._dropping():
                        self.dropped += 1
                    else:
                        self.gcs.sendto(data, self.peer)

    def stop(self):
        self.halt.set()
        self.join(timeout=5)
        self.gcs.close()
        self.up.close()


def test_keep_time_survives_a_10_s_link_drop(tmp_path):
    """10 s of mission time without a packet either way, 60 s into the first lap; keep-time
    must carry on and have the vehicle on time over the second lap."""
    out, planned = plan_yard(tmp_path, "rover", laps=2)
    lap_s = Replay(planned).duration_s / 2
    lon0, lat0 = planned.home_lonlat
    csv = tmp_path / "drop.csv"
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(SPEEDUP), "--track", str(csv),
              "--speed-factor", "0.9") as sitl:
        proxy = DropProxy(sitl.port, start_s=1.0 + 60.0 / SPEEDUP, length_s=10.0 / SPEEDUP)
        proxy.start()
        try:
            up = run_cli("upload", str(out), "--connect", f"udpout:127.0.0.1:{proxy.port}",
                         "--start", "--keep-time", "--timeout", "60", timeout_s=90)
        finally:
            proxy.stop()
    assert up.returncode == 0, up.stderr
    summary = json.loads(up.stdout.strip().splitlines()[-1])["summary"]
    flown = read_sitl_track(csv)
    kept = error(planned, flown, from_s=lap_s)
    print(json.dumps({"link_drop": {"dropped": proxy.dropped, "p95_lap2_m": kept.p95_m,
                                    "keeper": summary}}))
    assert proxy.dropped > 0 and summary["link_losses"] >= 1 and summary["finished"]
    assert kept.p95_m <= 2 * planned.geo.params.acceptance_radius_m, str(kept)


# ---- bad input ----------------------------------------------------------------------------


def _one_line_error(proc, *words):
    lines = stderr_lines(proc)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert len(lines) == 1 and all(w in lines[0] for w in words), proc.stderr


def test_keep_time_refuses_a_key_for_another_mission(tmp_path):
    out, planned = plan_yard(tmp_path, laps=1)
    other, _ = plan_yard(tmp_path, laps=1, name="other", state=None)  # same patrol, another key
    lon0, lat0 = planned.home_lonlat
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(SPEEDUP)) as sitl:
        up = run_cli("upload", str(out), "--connect", sitl.url)
        assert up.returncode == 0, up.stderr
        proc = run_cli_here("keep-time", "--connect", sitl.url, "--key",
                            other / "patrol.key", "--start", "2026-12-13T10:00:00Z",
                            "--timeout", "10")
    _one_line_error(proc, "another mission")


def test_upload_keep_time_refuses_another_missions_key_before_connecting(tmp_path):
    out, _ = plan_yard(tmp_path, laps=1)
    other, _ = plan_yard(tmp_path, laps=1, name="other", state=None)
    proc = run_cli_here("upload", out, "--connect", f"udpout:127.0.0.1:{free_udp_port()}",
                        "--start", "--keep-time", "--key", other / "patrol.key")
    _one_line_error(proc, "another mission")
    proc = run_cli_here("upload", out, "--connect", "udpout:127.0.0.1:9", "--keep-time")
    _one_line_error(proc, "--keep-time needs --start")


def test_keep_time_without_a_heartbeat(tmp_path):
    out, _ = plan_yard(tmp_path, laps=1)
    proc = run_cli_here("keep-time", "--connect", f"udpout:127.0.0.1:{free_udp_port()}",
                        "--key", out / "patrol.key", "--start", "2026-12-13T10:00:00Z",
                        "--timeout", "1")
    _one_line_error(proc, "heartbeat")


def test_keep_time_with_a_vehicle_that_refuses_the_speed_command(tmp_path):
    out, planned = plan_yard(tmp_path, laps=1)
    # the vehicle holds the mission from the start (an upload to it waited 20 s for the
    # WP_RADIUS it never reports: ParamClient's rule for a vehicle that is heard)
    with ScriptedVehicle("deny_speed", autopilot=3, plans={0: uploaded_items(planned)}) as v:
        start = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - 30))
        proc = run_cli_here("keep-time", "--connect", v.url, "--key", out / "patrol.key",
                            "--start", start, "--timeout", "10", "--duration", "20")
    _one_line_error(proc, "DO_CHANGE_SPEED", "denied")


def test_keep_time_commands_nothing_while_the_vehicle_is_out_of_auto(tmp_path):
    """An ArduPilot rover in HOLD (an operator's pause) answers a speed command FAILED
    (Rover's ``Mode::set_desired_speed``) and drops any speed when AUTO is entered again
    (``wp_nav.init()``): the keeper sends none, so the refusing vehicle ends no run."""
    out, planned = plan_yard(tmp_path, laps=1)
    with ScriptedVehicle("deny_speed", autopilot=3, plans={0: uploaded_items(planned)},
                         custom_mode=4) as v:  # HOLD
        start = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(time.time() - 30))
        proc = run_cli_here("keep-time", "--connect", v.url, "--key", out / "patrol.key",
                            "--start", start, "--timeout", "10", "--duration", "3")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])["summary"]
    assert summary["fixes"] > 0 and summary["commands_acknowledged"] == 0


def test_help_carries_examples():
    proc = run_cli_here("keep-time", "--help")  # a help text: in this process
    assert "Examples:" in proc.stdout and "--keep-time" in proc.stdout
