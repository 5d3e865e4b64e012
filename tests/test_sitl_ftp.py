"""protean-sitl's MAVLink FTP service: ArduPilot's three virtual files and nothing else.

In-process vehicles on ephemeral ports; our FtpLink (the client `upload` uses) and a raw
pymavlink ground station for the requests no well-behaved client sends.
"""

from __future__ import annotations

import os
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as ML
from sitl_helpers import download, gcs, recv, upload, wait_heartbeat, zigzag_mission

from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.ftp import mission_dat as mf
from protean_mav.mavlink.ftp import protocol as P
from protean_mav.mavlink.ftp.client import FtpError
from protean_mav.mavlink.ftp_transfer import FtpLink, advertises_ftp, read_plan, write_mission
from protean_mav.mavlink.link import open_link
from protean_mav.mission.item_builder import fence_items_e7
from protean_mav.sitl import SitlConfig, Vehicle


def _vehicle(**kw):
    return Vehicle(SitlConfig(**{"connect": "udpin:127.0.0.1:0", "speedup": 10, **kw}))


def _ftp(v):
    link = open_link(f"udpout:127.0.0.1:{v.port}")
    veh = find_autopilot(link, timeout_s=10)
    return link, veh, FtpLink(link, veh, deadline=time.monotonic() + 60)


def _round_trip(v, items):
    """Write ``items`` to ``v`` by FTP and read the mission back: (FtpLink, items read)."""
    link, _veh, ftp = _ftp(v)
    try:
        write_mission(ftp, items)
        return ftp, read_plan(ftp, 0)
    finally:
        link.close()


def _raw(m, payload: P.Payload, timeout_s=3.0) -> P.Payload:
    """One request from a raw pymavlink GCS, its answer."""
    m.mav.file_transfer_protocol_send(0, 1, 1, list(payload.pack()))
    msg = recv(m, "FILE_TRANSFER_PROTOCOL", timeout_s,
               lambda x: P.Payload.unpack(x.payload).seq == (payload.seq + 1) & 0xFFFF)
    assert msg is not None, f"no answer to {payload.describe()}"
    return P.Payload.unpack(msg.payload)


def test_capability_is_advertised_and_no_ftp_removes_it():
    for ftp in (True, False):
        with _vehicle(ftp=ftp) as v:
            link, veh, _ = _ftp(v)
            try:
                assert advertises_ftp(link, veh, deadline=time.monotonic() + 5) is ftp
            finally:
                link.close()


def test_ftp_write_leaves_the_vehicle_as_a_mission_protocol_upload_does():
    items = zigzag_mission(120, copter=False)
    with _vehicle() as by_protocol, _vehicle() as by_ftp:
        m = gcs(by_protocol.port)
        wait_heartbeat(m)
        assert upload(m, items) == ML.MAV_MISSION_ACCEPTED
        m.close()
        # the FTP vehicle held another mission, with its current item moved on
        m = gcs(by_ftp.port)
        wait_heartbeat(m)
        assert upload(m, zigzag_mission(30, copter=False)) == ML.MAV_MISSION_ACCEPTED
        by_ftp.mission.set_current(7)
        m.close()
        _ftp_link, back = _round_trip(by_ftp, items)
        a, b = by_protocol, by_ftp
        assert [it.key() for it in b.mission.plans[0]] == [it.key() for it in a.mission.plans[0]]
        assert [it.key() for it in back] == [it.key() for it in items]
        assert b.mission.plans[0] == a.mission.plans[0]  # current/autocontinue flags too
        assert b.mission.store.ids[0] == a.mission.store.ids[0]
        assert (b.state.mission_current, b.state.mission_state) == (a.state.mission_current, a.state.mission_state) \
            == (0, 2)
        assert b.stats()["mission_items"] == 120


