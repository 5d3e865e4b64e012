"""Benchmark: `protean-mav replay --at T` of an endless patrol key, cold (issue 17: any time
up to 24 h in < 0.5 s; a lap's schedule from the key and the lap number, not 24 h of laps).

Plans the bundled campus patrol with `plan --endless` (a fresh key), then for T = 1 min,
1 h and 23.9 h runs, ``RUNS`` times each, in a fresh interpreter:

- the command itself, ``python -m protean_mav replay KEY --at T``: wall time of the process
  (interpreter start, imports, the answer);
- the answer alone: in a fresh interpreter that has imported ``protean_mav.planning.replay``,
  the time from reading the key to the position (``Replay.from_key_file(...).position_at``):
  what "cold" costs beyond the imports, no lap planned before.

Prints a Markdown block for BENCHMARKS.md. Run: `python -m bench.bench_endless`.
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
TIMES_S = (("1 min", 60.0), ("1 h", 3600.0), ("23.9 h", 23.9 * 3600.0))

_ANSWER = """
import sys, time
from protean_mav.planning.replay import Replay
t0 = time.perf_counter()
pos = Replay.from_key_file(sys.argv[1]).position_at(float(sys.argv[2]))
print(time.perf_counter() - t0)
"""


def main() -> None:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "endless"
        subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(MISSION), "-o",
                        str(out), "--endless"], cwd=ROOT, env=env, check=True,
                       capture_output=True)
        key = out / "patrol.key"
        load0 = os.getloadavg()[0]
        for label, t_s in TIMES_S:
            walls, answers = [], []
            for _ in range(RUNS):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "protean_mav", "replay", str(key),
                                "--at", repr(t_s)], cwd=ROOT, env=env, check=True,
                               capture_output=True)
                walls.append(time.perf_counter() - t0)
                proc = subprocess.run([sys.executable, "-c", _ANSWER, str(key), repr(t_s)],
                                      cwd=ROOT, env=env, check=True, capture_output=True,
                                      text=True)
                answers.append(float(proc.stdout.strip()))
            rows.append((label, t_s, walls, answers))
        load1 = os.getloadavg()[0]
    print(f"### Endless patrol: `replay --at` cold ({date.today().isoformat()})\n")
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, `python -m bench.bench_endless`; campus patrol "
          f"(t_max 500 s per lap), {RUNS} fresh processes per time; load average "
          f"{load0:.1f} at the start, {load1:.1f} at the end.\n")
    print("| T | lap | answer alone, median (min-max) ms | whole command, median (min-max) s |")
    print("|---|---|---|---|")
    for label, t_s, walls, answers in rows:
        a = [1e3 * v for v in answers]
        print(f"| {label} ({t_s:g} s) | {int(t_s // 500)} | {statistics.median(a):.0f} "
              f"({min(a):.0f}-{max(a):.0f}) | {statistics.median(walls):.2f} "
              f"({min(walls):.2f}-{max(walls):.2f}) |")


if __name__ == "__main__":
    main()
