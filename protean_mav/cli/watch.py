"""protean-mav watch: the vehicle's actual position against the key's prediction, live."""

from __future__ import annotations

import time

import click

from .options import flight_options, late_lap_warnings, plan_lap_now


@click.command(
    "watch",
    epilog="""\b
Examples:
  protean-mav watch --connect udpin:0.0.0.0:14550 --key out/campus/patrol.key \\
      --start-file out/campus
  protean-mav watch --connect udpout:127.0.0.1:14560 --key patrol.key \\
      --start 2026-12-13T10:00:00Z --ghost udpout:127.0.0.1:14551 --duration 600

\b
The start time comes from --start, from the start.json that `upload --start` wrote
(--start-file OUTDIR or FILE), or else from the key. Where the vehicle should be is read
on the vehicle's own clock: its GPS time (SYSTEM_TIME), else its boot clock since the start
start.json recorded on it; this machine's clock only as a last resort ("clock" says which).
A clock here more than 1 s off the vehicle's GPS time is reported once on stderr. On a
terminal the view is redrawn; otherwise one JSON line per tick is printed (t_utc, t_s,
clock, predicted, actual, error_m, behind_s: seconds behind the key's timetable, negative
ahead) and a final {"summary": ...} line. An endless patrol's lap that cannot be flown in
its t_max is said once on stderr, as the watch reaches it (the lap flown now: at the
start). --ghost sends the prediction as a second MAVLink vehicle
(system id 241 unless --ghost-sysid; HEARTBEAT + GLOBAL_POSITION_INT) for QGroundControl
or MAVProxy. Ctrl-C stops.""",
)
@flight_options
@click.option("--ghost", "ghost_url", default=None, metavar="URL",
              help="Also send the prediction as a ghost vehicle to this URL.")
@click.option("--ghost-sysid", type=click.IntRange(1, 254), default=None,
              help="System id of the ghost vehicle (default 241).")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: until Ctrl-C).")
@click.option("--rate", "rate_hz", type=click.FloatRange(min=0.1, max=50.0), default=2.0,
              show_default=True, help="Updates per second.")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=15.0,
              show_default=True, help="How long to wait for the vehicle's heartbeat, s.")
def command(url, baud, key_path, start_utc, start_file, ghost_url, ghost_sysid, duration_s,
            rate_hz, signing_key, target_system, timeout_s, unlock):
    """Live view of a vehicle's actual position against the key's prediction."""
    import json
    import sys

    from ..mavlink.autopilot import DEFAULT_GHOST_SYSTEM_ID, find_autopilot
    from ..mavlink.link import GhostVehicle, open_link
    from ..mavlink.watch import MissionWatch
    from ..planning.replay import replay_for_flight

    replay = replay_for_flight(key_path, start_utc, start_file, unlock,
                               fit_watch=late_lap_warnings())
    plan_lap_now(replay)
    key = None
    if signing_key is not None:
        from ..mavlink.signing import load_signing_key

        key = load_signing_key(signing_key)
    ghost_id = ghost_sysid or DEFAULT_GHOST_SYSTEM_ID
    link = open_link(url, baud=baud, signing_key=key)
    ghost = None
    try:
        ignore = {DEFAULT_GHOST_SYSTEM_ID, ghost_id}
        vehicle = find_autopilot(link, timeout_s=timeout_s, target_system=target_system,
                                 ignore_systems=ignore)
        if ghost_url:
            ghost = GhostVehicle(ghost_url, system_id=ghost_id,
                                 vehicle_type=vehicle.vehicle_type)
        watch = MissionWatch(link, vehicle, replay, ghost=ghost, rate_hz=rate_hz)
        t0 = time.monotonic()
        try:
            summary = watch.run(duration_s=duration_s)
        except KeyboardInterrupt:
            summary = watch.summary()
        summary["duration_s"] = round(time.monotonic() - t0, 2)
    finally:
        link.close()
        if ghost is not None:
            ghost.close()
    if watch.tty:
        if summary["fixes"]:
            click.echo(f"protean-mav: {summary['fixes']} fixes, mean error "
                       f"{summary['mean_error_m']:.2f} m, max {summary['max_error_m']:.2f} m")
        else:
            click.echo("protean-mav: no position received from the vehicle")
    else:
        sys.stdout.write(json.dumps({"summary": summary}) + "\n")
    if not summary["fixes"] and duration_s:
        from ..errors import LinkError

        raise LinkError(f"no GLOBAL_POSITION_INT from {vehicle.describe()} in "
                        f"{duration_s:g} s")
