"""Benchmark: `protean-mav replay --at T` of an endless patrol key, cold (issue 17 / 23: any
time up to 24 h in < 0.5 s; a lap's schedule from the key and the lap number, or cached).

Plans the bundled campus patrol with `plan --endless` (a fresh key), then for T = 1 min,
1 h and 23.9 h runs, in fresh interpreters:

- the first ask of T's lap on this machine (``first``, RUNS times, each with its own empty
  cache folder but the last, which fills the run's): the schedule cache
  (protean_mav.planning.schedule_cache) does not hold the lap, so the command plans it from
  the key and the lap number, answers, then keeps it (its step tables are written after the
  answer: both the time to the answer on stdout and the time to exit are reported);
- ``RUNS`` asks after it (``cached``): the lap read from the cache, the planner and the
  solver not imported;
- ``RUNS`` asks with the cache off (``PROTEAN_MAV_CACHE_DIR=off``): every ask plans;
- the answer alone (cache off): in a fresh interpreter that has imported
  ``protean_mav.planning.replay``, the time from reading the key to the position
  (``Replay.from_key_file(...).position_at``): what "cold" costs beyond the imports.

Then the floor (``FLOOR``: the interpreter, click, numpy and pyproj, the long path's
imports, each in fresh interpreters) and one `python -X importtime` run of a cached ask and
of a first ask: their largest imports. With
``--baseline REV`` (e.g. ``main``) the first and cached asks of that revision too, unpacked
with ``git archive`` in the same run, each in its own cache folder (another source digest).
A cached ask of this tree reads the lap's step table (planning.step_table): pure Python.
The package is byte-compiled first, as `pip install` leaves it.
Prints a Markdown block for BENCHMARKS.md. Run: `python -m bench.bench_endless
[--baseline main]`.
"""

from __future__ import annotations

import argparse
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
TOP = 10

_ANSWER = """
import sys, time
from protean_mav.planning.replay import Replay
t0 = time.perf_counter()
pos = Replay.from_key_file(sys.argv[1]).position_at(float(sys.argv[2]))
print(time.perf_counter() - t0)
"""


def _replay(key: Path, t_s: float, env: dict, *extra: str,
            tree: Path = ROOT) -> tuple[float, float, str]:
    """(wall s to exit, CPU s, stderr) of one cold `replay --at` (of the package in
    ``tree``)."""
    wall, _, cpu, err = _replay_answer(key, t_s, env, *extra, tree=tree)
    return wall, cpu, err


def _replay_answer(key: Path, t_s: float, env: dict, *extra: str,
                   tree: Path = ROOT) -> tuple[float, float, float, str]:
    """(wall s to exit, wall s to the answer on stdout, CPU s, stderr) of one cold `replay
    --at`: the answer is out when its line is read (a first ask writes the lap's step
    tables after it, before exiting)."""
    t0 = time.perf_counter()
    if tree != ROOT:
        env = dict(env, PYTHONPATH=str(tree))
    with tempfile.TemporaryFile("w+") as err_file:  # stderr to a file: no pipe to deadlock on
        proc = subprocess.Popen([sys.executable, *extra, "-m", "protean_mav", "replay",
                                 str(key), "--at", repr(t_s)], cwd=tree, env=env,
                                stdout=subprocess.PIPE, stderr=err_file, text=True)
        assert proc.stdout is not None
        proc.stdout.readline()
        answer = time.perf_counter() - t0
        proc.stdout.read()
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.stdout.close()
        err_file.seek(0)
        err = err_file.read()
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"replay failed: {err[-500:]}")
    return wall, answer, usage.ru_utime + usage.ru_stime, err


#: What any first ask pays before our code runs (``floor``): the interpreter, click, numpy
#: and pyproj, and the imports of the long path (the planner, the key, the solver).
FLOOR = (("`python -c pass`", "pass"), ("`import click`", "import click"),
         ("`import numpy, pyproj`", "import numpy, pyproj"),
         ("the same, one BLAS thread", "import os; os.environ['OPENBLAS_NUM_THREADS'] = '1'; "
                                       "import numpy, pyproj"),
         ("the long path's imports (`protean_mav.cli.replay`, `planning.replay`)",
          "import os; os.environ['OPENBLAS_NUM_THREADS'] = '1'; "
          "import protean_mav.cli, protean_mav.cli.replay, protean_mav.planning.replay"))


