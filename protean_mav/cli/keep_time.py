"""protean-mav keep-time: hold a flying vehicle to the key's timetable."""

from __future__ import annotations

import click

from .options import flight_options, late_lap_warnings, plan_lap_now


@click.command(
    "keep-time",
    epilog="""\b
Examples:
  protean-mav keep-time --connect udpin:0.0.0.0:14550 --key out/campus/patrol.key \\
      --start-file out/campus
  protean-mav keep-time --connect /dev/ttyAMA0 --baud 921600 --key patrol.key \\
      --start-file start.json          # on a companion computer
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --start --keep-time
  protean-mav keep-time --fleet out/fleet/fleet.json --connect udpin:0.0.0.0:14550
  protean-mav keep-time --fleet out/fleet/fleet.json --connect udpout:10.0.0.11:14550 \
      --connect udpout:10.0.0.12:14550 --connect udpout:10.0.0.13:14550 --drop-after 30

\b
Runs wherever a MAVLink link to the vehicle exists. From its telemetry (position, current
mission item, the vehicle's clock) it computes how far ahead of or behind the key's
timetable the vehicle is and commands its speed with MAV_CMD_DO_CHANGE_SPEED (each
confirmed by COMMAND_ACK), within the vehicle's limits, so that it is where the key says at
each waypoint's time. It never moves a waypoint. If the link drops, the vehicle keeps its
last speed; when the link returns, keep-time resumes. First it downloads the vehicle's
mission and refuses a key made for another. On a terminal: one status line per second
(ahead/behind in seconds, commanded speed); otherwise one JSON line per second and a final
{"summary": ...} line. Ends when the mission does (or after --duration). An endless
patrol's lap that cannot be flown in its t_max is said once on stderr, as the vehicle
reaches it (the lap flown now: at the start): the vehicle cannot keep to that lap's
timetable, whatever speed it is commanded.

\b
--fleet FLEET_FILE holds every vehicle of a fleet (plan --vehicles N) to the fleet's one
timetable, each from the start.json in its folder (upload --start): the earliest start is
the timetable's zero and vehicles started later are caught up within their speed reserve.
--connect once (every vehicle on one link, told apart by system id), once per vehicle
(slot order) or SYSIDS=URL. A vehicle whose link stays lost for --drop-after seconds of
its time, or one named by `protean-mav fleet drop`, is dropped: the others re-space by the
fleet's rule (docs/fleet.md, "Losing a vehicle"), and OUT/drop.json records the drop for
allies. One JSON line per vehicle per second (with its system_id).""",
)
@flight_options(fleet=True)
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: when the mission ends).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=15.0,
              show_default=True, help="How long to wait for the vehicle's heartbeat, s.")
@click.option("--drop-after", "drop_after_s", type=click.FloatRange(min=1.0), default=20.0,
              show_default=True,
              help="With --fleet: drop a vehicle whose link is lost this long (its time, s).")
def command(url, baud, key_path, start_utc, start_file, duration_s, signing_key,
            target_system, timeout_s, unlock, fleet_file, drop_after_s):
    """Hold a flying vehicle (or a fleet) to the key's timetable (speed commands only)."""
    import time

    from ..errors import MissionInputError

    if fleet_file is not None:
        if start_utc or start_file or target_system:
            raise MissionInputError("--fleet takes each vehicle's start from its folder and "
                                    "its system id from the fleet file: no --start, "
                                    "--start-file or --target-system with it")
        from ..mavlink.fleet_flight import keep_fleet_time

        keep_fleet_time(fleet_file, key_path, url, baud=baud, signing_key=signing_key,
                        timeout_s=timeout_s, duration_s=duration_s,
                        drop_after_s=drop_after_s, unlock=unlock)
        return
    if len(url) != 1:
        raise MissionInputError("--connect is given once (several only with --fleet)")
    if key_path is None:
        raise MissionInputError("--key is needed (or --fleet FLEET_FILE)")
    url = url[0]

    from ..mavlink.autopilot import find_autopilot
    from ..mavlink.keeper_link import check_vehicle_mission, open_vehicle_link, run_keeper
    from ..planning.replay import replay_for_flight

    replay = replay_for_flight(key_path, start_utc, start_file, unlock,
                               fit_watch=late_lap_warnings())
    plan_lap_now(replay)
    link = open_vehicle_link(url, baud=baud, signing_key=signing_key)
    try:
        vehicle = find_autopilot(link, timeout_s=timeout_s, target_system=target_system)
        check_vehicle_mission(link, vehicle, replay, time.monotonic() + 30.0)
        run_keeper(link, vehicle, replay, duration_s=duration_s)
    finally:
        link.close()
