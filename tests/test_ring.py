"""The ring logic (protean_mav.patrol.ring) on a fake clock, no sockets.

A fake autopilot stores the mission slot by slot as ArduPilot does (each item of a partial
write replaces its slot as it arrives; a lost write stops part-way; a lost acknowledgement
hides a write that landed), flies navigation items one after the other, runs DO items
through, follows the DO_JUMP, and when it starts a navigation item loads the next one
(AP_Mission): the writer must never write the item flown nor that loaded next one. For
arbitrary refill timing, loss and a writer that stops for good, every item the vehicle
flies is the stream's next, none twice, and a vehicle not refilled ends in the sentinel.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ring_fakes import FIRST, LOITER, Synthetic, sentinel

from protean_mav.mission.items import MissionItem
from protean_mav.mission.mavlink_enums import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
)
from protean_mav.patrol.resume import resume
from protean_mav.patrol.ring import MAV_CMD_DO_JUMP, Ring, RingError, RingLayout, Write


def same(a: MissionItem, b: MissionItem) -> bool:
    return (a.command, a.x, a.y, a.param1, a.param2) == (b.command, b.x, b.y, b.param1, b.param2)


@dataclass
class FakeAutopilot:
    """ArduPilot's AP_Mission as far as the ring needs it."""

    slots: dict[int, MissionItem]
    current: int = FIRST  # the navigation item flown (MISSION_CURRENT)
    loaded_next: int | None = None  # the next navigation item, read when current started
    flown: list[MissionItem] = field(default_factory=list)
    stopped: bool = False  # flying a sentinel that never completes
    rtl: bool = False

    def __post_init__(self):
        self.current = self._nav_from(FIRST)
        self._start()

    def _nav_from(self, seq: int) -> int:
        """The first navigation item at or after ``seq``, running DO items and jumps."""
        for _ in range(3 * len(self.slots)):
            it = self.slots[seq]
            if it.command == MAV_CMD_DO_JUMP:
                seq = int(it.param1)
                continue
            if it.command == MAV_CMD_DO_CHANGE_SPEED:
                seq += 1
                continue
            return seq
        raise AssertionError("no navigation item in the mission")

    def _start(self) -> None:
        it = self.slots[self.current]
        self.flown.append(it)
        if it.command == LOITER:
            self.stopped = True
        self.rtl = self.rtl or it.command == MAV_CMD_NAV_RETURN_TO_LAUNCH
        self.loaded_next = self._nav_from(self.current + 1) if not self.stopped else None

    def complete(self) -> None:
        """The current navigation item is done: on to the next (read from storage now)."""
        if self.stopped:
            return
        self.current = self._nav_from(self.current + 1)
        self._start()

    def write(self, w: Write, lost_after: int | None) -> bool:
        """A partial write: its items land one by one; ``lost_after`` of them, then the
        link fails (None: all land). Returns whether the MISSION_ACK came back."""
        assert w.start_seq >= FIRST and w.end_seq < max(self.slots)  # never home, never the jump
        for k, it in enumerate(w.items):
            if lost_after is not None and k >= lost_after:
                return False
            seq = w.start_seq + k
            assert it.seq == seq
            assert seq != self.current, f"wrote slot {seq}, the item being flown"
            assert seq != self.loaded_next, f"wrote slot {seq}, the next item already loaded"
            self.slots[seq] = it
        return lost_after is None


def new_ring(slots: int, batch=None, low_lead_s=5.0, origin=0, top_up_lead_s=None):
    layout = RingLayout(FIRST, slots)
    ring, items = Ring.start(layout, Synthetic(origin), sentinel, batch=batch,
                             low_lead_s=low_lead_s, top_up_lead_s=top_up_lead_s)
    mission = {0: MissionItem(seq=0, frame=0, command=MAV_CMD_NAV_WAYPOINT)}
    mission.update({it.seq: it for it in items})
    assert max(mission) == layout.jump_seq and mission[layout.jump_seq].command == MAV_CMD_DO_JUMP
    return ring, FakeAutopilot(mission)


def expected_flight(flown: list[MissionItem], origin: int = 0) -> None:
    """The flown navigation items are the stream's next ones, in order, none twice, then at
    most the sentinel."""
    s = Synthetic()
    navs = [n for n in range(origin, origin + 2 * len(flown) + 10) if s.is_nav(n)]
    for k, it in enumerate(flown):
        if it.command in (MAV_CMD_NAV_RETURN_TO_LAUNCH, LOITER):
            rest = flown[k:]
            assert [i.command for i in rest] in ([MAV_CMD_NAV_RETURN_TO_LAUNCH, LOITER],
                                                  [MAV_CMD_NAV_RETURN_TO_LAUNCH], [LOITER]), rest
            return
        assert same(it, s.item(navs[k])), (k, it, navs[k])


