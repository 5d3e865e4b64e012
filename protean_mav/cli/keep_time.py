"""protean-mav keep-time: hold a flying vehicle to the key's timetable."""

from __future__ import annotations

import click

from .options import flight_options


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
@flight_options
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: when the mission ends).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=15.0,
              show_default=True, help="How long to wait for the vehicle's heartbeat, s.")
def command(url, baud, key_path, start_utc, start_file, duration_s, signing_key,
            target_system, timeout_s, unlock):
    """Hold a flying vehicle to the key's timetable (speed commands only)."""
    import time

    from ..mavlink.autopilot import find_autopilot
    from ..mavlink.keeper_link import check_vehicle_mission, open_vehicle_link, run_keeper
    from ..planning.replay import replay_for_flight

    replay = replay_for_flight(key_path, start_utc, start_file, unlock)
    link = open_vehicle_link(url, baud=baud, signing_key=signing_key)
    try:
        vehicle = find_autopilot(link, timeout_s=timeout_s, target_system=target_system)
        check_vehicle_mission(link, vehicle, replay, time.monotonic() + 30.0)
        run_keeper(link, vehicle, replay, duration_s=duration_s)
    finally:
        link.close()
