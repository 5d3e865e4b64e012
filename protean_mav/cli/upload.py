"""protean-mav upload: put a planned mission (and fence) on the vehicle, verify, start."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import key_access_options
from .vehicle_upload import VehicleUpload, check_flags, check_key_matches


@click.command(
    "upload",
    epilog="""\b
Examples:
  protean-mav upload out/campus --connect udpout:192.168.1.20:14550 --verify
  protean-mav upload out/campus/mission.plan --connect /dev/ttyUSB0 --baud 57600 \\
      --signing-key team.sig --verify --start
  protean-mav upload mission.waypoints --connect udpin:0.0.0.0:14550 --backend mavsdk
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --start --keep-time
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --restore-params
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --via ftp --verify
  protean-mav upload out/fleet/fleet.json --connect udpin:0.0.0.0:14550 --start --keep-time
  protean-mav upload out/fleet/fleet.json --connect 11=udpout:10.0.0.11:14550 \
      --connect 12,13=udpout:10.0.0.12:14550 --verify --start

\b
SOURCE is a folder written by `protean-mav plan` (its mission.plan is used), a .plan
(mission and fence) or a .waypoints file. CONNECT uses pymavlink's syntax: udpin:HOST:PORT,
udpout:HOST:PORT, tcp:HOST:PORT, or a serial device with --baud. On ArduPilot the plan's
home goes in as item 0; PX4 and generic autopilots get the items as they are.
--via auto (the default) sends the mission as ArduPilot's @MISSION file over MAVLink FTP
when the vehicle offers it (many items per packet; --verify reads it back in a burst),
else by the mission protocol; the first status line names the path taken.
--start switches to AUTO, arms and starts the mission (each step confirmed by COMMAND_ACK)
and writes the acknowledged start time to OUTDIR/start.json for `watch` and ally replay.
ArduPilot Rover and Copter ignore the acceptance radius in the items and use WP_RADIUS /
WPNAV_RADIUS: when that is larger than the mission's radius, upload sets it (PARAM_SET
confirmed by PARAM_VALUE) and records the old value in OUTDIR/params-restore.json;
--restore-params puts it back (and uploads nothing); --no-set-params leaves it. PX4 honours
the items' radius. ArduCopter 4.2-4.4 (read from AUTOPILOT_VERSION) loses the speed item
after NAV_TAKEOFF and would fly WPNAV_SPEED: upload sets WPNAV_SPEED to the first leg's
planned speed the same way (it is also RTL's speed when RTL_SPEED is 0, and GUIDED's; the
output says so). --keep-time (with --start) then runs `protean-mav keep-time` on this
link with OUTDIR/patrol.key until the mission ends.
The upload is one transaction: the vehicle's mission and fence are read first, the fence
goes up before the mission, and a failure puts the old ones back, so the vehicle ends with
the old mission and fence or the new ones (docs/upload.md says what holds where). A .plan
replaces the vehicle's fence, an empty one included; a .waypoints file leaves it.
Without --signing-key a one-line warning says the link is unsigned (MAVLink 2 signing
authenticates packets, it does not encrypt them).
Status goes to stdout, a failure to stderr as one line (exit code 3 for link problems).

\b
SOURCE may be a fleet file (plan --vehicles N; its folder's fleet.key checks it first):
every vehicle gets its own folder's mission, addressed by its system id (target_system),
over --connect given once (all vehicles on one link), once per vehicle (slot order) or as
SYSIDS=URL; --only SYSIDS takes some, in the order given. Each vehicle's upload is its own
transaction: one failing leaves its old mission and fence, the others keep what they
had before or were given, nothing is started, and the one line says which failed. With
--start the vehicles are started one after another once all are up; --keep-time then
holds them all to the fleet's one timetable (keep-time --fleet).""",
)
@click.argument("source", type=click.Path(path_type=Path))
@click.option("--connect", "urls", required=True, metavar="URL", multiple=True,
              help="Vehicle link, e.g. udpout:127.0.0.1:14550 or /dev/ttyUSB0 (with a fleet "
                   "file: once, once per vehicle, or SYSIDS=URL).")
