"""Benchmark: time to compute and render each of the paper's figures (``protean-mav
figures``) and a ``protean-mav plot`` of the campus example, in-process.

Each figure is computed from scratch (plans, metrics, offline robot runs) and rendered to
PNG bytes in memory, ``--repeat`` times; best and median wall times are reported. There is
no speed target: the numbers say what `protean-mav figures` costs on this machine.

Run: ``python -m bench figures`` (= ``python bench/bench_figures.py``); prints a Markdown
block for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protean_mav.paper import figures as F  # noqa: E402


def timed(fn, repeat: int) -> tuple[float, float, int]:
    times, size = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        size = len(F.to_png(fn()))
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times), size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    rows = []
    total_best = 0.0
    for name, (fn, text) in F.FIGURES.items():
        best, med, size = timed(fn, args.repeat)
        total_best += best
        rows.append((name, text, best, med, size))
        print(f"{name}: best {best * 1000:.0f} ms", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        from protean_mav.mission.geojson import load_mission
        from protean_mav.planning.key import new_key, save_key
        from protean_mav.planning.key_binding import bind_key
        from protean_mav.planning.outputs import write_outputs
        from protean_mav.planning.plan_mission import plan_geo_mission

        key = new_key()
        planned = plan_geo_mission(load_mission(ROOT / "missions" / "campus_patrol.geojson"),
                                   source=key.entropy())
        key, _ = bind_key(key, planned)
        write_outputs(planned, tmp)
        save_key(key, Path(tmp) / "patrol.key")
        for label, src in (("plot plan folder (re-plan from key)", Path(tmp)),
                           ("plot path.geojson", Path(tmp) / "path.geojson")):
            best, med, size = timed(lambda s=src: F.plot_scene(F.load_scene(s)), args.repeat)
            rows.append(("plot", label, best, med, size))
    print(f"### Paper figures and plot (bench_figures, {date.today().isoformat()})\n")
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, `python -m bench figures` (repeat {args.repeat}); "
          f"load average {load:.1f} at the start (the machine is shared).\n")
    print("| figure | what | best ms | median ms | PNG kB |")
    print("|---|---|---|---|---|")
    for name, text, best, med, size in rows:
        print(f"| {name} | {text} | {best * 1000:.0f} | {med * 1000:.0f} | {size / 1000:.0f} |")
    print(f"\nAll ten figures: {total_best:.1f} s (sum of best times).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
