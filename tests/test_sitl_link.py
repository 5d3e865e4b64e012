"""Link faults: loss, latency, duplication and the baud cap, reproducible from a seed."""

from __future__ import annotations

import socket
import time

import pytest
from pymavlink import mavutil
from sitl_helpers import command, gcs, wait_heartbeat

from protean_mav.errors import LinkError
from protean_mav.sitl.link import Endpoint, LinkFaults, UdpLink

ML = mavutil.mavlink


def _pair(faults):
    link = UdpLink(Endpoint.parse("udpin:127.0.0.1:0"), faults)
    peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    peer.bind(("127.0.0.1", 0))
    peer.settimeout(2.0)
    link.accept_peer(peer.getsockname(), time.monotonic())
    return link, peer


def _drain(peer, n_max):
    got = []
    peer.settimeout(0.3)
    try:
        while len(got) < n_max:
            got.append(peer.recv(65535))
    except TimeoutError:
        pass
    return got


def test_endpoint_parsing():
    assert Endpoint.parse("udpin:0.0.0.0:14550") == Endpoint("udpin", "0.0.0.0", 14550)
    assert Endpoint.parse("udp:127.0.0.1:0").mode == "udpin"
    assert Endpoint.parse("udpout:localhost:14550") == Endpoint("udpout", "localhost", 14550)
    for bad in ("tcp:1.2.3.4:5760", "udpin:1.2.3.4", "udpout:127.0.0.1:0", "udpin:h:99999"):
        with pytest.raises(LinkError):
            Endpoint.parse(bad)


def test_seeded_loss_and_duplication_repeat_exactly():
    def pattern(seed):
        link, peer = _pair(LinkFaults(loss=0.3, duplicate=0.2, seed=seed))
        now = time.monotonic()
        for i in range(200):
            link.send(i.to_bytes(2, "big"), now)
        got = [int.from_bytes(d, "big") for d in _drain(peer, 400)]
        link.close()
        peer.close()
        return got

    a, b, c = pattern(7), pattern(7), pattern(8)
    assert a == b and a != c
    assert 100 < len(set(a)) < 180  # about 30% lost
    assert len(a) - len(set(a)) > 10  # about 20% of the rest delivered twice


def test_latency_and_baud_cap():
    link, peer = _pair(LinkFaults(latency_ms=200, baud=57600))
    t0 = time.monotonic()
    link.send(b"x" * 100, t0)
    link.flush(time.monotonic())
    assert link.next_due() is not None and link.next_due() >= t0 + 0.2
    # 10 kB at 57600 baud (5760 bytes/s) takes about 1.7 s of air time
    for _ in range(100):
        link.send(b"y" * 100, t0)
    last = link.next_due()
    arrivals = []
    deadline = t0 + 5.0
    while len(arrivals) < 101 and time.monotonic() < deadline:
        link.flush(time.monotonic())
        try:
            peer.settimeout(max(0.001, (link.next_due() or time.monotonic()) - time.monotonic()))
            peer.recv(65535)
            arrivals.append(time.monotonic() - t0)
        except TimeoutError:
            pass
    assert len(arrivals) == 101
    assert arrivals[0] >= 0.2  # the latency
    assert 1.6 < arrivals[-1] < 2.6  # 10,100 bytes at 5,760 B/s + 0.2 s latency = 1.95 s
    assert last is not None
    link.close()
    peer.close()


def test_baud_cap_charges_a_frame_once_whatever_the_peers():
    # A radio transmits a frame once and every ground station hears it: a second peer (one
    # that left keeps its address 30 s) must not halve the first one's bandwidth.
    link, peer = _pair(LinkFaults(baud=57600))
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    t0 = time.monotonic()
    link.accept_peer(other.getsockname(), t0)
    for _ in range(50):
        link.send(b"z" * 100, t0)
    due = sorted(at - t0 for at, _n, _data, _addr in link._txq)
    assert len(due) == 100 and due[-2:] == [due[-1]] * 2  # both peers, the same moment
    assert abs(due[-1] - 50 * 100 * 10 / 57600) < 1e-9  # 5,000 bytes once, not twice
    assert link.stats.tx_air  # tallied once a frame (the bytes are not MAVLink: id -1)
    assert link.stats.tx_air[-1][1] == 5000
    link.close()
    peer.close()
    other.close()


def test_vehicle_over_a_slow_radio():
    """End to end: a 57600-baud, 100 ms link still serves commands, more slowly."""
    from protean_mav.sitl import SitlConfig, Vehicle

    cfg = SitlConfig(connect="udpin:127.0.0.1:0", speedup=1, latency_ms=100, baud=57600)
    with Vehicle(cfg) as v:
        m = gcs(v.port)
        wait_heartbeat(m, 10.0)
        t0 = time.monotonic()
        assert command(m, ML.MAV_CMD_REQUEST_MESSAGE, ML.MAVLINK_MSG_ID_AUTOPILOT_VERSION) \
            == ML.MAV_RESULT_ACCEPTED
        rtt = time.monotonic() - t0
        assert rtt >= 0.2  # 100 ms each way
        assert "AUTOPILOT_VERSION" in m.messages  # sent just before the ACK
        m.close()
