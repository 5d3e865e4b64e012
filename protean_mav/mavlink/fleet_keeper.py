"""``keep-time --fleet``: hold every vehicle of a fleet to the fleet's one timetable, over
one link (several system ids, told apart by each message's source system and addressed by
target_system, as MAVProxy and ArduPilot route) or one link each.

Each vehicle is one ``KeeperRun`` (keeper_link.py, the single vehicle's law) whose mission
time is shifted onto the fleet's: its start.json (``upload --start``) says when it started
on the ground station's clock, the earliest start of the fleet (or the fleet key's
``start_utc``) is the timetable's zero, and a vehicle started ``d`` seconds later is
``d x rate`` seconds behind at its own start (protean_mav.fleet.records): the law catches it
up within its speed reserve, whatever order the vehicles were started in.

A vehicle is dropped when its link stays lost for ``drop_after_s`` of its own time (the
drop time is then the fleet's time when that is noticed, so that the others' re-spacing
starts when they can fly it), or when ``drop.json`` appears beside the fleet file
(``protean-mav fleet drop SYSID``). Then the others are re-spaced by protean_mav.fleet.drop from the drop time alone, the record is
written (authenticated by the fleet key) for allies, and the dropped vehicle is no longer
commanded. One drop per fleet: the rule re-spaces N to N - 1.
"""

from __future__ import annotations

import json
import select
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import LinkError
from ..fileio import write_atomic
from ..fleet.document import FleetFileError
from ..fleet.drop import Respacing
from ..fleet.keys import FleetKey
from ..fleet.records import DROP_FILE, FLEET_START_FILE, drop_document, read_drop, start_document
from ..fleet.spacing import Timetable
from ..fleet.where import fleet_clock, fleet_respacing
from .keeper_link import KeeperRun
from .link import Link

__all__ = ["FleetMember", "FleetKeeper"]

DROP_POLL_S = 0.5  # wall seconds between looks for drop.json
#: messages read from one link, per vehicle on it, before the next link's turn (3 ms): a
#: link that carries two vehicles carries twice the telemetry, and with one share for
#: every link its backlog grew twice as fast
DRAIN_PER_VEHICLE = 100
#: Positions at 4 Hz of the vehicle's time (one vehicle's keep-time asks 10 Hz): the law was
#: tuned with fixes 0.1 to 0.8 s apart (planning/timekeeper.py), and one process holding
#: several simulators at speed-up reads every vehicle's stream.
FIX_INTERVAL_US = 250_000


@dataclass
class FleetMember:
    slot: int
    system_id: int
    link: Link  # shared by the members on one link
    run: KeeperRun
    ground_start_unix_s: float  # its start.json's ground_station_utc
    dropped: bool = False
    gone: bool = False  # its link lost after the fleet's one drop: no longer waited for


