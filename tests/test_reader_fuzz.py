"""The hypothesis fuzz suite over the mission readers (tests/reader_fuzz.py says what is
fuzzed and what every case must do), run here with a fixed seed: 1,047 cases in four
processes, each capped at 1.5 GiB of address space and its CPU time, every case at
10 s of CPU. bench/bench_fuzz.py runs the same with random seeds and many more cases.

A failing case prints hypothesis's falsifying example (and its reproduction blob) on the
subprocess's stderr, shown by the assertion.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from cli_helpers import ROOT

EXAMPLES = 350  # per fuzz function, times its group's share (reader_fuzz.GROUPS)
#: group -> the cases it must have run (its functions' counts at EXAMPLES). 1,047 in all:
#: with -n 2 on this 2-core machine, 3,000 took 112 s at load 3, 1,500 took 65 s at load 2
#: (ground-station 37 s, cli 23 s, geojson 20 s, gis 16 s): over the ~60 s this suite may
#: take of the CI budget. These 1,047, one group at a time at load 0.8: geojson 9.5 s,
#: ground-station 15.1 s, gis 9.8 s, cli 5.4 s (40 s in all, about 20-25 s with -n 2).
CASES = {"geojson": 315, "ground-station": 524, "gis": 104, "cli": 104}


@pytest.mark.parametrize("group", list(CASES))
def test_readers_survive_the_fuzz_suite(group):
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "reader_fuzz.py"), "--examples",
         str(EXAMPLES), "--groups", group],
        capture_output=True, text=True, timeout=1200, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-6000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["total_cases"] >= CASES[group], summary
    assert summary["slowest_case_cpu_s"] <= summary["case_cpu_bound_s"], summary
    assert summary["peak_rss_mib"] < summary["address_space_bound_mib"], summary
