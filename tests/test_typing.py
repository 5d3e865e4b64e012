"""mypy passes on the package with the configuration in pyproject.toml (what `make lint`
runs): the seams - navigators, the offline flight loop - are fully annotated."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow  # ~35 s of one core from a clean cache: started first (tests/conftest.py)
def test_mypy_passes(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mypy", "--cache-dir", str(tmp_path / "c")],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-2000:]
    assert "Success" in proc.stdout