def test_paths_outside_the_virtual_files_are_naks_and_touch_no_disk(tmp_path):
    victim = tmp_path / "created_by_ftp"
    with _vehicle() as v:
        m = gcs(v.port)
        wait_heartbeat(m)
        seq = 0
        for path in ("/etc/passwd", "@MISSION/../../etc/passwd", "mission.dat",
                     "@PARAM/param.pck", str(victim), "@MISSION"):
            r = _raw(m, P.request(seq, 1, P.OP_OPEN_FILE_RO, data=path.encode()))
            assert r.opcode == P.OP_NAK and r.nak_code == P.ERR_FILE_NOT_FOUND, path
            r = _raw(m, P.request(seq + 1, 1, P.OP_CREATE_FILE, data=path.encode()))
            assert r.opcode == P.OP_NAK and r.nak_code == P.ERR_FILE_NOT_FOUND, path
            seq += 2
        assert not victim.exists()
        r = _raw(m, P.request(seq, 1, P.OP_LIST_DIRECTORY, data=b"/"))
        assert r.opcode == P.OP_NAK
        r = _raw(m, P.request(seq + 1, 1, P.OP_REMOVE_FILE, data=b"@MISSION/mission.dat"))
        assert r.opcode == P.OP_NAK
        r = _raw(m, P.request(seq + 2, 1, P.OP_TRUNCATE_FILE, data=b"@MISSION/mission.dat"))
        assert r.opcode == P.OP_NAK and r.nak_code == P.ERR_FAIL  # as ArduPilot
        r = _raw(m, P.request(seq + 3, 1, P.OP_OPEN_FILE_RO, data=b"@MISSION/mission.dat",
                              size=3))
        assert r.nak_code == P.ERR_INVALID_DATA_SIZE
        r = _raw(m, P.request(seq + 4, 2, P.OP_READ_FILE, size=100))  # no open file
        assert r.nak_code == P.ERR_FILE_NOT_FOUND
        r = _raw(m, P.request(seq + 5, 3, P.OP_WRITE_FILE, data=b"xyz", offset=0))
        assert r.nak_code == P.ERR_FILE_NOT_FOUND
        m.close()
        assert v.stats()["error"] is None


@pytest.mark.parametrize("damage, why", [
    (lambda raw: b"\x1b\x67" + raw[2:], "foreign magic"),
    (lambda raw: raw[:-5], "truncated last item"),
    (lambda raw: raw[:10 + 38 * 3], "count says more items than written"),
    (lambda raw: raw[:10 + 38] + bytes(38) + raw[10 + 76:], "an all-zero item"),
])
def test_a_refused_file_is_a_nak_and_leaves_the_mission_untouched(damage, why):
    items = zigzag_mission(20, copter=False)
    with _vehicle() as v:
        m = gcs(v.port)
        wait_heartbeat(m)
        assert upload(m, items) == ML.MAV_MISSION_ACCEPTED
        m.close()
        before = list(v.mission.plans[0])
        link, _veh, ftp = _ftp(v)
        try:
            with pytest.raises(FtpError, match="when it was closed.*errno 22"):
                ftp.write(mf.PATHS[0], damage(mf.encode(zigzag_mission(8, copter=False))))
        finally:
            link.close()
        assert v.mission.plans[0] == before, why


def test_an_item_the_mission_protocol_refuses_is_refused_in_a_file_too():
    bad = zigzag_mission(5, copter=False)
    from dataclasses import replace

    bad[3] = replace(bad[3], frame=99)
    with _vehicle() as v:
        link, _veh, ftp = _ftp(v)
        try:
            with pytest.raises(Exception, match="when it was closed"):
                write_mission(ftp, bad)
            assert v.mission.plans[0] == []
        finally:
            link.close()


def test_fence_and_rally_files_read_back_and_refuse_writes():
    fence = fence_items_e7([(True, [(473950000, 85420000), (473950000, 85490000),
                                    (474000000, 85490000)])])
    with _vehicle() as v:
        m = gcs(v.port)
        wait_heartbeat(m)
        assert upload(m, fence, mission_type=1) == ML.MAV_MISSION_ACCEPTED
        m.close()
        link, _veh, ftp = _ftp(v)
        try:
            assert [f.key() for f in read_plan(ftp, 1)] == [f.key() for f in fence]
            assert read_plan(ftp, 2) == []
            with pytest.raises(FtpError, match="cannot create @FENCE/fence.dat over FTP: "
                                               "the file is write-protected"):
                ftp.write(mf.PATHS[1], mf.encode(fence, 1))
        finally:
            link.close()
        assert len(v.mission.plans[1]) == len(fence)


