"""protean-mav fleet: check a planned fleet (its file against the fleet key)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .key_access import key_access_options

EPILOG = """\b
Examples:
  protean-mav plan missions/campus_patrol.geojson -o out/fleet --vehicles 3
  protean-mav fleet check out/fleet/fleet.json
  protean-mav fleet check out/fleet/fleet.json --key team/fleet.key --json
  protean-mav fleet where out/fleet/fleet.json --at 600
  protean-mav fleet where out/fleet/fleet.json --at 900 --drop 2@700   # vehicle 2 lost at 700 s
  protean-mav fleet drop out/fleet/fleet.json 12          # vehicle 12 is lost now
  protean-mav fleet drop out/fleet/fleet.json 12 --at 700 # ... at 700 s of mission time

fleet.json is authenticated with the fleet key (HMAC-SHA256 under a key derived from it):
a file edited by hand, a vehicle folder or key swapped, is refused in one line. See
docs/fleet.md."""


@click.group("fleet", epilog=EPILOG)
def command():
    """Check a fleet planned with `plan --vehicles N`."""


@command.command("check", epilog=EPILOG)
@click.argument("fleet_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="The fleet key (default: fleet.key beside the fleet file).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@key_access_options
def check(fleet_file: Path, key_path: Path | None, as_json: bool, unlock):
    """Check FLEET_FILE against the fleet key: its MAC, and that every vehicle's key file
    is the one the fleet key derives for it and its mission files are there. Writes
    nothing."""
    from ..fleet.checks import check_fleet_folder

    report, _ = check_fleet_folder(fleet_file, key_path or fleet_file.parent / "fleet.key", unlock)
    if as_json:
        click.echo(json.dumps(report, indent=2, sort_keys=True))
        return
    click.echo(f"{fleet_file}: {len(report['vehicles'])} vehicle(s) of fleet key "
               f"{report['fleet_key_fingerprint']}, authentic")
    for v in report["vehicles"]:
        click.echo(f"  vehicle {v['system_id']}: key {v['key_fingerprint']}, "
                   f"{len(v['files'])} mission file(s)")


@command.command("where", epilog=EPILOG)
@click.argument("fleet_file", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--at", "t_s", type=float, required=True,
              help="Mission time, s since the fleet's start.")
@click.option("--drop", "drop", default=None, metavar="SYSID@SECONDS",
              help="A vehicle lost at that mission time: the others re-spaced by the "
                   "fleet's rule (docs/fleet.md).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="The fleet key (default: fleet.key beside the fleet file).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@key_access_options
def where(fleet_file: Path, t_s: float, drop: str | None, key_path: Path | None,
          as_json: bool, unlock):
    """Where every vehicle of the fleet is at mission time --at, from the fleet key alone
    (what the command post knows), after a drop if --drop says one."""
    from ..fleet.checks import check_fleet_folder, planned_fleet, system_ids
    from ..fleet.where import fleet_positions, parse_drop

    doc, fkey = check_fleet_folder(fleet_file, key_path or fleet_file.parent / "fleet.key",
                                   unlock)
    ids = system_ids(doc)
    dropped = parse_drop(drop, ids) if drop else _recorded_drop(fleet_file, fkey)
    rows = fleet_positions(planned_fleet(doc, fkey), t_s, dropped)
    if as_json:
        click.echo(json.dumps(rows, indent=2, sort_keys=True))
        return
    for r in rows:
        if r["lat"] is None:
            click.echo(f"vehicle {r['system_id']}: dropped")
        else:
            click.echo(f"vehicle {r['system_id']}: {r['lat']:.7f}, {r['lon']:.7f} "
                       f"(its timetable at {r['schedule_s']:.1f} s)")


def _recorded_drop(fleet_file: Path, fkey) -> tuple[int, float] | None:
    """The drop drop.json records beside the fleet file (checked with the fleet key)."""
    from ..fleet.records import DROP_FILE, read_drop

    path = fleet_file.parent / DROP_FILE
    if not path.is_file():
        return None
    doc = read_drop(path.read_bytes(), str(path), fkey)
    return int(doc["slot"]), float(doc["drop_s"])


@command.command("drop", epilog=EPILOG)
@click.argument("fleet_file", type=click.Path(dir_okay=False, path_type=Path))
@click.argument("system_id", type=click.IntRange(1, 255))
@click.option("--at", "t_s", type=click.FloatRange(min=0.0), default=None,
              help="Mission time of the drop, s (default: now, on the fleet's timetable "
                   "that keep-time --fleet recorded in fleet-start.json).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="The fleet key (default: fleet.key beside the fleet file).")
@key_access_options
def drop(fleet_file: Path, system_id: int, t_s: float | None, key_path: Path | None, unlock):
    """Record vehicle SYSTEM_ID lost: writes drop.json beside the fleet file (authenticated
    by the fleet key), which a running `keep-time --fleet` applies (the others re-space by
    the fleet's rule) and from which allies replay (`fleet where`). One drop per fleet."""
    import time

    from ..errors import MissionInputError
    from ..fileio import write_atomic
    from ..fleet.checks import check_fleet_folder, system_ids
    from ..fleet.records import DROP_FILE, FLEET_START_FILE, drop_document, read_start

    doc, fkey = check_fleet_folder(fleet_file, key_path or fleet_file.parent / "fleet.key",
                                   unlock)
    ids = system_ids(doc)
    if system_id not in ids:
        raise MissionInputError(f"no vehicle {system_id} in this fleet "
                                f"({', '.join(map(str, ids))})")
    out = fleet_file.parent / DROP_FILE
    if out.exists():
        raise MissionInputError(f"{out} already records a drop: one drop per fleet (the rule "
                                "re-spaces N vehicles to N - 1); plan the fleet again")
    if t_s is None:
        rec = fleet_file.parent / FLEET_START_FILE
        if not rec.is_file():
            raise MissionInputError(f"{rec} is missing (keep-time --fleet writes it once the "
                                    "fleet flies): give --at SECONDS")
        start = read_start(rec.read_bytes(), str(rec))
        rate = float(start["vehicles"][str(system_id)]["rate"])
        t_s = (time.time() - float(start["start_unix_s"])) * rate
    write_atomic(out, drop_document(fkey, system_id, ids.index(system_id), t_s,
                                    "fleet drop (operator)"))
    click.echo(f"vehicle {system_id} dropped at {t_s:.1f} s of the fleet's timetable "
               f"(recorded in {out})")
