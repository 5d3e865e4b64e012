"""MAVLink FTP client and server state machines, with a fake clock and scripted faults.

No sockets: ``Wire`` carries payloads between one FtpClient and one FtpServer with a
latency, and a fault script may drop, duplicate or rewrite any payload in either
direction. Every test names the fault it survives (or the error it must report).
"""

from __future__ import annotations

import random
import struct

import pytest
from ftp_wire import PEER, MemFs, QueuedWire, Wire

from protean_mav.mavlink.ftp import protocol as P
from protean_mav.mavlink.ftp.client import FtpClient
from protean_mav.mavlink.ftp.server import FsError, FtpServer


def _file(n, seed=1):
    return random.Random(seed).randbytes(n)


def _read(fs, path="@MISSION/mission.dat", fault=None, client=None, **kw):
    c = client or FtpClient(**kw)
    w = Wire(c, FtpServer(fs), fault=fault)
    w.run(c.read(path, 0.0))
    return c, w


def _write(fs, data, path="@MISSION/mission.dat", fault=None, **kw):
    c = FtpClient(**kw)
    w = Wire(c, FtpServer(fs), fault=fault)
    w.run(c.write(path, data, 0.0))
    return c, w


def _drop(direction, predicate, times=1):
    """Drop the first ``times`` payloads going ``direction`` that match ``predicate``."""
    left = [times]

    def fault(d, n, raw):
        if d == direction and left[0] > 0 and predicate(P.Payload.unpack(raw)):
            left[0] -= 1
            return []
        return [raw]
    return fault


# -- payload layout ------------------------------------------------------------------------

def test_payload_layout_matches_the_guide():
    p = P.Payload(0x1234, 7, P.OP_ACK, 3, P.OP_READ_FILE, 1, 0xA1B2C3D4, b"abc")
    raw = p.pack()
    assert len(raw) == 251
    assert raw[:12] == bytes([0x34, 0x12, 7, 128, 3, 5, 1, 0, 0xD4, 0xC3, 0xB2, 0xA1])
    assert raw[12:15] == b"abc" and raw[15:] == bytes(236)
    assert P.Payload.unpack(raw) == p


def test_payload_rejects_wrong_length_and_oversized_data_field():
    with pytest.raises(P.FtpFormatError):
        P.Payload.unpack(bytes(250))
    bad = bytearray(P.Payload(1, 0, P.OP_ACK).pack())
    bad[4] = 240
    with pytest.raises(P.FtpFormatError):
        P.Payload.unpack(bad)


# -- reads ---------------------------------------------------------------------------------

def test_read_clean_link_one_burst():
    data = _file(11_410)
    c, w = _read(MemFs({"@MISSION/mission.dat": data}))
    assert c.error is None and c.result == data
    ops = [p.opcode for d, p in w.log if d == "up"]
    assert ops == [P.OP_OPEN_FILE_RO, P.OP_BURST_READ_FILE, P.OP_TERMINATE_SESSION]
    assert c.retransmissions == 0


def test_read_file_of_exact_multiple_of_239_bytes_confirms_eof_with_readfile():
    data = _file(239 * 5)
    c, w = _read(MemFs({"f": data}), path="f")
    assert c.result == data
    ups = [p for d, p in w.log if d == "up"]
    assert ups[-2].opcode == P.OP_READ_FILE and ups[-2].offset == len(data)


def test_read_empty_file():
    c, _ = _read(MemFs({"f": b""}), path="f")
    assert c.error is None and c.result == b""


def test_read_lost_open_answer_the_burst_behind_it_says_the_file_opened():
    """BurstReadFile goes right behind OpenFileRO; when the open's answer is lost, the
    burst's data tells the file opened: nothing is asked again."""
    data = _file(3000)
    c, w = _read(MemFs({"f": data}), path="f",
                 fault=_drop("down", lambda p: p.req_opcode == P.OP_OPEN_FILE_RO))
    assert c.result == data and c.retransmissions == 0
    assert [p.opcode for d, p in w.log if d == "up"] == [
        P.OP_OPEN_FILE_RO, P.OP_BURST_READ_FILE, P.OP_TERMINATE_SESSION]


