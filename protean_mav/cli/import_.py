"""protean-mav import: a mission drawn in QGroundControl / Mission Planner -> mission GeoJSON."""

from __future__ import annotations

from pathlib import Path

import click

from .options import limit_options, limits_from, mission_parameter_options


@click.command(
    "import",
    epilog="""\b
Examples:
  protean-mav import drawn.plan -o area.geojson --tmax 600 --alpha 2.5
  protean-mav import patrol.waypoints -o area.geojson --vehicle copter --altitude 15
  protean-mav import drawn.plan -o area.geojson && protean-mav plan area.geojson -o out/a --tmax 600 --max-speed 2

\b
FILE is a QGroundControl .plan or a QGC WPL 110 .waypoints file (Mission Planner, MAVProxy).
Its plain waypoints (NAV_WAYPOINT) become the patrol route in flying order; a .plan's
inclusion fence polygon becomes the boundary and its exclusion polygons known obstacles.
The vehicle (and a copter's altitude) come from the file; the other mission parameters from
the options here, or add them to the patrol's properties later (missions/README.md).
Refuses, in one line on stderr, a file that is not a mission, has no waypoints, or has a
fence polygon that does not close, or is over a --limit-* (the file's size, the route's
and the fence's vertices, as `plan` will judge them); nothing is written then.""",
)
@click.argument("source", metavar="FILE", type=click.Path(path_type=Path))
@click.option("-o", "--out", "out", required=True, type=click.Path(dir_okay=False, path_type=Path),
              help="Mission GeoJSON to write (replaced atomically).")
@click.option("--name", help="Mission name (default: the file's name).")
@mission_parameter_options
@limit_options
def command(source, out, name, **params):
    """Turn a ground station's mission (.plan, .waypoints) into a protean-mav mission GeoJSON."""
    from ..fileio import write_atomic
    from ..formats.gcs_import import import_mission, mission_geojson_text

    limits = limits_from(params)
    doc, notes = import_mission(source, params, name=name, limits=limits)
    write_atomic(out, mission_geojson_text(doc))
    for note in notes:
        click.echo(f"protean-mav: {note}", err=True)
    click.echo(f"protean-mav: wrote {out}")
