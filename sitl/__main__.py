"""``protean-sitl`` / ``python -m protean_mav.sitl``: run one simulated vehicle on a MAVLink 2 endpoint."""

from __future__ import annotations

import os
import signal
import sys

import click

EPILOG = """\b
Examples:
  # listen like ArduPilot SITL; connect MAVSDK/MAVProxy/QGC with udpout:127.0.0.1:14560
  protean-sitl --connect udpin:127.0.0.1:14560 --vehicle copter
\b
  # send to a ground station listening on 14550 (QGroundControl's default), 20x time
  protean-sitl --connect udpout:127.0.0.1:14550 --speedup 20 --track flown.csv
\b
  # ephemeral port for scripts: the first stdout line says which one was bound
  protean-sitl --connect udpin:127.0.0.1:0 --port-file sitl.port
\b
  # a bad radio: 20% loss each way, 150 ms latency, 57600 baud, reproducible
  protean-sitl --loss 0.2 --latency-ms 150 --baud 57600 --seed 7
\b
  # a vehicle without MAVLink FTP (uploads fall back to the mission protocol)
  protean-sitl --no-ftp
\b
  # MAVLink 2 signing (key: 64 hex digits, mode 0600); unsigned packets are rejected
  python -c "from protean_mav.mavlink.signing import create_signing_key as c; c('link.key')"
  protean-sitl --signing-key link.key
\b
  # a copter on ArduCopter 4.4: the speed item after the take-off is lost (docs/sitl.md)
  protean-sitl --vehicle copter --copter-version 4.4.4
\b
  # meet the obstacles of a mission file (also unknown ones) with TangentBug, 0.5 m sensor
  protean-sitl --world missions/scene_unknown.geojson --speedup 20 --track flown.csv
"""


def _home(ctx, param, value):
    try:
        parts = [float(v) for v in value.split(",")]
    except ValueError:
        raise click.BadParameter("expected LAT,LON,ALT in degrees and metres") from None
    if len(parts) == 2:
        parts.append(0.0)
    if len(parts) != 3:
        raise click.BadParameter("expected LAT,LON,ALT in degrees and metres")
    return tuple(parts)


@click.command(context_settings={"help_option_names": ["-h", "--help"]}, epilog=EPILOG)
@click.option("--connect", default="udpin:127.0.0.1:14560", show_default=True,
              help="MAVLink endpoint, pymavlink syntax: udpin:HOST:PORT or udpout:HOST:PORT.")
@click.option("--home", default="47.397742,8.545594,488.0", show_default=True,
              callback=_home, help="Home LAT,LON,ALT (degrees, metres AMSL).")
@click.option("--vehicle", type=click.Choice(["rover", "copter"]), default="rover",
              show_default=True)
@click.option("--speedup", type=float, default=1.0, show_default=True,
              help="Simulated seconds per wall second (0: as fast as possible).")
@click.option("--track", "track_path", type=click.Path(dir_okay=False),
              help="Write the flown track as CSV (time, lat, lon, alt, speed, current item).")
@click.option("--capacity", type=int, default=1000, show_default=True,
              help="Items a plan (mission, fence, rally) may hold; more is MAV_MISSION_NO_SPACE.")
@click.option("--sysid", type=int, default=1, show_default=True, help="MAVLink system id.")
@click.option("--signing-key", type=click.Path(dir_okay=False),
              help="MAVLink 2 signing key file (64 hex digits, mode 0600).")
@click.option("--loss", type=float, default=0.0, show_default=True,
              help="Probability a datagram is lost, each direction.")
@click.option("--latency-ms", type=float, default=0.0, show_default=True,
              help="One-way latency, each direction.")
@click.option("--duplicate", type=float, default=0.0, show_default=True,
              help="Probability a datagram is delivered twice, each direction.")
@click.option("--baud", type=int, default=0, show_default=True,
              help="Outgoing bandwidth cap like a telemetry radio (bytes/s = baud/10); 0 = none.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the link-fault randomness (repeat a failing run).")
@click.option("--telemetry-hz", type=float, default=10.0, show_default=True,
              help="Rate of position/attitude messages, simulated time.")
@click.option("--world", "world_path", type=click.Path(dir_okay=False),
              help="Mission GeoJSON whose obstacles (known and unknown) the vehicle meets: "
                   "it avoids them with TangentBug and a range sensor, no faster than it can "
                   "stop within the sensor's range, and gives up a waypoint off the file's "
                   "route not reached in 2x its obstacle-free time (the paper's Sec. 4).")
@click.option("--sensor-range-m", type=float, default=0.5, show_default=True,
              help="Range of the obstacle sensor used with --world.")
@click.option("--wind", default=None, metavar="MPS[,FROM_DEG[,GUST_MPS]]",
              help="Wind: speed, direction it blows from (compass deg), gust strength.")
@click.option("--speed-factor", type=float, default=1.0, show_default=True,
              help="The vehicle reaches only this share of the commanded speed.")
@click.option("--port-file", type=click.Path(dir_okay=False),
              help="Write the bound UDP port to this file once listening.")