def test_probe_sends_its_close_behind_the_open_and_ends_at_the_open_answer():
    c = FtpClient()
    w = Wire(c, FtpServer(MemFs({"f": b"abc"})))
    w.run(c.probe("f", 0.0))
    assert c.error is None and c.result == 3
    assert [p.opcode for d, p in w.log if d == "up"] == [
        P.OP_OPEN_FILE_RO, P.OP_TERMINATE_SESSION]
    assert w.now == pytest.approx(0.04)  # one round trip
    w.run(c.probe("nope", w.now))
    assert c.error.nak == P.ERR_FILE_NOT_FOUND


def test_read_lost_open_request():
    data = _file(3000)
    c, _ = _read(MemFs({"f": data}), path="f",
                 fault=_drop("up", lambda p: p.opcode == P.OP_OPEN_FILE_RO))
    assert c.result == data


def test_read_lost_burst_packets_in_the_middle_are_filled_with_readfile():
    data = _file(239 * 20 + 17)
    c, w = _read(MemFs({"f": data}), path="f",
                 fault=_drop("down", lambda p: p.req_opcode == P.OP_BURST_READ_FILE
                             and p.offset in (239 * 3, 239 * 4, 239 * 11), times=3))
    assert c.result == data
    reads = [p.offset for d, p in w.log if d == "up" and p.opcode == P.OP_READ_FILE]
    assert {239 * 3, 239 * 4, 239 * 11} <= set(reads)


def test_read_gaps_are_refilled_together_not_one_round_trip_each():
    """Five packets of a burst lost: their ReadFile requests go out at the same moment
    (up to READ_WINDOW in flight), and a burst that brought data is not asked again."""
    data = _file(239 * 30 + 5)
    lost = {239 * k for k in (2, 7, 8, 15, 22)}
    sent: list[tuple[float, int]] = []
    drop = _drop("down", lambda p: p.req_opcode == P.OP_BURST_READ_FILE and p.offset in lost,
                 times=len(lost))

    def fault(d, n, raw):
        p = P.Payload.unpack(raw)
        if d == "up" and p.opcode == P.OP_READ_FILE:
            sent.append((w.now, p.offset))
        return drop(d, n, raw)
    c = FtpClient()
    w = Wire(c, FtpServer(MemFs({"f": data})), fault=fault)
    w.run(c.read("f", 0.0))
    assert c.result == data
    assert {o for _t, o in sent} == lost and len(sent) == len(lost)
    assert len({t for t, _o in sent}) == 1  # one round of requests, all in flight at once
    bursts = [p for d, p in w.log if d == "up" and p.opcode == P.OP_BURST_READ_FILE]
    assert len(bursts) == 1


def test_read_lost_last_burst_packet_and_eof_nak():
    data = _file(239 * 6 + 100)
    c, w = _read(MemFs({"f": data}), path="f",
                 fault=_drop("down", lambda p: p.req_opcode == P.OP_BURST_READ_FILE
                             and (p.offset >= 239 * 6 or p.opcode == P.OP_NAK), times=2))
    assert c.result == data
    # the stalled burst had brought data: the rest is asked by ReadFile, not a new burst
    assert sum(p.opcode == P.OP_BURST_READ_FILE for d, p in w.log if d == "up") == 1


def test_read_whole_burst_lost_is_asked_again():
    data = _file(2000)
    c, _ = _read(MemFs({"f": data}), path="f",
                 fault=_drop("down", lambda p: p.req_opcode == P.OP_BURST_READ_FILE, times=10))
    assert c.result == data and c.retransmissions >= 1


def test_read_survives_a_vehicle_silent_for_two_seconds_mid_burst():
    """The vehicle falls silent for 2 s in the middle of a burst (a loaded SITL, a radio
    fade): the stalled burst is asked again with a backed-off timeout, not every 50 ms
    until the 13 tries are spent in 0.65 s (CI: "FTP reading ... after 13 tries")."""
    data = _file(239 * 60)
    c = FtpClient()
    w = Wire(c, FtpServer(MemFs({"f": data})), latency_s=0.001)
    seen = [0]

    def fault(d, n, raw):
        if d == "down" and P.Payload.unpack(raw).req_opcode == P.OP_BURST_READ_FILE:
            seen[0] += 1
            if seen[0] == 20:
                fault.mute_until = w.now + 2.0
        return [] if w.now < fault.mute_until else [raw]
    fault.mute_until = -1.0
    w.fault = fault
    w.run(c.read("f", 0.0))
    assert c.error is None and c.result == data
    assert w.now > 2.0  # it really went through the silence


