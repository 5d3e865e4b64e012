"""Benchmark: simulated time per wall second of the paper's robot -- TangentBug with the
0.5 m range sensor on -- in a scene of 20 obstacles (target >= 50x real time).

The scene: the seed paper's Sec. 5.2 square patrol (12 x 12 m, P1(1, 1) .. P4(11, 1)),
its AWG plan (alpha = 1.3, t_max = 100 s per lap, 3 laps, 300+ waypoints) flown by the
point robot at 1 m/s with a 50 ms physics step, among 20 unknown convex obstacles placed
by a fixed-seed generator around the route (so the sensor sees something much of the time),
the additional waypoints inside them dropped by the 2x-time rule. Also the sensor alone
(scans per second next to obstacles) and the FTO baseline on the same scene.

Run: ``python -m bench tangentbug`` (= ``python bench/bench_tangentbug.py``); prints a
Markdown block for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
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

from protean_mav.planning.planner import plan_local  # noqa: E402
from protean_mav.sim.fto import FtoNavigator  # noqa: E402
from protean_mav.sim.offline import run_offline  # noqa: E402
from protean_mav.sim.sensor import RangeSensor  # noqa: E402
from protean_mav.sim.tangentbug import TangentBug  # noqa: E402
from protean_mav.sim.world import World  # noqa: E402

ROUTE = np.array([(1.0, 1.0), (1.0, 11.0), (11.0, 11.0), (11.0, 1.0), (1.0, 1.0)])


def twenty_obstacles(seed: int = 20) -> World:
    """20 convex obstacles (0.3-1.6 m across) near the route, clear of its corners and of
    each other (so every reference waypoint stays reachable)."""
    from shapely.geometry import LineString, MultiPoint, Point

    rng = np.random.default_rng(seed)
    route = LineString(ROUTE)
    polys = []
    while len(polys) < 20:
        s = rng.uniform(0, route.length)
        c = np.array(route.interpolate(s).coords[0]) + rng.normal(0, 0.6, 2)
        size = rng.uniform(0.15, 0.8)
        hull = MultiPoint(c + size * rng.uniform(-1, 1, (6, 2))).convex_hull
        if hull.geom_type != "Polygon" or hull.area < 0.02:
            continue
        if min(hull.distance(Point(p)) for p in ROUTE) < 0.5:
            continue
        if any(hull.distance(q) < 0.5 for q in polys):
            continue
        polys.append(hull)
    return World.from_polygons(polys, known=False, prefix="bench")


def run_once(world, plan, n_rays, dt_s, fto=False):
    def make(w):
        bug = TangentBug(RangeSensor(w, radius_m=0.5, n_rays=n_rays))
        return FtoNavigator(bug) if fto else bug

    t0 = time.perf_counter()
    run = run_offline(plan.path, world, make, speed_mps=1.0, dt_s=dt_s, is_awg=plan.is_awg)
    wall = time.perf_counter() - t0
    assert run.reference_reached_in_order, "benchmark run failed its mission"
    assert not world.check_track(run.xy), "benchmark run entered an obstacle"
    return run, wall


def sensor_rate(world, n_rays, n=3000):
    sensor = RangeSensor(world, n_rays=n_rays)
    rng = np.random.default_rng(1)
    pts = []
    while len(pts) < n:  # positions 0.1-0.5 m from some obstacle: the sensor sees it
        p = rng.uniform(-0.5, 12.5, 2)
        c = world.clearance(p)[0]
        if 0.1 < c < 0.5:
            pts.append(p)
    t0 = time.perf_counter()
    for p in pts:
        s = sensor.scan(p)
        s.segments  # noqa: B018 - the boundary pieces are part of what TangentBug uses
    return n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="example: python bench/bench_tangentbug.py --repeat 3")
    ap.add_argument("--repeat", type=int, default=3, help="runs per configuration (default 3)")
    ap.add_argument("--laps", type=int, default=3, help="patrol laps per run (default 3)")
    args = ap.parse_args(argv)

    world = twenty_obstacles()
    plan = plan_local(ROUTE, 100.0, 0.4, 0.644, 1.3, laps=args.laps)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = [f"### TangentBug + range sensor, 20 obstacles ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, `python -m bench tangentbug`; load average "
             f"{load:.1f} at the start (the machine is shared).", "",
             f"Scene: Sec. 5.2 square, AWG plan alpha 1.3, {args.laps} laps "
             f"({len(plan.path)} waypoints, {int(plan.is_awg.sum())} additional), 20 unknown "
             "convex obstacles near the route, point robot 1 m/s, sensor radius 0.5 m.", "",
             "| navigator | rays | dt | sim s | steps | steps seeing an obstacle | wall s (median) "
             "| sim s per wall s (best / median) | target |",
             "|---|---|---|---|---|---|---|---|---|"]
    for fto, n_rays, dt in ((False, 180, 0.05), (False, 360, 0.05), (False, 180, 0.02),
                            (True, 180, 0.05)):
        walls, sims = [], []
        for _ in range(args.repeat):
            run, wall = run_once(world, plan, n_rays, dt, fto)
            walls.append(wall)
            sims.append(float(run.t_s[-1]))
        rates = [s / w for s, w in zip(sims, walls)]
        name = "FTO + TangentBug" if fto else "TangentBug"
        ok = "met" if statistics.median(rates) >= 50 else "MISSED"
        seeing = float((world.clearance(run.xy) < 0.5).mean())
        lines.append(
            f"| {name} | {n_rays} | {dt:g} s | {sims[0]:.1f} | {run.info['steps']} | "
            f"{100 * seeing:.0f} % | "
            f"{statistics.median(walls):.2f} | {max(rates):.0f}x / {statistics.median(rates):.0f}x"
            f" | >= 50x - {ok} |")
        print(lines[-1], file=sys.stderr, flush=True)
    lines += ["", "| sensor alone, next to an obstacle | scans/s |", "|---|---|"]
    for n_rays in (72, 180, 360):
        lines.append(f"| {n_rays} rays, with boundary pieces | {sensor_rate(world, n_rays):,.0f} |")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
