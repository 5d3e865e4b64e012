"""The endless patrol on a MAVLink link: the ring (protean_mav.patrol.ring) written into the
vehicle, refilled as it flies, while the time-keeper holds it to the key's timetable.

One loop, as ``keep-time``'s (``keeper_link.KeeperRun``, whose law, link handling and
vehicle clock this reuses): every message the link delivers goes to the time-keeper and to
the partial write in flight (a sans-IO ``PartialWrite`` of mission_protocol.client:
MISSION_WRITE_PARTIAL_LIST, then MISSION_ITEM_INT for each MISSION_REQUEST_INT, until
MISSION_ACK), so telemetry keeps flowing into the law while slots are written.
MISSION_CURRENT moves the ring on; the ring says what to write next.

Start: the vehicle's capacity (``--slots``, or asked of it: the upload's NO_SPACE
bisection), the ring uploaded whole (home, fresh items, sentinel, DO_JUMP), AUTO, arm,
MISSION_START, start.json written as `upload --start` does. Resume: the mission read back
and MISSION_CURRENT; the item flown is found in the key's timetable near the vehicle's
mission time, and the ring (``ring.resume``) must match the key from there: anything else
ends the run in one line, nothing written. See docs/patrol.md.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import ProteanError
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from ..patrol.ring import Ring, Write
from ..planning.timekeeper import KeeperLimits
from .keeper_link import KeeperRun
from .loop_gaps import LoopGaps
from .mission_client import MissionClient
from .mission_protocol import codec
from .mission_protocol.client import PartialWrite

#: Fixes a wall second the law is run on, at most (telemetry is 10 Hz of vehicle time).
LAW_HZ = 12.0
#: Wall seconds between read-backs of a slot whose commit went unacknowledged.
READ_BACK_S = 0.5
#: Longest the loop handles received messages before it looks at the writes and the law.
DRAIN_S = 0.05
#: Wall seconds a commit may take to land (its round trips, a re-send under loss or load),
#: and the least margin in the vehicle's seconds: the ring commits a slot only while the
#: vehicle is that far from it (``Ring.may_commit``), their product at a simulator's
#: speed-up: at 16x in a zig-zag the vehicle reaches a slot every 0.08 s of wall time,
#: and a commit decided two slots ahead could land on the slot it already flew.
COMMIT_WALL_S = 0.5
COMMIT_MARGIN_MIN_S = 5.0



def same_item(a: MissionItem, b: MissionItem) -> bool:
    """What every autopilot keeps exactly (as ``key_binding.key_mismatch(exact=False)``):
    the command and the int32 position; a speed item's speed as float32."""
    if a.command != b.command:
        return False
    return (a.x, a.y) == (b.x, b.y) and abs(a.param2 - b.param2) <= 1e-6 * max(1.0, abs(b.param2))

@dataclass
class PatrolOptions:
    slots: int | None = None
    on_exhausted: str = "rtl"
    hours: float | None = None
    laps: int | None = None
    batch: int | None = None


#: The copter patrol's lag dead band (``KeeperLimits.lag_deadband_s``): issue-ci3's copter
#: ring flight that failed (replay p95 0.73 m on main; 7.85 m before issue-copter) flew the
#: plan to 0.06 m with it, 5 keys 0.036-0.057 m (against 0.057-1.52 m without); 0.2 s and
#: 0.3 s left 0.22 m on that key.
COPTER_LAG_DEADBAND_S = 0.5


def _lap_limits(replay, ring: Ring) -> KeeperLimits:
    """The law's limits at the lap the vehicle flies (``_lap_speed`` keeps them so), from
    the lap the ring has planned: not from the key's mission planned as a bounded plan,
    which cost a resume ~1 s of wall time under load before its loop ran, while the
    vehicle flew its lead."""
    lap = replay.patrol.lap(ring.stream.pos(max(ring.flying, ring.stream.origin)).lap)  # type: ignore[attr-defined]
    top = replay.patrol.params.max_speed_mps
    copter = replay.patrol.params.vehicle == "copter"
    return KeeperLimits(cruise_mps=lap.speed_mps,
                        max_speed_mps=max(top or lap.speed_mps / 0.85, lap.speed_mps),
                        lag_deadband_s=COPTER_LAG_DEADBAND_S if copter else 0.0)


class _SourceFile:
    """What ``control.write_start_file`` names as the mission file."""

    def __init__(self, outdir: Path):
        self.path = outdir / "patrol.key"
        self.outdir = outdir