def _burst_asked_again(also=lambda p: False):
    """Fault: the BurstReadFile piped behind the open is lost, and so are the first two
    packets of the burst asked again (and every burst packet ``also`` names)."""
    bursts = [0]

    def fault(d, n, raw):
        p = P.Payload.unpack(raw)
        if d == "up" and p.opcode == P.OP_BURST_READ_FILE:
            bursts[0] += 1
            return [] if bursts[0] == 1 else [raw]
        if d == "down" and p.req_opcode == P.OP_BURST_READ_FILE and (
                (bursts[0] == 2 and p.offset < 2 * P.DATA_LEN) or also(p)):
            return []
        return [raw]
    return fault


def _radio(data, fault):
    """A client and ArduPilot's queue and server holding ``data`` as "f", bursts paced as
    at 115,200 baud (ArduPilot's burst_delay_ms: 3 x 263 bytes of air time), 10 ms each way."""
    c = FtpClient(session=9)
    server = FtpServer(MemFs({"f": data}), burst_interval_s=3.0 * 263 * 10 / 115200)
    return c, server, QueuedWire(c, server, latency_s=0.01, fault=fault)


def test_read_behind_a_burst_the_client_gave_up_on_does_not_pile_up_bursts():
    """The flake of test_sitl_ftp.py::test_ftp_obeys_the_link_faults, made deterministic.
    The burst piped behind the open is lost, the one asked again loses its first two
    packets, so the client asks a third time while the second streams: ArduPilot's worker
    finishes a burst before it serves what is queued behind it, so the second's packets
    (the whole file, 32 paced packets, 2.2 s) come before any answer to the third. They
    are the vehicle's answers: the client must count them as such, and keep their data
    (the packet at offset 239 is lost in every burst: that gap is ReadFile's). Main's
    client (acc0b9c) took them for noise and asked again at each timeout, each new burst
    queued behind older ones that kept the worker busy, and failed with 'no answer from
    the vehicle after 13 tries' (the failing SITL run's trace, 13 bursts in 20 s)."""
    data = _file(7610)  # 200 mission items: 31 full packets and a short one
    c, server, w = _radio(data, _burst_asked_again(also=lambda p: p.offset == P.DATA_LEN))
    w.run(c.read("f", 0.0))
    assert c.error is None and c.result == data
    asked = [p for d, p in w.log if d == "up" and p.opcode == P.OP_BURST_READ_FILE]
    # the lost one, the one asked again, two asked before its first packet came (each
    # then streams the file once, in turn): 4; main's client asked 13 and failed
    assert len(asked) <= 4, [p.describe() for p in asked]
    assert w.s.drops == 0  # never more requests than the queue holds
    assert w.now < 4 * 32 * server.burst_interval_s  # done after those bursts (main: never)


def test_the_next_operation_waits_behind_a_burst_of_the_read_before():
    """A read can end while a burst it asked again is still queued: the vehicle streams it
    to the end (ArduPilot cannot cancel a burst) before it serves the next operation, here
    a second read of a 400-packet file paced at 115,200 baud, 27 s of packets. Those are
    answers to an earlier session of ours, so the vehicle is not silent. Main's client
    (acc0b9c) fails the first read already (the pile-up above); with only that fixed, the
    second read's open timed out 13 times ('FTP opening f: no answer ... 13 tries')."""
    data = _file(239 * 400 + 11)
    c, server, w = _radio(data, _burst_asked_again())
    w.run(c.read("f", 0.0))
    assert c.error is None and c.result == data
    assert server.busy  # the burst asked last streams on
    w.run(c.read("f", w.now))
    assert c.error is None and c.result == data


def test_read_duplicated_packets_each_way():
    data = _file(5000)
    c, _ = _read(MemFs({"f": data}), path="f", fault=lambda d, n, raw: [raw, raw])
    assert c.result == data


def test_read_missing_file_is_a_nak_sentence():
    c, _ = _read(MemFs({}), path="/etc/passwd")
    assert c.result is None and "no such file" in str(c.error)
    assert c.error.nak == P.ERR_FILE_NOT_FOUND


