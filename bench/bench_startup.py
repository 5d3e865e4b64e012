"""Benchmark: where `protean-mav plan` spends its start-up, by `python -X importtime`.

The library imports at module top (only protean_mav/cli/ imports lazily, for start-up
time), so every module `plan` reaches is loaded before it plans. Budget: the whole command
under 1 s, cold (issue 2). Runs `python -X importtime -m protean_mav plan` on the bundled
campus patrol `RUNS` times in fresh interpreters, and prints a Markdown block for
BENCHMARKS.md: wall time, total import time, and the largest cumulative imports.
Run: `python -m bench.bench_startup`.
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

ROOT = Path(__file__).resolve().parent.parent
MISSION = ROOT / "missions" / "campus_patrol.geojson"
RUNS = 5
TOP = 8


def one_run(outdir: Path) -> tuple[float, dict[str, int]]:
    """(wall seconds, {module: cumulative import microseconds}) of one cold `plan`."""
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "protean_mav", "plan",
                           str(MISSION), "-o", str(outdir)], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    cumulative: dict[str, int] = {}
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "|" not in line:
            continue
        _, cum, raw = line[len("import time:"):].split("|")
        cum = cum.strip()
        if cum.isdigit():  # keep the nesting: one space after "|", two more per level
            cumulative[raw[1:].rstrip()] = int(cum)  # a module appears once
    return wall, cumulative


def main() -> None:
    walls, imports = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(RUNS):
            wall, cum = one_run(Path(tmp) / f"o{k}")
            walls.append(wall)
            imports.append(cum)
    # total import time: the top-level (unindented) entries of each run
    totals = [sum(v for n, v in cum.items() if not n.startswith(" ")) / 1e6 for cum in imports]
    last = imports[-1]
    top = sorted(((v, n.strip()) for n, v in last.items() if n.strip().startswith(
        ("protean_mav", "numpy", "pyproj", "shapely", "click", "pymavlink", "matplotlib",
         "mavsdk"))), reverse=True)[:TOP]
    print(f"### `plan` start-up by `python -X importtime` ({date.today().isoformat()})\n")
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, {platform.system()} {platform.release()}\n")
    print(f"`protean-mav plan missions/campus_patrol.geojson`, {RUNS} cold runs: wall best "
          f"{min(walls):.3f} s, median {statistics.median(walls):.3f} s, worst "
          f"{max(walls):.3f} s; imports best {min(totals):.3f} s, median "
          f"{statistics.median(totals):.3f} s.\n")
    print("| module (cumulative, last run) | ms |\n|---|---:|")
    for v, n in top:
        print(f"| {n} | {v / 1000:.1f} |")
    print("\nmatplotlib and mavsdk are not imported by `plan` (only `figures`/`plot` and "
          f"`upload --backend mavsdk` load them): "
          f"{'confirmed' if not any(n.strip() in ('matplotlib', 'mavsdk') for n in last) else 'NOT so'}"
          " in this run.")


if __name__ == "__main__":
    main()
