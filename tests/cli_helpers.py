"""Run the protean-mav CLI as a new user would: a real subprocess, real files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"


def run_cli(*args, cwd=None, check=False, timeout=120) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "protean_mav", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"protean-mav {' '.join(map(str, args))} failed:\n{proc.stderr}")
    return proc


def run_cli_here(*args, check=False, env=None) -> subprocess.CompletedProcess:
    """``run_cli`` without a new process: protean-mav's ``main(argv)`` in this one, its
    output captured (click's CliRunner isolation: sys.stdout/stderr, bytes and text). For
    checks of what a command says and writes (help texts, one-line errors), not of the
    process (exit by signal, start-up imports, file modes under another umask): those
    keep ``run_cli``. Saves the ~0.4 s start-up of a Python process (1 s under load).
    ``env``: variables set for the call (None as a value: unset)."""
    from click.testing import CliRunner

    from protean_mav.cli import main

    argv = [str(a) for a in args]
    with CliRunner().isolation(env={"MPLBACKEND": "Agg", **(env or {})}) as (out, err, _):
        try:
            rc = main(argv)
        except SystemExit as exc:  # a command that exits by itself
            rc = exc.code if isinstance(exc.code, int) else 1
        sys.stdout.flush()  # what a command wrote with sys.stdout.write and never flushed
        sys.stderr.flush()  # (replay's lines): the buffers hold it, not yet ``out``/``err``
        stdout, stderr = out.getvalue().decode(), err.getvalue().decode()
    proc = subprocess.CompletedProcess(["protean-mav", *argv], rc, stdout, stderr)
    if check and rc != 0:
        raise AssertionError(f"protean-mav {' '.join(argv)} failed:\n{stderr}")
    return proc


def plan_json(mission, outdir, *extra) -> dict:
    proc = run_cli("plan", mission, "-o", outdir, "--json", *extra, check=True)
    return json.loads(proc.stdout)


def snapshot(folder: Path) -> dict:
    """Every file under folder with its bytes and mode, to prove nothing changed."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mode)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def paper_key(folder: Path, start: str | None = None) -> Path:
    """A key with the paper's case-study cat-map state (x0, y0) = (0.4, 0.644)."""
    key = Path(folder) / "paper.key"
    args = ["keygen", key, "--state", "0.4,0.644"]
    if start:
        args += ["--start", start]
    run_cli(*args, check=True)
    return key
