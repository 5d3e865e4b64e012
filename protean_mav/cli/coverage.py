"""protean-mav coverage: idleness and PPD of a fleet, against the reference route and
Agmon et al.'s probabilistic patrol (protean_mav.fleet.compare)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .key_access import key_access_options

#: Intruder times of the summary table, as shares of the lap (the same t for every N).
SUMMARY_SHARES = (0.2, 0.3, 0.4, 0.5)

EPILOG = """\b
Examples:
  protean-mav coverage out/fleet/fleet.json                 # a planned fleet
  protean-mav coverage out/fleet/fleet.json --sensor-range 3 --plot out/fleet/coverage.png
  protean-mav coverage missions/campus_patrol.geojson --vehicles 1,2,3,4 --fleets 10 \\
      --laps 6 --plot docs/fleet_coverage.png --markdown     # the study in docs/fleet.md

A point of the route is visited while a vehicle is within --sensor-range of it. Idleness:
the time a point goes unvisited (max and time-averaged, per point). PPD: the share of
idle gaps shorter than t, i.e. the probability that an intruder who starts the moment a
point becomes unwatched and needs t seconds there is seen, at the weakest point, with a
99 % Wilson interval. FLEET_OR_MISSION is a fleet.json (its fleet key re-plans the fleet;
--key, default fleet.key beside it) or a mission, for which --fleets fresh fleet keys are
drawn for each N of --vehicles. See docs/fleet.md."""


@click.command("coverage", epilog=EPILOG)
@click.argument("source", metavar="FLEET_OR_MISSION",
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="The fleet key of a fleet.json (default: fleet.key beside it).")
@click.option("--vehicles", "vehicles", default="1,2,3,4", show_default=True,
              metavar="N,N,..", help="A mission: the fleet sizes to measure.")
@click.option("--fleets", type=click.IntRange(1, 1000), default=5, show_default=True,
              help="A mission: fresh fleet keys drawn per fleet size.")
@click.option("--laps", type=click.IntRange(1, 1000), default=None,
              help="A mission: laps flown by each sampled fleet (default: the mission's).")
@click.option("--sensor-range", "sensor_range_m", type=click.FloatRange(min=0.01), default=5.0,
              show_default=True, help="A point is visited within this distance, m.")
@click.option("--t-steps", type=click.IntRange(2, 1000), default=13, show_default=True,
              help="Intruder times t measured per N, from 0 to 1.2 x lap / N (and the "
                   "summary's 0.2, 0.3, 0.4, 0.5 x lap).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the figure (idleness along the route, PPD against t) as PNG.")
@click.option("--markdown", is_flag=True, help="Print the tables as Markdown.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@key_access_options
def command(source, key_path, vehicles, fleets, laps, sensor_range_m, t_steps, plot_path, markdown,
            as_json, unlock):
    """Idleness and PPD of a fleet against its baselines, N = 1..4 by default."""
    import numpy as np

    from ..errors import MissionInputError
    from ..fleet.compare import compare
    from ..fleet.keys import new_fleet_key
    from ..fleet.plan import plan_fleet

    comparisons = []
    try:
        head = source.read_bytes()[:4096]
    except OSError as exc:
        raise MissionInputError(f"cannot read {source}: {exc.strerror}") from None
    if b'"protean-mav-fleet"' in head:
        from ..fleet.checks import check_fleet_folder, planned_fleet

        doc, fkey = check_fleet_folder(source, key_path or source.parent / "fleet.key", unlock)
        plans = [[planned_fleet(doc, fkey)]]
        title = doc["mission"]
    else:
        from ..mission.bundled import resolve
        from ..mission.geojson import load_mission

        geo = load_mission(resolve(source))
        if laps is not None:
            from dataclasses import replace

            geo = replace(geo, params=replace(geo.params, laps=laps))
        title = geo.name
        try:
            sizes = [int(s) for s in vehicles.split(",") if s.strip()]
        except ValueError:
            raise MissionInputError(f"--vehicles must be integers, got {vehicles!r}") from None
        plans = []
        for n in sizes:
            group = []
            for k in range(fleets):
                click.echo(f"protean-mav: N={n}: fleet {k + 1} of {fleets}", err=True)
                group.append(_fresh_fleet(plan_fleet, new_fleet_key, geo, n))
            plans.append(group)
    for group in plans:  # per N: 0 .. 1.2 x the lap share, and the summary's fixed t
        f = group[0]
        grid = np.linspace(0.0, 1.2 * f.lap_s / len(f.vehicles), t_steps)
        t = np.unique(np.concatenate([grid, np.array(SUMMARY_SHARES) * f.lap_s]))
        comparisons.append(compare(group, sensor_range_m, t))
    if plot_path is not None:
        from ..fileio import write_atomic
        from ..plot.coverage import coverage_png

        write_atomic(plot_path, coverage_png(comparisons, title))
    info = [_as_dict(c) for c in comparisons]
    if as_json:
        click.echo(json.dumps(info, indent=2, sort_keys=True))
    elif markdown:
        sys.stdout.write(markdown_tables(comparisons))
    else:
        sys.stdout.write(text_tables(comparisons))


#: Fresh fleet keys tried for one sampled fleet before giving up.
KEY_TRIES = 20


def _fresh_fleet(plan_fleet, new_fleet_key, geo, n):
    """A fleet of ``n`` from a fresh key; a key whose zig-zag does not fit (the planner's
    KeyDoesNotFitError: it asks for another key) is replaced, as ``plan`` replaces one."""
    from ..errors import KeyDoesNotFitError

    for attempt in range(KEY_TRIES):
        try:
            return plan_fleet(geo, new_fleet_key(), range(1, n + 1))
        except KeyDoesNotFitError:
            if attempt == KEY_TRIES - 1:
                raise
    raise AssertionError("unreachable")


def _as_dict(c) -> dict:
    import numpy as np

    return {
        "vehicles": c.vehicles, "fleets": c.fleets, "sensor_range_m": c.sensor_range_m,
        "route_length_m": round(c.route_length_m, 3), "lap_s": c.lap_s,
        "window_s": round(c.window_s, 3),
        "idleness": {
            "awg": {"max_s": float(np.max(c.awg.max_idle_s)),
                    "mean_s": float(np.mean(c.awg.mean_idle_s))},
            "reference": {"max_s": float(np.max(c.reference.max_idle_s)),
                          "mean_s": float(np.mean(c.reference.mean_idle_s))},
            "agmon": {"max_s": c.agmon_max_idle_s, "mean_s": c.agmon_mean_idle_s,
                      "p": c.agmon_idle_p},
        },
        "agmon_model": {"segments": c.agmon.segments, "d": c.agmon.d,
                        "unit_s": round(c.agmon.unit_s, 4), "tau": c.agmon.tau},
        "ppd": c.rows(),
    }


def text_tables(comparisons) -> str:
    lines = []
    for c in comparisons:
        d = _as_dict(c)
        i = d["idleness"]
        lines.append(f"N={c.vehicles} ({c.fleets} fleet(s), sensor {c.sensor_range_m:g} m, "
                     f"lap {c.lap_s:g} s, {c.window_s:.0f} s observed)")
        lines.append(f"  idleness max/mean s: AWG {i['awg']['max_s']:.1f}/{i['awg']['mean_s']:.1f}"
                     f"  reference {i['reference']['max_s']:.1f}/{i['reference']['mean_s']:.1f}"
                     f"  Agmon {i['agmon']['max_s']:.1f}/{i['agmon']['mean_s']:.1f}")
        for r in d["ppd"]:
            lines.append(f"  t {r['t_s']:7.1f} s  PPD AWG {r['awg']:.3f} "
                         f"[{r['awg_lo']:.3f}, {r['awg_hi']:.3f}]  reference "
                         f"{r['reference']:.3f}  Agmon {r['agmon']:.3f} (p {r['agmon_p']:.2f})")
    return "\n".join(lines) + "\n"


def markdown_tables(comparisons) -> str:
    out = ["| N | fleets | AWG max idle s | AWG mean idle s | reference max | reference mean "
           "| Agmon max | Agmon mean (p) |", "|---|---|---|---|---|---|---|---|"]
    for c in comparisons:
        i = _as_dict(c)["idleness"]
        out.append(f"| {c.vehicles} | {c.fleets} | {i['awg']['max_s']:.1f} | "
                   f"{i['awg']['mean_s']:.1f} | {i['reference']['max_s']:.1f} | "
                   f"{i['reference']['mean_s']:.1f} | {i['agmon']['max_s']:.1f} | "
                   f"{i['agmon']['mean_s']:.1f} ({i['agmon']['p']:.2f}) |")
    out.append("")
    out.append("Weakest point's PPD at the same intruder times for every N (AWG [99 %] / "
               "reference / Agmon p*):")
    out.append("")
    lap = comparisons[0].lap_s
    out.append("| N | " + " | ".join(f"t = {f * lap:.0f} s" for f in SUMMARY_SHARES) + " |")
    out.append("|---|" + "---|" * len(SUMMARY_SHARES))
    for c in comparisons:
        rows = {round(r["t_s"], 6): r for r in c.rows()}
        cells = []
        for f in SUMMARY_SHARES:
            r = rows[round(f * c.lap_s, 6)]
            cells.append(f"{r['awg']:.2f} [{r['awg_lo']:.2f}, {r['awg_hi']:.2f}] / "
                         f"{r['reference']:.2f} / {r['agmon']:.2f}")
        out.append(f"| {c.vehicles} | " + " | ".join(cells) + " |")
    out.append("")
    for c in comparisons:
        out.append(f"N = {c.vehicles} (Agmon: {c.agmon.segments} segments, d = {c.agmon.d}, "
                   f"unit {c.agmon.unit_s:.2f} s):")
        out.append("")
        out.append("| t s | AWG PPD [99 %] | AWG mean PPD | reference PPD | Agmon PPD (p*) |")
        out.append("|---|---|---|---|---|")
        for r in c.rows():
            out.append(f"| {r['t_s']:.0f} | {r['awg']:.3f} [{r['awg_lo']:.3f}, "
                       f"{r['awg_hi']:.3f}] | {r['awg_mean']:.3f} | {r['reference']:.3f} | "
                       f"{r['agmon']:.3f} ({r['agmon_p']:.2f}) |")
        out.append("")
    return "\n".join(out) + "\n"
