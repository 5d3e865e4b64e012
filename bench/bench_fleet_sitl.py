"""Issue 19's flown-fleet acceptance at full length: 3 rovers on the campus patrol in 3
protean-sitl instances (vehicle 11 on its own link, 12 and 13 behind one UDP port),
uploaded from the fleet file and started in the order 13, 11, 12, held by
``upload --start --keep-time``; vehicle 12's SITL is stopped at ``--drop-at`` laps and
keep-time drops it after ``--drop-after`` seconds of its time.

Prints one JSON document: per vehicle the waypoints flown (each the key's next, where the
key puts it), the replay p95 over lap 2 to the drop, the minimum
separation on the flown tracks before the drop, the max idleness over that window against
lap / 3, the two others' spacing error and replay p95 (fleet key + drop time) from one
lap after the drop to the end, and their replay p95 from the drop to the end.

    flock /work/heavy.lock .venv/bin/python -m bench.bench_fleet_sitl --speedup 5 --laps 4
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from fleet_flight import (  # noqa: E402
    fly,
    max_idleness,
    min_separation,
    plan,
    replay_p95,
    respacing,
    spacing_error,
    waypoints_flown,
)


def measure(flown) -> dict:
    lap = flown.fleet.lap_s
    ids = [v.system_id for v in flown.fleet.vehicles]
    out: dict = {"keeper": flown.keeper, "drop": flown.drop,
                 "stated_min_separation_m": flown.doc["min_separation_m"], "lap_s": lap}
    end = flown.fleet.vehicles[0].planned.track.duration_s - lap / 10
    drop_s = flown.drop["drop_s"] if flown.drop else end
    held = (lap, drop_s)
    out["replay_p95_m"] = {s: round(replay_p95(flown, s, *held), 3) for s in ids}
    # each waypoint flown past (a change of the track's current item) the key's next,
    # within the acceptance radius + 1 m of where the key puts it
    out["waypoints_flown"] = {s: waypoints_flown(flown, s) for s in ids}
    out["min_separation_m"] = round(min_separation(flown, ids, 0.0, drop_s), 3)
    out["max_idle_s"] = round(max_idleness(flown, ids, *held), 2)
    out["max_idle_vs_lap_over_3"] = round(out["max_idle_s"] / (lap / 3) - 1, 4)
    if flown.drop:
        rule = respacing(flown)
        others = [s for s in ids if s != flown.drop["system_id"]]
        after = (rule.drop_s + rule.duration_s, end)
        out["after_drop_window_s"] = [round(x, 1) for x in after]
        out["spacing_error_after"] = round(spacing_error(flown, *others, *after), 4)
        out["replay_after_drop_p95_m"] = {s: round(replay_p95(flown, s, *after, rule=rule), 3)
                                          for s in others}
        # and over all of it from the drop on, the re-spacing lap included
        out["replay_from_drop_p95_m"] = {s: round(replay_p95(flown, s, rule.drop_s, end,
                                                             rule=rule), 3) for s in others}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--laps", type=int, default=4)
    ap.add_argument("--drop-at", type=float, default=1.8, help="laps")
    ap.add_argument("--drop-after", type=float, default=20.0, help="s of vehicle time")
    ap.add_argument("--mission", default=str(ROOT / "missions" / "campus_patrol.geojson"))
    ap.add_argument("--keep", metavar="DIR", help="fly in DIR and keep its files (tracks, "
                    "fleet folder) for a look afterwards; default: a temporary folder")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-fleet-") as d:
        tmp = Path(a.keep) if a.keep else Path(d)
        tmp.mkdir(parents=True, exist_ok=True)
        out = tmp / "fleet"
        t0 = time.monotonic()
        plan(out, a.mission, (11, 12, 13), "--laps", str(a.laps))
        flown = fly(tmp, out, speedup=a.speedup, order=[13, 11, 12], shared=[12, 13],
                    drop=12, drop_at_laps=a.drop_at, drop_after_s=a.drop_after,
                    timeout_s=10 * 3600)
        res = measure(flown)
        res.update(wall_s=round(time.monotonic() - t0, 1), speedup=a.speedup, laps=a.laps,
                   machine=f"{platform.node()} {platform.processor() or platform.machine()}",
                   date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    print(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