@click.option("--stats-file", type=click.Path(dir_okay=False),
              help="On exit (and on SIGUSR1: the counters so far) write the vehicle's "
                   "counters as JSON (messages, link loss, bytes on the air by message "
                   "type each way).")
@click.option("--no-ftp", "no_ftp", is_flag=True,
              help="Do not serve the @MISSION/@FENCE/@RALLY files over MAVLink FTP (and do "
                   "not advertise FTP): ground stations must use the mission protocol.")
@click.option("--copter-version", "copter_version", default=None, metavar="X.Y[.Z]",
              help="Behave as this ArduCopter release and report it in AUTOPILOT_VERSION: "
                   "4.2 to 4.4 lose the DO_CHANGE_SPEED after NAV_TAKEOFF (the first "
                   "waypoint flies WPNAV_SPEED); default: 4.5's behaviour.")
def main_command(connect, home, vehicle, speedup, track_path, capacity, sysid, signing_key,
                 loss, latency_ms, duplicate, baud, seed, telemetry_hz, world_path,
                 sensor_range_m, wind, speed_factor, port_file, stats_file, no_ftp,
                 copter_version):
    """Run a kinematic MAVLink vehicle (ArduPilot flavour) that ground stations can fly.

    The first stdout line is "listening on HOST:PORT" (udpin) or "sending to HOST:PORT from
    port P" (udpout). SIGINT/SIGTERM stop it cleanly and complete the --track file.
    """
    os.environ.setdefault("MAVLINK20", "1")
    from protean_mav.errors import ProteanError
    from protean_mav.fileio import write_atomic

    try:
        from protean_mav.mavlink.signing import fingerprint, load_signing_key

        from .vehicle import SitlConfig, Vehicle

        key = load_signing_key(signing_key) if signing_key else None
        navigator = reference_xy = None
        if world_path:
            from protean_mav.mission.frame import LocalFrame

            from .config import world_navigator, world_reference_xy

            home_frame = LocalFrame(home[1], home[0])
            navigator = world_navigator(world_path, home_frame, sensor_range_m)
            reference_xy = world_reference_xy(world_path, home_frame)
        disturbance = _disturbance(wind, speed_factor, seed)
        cfg = SitlConfig(connect=connect, home=home, vehicle=vehicle, speedup=speedup,
                         telemetry_hz=telemetry_hz, capacity=capacity, sysid=sysid,
                         track_path=track_path, signing_key=key, loss=loss,
                         latency_ms=latency_ms, duplicate=duplicate, baud=baud, seed=seed,
                         navigator=navigator, reference_xy=reference_xy,
                         disturbance=disturbance, ftp=not no_ftp,
                         copter_version=copter_version)
        v = Vehicle(cfg)
        v.open()
    except ProteanError as exc:
        click.echo(f"protean-sitl: {exc}", err=True)
        sys.exit(exc.exit_code)

    def _stop(signum, frame):
        v.request_stop()

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    if stats_file:
        def _snapshot(signum, frame):  # SIGUSR1: the counters so far, to --stats-file
            import json

            write_atomic(stats_file, json.dumps(v.stats(), indent=1) + "\n")

        signal.signal(signal.SIGUSR1, _snapshot)
    ep = v.endpoint
    if ep.mode == "udpin":
        click.echo(f"listening on {v.address}")
    else:
        click.echo(f"sending to {ep.host}:{ep.port} from port {v.port}")
    if port_file:
        write_atomic(port_file, f"{v.port}\n")
    click.echo(f"{vehicle} at {home[0]:.7f},{home[1]:.7f},{home[2]:.1f} sysid {sysid}, "
               f"speedup {speedup:g}" + (f", signing key {fingerprint(key)}" if key else "")
               + (f", as ArduCopter {cfg.firmware}" if copter_version else ""))
    sys.stdout.flush()
    try:
        v.run()
    finally:
        v.close()
    s = v.stats()
    if stats_file:
        import json

        write_atomic(stats_file, json.dumps(s, indent=1) + "\n")
    click.echo(f"stopped at t={s['sim_time_s']:.1f} s (simulated); "
               f"{s['rx_messages']} messages in, {s['rx_bad']} bad, "
               f"{s['signing_rejected']} rejected by signing")


def _disturbance(wind, speed_factor, seed):
    """The --wind / --speed-factor disturbance (gusts seeded by --seed), or None."""
    from protean_mav.errors import MissionInputError
    from protean_mav.sim.disturbance import Disturbance

    parts = [0.0, 0.0, 0.0]
    if wind:
        try:
            vals = [float(v) for v in wind.split(",")]
        except ValueError:
            vals = []
        if not 1 <= len(vals) <= 3:
            raise MissionInputError("--wind expects MPS[,FROM_DEG[,GUST_MPS]], e.g. 4,270,1.5")
        parts[:len(vals)] = vals
    try:
        d = Disturbance(wind_mps=parts[0], wind_from_deg=parts[1], gust_mps=parts[2],
                        speed_factor=speed_factor, seed=seed)
    except ValueError as exc:
        raise MissionInputError(f"--wind/--speed-factor: {exc}") from None
    return d if d.active else None


def main(argv=None):
    main_command.main(args=argv, prog_name="protean-sitl")


if __name__ == "__main__":
    main()
