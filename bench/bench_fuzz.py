"""Benchmark: the fuzz suite over the mission readers, long and with random seeds.

The same properties as tests/test_reader_fuzz.py (tests/reader_fuzz.py says what each
case must do: read, or fail in one sane line naming the file, no warning printed, nothing
left behind by the CLI, at most 10 s of CPU per case), each group in its own process with
the same address-space and CPU caps, ``--examples`` (default 20,000) per fuzz function
times the group's share: about 60,000 cases, against 1,047 in CI, and lists grown to 10^5
entries as well (``--huge``; CI grows them to 12,000). Prints a Markdown block
for BENCHMARKS.md: cases, wall time, the slowest case, the peak resident memory.

    python -m bench.bench_fuzz [--examples 20000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GROUPS = ("geojson", "ground-station", "gis", "cli")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=20_000)
    args = ap.parse_args(argv)
    load = os.getloadavg()[0]
    rows, failed = [], []
    for group in GROUPS:
        t0 = time.monotonic()
        proc = subprocess.run([sys.executable, str(ROOT / "tests" / "reader_fuzz.py"),
                               "--examples", str(args.examples), "--groups", group,
                               "--random", "--huge"], capture_output=True, text=True,
                              cwd=ROOT)
        wall = time.monotonic() - t0
        if proc.returncode:
            failed.append(group)
            print(proc.stderr[-8000:], file=sys.stderr)
            continue
        s = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append((group, s, wall))
    lines = [f"### Fuzz suite over the mission readers ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; `python -m bench.bench_fuzz --examples "
             f"{args.examples}` (random seeds, lists grown to 10^5); load average "
             f"{load:.1f} at the start, "
             f"{os.getloadavg()[0]:.1f} at the end.", "",
             "| readers | cases | wall s | slowest case, CPU s (bound) | peak RSS MiB "
             "(address-space cap) |", "|---|---|---|---|---|"]
    for group, s, wall in rows:
        cases = ", ".join(f"{k} {v:,}" for k, v in s["cases"].items())
        lines.append(f"| {group} | {s['total_cases']:,} ({cases}) | {wall:.0f} | "
                     f"{s['slowest_case_cpu_s']:.2f} ({s['case_cpu_bound_s']:g}) | "
                     f"{s['peak_rss_mib']:.0f} ({s['address_space_bound_mib']}) |")
    total = sum(s["total_cases"] for _, s, _ in rows)
    lines += ["", f"{total:,} cases, no failure" if not failed else
              f"FAILED: {', '.join(failed)} (the falsifying examples are on stderr)"]
    print("\n".join(lines))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
