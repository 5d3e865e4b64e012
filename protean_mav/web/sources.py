"""What the pages are drawn from: a key (or the output folder of ``plan`` holding one),
checked against the mission files and the start.json beside it.

One rule for both commands: a key whose folder holds a mission.plan of another mission
(``key_mismatch``) is refused (KeyFileError); the start.json that ``upload --start`` wrote
there gives the start time and the vehicle's system id.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..encryption import Unlock
from ..errors import KeyFileError, MissionInputError
from ..fleet.checks import check_fleet_folder
from ..fleet.document import FleetFileError
from ..fleet.drop import Respacing
from ..fleet.plan import document_timetable, schedules_xy
from ..fleet.records import DROP_FILE, read_drop
from ..fleet.where import fleet_clock, fleet_respacing
from ..formats.mission_source import load_mission_source
from ..mission.start_time import MissionStart, read_start
from ..planning.endless_laps import FitWatch
from ..planning.key import load_key
from ..planning.key_binding import key_mismatch, planned_from_key
from ..planning.planned import PlannedMission
from ..planning.replay import Replay
from .fleet_view import SENSOR_RANGE_M, RouteWatch

__all__ = ["LoadedFleet", "LoadedMission", "load_fleet", "load_mission"]


@dataclass
class LoadedMission:
    key_path: Path
    planned: PlannedMission
    replay: Replay  # start set when known
    system_id: int | None  # the vehicle start.json names, if any
    # a fleet's vehicle: mission time -> time on its own schedule (the fleet timetable;
    # None once it has dropped out)
    schedule_time: Callable[[float], float | None] | None = None


def load_mission(path: str | Path, unlock: Unlock | None = None,
                 fit_watch: FitWatch | None = None) -> LoadedMission:
    """The mission of an output folder of ``plan`` or of a key file (opened with ``unlock``
    when encrypted); ``fit_watch``: an endless timetable's late-lap notes (``lap_fit.
    LapFitNotes``)."""

    p = Path(path)
    if p.is_dir():
        key_path = p / "patrol.key"
        if not key_path.is_file():
            raise MissionInputError(f"{p} holds no patrol.key: not an output folder of "
                                    "`protean-mav plan` (or give the key file)")
    elif p.is_file():
        key_path = p
    else:
        raise MissionInputError(f"{p}: no such output folder or key file")
    key = load_key(key_path, unlock)
    # an endless key's route is the bounded plan
    endless = Replay.from_key(key, fit_watch=fit_watch) if key.endless else None
    planned = endless.planned if endless is not None else planned_from_key(key)
    folder = key_path.parent
    plan_file = folder / "mission.plan"
    if plan_file.is_file():
        src = load_mission_source(plan_file)
        why = key_mismatch(planned, src.items, layout=src.layout)
        if why is not None:
            raise KeyFileError(f"{key_path} is the key of another mission than {plan_file} "
                               f"(it has {why}); re-plan, or give the right key")
    start: MissionStart | None = None
    system_id = None
    start_file = folder / "start.json"
    if start_file.is_file():
        start = read_start(start_file)
        try:
            system_id = int(json.loads(start_file.read_text())["vehicle"]["system_id"])
        except (KeyError, TypeError, ValueError):
            system_id = None
    if endless is not None:  # the endless timetable (planning/endless.py), lap by lap
        endless._set_start(start or key.start_utc)
        return LoadedMission(key_path, planned, endless, system_id)
    return LoadedMission(key_path, planned, Replay(planned, start or key.start_utc), system_id)


class DropWatch:
    """The fleet clock of every vehicle (fleet.where.fleet_clock) with the drop that
    drop.json records beside the fleet file, once it appears (keep-time --fleet writes it
    when it drops a vehicle, `fleet drop` when an operator does): the command post then
    predicts the others on the re-spaced timetable, as the time-keeper flies them and
    `fleet where` replays them, and the dropped vehicle nowhere. The file is looked for at
    most every ``poll_s`` (wall); read once, the drop holds (one drop per fleet)."""

    def __init__(self, path: Path, fkey, timetable, planned: list[PlannedMission],
                 lap_s: float, *, poll_s: float = 0.5, clock=time.monotonic):
        self.path, self.fkey, self.timetable = path, fkey, timetable
        self.planned, self.lap_s = planned, lap_s
        self.poll_s, self.clock = poll_s, clock
        self.rule: Respacing | None = None
        self._next_look = -float("inf")
        self._refused = False
        self._clocks = [fleet_clock(timetable, k) for k in range(len(planned))]

    def _look(self) -> None:
        now = self.clock()
        if self.rule is not None or now < self._next_look:
            return
        self._next_look = now + self.poll_s
        try:
            raw = self.path.read_bytes()
        except FileNotFoundError:
            return
        try:
            doc = read_drop(raw, str(self.path), self.fkey)
        except FleetFileError as exc:  # not this fleet key's: said once, not applied
            if not self._refused:
                self._refused = True
                sys.stderr.write(f"protean-mav serve: {exc}; predicting without it\n")
            return
        self.rule = fleet_respacing(self.planned, self.lap_s, int(doc["slot"]),
                                    float(doc["drop_s"]))
        self._clocks = [fleet_clock(self.timetable, k, self.rule)
                        for k in range(len(self.planned))]

    def schedule_time(self, slot: int, t_s: float) -> float | None:
        """Vehicle ``slot``'s own-schedule time at fleet time ``t_s``; None once it has
        dropped out (``t_s`` past its drop)."""
        self._look()
        rule = self.rule
        if rule is not None and slot == rule.dropped_slot and t_s >= rule.drop_s:
            return None
        return self._clocks[slot](t_s)[0]


@dataclass
class LoadedFleet:
    missions: dict[int, LoadedMission]  # sysid -> its mission, on the fleet timetable
    watch: RouteWatch  # the route, for gaps and idleness
    timetable_xy_at: Callable  # fleet time -> (N, T, 2): every vehicle on the timetable
    drops: DropWatch  # the drop drop.json records, once it does


def load_fleet(fleet_file: str | Path, key_path: str | Path | None,
               unlock: Unlock | None = None, sensor_range_m: float | None = None
               ) -> LoadedFleet:
    """A planned fleet (``plan --vehicles N``): its fleet file checked against its fleet key
    (default: fleet.key beside it; protean_mav.fleet.checks), each vehicle's mission from
    its key (as ``load_mission``), and the fleet timetable recomputed from those plans
    (protean_mav.fleet.plan.document_timetable: the planner's, from the recorded offsets)."""
    fleet_file = Path(fleet_file)
    doc, fkey = check_fleet_folder(fleet_file, Path(key_path) if key_path is not None
                                   else fleet_file.parent / "fleet.key", unlock)
    vehicles = sorted(doc["vehicles"], key=lambda v: v["slot"])
    loaded = []
    for v in vehicles:
        m = load_mission(fleet_file.parent / v["key"], unlock)
        if m.system_id is not None and m.system_id != v["system_id"]:
            raise MissionInputError(
                f"{fleet_file}: vehicle {v['system_id']}'s start.json says its mission was "
                f"started on system {m.system_id}")
        m.system_id = int(v["system_id"])
        loaded.append(m)
    planned = [m.planned for m in loaded]
    lap_s = float(doc["lap_s"])
    timetable, frame, route = document_timetable(doc, fkey, planned)
    drops = DropWatch(fleet_file.parent / DROP_FILE, fkey, timetable, planned, lap_s)
    for slot, m in enumerate(loaded):  # the fleet clock the time-keeper flies (fleet.where)
        m.schedule_time = lambda t, k=slot: drops.schedule_time(k, t)
    watch = RouteWatch(route, frame, lap_s, timetable.arc_time_s,
                       SENSOR_RANGE_M if sensor_range_m is None else sensor_range_m)
    return LoadedFleet({int(v["system_id"]): m for v, m in zip(vehicles, loaded)}, watch,
                       schedules_xy(planned, frame, timetable), drops)
