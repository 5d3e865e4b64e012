"""The patrol's read-back of a slot whose commit went unacknowledged (ring_writer.PatrolRun).

When the acknowledgement of a commit is lost and the vehicle arrives at that slot, the slot
holds either the stream's item (the commit landed) or the old sentinel's. A vehicle holding
on the sentinel sends no new MISSION_CURRENT, so the patrol must ask: it sends a lone
MISSION_REQUEST_INT for the slot and learns from the answer whether the vehicle flies fresh
path or is exhausted. Before this, it waited for ever (lead 0, the lag growing past 135 s,
in bench_patrol_radio's 16- and 12-slot rings at 30 % loss). Real messages (pymavlink
frames), the real Ring; the link is a recorder, time is monkeypatched.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pytest
from mission_wire import GCS, VEHICLE, Side, on_wire
from ring_fakes import FIRST, Synthetic, sentinel

from protean_mav.mavlink import ring_writer
from protean_mav.mavlink.mission_protocol import codec
from protean_mav.mavlink.ring_writer import PatrolRun
from protean_mav.patrol.ring import Ring, RingLayout


class Recorder:
    def __init__(self):
        self.sent = []

    def send(self, msg):
        self.sent.append(on_wire(Side(GCS), msg))


def _unsure_run(monkeypatch):
    """A PatrolRun whose ring has an unacknowledged commit at the slot the vehicle flies."""
    ring, _ = Ring.start(RingLayout(FIRST, 20), Synthetic(), sentinel)
    t_s = 0.0
    while not ring.commit_unsure:  # the vehicle flies on; the first commit's ack is lost
        w = ring.next_write(t_s)
        if w is None:
            ring.observe(ring.layout.seq_of(ring.flying + 1))
            t_s = float(ring.flying)
        elif w.commit:
            ring.failed(w)
        else:
            ring.acknowledged(w)
    while ring.flying < ring.fresh_end:  # ... and reaches the commit's slot
        ring.observe(ring.layout.seq_of(ring.flying + 1))
    run = PatrolRun.__new__(PatrolRun)  # the loop's state the read-back uses, no link
    run.ring, run.writer, run.lost, run._next_read_back = ring, None, False, 0.0
    run.link = SimpleNamespace(mav=Recorder())
    run.clock = SimpleNamespace(rate=None)  # the vehicle clock's rate: real time
    run._current_seen, run.lags = True, [(0.0, 0.0)]  # the loop has heard the vehicle
    run.vehicle = SimpleNamespace(system_id=VEHICLE[0], component_id=VEHICLE[1])
    clock = [100.0]
    monkeypatch.setattr(ring_writer.time, "monotonic", lambda: clock[0])
    return run, ring, clock


def _answer(ring: Ring, item):
    seq = ring.unsure_slot()
    msg = codec.item_message(replace(item, seq=seq), GCS)
    return on_wire(Side(VEHICLE), msg)


@pytest.mark.parametrize("landed", [True, False])
def test_an_unacknowledged_commit_is_read_back(monkeypatch, landed):
    run, ring, clock = _unsure_run(monkeypatch)
    slot = ring.unsure_slot()
    assert slot is not None and not ring.exhausted
    run._next_write()
    asks = [m for m in run.link.mav.sent if m.get_type() == "MISSION_REQUEST_INT"]
    assert [(m.seq, m.target_system, m.mission_type) for m in asks] == [(slot, VEHICLE[0], 0)]
    run._next_write()  # asked again only after READ_BACK_S (a lost answer)
    assert len(run.link.mav.sent) == 1
    clock[0] += ring_writer.READ_BACK_S
    run._next_write()
    assert len(run.link.mav.sent) == 2
    fresh_end = ring.fresh_end
    if landed:  # the stream's item stands in the slot: the commit landed
        run.handle(_answer(ring, ring._item(ring.flying)))
        assert not ring.commit_unsure and ring.fresh_end == fresh_end + 1
        assert not ring.exhausted
    else:  # the old sentinel's: the vehicle holds on it, the patrol is told so
        run.handle(_answer(ring, ring._block(ring.written)[ring.committed]))
        assert not ring.commit_unsure and ring.exhausted
    assert ring.unsure_slot() is None  # nothing more to ask: the writes go on


def test_an_answer_for_another_slot_changes_nothing(monkeypatch):
    run, ring, _ = _unsure_run(monkeypatch)
    slot = ring.unsure_slot()
    item = ring._item(ring.flying)
    other = codec.item_message(replace(item, seq=slot + 1), GCS)
    run.handle(on_wire(Side(VEHICLE), other))
    assert ring.commit_unsure and ring.unsure_slot() == slot


def test_no_write_before_the_loop_has_heard_the_vehicle(monkeypatch):
    """A resumed ring places the vehicle where it was when the ring was read back, seconds
    ago, and the mission time is 0 before the first fix: nothing is written until this
    loop has heard a MISSION_CURRENT and a fix (a commit decided earlier landed on the
    sentinel the vehicle already held on, bench_patrol_kill)."""
    run, ring, _ = _unsure_run(monkeypatch)
    run._current_seen = False
    run._next_write()
    assert run.link.mav.sent == []
    run._current_seen, run.lags = True, []
    run._next_write()
    assert run.link.mav.sent == []
    run.lags = [(0.0, 0.0)]
    run._next_write()
    assert len(run.link.mav.sent) == 1  # now the read-back goes out
