"""protean-mav replay: predicted position at time T from the key alone."""

from __future__ import annotations

import gc
import json
import os
import sys
from pathlib import Path

import click

from .key_access import key_access_options


@click.command(
    "replay",
    epilog="""\b
Examples:
  protean-mav replay out/campus/patrol.key --at 42.5
  protean-mav replay out/campus/patrol.key --at 2026-12-13T10:15:00Z --start-file out/campus/start.json
  protean-mav replay out/campus/patrol.key --from 0 --to 600 --step 1 -o predicted.jsonl
  protean-mav replay ally.key.age --identity ~/.ssh/id_ed25519 --at 42.5
  protean-mav replay out/patrol/patrol.key --from 0 --to 86400 --step 60 -o day.jsonl --keep-tables

A first ask of a lap plans it (0.3-0.45 s to the answer on a 2-core machine, most of it
importing numpy, pyproj and shapely); the answer is then kept in the schedule cache, and
later asks there take about 0.1-0.2 s. --keep-tables with a series keeps every lap the series touches, so a
tablet prepared once (24 h of the campus patrol: about 15 s) answers any --at of that
day quickly; a key sealed with a passphrase or identity is never cached.

T is seconds since mission start, or an ISO-8601 time when a start time is known (from
the key, --start, or the start.json that `upload --start` writes). Output: JSON lines with
t_s, lat, lon, alt_m (altitude above home), on stdout or into -o FILE: a series is the
future path, so the file is written with mode 0600, like the key.""",
)
@click.argument("key_path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--at", "at", help="One time: seconds since start, or ISO-8601.")
@click.option("--from", "t_from", help="Series start (seconds or ISO-8601).")
@click.option("--to", "t_to", help="Series end (seconds or ISO-8601).")
@click.option("--step", "step_s", type=float, default=1.0, show_default=True, help="Series step, s.")
@click.option("--start", "start_utc", help="Mission start time (ISO-8601).")
@click.option("--start-file", type=click.Path(dir_okay=False, path_type=Path),
              help="start.json written by `upload --start`.")
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the JSON lines to this file (atomically, mode 0600), not stdout.")
@click.option("--keep-tables", is_flag=True,
              help="With a series: keep every lap it touches in the schedule cache (not only "
                   "the first 8), so later --at asks there answer without planning.")
@key_access_options
def command(key_path, at, t_from, t_to, step_s, start_utc, start_file, out, keep_tables, unlock):
    """Predict the vehicle's position from the mission key alone."""
    # No cyclic garbage collection until the answer is out: what this imports (numpy,
    # pyproj, shapely, the planner), plans and writes makes next to no cyclic garbage, and
    # the collector's full pass over the objects of those imports, which fell before the
    # answer, was 2 % of a first `replay --at`'s instructions (valgrind: BENCHMARKS.md,
    # endless section). Back on for the cache's writes.
    collecting = gc.isenabled()
    gc.disable()
    try:
        times, pos, keep = _answer(key_path, at, t_from, t_to, step_s, start_utc, start_file,
                                   keep_tables, unlock)
        _write(times, pos, out)
    finally:
        if collecting:
            gc.enable()
    if keep is not None:  # the answer is out: then the schedule cache
        sys.stdout.flush()
        keep()


def _answer(key_path, at, t_from, t_to, step_s, start_utc, start_file, keep_tables, unlock):
    """(the asked times, their positions, what to keep in the schedule cache once they are
    written: a function, or None)."""
    from ..errors import ProteanError
    from ..mission.start_time import read_start_file

    if start_file is not None:
        start_utc, _ = read_start_file(start_file)
    if (at is None) == (t_from is None and t_to is None):
        raise ProteanError("give --at T, or --from T0 --to T1 [--step S]")
    if at is None and (t_from is None or t_to is None):
        raise ProteanError("a series needs both --from and --to")
    if not (step_s > 0):
        raise ProteanError("--step must be positive")
    if keep_tables and at is not None:
        raise ProteanError("--keep-tables goes with a series (--from/--to), not --at")
    if keep_tables:
        from ..planning.cache_names import ENV_DIR, cache_dir

        if cache_dir() is None:
            raise ProteanError(f"--keep-tables: the schedule cache is off ({ENV_DIR}); "
                               "nothing would be kept")
    # The schedule cache's step tables first (planning.step_table): the answer with neither
    # numpy nor pyproj imported, nor the key module; None sends us the long way (below).
    from ..planning.step_table import KeyTables

    tables = KeyTables.open(key_path)
    if tables is not None:
        times = _times(at, t_from, t_to, step_s, start_utc or tables.start_utc)
        fast = tables.positions(times)
        if fast is not None:
            return times, fast, None

    # The long way imports numpy: one BLAS thread, unless the user says otherwise. Nothing
    # here multiplies matrices, and OpenBLAS starting a thread per core was 50 ms of CPU and
    # 0.15 s of wall of a first `replay --at` on a loaded 2-core machine (BENCHMARKS.md,
    # endless section). Must precede numpy's import: this is the first on this path.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    cached_key, replay, planned, times, pos = _long_way(
        key_path, unlock, at, t_from, t_to, step_s, start_utc, keep_tables)
    if cached_key is None:  # a sealed key: nothing kept
        return times, pos, None

    def keep():
        if planned is not None:  # the laps planned
            planned.store_planned()
        # the next ask of these times: from the step tables
        replay.keep_step_tables(cached_key, times, max_chunks=None if keep_tables else 8)

    return times, pos, keep


