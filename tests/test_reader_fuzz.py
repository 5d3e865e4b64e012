"""The hypothesis fuzz suite over the mission readers (tests/reader_fuzz.py says what is
fuzzed and what every case must do), run here with a fixed seed: 2,100 cases in four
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

EXAMPLES = 700  # per fuzz function, times its group's share (reader_fuzz.GROUPS)
#: group -> the cases it must have run (its functions' counts at EXAMPLES). 2,100 in all
#: (issue 22 asks for thousands in CI). One group at a time on this 2-core machine at load
#: ~3 (2026-12-17, after local frames stopped searching PROJ's database per frame): geojson
#: 630 in 13.1 s (7.1 s CPU), ground-station 1,050 in 37.3 s (21.6 s CPU), gis 210 in 14.3 s
#: (8.3 s CPU), cli 210 in 11.2 s (6.6 s CPU): 44 s of CPU in all, against 34 s for the
#: 1,047 cases of 350 examples before (most of a group's time is its start-up).
CASES = {"geojson": 630, "ground-station": 1050, "gis": 210, "cli": 210}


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