def floor(env: dict) -> list[tuple[str, list[tuple[float, float]]]]:
    """(label, [(wall s, CPU s)] * RUNS) of each FLOOR probe, in fresh interpreters."""
    out = []
    for label, code in FLOOR:
        runs = []
        for _ in range(RUNS):
            t0 = time.perf_counter()
            proc = subprocess.Popen([sys.executable, "-c", code], cwd=ROOT, env=env)
            _, status, usage = os.wait4(proc.pid, 0)
            if os.waitstatus_to_exitcode(status) != 0:
                raise RuntimeError(f"{code!r} failed")
            runs.append((time.perf_counter() - t0, usage.ru_utime + usage.ru_stime))
        out.append((label, runs))
    return out


def _cumulative(importtime: str) -> dict[str, int]:
    """Module -> cumulative microseconds, from `python -X importtime`'s stderr."""
    cum: dict[str, int] = {}
    for line in importtime.splitlines():
        if line.startswith("import time:") and "|" in line:
            _, c, name = line[len("import time:"):].split("|")
            if c.strip().isdigit():
                cum[name.strip()] = int(c)
    return cum


def _top(cum: dict[str, int], n: int = TOP) -> list[tuple[int, str]]:
    return sorted(((v, m) for m, v in cum.items() if m.startswith(
        ("protean_mav", "numpy", "pyproj", "shapely", "click", "pymavlink", "matplotlib",
         "bokeh", "pyrage", "cryptography"))), reverse=True)[:n]


