"""Benchmark: the planner against the number of route vertices (issue 22, finding 2).

A lawnmower route of N vertices, 3 m apart, rows of 10 km, half of it under a danger zone
(so the route is split at the zone's border, and the reference/crossing kind of every
point is decided), flown at 1 m/s with tau 1 s and alpha 0.5 m: about 2 path points per
vertex. Timed for N = 10^3, 10^4, 10^5:

* ``plan_local``, the pure core (split at the danger zone, kinds, AWG, assembly);
* the library path of `plan` up to the mission items: the GeoJSON read (limits raised),
  projected and planned (``load_mission`` + ``plan_geo_mission``, constant-speed timing).
  At 10^5 vertices the mission has more items than MAVLink's 65,535, which `plan` refuses
  in one line, so the files are not part of this benchmark.

``--against DIR`` times the same core in another version of the code (a tree made with
``git archive main | tar -x -C DIR``), each N in a child process stopped after
``--timeout`` seconds: the "before" figures. The near-linear claim is the log-log slope
between 10^4 and 10^5 vertices (1.0 is linear, 2.0 quadratic).

    python -m bench.bench_planner_vertices [--against /tmp/main-src] [--timeout 120]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SIZES = (1_000, 10_000, 100_000)
STEP_M = 3.0
ROW_M = 10_000.0


def route_xy(n: int):
    """N vertices of a lawnmower: rows of ROW_M along x, STEP_M apart, 50 m between rows."""
    import numpy as np

    per_row = int(ROW_M / STEP_M) + 1
    k = np.arange(n)
    row, col = k // per_row, k % per_row
    x = np.where(row % 2 == 0, col * STEP_M, ROW_M - col * STEP_M)
    return np.column_stack([x - ROW_M / 2, row * 50.0]).astype(float)


def danger(n: int):
    from shapely.geometry import box

    rows = n // (int(ROW_M / STEP_M) + 1) + 1
    return [box(-ROW_M / 2 - 10, -10, 0.0, rows * 50.0 + 10)]  # the west half


def _planner():
    try:
        from protean_mav.planning.planner import plan_local
    except ImportError:  # the layout before issue 18
        from protean_mav.planner import plan_local
    return plan_local


def time_core(n: int) -> dict:
    plan_local = _planner()
    pts = route_xy(n)
    t0 = time.perf_counter()
    plan = plan_local(pts, float(n) * STEP_M / 1.0, 0.4, 0.644, 0.5, laps=1, tau_s=1.0,
                      closed=False, danger=danger(n))
    dt = time.perf_counter() - t0
    return {"n": n, "seconds": dt, "points": int(len(plan.path))}


def time_library(n: int, work: Path) -> dict:
    try:
        from protean_mav.mission.frame import LocalFrame
        from protean_mav.mission.geojson import load_mission
        from protean_mav.planning.plan_mission import plan_geo_mission
    except ImportError:
        from protean_mav.frame import LocalFrame
        from protean_mav.geo import load_mission
        from protean_mav.pipeline import plan_geo_mission
    from protean_mav.mission.limits import Limits

    frame = LocalFrame(8.5456, 47.3977)
    pts = route_xy(n)
    lon, lat = frame.to_lonlat(pts[:, 0], pts[:, 1])
    (zone,) = danger(n)
    zlon, zlat = frame.to_lonlat(*map(list, zip(*zone.exterior.coords)))
    doc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {
            "role": "patrol", "name": f"lawnmower {n}", "speed_mps": 1.0, "alpha_m": 0.5,
            "laps": 1, "timing": "constant-speed", "frame_origin": [8.5456, 47.3977]},
         "geometry": {"type": "LineString",
                      "coordinates": [[float(a), float(b)] for a, b in zip(lon, lat)]}},
        {"type": "Feature", "properties": {"role": "danger", "name": "west half"},
         "geometry": {"type": "Polygon",
                      "coordinates": [[[float(a), float(b)] for a, b in zip(zlon, zlat)]]}}]}
    path = work / f"lawnmower_{n}.geojson"
    path.write_text(json.dumps(doc))
    limits = Limits(route_vertices=10 * n, path_points=100 * n)
    t0 = time.perf_counter()
    geo = load_mission(path, limits)
    t1 = time.perf_counter()
    planned = plan_geo_mission(geo, 0.4, 0.644, limits=limits)
    t2 = time.perf_counter()
    return {"n": n, "read_s": t1 - t0, "plan_s": t2 - t1, "seconds": t2 - t0,
            "points": int(len(planned.plan.path)), "file_mb": path.stat().st_size / 1e6}


def child(n: int) -> None:
    print(json.dumps(time_core(n)), flush=True)


def against(src: Path, n: int, timeout_s: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(src), PYTHONDONTWRITEBYTECODE="1")
    # this file by its path (the other tree has a bench package of its own), protean_mav
    # from PYTHONPATH: the other version's
    code = ("import importlib.util as u; "
            f"s = u.spec_from_file_location('bpv', {str(Path(__file__).resolve())!r}); "
            f"m = u.module_from_spec(s); s.loader.exec_module(m); m.child({n})")
    t0 = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, timeout=timeout_s, cwd=src)
    except subprocess.TimeoutExpired:
        return {"n": n, "seconds": None, "stopped_after_s": timeout_s}
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    got = json.loads(out.stdout.strip().splitlines()[-1])
    got["wall_s"] = time.perf_counter() - t0
    return got


def slope(rows: list[dict], key: str = "seconds") -> float | None:
    a = next((r for r in rows if r["n"] == 10_000), None)
    b = next((r for r in rows if r["n"] == 100_000), None)
    if not a or not b or not a.get(key) or not b.get(key):
        return None
    return math.log10(b[key] / a[key])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", type=Path, help="another version's source tree (before)")
    ap.add_argument("--timeout", type=float, default=120.0, help="per size, for --against")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    load = os.getloadavg()[0]
    core = [time_core(n) for n in SIZES]
    with tempfile.TemporaryDirectory() as tmp:
        lib = [time_library(n, Path(tmp)) for n in SIZES]
    before = [against(args.against, n, args.timeout) for n in SIZES] if args.against else []

    def fmt(v):
        return "-" if v is None else f"{v:.3f}"

    lines = [f"### Planner against route vertices ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; `python -m bench.bench_planner_vertices"
             + (f" --against {args.against}` (main, `git archive`)" if args.against else "`")
             + f"; load average {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end.",
             "", "| route vertices | path points | core s (this branch) | core s (before) | "
             "read + plan s (this branch) | GeoJSON MB |", "|---|---|---|---|---|---|"]
    for k, n in enumerate(SIZES):
        b = before[k] if before else None
        if b is None:
            bs = "-"
        elif b.get("seconds") is None:
            bs = f"> {b['stopped_after_s']:.0f} (stopped)"
        else:
            bs = fmt(b["seconds"])
        lines.append(f"| {n:,} | {core[k]['points']:,} | {fmt(core[k]['seconds'])} | {bs} | "
                     f"{fmt(lib[k]['seconds'])} ({fmt(lib[k]['read_s'])} read) | "
                     f"{lib[k]['file_mb']:.1f} |")
    s_core, s_lib = slope(core), slope(lib)
    s_before = slope(before) if before else None
    lines += ["", f"Log-log slope from 10^4 to 10^5 vertices: core {fmt(s_core)}, read + plan "
              f"{fmt(s_lib)}" + (f", before {fmt(s_before)}" if s_before else "") + "."]
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
