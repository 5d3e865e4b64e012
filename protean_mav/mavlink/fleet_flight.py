"""A fleet file on MAVLink links: the set-up of ``keep-time --fleet`` (its loop is
fleet_keeper.py). Checks the fleet folder with the fleet key first (protean_mav.fleet.checks:
the file's MAC, every vehicle key derived for its slot, its mission files), opens each
distinct link once, finds each vehicle on its link by system id and refuses one that holds
another mission than its key's."""

from __future__ import annotations

import json
import time
from pathlib import Path

from ..errors import MissionInputError
from ..fleet.checks import check_fleet_folder, system_ids
from ..fleet.plan import document_timetable
from ..fleet.records import connect_map
from ..mission.start_time import START_FILE_NAME, parse_utc
from ..planning.replay import replay_for_flight
from .autopilot import find_autopilot
from .fleet_keeper import FleetKeeper, FleetMember
from .keeper_link import KeeperRun, check_vehicle_mission, open_vehicle_link
from .link import Link

__all__ = ["ground_start_unix_s", "keep_fleet_time", "open_fleet_links"]


def open_fleet_links(urls: dict[int, str], *, baud=None, signing_key=None) -> dict[str, Link]:
    """One Link per distinct URL (the vehicles sharing one are told apart by system id)."""
    links: dict[str, Link] = {}
    try:
        for url in dict.fromkeys(urls.values()):
            links[url] = open_vehicle_link(url, baud=baud, signing_key=signing_key)
    except Exception:
        for link in links.values():
            link.close()
        raise
    return links


def ground_start_unix_s(folder: Path) -> float:
    """When the vehicle of ``folder`` was started, on the ground station's clock (its
    start.json's ``ground_station_utc``; a version-1 file's ``start_utc``)."""
    path = Path(folder) / START_FILE_NAME
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissionInputError(f"{path}: this vehicle was not started (upload --fleet ... "
                                "--start writes it)") from None
    except (OSError, ValueError) as exc:
        raise MissionInputError(f"{path}: not a readable start file ({exc})") from None
    text = doc.get("ground_station_utc") or doc.get("start_utc")
    return parse_utc(text, source=str(path)).timestamp()


def fleet_keeper(fleet_file: Path, doc: dict, fkey, members: list[FleetMember], *,
                 drop_after_s: float, stream=None) -> FleetKeeper:
    """The time-keeper of a checked fleet file ``doc`` (its fleet key ``fkey``) for
    ``members``: on the fleet timetable recomputed from their plans, from the fleet key's
    start time or else the earliest vehicle start (`keep-time --fleet` and `upload
    --start --keep-time` alike)."""
    start = parse_utc(fkey.start_utc, source="fleet key").timestamp() \
        if fkey.start_utc else None
    members = sorted(members, key=lambda m: m.slot)
    timetable = document_timetable(doc, fkey, [m.run.replay.planned for m in members])[0]
    return FleetKeeper(Path(fleet_file).parent, fkey, members, float(doc["lap_s"]), timetable,
                       start_unix_s=start, drop_after_s=drop_after_s, stream=stream)


def keep_fleet_time(fleet_file: Path, key_path: Path | None, url_specs, *, baud=None,
                    signing_key=None, timeout_s: float = 15.0, duration_s=None,
                    drop_after_s: float = 20.0, unlock=None, stream=None) -> dict:
    fleet_file = Path(fleet_file)
    doc, fkey = check_fleet_folder(fleet_file, key_path or fleet_file.parent / "fleet.key",
                                   unlock)
    base = fleet_file.parent
    urls = connect_map(url_specs, system_ids(doc))
    links = open_fleet_links(urls, baud=baud, signing_key=signing_key)
    try:
        members = []
        for v in sorted(doc["vehicles"], key=lambda v: v["slot"]):
            folder = base / v["folder"]
            sid = v["system_id"]
            replay = replay_for_flight(base / v["key"], None, folder, unlock)
            link = links[urls[sid]]
            vehicle = find_autopilot(link, timeout_s=timeout_s, target_system=sid)
            check_vehicle_mission(link, vehicle, replay, time.monotonic() + 30.0)
            members.append(FleetMember(v["slot"], sid, link,
                                       KeeperRun(link, vehicle, replay, stream=stream),
                                       ground_start_unix_s(folder)))
        return fleet_keeper(fleet_file, doc, fkey, members, drop_after_s=drop_after_s,
                            stream=stream).run(duration_s=duration_s)
    finally:
        for link in links.values():
            link.close()
