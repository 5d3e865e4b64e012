"""Soak: every bundled mission plans whatever keys are drawn, over many key streams.

The suite runs tests/test_bundled.py's property with 8 key streams per mission (the same
streams on every run, Hypothesis seed 2018); this runs it with ``--streams N`` (default 50,
what the suite ran before its time budget) and prints the wall time.

    python -m bench.bench_bundled_keys --streams 200
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--streams", type=int, default=50, help="key streams per mission")
    args = ap.parse_args(argv)
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, PROTEAN_MAV_KEY_STREAMS=str(args.streams), MPLBACKEND="Agg")
    t0 = time.perf_counter()
    rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "tests/test_bundled.py::test_every_bundled_mission_plans_whatever_keys_are_drawn"],
                         cwd=root, env=env)
    print(f"bundled missions x {args.streams} key streams: "
          f"{'passed' if rc == 0 else 'FAILED'} in {time.perf_counter() - t0:.0f} s")
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
