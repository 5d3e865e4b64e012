"""The mission protocol's read-back through a slow radio, counted on the fake clock.

A 300-item read-back through protean-sitl's radio model (57,600 baud, 50 ms each way) took
35 s, a round trip per item, where MAVProxy's ``wp list`` takes 7 s with 5 requests in
flight; and a timeout just under the round trip asked for up to half the items twice.
Here the vehicle's downlink is a queue at 57,600 baud (10 bits a byte) shared with a
telemetry burst every 100 ms, as the SITL's is; every figure asserted is simulated link
time or a count of messages, never wall time.
"""

from __future__ import annotations

import random

from mission_wire import LATENCY_S, VEHICLE, Side, Wire, client_kw, items, keys

from protean_mav.mavlink.autopilot import MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_AUTOPILOT_PX4, Vehicle
from protean_mav.mavlink.mission_client import DOWNLOAD_WINDOW, download_window
from protean_mav.mavlink.mission_protocol.client import Download, Upload
from protean_mav.mavlink.mission_protocol.server import MissionServer
from protean_mav.mavlink.mission_protocol.timer import RoundTripTimer
from protean_mav.sitl.mission import retry_timer

BAUD = 57600
ONE_WAY_S = 0.05
TELEMETRY_BYTES, TELEMETRY_PERIOD_S = 194, 0.1  # the SITL's five 10 Hz streams
N = 300


def vehicle(**kw) -> MissionServer:
    """The SITL's mission server with the SITL's re-request timer for this radio."""
    return MissionServer(VEHICLE, capacity=N + 1, timer=retry_timer(ONE_WAY_S * 1000, BAUD),
                         **kw)


class Radio:
    """Fault script of ``Wire``: 50 ms each way; the vehicle's sends queue behind each other
    and behind the telemetry bursts at ``BAUD``; ``loss`` each way, from ``seed``."""

    def __init__(self, wire: Wire, loss: float = 0.0, seed: int = 0):
        self.wire, self.loss, self.rng = wire, loss, random.Random(seed)
        self.side = Side(VEHICLE)
        self.free_at = 0.0
        self.next_burst = 0.0
        self.lost = 0

    def __call__(self, direction, msg, k):
        if self.loss and self.rng.random() < self.loss:
            self.lost += 1
            return []
        now = self.wire.now
        if direction == "up":
            return [ONE_WAY_S - LATENCY_S]
        while self.next_burst <= max(self.free_at, now):
            self.free_at = max(self.free_at, self.next_burst) + TELEMETRY_BYTES * 10 / BAUD
            self.next_burst += TELEMETRY_PERIOD_S
        self.free_at = max(self.free_at, now) + len(self.side.frame(msg)) * 10 / BAUD
        return [self.free_at - now + ONE_WAY_S - LATENCY_S]


def read_back(window: int, *, loss: float = 0.0, seed: int = 0, timer=None):
    srv = vehicle()
    srv.store.replace(0, items(N))
    wire = Wire(srv)
    wire.fault = Radio(wire, loss, seed)
    kw = client_kw(deadline=600.0)
    if timer is not None:
        kw["timer"] = timer
    dl = wire.run(Download(window=window, **kw), limit_s=600.0)
    assert dl.error is None, dl.error
    assert keys(dl.result) == keys(items(N))
    return dl, wire


def test_readback_from_ardupilot_keeps_five_requests_in_flight():
    dl, wire = read_back(DOWNLOAD_WINDOW)
    requests = wire.sent["up"].count("MISSION_REQUEST_INT")
    assert dl.retransmissions == 0 and requests == N
    # one at a time it is a round trip per item: > 300 x 100 ms; five in flight: a fifth
    one_by_one, wire1 = read_back(1)
    assert wire1.now > N * 2 * ONE_WAY_S and one_by_one.retransmissions == 0
    assert wire.now < 0.3 * N * 2 * ONE_WAY_S, wire.now


def test_readback_after_an_upload_asks_for_each_item_once():
    # The upload's round trips (a small request down, the item up) are shorter than the
    # read-back's (the item down, behind telemetry): the timeout it learned fired on every
    # read-back item, the answer then came after a re-send and was never a sample.
    timer = RoundTripTimer(floor_s=0.02, ceiling_s=1.5, initial_s=1.0)
    srv = vehicle()
    up_wire = Wire(srv)
    up_wire.fault = Radio(up_wire)
    up = up_wire.run(Upload(items(N), **{**client_kw(deadline=600.0), "timer": timer}), limit_s=600.0)
    assert up.error is None
    for window in (1, DOWNLOAD_WINDOW):
        dl, wire = read_back(window, timer=timer)
        assert dl.retransmissions <= 2, (window, dl.retransmissions)
        assert wire.sent["up"].count("MISSION_REQUEST_INT") <= N + 2


def test_readback_with_five_in_flight_on_a_lossy_radio_is_exact_and_prompt():
    _, clean = read_back(DOWNLOAD_WINDOW)
    for seed in range(3):
        dl, wire = read_back(DOWNLOAD_WINDOW, loss=0.1, seed=seed)
        # a request lost, or its answer: one re-send, at once when a later request's answer
        # overtakes it; the window keeps five requests out meanwhile (one at a time, the
        # same losses cost 46-58 s of link time)
        assert 0 < dl.retransmissions <= wire.fault.lost, (dl.retransmissions, wire.fault.lost)
        assert wire.now < 1.5 * clean.now, (wire.now, clean.now)


def test_readback_window_is_five_on_ardupilot_one_elsewhere():
    ardupilot = Vehicle(1, 1, MAV_AUTOPILOT_ARDUPILOTMEGA, 10)
    px4 = Vehicle(1, 1, MAV_AUTOPILOT_PX4, 2)
    assert download_window(ardupilot) == DOWNLOAD_WINDOW == 5
    assert download_window(px4) == 1


def test_upload_reads_back_with_its_window_when_the_final_ack_is_lost():
    srv = vehicle(ack_repeats=0)
    wire = Wire(srv, lambda d, m, k: [] if d == "down" and m.get_type() == "MISSION_ACK"
                else [0.0])
    up = wire.run(Upload(items(40), readback_window=DOWNLOAD_WINDOW, **client_kw()))
    assert up.error is None and up.result.confirmed_by_readback
    assert wire.sent["up"].count("MISSION_REQUEST_INT") >= 40