def _long_way(key_path, unlock, at, t_from, t_to, step_s, start_utc, keep_tables):
    """The answer from the key: (the key, None when it is sealed (nothing of it cached);
    the replay that answered; the one planned here, whose laps to store, or None; the
    times; the positions)."""
    from ..errors import ProteanError
    from ..planning.endless_laps import LapNotCached
    from ..planning.key import open_key
    from ..planning.timed_track import cached_replay

    kf = open_key(key_path, unlock)
    key = kf.key
    # The schedule cache next: the answer without importing the planner and the solver.
    # Not for an encrypted key: its owner keeps the key sealed at rest, and the cache would
    # be a plaintext copy of its future path.
    use_cache = not kf.sealed
    if keep_tables and not use_cache:
        raise ProteanError("--keep-tables: an encrypted key's replay is never cached (the cache "
                           "would hold its future path in plaintext)")
    from .options import late_lap_warnings

    # an endless lap that overruns its t_max: one warning line per lap (planning.lap_fit)
    notes = late_lap_warnings()
    replay = cached_replay(key, start_utc, notes) if use_cache else None
    planned = None

    def planned_replay():
        from ..planning.replay import Replay

        r = Replay.from_key(key, start_utc, cache=use_cache, fit_watch=notes)
        r.hold_cache_writes()  # written after the answer (store_planned)
        return r

    if replay is None:
        replay = planned = planned_replay()
    times = _times(at, t_from, t_to, step_s, start_utc or key.start_utc)
    import numpy as np

    try:
        pos = replay.positions(np.asarray(times))
    except LapNotCached:  # an endless patrol's lap not cached yet: plan it (and keep it)
        replay = planned = planned_replay()
        pos = replay.positions(np.asarray(times))
    return key if use_cache else None, replay, planned, times, pos


def _times(at, t_from, t_to, step_s: float, start_utc: str | None) -> list[float]:
    """The asked times, seconds since the mission's start (ISO-8601 from ``start_utc``)."""
    from ..errors import ProteanError

    def seconds(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            from ..mission.start_time import parse_utc

            if not start_utc:
                raise ProteanError(
                    "no mission start time: give --start (ISO-8601) or the start.json "
                    "written by `upload --start`, or use seconds since start") from None
            return (parse_utc(text, source="time") - parse_utc(start_utc)).total_seconds()

    if at is not None:
        return [seconds(at)]
    t0, t1 = seconds(t_from), seconds(t_to)
    if t1 < t0:
        raise ProteanError("--to is before --from")
    n = int((t1 - t0) // step_s) + 1
    if n > 10_000_000:
        raise ProteanError(f"{n} samples asked; use a larger --step")
    return [t0 + k * step_s for k in range(n)]


def _write(times, pos, out) -> None:
    """The positions as JSON lines, on stdout or into ``out`` (atomically, mode 0600)."""
    from ..planning.step_table import DECIMALS

    lines = (json.dumps({"t_s": round(t, 6), "lat": round(float(lat), DECIMALS),
                         "lon": round(float(lon), DECIMALS), "alt_m": round(float(alt), 3)}) + "\n"
             for t, (lat, lon, alt) in zip(times, pos))
    if out is None:
        sys.stdout.writelines(lines)  # click 8.5 deprecates get_text_stream
        return
    from ..fileio import write_atomic

    write_atomic(out, "".join(lines), secret=True)
    click.echo(f"wrote {out} ({len(times)} positions, mode 0600)", err=True)
