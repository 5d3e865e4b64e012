"""The endless patrol's ring: which mission slots may be written when, so that the vehicle
flies every item of the key's stream once, in order, and never an old one.

Pure: no clock, no link. The driver (protean_mav.mavlink.ring_writer) tells the ring what
the vehicle reports (MISSION_CURRENT) and what each write's MISSION_ACK said; the ring says
what to write next. The fleet (issue 19) reuses it per vehicle.

Terms. The *stream* is the key's endless item sequence (protean_mav.patrol.stream: per lap
a DO_CHANGE_SPEED and the lap's waypoints), numbered n = 0, 1, ... . The vehicle holds a
*ring* of ``slots`` consecutive mission items from ``first_seq`` (1 on ArduPilot, which
keeps home at 0), closed by a MAV_CMD_DO_JUMP at ``jump_seq`` back to ``first_seq``
(repeat -1, for ever: libraries/AP_Mission/AP_Mission.cpp). Stream item n lives in slot
``seq_of(n) = first_seq + n mod slots``. Items [.., ``written``) are *fresh*; behind the
last of them sits the *sentinel* block (``sentinel_len`` items: the on-exhausted action,
ending in one that never completes), so a vehicle that is not refilled flies the fresh
path it has and then does what the sentinel says - never a slot a second time.

A refill moves the sentinel on in two steps:

1. *prepare*: write the new items after the sentinel, and a new sentinel block behind them
   (one MISSION_WRITE_PARTIAL_LIST, two when the range wraps past the ring's end). Those
   slots held items the vehicle has already flown, and it cannot reach them: the sentinel
   stops it first. A lost or half-done write is simply sent again.
2. *commit*: overwrite the old sentinel block with the stream items that belong there.
   Allowed only while the block is neither the item the vehicle flies (MISSION_CURRENT) nor
   the next navigation item after it, which ArduPilot has already loaded
   (``AP_Mission::replace_cmd``: "replacing the current active command will have no effect
   until the command is restarted", libraries/AP_Mission/AP_Mission.cpp; Rover and Copter
   read the next waypoint when they start one, to plan the corner). A commit whose
   acknowledgement was lost left the slot holding either the fresh item or the sentinel:
   both are safe, and the vehicle's next MISSION_CURRENT says which.

Every prepared slot n satisfies n < flying + slots (its previous content is behind the
vehicle), so no write ever touches the item flown, the next navigation item, or a fresh one.
O(1) per decision; tests/test_ring.py checks every property on a fake clock. A ring found
on a vehicle: patrol/resume.py.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Protocol

from ..errors import ProteanError
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_CMD_DO_JUMP, MAV_FRAME_MISSION

__all__ = ["MAV_CMD_DO_JUMP", "Ring", "RingError", "RingLayout", "Write"]


class RingError(ProteanError):
    """The vehicle's mission is not the ring this patrol wrote (or cannot be one)."""


class Stream(Protocol):
    """The items the ring carries, by stream position n >= its ``origin``."""

    def item(self, n: int) -> MissionItem: ...

    def is_nav(self, n: int) -> bool: ...

    def due_s(self, n: int) -> float: ...

    # optional: ``ready_end(upto)``, the stream positions before it may be written now
    # (patrol/stream.py: laps planned off the loop); without it, any position may be.


