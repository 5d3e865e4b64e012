"""protean-mav plan: GeoJSON patrol -> protean mission files + key."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click


@click.command(
    "plan",
    epilog="""\b
Examples:
  protean-mav plan missions/campus_patrol.geojson -o out/campus
  protean-mav plan missions/case1_octagon.geojson -o out/oct --laps 12 --json
  protean-mav keygen team.key && protean-mav plan area.geojson -o out/a --key team.key
  protean-mav plan area.geojson -o out/a --max-accel 1.5 --max-yaw-rate 60 --speed-reserve 20

Writes OUTDIR/mission.plan (QGroundControl), OUTDIR/mission.waypoints (QGC WPL 110,
Mission Planner / MAVProxy), OUTDIR/path.geojson (any GIS), and the secret key
(OUTDIR/patrol.key unless --key names one; mode 0600). Same key + same mission gives
byte-identical files. The schedule allies replay is, by default, the vehicle's
kinematics (its limits, or the autopilot's defaults) flying the mission; the timing and
limits used are recorded in the key and shown by --json.""",
)
@click.argument("mission", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--out", "outdir", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Output folder (created if missing).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Mission key to use (created here if missing). Default: OUTDIR/patrol.key.")
@click.option("--alpha", "alpha_m", type=float, help="AWG spread alpha, metres (default: chosen below alpha_max).")
@click.option("--tmax", "tmax_s", type=float, help="Time per lap of the reference route, s (eq. 9).")
@click.option("--speed", "speed_mps", type=float, help="Instead of --tmax: v of eq. (9), m/s.")
@click.option("--laps", type=int, help="Number of laps.")
@click.option("--tau", "tau_s", type=float, help="tau of eq. (10), s (default 1).")
@click.option("--vehicle", type=click.Choice(["rover", "copter"]), help="Vehicle kind.")
@click.option("--max-speed", "max_speed_mps", type=float, help="The vehicle's top speed, m/s.")
@click.option("--altitude", "altitude_m", type=float, help="Altitude above home, m.")
@click.option("--acceptance-radius", "acceptance_radius_m", type=float, help="Waypoint acceptance radius, m.")
@click.option("--safety-buffer", "safety_buffer_m", type=float, help="Obstacle safety buffer, m.")
@click.option("--max-accel", "max_accel_mps2", type=float,
              help="The vehicle's acceleration limit, m/s^2 (default: the autopilot's, "
                   "ArduPilot Rover ATC_ACCEL_MAX 1.0, Copter WPNAV_ACCEL 2.5).")
@click.option("--max-yaw-rate", "max_yaw_rate_dps", type=float,
              help="The rover's yaw-rate limit, deg/s (default: ATC_STR_RAT_MAX 120).")
@click.option("--timing", type=click.Choice(["kinematic", "constant-speed"]),
              help="Schedule: the vehicle's kinematics flying the mission (default), or "
                   "the plan's constant speed.")
@click.option("--speed-reserve", "speed_reserve_pct", type=float,
              help="Share of the top speed the cruise speed leaves free, percent "
                   "(default 15): what a late vehicle can use to catch up.")
@click.option("--max-items", type=int, help="Autopilot mission capacity: reduce laps to fit.")
@click.option("--start", "start_utc", help="Planned start time (ISO-8601), stored in a new key.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
def command(mission, outdir, key_path, max_items, start_utc, as_json, **overrides):
    """Plan a protean patrol mission from a GeoJSON file."""
    from dataclasses import replace

    from ..errors import MissionInputError
    from ..geo import load_mission, validate_params
    from ..key import load_key, new_key, parse_start, save_key
    from ..pipeline import bind_key, fit_capacity, plan_new_mission, render_outputs, summary

    geo = load_mission(mission)
    if overrides.get("tmax_s") is not None and overrides.get("speed_mps") is not None:
        raise MissionInputError("give --tmax or --speed, not both")
    params = geo.params
    if overrides.get("tmax_s") is not None:  # the command line's choice replaces the file's
        params = replace(params, speed_mps=None)
    if overrides.get("speed_mps") is not None:
        params = replace(params, tmax_s=None)
    geo = replace(geo, params=validate_params(params.merged(overrides), "command line"))

    key_path = key_path or outdir / "patrol.key"
    creating = not key_path.exists()
    if creating:
        key = new_key()
        if start_utc:
            parse_start(start_utc)
            key = key.with_start(start_utc)
    else:
        key = load_key(key_path)
        if start_utc and key.start_utc != start_utc:
            raise MissionInputError("--start can only be set when the key is created")

    planned = plan_new_mission(geo, key.x0, key.y0)
    if max_items is not None:
        planned, note = fit_capacity(planned, key, max_items)
        if note:
            click.echo(f"protean-mav: {note}", err=True)
    key, changed = bind_key(key, planned)
    outputs = render_outputs(planned)

    from ..fileio import write_many_atomic

    write_many_atomic({outdir / name: text for name, text in outputs.items()})
    if creating or changed:
        save_key(key, key_path)

    info = summary(planned, key)
    info["files"] = [str(outdir / n) for n in outputs] + [str(key_path)]
    if as_json:
        click.echo(json.dumps(info, indent=2, sort_keys=True))
    else:
        _print_human(info, sys.stdout)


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
        f"metrics        MAE {m['mae_m']:.4f} m, MAA {m['maa_rad']:.4f} rad, ANDC {m['andc_per_s']:.4f}/s, RA {m['ra']}",
        f"key            fingerprint {info['key_fingerprint']}",
    ]
    lines += [f"wrote          {f}" for f in info["files"]]
    out.write("\n".join(lines) + "\n")
