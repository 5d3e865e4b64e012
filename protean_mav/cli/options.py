"""Click options shared by several commands (defined once, as rasterio's rio/options.py)."""

from __future__ import annotations

import click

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
     "The vehicle's measured acceleration limit, m/s^2: schedule by kinematics."),
    ("--max-yaw-rate", "max_yaw_rate_dps", float,
     "The rover's measured yaw-rate limit, deg/s (with --max-accel)."),
)


def mission_parameter_options(func):
    """Add one option per mission parameter; each arrives as a keyword (None when absent)."""
    for flag, name, kind, help_text in reversed(MISSION_PARAMETERS):
        func = click.option(flag, name, type=kind, help=help_text)(func)
    return func
