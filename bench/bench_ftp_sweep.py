"""Seed sweep of the FTP client against the FTP server: write a file, read it back, under
random loss and duplicates, thousands of seeds (the suite keeps 12 of them and one scripted
case of each failure found here).

The in-memory wire of the tests (``tests/ftp_wire.py``, fake clock, no sockets). Each seed
draws its own loss (each payload, either way, lost with probability ``loss``) and
duplicates (5 %, either way). Two servers:

* ``direct``: requests executed as they arrive (the server alone, as issue-23g swept it);
* ``queued``: ArduPilot's 5-deep request queue and one worker in front of it, bursts paced
  to a third of 115,200 baud (``RequestQueue``, as protean-sitl serves), the case where a
  burst asked again waits behind the one still streaming.

A seed fails when the write or the read ends in an error, the bytes read differ, or the
client hangs (no end within 600 s of fake time). Prints one line per (server, loss).

Usage: ``python -m bench.bench_ftp_sweep [--seeds 3000] [--loss 0.05,0.2,0.4]
[--servers direct,queued]``
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from ftp_wire import MemFs, QueuedWire, Wire  # noqa: E402

from protean_mav.mavlink.ftp.client import FtpClient  # noqa: E402
from protean_mav.mavlink.ftp.server import FtpServer  # noqa: E402

BURST_INTERVAL_S = 3.0 * 263 * 10 / 115200  # ArduPilot's burst_delay_ms at 115,200 baud
SIZE = 239 * 40 + 11  # 41 packets: a short last one


def one(seed: int, loss: float, server: str) -> tuple[str | None, float]:
    """(why it failed or None, fake seconds the write and read took)."""
    rng = random.Random(seed)

    def lossy(_d, _n, raw):
        if rng.random() < loss:
            return []
        return [raw, raw] if rng.random() < 0.05 else [raw]
    data = random.Random(seed).randbytes(SIZE)
    fs = MemFs()
    took = 0.0
    for op in ("write", "read"):
        c = FtpClient()
        if server == "queued":
            w: Wire = QueuedWire(c, FtpServer(fs, burst_interval_s=BURST_INTERVAL_S),
                                 latency_s=0.01, fault=lossy)
        else:
            w = Wire(c, FtpServer(fs), fault=lossy)
        try:
            w.run(c.write("f", data, 0.0) if op == "write" else c.read("f", 0.0), 600.0)
        except AssertionError:
            return f"{op} hangs", took
        took += w.now
        if c.error is not None:
            return f"{op}: {c.error}", took
        if op == "read" and c.result != data:
            return "read: wrong bytes", took
        if op == "write" and fs.files.get("f") != data:
            return "write: wrong bytes", took
    return None, took


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3000, help="seeds per server and loss")
    ap.add_argument("--loss", default="0.05,0.2,0.4", help="loss rates, comma-separated")
    ap.add_argument("--servers", default="direct,queued", help="direct, queued or both")
    a = ap.parse_args(argv)
    bad = 0
    for server in a.servers.split(","):
        for loss in (float(x) for x in a.loss.split(",")):
            t0 = time.perf_counter()
            fails: dict[str, int] = {}
            took = []
            for seed in range(a.seeds):
                why, t = one(seed, loss, server)
                took.append(t)
                if why is not None:
                    fails[why] = fails.get(why, 0) + 1
                    if sum(fails.values()) <= 3:
                        print(f"  seed {seed}: {why}", flush=True)
            bad += sum(fails.values())
            took.sort()
            print(f"{server:6} loss {loss:.0%}: {sum(fails.values())} of {a.seeds} failed "
                  f"{fails or ''}; write+read fake s median {statistics.median(took):.2f}, "
                  f"p99 {took[int(0.99 * (len(took) - 1))]:.2f}, max {took[-1]:.2f}; "
                  f"{time.perf_counter() - t0:.0f} s wall", flush=True)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
