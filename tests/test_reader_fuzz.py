"""The hypothesis fuzz suite over the mission readers (tests/reader_fuzz.py says what is
fuzzed and what every case must do), run here with a fixed seed: 1,500 cases in four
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

EXAMPLES = 500  # per fuzz function, times its group's share (reader_fuzz.GROUPS)
#: group -> the cases it must have run (its functions' counts at EXAMPLES). 1,500 in all:
#: 3,000 took 112 s with -n 2 on this 2-core machine at load 3 (ground-station 58 s,
#: geojson 44 s, gis 35 s, cli 32 s), over the CI budget's ~60 s for this suite.
CASES = {"geojson": 450, "ground-station": 750, "gis": 150, "cli": 150}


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
