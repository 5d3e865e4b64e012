"""ArduCopter 4.2-4.4 drops the DO_CHANGE_SPEED after NAV_TAKEOFF (docs/sitl.md, "Copter
versions"): protean-sitl --copter-version models it, and `upload` sets WPNAV_SPEED to the
first leg's planned speed on those versions (protean_mav/mavlink/takeoff_speed.py).

One copter yard plan, two short flights at 200x on a SITL as ArduCopter 4.4.4: with the
fix (the replay's p95 within 0.5 m, WPNAV_SPEED read back by an independent pymavlink
ground station, then restored; MAVProxy's `param fetch` read the same value on 2026-12-18
but cost 2.8 s of a quiet machine and 8 s of a loaded one, so it is not run here) and
without it (--no-set-params, the radius set by an independent ground station so that only
the speed differs: the copter flies WPNAV_SPEED's 10 m/s and the replay is metres off).
"""

from __future__ import annotations

import json
import socket
import sys
import time

import numpy as np
import pytest
from conftest import plan_yard, wait_mission_end
from flight_judge import error, read_param, set_param
from upload_helpers import ScriptedVehicle, run_cli

from protean_mav.formats.track_csv import read_sitl_track
from protean_mav.mavlink.autopilot import Vehicle, find_autopilot
from protean_mav.mavlink.firmware import FirmwareVersion, VersionWatch, loses_takeoff_speed
from protean_mav.mavlink.link import open_link
from protean_mav.mavlink.params import ParamClient
from protean_mav.mavlink.takeoff_speed import apply_takeoff_speed, first_leg_speed_mps
from protean_mav.mission.items import MissionItem
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
)
from protean_mav.planning.planned import uploaded_items
from protean_mav.sim.follower import MissionFollower, Mover
from protean_mav.sim.kinematics import COPTER, VehicleLimits
from protean_mav.sim.targets import Target
from protean_mav.sitl import SitlConfig, SitlVehicle

SPEEDUP = 200.0  # no ground station steers: the track is the same at any speed-up


def _copter(autopilot=3, vehicle_type=2) -> Vehicle:
    return Vehicle(system_id=1, component_id=1, autopilot=autopilot, vehicle_type=vehicle_type)


# ---- the rule, offline -------------------------------------------------------------------


def test_which_firmware_loses_the_speed_after_takeoff():
    v = FirmwareVersion.parse("4.4.4")
    assert FirmwareVersion.from_flight_sw_version(v.flight_sw_version) == v
    assert str(v) == "4.4.4" and str(FirmwareVersion.parse("4.2")) == "4.2.0"
    with pytest.raises(ValueError):
        FirmwareVersion.parse("4.x")
    copter = _copter()
    assert [loses_takeoff_speed(copter, FirmwareVersion.parse(t))
            for t in ("4.1.5", "4.2.0", "4.3.8", "4.4.4", "4.5.0", "4.6.2")] == \
        [False, True, True, True, False, False]
    assert loses_takeoff_speed(copter, None) is None  # unknown: warned, not guessed
    assert loses_takeoff_speed(_copter(vehicle_type=10), FirmwareVersion.parse("4.4")) is False
    assert loses_takeoff_speed(_copter(autopilot=12), FirmwareVersion.parse("4.4")) is False


def test_first_leg_speed_is_the_one_in_force_when_the_first_waypoint_after_takeoff_starts():
    def it(seq, cmd, p1=0.0, p2=0.0):
        return MissionItem(seq, 3, cmd, param1=p1, param2=p2)

    items = [it(0, MAV_CMD_NAV_WAYPOINT), it(1, MAV_CMD_NAV_TAKEOFF),
             it(2, MAV_CMD_DO_CHANGE_SPEED, 1.0, 2.5), it(3, MAV_CMD_DO_CHANGE_SPEED, 2.0, 9.0),
             it(4, MAV_CMD_NAV_WAYPOINT), it(5, MAV_CMD_DO_CHANGE_SPEED, 1.0, 4.0),
             it(6, MAV_CMD_NAV_WAYPOINT)]
    assert first_leg_speed_mps(items) == 2.5  # the climb rate (type 2) is not it
    assert first_leg_speed_mps([items[0], items[2], items[4]]) is None  # no take-off
    assert first_leg_speed_mps(items[:2] + items[4:]) is None  # no speed item before the leg


