"""protean-mav assess: hit probability of an adversary against a mission's paths."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from .key_access import key_access_options
from .options import parse_timing

#: ``protean_mav.adversary.learned``'s defaults, repeated so that --help does not import
#: numpy (tests/test_learned.py checks they agree).
TRAIN_KEYS = 4
TRAIN_SHOTS = 2500


@click.command(
    "assess",
    epilog="""\b
Examples:
  protean-mav assess missions/campus_patrol.geojson --shots 2000
  protean-mav assess out/campus --json > assess.json      # the key in out/campus/patrol.key
  protean-mav assess missions/campus_patrol.geojson --source catmap --method awg --planned-only
  protean-mav assess missions/campus_patrol.geojson --scheduler tcp://127.0.0.1:8786
  protean-mav assess missions/campus_patrol.geojson --plot hits.png
  protean-mav assess missions/campus_patrol.geojson --exposure obstacles --method awg --method hybrid
  protean-mav assess missions/campus_patrol.geojson --train-keys 4     # + the learned predictor
  protean-mav assess missions/campus_patrol.geojson --train-keys 4 --keyed-timing 0.4,4

An observer sees the vehicle at --rate Hz with Gaussian noise --sigma over the last
--history seconds, while it is inside a danger zone; the shooter aims for --aim seconds, then
the projectile flies T_f (--flight-time, repeatable; default 0.5 1 2 4 s); a hit is the
vehicle within --radius of the aim point. Five predictors (constant velocity, CTRV, Kalman,
knows the route, knows the method = the state-recovery attack; with --train-keys N a sixth,
the learned one: gradient boosting trained in the run on the same paths under N keys the
assessment never uses, --train-shots shots each; needs pip install 'protean-mav[learned]')
against the reference route,
the AWG path with each entropy source, FTO, the hybrid and a random walk, planned and flown
(protean_mav.sim). Rates come with 99 % Wilson intervals; the same --seed gives the same
numbers on a local pool and on a Dask cluster. A mission file is planned with throw-away
keys derived from --seed; a plan folder (or --key) uses its key for that key's source.
See docs/adversary.md.""",
)
@click.argument("target", metavar="MISSION_OR_OUTDIR", type=click.Path(path_type=Path))
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Mission key (default: OUTDIR/patrol.key when a plan folder is given).")
@click.option("--source", "sources", type=click.Choice(["catmap", "keyed"]), multiple=True,
              help="AWG entropy source(s) to assess (repeatable; default both).")
@click.option("--method", "methods", type=click.Choice(["none", "awg", "fto", "hybrid"]),
              multiple=True, help="Paths to assess (repeatable; default all). none = reference.")
@click.option("--shots", type=int, default=2000, show_default=True, help="Shots per path.")
@click.option("--seed", type=int, default=0, show_default=True, help="Monte-Carlo seed.")
@click.option("--flight-time", "flight_times", type=float, multiple=True,
              help="Projectile flight time T_f, s (repeatable; default 0.5 1 2 4).")
@click.option("--aim", "aim_s", type=float, default=1.0, show_default=True, help="Aim time T_a, s.")
@click.option("--radius", "radius_m", type=float, default=0.5, show_default=True, help="Hit radius, m.")
@click.option("--sigma", "sigma_m", type=float, default=0.05, show_default=True,
              help="Observation noise, m.")
@click.option("--rate", "rate_hz", type=float, default=10.0, show_default=True,
              help="Observation rate, Hz.")
@click.option("--history", "history_s", type=float, default=4.0, show_default=True,
              help="Observation history before each shot, s.")
@click.option("--exposure", type=click.Choice(["danger", "obstacles", "everywhere"]),
              default="danger", show_default=True,
              help="Where shots are taken: inside the danger zones, near obstacles "
                   "(within 2 m, known or not), or everywhere.")
@click.option("--train-keys", type=int, default=0, show_default=True,
              help=f"Train the learned predictor on this many training keys (0: without "
                   f"it; docs/adversary.md uses {TRAIN_KEYS}).")
@click.option("--train-shots", type=int, default=TRAIN_SHOTS, show_default=True,
              help="Training shots per training path.")
@click.option("--keyed-timing", "timing", metavar="SPREAD,GROUP",
              help="Plan the keyed AWG path with keyed timing (the planner option of `plan "
                   "--keyed-timing`, key-format version 5, docs/adversary.md): speed x (1 +- "
                   "SPREAD) per GROUP segments, lap time unchanged. Example: 0.4,4.")
@click.option("--laps", type=int, help="Override the mission's number of laps.")
@click.option("--planned-only", is_flag=True, help="Skip the flown tracks (faster).")
@click.option("--workers", type=int, help="Local worker processes (default: the CPUs).")
@click.option("--scheduler", help="Run the shots on a Dask cluster at tcp://HOST:PORT.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also draw the hit rates as a PNG.")
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON on stdout.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@key_access_options
def command(target, key_path, sources, methods, shots, seed, flight_times, aim_s, radius_m,
            sigma_m, rate_hz, history_s, exposure, train_keys, train_shots, timing, laps,
            planned_only,
            workers, scheduler, plot_path, as_json, quiet, unlock):
    """Hit probability of an adversary against a mission's paths."""
    from ..adversary.report import assess_mission, text_table
    from ..errors import MissionInputError

    if shots <= 0:
        raise MissionInputError(f"--shots must be positive, got {shots}")
    if train_keys < 0 or train_shots <= 0:
        raise MissionInputError(f"--train-keys must be >= 0 and --train-shots positive, got "
                                f"{train_keys} and {train_shots}")
    timing = parse_timing(timing)  # the planner option's own check (plan --keyed-timing)
    if train_keys:
        from ..adversary.learned import require_sklearn

        require_sklearn()  # without the extra: one line, before any work
    from ..adversary.shots import FLIGHT_TIMES_S, Observer, Shooter

    try:
        observer = Observer(rate_hz=rate_hz, sigma_m=sigma_m, history_s=history_s)
        shooter = Shooter(aim_s=aim_s, radius_m=radius_m,
                          flight_times_s=tuple(flight_times) or FLIGHT_TIMES_S)
    except ValueError as exc:
        raise MissionInputError(str(exc)) from None
    geo, key = _mission_and_key(target, key_path, unlock)
    if laps is not None:
        if laps < 1:
            raise MissionInputError(f"--laps must be at least 1, got {laps}")
        if key is not None:
            raise MissionInputError("--laps changes the mission, so a key cannot be used with it")
        from dataclasses import replace

        geo = replace(geo, params=replace(geo.params, laps=laps))
    paths = _paths(sources, methods)
    from ..adversary.parallel import make_executor

    executor = make_executor(scheduler, workers)  # an unreachable scheduler fails here
    show = not quiet and sys.stderr.isatty()

    def say(msg: str) -> None:
        if not quiet:
            click.echo(f"assess: {msg}", err=True)

    def on_done(done: int, total: int) -> None:
        if show:
            click.echo(f"\rassess: {done}/{total} tasks", err=True, nl=done == total)

    try:
        result = assess_mission(geo, key=key, seed=seed, shots=shots, paths=paths,
                                flown=not planned_only, observer=observer, shooter=shooter,
                                executor=executor, progress=say, on_done=on_done,
                                exposure=exposure, train_keys=train_keys,
                                train_shots=train_shots, timing=timing)
    except ValueError as exc:  # e.g. no obstacles to be near, a path too short to observe
        raise MissionInputError(str(exc)) from None
    finally:
        if hasattr(executor, "close"):
            executor.close()
    if plot_path is not None:
        from ..adversary.report import plot_png
        from ..fileio import write_atomic

        write_atomic(plot_path, plot_png(result), secret=True)  # draws the paths: 0600
    if as_json:
        click.echo(json.dumps(result, indent=1, sort_keys=True))
    else:
        click.echo(text_table(result))


def _mission_and_key(target: Path, key_path: Path | None, unlock):
    from ..errors import MissionInputError
    from ..mission.geojson import load_mission
    from ..planning.key import load_key

    if target.is_dir():
        key_path = key_path or target / "patrol.key"
        if not key_path.exists():
            raise MissionInputError(f"{target} is a folder without patrol.key; give --key or a "
                                    "mission file")
        key = load_key(key_path, unlock)
        from ..mission.geojson import parse_mission

        if key.mission is None:
            raise MissionInputError(f"{key_path} is not bound to a mission; give the mission file")
        return parse_mission(key.mission, source=str(key_path)), key
    return load_mission(target), (load_key(key_path, unlock) if key_path is not None else None)


def _paths(sources, methods) -> tuple[str, ...]:
    sources = sources or ("catmap", "keyed")
    methods = methods or ("none", "awg", "fto", "hybrid")
    out = []
    if "none" in methods:
        out.append("reference")
    if "awg" in methods:
        out += [f"awg-{s}" for s in ("catmap", "keyed") if s in sources]
    out += [m for m in ("fto", "hybrid") if m in methods]
    out.append("random-walk")
    return tuple(out)