def _s(xs: list[float]) -> str:
    return f"{statistics.median(xs):.2f} ({min(xs):.2f}-{max(xs):.2f})"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="also time this git revision's first and cached asks")
    args = ap.parse_args(argv)
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "protean_mav")],
                   check=True, capture_output=True)
    rows = []
    base_rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = None
        if args.baseline:
            from bench.bench_field import unpack

            (Path(tmp) / "baseline").mkdir()
            base_tree = unpack(args.baseline, Path(tmp) / "baseline")
        cache = Path(tmp) / "cache"
        env = dict(os.environ, PROTEAN_MAV_CACHE_DIR=str(cache))
        off = dict(os.environ, PROTEAN_MAV_CACHE_DIR="off")
        out = Path(tmp) / "endless"
        subprocess.run([sys.executable, "-m", "protean_mav", "plan", str(MISSION), "-o",
                        str(out), "--endless"], cwd=ROOT, env=env, check=True,
                       capture_output=True)
        key = out / "patrol.key"
        load0 = os.getloadavg()
        for label, t_s in TIMES_S:
            first = [_replay_answer(key, t_s, dict(env, PROTEAN_MAV_CACHE_DIR=str(
                Path(tmp) / f"first-{label}-{k}"))) for k in range(RUNS - 1)]
            first.append(_replay_answer(key, t_s, env))  # the one that fills `cache`
            cached = [_replay(key, t_s, env) for _ in range(RUNS)]
            planned = [_replay(key, t_s, off) for _ in range(RUNS)]
            answers = []
            for _ in range(RUNS):
                proc = subprocess.run([sys.executable, "-c", _ANSWER, str(key), repr(t_s)],
                                      cwd=ROOT, env=off, check=True, capture_output=True,
                                      text=True)
                answers.append(float(proc.stdout.strip()))
            rows.append((label, t_s, first, cached, planned, answers))
            if base_tree is not None:
                benv = dict(env, PROTEAN_MAV_CACHE_DIR=str(Path(tmp) / "cache-baseline"))
                bfirst = [_replay(key, t_s, dict(benv, PROTEAN_MAV_CACHE_DIR=str(
                    Path(tmp) / f"bfirst-{label}-{k}")), tree=base_tree)
                    for k in range(RUNS - 1)]
                bfirst.append(_replay(key, t_s, benv, tree=base_tree))
                bcached = [_replay(key, t_s, benv, tree=base_tree) for _ in range(RUNS)]
                base_rows.append((label, t_s, bfirst, bcached))
        _, _, imp = _replay(key, TIMES_S[1][1], env, "-X", "importtime")
        _, _, first_imp = _replay(key, TIMES_S[1][1], dict(
            env, PROTEAN_MAV_CACHE_DIR=str(Path(tmp) / "first-importtime")), "-X", "importtime")
        floors = floor(env)
        load1 = os.getloadavg()
    cum = _cumulative(imp)
    top = _top(cum)
    print(f"### Endless patrol: `replay --at` cold ({date.today().isoformat()})\n")
    print(f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, `python -m bench.bench_endless`; campus patrol "
          f"(t_max 500 s per lap); load average {load0[0]:.1f} / {load0[1]:.1f} at the start, "
          f"{load1[0]:.1f} / {load1[1]:.1f} at the end.\n")
    print(f"| T | lap | first ask on the machine ({RUNS} runs, each its own empty cache): "
          "answer on stdout, median (min-max) s | to exit, median (min-max) s | CPU s, median "
          "| cached, median (min-max) s | CPU s, median | cache off, median (min-max) s | "
          "CPU s, median | answer alone (cache off), median ms |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, t_s, first, cached, planned, answers in rows:
        print(f"| {label} ({t_s:g} s) | {int(t_s // 500)} | {_s([a for _, a, _, _ in first])} "
              f"| {_s([w for w, _, _, _ in first])} | "
              f"{statistics.median(c for _, _, c, _ in first):.2f} | "
              f"{_s([w for w, _, _ in cached])} | {statistics.median(c for _, c, _ in cached):.2f} "
              f"| {_s([w for w, _, _ in planned])} | "
              f"{statistics.median(c for _, c, _ in planned):.2f} | "
              f"{1e3 * statistics.median(answers):.0f} |")
    print(f"\nThe floor: what a first ask pays before our code runs ({RUNS} fresh interpreters "
          "each, same run):\n")
    print("| probe | wall, median (min-max) s | CPU s, median (min) |\n|---|---|---|")
    for label, runs in floors:
        print(f"| {label} | {_s([w for w, _ in runs])} | "
              f"{statistics.median(c for _, c in runs):.2f} ({min(c for _, c in runs):.2f}) |")
    if base_rows:
        print(f"\nThe baseline `{args.baseline}` in the same run (its own cache folder):\n")
        print(f"| T | lap | first ask ({RUNS} runs), to exit, median (min-max) s | CPU s, median"
              " | cached, median (min-max) s | CPU s, median |")
        print("|---|---|---|---|---|---|")
        for label, t_s, first, cached in base_rows:
            print(f"| {label} ({t_s:g} s) | {int(t_s // 500)} | {_s([w for w, _, _ in first])} "
                  f"| {statistics.median(c for _, c, _ in first):.2f} | "
                  f"{_s([w for w, _, _ in cached])} | "
                  f"{statistics.median(c for _, c, _ in cached):.2f} |")
    print("\nImports of a cached ask (`python -X importtime`, cumulative, one run):\n")
    print("| module | ms |\n|---|---:|")
    for v, n in top:
        print(f"| {n} | {v / 1000:.1f} |")
    print("\nImports of a first ask (`python -X importtime`, cumulative, one run; the top "
          "level of the package's own and the largest third-party):\n")
    print("| module | ms |\n|---|---:|")
    for v, n in _top(_cumulative(first_imp), TOP + 6):
        print(f"| {n} | {v / 1000:.1f} |")
    shown = {n for _, n in top} | set(cum)
    print("\nNot imported by a cached ask: " + ", ".join(
        m for m in ("numpy", "pyproj", "shapely", "pymavlink", "matplotlib", "bokeh",
                    "protean_mav.planning.key", "protean_mav.planning.planner",
                    "protean_mav.sim.closed_form") if m not in shown) + ".")


if __name__ == "__main__":
    main()
