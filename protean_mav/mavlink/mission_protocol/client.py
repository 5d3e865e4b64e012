"""The ground station's side of the mission protocol, sans-IO: upload, partial write,
download, clear.

The protocol (mavlink.io, "Mission Protocol") is driven by the vehicle: we announce
MISSION_COUNT, the vehicle asks for each item with MISSION_REQUEST_INT (or the deprecated
MISSION_REQUEST), and ends with MISSION_ACK. Over a lossy radio any of these can vanish,
so an ``Upload``

* answers requests in whatever order and however often they come,
* on silence re-sends what the vehicle has not answered yet (MISSION_COUNT before the
  first request, otherwise the item last asked for), with the adaptive ``RoundTripTimer``
  and a bounded number of consecutive retries (larger while the vehicle's heartbeat or
  telemetry still arrives, so random loss is not taken for a lost link),
* turns every MISSION_ACK error into a sentence, and for NO_SPACE asks the vehicle how
  many items it can hold (bisection over MISSION_COUNT, each probe cancelled at once),
* when the final MISSION_ACK is lost after every item was requested, reads the mission
  back (a ``Download`` inside) and succeeds only if it is identical,
* keeps one overall deadline that no retry may exceed.

A ``Download`` is MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT per item ->
MISSION_ACK, a ``Clear`` is MISSION_CLEAR_ALL -> MISSION_ACK, with the same retry rules.

Every transfer is driven the same way: ``start(now)``, then ``feed(message, now)`` for
every message received and ``poll(now)`` when ``next_due()`` has passed; each returns the
messages to send. ``done`` says it has finished; then ``result`` holds what it produced or
``error`` (a ``TransferError``) why it failed. ``cancel(now)`` abandons it (Ctrl-C).

One module, longer than 400 lines because the three transfers share ``_Transfer``'s
addressing, retry and give-up rules, and an ``Upload`` contains a ``Download`` (read-back)
and a capacity probe; apart, each would import the others' internals.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ...mission.items import MissionItem, compare_items
from ...mission.mavlink_enums import TYPE_NAMES
from . import codec
from .constants import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_ERROR,
    MAV_MISSION_INVALID_SEQUENCE,
    MAV_MISSION_NO_SPACE,
    MAV_MISSION_OPERATION_CANCELLED,
    MAV_MISSION_UNSUPPORTED,
    ack_sentence,
)
from .timer import RoundTripTimer

Progress = Callable[[int, int], None]  # (items done, items total)


@dataclass(frozen=True)
class TransferError:
    """Why a transfer failed. ``kind``: "no_answer" (nothing came back: the driver may add
    a hint about signing), "stopped" (the vehicle went quiet halfway), "rejected" (a
    MISSION_ACK error; ``result`` is its code), "no_space", "protocol", "cancelled",
    "unsupported" (a ``PartialWrite`` to a vehicle without partial writes)."""

    kind: str
    text: str
    result: int | None = None


@dataclass(frozen=True)
class UploadResult:
    count: int
    elapsed_s: float
    retransmissions: int
    confirmed_by_readback: bool = False

    @property
    def items_per_s(self) -> float:
        return self.count / self.elapsed_s if self.elapsed_s > 0 else float("inf")


class _Transfer:
    """What every client transfer shares: addressing, the clock rules, the outcome."""

    verb = "transfer"

    def __init__(self, *, own: codec.Target, target: codec.Target, mission_type: int,
                 timer: RoundTripTimer, deadline: float, retries: int = 8,
                 link_lost_s: float = 3.0, last_heard: float | None = None,
                 peer_name: str = "the vehicle", progress: Progress | None = None):
        self.own, self.target = own, target
        self.mission_type = mission_type
        self.timer = timer
        self.deadline = deadline
        self.retries = retries
        self.link_lost_s = link_lost_s
        self.last_heard = last_heard
        self.peer_name = peer_name
        self.progress = progress
        self.retransmissions = 0
        self.silent = 0  # sends in a row with no answer (the step's give-up count)
        self.done = False
        self.result = None
        self.error: TransferError | None = None
        self.step_deadline = deadline
        self.what = f"{TYPE_NAMES.get(mission_type, 'mission')} {self.verb}"

    # -- outcome ---------------------------------------------------------------------------
    def _finish(self, result) -> list:
        self.done, self.result = True, result
        return []

    def _fail(self, kind: str, text: str, result: int | None = None) -> list:
        self.done, self.error = True, TransferError(kind, text, result)
        return []

    def cancel(self, now: float) -> list:
        """Abandon the transfer: tell the vehicle so it stops waiting and keeps its plan."""
        if self.done:
            return []
        self._fail("cancelled", f"{self.what} cancelled")
        return [codec.ack_message(self.target, MAV_MISSION_OPERATION_CANCELLED,
                                  self.mission_type)]

    def next_due(self) -> float:
        return min(self.step_deadline, self.deadline)

    # -- shared rules ----------------------------------------------------------------------
    def _heard(self, msg, now: float) -> bool:
        """Note that the vehicle is alive; True if ``msg`` is a mission message for us."""
        if msg.get_srcSystem() == self.target[0]:
            self.last_heard = now
        else:
            return False
        return (codec.addressed_to(msg, *self.own)
                and getattr(msg, "mission_type", 0) == self.mission_type)

    def _give_up(self, silent: int, now: float, *, answered: bool) -> bool:
        """Whether a run of ``silent`` unanswered sends means the link is gone.

        ``retries`` silences are enough when nothing at all (heartbeat, telemetry) has
        come from the vehicle for ``link_lost_s``. While it is still heard, random loss
        gets more: at 20 % loss each way (36 % per exchange) nine losses in a row happen
        about once in 10,000 exchanges, a real risk over many transfers (CI saw a verifying
        download end "no answer after 9 tries" at the 11th of 20 lossy uploads). A vehicle
        heard but that has not answered this transfer yet gets twice the budget (17 in a
        row: about once in 30 million), one that has answered four times (33 in a row:
        practically never); ``deadline`` still bounds the whole transfer.
        """
        if silent <= self.retries:
            return False
        heard = self.last_heard if self.last_heard is not None else -float("inf")
        if now - heard > self.link_lost_s:
            return True
        return silent > (4 if answered else 2) * self.retries

    def _silence(self, k: int, n: int, step: str, now: float) -> list:
        if step == "count":
            when = ("before the timeout" if now >= self.deadline
                    else f"after {self.silent} tries")
            return self._fail("no_answer", f"{self.what}: no answer from {self.peer_name} {when}")
        return self._fail(
            "stopped", f"{self.what} stopped at item {k} of {n}: the vehicle stopped answering "
            f"(link lost?); its {self.what.split()[0]} is incomplete, upload again")

    def _rejected(self, result: int, seq: int | None = None) -> list:
        return self._fail("rejected", f"{self.what} failed: " + ack_sentence(
            result, TYPE_NAMES.get(self.mission_type, "mission"), seq), result)


class Download(_Transfer):
    """Read what the vehicle stores; ``result`` is the list of MissionItems.

    ``window``: item requests kept in flight. 1 asks for one item at a time, the only way
    PX4 serves a download (``mavlink_mission.cpp``, ``handle_mission_request_both``:
    a request for any seq but the expected one or the one before it ends the transfer
    with MAV_MISSION_ERROR, "Req. WP was unexpected"), and MAVSDK's and QGroundControl's
    way. ArduPilot answers every MISSION_REQUEST_INT on its own (``MissionItemProtocol::
    handle_mission_request_int`` keeps no download state), so a ground station may ask
    for several items before the first answer: MAVProxy's ``wp list`` keeps 5 requests
    out (``mission_item_protocol.py``, ``missing_wps_to_request``). One at a time, a
    download costs a round trip per item (2 x 50 ms + air time on a 57,600-baud radio:
    about 34 s for 300 items); with 5 in flight a fifth of that.
    """

    verb = "download"

    def __init__(self, *, window: int = 1, **kw):
        super().__init__(**kw)
        if window < 1:
            raise ValueError(f"window must be >= 1, not {window}")
        self.window = window

    def start(self, now: float) -> list:
        self.items: list[MissionItem] = []
        self.count: int | None = None
        self.early: dict[int, MissionItem] = {}  # answers beyond the contiguous prefix
        self.asked: dict[int, float] = {}  # seq -> when its request last went out
        self.turn: dict[int, int] = {}  # seq -> number of that send, counting all requests
        self.sends = 0
        self.resent: set[int] = set()  # seqs asked more than once (Karn: no sample)
        self.sent_at = now
        self.fresh = True
        return self._ask(now)

    def _request(self) -> object:
        """What opens the transfer (and is sent again until it is answered)."""
        return codec.request_list_message(self.target, self.mission_type)

    def _sampled(self, now: float) -> None:
        if self.fresh:
            self.timer.sample(now - self.sent_at)

    def _ask(self, now: float) -> list:
        """A new step (MISSION_COUNT, or an item, arrived): the requests the window lacks."""
        self.silent = 0
        self.timer.new_step()
        if self.count is None:
            self.sent_at = now
            self.fresh = True
            self.step_deadline = now + self.timer.rto_s
            return [self._request()]
        out = []
        seq = len(self.items)
        while len(self.asked) < self.window and seq < self.count:
            if seq not in self.early and seq not in self.asked:
                out.append(self._item_request(seq, now))
            seq += 1
        self._rearm(now)
        return out

    def _item_request(self, seq: int, now: float) -> object:
        self.asked[seq] = now
        self.sends += 1
        self.turn[seq] = self.sends
        return codec.request_message(self.target, seq, self.mission_type)

    def _overtaken(self, turn: int, now: float) -> list:
        """Requests sent before the one just answered and still unanswered: lost, or their
        answers were (the vehicle answers in turn and a radio delivers in order), so they
        are asked again at once rather than after a timeout (TCP's fast retransmit)."""
        lost = sorted(s for s, t in self.turn.items() if t < turn and s in self.asked)
        self.resent.update(lost)
        self.retransmissions += len(lost)
        return [self._item_request(s, now) for s in lost]

    def _rearm(self, now: float) -> None:
        """The step times out one timeout after the oldest request still unanswered."""
        self.step_deadline = min(self.asked.values(), default=now) + self.timer.rto_s

    def _step(self) -> tuple[int, int, str]:
        if self.count is None:
            return 0, 0, "count"
        return len(self.items), self.count, "item"

    def feed(self, msg, now: float) -> list:
        if self.done or not self._heard(msg, now):
            return []
        t = msg.get_type()
        if self.count is None and t == "MISSION_COUNT":
            self._sampled(now)
            self.count = msg.count
            return self._next(now)
        if (self.count is not None and t in codec.ITEM_TYPES
                and msg.seq in self.asked and msg.seq not in self.early):
            seq = msg.seq
            sent = self.asked.pop(seq)
            resend = self._overtaken(self.turn.pop(seq), now)
            if seq in self.resent:
                self.timer.unsampled()  # Karn: which send it answers is unknown
            else:
                self.timer.sample(now - sent)
            self.early[seq] = codec.item_from_message(msg)
            while len(self.items) in self.early:
                self.items.append(self.early.pop(len(self.items)))
            if self.progress:
                self.progress(len(self.items), self.count)
            return resend + self._next(now)
        if t == "MISSION_ACK" and msg.type != MAV_MISSION_ACCEPTED:
            return self._rejected(msg.type)
        return []

    def _next(self, now: float) -> list:
        assert self.count is not None  # set by MISSION_COUNT before any item is taken
        if len(self.items) < self.count:
            return self._ask(now)
        self._finish(self.items)
        return [codec.ack_message(self.target, MAV_MISSION_ACCEPTED, self.mission_type)]

    def poll(self, now: float) -> list:
        if self.done:
            return []
        k, n, step = self._step()
        if now >= self.deadline:
            return self._silence(k, n, step, now)
        if now < self.step_deadline:
            return []
        # the requests of the window that have waited a timeout (none: the timeout grew)
        late = sorted(s for s, at in self.asked.items() if at + self.timer.rto_s <= now)
        if self.count is not None and not late:
            self._rearm(now)
            return []
        self.silent += 1
        if self._give_up(self.silent, now, answered=step == "item"):
            return self._silence(k, n, step, now)
        self.timer.backoff()
        if self.count is None:
            self.retransmissions += 1
            self.fresh = False
            self.sent_at = now
            self.step_deadline = now + self.timer.rto_s
            return [self._request()]
        self.resent.update(late)
        self.retransmissions += len(late)
        out = [self._item_request(seq, now) for seq in late]
        self._rearm(now)
        return out


class Clear(Download):
    """MISSION_CLEAR_ALL -> MISSION_ACK; ``result`` is True."""

    verb = "clear"

    def _request(self) -> object:
        return codec.clear_all_message(self.target, self.mission_type)

    def _step(self) -> tuple[int, int, str]:
        return 0, 0, "count"

    def feed(self, msg, now: float) -> list:
        if self.done or not self._heard(msg, now) or msg.get_type() != "MISSION_ACK":
            return []
        self._sampled(now)
        if msg.type != MAV_MISSION_ACCEPTED:
            return self._fail("rejected", f"{self.what} failed: "
                              + ack_sentence(msg.type, "mission"), msg.type)
        return self._finish(True)


class Upload(_Transfer):
    """Upload ``items`` (numbered 0..n-1, all of ``mission_type``); ``result`` is an
    ``UploadResult``. ``least``: after NO_SPACE, the fewest items worth having; the probe
    asks for that many first and ends there when they do not fit either (a MISSION_COUNT
    the vehicle accepts truncates ArduPilot's mission to that count, even when cancelled:
    ``MissionItemProtocol::handle_mission_count`` calls ``truncate``; a vehicle too small
    for the caller keeps its mission)."""

    verb = "upload"
    first = 0  # seq of items[0] (a PartialWrite starts elsewhere)

    def __init__(self, items: Sequence[MissionItem], *, least: int | None = None,
                 readback_window: int = 1, **kw):
        super().__init__(**kw)
        self.least = least
        self.readback_window = readback_window  # the read-back's ``Download.window``
        self.items = list(items)
        for i, it in enumerate(self.items):
            if it.seq != self.first + i or it.mission_type != self.mission_type:
                raise ValueError(f"item {i} has seq {it.seq}, mission_type {it.mission_type}")
        # Messages built once (packing, sequence number and signature happen per send).
        # Both request kinds are answered with MISSION_ITEM_INT: MISSION_ITEM would carry
        # lat/lon as float32 degrees (~1 m steps), and the mission must arrive bit-exact;
        # the MAVLink guide lets a GCS answer either request with MISSION_ITEM_INT.
        self.encoded = [codec.item_message(it, self.target) for it in self.items]
        self.sub: Download | None = None  # read-back (lost final ACK)
        self.probe: _CapacityProbe | None = None  # NO_SPACE: how many fit?
        self.capacity: int | None = None  # NO_SPACE: items the vehicle accepts, if it said
        self.nak: int | None = None  # a mid-transfer NAK not yet followed by a request

    @property
    def n(self) -> int:
        return len(self.items)

    def start(self, now: float) -> list:
        self.t0 = now
        self.requested: set[int] = set()
        self.last_seq: int | None = None  # the item last sent (None: only MISSION_COUNT)
        self.sent_at = now
        self.fresh = True  # the pending send is not a retransmission (Karn's rule)
        self.silent = 0
        self.step_deadline = now + self.timer.rto_s
        self.announces = 1  # MISSION_COUNTs sent (each is answered, or lost)
        return [self._announce()]

    def _announce(self):
        """What opens the transfer (and is re-sent until the vehicle asks for an item)."""
        return codec.count_message(self.target, self.n, self.mission_type)

    def next_due(self) -> float:
        inner = self.sub or self.probe
        return inner.next_due() if inner is not None else super().next_due()

    def _step(self) -> str:
        return "count" if self.last_seq is None else "item"

    def feed(self, msg, now: float) -> list:
        if self.done:
            return []
        if self.sub is not None or self.probe is not None:
            return self._inner(msg, now)
        if not self._heard(msg, now):
            return []
        t = msg.get_type()
        if t == "MISSION_ACK":
            return self._ack(msg.type, now)
        if t not in codec.REQUEST_TYPES:
            return []
        seq = msg.seq
        if not self.first <= seq < self.first + self.n:
            return []  # a request outside what we write: ignore, keep waiting
        if self.fresh and seq not in self.requested:
            self.timer.sample(now - self.sent_at)  # also restarts the step's timeout
        elif self.silent or not self.fresh:
            self.timer.new_step()
        self.silent = 0
        self.nak = None
        self.requested.add(seq)
        self.last_seq = seq
        self.fresh = True
        self.sent_at = now
        self.step_deadline = now + self.timer.rto_s
        if self.progress:
            self.progress(len(self.requested), self.n)
        return [self.encoded[seq - self.first]]

    def _ack(self, result: int, now: float) -> list:
        n = self.n
        if result == MAV_MISSION_ACCEPTED:
            if self.last_seq is None and n > 0:
                return []  # stale ACK of an earlier transfer
            if len(self.requested) < n:
                return self._fail("protocol", (
                    f"{self.what}: the vehicle acknowledged after only {len(self.requested)} "
                    f"of {n} items (protocol error); upload again"))
            if self.progress:
                self.progress(n, n)
            return self._finish(self._result(now, False))
        if self.last_seq is None and self._refused(result):
            return []
        if result == MAV_MISSION_NO_SPACE:
            name = TYPE_NAMES.get(self.mission_type, "mission")
            if self.requested:
                k = len(self.requested) - 1  # it took the earlier items, refused the last
                return self._fail("no_space", (
                    f"{self.what} failed: the vehicle ran out of room after {k} of {n} items "
                    f"(it holds at most about {k}); shorten the {name} by {n - k} items"),
                    result)
            # this NO_SPACE answers one of our MISSION_COUNTs; the others' answers may follow
            self.probe = _CapacityProbe(self, n, stale=self.announces - 1, least=self.least)
            return self.probe.start(now)
        if result == MAV_MISSION_INVALID_SEQUENCE and self.last_seq is not None:
            # Not the end, yet: a MISSION_COUNT we re-sent may have reached the vehicle
            # late, after it had asked for later items; it then began its receive again
            # (a vehicle restarts on a new count from the same ground station, as
            # ArduPilot's MissionItemProtocol does) and NAKs the item we sent for its
            # earlier request. It will ask again from item 0. Only when it does not ask
            # within the step's timeout is the NAK its verdict.
            self.nak = result
            return []
        return self._rejected(result, self.last_seq)

    def poll(self, now: float) -> list:
        if self.done:
            return []
        if self.sub is not None or self.probe is not None:
            return self._inner(None, now)
        if now >= self.deadline:
            return self._silence(len(self.requested), self.n, self._step(), now)
        if now < self.step_deadline:
            return []
        if self.nak is not None:  # the vehicle NAKed and did not ask again
            return self._rejected(self.nak, self.last_seq)
        self.silent += 1
        all_asked = self.n > 0 and len(self.requested) == self.n
        # Waiting only for the final ACK: a few re-sends of the last item, then read the
        # mission back rather than wait out the full retry budget.
        if all_asked and self.silent > min(3, self.retries):
            return self._start_readback(now)
        if self._give_up(self.silent, now, answered=self.last_seq is not None):
            return self._silence(len(self.requested), self.n, self._step(), now)
        self.timer.backoff()
        self.retransmissions += 1
        self.fresh = False
        self.sent_at = now
        self.step_deadline = now + self.timer.rto_s
        if self.last_seq is None:
            self.announces += 1
            return [self._announce()]
        return [self.encoded[self.last_seq - self.first]]

    # -- the final ACK was lost: read back and compare ----------------------------------------
    def _start_readback(self, now: float) -> list:
        self.sub = Download(own=self.own, target=self.target, mission_type=self.mission_type,
                            timer=self.timer, deadline=self.deadline, retries=self.retries,
                            link_lost_s=self.link_lost_s, last_heard=self.last_heard,
                            peer_name=self.peer_name, window=self.readback_window)
        return self.sub.start(now)

    def _inner(self, msg, now: float) -> list:
        inner = self.sub or self.probe
        assert inner is not None  # only called while a read-back or a probe runs
        out = inner.feed(msg, now) if msg is not None else inner.poll(now)
        if self.sub is not None and self.sub.done:
            self._readback_done(now)
        return out

    def _readback_done(self, now: float) -> None:
        sub = self.sub
        assert sub is not None  # called when the read-back has finished
        self.retransmissions += sub.retransmissions
        self.last_heard = sub.last_heard
        if sub.error is not None:
            self._fail("stopped", (
                f"{self.what}: all items sent but the vehicle never acknowledged, and reading "
                f"it back failed ({sub.error.text})"))
            return
        assert sub.result is not None  # a download that did not fail has its items
        diff = compare_items(self.items, sub.result[self.first:self.first + self.n]
                             if self.first else sub.result)
        if diff:
            self._fail("protocol", (
                f"{self.what}: the vehicle never acknowledged and holds a different "
                f"{TYPE_NAMES.get(self.mission_type, 'mission')}: {diff}"))
            return
        self._finish(self._result(now, True))

    def _result(self, now: float, readback: bool) -> UploadResult:
        return UploadResult(self.n, now - self.t0, self.retransmissions,
                            confirmed_by_readback=readback)

    def _refused(self, result: int) -> bool:
        """An error ACK before any item was asked for; True if it ended the transfer."""
        return False


@dataclass(frozen=True)
class PartialWriteResult(UploadResult):
    """A ``PartialWrite`` accepted: ``count`` items written at ``start_seq``.."""

    start_seq: int = 0

    @property
    def end_seq(self) -> int:
        return self.start_seq + self.count - 1


class PartialWrite(Upload):
    """Write ``items`` into slots ``start_seq..start_seq+len(items)-1`` of the stored plan,
    the rest untouched: MISSION_WRITE_PARTIAL_LIST(start, end), then the vehicle asks for
    each item as in an upload and ends with MISSION_ACK. ``result`` is a
    ``PartialWriteResult``; the items are renumbered to their slots.

    Everything else is the ``Upload``'s: requests answered in any order and as often as
    they come, re-sends on silence, the give-up rules, the read-back (of the whole plan,
    the written slots compared) when the final ACK is lost. What differs is how a vehicle
    refuses: ArduPilot answers MAV_MISSION_ERROR to a start or end beyond its item count
    (``MissionItemProtocol::handle_mission_write_partial_list``: one past the end appends;
    more is refused), and a vehicle without partial writes either answers
    MAV_MISSION_UNSUPPORTED or ignores the message while its heartbeat still comes. Both
    end in a ``TransferError`` of kind "unsupported", so a caller can tell "this vehicle
    cannot do it" from a lost link ("no_answer": nothing heard from it at all).

    Silence while the vehicle is heard is also what loss looks like, so it takes twice
    ``retries`` silences in a row (at 20 % loss each way, 36 % per exchange, 17 in a row
    happen about once in 30 million writes) to conclude "unsupported"; a caller that has
    seen this vehicle take a partial write passes ``known_supported``, and then only the
    link's give-up rules apply (4 x ``retries`` while it is heard).
    """

    verb = "partial write"

    def __init__(self, items: Sequence[MissionItem], start_seq: int, *,
                 known_supported: bool = False, **kw):
        if start_seq < 0:
            raise ValueError(f"start_seq must be >= 0, not {start_seq}")
        if not items:
            raise ValueError("a partial write needs at least one item")
        self.first = int(start_seq)
        super().__init__([it.with_seq(self.first + i) for i, it in enumerate(items)], **kw)
        self.unsupported_after = None if known_supported else 2 * self.retries
        name = TYPE_NAMES.get(self.mission_type, "mission")
        self.what = f"{name} partial write of items {self.first}..{self.first + self.n - 1}"

    def _announce(self):
        return codec.write_partial_list_message(self.target, self.first, self.first + self.n - 1,
                                                self.mission_type)

    def _result(self, now: float, readback: bool) -> UploadResult:
        return PartialWriteResult(self.n, now - self.t0, self.retransmissions,
                                  confirmed_by_readback=readback, start_seq=self.first)

    def _refused(self, result: int) -> bool:
        if result == MAV_MISSION_UNSUPPORTED:
            self._unsupported("answered MAV_MISSION_UNSUPPORTED")
            return True
        if result == MAV_MISSION_ERROR:
            self._fail("rejected", (
                f"{self.what} refused (MAV_MISSION_ERROR): on ArduPilot this means the start "
                f"or end lies beyond the items it holds (it appends at most one past the end)"),
                result)
            return True
        if result == MAV_MISSION_NO_SPACE:
            self._fail("no_space", f"{self.what} failed: the vehicle has no room for them",
                       result)
            return True
        return False

    def _unsupported(self, how: str) -> list:
        return self._fail("unsupported", (
            f"{self.what}: {self.peer_name} does not support partial mission writes "
            f"(MISSION_WRITE_PARTIAL_LIST {how})"), MAV_MISSION_UNSUPPORTED)

    def _heard_lately(self, now: float) -> bool:
        return self.last_heard is not None and now - self.last_heard <= self.link_lost_s

    def _give_up(self, silent: int, now: float, *, answered: bool) -> bool:
        if answered or not self._heard_lately(now):
            return super()._give_up(silent, now, answered=answered)
        limit = self.unsupported_after
        return silent > (limit if limit is not None else 4 * self.retries)

    def _silence(self, k: int, n: int, step: str, now: float) -> list:
        if (step == "count" and self.unsupported_after is not None and now < self.deadline
                and self._heard_lately(now)):
            # its heartbeat still comes, but never a request: the message is not understood
            return self._unsupported(f"never answered in {self.silent} tries while its "
                                     f"heartbeat still came")
        if step == "count" and now < self.deadline and self._heard_lately(now):
            return self._fail("no_answer", (
                f"{self.what}: {self.peer_name} is heard but answered none of {self.silent} "
                f"tries (a link this lossy cannot carry the write)"))
        return super()._silence(k, n, step, now)


class _CapacityProbe:
    """After NO_SPACE: the largest count the vehicle accepts, by bisection over MISSION_COUNT.

    Each probe the vehicle accepts (it asks for item 0) is cancelled at once with
    MISSION_ACK(OPERATION_CANCELLED); each is tried ATTEMPTS times before the vehicle is
    taken to have stopped answering. Ends the upload with a "no_space" error.

    Neither answer says which MISSION_COUNT it answers. A probe sent again because its
    answer was late (a loaded machine, a slow radio) is answered twice, and the second
    answer arrives while the next probe waits: taken for that one's, a late NO_SPACE made
    a 60-item protean-sitl "store at most 42" (and 20, at load 7). The vehicle answers in
    the order it was asked, so the probe counts the sends of earlier probes (and the
    upload's own MISSION_COUNTs) still unanswered, ``stale``, and takes that many answers
    as theirs before believing one; an answer lost on the way makes it discard a true one
    instead, which costs a re-send, never a wrong count. At the end it waits (briefly) for
    the answers still due, so that none reaches the upload that follows.
    """

    #: Sends of one probe before the vehicle is taken to have stopped answering. A probe is
    #: one exchange (MISSION_COUNT up, its answer down): at 20 % loss each way 36 % of them
    #: fail, so with 3 tries one of a bisection's ~10 probes went unanswered in about a
    #: third of the uploads ("did not answer when asked how many fit": `patrol` at 20 %
    #: loss, twice in one afternoon); 0.36^8 is 3 in 10,000 a probe.
    ATTEMPTS = 8

    def __init__(self, upload: Upload, n: int, stale: int = 0, least: int | None = None):
        self.up = upload
        self.n = n
        self.lo, self.hi = 0, n  # lo: known to fit (0 always does), hi: known not to fit
        self.least = least if least is not None and 0 < least < n else None
        self.step_deadline = upload.deadline
        self.stale = stale  # answers still due to earlier sends
        self.sends = self.answers = 0  # of the probe in flight
        self.discarded = False  # an answer was taken as stale since the last send
        self.found: int | None = None  # the result, while the last answers drain

    def next_due(self) -> float:
        return min(self.step_deadline, self.up.deadline)

    def start(self, now: float) -> list:
        return self._next_probe(now)

    def _next_probe(self, now: float) -> list:
        self.stale += self.sends - self.answers
        self.sends = self.answers = 0
        if self.hi - self.lo <= 1:
            return self._drain(self.lo, now)
        if now >= self.up.deadline:
            return self._end(None)
        self.mid = (self.lo + self.hi) // 2
        if self.least is not None and self.lo < self.least:
            self.mid = self.least  # first: does the least worth having fit at all?
        self.attempt = 0
        return self._send(now)

    def _wait_s(self) -> float:
        return max(0.3, self.up.timer.rto_s * 2)

    def _send(self, now: float) -> list:
        self.attempt += 1
        self.sends += 1
        self.discarded = False
        self.step_deadline = min(self.up.deadline, now + self._wait_s())
        return [codec.count_message(self.up.target, self.mid, self.up.mission_type)]

    def _drain(self, cap: int, now: float) -> list:
        self.found = cap
        if self.stale <= 0:
            return self._end(cap)
        self.step_deadline = min(self.up.deadline, now + 2 * self._wait_s())
        return []

    def feed(self, msg, now: float) -> list:
        if not self.up._heard(msg, now):
            return []
        t = msg.get_type()
        no_space = t == "MISSION_ACK" and msg.type == MAV_MISSION_NO_SPACE
        fits = t in codec.REQUEST_TYPES and msg.seq == 0
        if not (no_space or fits):
            return []
        if self.stale > 0:  # an earlier send's answer
            self.stale -= 1
            self.discarded = True
            if self.found is not None and self.stale == 0:
                return self._end(self.found)
            return []
        if self.found is not None:
            return []
        self.answers += 1
        if no_space:
            self.hi = self.mid
            if self.least is not None and self.mid == self.least:
                self.stale += self.sends - self.answers
                return self._end(0)  # fewer than the least: nothing more is asked
            return self._next_probe(now)
        self.lo = self.mid
        cancel = codec.ack_message(self.up.target, MAV_MISSION_OPERATION_CANCELLED,
                                   self.up.mission_type)
        return [cancel, *self._next_probe(now)]

    def poll(self, now: float) -> list:
        if now < self.step_deadline:
            return []
        if self.found is not None:
            return self._end(self.found)  # the answers still due were lost
        if self.discarded:
            self.attempt -= 1  # the vehicle answers: not a silence
        if self.attempt >= self.ATTEMPTS or now >= self.up.deadline:
            return self._end(None)
        return self._send(now)

    def _end(self, cap: int | None) -> list:
        up, n = self.up, self.n
        name = TYPE_NAMES.get(up.mission_type, "mission")
        if cap is None:
            text = (f"{up.what} failed: the vehicle has no room for {n} items and did not "
                    f"answer when asked how many fit")
        elif cap == 0 and self.least is not None:
            text = (f"{up.what} failed: the vehicle has no room for {n} items, nor for "
                    f"{self.least}, the fewest that would do")
        else:
            text = (f"{up.what} failed: the vehicle has no room for {n} items; it accepts at "
                    f"most {cap} (found by asking it), so shorten the {name} by {n - cap} items")
        up.capacity = cap
        return up._fail("no_space", text, MAV_MISSION_NO_SPACE)


__all__ = ["Clear", "Download", "PartialWrite", "PartialWriteResult", "TransferError",
           "Upload", "UploadResult"]