class PatrolRun(KeeperRun):
    """The patrol's loop: the time-keeper's, plus the ring's writes."""

    gaps: LoopGaps | None = None  # the loop's gaps between two handled messages
    _said_waiting: int | None = None  # the lap a "not planned yet" line named
    lap_waits = 0

    def __init__(self, link, vehicle, replay, ring: Ring, client: MissionClient, *,
                 options: PatrolOptions, stream=None, clock_rate=None):
        super().__init__(link, vehicle, replay, clock_rate=clock_rate, stream=stream,
                         limits=_lap_limits(replay, ring))
        self.ring, self.client, self.options = ring, client, options
        self.writer: Any = None  # the PartialWrite in flight
        self.write: Write | None = None
        self.write_failures = 0
        self.failure_texts: list[str] = []  # the last few, for the summary (no secrets)
        self.stop_requested = False
        self.min_lead_s = math.inf
        self.t_s = 0.0
        self.error: str | None = None
        self._cruise_lap = -1
        self._next_law = 0.0
        self._next_read_back = 0.0
        self._in_ring = ring.flying > ring.stream.origin  # type: ignore[attr-defined]
        # A MISSION_CURRENT heard by this loop. A resume's ring places the vehicle where it
        # was seconds ago (read back, the lap planned, ~10 s of wall time under load), and
        # before the first fix the mission time is 0: a commit decided then (the slot "two
        # ahead", the lead "minutes") landed on the sentinel the vehicle already held on,
        # and the ring took it for fresh path (bench_patrol_kill, mid-write, 5x).
        self._current_seen = False
        replay.leg_window = self._leg_window
        self.gaps = LoopGaps()

    def _leg_window(self) -> tuple[float, float] | None:
        """When the waypoint the vehicle flies to and the one before it are due."""
        r, st = self.ring, self.ring.stream
        n = r.flying
        if n >= r.fresh_end or not st.is_nav(n):
            return None
        m = n - 1
        while m >= st.origin and not st.is_nav(m):  # type: ignore[attr-defined]
            m -= 1
        if m < st.origin:  # type: ignore[attr-defined]
            return None
        return st.due_s(m), st.due_s(n)

    # messages: MISSION_CURRENT feeds the ring, not the keeper's waypoint index (a slot of
    # a ring is no fixed waypoint: the lag is taken from the path's nearest pass)
    def handle(self, msg) -> None:
        if self.gaps is not None:
            self.gaps.tick(time.monotonic(), self.t_s)
        if self.writer is not None:
            for m in self.writer.feed(msg, time.monotonic()):
                self.link.mav.send(m)
            self._write_done()
        if msg.get_srcSystem() != self.vehicle.system_id:
            return
        if msg.get_type() == "MISSION_ITEM_INT" and self.writer is None:
            self._read_back_answer(msg)
            return
        if msg.get_type() == "MISSION_CURRENT":
            seq = int(msg.seq)
            if seq >= self.ring.layout.first_seq:
                self._in_ring = True
            if self._in_ring:  # before: home, a copter's take-off (not the ring's)
                self.ring.observe(seq)
                self._current_seen = True
            self.feed.feed(msg)
            self.last_rx = time.monotonic()
            return
        # A copter's take-off (before the ring) is no leg to keep time on: read as seconds
        # "behind" (the timetable's first waypoint is due while it climbs), it drove the law
        # to its ceiling and wound the integral up (the speed after the take-off 2.5 %
        # above the plan's, for good); keep-time leaves the take-off out by the waypoint
        # index (KeeperRun._fix), which a ring's slot is not.
        if msg.get_type() == "MISSION_ITEM_REACHED" or (
                msg.get_type() == "GLOBAL_POSITION_INT" and (
                    not self._in_ring or not self._law_due())):
            self.feed.feed(msg)
            self.last_rx = time.monotonic()
            return
        super().handle(msg)
        if msg.get_type() == "GLOBAL_POSITION_INT" and self.lags:
            self.t_s = self.lags[-1][0]
            self._lap_speed()

    def _law_due(self) -> bool:
        """Whether this fix goes through the law (the lag: a nearest-pass search on the
        key's timetable, 10 ms, 40 ms on a loaded 2-core machine), at most LAW_HZ a wall
        second. At a speed-up the vehicle sends 10 Hz of its own time (400 a second at
        40x): every one through the law took more CPU than the machine had (profiled at
        load 7: 37 ms a fix, 16 s of the run's 25 s in the loop), the received messages
        (the refills' MISSION_REQUESTs among them) queued behind them, and the ring ran
        dry in lap 0 with nothing written. At speed-up 1 every fix still goes through;
        the older ones feed the vehicle clock."""
        now = time.monotonic()
        if now < self._next_law:
            return False
        self._next_law = now + 1.0 / LAW_HZ
        return True

    def _lap_speed(self) -> None:
        """The law's cruise speed is that of the lap flown (each lap has its own)."""
        L = self.replay.patrol.lap_number(self.t_s)
        if L != self._cruise_lap:
            lap = self.replay.patrol.lap(L)
            self.keeper.limits = replace(self.keeper.limits, cruise_mps=lap.speed_mps,
                                         max_speed_mps=max(self.keeper.limits.max_speed_mps,
                                                           lap.speed_mps))
            if self._cruise_lap >= 0:  # the lap's speed item sets it: no command to repeat it
                self.keeper.confirmed(lap.speed_mps)
            self._cruise_lap = L

    def _write_done(self) -> None:
        w, machine = self.write, self.writer
        if machine is None or not machine.done:
            return
        assert w is not None
        self.writer = self.write = None
        if machine.error is None:
            self.ring.acknowledged(w)
        else:
            self.ring.failed(w)  # the ring writes those slots again (docs/patrol.md)
            self.write_failures += 1
            self.failure_texts = [*self.failure_texts[-4:], machine.error.text]

    def _next_write(self) -> None:
        if self.writer is not None or self.lost or not (self._current_seen and self.lags):
            return  # not before this loop has heard where the vehicle is, and its time
        self.ring.commit_margin_s = max(COMMIT_MARGIN_MIN_S,
                                        COMMIT_WALL_S * (self.clock.rate or 1.0))
        seq = self.ring.unsure_slot()
        if seq is not None:
            self._read_back(seq)  # or the next MISSION_CURRENT tells (docs/patrol.md)
            return
        w = self.ring.next_write(self.t_s)
        self._say_waiting()
        if w is None:
            return
        items = [replace(it, seq=w.start_seq + k) for k, it in enumerate(w.items)]
        # the probe (or an earlier write) showed partial writes work: silence is loss here
        self.writer = PartialWrite(items, w.start_seq,
                                   known_supported=self.client.partial_writes_seen,
                                   **self.client._kw(MAV_MISSION_TYPE_MISSION, None))
        self.write = w
        for m in self.writer.start(time.monotonic()):
            self.link.mav.send(m)

    def _say_waiting(self) -> None:
        """One line when the ring's refill waits for a lap the worker has not planned yet
        (patrol/lap_worker.py) while the lead runs low: the operator sees the lead shrink
        and why, not a silent stall (the status rows carry ``planning_lap`` meanwhile)."""
        r = self.ring
        L = getattr(r.stream, "unplanned_lap", None)
        if not r.held_back or L is None or L == self._said_waiting:
            return
        lead = r.lead_s(self.t_s)
        if lead >= r.low_lead_s:
            return
        self._said_waiting = L
        self.lap_waits += 1
        say(f"lap {L} is not planned yet (its planning takes longer than the vehicle "
            f"flies): the ring waits for it with {lead:.0f} s of fresh path left")

    def _read_back(self, seq: int) -> None:
        """Ask for the item in ``seq``, the slot the vehicle flies whose commit went
        unacknowledged: it holds the stream's item (the commit landed) or the old
        sentinel's. Without it a vehicle holding on the sentinel never moves on, and the
        patrol would wait for a MISSION_CURRENT that does not come. A lone
        MISSION_REQUEST_INT outside a download is answered by ArduPilot
        (MissionItemProtocol::handle_mission_request_int) and protean-sitl alike."""
        now = time.monotonic()
        if now < self._next_read_back:
            return
        self._next_read_back = now + READ_BACK_S
        self.link.mav.send(codec.request_message(
            (self.vehicle.system_id, self.vehicle.component_id), seq,
            MAV_MISSION_TYPE_MISSION))

    def _read_back_answer(self, msg) -> None:
        if getattr(msg, "mission_type", 0) != MAV_MISSION_TYPE_MISSION or \
                self.ring.unsure_slot() != int(msg.seq):
            return
        self.ring.read_back(codec.item_from_message(msg), same_item)
        self._next_read_back = 0.0

    def _done(self) -> bool:
        o = self.options
        if self.stop_requested or self.ring.exhausted:
            return True
        if o.hours is not None and self.t_s >= o.hours * 3600.0:
            return True
        if o.laps is not None and self.t_s >= o.laps * self.replay.patrol.period_s:
            return True
        return False

    def run(self, *, duration_s: float | None = None) -> dict:
        self.link.set_message_interval(self.vehicle.system_id, self.vehicle.component_id,
                                       M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100_000)
        old = {s: signal.signal(s, self._on_signal) for s in (signal.SIGTERM,)}
        self._drop_backlog()
        try:
            while not self._done():
                now = time.monotonic()
                due = self.housekeeping(now)
                self._next_write()
                if self.writer is not None:
                    for m in self.writer.poll(now):
                        self.link.mav.send(m)
                    self._write_done()
                    if self.writer is not None:
                        due = min(due, self.writer.next_due())
                msg = self.link.recv(due)
                # drain what has arrived, but not for ever: at a simulator's speed-up (or
                # on a slow machine) telemetry can arrive as fast as it is handled, and
                # the writes and the law's housekeeping would never run again
                drain_until = time.monotonic() + DRAIN_S
                while msg is not None:
                    self.handle(msg)
                    if time.monotonic() >= drain_until:
                        break
                    msg = self.link.recv(0.0)
        except KeyboardInterrupt:
            self.stop_requested = True
        finally:
            for s, h in old.items():
                signal.signal(s, h)
            if self.writer is not None:  # a half-done write is safe (ring.py); say so to it
                for m in self.writer.cancel(time.monotonic()):
                    self.link.mav.send(m)
        self._status(final=True)
        return self.summary()

    def _drop_backlog(self, most_s: float = 1.0) -> None:
        """Drop what queued on the link before this loop began (a resume's start takes
        seconds): telemetry of where the vehicle was, which the ring would take for where
        it is. No write is in flight yet; MISSION_CURRENT and the fixes come again."""
        end = time.monotonic() + most_s
        while time.monotonic() < end and self.link.recv(0.0) is not None:
            pass

    def _on_signal(self, signum, frame) -> None:
        self.stop_requested = True

    def _status(self, final: bool = False) -> None:
        r = self.ring
        lead = r.lead_s(self.t_s)
        if self.t_s > 0:
            self.min_lead_s = min(self.min_lead_s, lead)
        lag = self.lags[-1][1] if self.lags else 0.0
        pos = r.stream.pos(max(r.flying, r.stream.origin))  # type: ignore[attr-defined]
        row = {"t_s": round(self.t_s, 1), "lap": pos.lap,
               "slot": r.layout.seq_of(r.flying), "items_written": r.items_written,
               "lead_s": round(lead, 1), "lag_s": round(lag, 2),
               "speed_mps": round(self.keeper.commanded_mps, 3),
               "link": "lost" if self.lost else "ok",
               **({"exhausted": True} if r.exhausted else {}),
               **({"planning_lap": r.stream.unplanned_lap}  # type: ignore[attr-defined]
                  if r.held_back else {})}
        if self.tty:
            self.stream.write(
                f"\rt {self.t_s:8.1f} s  lap {pos.lap:4d}  slot {row['slot']:4d}  written "
                f"{r.items_written:6d}  lead {lead:6.1f} s  lag {lag:6.2f} s"
                + ("  LINK LOST" if self.lost else "")
                + ("  EXHAUSTED: on-exhausted action" if r.exhausted else "")
                + (f"  WAITING FOR LAP {row['planning_lap']}" if r.held_back else "")
                + "\x1b[K"
                + ("\n" if final else ""))
        else:
            self.stream.write(json.dumps(row, separators=(",", ":")) + "\n")
        self.stream.flush()

    def summary(self) -> dict:
        out = super().summary()
        out.update(items_written=self.ring.items_written, write_failures=self.write_failures,
                   write_failure_texts=self.failure_texts,
                   exhausted=self.ring.exhausted,
                   min_lead_s=None if math.isinf(self.min_lead_s) else round(self.min_lead_s, 1),
                   **(self.gaps.summary() if self.gaps is not None else {}),
                   lap_waits=self.lap_waits,
                   laps_planned_off_loop=getattr(getattr(self.ring.stream, "planner", None),
                                                 "planned", None),
                   stopped="signal" if self.stop_requested else None)
        return out


def say(text: str) -> None:
    sys.stderr.write(f"protean-mav patrol: {text}\n")
    sys.stderr.flush()


def check_options(options: PatrolOptions) -> None:
    if options.hours is not None and not options.hours > 0:
        raise ProteanError("--hours must be more than 0")
    if options.laps is not None and options.laps < 1:
        raise ProteanError("--laps must be 1 or more")
