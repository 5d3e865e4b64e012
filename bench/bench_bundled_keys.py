"""Soak: every bundled mission plans whatever keys are drawn, over many key streams.

The suite runs tests/test_bundled.py's property with 8 key streams per mission (the same
streams on every run, Hypothesis seed 2018); this runs it with ``--streams N`` (default 50,
what the suite ran before its time budget). The same as
``python -m bench.bench_suite_soaks bundled-keys --size N``.

    python -m bench.bench_bundled_keys --streams 200
"""

from __future__ import annotations

import argparse
import sys

from bench.bench_suite_soaks import run_soak


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--streams", type=int, default=50, help="key streams per mission")
    return run_soak("bundled-keys", ap.parse_args(argv).streams)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