def drive(ring: Ring, ap: FakeAutopilot, events, refill_stops_at=None) -> int:
    """Run the fake clock through ``events``: each (vehicle steps, writer turns, loss
    pattern). Returns the steps taken."""
    t = 0.0
    steps = 0
    for vehicle_steps, writer_turns, losses in events:
        for _ in range(vehicle_steps):
            ap.complete()
            t += 1.0
            steps += 1
        if refill_stops_at is not None and steps >= refill_stops_at:
            continue
        ring.observe(ap.current)
        if ring.unsure_slot() is not None:  # read the slot back, as the driver does
            ring.read_back(ap.slots[ring.unsure_slot()], same)
        for turn in range(writer_turns):
            w = ring.next_write(t)
            if w is None:
                break
            lost = losses[turn % len(losses)] if losses else None
            if lost is not None:
                lost = min(lost, len(w.items))
            ok = ap.write(w, lost)
            # a lost acknowledgement: the write landed but the writer does not know
            if ok and losses and losses[(turn + 1) % len(losses)] == 0:
                ok = False
            (ring.acknowledged if ok else ring.failed)(w)
            ring.observe(ap.current)
    return steps


loss = st.one_of(st.none(), st.integers(0, 6))
events = st.lists(st.tuples(st.integers(0, 12), st.integers(0, 4), st.lists(loss, max_size=4)),
                  min_size=1, max_size=60)


@settings(max_examples=150, deadline=None)
@given(slots=st.integers(RingLayout.min_slots(2), 40), batch=st.one_of(st.none(),
       st.integers(1, 12)), ev=events, top_up=st.one_of(st.none(), st.floats(0.0, 40.0)))
def test_every_flown_item_is_the_next_none_twice(slots, batch, ev, top_up):
    ring, ap = new_ring(slots, batch, top_up_lead_s=top_up)
    drive(ring, ap, ev)
    expected_flight(ap.flown)
    if ap.stopped:
        ring.observe(ap.current)
        assert ring.exhausted or ring.commit_unsure


@settings(max_examples=80, deadline=None)
@given(slots=st.integers(RingLayout.min_slots(2), 30), ev=events,
       stop=st.integers(0, 200))
def test_a_writer_that_stops_leaves_the_vehicle_in_the_sentinel(slots, ev, stop):
    """The ground station dies at any moment: the vehicle flies the fresh path it has, then
    the sentinel (RTL, then loiter for ever), never an old slot."""
    ring, ap = new_ring(slots)
    drive(ring, ap, ev, refill_stops_at=stop)
    for _ in range(3 * slots):
        ap.complete()
    assert ap.stopped  # on the loiter that ends the block (the RTL may have been committed over)
    expected_flight(ap.flown)


def test_steady_refills_keep_the_lead():
    """Refilled every step without loss, a 20-slot ring never runs dry over 500 items, and
    keeps at least (slots - sentinel - batch - 2) items of fresh path ahead."""
    ring, ap = new_ring(20, batch=4)
    low = []
    for step in range(500):
        ap.complete()
        ring.observe(ap.current)
        while (w := ring.next_write(float(step))) is not None:
            assert ap.write(w, None)
            ring.acknowledged(w)
            ring.observe(ap.current)
        low.append(ring.written - ring.flying)
    expected_flight(ap.flown)
    assert not ap.stopped and min(low[5:]) >= 20 - 2 - 4 - 2
    assert ring.items_written > 500


def test_a_ring_with_lead_to_spare_is_topped_up():
    """With ``top_up_lead_s`` of fresh path or more, a sentinel's worth of free slots is
    refilled at once (a long leg frees fewer than a batch before the next zig-zag); below
    it the ring waits for a batch, as without the top-up."""
    for top_up, expect in ((None, None), (10.0, 2), (30.0, None)):
        ring, ap = new_ring(24, batch=8, top_up_lead_s=top_up)
        for _ in range(3):  # two waypoints and a speed item flown: 2 slots free
            ap.complete()
        ring.observe(ap.current)
        assert ring.room() >= 2 and ring.room() < 8 and 10.0 <= ring.lead_s(3.0) < 30.0
        w = ring.next_write(3.0)
        got = None if w is None else ring.prepared_to - ring.written
        assert got == expect or (expect is not None and got >= expect), (top_up, got)


