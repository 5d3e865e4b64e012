"""protean-mav plan: GeoJSON patrol -> protean mission files + key."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .key_access import key_access_options
from .options import limit_options, limits_from, mission_parameter_options, parse_timing
from .plan_fleet import fleet_options, plan_fleet_files, take_fleet_options


@click.command(
    "plan",
    epilog="""\b
Examples:
  protean-mav plan missions/campus_patrol.geojson -o out/campus
  protean-mav plan missions/case1_octagon.geojson -o out/oct --laps 12 --json
  protean-mav keygen team.key && protean-mav plan area.geojson -o out/a --key team.key
  protean-mav plan missions/case1_octagon.geojson -o out/paper --source catmap
  protean-mav plan field/area.gpkg -o out/field      # GeoPackage, Shapefile, KML: gis extra
  protean-mav plan area.geojson -o out/a --max-accel 1.5 --max-yaw-rate 60 --speed-reserve 20
  protean-mav plan area.geojson -o out/a --passphrase   # the key encrypted (age scrypt)
  protean-mav plan missions/campus_patrol.geojson -o out/fleet --vehicles 3  # docs/fleet.md
  protean-mav plan missions/campus_patrol.geojson -o out/kt --keyed-timing 0.4,4

MISSION is GeoJSON, or (with `pip install 'protean-mav[gis]'`) a GeoPackage, Shapefile
or KML file whose features carry a `role` attribute or sit in one layer per role.
Writes OUTDIR/mission.plan (QGroundControl), OUTDIR/mission.waypoints (QGC WPL 110,
Mission Planner / MAVProxy), OUTDIR/path.geojson (any GIS), and the secret key
(OUTDIR/patrol.key unless --key names one; mode 0600). Same key + same mission gives
byte-identical files. The schedule allies replay is, by default, the vehicle's
kinematics (its limits, or the autopilot's defaults) flying the mission; the timing and
limits used are recorded in the key and shown by --json. With --passphrase the key is
written encrypted (age -d reads it back with the passphrase); an encrypted --key is read
with its passphrase (or --identity) and, when plan binds the mission to it, written back
encrypted the same way: the plaintext never reaches the disk.
The --limit-* flags bound what one mission file may ask for (a file of 16 MiB, 10,000
route and 10,000 area vertices, 1,000,000 path points, 10,000 mission items by default):
a mission over one is refused in one line naming the flag that raises it, before the
work. All files, the key included, are written together or not at all, with mode 0600:
they hold the future path.""",
)
@click.argument("mission", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--out", "outdir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Mission key to use (created here if missing). Default: OUTDIR/patrol.key.")
@mission_parameter_options
@click.option("--max-items", type=int,
              help="Autopilot mission capacity: reduce laps to fit (also raises --limit-items).")
@click.option("--start", "start_utc", help="Planned start time (ISO-8601), stored in a new key.")
@click.option("--source", type=click.Choice(["keyed", "catmap"]),
              help="Entropy source of a new key: keyed (HMAC-SHA256, the default) or the "
                   "paper's catmap (falls to a state-recovery attack, docs/adversary.md).")
@click.option("--passphrase", is_flag=True,
              help="Write the key encrypted under a passphrase (asked twice on the terminal, "
                   "or --passphrase-file / $PROTEAN_MAV_PASSPHRASE).")
@click.option("--endless", is_flag=True,
              help="An endless patrol (flown with `protean-mav patrol`): the key records it, "
                   "every lap lasts t_max, laps without end; writes the key and "
                   "path.geojson (the first laps), no mission file.")
@click.option("--keyed-timing", "keyed_timing_text", metavar="SPREAD,GROUP",
              help="A new key with keyed timing (key-format version 5, docs/adversary.md): "
                   "the zig-zag's speed drawn from the key too, one factor in 1 +- SPREAD "
                   "per GROUP segments, each lap's time unchanged; e.g. 0.4,4.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@fleet_options
@limit_options
@key_access_options
def command(mission, outdir, key_path, max_items, start_utc, source, passphrase, endless,
            keyed_timing_text, as_json, unlock, **overrides):
    """Plan a protean patrol mission from a GeoJSON (or GeoPackage, Shapefile, KML) file."""
    from contextlib import contextmanager
    from dataclasses import replace

    from ..encryption import Protection
    from ..errors import MissionInputError
    from ..mission.bundled import resolve
    from ..mission.geojson import load_mission, validate_params
    from ..mission.limits import LimitError
    from ..planning.capacity import fit_capacity
    from ..planning.key import DEFAULT_SOURCE, key_file_bytes, open_key, parse_start
    from ..planning.key_binding import bind_key
    from ..planning.outputs import render_outputs, summary
    from ..planning.plan_mission import plan_new_key, plan_new_mission
    from ..planning.planned import item_count

    fleet = take_fleet_options(overrides)  # --vehicles, --system-ids, --min-separation
    keyed_timing = parse_timing(keyed_timing_text)
    limits = limits_from(overrides)
    if max_items is not None:  # the vehicle's capacity, as told: a plan up to it is wanted
        limits = replace(limits, items=max(limits.items, max_items))
    path = resolve(mission)  # missions/NAME.geojson: also the bundled copy
    geo = load_mission(path, limits)
    if overrides.get("tmax_s") is not None and overrides.get("speed_mps") is not None:
        raise MissionInputError("give --tmax or --speed, not both")
    params = geo.params
    if overrides.get("tmax_s") is not None:  # the command line's choice replaces the file's
        params = replace(params, speed_mps=None)
    if overrides.get("speed_mps") is not None:
        params = replace(params, tmax_s=None)
    geo = replace(geo, params=validate_params(params.merged(overrides), "command line"))
    if keyed_timing is not None and (fleet.wanted(geo) or endless):
        raise MissionInputError("--keyed-timing is for one bounded patrol (not yet a fleet "
                                "or --endless)")
    if fleet.wanted(geo):  # a fleet: protean_mav.cli.plan_fleet writes its files
        return plan_fleet_files(geo, path, outdir, key_path, fleet, start_utc=start_utc,
                                source=source, passphrase=passphrase, endless=endless,
                                max_items=max_items, as_json=as_json, unlock=unlock,
                                limits=limits)

    key_path = key_path or outdir / "patrol.key"
    creating = not key_path.exists()
    wanted = source or geo.params.source  # the command line over the file
    if keyed_timing is not None and (not creating or wanted == "catmap"):
        raise MissionInputError("--keyed-timing makes a new keyed key (an existing key keeps "
                                "its own timing; a cat-map key has none): plan into a new "
                                "folder without --key and --source catmap")
    if endless and max_items is not None:
        raise MissionInputError("--max-items does not apply to --endless: `patrol` fits its "
                                "ring to the vehicle's capacity (or --slots)")
    if endless and wanted == "catmap":
        from ..planning.key import endless_refusal, new_key

        raise MissionInputError(str(endless_refusal(new_key("catmap"))))
    @contextmanager
    def named():  # the planner's limits name the mission; the user knows the file
        try:
            yield
        except LimitError as exc:
            raise LimitError(f"{path}: {exc}") from None

    def draw_key():
        return plan_new_key(geo, start_utc or None, source=wanted or DEFAULT_SOURCE,
                            limits=limits, timing=keyed_timing)

    seal: Protection | None = None  # how the key file is written: plaintext, or sealed
    sealed_to_recipients = encrypting = False
    with named():
        if creating:  # a fresh key, drawn again if its laps need more speed than it has
            if start_utc:
                parse_start(start_utc)
            if passphrase:  # asked before the planning, not after
                seal = Protection(passphrase=unlock.new_passphrase(key_path))
            planned, key = draw_key()
        else:
            kf = open_key(key_path, unlock)
            key, seal = kf.key, kf.protection  # a passphrase key is sealed again with its own
            sealed_to_recipients = kf.sealed and seal is None
            if sealed_to_recipients and (key.mission is None or passphrase):
                _refuse_rewrite(key_path)  # binding it would rewrite it
            encrypting = passphrase and not kf.sealed  # --passphrase on a plaintext key
            if encrypting:
                seal = Protection(passphrase=unlock.new_passphrase(key_path))
            if start_utc and key.start_utc != start_utc:
                raise MissionInputError("--start can only be set when the key is created")
            if wanted and wanted != key.source:
                raise MissionInputError(
                    f"{key_path} is a {key.source} key but source {wanted} was asked for; "
                    "make a new key or drop --source"
                )
            planned = plan_new_mission(geo, source=key.entropy(), limits=limits)
    if max_items is not None:
        planned, note = fit_capacity(planned, key, max_items)
        if note:
            click.echo(f"protean-mav: {note}", err=True)
    endless = endless or key.endless
    if endless:
        planned, key, changed, note = _endless_bound(planned, key)
        why = _unfit(key)
        for _ in range(1, NEW_ENDLESS_DRAWS if creating else 1):
            if why is None:
                break
            # a fresh key whose first laps overrun: drawn again, as plan_new_key draws a key
            # again whose laps need more speed than the vehicle has (its docstring: what
            # rejecting a key tells an adversary)
            with named():
                planned, key = draw_key()
            planned, key, changed, note = _endless_bound(planned, key)
            why = _unfit(key)
        if note:
            click.echo(f"protean-mav: {note}", err=True)
        _say_unfit(why, key, path, creating)
    else:
        key, changed = bind_key(key, planned)
    limits.check("items", item_count(planned), str(path),
                 f"{planned.geo.params.laps} lap(s); --max-items N flies fewer laps to fit N")
    rewrite = creating or changed or encrypting
    if sealed_to_recipients and changed:
        _refuse_rewrite(key_path)
    outputs = render_outputs(planned)
    if endless:  # the vehicle gets its items from `patrol`, lap by lap, never a file
        outputs = {n: t for n, t in outputs.items() if n == "path.geojson"}

    from ..fileio import write_many_atomic

    # The mission files and the key in one atomic batch: a failure writes none of them
    # (never a mission without its key). All are secret: the files hold the future path.
    files: dict[Path, str | bytes] = {outdir / name: text for name, text in outputs.items()}
    if rewrite:
        files[key_path] = key_file_bytes(key, seal)  # what key.save_key writes
    write_many_atomic(files, secret=True)
    if not endless and seal is None and not sealed_to_recipients:
        # the track `replay` reads before planning (planning.schedule_cache); not for an
        # encrypted key, which the cache would copy in plaintext
        from ..planning.replay import Replay

        Replay(planned).cache(key)

    info = summary(planned, key)
    info["key_encrypted"] = seal is not None or sealed_to_recipients
    info["files"] = [str(outdir / n) for n in outputs] + [str(key_path)]
    if as_json:
        click.echo(json.dumps(info, indent=2, sort_keys=True))
    else:
        _print_human(info, sys.stdout)


#: Fresh keys `plan --endless` draws before it refuses the mission: about 1 fresh key in 12
#: of the bundled campus patrol flies a lap of its first 8 in more than t_max + 0.5 s
#: (2026-12-18; a lap 4 of 500.56 s at best), so 8 draws all fail about once in 10^8.
NEW_ENDLESS_DRAWS = 8


def _endless_bound(planned, key):
    """An endless key bound to ``planned``: (the plan with the radius the patrol flies, the
    key, whether the key changed, the radius's note or None). An endless key keeps its
    version (a version 4 key keeps its timetable); a new one is version 6."""
    from dataclasses import replace

    from ..planning.endless import with_patrol_radius
    from ..planning.key_binding import bind_key

    planned, note = with_patrol_radius(planned, key.mission)  # recorded in the key
    version = key.version if key.endless else None
    if version is not None:  # bound as the bounded mission it extends
        key = replace(key, endless=False, version=3)
    key, changed = bind_key(key, planned)
    changed = changed or version is None
    key = key.as_endless() if version is None else replace(key, endless=True, version=version)
    return planned, key, changed, note


def _unfit(key) -> str | None:
    """Why the key's first laps do not fit their t_max (planning.endless.unfit_lap)."""
    from ..planning.endless import EndlessPatrol, unfit_lap

    return unfit_lap(EndlessPatrol(key))


def _say_unfit(why: str | None, key, path, creating: bool) -> None:
    """An endless key's first laps must fit their t_max: new keys that cannot (every one of
    ``NEW_ENDLESS_DRAWS``) are refused; a key planned before is kept (its timetable is what
    allies replay), and said to overrun (`patrol` and `replay` say so again per lap)."""
    from ..errors import InfeasibleMissionError

    if why is None:
        return
    if creating:
        raise InfeasibleMissionError(f"{path}: {why} (so did {NEW_ENDLESS_DRAWS - 1} more "
                                     "fresh keys); nothing written")
    then = ("its late laps are taken up by the next one" if key.catches_up else
            "a key of format version 4: the lap after a late one starts at its t_max all the "
            "same, while the vehicle still flies the late one")
    click.echo(f"protean-mav: warning: {why} (this key was planned before: kept; {then}, "
               "docs/patrol.md)", err=True)


def _refuse_rewrite(key_path) -> None:
    from ..errors import KeyFileError

    raise KeyFileError(
        f"{key_path} is encrypted to recipients, and planning this mission would rewrite it, "
        "which only their public keys can seal again: plan with your own key (plaintext or "
        "--passphrase), then `protean-mav key share` it; nothing written")


def _print_human(info: dict, out) -> None:
    m = info["metrics"]
    lines = [
        f"mission        {info['mission']} ({info['vehicle']}, {info['laps']} lap(s))",
        f"waypoints      {info['waypoints']} ({info['additional_waypoints']} AWG)",
        f"length         reference {info['reference_length_m']:.1f} m, altered {info['altered_length_m']:.1f} m",
        f"speed          v (eq. 9) {info['v_mps']:.4f} m/s, required {info['required_speed_mps']:.4f} m/s",
        f"timing         {info['timing']}" + (
            f" (flown in {info['flown_duration_s']:.1f} s)" if info["flown_duration_s"] else ""),
        f"alpha          {info['alpha_m']:g} m" + (" (chosen)" if info["alpha_selected"] else ""),
        f"source         {info['source']}",
        f"metrics        MAE {m['mae_m']:.4f} m, MAA {m['maa_rad']:.4f} rad, ANDC {m['andc_per_s']:.4f}/s, RA {m['ra']}",
        f"key            fingerprint {info['key_fingerprint']}"
        + (" (encrypted)" if info["key_encrypted"] else ""),
    ]
    lines += [f"wrote          {f}" for f in info["files"]]
    out.write("\n".join(lines) + "\n")

