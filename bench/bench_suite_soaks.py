"""Soaks: the suite's long-running properties at the sizes their issues asked for.

The suite runs each of these smaller to stay inside its time budget; the sizes are read from
environment variables, so a soak is the very same test with a larger number:

    python -m bench.bench_suite_soaks bundled-keys --size 50     # key streams per mission (suite: 8)
    python -m bench.bench_suite_soaks sitl-fuzz --size 100000    # hostile datagrams (suite: 30,000)
    python -m bench.bench_suite_soaks lossy-uploads --size 20    # consecutive lossy uploads (suite: 10)
    python -m bench.bench_suite_soaks live-clock --size 60       # wall s at 1x/0.5x (suite: 20)

Prints each soak's result and wall time; exits non-zero if one failed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

# name -> (environment variable, size the issue asked for, test ids)
SOAKS = {
    "bundled-keys": ("PROTEAN_MAV_KEY_STREAMS", 50, [
        "tests/test_bundled.py::test_every_bundled_mission_plans_whatever_keys_are_drawn"]),
    "sitl-fuzz": ("PROTEAN_MAV_FUZZ_DATAGRAMS", 100_000, [
        "tests/test_sitl_fuzz.py::test_hostile_datagrams_do_not_stop_the_vehicle"]),
    "lossy-uploads": ("PROTEAN_MAV_LOSSY_RUNS", 20, [
        "tests/test_upload_sitl.py::test_consecutive_lossy_verified_uploads",
        "tests/test_upload_ftp.py::test_consecutive_lossy_ftp_uploads_bit_identical"]),
    # issue 24: watch and serve judged over 30 s of flight at 0.5x (60 s of wall time) and 1x
    "live-clock": ("PROTEAN_MAV_LIVE_CLOCK_WALL_S", 60, [
        "tests/test_live_clock.py::test_watch_and_serve_on_the_vehicle_clock[0.5]",
        "tests/test_live_clock.py::test_watch_and_serve_on_the_vehicle_clock[1.0]"]),
}


def run_soak(name: str, size: int | None = None) -> int:
    """Run one soak's tests with its size set; -> pytest's exit code."""
    var, default, tests = SOAKS[name]
    size = default if size is None else size
    root = Path(__file__).resolve().parent.parent
    env = dict(os.environ, MPLBACKEND="Agg", **{var: str(size)})
    t0 = time.perf_counter()
    rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider",
                          *tests], cwd=root, env=env)
    print(f"{name} at {var}={size}: {'passed' if rc == 0 else 'FAILED'} "
          f"in {time.perf_counter() - t0:.0f} s")
    return rc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("soak", nargs="*", help=f"which soaks: {', '.join(SOAKS)} (default: all)")
    ap.add_argument("--size", type=int, help="the soak's size (default: what its issue asked)")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.soak) - set(SOAKS))
    if unknown:
        ap.error(f"no soak named {', '.join(unknown)}; there are {', '.join(SOAKS)}")
    return max(run_soak(name, args.size) for name in args.soak or SOAKS)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