def test_read_answers_with_wrong_session_or_seq_are_ignored():
    data = _file(1000)

    def tamper(d, n, raw):
        p = P.Payload.unpack(raw)
        if d == "down" and p.req_opcode == P.OP_OPEN_FILE_RO:
            # a forged answer first (wrong seq), then one for another session, then the real
            return [P.Payload(p.seq + 5, p.session, P.OP_NAK, 1, p.req_opcode, 0, 0,
                              bytes([P.ERR_FAIL])).pack(),
                    P.Payload(p.seq, p.session + 1, P.OP_NAK, 1, p.req_opcode, 0, 0,
                              bytes([P.ERR_FAIL])).pack(), raw]
        return [raw]
    c, _ = _read(MemFs({"f": data}), path="f", fault=tamper)
    assert c.error is None and c.result == data


def test_read_garbage_payloads_from_the_vehicle_are_ignored():
    data = _file(1000)
    rng = random.Random(3)

    def garbage(d, n, raw):
        return [rng.randbytes(251), rng.randbytes(17), raw] if d == "down" else [raw]
    c, _ = _read(MemFs({"f": data}), path="f", fault=garbage)
    assert c.result == data


def test_no_sessions_available_waits_and_asks_again():
    """Another client holds the server's only session; ours gets NAK NoSessionsAvailable,
    waits, and opens once the other session has been idle for 3 s."""
    data = _file(500)
    s = FtpServer(MemFs({"f": data}), max_sessions=1)
    other = P.request(0, 200, P.OP_OPEN_FILE_RO, data=b"f")
    s.feed(other.pack(), (42, 42), 0.0)
    c = FtpClient(reset_first=False)
    w = Wire(c, s)
    w.run(c.read("f", 0.0))
    assert c.error is None and c.result == data
    naks = [p for d, p in w.log if d == "down" and p.nak_code == P.ERR_NO_SESSIONS_AVAILABLE]
    assert naks and w.now > 3.0


def test_a_session_an_earlier_run_left_open_is_reset_on_demand():
    """An earlier run of ours died with its session open: the first open is refused as
    busy, ResetSessions closes it, the open is asked again - at once, without waiting
    for the server's 3 s idle timeout, and without a reset on a vehicle that is free."""
    data = _file(900)
    s = FtpServer(MemFs({"f": data}), max_sessions=1)
    s.feed(P.request(0, 200, P.OP_OPEN_FILE_RO, data=b"f").pack(), PEER, 0.0)
    c = FtpClient()
    w = Wire(c, s)
    w.run(c.read("f", 0.0))
    assert c.error is None and c.result == data and w.now < 1.0
    ops = [p.opcode for d, p in w.log if d == "up" and p.opcode != P.OP_BURST_READ_FILE]
    assert ops[:3] == [P.OP_OPEN_FILE_RO, P.OP_RESET_SESSIONS, P.OP_OPEN_FILE_RO]
    w.run(c.read("f", w.now))  # the next operation: no reset
    assert [p.opcode for d, p in w.log if d == "up"].count(P.OP_RESET_SESSIONS) == 1


def test_dead_link_ends_in_an_error_within_the_retry_budget():
    c = FtpClient(retries=5, max_timeout_s=0.5)
    w = Wire(c, FtpServer(MemFs({"f": b"x"})), fault=lambda d, n, raw: [])
    w.run(c.read("f", 0.0), limit_s=30)
    assert c.done and "no answer from the vehicle after 6 tries" in str(c.error)
    assert w.now < 10


def test_lost_terminate_answer_after_a_read_still_returns_the_data():
    data = _file(700)
    c, _ = _read(MemFs({"f": data}), path="f",
                 fault=_drop("down", lambda p: p.req_opcode == P.OP_TERMINATE_SESSION, 50))
    assert c.result == data


# -- writes --------------------------------------------------------------------------------

def test_write_clean_windowed():
    data = _file(239 * 30 + 5)
    fs = MemFs()
    c, w = _write(fs, data, path="f", window=8)
    assert c.error is None and fs.files["f"] == data and fs.closed_writes == 1
    ups = [p for d, p in w.log if d == "up"]
    assert ups[0].opcode == P.OP_CREATE_FILE  # no ResetSessions while nothing is busy
    assert ups[-1].opcode == P.OP_TERMINATE_SESSION
    assert sorted(p.offset for p in ups if p.opcode == P.OP_WRITE_FILE) == list(
        range(0, len(data), 239))


