"""protean-mav upload: put a planned mission (and fence) on the vehicle, verify, start."""

from __future__ import annotations

import time
from pathlib import Path

import click


@click.command(
    "upload",
    epilog="""\b
Examples:
  protean-mav upload out/campus --connect udpout:192.168.1.20:14550 --verify
  protean-mav upload out/campus/mission.plan --connect /dev/ttyUSB0 --baud 57600 \\
      --signing-key team.sig --verify --start
  protean-mav upload mission.waypoints --connect udpin:0.0.0.0:14550 --backend mavsdk

\b
SOURCE is a folder written by `protean-mav plan` (its mission.plan is used), a .plan
(mission and fence) or a .waypoints file. CONNECT uses pymavlink's syntax: udpin:HOST:PORT,
udpout:HOST:PORT, tcp:HOST:PORT, or a serial device with --baud. On ArduPilot the plan's
home goes in as item 0; PX4 and generic autopilots get the items as they are.
--start switches to AUTO, arms and starts the mission (each step confirmed by COMMAND_ACK)
and writes the acknowledged start time to OUTDIR/start.json for `watch` and ally replay.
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
def command(source, url, baud, verify, start, signing_key, timeout_s, backend, target_system):
    """Upload a planned mission (and fence) to an autopilot over MAVLink."""
    deadline = time.monotonic() + timeout_s
    from ..formats.mission_file import load_mission_source
    from ..mavlink.progress import TransferProgress
    from ..mavlink.upload import UploadBackend, run_upload

    src = load_mission_source(source)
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
    try:
        report = run_upload(
            src, be, verify=verify, start=start,
            heartbeat_timeout_s=min(10.0, timeout_s),
            progress_factory=TransferProgress,
            log=lambda text: click.echo(f"protean-mav: {text}"),
        )
    finally:
        be.close()
    click.echo(f"protean-mav: done: {report.mission.count} mission items"
               + (f", {report.fence.count} fence items" if report.fence else "")
               + (", verified" if report.verified else "")
               + (f", started {report.started.started_iso}" if report.started else ""))
