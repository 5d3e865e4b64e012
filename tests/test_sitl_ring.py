"""A ring mission flown forever and rewritten while it flies, as ArduPilot does it.

The follower (shared by protean-sitl and ``simulate_items``) runs DO_JUMP as
``AP_Mission::get_next_cmd``; protean-sitl takes partial writes in flight as
``MissionItemProtocol::handle_mission_write_partial_list`` + ``AP_Mission::replace_cmd``
(the item flown and the next navigation item already loaded stay as loaded). One SITL rover
flies one ring for the whole module (20x speed-up); each test reads where it is and acts
relative to that, so any test passes alone too.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

from protean_mav.errors import LinkError
from protean_mav.mavlink.autopilot import find_autopilot
from protean_mav.mavlink.control import start_mission
from protean_mav.mavlink.link import open_link
from protean_mav.mavlink.mission_client import MissionClient, write_partial
from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_JUMP,
    MAV_CMD_NAV_LOITER_UNLIM,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
)
from protean_mav.sim.follower import MissionFollower, Mover
from protean_mav.sim.kinematics import VehicleLimits
from protean_mav.sim.targets import Target, targets_from_xy
from protean_mav.sitl import SitlConfig, Vehicle
from protean_mav.sitl.state import MissionState

# -- the follower alone (no sockets) --------------------------------------------------------


def jump(seq: int, to: int, repeat: int) -> Target:
    return Target(seq, MAV_CMD_DO_JUMP, jump_seq=to, repeat=repeat)


def fly(targets, limit_s: float = 400.0, stop_after: int | None = None):
    f = MissionFollower(targets, Mover(VehicleLimits()), acceptance_radius_m=1.0)
    while not f.finished and f.t_s < limit_s and (stop_after is None
                                                   or len(f.events) < stop_after):
        f.step(0.05)
    return f, [e.seq for e in f.events]


def square(n: int = 4, side_m: float = 10.0):
    pts = [(0.0, 0.0), (side_m, 0.0), (side_m, side_m), (0.0, side_m)][:n]
    return targets_from_xy([(0.0, 0.0), *pts])  # seq 0 home, 1..n


def test_follower_loiter_unlimited_holds_for_ever_as_the_patrol_sentinel_needs():
    """NAV_LOITER_UNLIM never completes (ArduPilot ModeAuto::verify_loiter_unlimited returns
    false; Rover first drives there with verify_nav_wp, which reports it reached): the ring's
    sentinel relies on it, so nothing after it is ever flown."""
    loiter = Target(5, MAV_CMD_NAV_LOITER_UNLIM, 5.0, 5.0, 0.0)
    here = Target(6, MAV_CMD_NAV_LOITER_UNLIM)  # no position: where the vehicle is
    after = Target(7, MAV_CMD_NAV_WAYPOINT, 30.0, 30.0, 0.0)
    f, seqs = fly(square(4) + [loiter, after], limit_s=300.0)
    s = f.mover.state
    assert not f.finished and seqs == [1, 2, 3, 4, 5] and f.current_seq == 5
    assert math.hypot(s.x - 5.0, s.y - 5.0) <= 1.0 and s.speed_mps < 1e-6
    f, seqs = fly(square(2) + [here, after], limit_s=300.0)
    assert not f.finished and seqs == [1, 2, 6] and f.current_seq == 6
    assert math.hypot(f.mover.state.x - 10.0, f.mover.state.y) <= 1.5


def test_follower_do_jump_repeat_count_then_goes_on():
    t = square(3) + [jump(4, 1, 2)] + targets_from_xy([(5.0, 5.0)])[:1]
    t[-1] = Target(5, MAV_CMD_NAV_WAYPOINT, 5.0, 5.0, 0.0)
    f, seqs = fly(t)
    assert f.finished and seqs == [1, 2, 3] * 3 + [5]  # once, then 2 repeats, then on


def test_follower_do_jump_forever_never_finishes_and_is_not_reported():
    f, seqs = fly(square(4) + [jump(5, 1, -1)], stop_after=4 * 5)
    assert not f.finished and seqs == [1, 2, 3, 4] * 5


@pytest.mark.parametrize("to", [0, 9])
def test_follower_do_jump_to_an_invalid_item_ends_the_mission(to):
    f, seqs = fly(square(2) + [jump(3, to, -1)] + [Target(4, MAV_CMD_NAV_WAYPOINT, 1, 1, 0)])
    assert f.finished and seqs == [1, 2]


def test_follower_jumps_with_nothing_between_end_the_mission():
    # 3 -> 4 -> 3 -> ... : ArduPilot's get_next_cmd gives up after 64 jumps in a row
    f, seqs = fly(square(2) + [jump(3, 4, -1), jump(4, 3, -1)])
    assert f.finished and seqs == [1, 2]


def test_follower_keeps_cruising_through_the_jump_around_a_corner_free_ring():
    # a straight ring back to its start: the last waypoint is passed at speed, not stopped at
    pts = [(10.0 * i, 0.0) for i in range(1, 5)]
    t = targets_from_xy([(0.0, 0.0), *pts]) + [jump(5, 1, -1)]
    t[1] = Target(1, MAV_CMD_NAV_WAYPOINT, 50.0, 0.0, 0.0)  # slot 1 lies straight ahead of 4
    f = MissionFollower(t, Mover(VehicleLimits()), acceptance_radius_m=1.0)
    speeds = {}
    while len(f.events) < 4:
        f.step(0.05)
        if f.events and f.events[-1].seq == 4 and 4 not in speeds:
            speeds[4] = f.mover.state.speed_mps
    assert speeds[4] > 3.0  # it would be near 0 had the jump looked like the mission's end


def test_follower_replace_targets_keeps_the_active_and_the_loaded_next():
    t = square(4) + [jump(5, 1, -1)]
    f = MissionFollower(t, Mover(VehicleLimits()), acceptance_radius_m=1.0)
    assert (f.current_seq, f.next_loaded_seq) == (1, 2)
    new = [Target(s.seq, s.command, s.x + 3.0, s.y + 3.0, s.z) if s.seq in (1, 2, 3) else s
           for s in t]
    f.replace_targets(new)
    assert f.active_target == t[1]  # flown as loaded
    while [e.seq for e in f.events] != [1]:
        f.step(0.05)
    assert f.active_target == t[2]  # the preloaded next, as loaded
    while [e.seq for e in f.events] != [1, 2]:
        f.step(0.05)
    assert f.active_target == new[3]  # loaded after the write: as stored
    while f.current_seq != 1:
        f.step(0.05)
    assert f.active_target == new[1]  # the next lap flies what is stored


# -- protean-sitl ---------------------------------------------------------------------------

HOME = (47.397742, 8.545594, 488.0)
FRAME = LocalFrame(HOME[1], HOME[0])
SIDE_M = 24.0
#: ring slots 1..8: corners and mid-sides of a square; slot 9 jumps back to 1 forever
RING_ENU = [(5.0 + e, 5.0 + n) for e, n in [
    (0.0, 0.0), (SIDE_M / 2, 0.0), (SIDE_M, 0.0), (SIDE_M, SIDE_M / 2), (SIDE_M, SIDE_M),
    (SIDE_M / 2, SIDE_M), (0.0, SIDE_M), (0.0, SIDE_M / 2)]]
MID_M = 5.0 + SIDE_M / 2
JUMP_SLOT = len(RING_ENU) + 1


def wp(seq: int, e: float, n: float) -> MissionItem:
    lon, lat = FRAME.to_lonlat(e, n)
    return MissionItem(seq, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_CMD_NAV_WAYPOINT,
                       x=deg_to_e7(float(lat)), y=deg_to_e7(float(lon)), z=0.0)


def ring() -> list[MissionItem]:
    home = MissionItem(0, MAV_FRAME_GLOBAL_INT, MAV_CMD_NAV_WAYPOINT, current=1,
                       x=deg_to_e7(HOME[0]), y=deg_to_e7(HOME[1]), z=HOME[2])
    return [home, *(wp(i + 1, e, n) for i, (e, n) in enumerate(RING_ENU)),
            MissionItem(JUMP_SLOT, MAV_FRAME_MISSION, MAV_CMD_DO_JUMP, param1=1, param2=-1)]


class Ring:
    """The module's SITL, its ground station, and every item reached with where."""

    def __init__(self):
        self.reached: list[tuple[int, float, float]] = []  # (seq, east, north)
        self.lock = threading.Lock()
        self.v = Vehicle(SitlConfig(connect="udpin:127.0.0.1:0", speedup=20, capacity=60),
                         on_reached=self._reached)

    def _reached(self, ev) -> None:  # the SITL's loop thread
        s = self.v.state.body.state
        with self.lock:
            self.reached.append((ev.seq, s.x, s.y))

    def seen(self) -> list[tuple[int, float, float]]:
        with self.lock:
            return list(self.reached)

    def wait_reached(self, seq: int, after: int, timeout_s: float = 20.0):
        """The first time ``seq`` is reached after ``after`` events; (e, n) there."""
        ok = self.v.wait_for(lambda _: any(r[0] == seq for r in self.seen()[after:]),
                             timeout_s)
        assert ok, f"slot {seq} not reached; reached {[r[0] for r in self.seen()[-12:]]}"
        return next((r[1], r[2]) for r in self.seen()[after:] if r[0] == seq)

    def state_now(self):
        """(current slot, next loaded slot, events so far), read at one moment."""
        f = self.v.mission.follower
        return f.current_seq, f.next_loaded_seq, len(self.seen())


