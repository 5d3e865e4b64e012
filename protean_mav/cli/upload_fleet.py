"""protean-mav upload FLEET.json: every vehicle of a planned fleet (``plan --vehicles N``)
uploaded over one link or one each, then started one after another, then (--keep-time) held
to the fleet's one timetable. A vehicle that fails leaves the others as they were and is
named in one line (FleetUploadError). The single-vehicle upload is cli/upload.py's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ..errors import ProteanError
from .vehicle_upload import VehicleUpload, check_flags, check_key_matches


class FleetUploadError(ProteanError):
    """One vehicle of a fleet failed; the message says which and what the others hold."""

    def __init__(self, text: str, exit_code: int):
        super().__init__(text)
        self.exit_code = exit_code


def fleet_file_of(source: Path) -> Path | None:
    """SOURCE as a fleet file: FILE.json of format protean-mav-fleet, or a folder holding
    fleet.json (and no mission.plan of its own)."""
    p = Path(source)
    if p.is_dir() and (p / "fleet.json").is_file() and not (p / "mission.plan").exists():
        return p / "fleet.json"
    if p.suffix == ".json" and p.is_file():
        from ..fleet.document import FORMAT

        try:
            head = p.read_bytes()[:4096]
        except OSError:
            return None
        if FORMAT.encode() in head:
            return p
    return None


def upload_fleet(fleet_file: Path, urls, only, *, start, keep_time, unlock, drop_after_s,
                  **opts) -> None:
    """Every vehicle of the fleet (or --only's, in that order): all uploaded, then (with
    --start) all started one after another; a failing one stops the run before any start,
    naming it. Then --keep-time holds them all to the fleet's timetable."""
    from ..errors import MissionInputError
    from ..fleet.checks import check_fleet_folder, system_ids
    from ..fleet.records import connect_map
    from ..formats.mission_source import load_mission_source

    if keep_time and not start:
        raise MissionInputError("--keep-time needs --start (it holds a started mission)")
    check_flags(False, start, opts["verify"], keep_time, opts["backend"])
    doc, fkey = check_fleet_folder(fleet_file, fleet_file.parent / "fleet.key", unlock)
    ids = system_ids(doc)
    links = connect_map(urls, ids)
    order = ids if not only else _only(only, ids)
    by_id = {v["system_id"]: v for v in doc["vehicles"]}
    base = fleet_file.parent
    ups: list[tuple[int, VehicleUpload]] = []
    done: list[int] = []
    try:
        for sid in order:
            src = load_mission_source(base / by_id[sid]["folder"])
            up = VehicleUpload(src, links[sid], sid, label=f"vehicle {sid}: ", **opts)
            ups.append((sid, up))
            try:
                up.send()
            except ProteanError as exc:
                rest = [s for s in order if s != sid]
                held = (f"vehicle(s) {', '.join(map(str, done))} hold their new missions, "
                        if done else "")
                untouched = [s for s in rest if s not in done]
                raise FleetUploadError(
                    f"vehicle {sid}: {exc} (it keeps its old mission and fence; "
                    + held + (f"{', '.join(map(str, untouched))} untouched, " if untouched
                              else "")
                    + "none started)", exc.exit_code) from None
            done.append(sid)
        members = _fleet_members(doc, base, ups, unlock) if keep_time else None
        begun: list[int] = []
        for sid, up in ups:
            try:
                if start and opts["backend"] == "pymavlink":
                    up.link_be.link.discard_backlog()  # unread since its upload
                started = up.start() if start else None
            except ProteanError as exc:
                raise FleetUploadError(
                    f"vehicle {sid}: not started: {exc} (every vehicle holds its new "
                    f"mission; started: {', '.join(map(str, begun)) or 'none'})",
                    exc.exit_code) from None
            up.done(started)
            begun.append(sid)
            if members is not None:
                members[sid].start(started)
        click.echo(f"protean-mav: fleet: {len(ups)} vehicle(s) uploaded"
                   + (", started" if start else ""))
        if members is not None:
            from ..mavlink.fleet_flight import fleet_keeper, open_fleet_links

            # the time-keeper reads each link once: the vehicles sharing one are told
            # apart by system id (each upload had its own socket)
            for _, up in ups:
                up.close()
            shared = open_fleet_links({s: links[s] for s, _ in ups}, baud=opts["baud"],
                                      signing_key=opts["signing_key"])
            try:
                kept = [m.member_on(shared[links[sid]]) for sid, m in members.items()]
                fleet_keeper(fleet_file, doc, fkey, kept, drop_after_s=drop_after_s).run()
            finally:
                for link in shared.values():
                    link.close()
    finally:
        for _, up in ups:
            up.close()


class _Member:
    """A vehicle the time-keeper will hold once it is started: its key's schedule is
    computed before any vehicle starts (seconds of re-planning each), so the keeper runs
    from the first start on."""

    def __init__(self, slot, up, replay):
        self.slot, self.up, self.replay = slot, up, replay
        self.started: Any = None

    def start(self, started) -> None:
        self.started = started

    def member_on(self, link):
        """Its FleetMember on ``link`` (the one link of its URL)."""
        from ..mavlink.fleet_keeper import FleetMember
        from ..mavlink.keeper_link import KeeperRun
        from ..planning.replay import Replay

        vehicle, started = self.up.report.vehicle, self.started
        assert started is not None  # every member was started before the keeper runs
        run = KeeperRun(link, vehicle, Replay(self.replay.planned, started.start))
        return FleetMember(self.slot, vehicle.system_id, link, run,
                           started.started_utc.timestamp())


def _fleet_members(doc, base: Path, ups, unlock) -> dict:
    from ..planning.replay import Replay

    by_id = {v["system_id"]: v for v in doc["vehicles"]}
    out = {}
    for sid, up in ups:
        v = by_id[sid]
        replay = Replay.from_key_file(base / v["key"], None, unlock)
        check_key_matches(replay, up.src)
        out[sid] = _Member(v["slot"], up, replay)
    return out


def _only(text: str, ids: list[int]) -> list[int]:
    from ..errors import MissionInputError

    try:
        out = [int(x) for x in text.split(",")]
    except ValueError:
        raise MissionInputError(f"--only takes system ids, e.g. 13,11, got {text!r}") from None
    bad = [s for s in out if s not in ids]
    if bad or len(set(out)) != len(out):
        raise MissionInputError(f"--only {text}: not each a vehicle of this fleet once "
                                f"({', '.join(map(str, ids))})")
    return out


#: Said once per upload without --signing-key (docs/upload.md, "Signing").
