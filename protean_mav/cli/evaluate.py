"""protean-mav evaluate: the seed paper's case studies and the obstacle scenes, flown
offline, with the paper's numbers beside ours (docs/results.md, docs/results.json)."""

from __future__ import annotations

import time
from pathlib import Path

import click


@click.command(
    "evaluate",
    epilog="""\b
Examples:
  protean-mav evaluate -o docs            # the full run behind docs/results.md (~1 min)
  protean-mav evaluate -o /tmp/r --quick  # one lap, one scene (a few seconds)

Runs case study 1 (octagon) and 2 (square) of Curiac et al. 2018 with the paper's cat-map
state (0.4, 0.644), the FTO baseline with its documented seed (docs/fto.md), the hybrid
(docs/hybrid.md), and the scenes missions/scene_*.geojson, each flown by the offline robot
(TangentBug, 0.5 m sensor). Writes OUT/results.md and OUT/results.json together
(atomically); progress lines go to stderr. Exits non-zero if any flown run missed a
reference waypoint or entered an obstacle (the tables are still written).""",
)
@click.option("-o", "--output", "outdir", type=click.Path(path_type=Path),
              default=Path("docs"), show_default=True, help="Folder for results.md/json.")
@click.option("--quick", is_flag=True, help="One lap everywhere and only the large scene.")
@click.option("-q", "--quiet", is_flag=True, help="No progress lines on stderr.")
def command(outdir: Path, quick: bool, quiet: bool):
    """Reproduce the paper's case studies and write the results table."""
    from ..errors import InfeasibleMissionError, MissionInputError
    from ..paper.evaluate import evaluate
    from ..paper.report import write_results

    if outdir.exists() and not outdir.is_dir():
        raise MissionInputError(f"{outdir} exists and is not a folder")
    t0 = time.monotonic()

    def log(msg: str) -> None:
        if not quiet:
            click.echo(f"[{time.monotonic() - t0:5.1f} s] {msg}", err=True)

    result = evaluate(quick=quick, log=log)
    try:
        paths = write_results(result, outdir)
    except OSError as exc:
        raise MissionInputError(f"cannot write results into {outdir}: "
                                f"{exc.strerror or exc}") from None
    for p in paths:
        click.echo(str(p))
    bad = [r for r in result["rows"] if r["path"] == "flown" and (not r["ok"] or r["violations"])]
    if bad:
        raise InfeasibleMissionError(
            f"{len(bad)} flown run(s) failed (missed a reference waypoint or entered an "
            f"obstacle): " + ", ".join(f"{r['case']}/{r['method']}" for r in bad))