def test_ftp_obeys_the_link_faults():
    """Loss, duplicates, latency and the baud cap apply to FTP replies as to the rest."""
    items = zigzag_mission(200, copter=False)
    with _vehicle(loss=0.2, duplicate=0.1, latency_ms=20, baud=115200, seed=5) as v:
        link, _veh, ftp = _ftp(v)
        try:
            t0 = time.monotonic()
            write_mission(ftp, items)
            back = read_plan(ftp, 0)
            took = time.monotonic() - t0
        finally:
            link.close()
        st = v.stats()
        assert [it.key() for it in back] == [it.key() for it in items]
        assert st["tx_lost"] > 0 and st["rx_lost"] > 0
        assert ftp.client.retransmissions > 0
        # 7,610 bytes of file at a third of 11,520 B/s take at least two seconds
        assert took > 2.0


def test_vehicle_keeps_downloading_over_the_mission_protocol_after_ftp():
    items = zigzag_mission(40, copter=False)
    with _vehicle() as v:
        link, _veh, ftp = _ftp(v)
        try:
            write_mission(ftp, items)
        finally:
            link.close()
        m = gcs(v.port)
        wait_heartbeat(m)
        assert [it.key() for it in download(m)] == [it.key() for it in items]
        m.close()


def test_sitl_on_disk_nothing_is_served(tmp_path):
    """The virtual file system has no notion of the host's files: even the SITL's own
    source file, by absolute path, is FileNotFound."""
    import protean_mav.sitl.ftp as module

    with _vehicle() as v:
        m = gcs(v.port)
        wait_heartbeat(m)
        r = _raw(m, P.request(0, 4, P.OP_OPEN_FILE_RO, data=os.path.abspath(
            module.__file__).encode()))
        assert r.nak_code == P.ERR_FILE_NOT_FOUND
        m.close()


def test_a_file_larger_than_the_vehicle_holds_is_no_space():
    from protean_mav.mavlink.ftp_transfer import NoSpaceError

    with _vehicle(capacity=25) as v:
        link, _veh, ftp = _ftp(v)
        try:
            with pytest.raises(NoSpaceError, match="no room for 41 items.*errno 28"):
                write_mission(ftp, zigzag_mission(41, copter=False))
        finally:
            link.close()
        assert v.mission.plans[0] == []


def test_the_vehicle_queues_five_requests_and_our_upload_fits_the_queue():
    """ArduPilot's GCS_FTP queues 5 requests and drops the rest unanswered; eight that
    arrive together (one datagram) get five answers. Our upload and read-back over a fast
    loopback link, where nothing else spaces the requests, lose none to the queue (so
    need no re-send: a re-send there would be the round-trip timer's, e.g. the close's
    verdict taking longer than a loaded machine's 50 ms), and on a slow link with latency
    more than 5 writes are in flight, spaced by the answers, and none is lost either."""
    items = zigzag_mission(300, copter=False)  # 48 WriteFile blocks
    with _vehicle(latency_ms=20, baud=115200, speedup=1) as radio:
        link, _veh, ftp = _ftp(radio)
        try:
            write_mission(ftp, items)
        finally:
            link.close()
        assert ftp.client.most_in_flight > 5
        assert radio.ftp.counters["ftp_queue_drops"] == 0
        assert [it.key() for it in radio.mission.plans[0]] == [it.key() for it in items]
    with _vehicle() as v:
        m = gcs(v.port)
        wait_heartbeat(m)
        frames = b"".join(
            m.mav.file_transfer_protocol_encode(0, 1, 1, list(P.request(
                100 + 2 * i, 7, P.OP_NONE).pack())).pack(m.mav) for i in range(8))
        m.write(frames)
        answered = set()
        while (msg := recv(m, "FILE_TRANSFER_PROTOCOL", 1.0)) is not None:
            answered.add(P.Payload.unpack(msg.payload).seq - 1)
        assert answered == {100 + 2 * i for i in range(5)}  # the first five, in order
        assert v.ftp.counters["ftp_queue_drops"] == 3
        m.close()
        _ftp_link, back = _round_trip(v, items)
        assert [it.key() for it in back] == [it.key() for it in items]
        assert v.ftp.counters["ftp_queue_drops"] == 3  # none of ours
