"""protean-mav preview: the plan on a map, one HTML file that opens with no network."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import key_access_options


@click.command(
    "preview",
    epilog="""\b
Examples:
  protean-mav preview out/campus -o campus.html
  protean-mav preview out/campus/patrol.key -o campus.html
  protean-mav preview out/campus -o campus.html --tiles

\b
OUTDIR_OR_KEY is an output folder of `plan` (its patrol.key must be the key of the
mission.plan beside it) or a key file. The page shows the reference route, the altered
path (hover a waypoint for its time), danger zones, known and unknown obstacles, the
boundary and home, and a time slider that moves the key's predicted position. With the
start.json of `upload --start` beside the key, times are also shown in UTC.
Everything, BokehJS included, is inside the file: it opens offline. --tiles adds
OpenStreetMap background tiles, which the browser then fetches when online.
The page shows the whole future path: share it only with those who may hold the key.""",
)
@click.argument("source", metavar="OUTDIR_OR_KEY", type=click.Path(path_type=Path))
@click.option("-o", "--output", "out", required=True, type=click.Path(path_type=Path),
              help="HTML file to write (atomically).")
@click.option("--tiles", is_flag=True, help="Background map tiles (needs a network when viewed).")
@key_access_options
def command(source: Path, out: Path, tiles: bool, unlock):
    """Draw a plan on a map in one self-contained HTML file."""
    from ..errors import MissionInputError
    from ..fileio import write_atomic
    from ..web import require_bokeh

    if out.suffix.lower() not in (".html", ".htm"):
        raise MissionInputError(f"the output must be an .html file, got {out}")
    if out.is_dir():
        raise MissionInputError(f"{out} is a folder; give a file name ending in .html")
    from ..web.sources import load_mission

    m = load_mission(source, unlock)  # a bad key is one line before Bokeh is imported
    require_bokeh()
    from ..web.preview import preview_html

    page = preview_html(m.planned, m.replay, tiles=tiles)
    write_atomic(out, page, secret=True)  # the whole future path: mode 0600
    click.echo(f"wrote {out} ({len(page) / 1e6:.1f} MB, works offline"
               f"{'; tiles need a network' if tiles else ''})", err=True)
