"""Benchmark (issue 21): ally replay of keyed timing on the SITL - the replay p95 column of
docs/adversary.md's Pareto table.

For each (mission, keyed timing option), as a user runs it: `protean-mav plan MISSION -o DIR
[--keyed-timing SPREAD,GROUP]` (a new key: version 5 with the option, version 3 without),
`protean-mav upload DIR --verify --start` to protean-sitl at SPEEDUP x real time (with
`--world MISSION` where the mission has obstacles: the SITL meets them, the plan does not
know the unknown ones), the whole mission flown, then the flown track (the SITL's --track
CSV, 10 Hz) against `Replay.from_key` of the key alone: median / p95 / max of the distance
at each sample (``track_vs_plan.replay_error``), and the flown against the predicted
duration. Every key is fresh (the CSPRNG): the figures are of one key each.

Run: `flock /work/heavy.lock python -m bench.bench_keyed_timing_sitl [--quick]` (prints
Markdown; raw JSON to docs/adversary_replay_sitl.json unless --quick).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
from conftest import wait_mission_end  # noqa: E402
from upload_helpers import Sitl  # noqa: E402

SPEEDUP = 40.0
#: (mission, keyed timing options): the Pareto table's rows (docs/adversary.md).
RUNS = (("campus_patrol", (None, (0.2, 4), (0.4, 4), (0.6, 4))),
        ("case2_square", (None, (0.2, 4), (0.4, 4))),
        ("scene_large", (None, (0.2, 4), (0.4, 4))))


def cli(*args: str) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("protean-mav")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "protean_mav"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=ROOT, check=False)


def fly(mission: str, option, work: Path) -> dict:
    from protean_mav.formats.track_csv import read_sitl_track
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.planning.key import load_key
    from protean_mav.planning.key_binding import planned_from_key
    from protean_mav.planning.planned import uploaded_items
    from protean_mav.planning.replay import Replay
    from protean_mav.planning.track_vs_plan import replay_error

    src = ROOT / "missions" / f"{mission}.geojson"
    out = work / f"{mission}-{'none' if option is None else f'{option[0]}-{option[1]}'}"
    extra = [] if option is None else ["--keyed-timing", f"{option[0]},{option[1]}"]
    plan = cli("plan", str(src), "-o", str(out), "--json", *extra)
    if plan.returncode != 0:
        raise RuntimeError(plan.stderr)
    info = json.loads(plan.stdout)
    key = load_key(out / "patrol.key")
    planned = planned_from_key(key)
    items = uploaded_items(planned)
    lon0, lat0 = planned.home_lonlat
    track_csv = out / "track.csv"
    world = ["--world", str(src)] if planned.geo.obstacles else []
    t0 = time.perf_counter()
    with Sitl("--home", f"{lat0},{lon0},0", "--speedup", str(SPEEDUP), "--track",
              str(track_csv), *world) as sitl:
        up = cli("upload", str(out), "--connect", sitl.url, "--verify", "--start",
                 "--timeout", "60")
        if up.returncode != 0:
            raise RuntimeError(up.stderr)
        wait_mission_end(sitl.port, len(items) - 1,
                         timeout_s=info["flown_duration_s"] / SPEEDUP * 4 + 60)
    wall = time.perf_counter() - t0
    flown = read_sitl_track(track_csv)
    err = replay_error(Replay.from_key(key), LocalFrame(lon0, lat0), flown.t_s, flown.lat_deg,
                       flown.lon_deg, flown.speed_mps)
    return {"mission": mission, "option": option, "version": key.version,
            "items": len(items), "median_m": err.median_m, "p95_m": err.p95_m,
            "max_m": err.max_m, "flown_s": err.flown_s, "predicted_s": err.predicted_s,
            "samples": err.n, "wall_s": wall, "world": bool(world)}


def main() -> int:
    quick = "--quick" in sys.argv
    runs = (("case2_square", (None, (0.4, 4))),) if quick else RUNS
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mission, options in runs:
            for option in options:
                r = fly(mission, option, Path(tmp))
                rows.append(r)
                print(r, file=sys.stderr, flush=True)
    lines = [f"### Keyed timing: ally replay on the SITL ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; SITL at {SPEEDUP:g}x; load average at the end "
             f"{os.getloadavg()[0]:.1f}.", "",
             "| mission | keyed timing | key version | items | replay median / p95 / max (m) "
             "| flown / predicted (s) | wall s |", "|---|---|---:|---:|---|---|---:|"]
    for r in rows:
        opt = "none" if r["option"] is None else f"{r['option'][0]}, {r['option'][1]}"
        lines.append(f"| {r['mission']}{' (world)' if r['world'] else ''} | {opt} | "
                     f"{r['version']} | {r['items']} | {r['median_m']:.3f} / {r['p95_m']:.3f} / "
                     f"{r['max_m']:.3f} | {r['flown_s']:.1f} / {r['predicted_s']:.1f} | "
                     f"{r['wall_s']:.0f} |")
    print("\n".join(lines))
    if not quick:
        (ROOT / "docs" / "adversary_replay_sitl.json").write_text(
            json.dumps({"date": date.today().isoformat(), "speedup": SPEEDUP, "rows": rows},
                       indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