def test_write_over_an_existing_file_with_open_file_wo():
    fs = MemFs({"f": b"0123456789"})
    c = FtpClient()
    w = Wire(c, FtpServer(fs))
    w.run(c.write("f", b"abc", 0.0, create=False))
    assert c.error is None and fs.files["f"] == b"abc3456789"
    assert [p.opcode for d, p in w.log if d == "up"][0] == P.OP_OPEN_FILE_WO
    w.run(c.write("nope", b"abc", w.now, create=False))
    assert c.error.nak == P.ERR_FILE_NOT_FOUND


def test_write_lost_write_answer_is_sent_again_same_seq():
    data = _file(239 * 10)
    fs = MemFs()
    c, w = _write(fs, data, path="f",
                  fault=_drop("down", lambda p: p.req_opcode == P.OP_WRITE_FILE
                              and p.offset == 239 * 4))
    assert fs.files["f"] == data
    sends = [p.seq for d, p in w.log if d == "up" and p.opcode == P.OP_WRITE_FILE
             and p.offset == 239 * 4]
    assert len(sends) == 2 and sends[0] == sends[1]


def test_write_one_block_whose_answers_keep_getting_lost_is_not_a_dead_link():
    """15 answers in a row to one block lost (more than the 12 retries) while the vehicle
    answers the other writes in flight: the upload goes on and completes. A silence is a
    timeout with no answer to anything; CI saw 20 % loss end an upload this way."""
    data = _file(239 * 400 + 11)
    fs = MemFs()
    c, w = _write(fs, data, path="f", window=8,
                  fault=_drop("down", lambda p: p.req_opcode == P.OP_WRITE_FILE
                              and p.offset == 0, times=15))
    assert c.error is None and fs.files["f"] == data
    sends = [p for d, p in w.log if d == "up" and p.opcode == P.OP_WRITE_FILE and p.offset == 0]
    assert len(sends) == 16 and len({p.seq for p in sends}) == 1


def test_dead_link_during_windowed_writes_ends_within_the_retry_budget():
    data = _file(239 * 50)
    created = [False]

    def fault(d, n, raw):  # the link dies once the file is created
        p = P.Payload.unpack(raw)
        if d == "down" and p.req_opcode == P.OP_CREATE_FILE:
            created[0] = True
            return [raw]
        return [] if created[0] and d == "down" else [raw]
    c = FtpClient(retries=5, max_timeout_s=0.5, window=8)
    w = Wire(c, FtpServer(MemFs()), fault=fault)
    w.run(c.write("f", data, 0.0), limit_s=30)
    assert c.done and "FTP writing f: no answer from the vehicle after 6 tries" in str(c.error)
    assert w.now < 10


def test_write_lost_write_request():
    data = _file(239 * 10)
    fs = MemFs()
    c, _ = _write(fs, data, path="f",
                  fault=_drop("up", lambda p: p.opcode == P.OP_WRITE_FILE, times=3))
    assert fs.files["f"] == data


def test_write_lost_create_answer_repeat_finds_the_file_open():
    """The server's one-deep reply cache has moved on (another answer went out), so the
    repeated CreateFile is executed again: NAK Fail means the first one took."""
    data = _file(500)
    fs = MemFs()
    c, _ = _write(fs, data, path="f",
                  fault=_drop("down", lambda p: p.req_opcode == P.OP_CREATE_FILE))
    assert c.error is None and fs.files["f"] == data


def test_write_lost_terminate_answer_gets_the_cached_answer():
    data = _file(600)
    fs = MemFs()
    c, _ = _write(fs, data, path="f",
                  fault=_drop("down", lambda p: p.req_opcode == P.OP_TERMINATE_SESSION))
    assert c.error is None and fs.files["f"] == data and fs.closed_writes == 1


def test_write_rejected_at_close_is_an_error_sentence():
    c, _ = _write(MemFs(reject=True), _file(300), path="f")
    assert "rejected f when it was closed" in str(c.error) and "errno 22" in str(c.error)


