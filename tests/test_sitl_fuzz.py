"""100,000 hostile datagrams: the vehicle keeps flying, keeps its heartbeat, still takes a
mission afterwards."""

from __future__ import annotations

import os
import random
import socket
import struct
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M
from sitl_helpers import download, gcs, upload, wait_heartbeat, zigzag_mission

from protean_mav.sitl import SitlConfig, Vehicle

pytestmark = pytest.mark.slow

# 30,000 in the suite (about 25 s); `python -m bench.bench_suite_soaks sitl-fuzz` sends the
# 100,000 the hardening issue asked for (PROTEAN_MAV_FUZZ_DATAGRAMS)
N_DATAGRAMS = int(os.environ.get("PROTEAN_MAV_FUZZ_DATAGRAMS", "30000"))
CHUNK = 500  # fits the socket buffer: every datagram of a chunk reaches the parser


class _Buf:
    def __init__(self):
        self.out = []

    def write(self, b):
        self.out.append(bytes(b))


def _valid_frames(rng: random.Random) -> list[bytes]:
    """A pool of well-formed frames, some with absurd contents, from a foreign sysid."""
    buf = _Buf()
    mav = M.MAVLink(buf, srcSystem=77, srcComponent=42)
    nan = float("nan")
    for i in range(400):
        k = i % 10
        if k == 0:
            mav.heartbeat_send(6, 8, 0, 0, 0)
        elif k == 1:
            mav.mission_count_send(1, 1, rng.choice([0, 1, 5, 65535]), rng.choice([0, 1, 2, 7]))
        elif k == 2:
            mav.mission_item_int_send(1, 1, rng.randrange(70000) % 65536, rng.randrange(256),
                                      rng.randrange(65536), rng.randrange(256), 1, nan, 1e38,
                                      -1e38, 0, rng.randrange(-2**31, 2**31),
                                      rng.randrange(-2**31, 2**31), nan, rng.randrange(256))
        elif k == 3:
            mav.command_long_send(1, 1, rng.randrange(65536), 0, nan, 1e30, -1, 0, 0, 0, nan)
        elif k == 4:
            mav.param_set_send(1, 1, bytes(rng.randrange(1, 256) for _ in range(16)),
                               rng.choice([nan, 1e30, -5.0, 2.0]), 9)
        elif k == 5:
            mav.mission_request_int_send(1, 1, rng.randrange(65536), rng.randrange(256))
        elif k == 6:
            mav.set_mode_send(1, 1, rng.randrange(2**32))
        elif k == 7:
            mav.file_transfer_protocol_send(0, 1, 1, [rng.randrange(256) for _ in range(251)])
        elif k == 8:
            mav.command_int_send(1, 1, rng.randrange(256), rng.randrange(65536), 0, 0, nan,
                                 nan, nan, nan, rng.randrange(-2**31, 2**31),
                                 rng.randrange(-2**31, 2**31), nan)
        else:
            mav.param_request_read_send(1, 1, b"\xff" * 16, rng.randrange(-32768, 32768))
    return buf.out


def _unknown_frame(rng: random.Random) -> bytes:
    """MAVLink 2 frame with a correct X.25 checksum and a message id nobody knows."""
    payload = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))
    msgid = rng.randrange(20000, 2**24)
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, rng.randrange(256), 77, 42,
                      msgid & 0xFFFF, msgid >> 16)
    crc = mavutil.x25crc(hdr[1:] + payload)
    crc.accumulate(bytes([rng.randrange(256)]))
    return hdr + payload + struct.pack("<H", crc.crc)


def _datagrams(rng: random.Random, pool: list[bytes], n: int):
    for _ in range(n):
        k = rng.randrange(5)
        if k == 0:
            yield bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280)))
        elif k == 1:
            f = rng.choice(pool)
            yield f[: rng.randrange(1, len(f))]
        elif k == 2:
            f = bytearray(rng.choice(pool))
            for _b in range(rng.randrange(1, 4)):
                f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)
            yield bytes(f)
        elif k == 3:
            yield _unknown_frame(rng)
        else:
            # several frames glued together, the middle one cut short
            a, b, c = rng.choice(pool), rng.choice(pool), rng.choice(pool)
            yield a + b[: len(b) // 2] + c


def test_hostile_datagrams_do_not_stop_the_vehicle():
    rng = random.Random(2024)
    pool = _valid_frames(rng)
    cfg = SitlConfig(connect="udpin:127.0.0.1:0", speedup=10, capacity=200)
    with Vehicle(cfg) as v:
        m = gcs(v.port)
        wait_heartbeat(m)
        beats = []
        stop = threading.Event()

        def listen():
            while not stop.is_set():
                hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
                if hb is not None and hb.get_srcComponent() == 1:
                    beats.append(time.monotonic())

        th = threading.Thread(target=listen, daemon=True)
        th.start()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        target = ("127.0.0.1", v.port)
        t0 = time.monotonic()
        sent = 0
        chunk = []
        for d in _datagrams(rng, pool, N_DATAGRAMS):
            chunk.append(d)
            if len(chunk) == CHUNK:
                for x in chunk:
                    sock.sendto(x, target)
                sent += len(chunk)
                chunk = []
                expected = sent
                assert v.wait_for(lambda s, e=expected: s.stats()["rx_datagrams"] >= e, 20.0), \
                    f"vehicle stopped reading at {v.stats()['rx_datagrams']} of {sent}"
        # and a flood nobody waits for: the kernel may drop some, the vehicle must not care
        burst = chunk + [rng.choice(pool) for _ in range(5000)]
        for x in burst:
            sock.sendto(x, target)
        sent += len(burst)
        flood_s = time.monotonic() - t0
        sock.close()
        st = v.stats()
        assert st["error"] is None and v._thread.is_alive()
        # the garbage really reached the parser (about half the datagrams are bad frames)
        assert st["rx_bad"] > N_DATAGRAMS // 10
        assert st["rx_unknown"] > N_DATAGRAMS // 100
        # heartbeats kept coming during the flood (1 Hz simulated = 10 Hz wall at 10x)
        during = [b for b in beats if t0 <= b <= t0 + flood_s]
        assert len(during) >= flood_s * 2, (len(during), flood_s)
        stop.set()
        th.join(2)
        # afterwards a mission upload succeeds (a stale upload started by the fuzzer from
        # another system is refused with DENIED until it times out: retry on that)
        items = zigzag_mission(50, copter=False)
        deadline = time.monotonic() + 30
        result = None
        while time.monotonic() < deadline:
            result = upload(m, items)
            if result != mavutil.mavlink.MAV_MISSION_DENIED:
                break
        assert result == mavutil.mavlink.MAV_MISSION_ACCEPTED
        assert [it.key() for it in download(m)] == [it.key() for it in items]
        print(f"{sent} datagrams in {flood_s:.1f} s; vehicle counted {st['rx_bad']} bad, "
              f"{st['rx_unknown']} unknown, {st['rx_messages']} messages")
        m.close()
