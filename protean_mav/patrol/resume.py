"""A ring found on a vehicle that already patrols (after a crash of the ground station, a
reboot, a link loss): rebuilt from MISSION_CURRENT and the mission read back, or refused
when it is not this patrol's. Pure; the rules are patrol/ring.py's."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_CMD_DO_JUMP
from .ring import Ring, RingError, RingLayout, Sentinel, Stream


def resume(layout: RingLayout, stream: Stream, sentinel: Sentinel, current_seq: int,
           stored: Sequence[MissionItem], same: Callable[[MissionItem, MissionItem], bool],
           **kw) -> Ring:
    """A ring on a vehicle that already patrols, from MISSION_CURRENT and its mission read
    back (``stored``, indexed by seq). ``stream.origin`` must be the stream position of
    the item in slot ``current_seq`` (the driver finds it from the key's timetable). From
    there the slots must hold the stream's items, in order, up to a sentinel block, and
    the DO_JUMP must close the ring; anything else is someone else's mission, or one that
    changed under the patrol: RingError, and nothing is written."""
    if len(stored) != layout.count:
        raise RingError(f"the vehicle holds {len(stored)} items; this patrol's ring has "
                        f"{layout.count}")
    jump = stored[layout.jump_seq]
    if (jump.command != MAV_CMD_DO_JUMP or int(jump.param1) != layout.first_seq
            or int(jump.param2) != -1):
        raise RingError(f"item {layout.jump_seq} is not the ring's DO_JUMP back to "
                        f"{layout.first_seq}")
    n0 = getattr(stream, "origin", 0)
    if layout.seq_of(n0) != current_seq:
        raise ValueError("the stream's origin is not in the current slot")
    S = layout.sentinel_len
    lay = layout

    def holds_stream(n: int) -> bool:
        have = stored[lay.seq_of(n)]
        return same(have, replace(stream.item(n), seq=have.seq))

    def block_from(b: int, k: int) -> bool:
        """Slots of positions b + k .. b + S - 1 hold the sentinel block of b from its k-th."""
        block = list(sentinel(b))
        return all(same(stored[lay.seq_of(b + j)], replace(block[j], seq=lay.seq_of(b + j)))
                   for j in range(k, S))

    n = n0
    while n < n0 + lay.slots - 1 and not any(block_from(n - k, k) for k in range(S)):
        if not holds_stream(n):
            have = stored[lay.seq_of(n)]
            raise RingError(f"item {have.seq} is not the key's next item: another mission, "
                            "or the ring changed under the patrol")
        n += 1
    k = next((k for k in range(S) if block_from(n - k, k)), None)
    if k is None:
        raise RingError("the ring has no sentinel behind its fresh items: it is not this "
                        "patrol's")
    if k == 0:
        return Ring(layout, stream, sentinel, written=n, flying=n0, **kw)
    # A commit stopped part-way (its first k slots replaced): its prepare was complete, so
    # the prepared items follow the rest of the old block, up to the new sentinel.
    written = n - k
    b = written + S
    while b < n0 + lay.slots - S + 1 and not block_from(b, 0):
        if not holds_stream(b):
            raise RingError(f"item {lay.seq_of(b)} is not the key's next item: the ring "
                            "changed under the patrol")
        b += 1
    if not block_from(b, 0):
        raise RingError("the ring's refill is incomplete: it is not this patrol's")
    ring = Ring(layout, stream, sentinel, written=written, flying=n0, **kw)
    ring.prepared_to, ring.committed = b, k
    return ring