@pytest.fixture(scope="module")
def flying():
    r = Ring()
    with r.v:
        link = open_link(f"udpout:127.0.0.1:{r.v.port}")
        try:
            veh = find_autopilot(link, timeout_s=10.0)
            r.link, r.vehicle = link, veh
            r.client = MissionClient(link, veh, deadline=time.monotonic() + 300)
            r.client.upload(ring())
            start_mission(link, veh, ring(), deadline=time.monotonic() + 30)
            yield r
        finally:
            link.close()


def dist(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def test_sitl_do_jump_forever_loops_the_ring(flying):
    n0 = len(flying.seen())
    lap = list(range(1, JUMP_SLOT))
    ok = flying.v.wait_for(lambda _: len(flying.seen()) >= n0 + 3 * len(lap), 40.0)
    assert ok
    seqs = [r[0] for r in flying.seen()[n0:]]
    k = seqs.index(len(lap)) + 1  # after the first end of a lap
    assert seqs[k:k + 2 * len(lap)] == lap * 2  # the jump itself is never "reached"
    assert flying.v.state.mission_state == MissionState.ACTIVE


def slot_ahead(current: int, k: int) -> int:
    """The ring slot ``k`` places after ``current`` (1..8, the jump skipped)."""
    return (current - 1 + k) % len(RING_ENU) + 1


def stored_enu(flying, seq: int):
    it = flying.v.mission.mission[seq]
    e, n = FRAME.to_enu(it.y / 1e7, it.x / 1e7)
    return float(e), float(n)


def test_sitl_partial_write_in_flight_replaces_a_slot_ahead(flying):
    follower = flying.v.mission.follower
    cur, loaded, n0 = flying.state_now()
    s = slot_ahead(cur, 3)
    assert s not in (cur, loaded)
    old = stored_enu(flying, s)
    new = (old[0] + 4.0 * (1 if old[0] < MID_M else -1), old[1])  # 4 m inwards
    res = write_partial(flying.link, [wp(0, *new)], s, vehicle=flying.vehicle)
    assert res.start_seq == s and res.count == 1
    at = flying.wait_reached(s, n0)
    assert dist(at, new) <= 2.5 < dist(at, old)  # reached within WP_RADIUS (2 m) of the new
    assert flying.v.mission.follower is follower  # flown on, not restarted
    back = flying.client.download()
    assert back[s].key() == wp(s, *new).key() and len(back) == JUMP_SLOT + 1


def test_sitl_replacing_the_active_and_the_loaded_next_slot_waits_a_lap(flying):
    # wait for a slot that has just begun, with its next navigation slot right after it
    ok = flying.v.wait_for(lambda v: v.mission.follower.current_seq in range(2, 7)
                           and v.mission.follower.time_on_item_s < 0.5, 20.0)
    assert ok
    cur, loaded, n0 = flying.state_now()
    assert loaded == cur + 1
    old = [stored_enu(flying, cur), stored_enu(flying, loaded)]
    new = [(e + 3.0 if e < MID_M else e - 3.0, n + 3.0 if n < MID_M else n - 3.0)
           for e, n in old]
    flying.client.write_partial([wp(0, *new[0]), wp(0, *new[1])], cur)
    for seq, want in zip((cur, loaded), new, strict=True):
        assert dist(stored_enu(flying, seq), want) < 0.01
    # this lap: both flown as loaded (AP_Mission::replace_cmd: no effect until restarted)
    at_cur = flying.wait_reached(cur, n0)
    at_next = flying.wait_reached(loaded, n0)
    assert dist(at_cur, old[0]) <= 2.5 < dist(at_cur, new[0])
    assert dist(at_next, old[1]) <= 2.5 < dist(at_next, new[1])
    # the next lap: as now stored
    n1 = len(flying.seen())
    at_cur = flying.wait_reached(cur, n1, 30.0)
    at_next = flying.wait_reached(loaded, n1, 30.0)
    assert dist(at_cur, new[0]) <= 2.5 < dist(at_cur, old[0])
    assert dist(at_next, new[1]) <= 2.5 < dist(at_next, old[1])


def test_sitl_mission_current_names_the_slot_flown(flying):
    link = flying.link
    deadline = time.monotonic() + 5.0
    msg = None
    while time.monotonic() < deadline:
        m = link.recv(deadline)
        if m is not None and m.get_type() == "MISSION_CURRENT":
            msg = m
            break
    assert msg is not None
    assert 1 <= msg.seq <= len(RING_ENU) and msg.total == JUMP_SLOT
    assert msg.mission_state == MissionState.ACTIVE


def test_sitl_partial_write_beyond_the_count_is_refused_in_a_sentence(flying):
    before = list(flying.v.mission.mission)
    with pytest.raises(LinkError, match="MAV_MISSION_ERROR"):
        flying.client.write_partial([wp(0, 1.0, 1.0)], JUMP_SLOT + 2)
    assert flying.v.mission.mission == before
