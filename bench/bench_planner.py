"""Benchmark: core planning throughput and the cold-start wall time of `protean-mav plan`.

Targets (issue 2): >= 1,000,000 AWG points/s in the core on a 100,000-point plan, and
under 1 s for the whole `protean-mav plan` command on the realistic example, cold start
(a fresh interpreter each run). Run: `python bench/bench_planner.py` (prints a Markdown
block for BENCHMARKS.md).
"""

from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protean_mav.planning.planner import plan_local  # noqa: E402

OCTAGON = np.array([(5, 0), (0, 5), (0, 10), (5, 15), (10, 15), (15, 10), (15, 5), (10, 0), (5, 0)],
                   dtype=float)
SQUARE_5KM = np.array([(0, 0), (0, 5000), (5000, 5000), (5000, 0), (0, 0)], dtype=float)


def core(points_xy, tmax_s, laps, repeats=7):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan = plan_local(points_xy, tmax_s, 0.4, 0.644, 1.7, laps=laps)
        times.append(time.perf_counter() - t0)
    n_awg = int(plan.is_awg.sum())
    best = min(times)
    return len(plan.path), n_awg, best, statistics.median(times)


def cli_cold(mission: Path, repeats=5):
    exe = Path(sys.executable).with_name("protean-mav")
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        key = Path(tmp) / "k.key"
        for k in range(repeats):
            out = Path(tmp) / f"o{k}"
            t0 = time.perf_counter()
            subprocess.run([str(exe), "plan", str(mission), "-o", str(out), "--key", str(key)],
                           check=True, stdout=subprocess.DEVNULL)
            times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), max(times)


def main() -> int:
    lines = [f"### Planner core and `plan` command ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
             f"{platform.system()} {platform.release()}", ""]
    lines.append("| case | points | AWG points | best s | median s | AWG points/s (best) |")
    lines.append("|---|---:|---:|---:|---:|---:|")
    for name, pts, tmax, laps in [("case-1 octagon, 900 laps (short legs)", OCTAGON, 120.0, 900),
                                  ("5 km square, 1 lap (long legs)", SQUARE_5KM, 20000 / 0.2, 1)]:
        K, n_awg, best, med = core(pts, tmax, laps)
        lines.append(f"| {name} | {K:,} | {n_awg:,} | {best:.4f} | {med:.4f} | {n_awg / best:,.0f} |")
    mission = ROOT / "missions" / "campus_patrol.geojson"
    if mission.exists():
        best, med, worst = cli_cold(mission)
        lines += ["", f"`protean-mav plan missions/campus_patrol.geojson` cold start, 5 runs: "
                  f"best {best:.3f} s, median {med:.3f} s, worst {worst:.3f} s"]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