def test_lead_and_exhaustion():
    ring, ap = new_ring(12)
    assert ring.lead_s(0.0) == pytest.approx(ring.stream.due_s(ring.last_fresh_nav()))
    for _ in range(30):
        ap.complete()
    ring.observe(ap.current)
    assert ring.exhausted and ring.lead_s(5.0) == 0.0 and ring.next_write(5.0) is None


def test_resume_finds_the_ring_and_refuses_another_mission():
    ring, ap = new_ring(16, batch=3)
    drive(ring, ap, [(5, 3, []), (4, 3, [2, None]), (7, 3, [])])
    ring.observe(ap.current)
    stored = [ap.slots[s] for s in range(len(ap.slots))]
    n0 = ring.flying
    again = resume(ring.layout, Synthetic(origin=n0), sentinel, ap.current, stored, same)
    assert again.flying == n0
    assert again.written == ring.written or (ring.commit_unsure or ring.prepared_to)
    # carry on from there: still the stream's next items, none twice
    drive(again, ap, [(6, 4, [])] * 20)
    expected_flight(ap.flown)
    # a waypoint changed by someone else
    bad = list(stored)
    k = ring.layout.seq_of(n0 + 1)
    bad[k] = replace(bad[k], x=bad[k].x + 1)
    with pytest.raises(RingError, match="not the key's next item"):
        resume(ring.layout, Synthetic(origin=n0), sentinel, ring.layout.seq_of(n0), bad, same)
    with pytest.raises(RingError, match="DO_JUMP"):
        resume(ring.layout, Synthetic(origin=n0), sentinel, ring.layout.seq_of(n0),
               stored[:-1] + [replace(stored[-1], param1=3.0)], same)
    with pytest.raises(RingError, match="holds"):
        resume(ring.layout, Synthetic(origin=n0), sentinel, ring.layout.seq_of(n0),
               stored[:-2], same)


def test_locate_refuses_slots_outside_or_beyond_the_sentinel():
    ring, ap = new_ring(12)
    with pytest.raises(RingError, match="outside the ring"):
        ring.observe(0)
    with pytest.raises(RingError, match="outside the ring"):
        ring.observe(ring.layout.jump_seq)
    # the slot after the sentinel block (one the vehicle has flown) cannot be flown again
    for _ in range(4):
        ap.complete()
    ring.observe(ap.current)
    beyond = ring.layout.seq_of(ring.written + 2)
    with pytest.raises(RingError, match="beyond the sentinel"):
        ring.observe(beyond)


def test_too_small_a_ring_is_one_line():
    with pytest.raises(RingError, match="too small"):
        RingLayout.for_capacity(8, FIRST)
    lay = RingLayout.for_capacity(60, FIRST)
    assert lay.slots == 58 and lay.jump_seq == 59 and lay.count == 60
    assert lay.runs(55, 62) == [(55, 3), (58, 4)]


@settings(max_examples=80, deadline=None)
@given(slots=st.integers(RingLayout.min_slots(2), 30), before=events, after=events)
def test_resume_at_any_moment_carries_on_without_a_repeat(slots, before, after):
    """The ground station dies at any moment (a write half-done, a commit unacknowledged)
    and a new one resumes from MISSION_CURRENT and the ring read back, knowing only where
    the current item is in the stream (the key's timetable says that): still every flown
    item is the stream's next, none twice."""
    ring, ap = new_ring(slots)
    drive(ring, ap, before)
    cur = ap.slots[ap.current]
    if cur.command != MAV_CMD_NAV_WAYPOINT:
        return  # it flies the sentinel: nothing to resume (the driver says so)
    n0 = cur.x - 473_900_000
    stored = [ap.slots[s] for s in range(len(ap.slots))]
    again = resume(ring.layout, Synthetic(origin=n0), sentinel, ap.current, stored, same)
    drive(again, ap, after)
    expected_flight(ap.flown)