def test_write_nak_to_create_is_an_error_and_long_paths_are_refused_locally():
    class ReadOnly(MemFs):
        def open_write(self, path, create):
            raise FsError(P.ERR_FILE_PROTECTED)
    c, _ = _write(ReadOnly(), b"abc", path="f")
    assert "cannot create f over FTP: the file is write-protected" in str(c.error)
    with pytest.raises(P.FtpFormatError):
        FtpClient().write("x" * 300, b"abc", 0.0)


def test_truncate_and_reset():
    fs = MemFs({"f": b"0123456789"})
    c = FtpClient()
    w = Wire(c, FtpServer(fs))
    w.run(c.truncate("f", 4, 0.0))
    assert c.error is None and fs.files["f"] == b"0123"
    w.run(c.reset(w.now))
    assert c.error is None
    w.run(c.truncate("g", 1, w.now))
    assert "cannot truncate g" in str(c.error)


def test_probe_opens_and_closes():
    s = FtpServer(MemFs({"f": b"abc"}))
    c = FtpClient()
    w = Wire(c, s)
    w.run(c.probe("f", 0.0))
    assert c.error is None and c.result == 3 and all(x is None or not x.is_open
                                                     for x in s.sessions)
    w.run(c.probe("g", w.now))
    assert c.error.nak == P.ERR_FILE_NOT_FOUND


@pytest.mark.parametrize("seed", range(12))
def test_random_loss_and_duplicates_both_ways_bit_identical(seed):
    rng = random.Random(seed)

    def lossy(d, n, raw):
        if rng.random() < 0.2:
            return []
        return [raw, raw] if rng.random() < 0.05 else [raw]
    data = _file(239 * 40 + 11, seed)
    fs = MemFs()
    c, _ = _write(fs, data, path="f", fault=lossy)
    assert c.error is None and fs.files["f"] == data
    c2, _ = _read(fs, path="f", fault=lossy)
    assert c2.error is None and c2.result == data


# -- the server alone ----------------------------------------------------------------------

def _ask(server, payload, now=0.0, peer=PEER):
    return [P.Payload.unpack(r) for _p, r in server.feed(payload.pack(), peer, now)]


def test_server_naks_a_malformed_size_field():
    s = FtpServer(MemFs({"f": b"x"}))
    raw = bytearray(P.request(3, 0, P.OP_OPEN_FILE_RO, data=b"f").pack())
    raw[4] = 250
    (r,) = [P.Payload.unpack(x) for _p, x in s.feed(bytes(raw), PEER, 0.0)]
    assert r.opcode == P.OP_NAK and r.nak_code == P.ERR_INVALID_DATA_SIZE and r.seq == 4


def test_server_naks_a_path_whose_size_disagrees():
    s = FtpServer(MemFs({"f": b"x"}))
    (r,) = _ask(s, P.request(0, 0, P.OP_OPEN_FILE_RO, data=b"f", size=5))
    assert r.nak_code == P.ERR_INVALID_DATA_SIZE


def test_server_read_without_open_session_is_file_not_found():
    s = FtpServer(MemFs({"f": b"x"}))
    (r,) = _ask(s, P.request(0, 9, P.OP_READ_FILE, size=10))
    assert r.nak_code == P.ERR_FILE_NOT_FOUND and r.session == 9


def test_server_unknown_opcode_and_unsupported_operations_nak():
    s = FtpServer(MemFs({"f": b"x"}))
    for i, op in enumerate((77, P.OP_REMOVE_FILE, P.OP_RENAME, P.OP_CALC_FILE_CRC32)):
        (r,) = _ask(s, P.request(10 * i, 0, op, data=b"f"))
        assert r.opcode == P.OP_NAK and r.req_opcode == op


def test_server_rerequest_gets_the_identical_answer_not_a_second_execution():
    fs = MemFs()
    s = FtpServer(fs)
    _ask(s, P.request(0, 1, P.OP_CREATE_FILE, data=b"f"))
    (a,) = _ask(s, P.request(1, 1, P.OP_TERMINATE_SESSION))
    (b,) = _ask(s, P.request(1, 1, P.OP_TERMINATE_SESSION))
    assert a == b and fs.closed_writes == 1 and s.counters["rerequests"] == 1