class FleetKeeper:
    def __init__(self, fleet_dir: Path, fkey: FleetKey, members: list[FleetMember],
                 lap_s: float, timetable: Timetable, *, start_unix_s: float | None = None,
                 drop_after_s: float = 20.0, stream=None):
        self.dir, self.fkey, self.lap_s = Path(fleet_dir), fkey, lap_s
        self.members = sorted(members, key=lambda m: m.slot)
        self.drop_after_s = drop_after_s
        self.stream = stream if stream is not None else sys.stdout
        self.start_unix_s = (start_unix_s if start_unix_s is not None
                             else min(m.ground_start_unix_s for m in self.members))
        self.rule: Respacing | None = None
        self.timetable = timetable  # the fleet's (fleet.plan.document_timetable)
        self._start_written = False
        self._next_drop_poll = 0.0
        for m in members:
            m.run.label = m.system_id
            m.run.tty = False
            m.run.mission_offset_s = self._offset_of(m)
            m.run.timetable = fleet_clock(timetable, m.slot)
        self.links = list({id(m.link): m.link for m in members}.values())

    def _offset_of(self, m: FleetMember):
        def offset() -> float | None:
            rate = m.run.clock.rate
            if rate is None:
                return None  # its SIM_SPEEDUP (or real time) is not known yet
            return (m.ground_start_unix_s - self.start_unix_s) * rate
        return offset

    # ---- records ------------------------------------------------------------------------
    def _write_start(self) -> None:
        if self._start_written or any(m.run.clock.rate is None for m in self.members):
            return
        rows = {m.system_id: {"slot": m.slot, "rate": m.run.clock.rate,
                              "ground_start_unix_s": round(m.ground_start_unix_s, 6),
                              "offset_s": round(m.run.mission_offset_s() or 0.0, 3)}
                for m in self.members}
        write_atomic(self.dir / FLEET_START_FILE,
                     start_document(self.start_unix_s, "earliest vehicle start", rows))
        self._start_written = True

    def now_s(self) -> float:
        """The fleet's mission time now, on the freshest vehicle clock."""
        live = [m for m in self.members if not m.dropped and m.run.lags]
        if live:
            return max(m.run.lags[-1][0] for m in live)
        rate = next((m.run.clock.rate for m in self.members if m.run.clock.rate), 1.0)
        return (time.time() - self.start_unix_s) * rate

    def drop(self, m: FleetMember, drop_s: float, reason: str, *, write: bool = True) -> None:
        if self.rule is not None:
            return  # one drop per fleet (the rule re-spaces N to N - 1)
        self.rule = rule = fleet_respacing([x.run.replay.planned for x in self.members],
                                           self.lap_s, m.slot, drop_s)
        m.dropped = True
        if write:
            write_atomic(self.dir / DROP_FILE,
                         drop_document(self.fkey, m.system_id, m.slot, drop_s, reason))
        for other in self.members:
            if other is not m:
                other.run.timetable = fleet_clock(self.timetable, other.slot, rule)
        self._say({"drop": {"system_id": m.system_id, "drop_s": round(drop_s, 2),
                            "reason": reason, "respacing_s": rule.duration_s,
                            "shifts": {str(x.system_id): round(rule.shifts[x.slot], 4)
                                       for x in self.members if x is not m}}})

    def _poll_drop_file(self, now: float) -> None:
        if self.rule is not None or now < self._next_drop_poll:
            return
        self._next_drop_poll = now + DROP_POLL_S
        path = self.dir / DROP_FILE
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return
        doc = read_drop(raw, str(path), self.fkey)
        m = next((x for x in self.members if x.system_id == doc["system_id"]), None)
        if m is None:
            raise FleetFileError(f"{path}: no vehicle {doc['system_id']} in this fleet")
        self.drop(m, float(doc["drop_s"]), doc.get("reason", "fleet drop"), write=False)

    def _watch_links(self, now: float) -> None:
        for m in self.members:
            rate = m.run.clock.rate or 1.0
            if m.run.lost and (now - m.run.last_rx) * rate > self.drop_after_s and m.run.lags:
                silent_s = (now - m.run.last_rx) * rate
                if self.rule is not None:
                    if not (m.dropped or m.gone):
                        m.gone = True
                        self._say({"lost": {"system_id": m.system_id, "silent_s":
                                            round(silent_s, 1), "note": "not re-spaced: "
                                            "one drop per fleet"}})
                    continue
                # the re-spacing starts now, when the others learn of the drop: from its
                # last fix (drop_after_s ago) they would start drop_after_s x |shift| / R
                # behind their new timetables (campus: 1.7 s, 1.8 m) and catch up by feedback
                last_fix_s = m.run.lags[-1][0]
                self.drop(m, max(self.now_s(), last_fix_s),
                          f"link lost for {silent_s:.0f} s of its time (--drop-after "
                          f"{self.drop_after_s:g}; its last fix at {last_fix_s:.1f} s)")
                return

    def _say(self, row: dict) -> None:
        self.stream.write(json.dumps(row, separators=(",", ":")) + "\n")
        self.stream.flush()

    # ---- the loop -----------------------------------------------------------------------
    def run(self, *, duration_s: float | None = None) -> dict:
        end = None if duration_s is None else time.monotonic() + duration_s
        for link in self.links:
            link.discard_backlog()  # telemetry that waited while the others were started
        for m in self.members:
            m.link.set_message_interval(m.system_id, m.run.vehicle.component_id,
                                        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                        FIX_INTERVAL_US)
        while end is None or time.monotonic() < end:
            active = [m for m in self.members if not (m.dropped or m.gone or m.run.finished)]
            if not active:
                break
            now = time.monotonic()
            due = min(m.run.housekeeping(now) for m in active)
            self._write_start()
            self._poll_drop_file(now)
            self._watch_links(now)
            self._wait(max(0.0, due - time.monotonic()))
            for link in self.links:  # a share of each in turn: one busy link starves none
                self._read_turn(link)
        out: dict[str, dict] = {"fleet": {str(m.system_id): {**m.run.summary(), "dropped": m.dropped,
                                            "lost": m.gone}
                         for m in self.members}}
        if self.rule is not None:
            out["drop"] = {"slot": self.rule.dropped_slot, "drop_s": self.rule.drop_s}
        self._say({"summary": out})
        return out

    def _read_turn(self, link: Link) -> None:
        """Up to DRAIN_PER_VEHICLE messages of ``link`` per vehicle on it, each to the
        vehicle that sent it; of its positions only the newest is steered by. A fix costs the law about a
        millisecond (the lag on the timetable), a parse some 30 us: at 15x three vehicles
        send 180 fixes a wall second, and a keeper that took every one fell behind on a
        loaded 2-core machine, then steered by seconds-old fixes (vehicle 12 commanded
        twice in 150 s, 18 s behind). One fresh fix a turn keeps the law on the present
        whatever the load; every other message (ACKs, the current item, the clock's) is
        handled in order, before it."""
        newest: dict[int, object] = {}
        mine = {m.system_id: m for m in self.members if m.link is link and not m.dropped}
        for _ in range(DRAIN_PER_VEHICLE * max(1, len(mine))):
            msg = link.recv(0.0)
            if msg is None:
                break
            m = mine.get(msg.get_srcSystem())
            if m is None:
                continue
            if msg.get_type() == "GLOBAL_POSITION_INT":
                newest[m.system_id] = msg
            else:
                m.run.handle(msg)
        for sid, msg in newest.items():
            mine[sid].run.handle(msg)

    def _wait(self, timeout_s: float) -> None:
        fds = [fd for fd in (link.fileno() for link in self.links) if fd is not None]
        if not fds:
            time.sleep(min(timeout_s, 0.005))
            return
        try:
            select.select(fds, [], [], timeout_s)
        except (OSError, ValueError) as exc:
            raise LinkError(f"fleet links failed: {exc}") from None
