"""protean-mav simulate: fly a mission offline (no network) with the simulated robot,
TangentBug and its range sensor, against every obstacle of the mission file."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .key_access import key_access_options

#: = protean_mav.paper.evaluate.METHODS, spelled out so that --help does not import numpy
METHODS = ("none", "awg", "fto", "hybrid")


@click.command(
    "simulate",
    epilog="""\b
Examples:
  protean-mav simulate missions/scene_large.geojson --method hybrid --track large.csv
  protean-mav simulate missions/scene_unknown.geojson --key team.key --laps 3 --json
  protean-mav simulate missions/case2_square.geojson --method fto

Methods: none = the reference route only; awg = the planned protean path (known obstacles
already filtered by the planner, unknown ones met by the sensor; an additional waypoint not
reached within 2x its obstacle-free time is dropped); fto = the reference route with
fictive temporary obstacles (docs/fto.md); hybrid = AWG plus FTOs while the robot goes
round an obstacle (docs/hybrid.md). Without --key the paper's cat-map state (0.4, 0.644)
plans the path and the FTOs use their documented seed; with --key both come from the key
(only its secret state is used, the mission is the file given). The robot is a point
flying at the mission's max_speed_mps (else the plan's speed). The track CSV has t_s, x_m,
y_m (local metres), lat, lon and clearance_m (distance to the nearest obstacle). Exits
non-zero when a reference waypoint was not reached or the track entered an obstacle.""",
)
@click.argument("mission", type=click.Path(path_type=Path, dir_okay=False))
@click.option("--key", "key_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Mission key: its cat-map state plans the path and seeds the FTOs.")
@click.option("--method", type=click.Choice(METHODS), default="awg", show_default=True)
@click.option("--laps", type=click.IntRange(1, 1000), help="Laps (default: the mission's).")
@click.option("--track", "track_path", type=click.Path(path_type=Path, dir_okay=False),
              help="Write the flown track here as CSV (atomic).")
@click.option("--sensor-range-m", type=click.FloatRange(0.2, 20.0), default=0.5,
              show_default=True, help="Range of the obstacle sensor (the paper: 0.5 m).")
@click.option("--speed-mps", type=click.FloatRange(0.01, 50.0),
              help="Robot speed (default: the mission's max_speed_mps, else the plan's).")
@click.option("--reach-radius-m", type=click.FloatRange(0.01, 5.0), default=0.05,
              show_default=True, help="A waypoint counts as reached within this distance.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option("-q", "--quiet", is_flag=True, help="No progress lines on stderr.")
@key_access_options
def command(mission: Path, key_path: Path | None, method: str, laps: int | None,
            track_path: Path | None, sensor_range_m: float, speed_mps: float | None,
            reach_radius_m: float, as_json: bool, quiet: bool, unlock):
    """Fly a mission offline with obstacle avoidance and write the flown track."""
    from ..errors import InfeasibleMissionError, MissionInputError
    from ..mission.bundled import resolve
    from ..paper.evaluate import flight_row, fly, load_planned, simulate_track_csv
    from ..paper.published import PAPER_STATE

    state, fto_params = PAPER_STATE, None
    if key_path is not None:
        from ..planning.key import load_key
        from ..sim.fto import FtoParams

        key = load_key(key_path, unlock)
        state = key.entropy()
        fto_params = FtoParams.from_key(key)
        if method == "hybrid":
            from ..sim.hybrid import HYBRID_PARAMS

            fto_params = FtoParams.from_key(key, interval_s=HYBRID_PARAMS.interval_s)
    planned = load_planned(resolve(mission), state, laps)  # missions/NAME: bundled too

    def progress(t_s: float, done: int, total: int) -> None:
        if not quiet:
            click.echo(f"simulate: t = {t_s:7.1f} s, {done}/{total} waypoints dealt with",
                       err=True)

    try:
        flight = fly(planned, method, speed_mps=speed_mps, sensor_range_m=sensor_range_m,
                     reach_radius_m=reach_radius_m, fto_params=fto_params, progress=progress)
    except ValueError as exc:  # a speed the sensor cannot keep up with, etc.
        raise MissionInputError(str(exc)) from None
    run = flight.run
    row = flight_row(planned.geo.name, flight)
    n_ref = int((~run.is_awg).sum())
    got = sum(1 for i, _ in run.reached if not run.is_awg[i])
    reasons: dict[str, int] = {}
    for d in run.dropped:
        reasons[d.reason] = reasons.get(d.reason, 0) + 1
    summary = {
        "mission": str(mission), "method": method, "laps": planned.plan.laps,
        "speed_mps": flight.speed_mps, "sensor_range_m": sensor_range_m,
        "reference_waypoints": n_ref, "reference_reached": got,
        "reference_in_order": bool(run.reference_reached_in_order),
        "unreachable_reference": [int(i) for i in run.unreachable],
        "additional_waypoints": int(run.is_awg.sum()), "dropped": reasons,
        "fictive_obstacles": len(flight.fictive), "time_s": float(run.t_s[-1]),
        "finished": bool(run.finished), "enters_obstacle": len(flight.violations),
        "metrics": {k: row[k] for k in ("mae_m", "L", "maa_rad", "maa_heading_rad",
                                         "andc_per_s", "ra", "ra_rad")},
    }
    if track_path is not None:
        from ..fileio import write_atomic

        # the simulated flight of the key's mission is its future path: mode 0600
        write_atomic(track_path, simulate_track_csv(flight, planned.frame), secret=True)
        summary["track"] = str(track_path)
    if as_json:
        click.echo(json.dumps(summary, indent=2, sort_keys=True))
    else:
        m = summary["metrics"]
        drop = ", ".join(f"{n} {r}" for r, n in sorted(reasons.items())) or "none"
        click.echo(
            f"{method}: {got}/{n_ref} reference waypoints reached"
            f"{' in order' if run.reference_reached_in_order else ''}, "
            f"{summary['additional_waypoints']} additional ({drop} dropped), "
            f"{len(flight.fictive)} fictive obstacles, {summary['time_s']:.1f} s simulated\n"
            f"track: MAE {m['mae_m']:.4f} m (L = {m['L']}), MAA {m['maa_rad']:.4f} rad, "
            f"RA {m['ra']}, ANDC {m['andc_per_s']:.3f}/s; "
            f"{len(flight.violations)} segments inside an obstacle"
            + (f"\ntrack written to {track_path}" if track_path else ""))
    if flight.violations:
        raise InfeasibleMissionError(f"the flown track entered an obstacle: {flight.violations[0]}")
    if not run.ok:
        missed = [i for i in range(len(run.is_awg)) if not run.is_awg[i]
                  and i not in {j for j, _ in run.reached}]
        where = ""
        if missed:
            x, y = flight.waypoints[missed[0]]
            where = f" (waypoint {missed[0]} at {x:.2f}, {y:.2f} m"
            where += f": {run.info.get('reason')})" if run.info.get("reason") else ")"
        why = "did not finish in time" if not run.finished else "reached out of order"
        raise InfeasibleMissionError(
            f"{n_ref - got} of {n_ref} reference waypoints not reached{where}; run {why}"
            if missed else f"reference waypoints not reached in order; run {why}")
