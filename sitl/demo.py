"""`make demo`: the whole loop on the bundled example, on this machine.

SITL up (ephemeral loopback port, 20x time) -> `protean-mav plan` (campus patrol, 1 lap,
the SITL rover's limits) -> `protean-mav upload --verify --start` -> about a minute of
flight -> the flown track against ally replay from the key alone, printed.

    python -m protean_mav.sitl.demo [--out out/demo] [--speedup 20] [--seconds 60]
    python -m protean_mav.sitl.demo --serve --speedup 1 --seconds 600   # `make demo-web`

With --serve, `protean-mav serve` shows the flight in a browser meanwhile: its URL is
printed; Ctrl-C ends the flight early (the report is still printed). The prediction runs
on the wall clock, so the live map agrees with the vehicle at --speedup 1.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from protean_mav.mission.bundled import mission_path


def _run(*args: str) -> subprocess.CompletedProcess:
    print("$", " ".join(args), flush=True)
    proc = subprocess.run(args, text=True, capture_output=True)
    if proc.stdout.strip():
        print(proc.stdout.rstrip())
    if proc.returncode != 0:
        sys.exit(f"demo: step failed: {proc.stderr.strip()}")
    return proc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    ap.add_argument("--speedup", type=float, default=20.0)
    ap.add_argument("--seconds", type=float, default=60.0, help="wall-clock flight time")
    ap.add_argument("--serve", action="store_true",
                    help="run `protean-mav serve` for the demo vehicle during the flight")
    ap.add_argument("--port", type=int, default=8765, help="port of --serve (0: any free)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    bindir = Path(sys.executable).parent
    mav, sitl = str(bindir / "protean-mav"), str(bindir / "protean-sitl")

    _run(mav, "plan", str(mission_path("campus_patrol")), "-o", str(out),
         "--key", str(out / "patrol.key"), "--laps", "1")

    from protean_mav.formats.track_csv import read_sitl_track
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.planning.key import load_key
    from protean_mav.planning.key_binding import planned_from_key
    from protean_mav.planning.replay import Replay
    from protean_mav.planning.track_vs_plan import reference_misses, replay_error

    planned = planned_from_key(load_key(out / "patrol.key"))
    lon0, lat0 = planned.home_lonlat
    track = out / "flown.csv"
    cmd = [sitl, "--connect", "udpin:127.0.0.1:0", "--home", f"{lat0},{lon0},0",
           "--speedup", str(a.speedup), "--track", str(track)]
    print("$", " ".join(cmd), flush=True)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    web = None
    try:
        assert proc.stdout is not None  # stdout=PIPE
        banner = proc.stdout.readline().strip()
        print(banner)
        if not banner.startswith("listening on "):
            sys.exit("demo: the SITL did not start")
        port = banner.rsplit(":", 1)[1]
        _run(mav, "upload", str(out), "--connect", f"udpout:127.0.0.1:{port}", "--verify",
             "--start", "--timeout", "30")
        if a.serve:
            web = subprocess.Popen([mav, "serve", "--connect", f"udpout:127.0.0.1:{port}",
                                    "--key", str(out), "--port", str(a.port)],
                                   stdout=subprocess.PIPE, text=True)
            assert web.stdout is not None  # stdout=PIPE
            line = web.stdout.readline().strip()
            if not line.startswith("serving "):
                sys.exit("demo: serve did not start")
            print(f"command post: {line.split()[1]}  (open it in a browser; "
                  f"state as JSON at {line.split()[1]}api/state)", flush=True)
        print(f"flying for {a.seconds:.0f} s of wall time ({a.seconds * a.speedup:.0f} s simulated) ...",
              flush=True)
        try:
            time.sleep(a.seconds)  # the demo's whole point: let the vehicle fly a while
        except KeyboardInterrupt:
            print("stopped early", flush=True)
    finally:
        for p in (web, proc):
            if p is not None:
                p.terminate()
                p.wait(timeout=15)

    flown = read_sitl_track(track)
    frame = LocalFrame(lon0, lat0)
    err = replay_error(Replay.from_key(load_key(out / "patrol.key")), frame, flown.t_s,
                       flown.lat_deg, flown.lon_deg, flown.speed_mps)
    x, y = frame.to_enu(flown.lon_deg, flown.lat_deg)
    ref = planned.lonlat[planned.plan.is_reference]
    rx, ry = frame.to_enu(ref[:, 0], ref[:, 1])
    flown_ref = reference_misses(np.column_stack([rx, ry]), x, y,
                                 planned.geo.params.acceptance_radius_m + 0.15)
    reached = len(ref) - len(flown_ref)
    print(f"track: {len(flown.t_s)} samples in {track}")
    print(f"reference waypoints passed in order so far: {reached} of {len(ref)}")
    print(err)
    return 0


if __name__ == "__main__":
    sys.exit(main())
