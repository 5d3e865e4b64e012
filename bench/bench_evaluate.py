"""Benchmark: cost of the offline flights behind ``protean-mav simulate`` and ``evaluate``.

Each method (none, awg, fto, hybrid) flies scene_large (one lap, 1 m/s, TangentBug with a
0.5 m sensor, 0.05 s steps) ``--repeat`` times in-process; then ``evaluate(quick=True)``
and the full ``evaluate()`` run once. There is no speed target: the test suite runs
``evaluate --quick`` and the full run's output is committed (docs/results.md), so these
numbers say what both cost on this machine.

Run: ``python -m bench evaluate``; prints a Markdown block for BENCHMARKS.md.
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

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protean_mav.paper.evaluate import METHODS, evaluate, fly, load_planned  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-full", action="store_true", help="skip the full evaluate run")
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    planned = load_planned(ROOT / "missions" / "scene_large.geojson")
    rows = []
    for method in METHODS:
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            f = fly(planned, method)
            times.append(time.perf_counter() - t0)
        steps = f.run.info["steps"]
        rows.append((method, f.run.t_s[-1], steps, min(times), statistics.median(times)))
        print(f"{method}: best {min(times):.2f} s", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    evaluate(quick=True)
    quick_s = time.perf_counter() - t0
    full_s = None
    if not args.no_full:
        t0 = time.perf_counter()
        evaluate(quick=False)
        full_s = time.perf_counter() - t0
    print(f"### Offline flights: simulate and evaluate (bench_evaluate, {date.today()})\n")
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, `python -m bench evaluate` (repeat {args.repeat}); "
          f"load average {load:.1f} at the start (the machine is shared).\n")
    print("| scene_large, one lap | simulated s | physics steps | best s | median s "
          "| steps per wall s |")
    print("|---|---|---|---|---|---|")
    for method, sim_s, steps, best, med in rows:
        print(f"| {method} | {sim_s:.1f} | {steps} | {best:.2f} | {med:.2f} | "
              f"{steps / best:,.0f} |")
    print(f"\n`evaluate(quick=True)`: {quick_s:.1f} s."
          + (f" Full `evaluate()` (docs/results.md): {full_s:.1f} s." if full_s else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