def test_unknown_version_warns_in_one_line_and_sets_nothing(tmp_path):
    """An ArduPilot copter that never answers AUTOPILOT_VERSION: the watch gives up (None)
    and the policy warns without touching a parameter (the client has no link to use)."""
    with ScriptedVehicle(autopilot=3, vehicle_type=2) as sv:
        link = open_link(sv.url)
        try:
            vehicle = find_autopilot(link, timeout_s=5)
            watch = VersionWatch(link)
            assert watch.read(vehicle, deadline=time.monotonic() + 5, timeout_s=0.3) is None
        finally:
            link.close()
    items = [MissionItem(0, 3, MAV_CMD_NAV_TAKEOFF),
             MissionItem(1, 3, MAV_CMD_DO_CHANGE_SPEED, param1=1.0, param2=3.0),
             MissionItem(2, 3, MAV_CMD_NAV_WAYPOINT)]
    lines = apply_takeoff_speed(ParamClient(None, vehicle, deadline=0.0), items, tmp_path,  # type: ignore[arg-type]
                                None)
    assert len(lines) == 1 and lines[0].startswith("warning: ")
    assert "did not answer AUTOPILOT_VERSION" in lines[0] and "3 m/s" in lines[0]
    assert not (tmp_path / "params-restore.json").exists()


def test_a_mavsdk_upload_builds_without_the_pymavlink_backend(monkeypatch):
    """`upload --backend mavsdk` (one vehicle, or each of a fleet): VehicleUpload imports
    neither PymavlinkBackend nor a version watch (the copter speed rule is not checked on
    that path: it says so). The module is blocked in sys.modules while it is built, so an
    import of it would raise; the vehicle's address is a socket of the test's own."""
    from protean_mav.cli.vehicle_upload import VehicleUpload

    monkeypatch.setitem(sys.modules, "protean_mav.mavlink.upload", None)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink:
        sink.bind(("127.0.0.1", 0))
        up = VehicleUpload(None, f"udpout:127.0.0.1:{sink.getsockname()[1]}", None,
                           baud=None, verify=False, signing_key=None, timeout_s=5.0,
                           backend="mavsdk", via="mission", no_set_params=False,
                           quiet_unsigned=True)
        try:
            assert up.versions is None and up.link_be.name == "mavsdk"
        finally:
            up.close()


@pytest.mark.parametrize("drops", [False, True])
def test_the_follower_as_44_flies_the_first_leg_at_wpnav_speed(drops):
    """Take-off, DO 2 m/s, WP A, DO 3 m/s, WP B with WPNAV_SPEED 8 m/s: as 4.5 the leg to A
    is flown at 2 m/s; as 4.4 at 8 m/s (the speed item lost), and the one between A and B
    holds on both."""
    t = [Target(0, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0), Target(1, MAV_CMD_NAV_TAKEOFF, z=5.0),
         Target(2, MAV_CMD_DO_CHANGE_SPEED, speed_mps=2.0),
         Target(3, MAV_CMD_NAV_WAYPOINT, 100.0, 0.0, 5.0),
         Target(4, MAV_CMD_DO_CHANGE_SPEED, speed_mps=3.0),
         Target(5, MAV_CMD_NAV_WAYPOINT, 200.0, 0.0, 5.0)]
    f = MissionFollower(t, Mover(VehicleLimits.default(COPTER)), acceptance_radius_m=1.0,
                        cruise_speed_mps=8.0, takeoff_drops_speed=drops)
    cruise = {}
    while not f.finished and f.t_s < 600:
        f.step(0.05)
        cruise.setdefault(f.current_seq, set()).add(f.cruise_mps)
    assert f.finished
    assert cruise[3] == ({8.0} if drops else {2.0})
    assert cruise[5] == {3.0}


# ---- on the SITL as ArduCopter 4.4.4 -------------------------------------------------------


