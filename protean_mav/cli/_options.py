"""Options shared by the commands that follow a flying vehicle (watch, keep-time)."""

from __future__ import annotations

from pathlib import Path

import click


def flight_options(f):
    """--connect, --baud, --key, --start, --start-file, --signing-key, --target-system."""
    opts = [
        click.option("--connect", "url", required=True, metavar="URL",
                     help="Vehicle link (pymavlink syntax), e.g. udpin:0.0.0.0:14550."),
        click.option("--baud", type=int, default=None,
                     help="Serial baud rate (serial links only)."),
        click.option("--key", "key_path", required=True,
                     type=click.Path(dir_okay=False, path_type=Path), help="The mission key."),
        click.option("--start", "start_utc", default=None, help="Mission start, ISO-8601 UTC."),
        click.option("--start-file", type=click.Path(path_type=Path), default=None,
                     help="start.json from `upload --start` (or the folder holding it)."),
        click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path),
                     help="MAVLink 2 signing key file for the vehicle link."),
        click.option("--target-system", type=click.IntRange(1, 255), default=None,
                     help="System id of the vehicle, when several are on the link."),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f
