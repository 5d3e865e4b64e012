"""What the pages are drawn from: a key (or the output folder of ``plan`` holding one),
checked against the mission files and the start.json beside it.

One rule for both commands: a key whose folder holds a mission.plan of another mission
(``key_mismatch``) is refused (KeyFileError); the start.json that ``upload --start`` wrote
there gives the start time and the vehicle's system id.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..encryption import Unlock
from ..errors import KeyFileError, MissionInputError
from ..formats.mission_source import load_mission_source
from ..mission.start_time import MissionStart, read_start
from ..planning.key import load_key
from ..planning.key_binding import key_mismatch, planned_from_key
from ..planning.planned import PlannedMission
from ..planning.replay import Replay

__all__ = ["LoadedMission", "load_mission"]


@dataclass
class LoadedMission:
    key_path: Path
    planned: PlannedMission
    replay: Replay  # start set when known
    system_id: int | None  # the vehicle start.json names, if any


def load_mission(path: str | Path, unlock: Unlock | None = None) -> LoadedMission:
    """The mission of an output folder of ``plan`` or of a key file (opened with ``unlock``
    when encrypted)."""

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
    endless = Replay.from_key(key) if key.endless else None  # its route: the bounded plan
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
