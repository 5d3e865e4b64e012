"""Why one copter ring flight left the key's timetable (replay p95 7.85 m): a diagnosis,
offline, in about 5 s (no SITL, no sockets).

The key (tests/data/copter_close_pair.key, the one fresh key of issue-ci3's nine whose copter
ring flight of tests/test_patrol_copter_sitl.py failed) has two zig-zag waypoints in lap 0,
stream items 11 (12.758, -0.311) and 12 (12.478, 0.689) m ENU, 1.04 m apart with an
acceptance radius of 0.8 m. What this prints:

1. **The schedule and the SITL do not part ways.** A copter's lap is planned by stepping the
   follower itself (``LapFlight.fly``: ``schedule_rover`` is rover-only, so
   ``simulate_items`` -> ``MissionFollower``), the one the SITL's AUTO mode runs; at the
   lap's speed the planned copter enters item 11's circle 0.567 m from item 12, inside its
   radius, and reaches it one physics step later (15.22 s, 15.24 s). Flown at 3.041 m/s,
   the speed the patrol's law commanded at 12.1 s of that flight, the same follower reaches
   item 11 at 15.56 s and item 12 at 16.86 s, as the SITL's track did (about 15.58 s and
   16.85 s; 15.44 s and 16.74 s when switched to it at 12.1 s), and turns back for item 12
   (1.30 s, not 0.02): switched at 12.1 s it enters item 11's circle 0.819 m from item 12,
   outside its radius; flown at 3.041 m/s throughout, 0.787 m from it, inside, but the
   follower tests a waypoint only after the step it flies towards it (as it tests every
   target), and that step, at 1.8 m/s away from item 12, takes it out of the circle.
2. **The cut-off**: switched at 12.1 s from the lap's 2.887 m/s, any speed above 3.0168 m/s
   (+4.5 %) loses the 1.3 s; and faster is later on this zig-zag: lap 0 ends at 154.42 s at
   its speed, 158.46 s at 3.041, 163.62 s at 4.0 m/s (every corner overshot further).
3. **The law makes it so**: the follower flown offline with the patrol's law
   (``TimeKeeper``, the lag taken on the leg flown, as the ring's ``leg_window``) from a
   start 0.1 s late: the law asks 3.03-3.06 m/s, the lag does not shrink, a close pair
   flips, the law goes to its 4.0 m/s ceiling, and the replay p95 over 15-40 s is 8.98 m;
   without the law the same late start stays at 0.28 m. Gentler gains do not cure it
   (max_boost 0.02: 1.41 m; catch_up_s 10: 1.76 m); 0.3 s early: 3.42 m, none 0.83 m.
   The copter patrol's law now has a lag dead band of 0.5 s (``lag_deadband_s``): as no
   law below it (0.28 m, 0.83 m); a start 1.0 s late still runs it to 11.07 m (no law:
   2.59 m): on this zig-zag the speed cannot buy time back, at any gain.

Part 0 needs no key: eight of those waypoints flown from rest at cruise speeds 2.50 to
3.55 m/s; the time of the last one jumps by 3 s between 3.10 and 3.15 m/s.

    .venv/bin/python -m bench.bench_copter_close_pair [--key FILE]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

from protean_mav.fileio import write_atomic  # noqa: E402
from protean_mav.planning.key import load_key  # noqa: E402
from protean_mav.planning.lap_flight import LapFlight, f32  # noqa: E402
from protean_mav.planning.replay import Replay  # noqa: E402
from protean_mav.planning.schedule import KINEMATIC_DT_S  # noqa: E402
from protean_mav.planning.timekeeper import KeeperLimits, TimeKeeper  # noqa: E402
from protean_mav.sim.kinematics import COPTER, VehicleLimits  # noqa: E402
from protean_mav.sim.simulate import simulate_items  # noqa: E402

KEY = ROOT / "tests" / "data" / "copter_close_pair.key"
#: Lap 0's waypoints 7-14 of that key (ENU m): items 4 and 5 here are its items 11 and 12.
PAIR_WPS = np.array([(6.522, -1.112), (9.851, 0.823), (10.553, 0.656), (10.886, 0.600),
                     (12.758, -0.311), (12.478, 0.689), (13.875, 0.656), (14.947, -0.845)])


def part0() -> None:
    lim = VehicleLimits(kind=COPTER, max_speed_mps=4.0, max_accel_mps2=2.5)
    print("0. eight waypoints from rest (radius 0.8 m): cruise, pair reached at, gap, last")
    for v in np.arange(2.5, 3.56, 0.05):
        tr = simulate_items(PAIR_WPS, lim, KINEMATIC_DT_S, acceptance_radius_m=0.8,
                            cruise_speed_mps=float(v))
        r = {e.seq: e.t_s for e in tr.events}
        print(f"   {v:.2f} m/s  {r[4]:5.2f} s  +{r[5] - r[4]:4.2f} s  {r[7]:5.2f} s")


class Lap0:
    """Lap 0 of the key flown by the follower as its LapFlight flies it, with a hook."""

    def __init__(self, key: Path):
        with tempfile.TemporaryDirectory() as tmp:  # a clone's copy is not mode 0600
            own = Path(tmp) / "patrol.key"
            write_atomic(own, key.read_bytes(), secret=True)
            self.patrol = Replay.from_key(load_key(own)).patrol  # type: ignore[attr-defined]
        self.lap = self.patrol.lap(0)
        self.flight = LapFlight(self.patrol, self.lap.lonlat, None, self.lap.speed_mps)
        fl = self.flight
        self.items = [replace(it, param2=self.lap.speed_mps) if k == fl.speed_item else it
                      for k, it in enumerate(fl.items)]
        self.i11, self.i12 = fl.first_own + 10, fl.first_own + 11

    def fly(self, on_step=None, tmax_s: float = 45.0):
        p = self.patrol
        return simulate_items(self.items, p.limits, KINEMATIC_DT_S, frame=p.home_frame,
                              acceptance_radius_m=p.params.acceptance_radius_m,
                              cruise_speed_mps=self.lap.speed_mps, tmax_s=tmax_s,
                              on_step=on_step)

    def switched(self, t_s: float | None, v: float):
        def on_step(f):
            if t_s is not None and abs(f.t_s - t_s) < 0.5 * KINEMATIC_DT_S:
                f.set_speed(v)
        tr = self.fly(on_step)
        r = {e.seq: e.t_s for e in tr.events if e.how == "reached"}
        return r[self.i11], r[self.i12], tr

    def with_law(self, late_s: float, law: bool, fix_every_s: float = 0.4, **gains) -> float:
        """Replay p95 (m) over 15-40 s of a flight that starts ``late_s`` behind; ``gains``:
        KeeperLimits fields other than today's."""
        lap, fl = self.lap, self.flight
        due = np.concatenate([[0.0], lap.t_s])
        tg = np.arange(0.0, 60.0, 0.01)
        gx, gy = self.patrol.enu_at(tg)
        keeper = TimeKeeper(KeeperLimits(cruise_mps=lap.speed_mps,
                                         max_speed_mps=self.patrol.limits.max_speed_mps,
                                         **gains))
        nxt = [4.5]  # after the climb to the first waypoint, as the ring's law

        def on_step(f):
            if not law or f.t_s < nxt[0]:
                return
            nxt[0] = f.t_s + fix_every_s
            k = f.current_seq - fl.first_own
            if k < 1:
                return
            sel = (tg >= due[k] - 0.5) & (tg <= due[min(k + 1, len(due) - 1)] + 0.5)
            s = f.mover.state
            j = int(np.argmin(np.hypot(gx[sel] - s.x, gy[sel] - s.y)))
            u = keeper.update(f.t_s, f.t_s + late_s - float(tg[sel][j]))
            if u is not None:
                f.set_speed(u)
                keeper.confirmed(u)

        tr = self.fly(on_step)
        px, py = self.patrol.enu_at(tr.t_s + late_s)
        sel = (tr.t_s > 15.0) & (tr.t_s <= 40.0)
        return float(np.percentile(np.hypot(tr.x - px, tr.y - py)[sel], 95))


