"""protean-mav plot: draw a plan or a flown track as a PNG (local metres)."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import key_access_options


@click.command(
    "plot",
    epilog="""\b
Examples:
  protean-mav plot out/campus -o campus.png
  protean-mav plot out/campus/path.geojson -o campus.png
  protean-mav plot out/campus/patrol.key -o campus.png
  protean-mav plot flown.csv -o flown.png
  protean-mav plot flown.csv --plan out/campus -o flown_vs_plan.png

PLAN_OR_TRACK is an output folder of `plan` (its patrol.key is used to re-plan, else its
path.geojson), a patrol.key, a path.geojson, or a track CSV (`protean-sitl --track`:
time_s,lat_deg,lon_deg,...; `simulate --track`: t_s,x_m,y_m,...; columns are found by
their header names). Everything is drawn in local east/north metres: reference route,
altered path and its additional waypoints, danger zones, obstacles, boundary, track.
With --plan, a lat/lon track is projected into the plan's frame, and an x/y track is
taken to be in it already.""",
)
@click.argument("source", metavar="PLAN_OR_TRACK", type=click.Path(path_type=Path))
@click.option("-o", "--output", "out", required=True, type=click.Path(path_type=Path),
              help="PNG file to write (atomically).")
@click.option("--plan", "plan_path", type=click.Path(path_type=Path),
              help="Draw the track over this plan (folder, patrol.key or path.geojson).")
@key_access_options
def command(source: Path, out: Path, plan_path: Path | None, unlock):
    """Draw a plan or a flown track as a PNG."""
    from ..errors import MissionInputError
    from ..plot.scene import load_scene, track_over_plan

    if out.suffix.lower() != ".png":
        raise MissionInputError(f"the output must be a .png file, got {out}")
    if out.is_dir():
        raise MissionInputError(f"{out} is a folder; give a file name ending in .png")
    scene = (track_over_plan(source, plan_path, unlock) if plan_path
             else load_scene(source, unlock))
    from ..plot.draw import plot_scene, save_png  # matplotlib: only once there is a scene

    save_png(plot_scene(scene), out, secret=True)  # the altered path: mode 0600
    click.echo(f"wrote {out}", err=True)
