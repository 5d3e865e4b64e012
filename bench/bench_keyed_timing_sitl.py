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
Markdown; raw JSON to docs/adversary_replay_sitl.json unless --quick or --keys).

`--keys DIR`: keep each run's key in DIR (``MISSION-OPTION.key``) and, where it is already
there, plan with it (`plan --key`) instead of a new one: the same keys flown by two versions
of the code (one with `PYTHONPATH=` its tree) compare code, not keys; each row then also
gives the SHA-256 of the uploaded items, so a byte-identical plan shows as the same hash.
`--missions A,B`: only those missions of RUNS.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import astuple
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


def fly(mission: str, option, work: Path, keys: Path | None = None) -> dict:
    from protean_mav.formats.track_csv import read_sitl_track
    from protean_mav.mission.frame import LocalFrame
    from protean_mav.planning.key import load_key
    from protean_mav.planning.key_binding import planned_from_key
    from protean_mav.planning.planned import uploaded_items
    from protean_mav.planning.replay import Replay
    from protean_mav.planning.track_vs_plan import replay_error

    src = ROOT / "missions" / f"{mission}.geojson"
    name = f"{mission}-{'none' if option is None else f'{option[0]}-{option[1]}'}"
    out = work / name
    extra = [] if option is None else ["--keyed-timing", f"{option[0]},{option[1]}"]
    if keys is not None:
        kept = keys / f"{name}.key"
        if kept.exists():
            extra = []  # the kept key says its own options
        extra += ["--key", str(kept)]
    plan = cli("plan", str(src), "-o", str(out), "--json", *extra)
    if plan.returncode != 0:
        raise RuntimeError(plan.stderr)
    info = json.loads(plan.stdout)
    key = load_key(out / "patrol.key" if keys is None else keys / f"{name}.key")
    planned = planned_from_key(key)
    items = uploaded_items(planned)
    items_sha = hashlib.sha256(repr([astuple(it) for it in items]).encode()).hexdigest()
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
            "max_m": err.max_m, "within_0_5_m": err.within_0_5_m, "flown_s": err.flown_s,
            "predicted_s": err.predicted_s,
            "samples": err.n, "wall_s": wall, "world": bool(world),
            "items_sha256": items_sha}


def main() -> int:
    args = sys.argv[1:]
    quick = "--quick" in args
    keys = Path(args[args.index("--keys") + 1]) if "--keys" in args else None
    only = args[args.index("--missions") + 1].split(",") if "--missions" in args else None
    runs = (("case2_square", (None, (0.4, 4))),) if quick else RUNS
    if only is not None:
        runs = tuple(r for r in runs if r[0] in only)
    if keys is not None:
        keys.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mission, options in runs:
            for option in options:
                r = fly(mission, option, Path(tmp), keys)
                rows.append(r)
                print(r, file=sys.stderr, flush=True)
    lines = [f"### Keyed timing: ally replay on the SITL ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; SITL at {SPEEDUP:g}x; load average at the end "
             f"{os.getloadavg()[0]:.1f}.", "",
             "| mission | keyed timing | key version | items | replay median / p95 / max (m) "
             "| within 0.5 m | flown / predicted (s) | wall s | items SHA-256 |",
             "|---|---|---:|---:|---|---:|---|---:|---|"]
    for r in rows:
        opt = "none" if r["option"] is None else f"{r['option'][0]}, {r['option'][1]}"
        lines.append(f"| {r['mission']}{' (world)' if r['world'] else ''} | {opt} | "
                     f"{r['version']} | {r['items']} | {r['median_m']:.3f} / {r['p95_m']:.3f} / "
                     f"{r['max_m']:.3f} | {100 * r['within_0_5_m']:.1f} % | "
                     f"{r['flown_s']:.1f} / {r['predicted_s']:.1f} | "
                     f"{r['wall_s']:.0f} | {r['items_sha256'][:12]} |")
    print("\n".join(lines))
    if not quick and keys is None and only is None:
        (ROOT / "docs" / "adversary_replay_sitl.json").write_text(
            json.dumps({"date": date.today().isoformat(), "speedup": SPEEDUP, "rows": rows},
                       indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
