"""protean-mav upload: put a planned mission (and fence) on the vehicle, verify, start."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import click

from .key_access import key_access_options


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
the items' radius. --keep-time (with --start) then runs `protean-mav keep-time` on this
link with OUTDIR/patrol.key until the mission ends.
The upload is one transaction: the vehicle's mission and fence are read first, the fence
goes up before the mission, and a failure puts the old ones back, so the vehicle ends with
the old mission and fence or the new ones (docs/upload.md says what holds where). A .plan
replaces the vehicle's fence, an empty one included; a .waypoints file leaves it.
Without --signing-key a one-line warning says the link is unsigned (MAVLink 2 signing
authenticates packets, it does not encrypt them).
Status goes to stdout, a failure to stderr as one line (exit code 3 for link problems).""",
)
@click.argument("source", type=click.Path(path_type=Path))
@click.option("--connect", "url", required=True, metavar="URL",
              help="Vehicle link, e.g. udpout:127.0.0.1:14550 or /dev/ttyUSB0.")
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
              help="Leave the vehicle's acceptance-radius parameter alone (warns).")
@click.option("--restore-params", "restore", is_flag=True,
              help="Put back the parameters an earlier upload changed; upload nothing.")
@click.option("--keep-time", "keep_time", is_flag=True,
              help="After --start, hold the vehicle to the key's timetable (keep-time).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Mission key for --keep-time (default: OUTDIR/patrol.key).")
@click.option("--no-signing-warning", "quiet_unsigned", is_flag=True,
              help="Do not warn that the link is unsigned (no --signing-key).")
@key_access_options
def command(source, url, baud, verify, start, signing_key, timeout_s, backend, target_system,
            via, no_set_params, restore, keep_time, key_path, quiet_unsigned, unlock):
    """Upload a planned mission (and fence) to an autopilot over MAVLink."""
    deadline = time.monotonic() + timeout_s
    from ..errors import MissionInputError
    from ..formats.mission_source import load_mission_source
    from ..mavlink.transfer_progress import TransferProgress
    from ..mavlink.upload import UploadBackend, run_upload

    src = load_mission_source(source)

    if keep_time and not start:
        raise MissionInputError("--keep-time needs --start (it holds a started mission)")
    if restore and (start or verify or keep_time):
        raise MissionInputError("--restore-params uploads nothing: use it alone")
    if keep_time and backend != "pymavlink":
        raise MissionInputError("--keep-time needs --backend pymavlink")
    if restore and backend != "pymavlink":
        raise MissionInputError("--restore-params needs --backend pymavlink")
    replay = None
    if keep_time:
        from ..planning.replay import Replay

        replay = Replay.from_key_file(key_path or Path(src.outdir) / "patrol.key", None, unlock)
        _check_key_matches(replay, src)
    key = None
    if signing_key is not None:
        from ..mavlink.signing import load_signing_key

        key = load_signing_key(signing_key)
    be: UploadBackend
    if backend == "mavsdk":
        from ..mavlink.mavsdk_backend import MavsdkBackend

        be = MavsdkBackend(url, baud=baud, signing_key=key, deadline=deadline,
                           target_system=target_system)
    else:
        from ..mavlink.upload import PymavlinkBackend

        be = PymavlinkBackend(url, baud=baud, signing_key=key, deadline=deadline,
                              target_system=target_system)
    say = lambda text: click.echo(f"protean-mav: {text}")  # noqa: E731
    if key is None and not quiet_unsigned:
        say(UNSIGNED_WARNING)
    from ..mavlink.upload_path import ChosenPath

    # the parameter protocol and keep-time talk on the mission-protocol backend's own link;
    # the mission itself goes the way --via chooses. Its ``link`` is used only with the
    # pymavlink backend (--restore-params and --keep-time refuse another above).
    link_be: Any = be
    be = ChosenPath(link_be, via, log=say, read_mission_first=True)  # the backup read
    try:
        if restore:
            from ..mavlink.params import ParamClient, restore_params

            vehicle = link_be.connect(min(10.0, timeout_s))
            say(restore_params(ParamClient(link_be.link, vehicle, deadline=deadline), src.outdir))
            return
        from ..mavlink.params import (
            ParamClient,
            apply_acceptance_radius,
            mission_radius_m,
            radius_param,
        )

        params: dict[str, ParamClient] = {}

        def ask_radius_early(vehicle) -> None:
            # the radius parameter is read while the mission goes up (one round trip less)
            rp = radius_param(vehicle)
            if backend == "pymavlink" and rp is not None and mission_radius_m(src.items):
                params["client"] = ParamClient(link_be.link, vehicle, deadline=deadline)
                params["client"].ask_early(rp.name)

        report = run_upload(
            src, be, verify=verify, start=False,
            heartbeat_timeout_s=min(10.0, timeout_s),
            progress_factory=TransferProgress,
            log=say,
            on_connected=ask_radius_early,
        )
        if backend != "pymavlink":
            say("warning: the mavsdk backend does not check the vehicle's acceptance-radius "
                "parameter; use --backend pymavlink to have it set")
        else:
            radius_m = mission_radius_m(report.uploaded_items)
            if radius_m is not None:
                client = params.get("client") or ParamClient(link_be.link, report.vehicle,
                                                             deadline=deadline)
                say(apply_acceptance_radius(client, radius_m, src.outdir,
                                            set_params=not no_set_params))
        started = None
        if start:
            from ..mavlink.control import write_start_file

            started = be.start(report.uploaded_items, log=say)
            start_file = write_start_file(src, report.vehicle, started, len(report.uploaded_items))
            say(f"mission started at {started.started_iso} ({started.start.clock_name}; "
                f"recorded in {start_file})")
        click.echo(f"protean-mav: done: {report.mission.count} mission items"
                   + (f", {report.fence.count} fence items" if report.fence else "")
                   + (", verified" if report.verified else "")
                   + (f", started {started.started_iso}" if started else ""))
        if keep_time:
            from ..mavlink.keeper_link import run_keeper
            from ..planning.replay import Replay

            assert replay is not None and started is not None  # --keep-time needs --start
            replay = Replay(replay.planned, started.start)
            run_keeper(link_be.link, report.vehicle, replay)
    finally:
        be.close()


#: Said once per upload without --signing-key (docs/upload.md, "Signing").
UNSIGNED_WARNING = (
    "warning: unsigned link: anyone in radio range can send this vehicle a mission or a "
    "command; --signing-key FILE signs every packet (it does not encrypt: the waypoints "
    "cross the link in the clear either way); --no-signing-warning hides this")


def _check_key_matches(replay, src) -> None:
    """The key must be the one this mission was planned with (allies replay from it)."""
    from ..errors import KeyFileError
    from ..planning.key_binding import key_mismatch

    why = key_mismatch(replay.planned, src.items, layout=src.layout)
    if why is not None:
        raise KeyFileError(f"the key belongs to another mission than the one uploaded: "
                           f"{src.path} has {why}")