@dataclass(frozen=True)
class RingLayout:
    """Where the ring sits in the vehicle's mission list."""

    first_seq: int  # the first ring slot (after home and, on a copter, the take-off)
    slots: int  # ring slots, items and sentinel; the DO_JUMP follows them
    sentinel_len: int = 2

    def __post_init__(self):
        if self.first_seq < 0 or self.sentinel_len < 1:
            raise ValueError("a ring starts at a slot >= 0 and has a sentinel")
        if self.slots < self.min_slots(self.sentinel_len):
            raise RingError(
                f"a ring of {self.slots} slots is too small: it needs at least "
                f"{self.min_slots(self.sentinel_len)} (the item flown, the next one the "
                f"autopilot has loaded, {self.sentinel_len} of sentinel and as many to "
                "move it on)")

    @staticmethod
    def min_slots(sentinel_len: int) -> int:
        """The smallest ring that can be refilled at all: the item flown, the next
        navigation item, a commit's worth of fresh items and two sentinel blocks."""
        return 3 * sentinel_len + 3

    @classmethod
    def for_capacity(cls, capacity: int, first_seq: int, sentinel_len: int = 2) -> RingLayout:
        """The largest ring in a vehicle that stores ``capacity`` mission items (home and
        the items before ``first_seq`` included): the slots, then one DO_JUMP."""
        return cls(first_seq, capacity - first_seq - 1, sentinel_len)

    @property
    def jump_seq(self) -> int:
        return self.first_seq + self.slots

    @property
    def count(self) -> int:
        """Mission items on the vehicle: what comes before the ring, the ring, the jump."""
        return self.jump_seq + 1

    def seq_of(self, n: int) -> int:
        return self.first_seq + n % self.slots

    def runs(self, a: int, b: int) -> list[tuple[int, int]]:
        """Stream positions [a, b) as runs (first position, length) of consecutive slots:
        one, or two when the range wraps past the ring's last slot."""
        out = []
        while a < b:
            room = self.slots - a % self.slots
            k = min(room, b - a)
            out.append((a, k))
            a += k
        return out

    def jump_item(self) -> MissionItem:
        """The DO_JUMP that closes the ring: back to ``first_seq``, for ever."""
        return MissionItem(seq=self.jump_seq, frame=MAV_FRAME_MISSION, command=MAV_CMD_DO_JUMP,
                           param1=float(self.first_seq), param2=-1.0)


@dataclass(frozen=True)
class Write:
    """One partial write: ``items`` into slots ``start_seq`` on (each with its seq), the
    stream positions [first_n, first_n + len(items)). ``commit``: it replaces the sentinel."""

    start_seq: int
    items: tuple[MissionItem, ...]
    first_n: int
    commit: bool

    @property
    def end_seq(self) -> int:
        return self.start_seq + len(self.items) - 1


Sentinel = Callable[[int], Sequence[MissionItem]]