# ---- the ground station SIGKILLed at the worst moments (issue 17), then resumed ----------
def _killed(ring: Ring, ap: FakeAutopilot, after_s: int, resumed: bool) -> None:
    """The old writer is gone. Left alone (``resumed`` False) the vehicle flies its fresh
    path and stops in the sentinel; resumed (from MISSION_CURRENT and the ring read back, as
    `patrol --resume` does), the new writer carries on. Either way every flown item is the
    stream's next, none twice."""
    for _ in range(after_s):
        ap.complete()
    if not resumed:
        for _ in range(3 * ring.layout.slots):
            ap.complete()
        expected_flight(ap.flown)
        assert ap.stopped, "the sentinel holds the vehicle"
        return
    cur = ap.slots[ap.current]
    assert cur.command == MAV_CMD_NAV_WAYPOINT, "resumed within the lead"
    stored = [ap.slots[s] for s in range(len(ap.slots))]
    again = resume(ring.layout, Synthetic(origin=cur.x - 473_900_000), sentinel, ap.current,
                   stored, same)
    drive(again, ap, [(3, 4, [])] * 40)
    expected_flight(ap.flown)
    assert not ap.stopped and again.items_written > 40


def _until(ring: Ring, ap: FakeAutopilot, pred) -> Write:
    """Fly and refill (no loss) until the ring's next write satisfies ``pred``."""
    t = 0.0
    for _ in range(2000):
        w = ring.next_write(t)
        if w is not None and pred(w):
            return w
        if w is None:
            ap.complete()
            t += 1.0
            ring.observe(ap.current)
        else:
            assert ap.write(w, None)
            ring.acknowledged(w)
    raise AssertionError("no such write")


@pytest.mark.parametrize("resumed", [False, True])
def test_sigkill_mid_prepare(resumed):
    """Killed between MISSION_WRITE_PARTIAL_LIST and the last item of a refill's prepare
    (k of its items stored, no MISSION_ACK): the half-written slots lie beyond the
    sentinel, which still stands; a resume finds the sentinel and writes them again."""
    for k in range(0, 6):
        ring, ap = new_ring(20, batch=6)
        w = _until(ring, ap, lambda w: not w.commit and len(w.items) >= 6)
        assert not ap.write(w, k)  # k items land, then the ground station is gone
        _killed(ring, ap, 2, resumed)


@pytest.mark.parametrize("landed", [False, True])
@pytest.mark.parametrize("resumed", [False, True])
def test_sigkill_mid_commit(landed, resumed):
    """Killed while a commit (the old sentinel's slot replaced) was in flight: the item
    landed without its acknowledgement, or not at all; both leave a safe ring."""
    ring, ap = new_ring(20, batch=4)
    w = _until(ring, ap, lambda w: w.commit)
    ap.write(w, None if landed else 0)
    _killed(ring, ap, 1, resumed)


@pytest.mark.parametrize("resumed", [False, True])
def test_sigkill_at_the_wrap(resumed):
    """Killed just as the vehicle took the DO_JUMP back to the ring's first slot (the last
    slot flown, MISSION_CURRENT the first): the resume finds the stream position in the
    first slot, one ring on from where it began."""
    ring, ap = new_ring(20, batch=4)
    last = ring.layout.jump_seq - 1
    was = ap.current
    for _ in range(400):
        while (w := ring.next_write(float(ring.flying))) is not None:  # refills, no loss
            assert ap.write(w, None)
            ring.acknowledged(w)
        if was == last and ap.current == FIRST:
            break
        was = ap.current
        ap.complete()
        ring.observe(ap.current)
    assert was == last and ap.current == FIRST and ring.flying >= ring.layout.slots
    _killed(ring, ap, 0, resumed)


def _late_writer(ring: Ring, ap: FakeAutopilot, lag: int) -> None:
    """A writer whose view of the vehicle is ``lag`` items old when its write lands (the
    write's round trips), one write every other item: it falls behind, and near the
    sentinel it commits slots the vehicle reaches before the write does."""
    for step in range(200):
        ap.complete()
        if step % 2:
            continue
        ring.observe(ap.current)
        w = ring.next_write(float(ring.flying))  # Synthetic: item n is due at n s
        if w is None:
            continue
        for _ in range(lag):
            ap.complete()
        assert ap.write(w, None)
        ring.acknowledged(w)


def test_a_commit_keeps_a_margin_from_the_vehicle():
    """The driver's view of the vehicle is a round trip old (at 16x in a zig-zag, several
    slots): a commit needs ``commit_margin_s`` of lead, so it never lands on the slot
    flown or the one loaded next; without the margin the fake autopilot catches one."""
    ring, ap = new_ring(12, batch=3, low_lead_s=100.0)
    ring.commit_margin_s = 4.0
    _late_writer(ring, ap, lag=2)
    expected_flight(ap.flown)
    ring, ap = new_ring(12, batch=3, low_lead_s=100.0)
    with pytest.raises(AssertionError, match="wrote slot"):
        _late_writer(ring, ap, lag=2)