@pytest.fixture(scope="module")
def yard(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("copter44")
    out, planned = plan_yard(tmp, "copter", laps=1)
    return tmp, out, planned


def _fly(tmp, out, planned, name, *upload_args, before=None, during=None, after=None,
         until_seq=None):
    """A fresh SITL (in-process) as 4.4.4, `upload --start`, flown to the end (or until
    item ``until_seq`` is current); (track, upload stdout, (what ``during(port)`` returned,
    what ``after(port)`` returned once it has flown))."""
    lon0, lat0 = planned.home_lonlat
    csv = tmp / f"{name}.csv"
    cfg = SitlConfig(connect="udpin:127.0.0.1:0", vehicle=COPTER, copter_version="4.4.4",
                     home=(lat0, lon0, 0.0), speedup=SPEEDUP, track_path=str(csv))
    with SitlVehicle(cfg) as v:
        if before is not None:
            before(v.port)
        up = run_cli("upload", str(out), "--connect", f"udpout:127.0.0.1:{v.port}", "--start",
                     "--timeout", "60", *upload_args, timeout_s=90)
        assert up.returncode == 0, up.stderr
        got = during(v.port) if during is not None else None
        if until_seq is None:
            wait_mission_end(v.port, len(uploaded_items(planned)) - 1, timeout_s=30)
        else:
            _wait_current(v.port, until_seq, timeout_s=30)
        then = after(v.port) if after is not None else None
    return read_sitl_track(csv), up.stdout, (got, then)


def test_upload_sets_wpnav_speed_on_44_the_flight_matches_the_replay_and_restore(yard):
    tmp, out, planned = yard
    speed = first_leg_speed_mps(uploaded_items(planned))
    assert speed is not None

    def judged(port):  # while it flies: an independent ground station reads it back
        return read_param(port, "WPNAV_SPEED")

    def restore(port):  # once it has flown: --restore-params (the copter hovers at the end)
        back = run_cli("upload", str(out), "--connect", f"udpout:127.0.0.1:{port}",
                       "--restore-params")
        assert back.returncode == 0, back.stderr
        return back.stdout, read_param(port, "WPNAV_SPEED")

    flown, said, (judged_cms, (restored, after)) = _fly(tmp, out, planned, "fixed",
                                                        during=judged, after=restore)
    err = error(planned, flown)
    print(json.dumps({"copter_44_fixed": {"p95_m": round(err.p95_m, 3),
                                          "flown_s": round(err.flown_s, 1),
                                          "predicted_s": round(err.predicted_s, 1)}}))
    assert err.p95_m <= 0.5, str(err)
    assert abs(err.flown_s - err.predicted_s) < 2.0
    assert f"WPNAV_SPEED set from 1000 to {np.float32(speed * 100):g} cm/s" in said, said
    assert "ArduCopter 4.4.4 drops the DO_CHANGE_SPEED after NAV_TAKEOFF" in said
    assert f"cost: RTL returns at {speed:g} m/s (RTL_SPEED 0: WPNAV_SPEED)" in said
    assert judged_cms == pytest.approx(speed * 100, abs=1e-3)
    assert "restored WPNAV_RADIUS = 200, WPNAV_SPEED = 1000 (confirmed)" in restored
    assert after == 1000.0 and not (out / "params-restore.json").exists()


def test_without_the_fix_the_44_copter_flies_wpnav_speed_and_the_replay_is_wrong(yard):
    tmp, out, planned = yard
    radius_cm = 100 * planned.geo.params.acceptance_radius_m

    def set_radius(port):  # an independent ground station: only the speed differs
        set_param(port, "WPNAV_RADIUS", radius_cm)

    speed = first_leg_speed_mps(uploaded_items(planned))
    # a third of the mission says enough (and the rest would cost a second of the suite)
    flown, said, _ = _fly(tmp, out, planned, "unfixed", "--no-set-params", before=set_radius,
                          until_seq=len(planned.lonlat) // 3)
    assert "warning: ArduCopter 4.4.4 drops the DO_CHANGE_SPEED after NAV_TAKEOFF" in said
    assert "it will fly at WPNAV_SPEED 10 m/s" in said
    err = error(planned, flown)
    top = float(np.max(flown.speed_mps))
    print(json.dumps({"copter_44_unfixed": {"p95_m": round(err.p95_m, 2), "top_mps": top,
                                            "flown_s": round(err.flown_s, 1),
                                            "predicted_s": round(err.predicted_s, 1)}}))
    assert top > 2.5 * speed  # toward WPNAV_SPEED (10 m/s) on the 1-2 m legs, not 1.4
    assert err.p95_m > 5.0


def _wait_current(port: int, seq: int, timeout_s: float) -> None:
    """A pymavlink ground station waits for MISSION_CURRENT (streamed) at ``seq`` or later."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=250)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            m = conn.recv_match(type="MISSION_CURRENT", blocking=True, timeout=0.5)
            if m is not None and m.seq >= seq:
                return
        raise AssertionError(f"item {seq} not current within {timeout_s} s")
    finally:
        conn.close()