def parts(key: Path) -> None:
    lap0 = Lap0(key)
    v0 = lap0.lap.speed_mps
    w11, w12 = (np.array((lap0.flight.targets[i].x, lap0.flight.targets[i].y))
                for i in (lap0.i11, lap0.i12))
    print(f"1. lap 0 at {v0:.3f} m/s; items 11, 12 {np.hypot(*(w12 - w11)):.2f} m apart")
    for t_s, v in ((None, v0), (KINEMATIC_DT_S, 3.041), (12.1, 3.041)):
        a, b, tr = lap0.switched(t_s, v)
        k = int(round(a / KINEMATIC_DT_S))
        d12 = float(np.hypot(tr.x[k] - w12[0], tr.y[k] - w12[1]))
        print(f"   {v:.3f} m/s from {t_s or 0:4.1f} s: item 11 at {a:.2f} s, item 12 at "
              f"{b:.2f} s (+{b - a:.2f}); item 12 {d12:.3f} m away when 11 is reached")
    lo, hi = 3.0, 3.041
    for _ in range(12):
        m = 0.5 * (lo + hi)
        a, b, _ = lap0.switched(12.1, m)
        lo, hi = (m, hi) if b - a < 0.1 else (lo, m)
    print(f"2. cut-off, switched at 12.1 s: {lo:.4f} m/s (x {lo / v0:.4f} the lap's speed)")
    for v in (v0, 3.041, 3.5, 4.0):
        _, _, due = lap0.flight.fly(f32(v))
        print(f"   lap 0 flown at {v:.3f} m/s ends at {due[-1]:.2f} s")
    lates = (0.0, 0.1, 0.3, 1.0, -0.3)
    print(f"3. the patrol's law from a start late by {lates} s: replay p95 15-40 s (m)")
    for name, law, gains in (("today's law", True, {}), ("max_boost 0.05", True,
                             {"max_boost": 0.05}), ("max_boost 0.02", True, {"max_boost": 0.02}),
                             ("catch_up_s 10", True, {"catch_up_s": 10.0}),
                             ("lag_deadband_s .5", True, {"lag_deadband_s": 0.5}),
                             ("no law", False, {})):
        p95 = [f"{lap0.with_law(late, law, **gains):5.2f}" for late in lates]
        print(f"   {name:17s} {' '.join(p95)}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--key", type=Path, default=KEY, help="the endless copter key")
    args = ap.parse_args(argv)
    part0()
    parts(args.key)
    return 0


if __name__ == "__main__":
    sys.exit(main())
