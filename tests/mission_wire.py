"""The fake wire of the mission-protocol tests: a ground station and a vehicle (the shared
sans-IO client and server) joined by a link with latency, loss and faults, on a fake clock.
Shared by test_mission_protocol and test_partial_write."""

from __future__ import annotations

import heapq
import itertools
import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from protean_mav.mavlink.mission_protocol.client import Upload
from protean_mav.mavlink.mission_protocol.server import MissionServer
from protean_mav.mavlink.mission_protocol.timer import RoundTripTimer
from protean_mav.mission import mavlink_enums as E
from protean_mav.mission.items import MissionItem

GCS = (255, 190)
VEHICLE = (1, 1)
LATENCY_S = 0.01


def items(n: int, mission_type: int = E.MAV_MISSION_TYPE_MISSION) -> list[MissionItem]:
    return [MissionItem(i, E.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, E.MAV_CMD_NAV_WAYPOINT,
                        param2=0.5, param4=math.nan, x=473977000 + i, y=85456000 - i, z=2.0,
                        mission_type=mission_type) for i in range(n)]


class Side:
    """One end of the wire: a pymavlink MAVLink object that packs what this end sends."""

    def __init__(self, ids):
        self.mav = mavlink2.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = False

    def frame(self, msg) -> bytes:
        return bytes(msg.pack(self.mav))

    def parse(self, data: bytes):
        return self.parser.parse_char(data)


def on_wire(sender: Side, msg):
    """``msg`` as the other end receives it (header, CRC, float32 fields)."""
    return Side(GCS).parse(sender.frame(msg))


class Wire:
    """Client and server over a delayed, faulty link, on a fake clock.

    ``fault(direction, msg, k)`` -> list of extra delays (s) for each copy delivered: []
    drops the message, [0] delivers it once, [0, 0] twice, [0.3] late. ``direction`` is
    "up" (ground station -> vehicle) or "down"; ``k`` counts messages of that type sent
    that way so far (from 0).
    """

    def __init__(self, server: MissionServer, fault=None):
        self.server = server
        self.gcs, self.veh = Side(GCS), Side(VEHICLE)
        self.fault = fault or (lambda d, m, k: [0.0])
        self.now = 0.0
        self.queue: list = []
        self.order = itertools.count()
        self.counts: dict = {}
        self.sent: dict[str, list] = {"up": [], "down": []}

    def send(self, direction: str, msgs) -> None:
        side = self.gcs if direction == "up" else self.veh
        for m in msgs:
            key = (direction, m.get_type())
            k = self.counts.get(key, 0)
            self.counts[key] = k + 1
            self.sent[direction].append(m.get_type())
            data = side.frame(m)
            for extra in self.fault(direction, m, k):
                heapq.heappush(self.queue, (self.now + LATENCY_S + extra, next(self.order),
                                            direction, data))

    def run(self, client, limit_s: float = 120.0):
        self.send("up", client.start(self.now))
        while not client.done:
            dues = [client.next_due()]
            if self.queue:
                dues.append(self.queue[0][0])
            nd = self.server.next_due()
            if nd is not None:
                dues.append(nd)
            self.now = max(self.now, min(dues))
            assert self.now < limit_s, "the transfer never ended"
            while self.queue and self.queue[0][0] <= self.now:
                _, _, direction, data = heapq.heappop(self.queue)
                if direction == "up":
                    self.send("down", self.server.feed(self.veh.parse(data), self.now))
                else:
                    self.send("up", client.feed(self.gcs.parse(data), self.now))
            if not client.done:
                self.send("up", client.poll(self.now))
            self.send("down", self.server.poll(self.now))
        while self.queue:  # what was still in flight reaches the vehicle
            self.now, _, direction, data = heapq.heappop(self.queue)
            if direction == "up":
                self.server.feed(self.veh.parse(data), self.now)
        return client


def server(capacity: int = 100, **kw) -> MissionServer:
    timer = RoundTripTimer(floor_s=0.1, ceiling_s=0.4, initial_s=0.1, backoff_after=None)
    return MissionServer(VEHICLE, capacity=capacity, timer=timer, **kw)


def client_kw(mission_type=E.MAV_MISSION_TYPE_MISSION, deadline=60.0, **kw):
    timer = RoundTripTimer(floor_s=0.02, ceiling_s=1.5, initial_s=1.0)
    return dict(own=GCS, target=VEHICLE, mission_type=mission_type, timer=timer,
                deadline=deadline, last_heard=0.0, **kw)


def upload(srv, plan, fault=None, **kw):
    wire = Wire(srv, fault)
    up = wire.run(Upload(plan, **client_kw(plan[0].mission_type if plan else 0, **kw)))
    return up, wire


def keys(seq):
    return [it.key() for it in seq]


def drop_first(kind: str, direction: str, copies: int = 1):
    """Fault script: lose the first ``copies`` messages of ``kind`` going ``direction``."""
    return lambda d, m, k: [] if (d == direction and m.get_type() == kind and k < copies) else [0.0]


# -- client, upload ------------------------------------------------------------------------------
