"""50,000 random MAVLink FTP payloads at protean-sitl: every one reaches the FTP server,
none stops the vehicle; afterwards an FTP upload and read-back still work."""

from __future__ import annotations

import random
import socket
import struct
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as M
from sitl_helpers import gcs, wait_heartbeat, zigzag_mission

from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.ftp import protocol as P
from protean_mav.mavlink.ftp_transfer import FtpLink, read_plan, write_mission
from protean_mav.mavlink.link import open_link
from protean_mav.sitl import SitlConfig, Vehicle

pytestmark = pytest.mark.slow

N_PAYLOADS = 50_000
CHUNK = 500
PATHS = [b"@MISSION/mission.dat", b"@FENCE/fence.dat", b"@RALLY/rally.dat", b"/etc/passwd",
         b"@MISSION/../../etc/shadow", b"@MISSION", b"", b"\xff\xfe", b"@PARAM/param.pck"]
OPCODES = list(range(16)) + [128, 129, 200, 255]


class _Buf:
    def __init__(self):
        self.out = []

    def write(self, b):
        self.out.append(bytes(b))


def _payload(rng: random.Random) -> bytes:
    k = rng.randrange(4)
    if k == 0:  # anything at all
        return rng.randbytes(251)
    # a plausible header with hostile fields
    op = rng.choice(OPCODES)
    data = rng.choice(PATHS) if rng.random() < 0.6 else rng.randbytes(rng.randrange(240))
    size = len(data) if k == 1 else rng.randrange(256)  # k >= 2: size lies
    hdr = struct.pack("<HBBBBBBI", rng.randrange(65536), rng.randrange(4), op, size,
                      rng.randrange(256), rng.randrange(2), rng.randrange(256),
                      rng.choice([0, 10, 48, 239, 2**31, 2**32 - 1, rng.randrange(2**32)]))
    body = data + bytes(max(0, 239 - len(data)))
    if k == 3 and rng.random() < 0.5:
        body = body[: rng.randrange(239)]  # MAVLink 2 trailing-zero trimming, or short
        body += bytes(239 - len(body))
    return hdr + body[:239]


def test_fifty_thousand_random_ftp_payloads():
    rng = random.Random(4242)
    buf = _Buf()
    fuzzer = M.MAVLink(buf, srcSystem=77, srcComponent=42)
    for_us = 1  # the goodbye below
    for _ in range(N_PAYLOADS):
        ts, tc = rng.choice([0, 1, 1, 1, 9]), rng.choice([0, 1, 1, 7])
        for_us += ts in (0, 1) and tc in (0, 1)
        fuzzer.file_transfer_protocol_send(0, ts, tc, list(_payload(rng)))
    frames = buf.out  # the goodbye below is appended to it too
    fuzzer.file_transfer_protocol_send(0, 1, 1, list(P.request(0, 0, P.OP_RESET_SESSIONS)
                                                     .pack()))  # a polite goodbye
    items = zigzag_mission(150, copter=False)
    with Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=10)) as v:
        # the fuzz is the server's: every payload must reach it as it comes, not only the
        # 5 that ArduPilot's request queue holds at once (that queue: test_sitl_ftp.py)
        v.ftp.queue_depth = None
        m = gcs(v.port)
        wait_heartbeat(m)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rx0 = v.stats()["rx_datagrams"]
        t0 = time.monotonic()
        for i in range(0, len(frames), CHUNK):
            for f in frames[i:i + CHUNK]:
                sock.sendto(f, ("127.0.0.1", v.port))
            sent = min(i + CHUNK, len(frames))
            assert v.wait_for(lambda s, e=sent: s.stats()["rx_datagrams"] - rx0 >= e, 20.0), \
                f"vehicle stopped reading at {v.stats()['rx_datagrams'] - rx0} of {sent}"
        took = time.monotonic() - t0
        sock.close()
        st = v.stats()
        assert st["error"] is None and v._thread.is_alive()
        c = v.ftp.server.counters
        # every payload addressed to this vehicle reached the FTP server, no other did
        assert c["requests"] == for_us and c["naks"] > 1000 and c["bad"] > 100
        assert wait_heartbeat(m, 5) is not None
        m.close()
        # ... and FTP still works for a real client afterwards
        link = open_link(f"udpout:127.0.0.1:{v.port}")
        try:
            ftp = FtpLink(link, find_autopilot(link, timeout_s=10),
                          deadline=time.monotonic() + 30)
            write_mission(ftp, items)
            assert [it.key() for it in read_plan(ftp, 0)] == [it.key() for it in items]
        finally:
            link.close()
        print(f"{len(frames)} FTP payloads in {took:.1f} s: {c['requests']} requests, "
              f"{c['naks']} NAKs, {c['bad']} malformed")
