"""protean-mav figures: the seed paper's figures drawn from our implementation."""

from __future__ import annotations

from pathlib import Path

import click


@click.command(
    "figures",
    epilog="""\b
Examples:
  protean-mav figures -o docs/figures
  protean-mav figures -o /tmp/figs --only fig3,fig7
  protean-mav figures --list

Each figure is computed by the project's own code (cat map, AWG, planner, metrics, the
offline robot with TangentBug) with the paper's cat-map state (0.4, 0.644); docs/figures.md
says what each shows. Figs. 11-13 fly the robot and take the longest (about a second each).
Files are written atomically, one PNG per figure (DIR/fig<N>.png, 100 dpi).""",
)
@click.option("-o", "--output", "outdir", type=click.Path(path_type=Path, file_okay=False),
              help="Folder for the PNG files (created if missing).")
@click.option("--only", metavar="NAMES",
              help="Comma-separated subset, e.g. fig3,fig7 (or 3,7). Default: all.")
@click.option("--list", "list_only", is_flag=True, help="List the figures and exit.")
@click.option("-q", "--quiet", is_flag=True, help="No progress lines on stderr.")
def command(outdir: Path | None, only: str | None, list_only: bool, quiet: bool):
    """Draw the paper's figures (Figs. 3, 5-13) as PNG files."""
    from ..errors import MissionInputError
    from ..paper.figures import FIGURES, draw_figures, parse_only

    if list_only:
        for name, (_, text) in FIGURES.items():
            click.echo(f"{name:6s} {text}")
        return
    if outdir is None:
        raise MissionInputError("give the output folder: -o DIR (see --help)")
    names = parse_only(only)
    if outdir.exists() and not outdir.is_dir():
        raise MissionInputError(f"{outdir} exists and is not a folder")
    total = len(names)
    done = [0]

    def progress(name: str, path: Path, seconds: float) -> None:
        done[0] += 1
        if not quiet:
            click.echo(f"[{done[0]}/{total}] {path} ({seconds:.1f} s)", err=True)

    try:
        draw_figures(outdir, names, progress)
    except OSError as exc:
        raise MissionInputError(f"cannot write figures into {outdir}: {exc.strerror or exc}"
                                ) from None
