"""Benchmark: GeoJSON mission loading/projection and the mission-file writers and readers.

What it measures (best and median of several runs, one process):
  * load_mission + localize of the bundled campus example;
  * build_mission_items, plan_json, waypoints_text, path_geojson for K planned waypoints
    (K = 1,000 and 60,000 - near the 65,535 items MAVLink can address), and read_plan / read_waypoints back.
Run: `python bench/bench_geo_formats.py` (prints a Markdown block for BENCHMARKS.md).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protean_mav.formats.geojson_out import path_geojson  # noqa: E402
from protean_mav.formats.qgc_plan import plan_json, read_plan  # noqa: E402
from protean_mav.formats.wpl import read_waypoints, waypoints_text  # noqa: E402
from protean_mav.mission.geojson import load_mission, localize  # noqa: E402
from protean_mav.mission.item_builder import build_fence_items, build_mission_items  # noqa: E402

HOME = (8.545594, 47.397742, 0.0)


def timed(fn, repeats):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), result


def row(label, best, median, n=None):
    rate = f"{n / best:,.0f} items/s" if n else ""
    return f"| {label} | {best * 1e3:.1f} | {median * 1e3:.1f} | {rate} |"


def sized(k, rng, fence, lines) -> None:
    reps = 7 if k <= 1000 else 3
    wps = np.column_stack([HOME[0] + rng.uniform(-0.003, 0.003, k),
                           HOME[1] + rng.uniform(-0.003, 0.003, k)])
    b, m, items = timed(lambda: build_mission_items(
        wps, altitude_m=0.0, vehicle="rover", speed_mps=1.13, acceptance_radius_m=0.8,
        home_lonlat=HOME[:2]), reps)
    lines.append(row(f"build_mission_items, K={k:,}", b, m, k))
    b, m, plan = timed(lambda: plan_json(items, fence, HOME, "rover"), reps)
    lines.append(row(f"plan_json, K={k:,} ({len(plan) / 1e6:.1f} MB)", b, m, k))
    b, m, wpl = timed(lambda: waypoints_text(items, HOME), reps)
    lines.append(row(f"waypoints_text, K={k:,} ({len(wpl) / 1e6:.1f} MB)", b, m, k))
    t = np.arange(k, dtype=float)
    awg = np.ones(k, dtype=bool)
    laps = np.ones(k, dtype=int)
    b, m, gj = timed(lambda: path_geojson(
        reference_lonlat=wps[:10], waypoints_lonlat=wps, t_s=t, is_awg=awg,
        lap=laps, speed_mps=1.13, alpha_m=3.0), reps)
    lines.append(row(f"path_geojson, K={k:,} ({len(gj) / 1e6:.1f} MB)", b, m, k))
    b, m, _ = timed(lambda: read_plan(plan), reps)
    lines.append(row(f"read_plan, K={k:,}", b, m, k))
    b, m, _ = timed(lambda: read_waypoints(wpl), reps)
    lines.append(row(f"read_waypoints, K={k:,}", b, m, k))


def main() -> int:
    lines = [f"### GeoJSON input and mission files ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, `python bench/bench_geo_formats.py`; load average "
             f"{os.getloadavg()[0]:.1f} at the start (the machine is shared).", "",
             "| step | best ms | median ms | rate |", "|---|---|---|---|"]
    campus = ROOT / "missions" / "campus_patrol.geojson"
    load_mission(campus)  # warm imports (shapely, pyproj) once; a cold CLI pays them too
    b, m, geo = timed(lambda: load_mission(campus), 20)
    lines.append(row("load_mission(campus_patrol.geojson)", b, m))
    b, m, _ = timed(lambda: localize(geo), 20)
    lines.append(row("localize(campus)", b, m))

    rng = np.random.default_rng(0)
    fence = build_fence_items([(8.54, 47.39), (8.55, 47.39), (8.55, 47.40), (8.54, 47.40)],
                              [[(8.545, 47.395), (8.546, 47.395), (8.546, 47.396)]])
    for k in (1_000, 60_000):  # 60,000: near the 65,535-item MAVLink limit
        sized(k, rng, fence, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
