"""Mission upload + verify over a slow radio: MAVLink FTP against the mission protocol.

For each size (default 300 and 1,000 items, home included as item 0 on top), one
``protean-sitl --latency-ms 50 --baud 57600`` serves both paths; the same plan is
uploaded with ``protean-mav upload --verify --via ftp`` and ``--via mission``, side by
side (alternating, ``--repeat`` times each), and the whole command is timed as a user
waits for it (connect, path choice, upload, read-back, compare). Target: FTP <= 0.3x.

Usage: ``python -m bench.bench_ftp [--sizes 300,1000] [--repeat 1] [--write]``
(``--write`` replaces this benchmark's section of BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import statistics
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

os.environ["MAVLINK20"] = "1"
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from upload_helpers import Sitl, sample_items  # noqa: E402

from bench import cpu_model, write_section  # noqa: E402
from protean_mav.cli import main as cli_main  # noqa: E402
from protean_mav.formats.qgc_plan import plan_json  # noqa: E402

BEGIN = "<!-- section: ftp (bench/bench_ftp.py, protean_mav/mavlink/ftp/) -->"
END = "<!-- end section: ftp -->"
LATENCY_MS, BAUD = 50, 57600


def _one(outdir: Path, url: str, via: str) -> tuple[float, str]:
    buf = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(buf):
        rc = cli_main(["upload", str(outdir), "--connect", url, "--verify", "--via", via,
                       "--timeout", "1200"])
    took = time.perf_counter() - t0
    out = buf.getvalue()
    if rc != 0 or "verified" not in out:
        raise SystemExit(f"upload --via {via} failed (rc {rc}):\n{out}")
    return took, out


def bench_size(n: int, repeat: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        outdir = Path(tmp)
        (outdir / "mission.plan").write_text(
            plan_json(sample_items(n), [], (8.545594, 47.397742, 488.0), "rover"))
        times = {"ftp": [], "mission": []}
        with Sitl("--latency-ms", str(LATENCY_MS), "--baud", str(BAUD),
                  "--capacity", str(max(1000, n + 1))) as sitl:
            for _ in range(repeat):
                for via in ("ftp", "mission"):
                    took, out = _one(outdir, sitl.url, via)
                    times[via].append(took)
                    print(f"{n} items --via {via}: {took:.1f} s", flush=True)
    f, m = statistics.median(times["ftp"]), statistics.median(times["mission"])
    return {"n": n, "ftp": times["ftp"], "mission": times["mission"], "ratio": f / m}


def render(rows: list[dict], repeat: int) -> str:
    load = os.getloadavg()[0]
    lines = [
        BEGIN, "",
        f"### Mission upload + verify: MAVLink FTP vs the mission protocol "
        f"({datetime.now(UTC):%Y-%m-%d})", "",
        f"Machine: {platform.machine()} ({cpu_model()}), {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; `python -m bench.bench_ftp`; load average {load:.1f} "
        f"at the end (the machine is shared).", "",
        f"`protean-mav upload --verify` of one plan (home + N items) to one "
        f"`protean-sitl --latency-ms {LATENCY_MS} --baud {BAUD}`, whole command timed, "
        f"`--via ftp` and `--via mission` alternating, {repeat} run(s) each (median):", "",
        "| items | FTP s | mission protocol s | FTP / mission | target |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| home + {r['n']} | {statistics.median(r['ftp']):.1f} | "
                     f"{statistics.median(r['mission']):.1f} | **{r['ratio']:.2f}x** | "
                     f"<= 0.3x |")
    lines += [
        "",
        "Where the FTP time goes: the capability check and @MISSION probe (a few round "
        "trips), the write (239-byte blocks, 8 in flight; the SITL caps only its own "
        "sending, so blocks go up fast and small ACKs come back), and the read-back, a "
        "burst the SITL paces, as ArduPilot does on links without flow control, to a "
        "third of the radio's bandwidth (3 x 45.7 ms per 263-byte packet at 57,600 "
        "baud): about 48 packets for 300 items, 160 for 1,000. The mission protocol "
        "needs a round trip per item each way (about 2 x 50 ms + air time).",
        "", END,
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="300,1000")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--write", action="store_true", help="update BENCHMARKS.md")
    a = ap.parse_args(argv)
    rows = [bench_size(int(s), a.repeat) for s in a.sizes.split(",")]
    text = render(rows, a.repeat)
    print(text)
    if a.write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
