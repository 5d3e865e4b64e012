"""What the vehicle holds now (mission, fence, rally), read back and written as a
``.waypoints`` (WPL 110: the mission only) or ``.plan`` file (mission, fence, rally)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import MissionInputError
from ..formats.qgc_plan import plan_json
from ..formats.wpl import waypoints_text
from ..mission.items import MissionItem
from ..mission.mavlink_enums import (
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    MAV_MISSION_TYPE_RALLY,
)
from .autopilot import Vehicle

SUFFIXES = (".waypoints", ".plan")


@dataclass(frozen=True)
class Downloaded:
    vehicle: Vehicle
    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    rally: tuple[MissionItem, ...]


def check_output(path: Path) -> None:
    if path.suffix not in SUFFIXES:
        raise MissionInputError(f"{path}: the output must end in .waypoints or .plan")


def run_download(backend, *, heartbeat_timeout_s: float = 10.0, progress_factory=None,
                 log=None) -> Downloaded:
    """Connect and read mission, fence and rally (each by the backend's chosen path)."""
    say = log or (lambda _t: None)
    vehicle = backend.connect(heartbeat_timeout_s)
    say(f"found {vehicle.describe()}")
    got = {}
    for mtype, label in ((MAV_MISSION_TYPE_MISSION, "mission"),
                         (MAV_MISSION_TYPE_FENCE, "fence"), (MAV_MISSION_TYPE_RALLY, "rally")):
        p = progress_factory(f"{label} download") if progress_factory else None
        got[mtype] = tuple(backend.download(mtype, p))
        if p is not None and hasattr(p, "finish"):
            p.finish()
        say(f"{label}: {len(got[mtype])} items")
    return Downloaded(vehicle, got[0], got[1], got[2])


def file_text(d: Downloaded, path: Path, log=None) -> str:
    """The output file's text (its format from the suffix)."""
    say = log or (lambda _t: None)
    home, items = d.vehicle.layout_of(len(d.mission)).without_home(d.mission)
    if path.suffix == ".waypoints":
        if d.fence or d.rally:
            say(f"{len(d.fence)} fence and {len(d.rally)} rally items not written: a "
                f".waypoints file holds the mission only (use .plan)")
        if home is None:
            home = MissionItem(seq=0, frame=0, command=16)  # no home item on this autopilot
        return waypoints_text(items, home)
    if not items:
        raise MissionInputError("the vehicle holds no mission items: nothing to write as "
                                "a .plan (a .waypoints file can hold home alone)")
    lonlat_alt = (home.lon_deg, home.lat_deg, float(home.z)) if home else (0.0, 0.0, 0.0)
    vehicle = "copter" if d.vehicle.is_copter else "rover"
    return plan_json(items, list(d.fence), lonlat_alt, vehicle, rally_items=list(d.rally))
