"""protean-mav keep-time: hold a flying vehicle to the key's timetable."""

from __future__ import annotations

from pathlib import Path

import click


@click.command(
    "keep-time",
    epilog="""\b
Examples:
  protean-mav keep-time --connect udpin:0.0.0.0:14550 --key out/campus/patrol.key \\
      --start-file out/campus
  protean-mav keep-time --connect /dev/ttyAMA0 --baud 921600 --key patrol.key \\
      --start-file start.json          # on a companion computer
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --start --keep-time

\b
Runs wherever a MAVLink link to the vehicle exists. From its telemetry (position, current
mission item, the vehicle's clock) it computes how far ahead of or behind the key's
timetable the vehicle is and commands its speed with MAV_CMD_DO_CHANGE_SPEED (each
confirmed by COMMAND_ACK), within the vehicle's limits, so that it is where the key says at
each waypoint's time. It never moves a waypoint. If the link drops, the vehicle keeps its
last speed; when the link returns, keep-time resumes. First it downloads the vehicle's
mission and refuses a key made for another. On a terminal: one status line per second
(ahead/behind in seconds, commanded speed); otherwise one JSON line per second and a final
{"summary": ...} line. Ends when the mission does (or after --duration).""",
)
@click.option("--connect", "url", required=True, metavar="URL",
              help="Vehicle link (pymavlink syntax), e.g. udpin:0.0.0.0:14550.")
@click.option("--baud", type=int, default=None, help="Serial baud rate (serial links only).")
@click.option("--key", "key_path", required=True,
              type=click.Path(dir_okay=False, path_type=Path), help="The mission key.")
@click.option("--start", "start_utc", default=None, help="Mission start, ISO-8601 UTC.")
@click.option("--start-file", type=click.Path(path_type=Path), default=None,
              help="start.json from `upload --start` (or the folder holding it).")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: when the mission ends).")
@click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file for the vehicle link.")
@click.option("--target-system", type=click.IntRange(1, 255), default=None,
              help="System id of the vehicle, when several are on the link.")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=15.0,
              show_default=True, help="How long to wait for the vehicle's heartbeat, s.")
def command(url, baud, key_path, start_utc, start_file, duration_s, signing_key,
            target_system, timeout_s):
    """Hold a flying vehicle to the key's timetable (speed commands only)."""
    import time

    from ..errors import MissionInputError
    from ..mavlink.autopilot import find_autopilot
    from ..mavlink.keeper_link import check_vehicle_mission, run_keeper
    from ..mavlink.link import open_link
    from ..replay import Replay, read_start_file

    if start_utc and start_file:
        raise MissionInputError("give --start or --start-file, not both")
    if start_file is not None:
        start_utc = read_start_file(start_file / "start.json" if start_file.is_dir() else start_file)
    replay = Replay.from_key_file(key_path, start_utc)
    if replay.start is None:
        raise MissionInputError("no mission start time: give --start, or --start-file with the "
                                "start.json written by `upload --start`")
    sig = None
    if signing_key is not None:
        from ..mavlink.signing import load_signing_key

        sig = load_signing_key(signing_key)
    link = open_link(url, baud=baud, signing_key=sig)
    try:
        vehicle = find_autopilot(link, timeout_s=timeout_s, target_system=target_system)
        check_vehicle_mission(link, vehicle, replay, time.monotonic() + 30.0)
        run_keeper(link, vehicle, replay, duration_s=duration_s)
    finally:
        link.close()
