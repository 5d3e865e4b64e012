"""How many endless laps cannot be flown in t_max, by how much, and why (planning/lap_fit.py;
BENCHMARKS.md "lap-fit"). In process, no SITL: for each mission, seeded keyed keys bound as
`plan --endless` binds them (the patrol radius included; a seed stands for a fresh key,
reproducibly), each lap L flown alone from L t_max (``EndlessPatrol.lap_alone``: the speed
search of ``LapFlight.solve``, no cruise check) and as the timetable schedules it (after a
late lap: started late, flown faster).

A row: laps; how many end more than ``OVERRUN_TOLERANCE_S`` late flown alone, the worst and
the median; of those, how many at the vehicle's top speed; laps that need more than the
cruise limit; of the laps after a late one, how many end late even so; CPU per lap.

    .venv/bin/python -m bench.bench_lap_fit [--missions campus_patrol,case1_octagon]
        [--vehicle rover|copter] [--keys 3] [--laps 50]
"""

from __future__ import annotations

import argparse
import hashlib
import statistics
import time
from dataclasses import replace

from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.planning import lap_fit
from protean_mav.planning.endless import EndlessPatrol, with_patrol_radius
from protean_mav.planning.key import MissionKey
from protean_mav.planning.plan_mission import plan_new_mission

MISSIONS = ("campus_patrol", "case1_octagon", "case2_square", "scene_large", "scene_medium",
            "scene_small", "scene_unknown")


def patrol_of(mission: str, vehicle: str | None, seed: str) -> EndlessPatrol:
    geo = load_mission(resolve(f"missions/{mission}.geojson"))
    if vehicle is not None:
        geo = replace(geo, params=replace(geo.params, vehicle=vehicle))
    key = MissionKey(None, None, source="keyed",
                     keyed_secret=hashlib.sha256(seed.encode()).digest())
    planned, _ = with_patrol_radius(plan_new_mission(geo, source=key.entropy()), None)
    return EndlessPatrol(key.bound_to(mission_document(planned.geo)).as_endless())


def measure(mission: str, vehicle: str | None, keys: int, laps: int) -> dict:
    row = {"laps": 0, "late": [], "at_top": 0, "over_cruise": 0, "after_late": 0,
           "after_late_late": 0, "cpu_s": 0.0}
    for k in range(keys):
        patrol = patrol_of(mission, vehicle, chr(ord("a") + k))
        P, top = patrol.period_s, patrol.limits.max_speed_mps
        for L in range(laps):
            c = time.process_time()
            alone = patrol.lap_alone(L)
            flown = patrol._plan_lap(L, patrol._carry_s(L), check=False)
            row["cpu_s"] += time.process_time() - c
            row["laps"] += 1
            if lap_fit.overruns(alone, P):
                row["late"].append(lap_fit.overrun_s(alone, P))
                row["at_top"] += alone.speed_mps >= top * (1.0 - 1e-6)
            row["over_cruise"] += patrol.above_cruise(alone.speed_mps)
            if lap_fit.late_start_s(flown, P) > 0.0:
                row["after_late"] += 1
                row["after_late_late"] += lap_fit.overruns(flown, P)
    row["t_max_s"] = P
    return row


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--missions", default=",".join(MISSIONS))
    ap.add_argument("--vehicle", choices=["rover", "copter"], default=None,
                    help="fly the missions as this vehicle (default: each mission's own)")
    ap.add_argument("--keys", type=int, default=3)
    ap.add_argument("--laps", type=int, default=50)
    a = ap.parse_args(argv)
    print("| mission | vehicle | t_max s | laps | late > 0.5 s alone | worst s | median s "
          "| at top speed | over cruise limit | after a late lap: late too | CPU s/lap |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for m in a.missions.split(","):
        r = measure(m, a.vehicle, a.keys, a.laps)
        late = r["late"]
        print(f"| {m} | {a.vehicle or 'own'} | {r['t_max_s']:g} | {r['laps']} | {len(late)} | "
              f"{max(late, default=0):.2f} | {statistics.median(late) if late else 0:.2f} | "
              f"{r['at_top']} | {r['over_cruise']} | {r['after_late_late']} of "
              f"{r['after_late']} | {r['cpu_s'] / max(1, r['laps']):.2f} |", flush=True)


if __name__ == "__main__":
    main()