def test_server_sessions_run_out_while_busy_and_free_after_idle():
    s = FtpServer(MemFs({"f": b"x"}), max_sessions=2)
    for sid in (1, 2):
        (r,) = _ask(s, P.request(sid * 10, sid, P.OP_OPEN_FILE_RO, data=b"f"), now=0.0)
        assert r.opcode == P.OP_ACK
    (r,) = _ask(s, P.request(30, 3, P.OP_OPEN_FILE_RO, data=b"f"), now=1.0)
    assert r.nak_code == P.ERR_NO_SESSIONS_AVAILABLE
    (r,) = _ask(s, P.request(40, 3, P.OP_OPEN_FILE_RO, data=b"f"), now=5.0)
    assert r.opcode == P.OP_ACK
    (r,) = _ask(s, P.request(50, 0, P.OP_RESET_SESSIONS), now=5.1)
    assert r.opcode == P.OP_ACK and all(x is None for x in s.sessions)


def test_server_has_five_sessions_as_ardupilot_and_a_sixth_busy_is_no_sessions():
    """GCS_FTP.h: Session sessions[AP_MAVLINK_FTP_MAX_SESSIONS] (5). The NAK for a sixth is
    built in the worker's one reply buffer, so the reply before it cannot be re-sent: a
    re-request of it runs again (here: a second open of an open file, NAK Fail)."""
    s = FtpServer(MemFs({"f": b"x"}))
    for sid in range(1, 6):
        (r,) = _ask(s, P.request(sid * 10, sid, P.OP_OPEN_FILE_RO, data=b"f"), now=0.0)
        assert r.opcode == P.OP_ACK, sid
    (r,) = _ask(s, P.request(60, 6, P.OP_OPEN_FILE_RO, data=b"f"), now=1.0)
    assert r.nak_code == P.ERR_NO_SESSIONS_AVAILABLE and s.counters["rerequests"] == 0
    (r,) = _ask(s, P.request(50, 5, P.OP_OPEN_FILE_RO, data=b"f"), now=1.0)
    assert r.nak_code == P.ERR_FAIL and s.counters["rerequests"] == 0
    (r,) = _ask(s, P.request(60, 6, P.OP_OPEN_FILE_RO, data=b"f"), now=3.5)  # idle 3 s
    assert r.opcode == P.OP_ACK


def test_server_burst_is_paced_and_ends_with_eof():
    data = _file(239 * 3 + 10)
    s = FtpServer(MemFs({"f": data}), burst_interval_s=0.1)
    _ask(s, P.request(0, 1, P.OP_OPEN_FILE_RO, data=b"f"))
    first = _ask(s, P.request(1, 1, P.OP_BURST_READ_FILE, size=239), now=1.0)
    assert len(first) == 1 and first[0].offset == 0
    got = first + [P.Payload.unpack(r) for t in (1.05, 1.15, 1.25, 1.35, 1.45)
                   for _p, r in s.poll(t)]
    assert [p.offset for p in got[:4]] == [0, 239, 478, 717]
    assert [p.seq for p in got] == [2, 3, 4, 5, 6]
    assert got[3].size == 10 and got[3].burst_complete == 1
    assert got[4].nak_code == P.ERR_EOF and got[4].offset == 727


def test_server_never_raises_on_random_payloads():
    rng = random.Random(11)
    s = FtpServer(MemFs({"f": b"abc" * 400}))
    for i in range(5000):
        raw = bytearray(rng.randbytes(251))
        raw[3] = rng.choice([0, 1, 2, 3, 4, 5, 6, 7, 11, 12, 15, 128, 129, rng.randrange(256)])
        raw[4] = rng.randrange(256)
        if rng.random() < 0.3:
            raw[12:14] = b"f\0"
        for _p, r in s.feed(bytes(raw), (rng.randrange(3), 1), i * 0.01):
            P.Payload.unpack(r)
        for _p, r in s.poll(i * 0.01):
            P.Payload.unpack(r)
    assert s.counters["requests"] == 5000


def test_nak_sentence_names_errno():
    assert P.nak_sentence(P.ERR_FAIL_ERRNO, 22).endswith("(errno 22)")
    assert struct.calcsize("<HBBBBBBI") == P.HEADER_LEN


def test_server_takes_a_path_with_its_terminator_counted_as_mavsdk_sends_it():
    s = FtpServer(MemFs({"f": b"abc"}))
    (r,) = _ask(s, P.request(0, 1, P.OP_OPEN_FILE_RO, data=b"f\0"))
    assert r.opcode == P.OP_ACK
