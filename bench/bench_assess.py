"""Benchmark: `protean-mav assess` on the campus patrol, and its scaling with workers.

Target (issue 8): a 10,000-shot assessment of the campus patrol (all predictors, one T_f)
in under 10 s on the 2-core machine. Measured as a new user runs it: the whole command, cold
start (a fresh interpreter), 10,000 shots at *every* path (reference, AWG with each source,
FTO, hybrid, random walk; planned and flown: 9 targets, 90,000 shots in all), T_f = 1 s.
Then the same with 1 and 2 local workers, and on a local Dask cluster of 2 single-thread
worker processes. Every run's JSON must be identical (same seed). Also the planner core with
each entropy source on a 250,000-point plan (the keyed source's cost). Run:
`python -m bench.bench_assess` (prints a Markdown block for BENCHMARKS.md).
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CAMPUS = ROOT / "missions" / "campus_patrol.geojson"
ARGS = ["--shots", "10000", "--flight-time", "1", "--seed", "0", "--json", "-q"]


def run(extra: list[str], repeats: int) -> tuple[float, float, bytes]:
    exe = Path(sys.executable).with_name("protean-mav")
    times, out = [], b""
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.run([str(exe), "assess", str(CAMPUS), *ARGS, *extra], check=True,
                              capture_output=True)
        times.append(time.perf_counter() - t0)
        out = proc.stdout
    return min(times), statistics.median(times), out


def core_sources(repeats: int = 5) -> list[tuple[str, int, float]]:
    """(source, AWG points, best s) of plan_local on a 5 km square, 5 laps."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from protean_mav.chaos import CatMapSource, KeyedSource
    from protean_mav.planning.planner import plan_local

    square = np.array([(0, 0), (0, 5000), (5000, 5000), (5000, 0), (0, 0)], dtype=float)
    out = []
    for src in (CatMapSource(0.4, 0.644), KeyedSource(bytes(range(32)))):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            plan = plan_local(square, 20000 / 0.4, 0.4, 0.644, 1.7, laps=5, source=src)
            times.append(time.perf_counter() - t0)
        out.append((src.name, int(plan.is_awg.sum()), min(times)))
    return out


def main() -> int:
    repeats = int(os.environ.get("BENCH_REPEATS", "3"))
    rows, outputs = [], {}
    for label, extra in (("local pool, 1 worker", ["--workers", "1"]),
                         ("local pool, 2 workers", ["--workers", "2"])):
        best, med, out = run(extra, repeats)
        rows.append((label, best, med))
        outputs[label] = out
        print(f"{label}: best {best:.2f} s", file=sys.stderr, flush=True)
    try:
        from distributed import LocalCluster
    except ImportError:
        LocalCluster = None
    if LocalCluster is not None:
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster:
            label = "Dask LocalCluster, 2 worker processes"
            best, med, out = run(["--scheduler", cluster.scheduler_address], repeats)
            rows.append((label, best, med))
            outputs[label] = out
            print(f"{label}: best {best:.2f} s", file=sys.stderr, flush=True)
    same = len({o for o in outputs.values()}) == 1
    load = os.getloadavg()[0]
    lines = [f"### `assess` on the campus patrol ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, load average {load:.1f} at the end (the machine "
             "is shared). Whole command, cold start, best and median of "
             f"{repeats}: `protean-mav assess missions/campus_patrol.geojson {' '.join(ARGS)}` "
             "- 10,000 shots at each of the 9 targets (90,000 shots, 5 predictors, T_f = 1 s), "
             "planning and flying included. Target: under 10 s.", "",
             "| executor | best (s) | median (s) |", "|---|---:|---:|"]
    lines += [f"| {label} | {best:.2f} | {med:.2f} |" for label, best, med in rows]
    lines += ["", f"Identical JSON from every executor: {'yes' if same else 'NO'}.", "",
              "Planner core by entropy source (`plan_local`, 5 km square, 5 laps, best of 5):",
              "", "| source | AWG points | best s | AWG points/s |", "|---|---:|---:|---:|"]
    lines += [f"| {name} | {n:,} | {best:.3f} | {n / best:,.0f} |"
              for name, n, best in core_sources()]
    lines.append("")
    print("\n".join(lines))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