@click.option("--baud", type=int, default=None, help="Serial baud rate (serial links only).")
@click.option("--verify", is_flag=True,
              help="Download the stored mission and compare it item by item, bit for bit.")
@click.option("--start", "start", is_flag=True,
              help="Set AUTO, arm, start the mission, record OUTDIR/start.json.")
@click.option("--signing-key", "signing_key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file (64 hex digits, mode 0600).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=120.0,
              show_default=True, help="Upper bound on the whole command, seconds.")
@click.option("--backend", type=click.Choice(["pymavlink", "mavsdk"]), default="pymavlink",
              show_default=True, help="Mission-protocol client to use.")
@click.option("--target-system", type=click.IntRange(1, 255), default=None,
              help="System id of the vehicle, when several are on the link.")
@click.option("--via", type=click.Choice(["auto", "ftp", "mission"]), default="auto",
              show_default=True,
              help="MAVLink FTP (@MISSION file) when the vehicle has it, or insist on one path.")
@click.option("--no-set-params", "no_set_params", is_flag=True,
              help="Leave the vehicle's acceptance-radius and copter speed parameters "
                   "alone (warns).")
@click.option("--restore-params", "restore", is_flag=True,
              help="Put back the parameters an earlier upload changed; upload nothing.")
@click.option("--keep-time", "keep_time", is_flag=True,
              help="After --start, hold the vehicle to the key's timetable (keep-time).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Mission key for --keep-time (default: OUTDIR/patrol.key).")
@click.option("--no-signing-warning", "quiet_unsigned", is_flag=True,
              help="Do not warn that the link is unsigned (no --signing-key).")
@click.option("--only", "only", default=None, metavar="SYSIDS",
              help="With a fleet file: these vehicles only, in this order (e.g. 13,11).")
@click.option("--drop-after", "drop_after_s", type=click.FloatRange(min=1.0), default=20.0,
              show_default=True, help="With a fleet file and --keep-time: drop a vehicle "
                                      "whose link is lost this long (its time, s).")
@key_access_options
def command(source, urls, baud, verify, start, signing_key, timeout_s, backend, target_system,
            via, no_set_params, restore, keep_time, key_path, quiet_unsigned, unlock, only,
            drop_after_s):
    """Upload a planned mission (and fence) to an autopilot over MAVLink."""
    from ..errors import MissionInputError
    from ..formats.mission_source import load_mission_source

    opts = dict(baud=baud, verify=verify, signing_key=signing_key, timeout_s=timeout_s,
                backend=backend, via=via, no_set_params=no_set_params,
                quiet_unsigned=quiet_unsigned)
    from .upload_fleet import fleet_file_of, upload_fleet

    fleet_file = fleet_file_of(source)
    if fleet_file is not None:
        if restore or target_system or key_path:
            raise MissionInputError("with a fleet file, --restore-params, --target-system "
                                    "and --key do not apply (each vehicle's come from it)")
        upload_fleet(fleet_file, urls, only, start=start, keep_time=keep_time,
                      unlock=unlock, drop_after_s=drop_after_s, **opts)
        return
    if only:
        raise MissionInputError("--only picks vehicles of a fleet file")
    if len(urls) != 1:
        raise MissionInputError("--connect is given once (several only with a fleet file)")
    src = load_mission_source(source)

    if keep_time and not start:
        raise MissionInputError("--keep-time needs --start (it holds a started mission)")
    check_flags(restore, start, verify, keep_time, backend)
    replay = None
    if keep_time:
        from ..planning.replay import Replay

        replay = Replay.from_key_file(key_path or Path(src.outdir) / "patrol.key", None, unlock)
        check_key_matches(replay, src)
    up = VehicleUpload(src, urls[0], target_system, **opts)
    try:
        if restore:
            up.restore()
            return
        up.send()
        started = up.start() if start else None
        up.done(started)
        if keep_time:
            from ..mavlink.keeper_link import run_keeper
            from ..planning.replay import Replay

            assert replay is not None and started is not None  # --keep-time needs --start
            run_keeper(up.link_be.link, up.report.vehicle, Replay(replay.planned, started.start))
    finally:
        up.close()
