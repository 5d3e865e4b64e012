"""pymavlink alone as the ground station: the mission, command and parameter protocols."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pymavlink import mavutil
from sitl_helpers import command, download, gcs, recv, upload, wait_heartbeat, zigzag_mission

from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_RALLY_POINT,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
)
from protean_mav.sitl import SitlConfig, Vehicle

ML = mavutil.mavlink


@pytest.fixture
def vehicle():
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=40, capacity=600)).start()
    m = gcs(v.port)
    wait_heartbeat(m)
    yield v, m
    m.close()
    v.stop()


@pytest.mark.slow
def test_pymavlink_upload_download_fly_500_items(vehicle):
    v, m = vehicle
    items = zigzag_mission(500, copter=False, spacing_m=2.0)
    assert upload(m, items) == ML.MAV_MISSION_ACCEPTED
    back = download(m)
    assert [it.key() for it in back] == [it.key() for it in items]
    reached = []
    currents = []

    def hook(_conn, msg):  # sees every message, also those other helpers wait past
        if msg.get_type() == "MISSION_ITEM_REACHED":
            reached.append(msg.seq)
        elif msg.get_type() == "MISSION_CURRENT":
            currents.append(msg.seq)

    m.message_hooks.append(hook)
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_MISSION_START, 0, 0) == ML.MAV_RESULT_ACCEPTED
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not reached or reached[-1] != 499):
        recv(m, "MISSION_ITEM_REACHED", 1.0)
    assert reached == list(range(1, 500))
    assert currents == sorted(currents)
    hb = recv(m, "HEARTBEAT", 5.0, lambda h: h.get_srcComponent() == 1)
    assert hb.custom_mode == 4  # rover switches to HOLD at the end of the mission
    mc = recv(m, "MISSION_CURRENT", 5.0)
    assert mc.seq == 499 and mc.total == 499 and mc.mission_state == ML.MISSION_STATE_COMPLETE


def test_telemetry_set_streams(vehicle):
    v, m = vehicle
    seen = set()
    deadline = time.monotonic() + 5
    want = {"HEARTBEAT", "SYS_STATUS", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
            "GPS_RAW_INT", "VFR_HUD", "HOME_POSITION", "EXTENDED_SYS_STATE", "MISSION_CURRENT"}
    while time.monotonic() < deadline and not want <= seen:
        msg = m.recv_match(blocking=True, timeout=0.5)
        if msg is not None:
            seen.add(msg.get_type())
    assert want <= seen
    hb = recv(m, "HEARTBEAT", 3.0, lambda h: h.get_srcComponent() == 1)
    assert hb.autopilot == ML.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == ML.MAV_TYPE_GROUND_ROVER
    assert hb.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED == 0
    gp = recv(m, "GLOBAL_POSITION_INT", 3.0)
    assert abs(gp.lat - 473977420) <= 1 and abs(gp.lon - 85455940) <= 1 and gp.alt == 488000
    # timestamps are simulated time: at 40x they run 40 times faster than the wall clock
    a = recv(m, "ATTITUDE", 3.0)
    t0 = time.monotonic()
    b = a
    while time.monotonic() - t0 < 1.0:  # read continuously for one wall second
        b = recv(m, "ATTITUDE", 1.0) or b
    m_rate = (b.time_boot_ms - a.time_boot_ms) / 1000 / (time.monotonic() - t0)
    assert 20 < m_rate < 60
    av = None
    m.mav.command_long_send(1, 1, ML.MAV_CMD_REQUEST_MESSAGE, 0,
                            ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
    av = recv(m, "AUTOPILOT_VERSION", 3.0)
    caps = av.capabilities
    assert caps & ML.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert caps & ML.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert caps & ML.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    assert caps & ML.MAV_PROTOCOL_CAPABILITY_FTP  # the @MISSION files (sitl/ftp.py)
    # SET_MESSAGE_INTERVAL: switch ATTITUDE off
    assert command(m, ML.MAV_CMD_SET_MESSAGE_INTERVAL, ML.MAVLINK_MSG_ID_ATTITUDE,
                   -1) == ML.MAV_RESULT_ACCEPTED
    m.recv_match(type="ATTITUDE", blocking=True, timeout=0.3)  # drain one in flight
    assert recv(m, "ATTITUDE", 1.0) is None


def test_commands_and_modes(vehicle):
    v, m = vehicle
    assert command(m, 31999) == ML.MAV_RESULT_UNSUPPORTED  # no such command
    assert command(m, ML.MAV_CMD_MISSION_START) == ML.MAV_RESULT_DENIED  # no mission yet
    assert command(m, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 5) == ML.MAV_RESULT_UNSUPPORTED
    assert command(m, ML.MAV_CMD_DO_SET_MODE, 1, 77) == ML.MAV_RESULT_DENIED
    assert command(m, ML.MAV_CMD_DO_SET_MODE, 1, 15) == ML.MAV_RESULT_ACCEPTED  # GUIDED
    hb = recv(m, "HEARTBEAT", 3.0, lambda h: h.custom_mode == 15)
    assert hb is not None
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    hb = recv(m, "HEARTBEAT", 3.0, lambda h: h.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb is not None
    # Rover's GUIDED without a target (ModeGuided's Stop submode) refuses a speed
    assert command(m, ML.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1) == ML.MAV_RESULT_FAILED
    # guided goto 30 m north with DO_REPOSITION (COMMAND_INT, degE7)
    m.mav.command_int_send(1, 1, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                           ML.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0,
                           473977420 + 2698, 85455940, 0)
    ack = recv(m, "COMMAND_ACK", 3.0, lambda a: a.command == ML.MAV_CMD_DO_REPOSITION)
    assert ack.result == ML.MAV_RESULT_ACCEPTED
    assert command(m, ML.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1) == ML.MAV_RESULT_ACCEPTED
    lp = recv(m, "LOCAL_POSITION_NED", 20.0, lambda p: p.x > 28.0)
    assert lp is not None and abs(lp.y) < 1.0
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ML.MAV_RESULT_ACCEPTED


def test_parameters(vehicle):
    v, m = vehicle
    m.mav.param_request_list_send(1, 1)
    got = {}
    while True:
        p = recv(m, "PARAM_VALUE", 2.0)
        if p is None:
            break
        got[p.param_id] = p
        if len(got) == p.param_count:
            break
    assert "WP_RADIUS" in got and len(got) == got["WP_RADIUS"].param_count
    assert sorted(p.param_index for p in got.values()) == list(range(len(got)))
    m.mav.param_set_send(1, 1, b"WP_RADIUS", 3.5, 9)
    p = recv(m, "PARAM_VALUE", 3.0, lambda x: x.param_id == "WP_RADIUS")
    assert p.param_value == 3.5 and v.flight.acceptance_radius_m == 3.5
    m.mav.param_set_send(1, 1, b"WP_RADIUS", -1.0, 9)  # out of range: refused, value kept
    p = recv(m, "PARAM_VALUE", 3.0, lambda x: x.param_id == "WP_RADIUS")
    assert p.param_value == 3.5
    m.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
    p = recv(m, "PARAM_VALUE", 3.0, lambda x: x.param_id == "WP_SPEED")
    assert p.param_value == 5.0
    m.mav.param_request_read_send(1, 1, b"", 0)
    p = recv(m, "PARAM_VALUE", 3.0, lambda x: x.param_index == 0)
    assert p is not None


def _wp(seq, lat_e7=473977420, lon_e7=85455940, frame=MAV_FRAME_GLOBAL_INT, mt=0, cmd=16):
    return MissionItem(seq, frame, cmd, x=lat_e7, y=lon_e7, z=490.0, mission_type=mt)


def test_mission_protocol_errors_and_plans_apart(vehicle):
    v, m = vehicle
    mission = [_wp(i, lon_e7=85455940 + 100 * i) for i in range(5)]
    assert upload(m, mission) == ML.MAV_MISSION_ACCEPTED
    fence = [_wp(i, 473977420 + 1000 * (i % 2), 85455940 + 1000 * (i // 2), mt=1,
                 cmd=MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION) for i in range(4)]
    for i, f in enumerate(fence):
        fence[i] = MissionItem(f.seq, f.frame, f.command, param1=4.0, x=f.x, y=f.y, z=0.0,
                               mission_type=1)
    assert upload(m, fence, mission_type=1) == ML.MAV_MISSION_ACCEPTED
    rally = [_wp(0, mt=2, cmd=MAV_CMD_NAV_RALLY_POINT)]
    assert upload(m, rally, mission_type=2) == ML.MAV_MISSION_ACCEPTED
    assert [it.key() for it in download(m, 0)] == [it.key() for it in mission]
    assert [it.key() for it in download(m, 1)] == [it.key() for it in fence]
    assert [it.key() for it in download(m, 2)] == [it.key() for it in rally]

    # past --capacity: NO_SPACE, old plan kept
    m.mav.mission_count_send(1, 1, 601, 0)
    ack = recv(m, "MISSION_ACK", 3.0)
    assert ack.type == ML.MAV_MISSION_NO_SPACE
    # unsupported frame (LOCAL_NED) aborts the upload, old plan kept
    bad = [_wp(0), MissionItem(1, ML.MAV_FRAME_LOCAL_NED, MAV_CMD_NAV_WAYPOINT)]
    assert upload(m, bad) == ML.MAV_MISSION_UNSUPPORTED_FRAME
    # a waypoint command in the fence plan is refused
    assert upload(m, [_wp(0, mt=1)], mission_type=1) == ML.MAV_MISSION_UNSUPPORTED
    # out-of-sequence item: INVALID_SEQUENCE
    m.mav.mission_count_send(1, 1, 3, 0)
    req = recv(m, "MISSION_REQUEST_INT", 3.0)
    assert req.seq == 0
    it = _wp(2)
    m.mav.mission_item_int_send(1, 1, 2, it.frame, it.command, 0, 1, 0, 0, 0, 0, it.x, it.y,
                                it.z, 0)
    ack = recv(m, "MISSION_ACK", 3.0)
    assert ack.type == ML.MAV_MISSION_INVALID_SEQUENCE
    # the vehicle keeps re-requesting item 0 until the upload is answered or cancelled
    req = recv(m, "MISSION_REQUEST_INT", 3.0)
    assert req is not None and req.seq == 0
    m.mav.mission_ack_send(1, 1, ML.MAV_MISSION_OPERATION_CANCELLED, 0)
    assert [it.key() for it in v.mission.plans[0]] == [it.key() for it in mission]
    # download of a seq that does not exist
    m.mav.mission_request_int_send(1, 1, 99, 0)
    ack = recv(m, "MISSION_ACK", 3.0)
    assert ack.type == ML.MAV_MISSION_INVALID_SEQUENCE
    # legacy download: MISSION_REQUEST -> MISSION_ITEM with float degrees
    m.mav.mission_request_send(1, 1, 3, 0)
    li = recv(m, "MISSION_ITEM", 3.0)
    assert li.seq == 3 and abs(li.y - (85455940 + 300) / 1e7) < 1e-6  # float32 degrees
    # set current, both ways
    m.mav.mission_set_current_send(1, 1, 2)
    mc = recv(m, "MISSION_CURRENT", 3.0, lambda c: c.seq == 2)
    assert mc is not None
    assert command(m, ML.MAV_CMD_DO_SET_MISSION_CURRENT, 3) == ML.MAV_RESULT_ACCEPTED
    assert v.state.mission_current == 3
    assert command(m, ML.MAV_CMD_DO_SET_MISSION_CURRENT, 42) == ML.MAV_RESULT_DENIED
    # clear the fence only, then everything
    m.mav.mission_clear_all_send(1, 1, 1)
    assert recv(m, "MISSION_ACK", 3.0).type == ML.MAV_MISSION_ACCEPTED
    assert v.mission.plans[1] == [] and len(v.mission.plans[0]) == 5
    m.mav.mission_clear_all_send(1, 1, 255)
    assert recv(m, "MISSION_ACK", 3.0).type == ML.MAV_MISSION_ACCEPTED
    assert all(p == [] for p in v.mission.plans.values())


def test_legacy_mission_item_upload(vehicle):
    """A GCS answering with MISSION_ITEM (float degrees) is then asked with MISSION_REQUEST."""
    v, m = vehicle
    pts = [(47.3977420, 8.5455940), (47.3978, 8.5457), (47.3979, 8.5458)]
    m.mav.mission_count_send(1, 1, len(pts), 0)
    kinds = []
    while True:
        req = recv(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3.0)
        assert req is not None
        if req.get_type() == "MISSION_ACK":
            assert req.type == ML.MAV_MISSION_ACCEPTED
            break
        kinds.append(req.get_type())
        lat, lon = pts[req.seq]
        m.mav.mission_item_send(1, 1, req.seq, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 0, 1,
                                0, 0, 0, 0, lat, lon, 0.0, 0)
    assert kinds == ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST"]
    f32 = [tuple(deg_to_e7(float(np.float32(d))) for d in p) for p in pts]  # wire precision
    assert [(it.x, it.y) for it in v.mission.plans[0]] == f32


def test_ftp_is_answered_with_nak(vehicle):
    v, m = vehicle
    payload = [0] * 251
    payload[0], payload[3] = 7, 4  # seq 7, opcode OpenFileRO
    m.mav.file_transfer_protocol_send(0, 1, 1, payload)
    r = recv(m, "FILE_TRANSFER_PROTOCOL", 3.0)
    assert r is not None
    assert r.payload[3] == 129 and r.payload[5] == 4 and r.payload[0] == 8  # NAK of seq 7


def test_copter_guided_takeoff_rtl_lands_and_disarms():
    cfg = SitlConfig(connect="udpin:127.0.0.1:0", vehicle="copter", speedup=20)
    with Vehicle(cfg) as v:
        m = gcs(v.port)
        hb = wait_heartbeat(m)
        assert hb.type == ML.MAV_TYPE_QUADROTOR and hb.custom_mode == 0  # STABILIZE
        assert command(m, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8) == ML.MAV_RESULT_DENIED
        assert command(m, ML.MAV_CMD_DO_SET_MODE, 1, 4) == ML.MAV_RESULT_ACCEPTED  # GUIDED
        assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
        assert command(m, ML.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 8) == ML.MAV_RESULT_ACCEPTED
        gp = recv(m, "GLOBAL_POSITION_INT", 30.0, lambda p: p.relative_alt > 7500)
        assert gp is not None
        es = recv(m, "EXTENDED_SYS_STATE", 5.0)
        assert es.landed_state == ML.MAV_LANDED_STATE_IN_AIR
        # a flying copter refuses to disarm without the force code
        assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ML.MAV_RESULT_DENIED
        m.mav.command_int_send(1, 1, ML.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                               ML.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0,
                               473977420, 85455940 + 4000, 8.0)  # about 30 m east
        lp = recv(m, "LOCAL_POSITION_NED", 30.0, lambda p: p.y > 27.0)
        assert lp is not None
        assert command(m, ML.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ML.MAV_RESULT_ACCEPTED
        hb = recv(m, "HEARTBEAT", 60.0, lambda h: h.get_srcComponent() == 1 and not
                  h.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None and hb.custom_mode == 6  # disarmed after landing in RTL
        s = v.state.body.state
        assert s.z == 0.0 and abs(s.x) < 2.1 and abs(s.y) < 2.1
        m.close()


def test_sysid_and_targeting():
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", sysid=7, speedup=5)) as v:
        m = gcs(v.port)
        hb = wait_heartbeat(m)
        assert hb.get_srcSystem() == 7
        m.mav.command_long_send(1, 1, ML.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert recv(m, "COMMAND_ACK", 1.5) is None  # addressed to another system
        assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(7, 1)) \
            == ML.MAV_RESULT_ACCEPTED
        m.mav.param_request_read_send(7, 1, b"SYSID_THISMAV", -1)
        p = recv(m, "PARAM_VALUE", 3.0, lambda x: x.param_id == "SYSID_THISMAV")
        assert p.param_value == 7.0
        m.close()


def test_two_ground_stations_and_the_final_ack_repeat(vehicle):
    v, m = vehicle
    other = gcs(v.port, source_system=254)
    wait_heartbeat(other)  # both are answered
    hb = recv(m, "HEARTBEAT", 3.0, lambda h: h.get_srcComponent() == 1)
    assert hb is not None
    items = zigzag_mission(3, copter=False)
    # m starts an upload; the other station's upload meanwhile is refused
    m.mav.mission_count_send(1, 1, len(items), 0)
    assert recv(m, "MISSION_REQUEST_INT", 3.0, lambda r: r.target_system == 255).seq == 0
    other.mav.mission_count_send(1, 1, 1, 0)
    ack = recv(other, "MISSION_ACK", 3.0, lambda a: a.target_system == 254)
    assert ack.type == ML.MAV_MISSION_DENIED
    for it in items:
        if it.seq:
            assert recv(m, "MISSION_REQUEST_INT", 3.0,
                        lambda r, s=it.seq: r.target_system == 255 and r.seq == s)
        m.mav.mission_item_int_send(1, 1, it.seq, it.frame, it.command, it.current,
                                    it.autocontinue, it.param1, it.param2, it.param3,
                                    it.param4, it.x, it.y, it.z, 0)
    # the final ACK comes 1 + 3 times while this station says nothing more
    acks = 0
    while recv(m, "MISSION_ACK", 1.0, lambda a: a.target_system == 255) is not None:
        acks += 1
    assert acks == 4
    # ... and stops as soon as it moves on
    m.mav.mission_count_send(1, 1, len(items), 0)
    assert recv(m, "MISSION_REQUEST_INT", 3.0, lambda r: r.target_system == 255).seq == 0
    for it in items:
        if it.seq:
            assert recv(m, "MISSION_REQUEST_INT", 3.0,
                        lambda r, s=it.seq: r.target_system == 255 and r.seq == s)
        m.mav.mission_item_int_send(1, 1, it.seq, it.frame, it.command, it.current,
                                    it.autocontinue, it.param1, it.param2, it.param3,
                                    it.param4, it.x, it.y, it.z, 0)
    assert recv(m, "MISSION_ACK", 2.0, lambda a: a.target_system == 255) is not None
    m.mav.mission_request_list_send(1, 1, 0)
    assert recv(m, "MISSION_COUNT", 2.0).count == 3
    late = 0  # one repeat may have been on its way before the request reached the vehicle
    while recv(m, "MISSION_ACK", 1.0, lambda a: a.target_system == 255) is not None:
        late += 1
    assert late <= 1
    assert [it.key() for it in v.mission.plans[0]] == [it.key() for it in items]
    other.close()


def test_fence_vertex_counts_as_ardupilot_checks_them(vehicle):
    """ArduPilot keeps a polygon's vertex count in a uint8 and refuses a fence item whose
    param1 is outside 0..255 or not finite (MissionItemProtocol_Fence.cpp,
    convert_MISSION_ITEM_INT_to_AC_PolyFenceItem): the whole fence upload fails with
    INVALID_PARAM1 and the stored fence stays as it was."""
    v, m = vehicle

    def fence(param1, n=4):
        return [MissionItem(i, MAV_FRAME_GLOBAL_INT, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                            param1=param1, x=473977420 + 1000 * (i % 2),
                            y=85455940 + 1000 * (i // 2), z=0.0, mission_type=1)
                for i in range(n)]

    good = fence(4.0)
    assert upload(m, good, mission_type=1) == ML.MAV_MISSION_ACCEPTED
    for bad in (256.0, -1.0, float("nan"), float("inf")):
        assert upload(m, fence(bad), mission_type=1) == ML.MAV_MISSION_INVALID_PARAM1, bad
        assert [it.key() for it in download(m, 1)] == [it.key() for it in good]
    # the edge of the range is accepted (a 255-vertex count on a short polygon is the
    # fence's own business, not the protocol's)
    assert upload(m, fence(255.0), mission_type=1) == ML.MAV_MISSION_ACCEPTED
    # a circle's radius that is not finite is refused the same way
    circle = MissionItem(0, MAV_FRAME_GLOBAL_INT, ML.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                         param1=float("nan"), x=473977420, y=85455940, z=0.0, mission_type=1)
    assert upload(m, [circle], mission_type=1) == ML.MAV_MISSION_INVALID_PARAM1
    assert len(download(m, 1)) == 4


def test_mission_start_takes_no_first_or_last_item_as_ardupilot(vehicle):
    """ArduPilot Copter, Rover and Plane deny MAV_CMD_MISSION_START with a first or last
    item other than 0 ("first-item/last item not supported", GCS_MAVLink_*.cpp; NaN is
    not zero) and start from the current item: protean-sitl does the same, so a ground
    station that sends (1, N) fails here as it would on the vehicle."""
    v, m = vehicle
    assert upload(m, zigzag_mission(6, copter=False)) == ML.MAV_MISSION_ACCEPTED
    for first, last in ((1, 6), (0, 6), (1, 0), (float("nan"), 0)):
        assert command(m, ML.MAV_CMD_MISSION_START, first, last) == ML.MAV_RESULT_DENIED
    assert v.flight.mode != "AUTO"
    assert command(m, ML.MAV_CMD_MISSION_START, 0, 0) == ML.MAV_RESULT_ACCEPTED
    assert recv(m, "HEARTBEAT", 3.0, lambda h: h.custom_mode == 10) is not None  # AUTO
