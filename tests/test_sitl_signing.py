"""MAVLink 2 signing on the vehicle side: signed peers are served, others are rejected."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil
from sitl_helpers import command, download, gcs, recv, upload, zigzag_mission

from protean_mav.mavlink.signing import create_signing_key
from protean_mav.sitl import SitlConfig, Vehicle

ML = mavutil.mavlink


def _signed_gcs(port, key, sysid=255):
    m = gcs(port, sysid)
    m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _m, _id: False)
    return m


def _heartbeat(m, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m.mav.heartbeat_send(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
        if hb is not None:
            return hb
    return None


@pytest.fixture
def signed_vehicle(tmp_path):
    key = create_signing_key(tmp_path / "link.key")
    v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=10, signing_key=key))
    v.start()
    yield v, key
    v.stop()


def test_signed_ground_station_is_served(signed_vehicle):
    v, key = signed_vehicle
    m = _signed_gcs(v.port, key)
    hb = _heartbeat(m, 10.0)
    assert hb is not None
    assert hb._signed  # the vehicle signs what it sends
    assert m.mav.signing.goodsig_count > 0 and m.mav.signing.badsig_count == 0
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    items = zigzag_mission(20, copter=False)
    assert upload(m, items) == ML.MAV_MISSION_ACCEPTED
    assert [it.key() for it in download(m)] == [it.key() for it in items]
    assert v.stats()["signing_rejected"] == 0
    m.close()


def test_forged_future_timestamp_does_not_lock_out_the_real_gcs(signed_vehicle):
    v, key = signed_vehicle
    m = _signed_gcs(v.port, key)
    assert _heartbeat(m, 10.0) is not None
    # an attacker without the key claims the GCS's stream with a timestamp far ahead
    forger = _signed_gcs(v.port, bytes(32))
    forger.mav.srcComponent = m.mav.srcComponent
    forger.mav.signing.link_id = m.mav.signing.link_id
    forger.mav.signing.timestamp = m.mav.signing.timestamp + 10**9
    forger.mav.command_long_send(1, 1, ML.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert v.wait_for(lambda s: s.mav.signing.badsig_count > 0, 5.0)
    assert not v.state.armed
    assert command(m, ML.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ML.MAV_RESULT_ACCEPTED
    assert v.state.armed
    m.close()
    forger.close()


def test_unsigned_and_wrongly_signed_are_rejected(signed_vehicle):
    v, key = signed_vehicle
    plain = gcs(v.port, 250)
    assert _heartbeat(plain, 2.0) is None  # never answered: not accepted as a peer
    n1 = v.stats()["signing_rejected"]
    assert n1 > 0
    # a frame with an id nobody knows is parsed without any check: it must not make the
    # sender a peer either
    odd = bytes([0xFD, 1, 0, 0, 0, 250, 1, 0x10, 0x27, 0x01, 0x42, 0x00, 0x00])
    plain.port.sendto(odd, ("127.0.0.1", v.port))
    assert v.wait_for(lambda s: s.stats()["rx_unknown"] > 0, 5.0)
    assert plain.recv_match(blocking=True, timeout=1.0) is None
    wrong = _signed_gcs(v.port, bytes(32), 251)
    assert _heartbeat(wrong, 2.0) is None
    n2 = v.stats()["signing_rejected"]
    assert n2 > n1
    assert v.stats()["armed"] is False
    # commands from them are not executed
    plain.mav.command_long_send(1, 1, ML.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert v.wait_for(lambda s: s.stats()["signing_rejected"] > n2, 5.0)
    assert v.stats()["armed"] is False
    # RADIO_STATUS may come unsigned (from the radio itself): accepted, not rejected
    good = _signed_gcs(v.port, key)
    assert _heartbeat(good, 10.0) is not None
    before = v.mav.signing.unsigned_count
    plain.mav.radio_status_send(200, 180, 50, 10, 10, 0, 0)
    assert v.wait_for(lambda s: s.mav.signing.unsigned_count > before, 5.0)
    # the rejections are announced in a STATUSTEXT
    st = recv(good, "STATUSTEXT", 15.0, lambda t: "rejected" in t.text)
    assert st is not None
    for c in (plain, wrong, good):
        c.close()


def test_cli_refuses_a_world_readable_key(tmp_path):
    key = tmp_path / "k.key"
    create_signing_key(key)
    os.chmod(key, 0o644)
    r = subprocess.run([sys.executable, "-m", "protean_mav.sitl", "--connect", "udpin:127.0.0.1:0",
                        "--signing-key", str(key)], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "chmod 600" in r.stderr
    assert key.read_text().split()[-1] not in r.stderr + r.stdout  # the secret never shown
