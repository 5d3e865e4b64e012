"""Click options shared by several commands (defined once, as rasterio's rio/options.py)."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import key_access_options

#: The mission parameters a command line may set, as (flag, parameter name, type, help).
MISSION_PARAMETERS = (
    ("--alpha", "alpha_m", float, "AWG spread alpha, metres (default: chosen below alpha_max)."),
    ("--tmax", "tmax_s", float, "Time per lap of the reference route, s (eq. 9)."),
    ("--speed", "speed_mps", float, "Instead of --tmax: v of eq. (9), m/s."),
    ("--laps", "laps", int, "Number of laps."),
    ("--tau", "tau_s", float, "tau of eq. (10), s (default 1)."),
    ("--vehicle", "vehicle", click.Choice(["rover", "copter"]), "Vehicle kind."),
    ("--max-speed", "max_speed_mps", float, "The vehicle's top speed, m/s."),
    ("--altitude", "altitude_m", float, "Altitude above home, m."),
    ("--acceptance-radius", "acceptance_radius_m", float, "Waypoint acceptance radius, m."),
    ("--safety-buffer", "safety_buffer_m", float, "Obstacle safety buffer, m."),
    ("--max-accel", "max_accel_mps2", float,
     "The vehicle's acceleration limit, m/s^2 (default: the autopilot's, ArduPilot Rover "
     "ATC_ACCEL_MAX 1.0, Copter WPNAV_ACCEL 2.5)."),
    ("--max-yaw-rate", "max_yaw_rate_dps", float,
     "The rover's yaw-rate limit, deg/s (default: ATC_STR_RAT_MAX 120)."),
    ("--timing", "timing", click.Choice(["kinematic", "constant-speed"]),
     "Schedule: the vehicle's kinematics flying the mission (default), or the plan's "
     "constant speed."),
    ("--speed-reserve", "speed_reserve_pct", float,
     "Share of the top speed the cruise speed leaves free, percent (default 15): what a "
     "late vehicle can use to catch up."),
)


def mission_parameter_options(func):
    """Add one option per mission parameter; each arrives as a keyword (None when absent)."""
    for flag, name, kind, help_text in reversed(MISSION_PARAMETERS):
        func = click.option(flag, name, type=kind, help=help_text)(func)
    return func


def flight_options(f=None, *, fleet: bool = False):
    """--connect, --baud, --key, --start, --start-file, --signing-key, --target-system, and
    the key's --passphrase-file / --identity (arriving as ``unlock``). With ``fleet``:
    --fleet FLEET_FILE too, --connect may be repeated (a tuple) and --key is optional (the
    fleet key then, default fleet.key beside the fleet file)."""
    if f is None:
        return lambda g: flight_options(g, fleet=fleet)
    opts = [
        click.option("--connect", "url", required=True, metavar="URL", multiple=fleet,
                     help="Vehicle link (pymavlink syntax), e.g. udpin:0.0.0.0:14550."
                          + (" With --fleet: once (every vehicle on it, by system id), once "
                             "per vehicle (slot order), or SYSIDS=URL." if fleet else "")),
        click.option("--baud", type=int, default=None,
                     help="Serial baud rate (serial links only)."),
        click.option("--key", "key_path", required=not fleet,
                     type=click.Path(dir_okay=False, path_type=Path),
                     help="The mission key" + (" (with --fleet: the fleet key, default "
                                               "fleet.key beside the fleet file)." if fleet
                                               else ".")),
        click.option("--start", "start_utc", default=None, help="Mission start, ISO-8601 UTC."),
        click.option("--start-file", type=click.Path(path_type=Path), default=None,
                     help="start.json from `upload --start` (or the folder holding it)."),
        click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path),
                     help="MAVLink 2 signing key file for the vehicle link."),
        click.option("--target-system", type=click.IntRange(1, 255), default=None,
                     help="System id of the vehicle, when several are on the link."),
    ]
    if fleet:
        opts.append(click.option(
            "--fleet", "fleet_file", type=click.Path(dir_okay=False, path_type=Path),
            default=None, help="A fleet file (plan --vehicles N): every vehicle of it."))
    for opt in reversed(opts):
        f = opt(f)
    return key_access_options(f)


#: The --limit-* flags (protean_mav.mission.limits), as (flag, Limits field, what it bounds, scale):
#: the flag's value times scale is the limit.
LIMIT_OPTIONS = (
    ("--limit-input-mb", "input_bytes", "size of the mission file read, MiB", 2**20),
    ("--limit-route-vertices", "route_vertices", "vertices of the patrol route", 1),
    ("--limit-area-vertices", "area_vertices",
     "vertices of the boundary, obstacles and danger zones together", 1),
    ("--limit-path-points", "path_points", "points the planner computes (all laps)", 1),
    ("--limit-items", "items", "mission items a plan may write (home included)", 1),
)


def limit_options(func):
    """Add the --limit-* flags; each arrives as a keyword ``limit_<field>`` (None when
    absent). ``limits_from`` turns them into a ``Limits``."""
    from ..mission.limits import DEFAULT_LIMITS

    for flag, name, what, scale in reversed(LIMIT_OPTIONS):
        default = getattr(DEFAULT_LIMITS, name) // scale
        func = click.option(flag, f"limit_{name}", type=click.IntRange(min=1), default=None,
                            metavar="N",
                            help=f"Refuse more than N: {what} (default {default:,}).")(func)
    return func


def limits_from(kw: dict):
    """The ``Limits`` the --limit-* keywords ask for; the keywords are removed from ``kw``."""
    from dataclasses import replace

    from ..mission.limits import DEFAULT_LIMITS

    given = {}
    for _flag, name, _what, scale in LIMIT_OPTIONS:
        value = kw.pop(f"limit_{name}", None)
        if value is not None:
            given[name] = value * scale
    return replace(DEFAULT_LIMITS, **given)


def late_lap_warnings(prefix: str = "protean-mav"):
    """What an endless timetable is given as its ``fit_watch``: a warning line on stderr
    (``PREFIX: warning: ...``) once per lap that overruns its t_max (planning.lap_fit)."""
    from ..planning.lap_fit import LapFitNotes

    return LapFitNotes(lambda text: click.echo(f"{prefix}: warning: {text}", err=True))


def plan_lap_now(replay) -> None:
    """Plan the lap an endless patrol flies now (this machine's clock) before a link opens:
    a late one is said at once, and the first fix does not wait for its planning."""
    from datetime import UTC, datetime

    replay.position_at(replay.seconds_since_start(datetime.now(UTC)))


def parse_timing(value: str | None) -> tuple[float, int] | None:
    """``--keyed-timing SPREAD,GROUP`` as (spread, group); None when not given."""
    if value is None:
        return None
    from ..errors import MissionInputError, ProteanError
    from ..planning.key import check_timing

    try:
        a, b = value.split(",")
        spread, group = float(a), int(b)
        check_timing(spread, group)
    except (ValueError, ProteanError):
        raise MissionInputError(f"--keyed-timing must be SPREAD,GROUP with 0 < SPREAD < 1 and "
                                f"a whole GROUP >= 1, like 0.4,4; got {value!r}") from None
    return spread, group
