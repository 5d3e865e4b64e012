"""The endless patrol's ring as it first reaches the vehicle: sized (``--slots``, or the
fewest items a ring needs asked first, then the upload's NO_SPACE bisection), uploaded whole
(home, take-off for a copter, fresh items, sentinel, DO_JUMP), or read back from a vehicle
already patrolling and matched to the key's stream (``--resume``). The loop that refills it
is ``ring_writer.PatrolRun``; the ring's rules are ``protean_mav.patrol``.
"""

from __future__ import annotations

import time
from dataclasses import replace

from ..errors import LinkError
from ..mission.items import MissionItem, home_item
from ..mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from ..patrol.resume import resume
from ..patrol.ring import Ring, RingError, RingLayout
from ..patrol.stream import KeyStream, StreamPos, first_ring_seq, sentinel_factory, takeoff_item
from .mission_client import MissionClient
from .mission_protocol.client import Upload
from .ring_writer import PatrolOptions, same_item, say

#: Slots a ring is sized for when neither --slots nor the vehicle says less (the upload's
#: NO_SPACE answer bisects down to what it accepts).
DEFAULT_CAPACITY = 700
#: The least fresh path (seconds) a ring must hold to be worth flying.
MIN_LEAD_S = 30.0
#: With this much fresh path (seconds) or more the ring is topped up as soon as a sentinel's
#: worth of slots is free, not a batch (``Ring``'s top-up): more than a zig-zag's worth of
#: a ring of the campus patrol's 58 slots (~70 s), so the vehicle is on or before a long leg.
TOP_UP_LEAD_S = 90.0


def home_of(replay) -> MissionItem:
    return home_item(replay.patrol.home_lonlat, 0.0)


def ring_layout(vehicle, capacity: int) -> RingLayout:
    """The largest ring in ``capacity`` items after home (ArduPilot's item 0) and a
    copter's take-off."""
    return RingLayout.for_capacity(capacity, first_ring_seq(vehicle))


def before_ring(replay, vehicle) -> list[MissionItem]:
    """The items before the ring's first slot: home (ArduPilot), a copter's take-off."""
    return ([home_of(replay)] if vehicle.home_is_item0 else []) + \
        ([takeoff_item(replay.patrol)] if vehicle.is_copter else [])


def check_lead(ring: Ring) -> None:
    """A ring that holds less than MIN_LEAD_S of fresh path cannot keep ahead of the vehicle
    (one leg's lookahead and the refill's round trips)."""
    lead = ring.lead_s(0.0)
    if lead < MIN_LEAD_S:
        raise RingError(
            f"a ring of {ring.layout.slots} slots holds {lead:.0f} s of path; the patrol "
            f"needs at least {MIN_LEAD_S:.0f} s ahead of the vehicle: give more --slots "
            "(or a vehicle with more mission storage)")


def find_origin(replay, item: MissionItem, t_s: float) -> StreamPos:
    """Where in the key's stream (lap, k) the vehicle's current item is, searched in the laps
    around mission time ``t_s``; RingError when it is none of the key's items there."""
    patrol = replay.patrol
    L = patrol.lap_number(t_s)
    for lap in (L, L - 1, L + 1, L - 2, L + 2):
        if lap < 0:
            continue
        for k, it in enumerate(patrol.lap_items(lap)):
            if same_item(item, it):
                return StreamPos(lap, k)
    raise RingError(f"the vehicle flies item {item.seq}, which is not one of this key's items "
                    f"around t = {t_s:.0f} s: another mission, or another key's patrol")


def stream_at(replay, origin_n: int, pos: StreamPos) -> KeyStream:
    return KeyStream(replay.patrol, origin=origin_n, at=pos)


def new_ring(replay, vehicle, capacity: int, options: PatrolOptions) -> tuple[Ring, list]:
    layout = ring_layout(vehicle, capacity)
    stream = KeyStream(replay.patrol)
    ring, items = Ring.start(layout, stream, sentinel_factory(stream, options.on_exhausted,
                                                               home_of(replay)),
                             batch=options.batch, top_up_lead_s=TOP_UP_LEAD_S)
    check_lead(ring)
    head = [replace(it, seq=k) for k, it in enumerate(before_ring(replay, vehicle))]
    return ring, head + items


def upload_ring(client: MissionClient, replay, vehicle, options: PatrolOptions) -> Ring:
    """Upload the first ring, sized to --slots or to what the vehicle accepts."""
    capacity = options.slots + first_ring_seq(vehicle) + 1 if options.slots else \
        DEFAULT_CAPACITY
    ring, items = new_ring(replay, vehicle, capacity, options)
    least = None if options.slots else least_capacity(replay, vehicle, options, capacity)
    machine = Upload(items, least=least, **client._kw(MAV_MISSION_TYPE_MISSION, None))
    try:
        client._run(machine)
    except LinkError as exc:
        if machine.capacity == 0:
            raise RingError(f"the vehicle stores fewer than {least} mission items, the fewest "
                            f"a ring with {MIN_LEAD_S:.0f} s of path ahead needs here "
                            "(nothing was written)") from exc
        if options.slots or not machine.capacity:
            raise
        ring, items = new_ring(replay, vehicle, machine.capacity, options)  # first: one line
        say(f"the vehicle stores at most {machine.capacity} mission items: ring of "
            f"{machine.capacity - first_ring_seq(vehicle) - 1} slots")
        client.upload(items)
    return ring


def least_capacity(replay, vehicle, options: PatrolOptions, most: int) -> int:
    """The fewest mission items (the ring, what precedes it, the jump) that make a ring
    ``new_ring`` accepts (large enough, MIN_LEAD_S of path at the start): asked of the
    vehicle first, so that one too small is told so before anything is written."""
    def fits(c: int) -> bool:
        try:
            new_ring(replay, vehicle, c, options)
        except RingError:
            return False
        return True

    lo, hi = 1, most
    while lo < hi:  # the lead grows with the slots
        mid = (lo + hi) // 2
        if fits(mid):
            hi = mid
        else:
            lo = mid + 1
    return lo


def resume_ring(stored: list[MissionItem], link, vehicle, replay, options: PatrolOptions,
                clock, deadline: float) -> Ring:
    """The ring of a vehicle already patrolling (``stored``: its mission, read back just
    before), checked against the key. A resume must start within the vehicle's lead, so
    the mission is read once (it was read twice: 1-3 s more under load, and at a loss)."""
    current = None
    t_s = None
    while (current is None or t_s is None) and time.monotonic() < deadline:
        msg = link.recv(min(deadline, time.monotonic() + 0.5))
        if msg is None or msg.get_srcSystem() != vehicle.system_id:
            continue
        if msg.get_type() == "MISSION_CURRENT":
            current = int(msg.seq)
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            reading = clock.at(msg.time_boot_ms)
            t_s = None if reading is None else reading.t_s
    if current is None or t_s is None:
        raise LinkError(f"{vehicle.describe()} did not report its current item and clock")
    if not 0 <= current < len(stored):
        raise RingError(f"the vehicle's current item {current} is not in its mission")
    pos = find_origin(replay, stored[current], t_s)
    first = first_ring_seq(vehicle)
    layout = RingLayout(first, len(stored) - first - 1)
    n0 = current - first  # a stream position in the current slot
    stream = stream_at(replay, n0, pos)
    ring = resume(layout, stream, sentinel_factory(stream, options.on_exhausted,
                                                   home_of(replay)),
                  current, stored, same_item, batch=options.batch,
                  top_up_lead_s=TOP_UP_LEAD_S)
    return ring