class Ring:
    """The ring's state: what is on the vehicle, where it flies, what to write next.

    ``sentinel(b)`` gives the sentinel block that follows fresh item b - 1 (its items'
    seq are set here). ``batch`` is the fewest fresh items a refill writes (the ring
    writes as soon as that many slots behind the vehicle are free, or ``sentinel_len``
    when the lead is below ``low_lead_s`` or at least ``top_up_lead_s``).

    The top-up: on a long leg the vehicle frees a slot a minute or so, fewer than a batch
    before the next zig-zag, and it entered the zig-zag with those slots empty; a link
    that refills more slowly than a zig-zag is flown (20 % loss at 5x: BENCHMARKS.md,
    "Lead at 20 % loss") then has that much less path to spend. With plenty of lead the
    link has time to spare, so the ring is kept full, a couple of slots at a time.

    The commit replaces the sentinel one slot at a time, in order, each write acknowledged
    before the next is sent: slots before ``written + committed`` hold fresh items, the
    ones after it the old sentinel's, and at most the one at ``written + committed`` is
    unsure (``commit_unsure``: sent, not acknowledged). Every item of the sentinel block is
    a sentinel on its own (the last never completes), so a half-done commit is safe."""

    def __init__(self, layout: RingLayout, stream: Stream, sentinel: Sentinel, *,
                 written: int, flying: int, batch: int | None = None,
                 low_lead_s: float = 60.0, top_up_lead_s: float | None = None,
                 commit_margin_s: float = 0.0):
        self.layout = layout
        self.stream = stream
        self.sentinel = sentinel
        S = layout.sentinel_len
        self.batch = max(S, batch if batch is not None else max(S, layout.slots // 4))
        self.low_lead_s = low_lead_s
        self.top_up_lead_s = top_up_lead_s  # None: no top-up
        #: A commit is sent only while the vehicle is this many seconds (of its time) from
        #: the slot: the driver's view of where it flies is a round trip old, and a commit
        #: takes round trips. See ``may_commit``.
        self.commit_margin_s = commit_margin_s
        self.written = written  # fresh items end here; the sentinel block starts here
        self.flying = flying  # stream position of the item the vehicle flies
        self.prepared_to: int | None = None  # a prepare planned: new sentinel at this n
        self._pending: list[Write] = []  # prepare writes not yet acknowledged
        self.committed = 0  # slots of the old sentinel block replaced so far
        self.commit_unsure = False  # the next commit slot was sent and not acknowledged
        self.items_written = 0  # items acknowledged by the vehicle, for progress
        #: the last refill decided was cut short by the stream's ``ready_end`` (a lap not
        #: planned yet): the driver says so when the lead runs low
        self.held_back = False

    # ---- the first upload ------------------------------------------------------------
    @classmethod
    def start(cls, layout: RingLayout, stream: Stream, sentinel: Sentinel,
              **kw) -> tuple[Ring, list[MissionItem]]:
        """A new ring from stream position ``stream.origin`` (0 for a new patrol) and the
        ring's part of the first upload (slots ``first_seq`` .. ``jump_seq``): fresh items
        in every slot but the sentinel's, the sentinel, the DO_JUMP."""
        S = layout.sentinel_len
        n0 = getattr(stream, "origin", 0)
        if n0 % layout.slots:
            raise ValueError("a new ring starts at a stream position in its first slot")
        written = n0 + layout.slots - S
        ring = cls(layout, stream, sentinel, written=written, flying=n0, **kw)
        items = [ring._item(n) for n in range(n0, written)] + ring._block(written)
        items.append(layout.jump_item())
        return ring, items

    def _item(self, n: int) -> MissionItem:
        return replace(self.stream.item(n), seq=self.layout.seq_of(n), current=0)

    def _block(self, b: int) -> list[MissionItem]:
        block = list(self.sentinel(b))
        if len(block) != self.layout.sentinel_len:
            raise ValueError("the sentinel block has the wrong length")
        return [replace(it, seq=self.layout.seq_of(b + k), current=0)
                for k, it in enumerate(block)]

    @property
    def fresh_end(self) -> int:
        """Stream items [.., fresh_end) are on the vehicle (acknowledged)."""
        return self.written + self.committed

    # ---- what the vehicle says -------------------------------------------------------
    def locate(self, seq: int) -> int:
        """The stream position the vehicle flies when it reports MISSION_CURRENT ``seq``:
        the one in its slot at or after the last known position. RingError when no item
        of the ring can be there (a slot outside the ring, or beyond the sentinel)."""
        lay = self.layout
        if not lay.first_seq <= seq < lay.jump_seq:
            raise RingError(f"the vehicle flies item {seq}, outside the ring "
                            f"({lay.first_seq}..{lay.jump_seq - 1}): another mission")
        n = self.flying + (seq - lay.seq_of(self.flying)) % lay.slots
        reach = self.written + lay.sentinel_len
        if self._last_commit_unsure():
            assert self.prepared_to is not None
            reach = self.prepared_to + lay.sentinel_len  # it may have landed: fresh beyond
        if n >= reach:
            raise RingError(f"the vehicle flies item {seq}, beyond the sentinel: the "
                            "mission changed under the patrol")
        return n

    def observe(self, seq: int) -> int:
        """MISSION_CURRENT ``seq``: move on to where the vehicle is; returns its position."""
        self.flying = max(self.flying, self.locate(seq))
        if self.commit_unsure and self.flying > self.fresh_end:
            if self.flying >= self.written + self.layout.sentinel_len:
                self._commit_acked()  # past the block's last item, which never completes
            else:
                self.commit_unsure = False  # past the unsure slot onto the sentinel: moot
        return self.flying

    def _last_commit_unsure(self) -> bool:
        return self.commit_unsure and self.committed == self.layout.sentinel_len - 1

    def unsure_slot(self) -> int | None:
        """The slot to read back (MISSION_REQUEST_INT) to learn whether an unacknowledged
        commit landed: the one the vehicle flies, when that is the unsure one (it holds
        either the stream's item or the sentinel's); else None."""
        if self.commit_unsure and self.flying == self.fresh_end:
            return self.layout.seq_of(self.flying)
        return None

    def read_back(self, item: MissionItem, same: Callable[[MissionItem, MissionItem], bool]
                  ) -> None:
        """The vehicle's item in ``unsure_slot()``: the commit landed when it is the
        stream's item there; when it is the sentinel's, the vehicle flies the sentinel."""
        seq = self.unsure_slot()
        if seq is None or item.seq != seq:
            return
        n = self.flying
        if same(item, self._item(n)):
            self._commit_acked()
        else:
            self.commit_unsure = False  # the old sentinel stands there: exhausted

    @property
    def exhausted(self) -> bool:
        """The vehicle flies an item of the sentinel block."""
        end = self.fresh_end
        return self.flying > end or (self.flying == end and not self.commit_unsure)

    def _next_nav(self, n: int, limit: int) -> int:
        """The first navigation item of the stream after position n and before ``limit``;
        ``limit`` when there is none (the item there is the next one then)."""
        m = n + 1
        while m < limit and not self.stream.is_nav(m):
            m += 1
        return m

    def last_fresh_nav(self) -> int | None:
        m = self.fresh_end - 1
        while m >= self.flying and not self.stream.is_nav(m):
            m -= 1
        return m if m >= self.flying else None

    def lead_s(self, t_s: float) -> float:
        """Seconds of fresh path the vehicle has at mission time ``t_s``: until the last
        fresh navigation item is due (0 when it flies the sentinel)."""
        m = self.last_fresh_nav()
        if m is None or self.exhausted:
            return 0.0
        return max(0.0, self.stream.due_s(m) - t_s)

    # ---- what to write ---------------------------------------------------------------
    def room(self) -> int:
        """Fresh items a prepare could add now: every new slot n < flying + slots."""
        return self.flying + self.layout.slots - self.layout.sentinel_len - self.written

    def may_write_slot(self, n: int) -> bool:
        """Slot of position n (fresh up to it) is neither flown nor the next navigation
        item the autopilot has loaded."""
        return not self.exhausted and self._next_nav(self.flying, n) < n

    def may_commit(self, t_s: float) -> bool:
        """The old sentinel's next slot may be replaced at mission time ``t_s``: it is
        neither flown nor loaded next (``may_write_slot``), and the vehicle reaches it no
        sooner than ``commit_margin_s`` from now (when the last fresh waypoint is due: the
        lead). Without the margin, at 16x in a zig-zag (a slot every 0.08 s of wall time) a
        commit decided two slots ahead could land on the slot already flown, the sentinel's
        RTL, where ArduPilot's ``replace_cmd`` changes nothing until the item restarts."""
        return self.may_write_slot(self.fresh_end) and \
            self.lead_s(t_s) >= self.commit_margin_s

    def next_write(self, t_s: float) -> Write | None:
        """The next partial write to send, or None (nothing to do, or nothing allowed).
        Send it, then call ``acknowledged`` or ``failed`` with it."""
        S = self.layout.sentinel_len
        if self.prepared_to is None:
            if self.exhausted:
                return None
            room = self.room()
            ready_end = getattr(self.stream, "ready_end", None)
            if ready_end is not None:
                ready = ready_end(self.flying + self.layout.slots) - self.written
                self.held_back = ready < room
                room = int(min(room, ready))
            lead = self.lead_s(t_s)
            small_ok = lead < self.low_lead_s or (self.top_up_lead_s is not None
                                                  and lead >= self.top_up_lead_s)
            if room < self.batch and not (small_ok and room >= S):
                return None
            if not self.may_commit(t_s):
                return None  # the sentinel is about to be flown: a refill cannot help
            b = self.written + room
            self.prepared_to = b
            self._pending = self._prepare_writes(self.written + S, b)
        if self._pending:
            return self._pending[0]
        n = self.fresh_end
        if not self.may_commit(t_s):
            return None  # too late: MISSION_CURRENT (or a read-back) will tell
        return Write(self.layout.seq_of(n), (self._item(n),), n, True)

    def _prepare_writes(self, a: int, b: int) -> list[Write]:
        """Stream items [a, b) and the sentinel block at b, as runs of consecutive slots."""
        S = self.layout.sentinel_len
        block = self._block(b)
        writes = []
        for first, k in self.layout.runs(a, b + S):
            items = tuple(self._item(m) if m < b else block[m - b]
                          for m in range(first, first + k))
            writes.append(Write(self.layout.seq_of(first), items, first, False))
        return writes

    def acknowledged(self, w: Write) -> None:
        """The vehicle acknowledged ``w`` (MISSION_ACK accepted)."""
        self.items_written += len(w.items)
        if not w.commit:
            if self._pending and self._pending[0] == w:
                self._pending.pop(0)
            return
        if w.first_n == self.fresh_end:
            self._commit_acked()

    def failed(self, w: Write) -> None:
        """``w`` got no acceptance (timeout, refused, link lost): a prepare is sent again
        (its slots cannot be reached); a commit may or may not have landed."""
        if w.commit and w.first_n == self.fresh_end:
            self.commit_unsure = True

    def _commit_acked(self) -> None:
        assert self.prepared_to is not None
        self.commit_unsure = False
        self.committed += 1
        if self.committed == self.layout.sentinel_len:
            self.written = self.prepared_to
            self.prepared_to = None
            self.committed = 0
            self._pending = []
