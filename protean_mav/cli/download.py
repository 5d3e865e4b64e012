"""protean-mav download: what the vehicle holds now, as a .waypoints or .plan file."""

from __future__ import annotations

import time
from pathlib import Path

import click


@click.command(
    "download",
    epilog="""\b
Examples:
  protean-mav download --connect udpout:127.0.0.1:14560 -o onboard.plan
  protean-mav download --connect /dev/ttyUSB0 --baud 57600 -o onboard.waypoints --via mission

\b
Reads the mission, fence and rally points the vehicle stores. --via auto (the default)
reads ArduPilot's @MISSION/@FENCE/@RALLY files over MAVLink FTP when the vehicle offers
them (a burst of packets per file), else uses the mission protocol. A .plan holds all
three; a .waypoints file (WPL 110) the mission only. Status goes to stdout, a failure to
stderr as one line (exit code 3 for link problems); the file appears only when complete.""",
)
@click.option("--connect", "url", required=True, metavar="URL",
              help="Vehicle link, e.g. udpout:127.0.0.1:14550 or /dev/ttyUSB0.")
@click.option("-o", "--output", "output", required=True,
              type=click.Path(dir_okay=False, path_type=Path),
              help="FILE.waypoints or FILE.plan to write.")
@click.option("--via", type=click.Choice(["auto", "ftp", "mission"]), default="auto",
              show_default=True, help="MAVLink FTP when the vehicle has it, or insist on one.")
@click.option("--baud", type=int, default=None, help="Serial baud rate (serial links only).")
@click.option("--signing-key", "signing_key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file (64 hex digits, mode 0600).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=120.0,
              show_default=True, help="Upper bound on the whole command, seconds.")
@click.option("--target-system", type=click.IntRange(1, 255), default=None,
              help="System id of the vehicle, when several are on the link.")
def command(url, output, via, baud, signing_key, timeout_s, target_system):
    """Download the vehicle's mission, fence and rally points to a file."""
    deadline = time.monotonic() + timeout_s
    from ..fileio import write_atomic
    from ..mavlink.download import check_output, file_text, run_download
    from ..mavlink.transfer_progress import TransferProgress
    from ..mavlink.upload import PymavlinkBackend
    from ..mavlink.upload_path import ChosenPath

    check_output(output)
    key = None
    if signing_key is not None:
        from ..mavlink.signing import load_signing_key

        key = load_signing_key(signing_key)

    def log(text):
        click.echo(f"protean-mav: {text}")

    be = ChosenPath(PymavlinkBackend(url, baud=baud, signing_key=key, deadline=deadline,
                                     target_system=target_system), via, log=log)
    try:
        got = run_download(be, heartbeat_timeout_s=min(10.0, timeout_s),
                           progress_factory=TransferProgress, log=log)
    finally:
        be.close()
    # the vehicle's mission is its future path: mode 0600, like the files `plan` writes
    write_atomic(output, file_text(got, output, log=log), secret=True)
    log(f"wrote {output}")
