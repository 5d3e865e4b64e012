"""The endless patrol's soak (issue 17): hours of patrol (simulated time, the SITL at a
speed-up) on a 100-slot ring: no waypoint repeated, replay p95 <= 0.5 m in every hour, the
patrol process's memory flat (RSS growth < 20 MB), its CPU per hour of patrol.

The real ``protean-mav patrol OUTDIR --connect ... --slots 100 --hours H`` against
``protean-sitl --capacity 102 --speedup S --track ...``; judged from outside
(bench/patrol_runs.py): the SITL's track against the key's timetable, hour by hour; each
waypoint reached against the key's next; the patrol's RSS sampled from /proc every few
seconds (growth counted from the end of its first ``--warm-s`` of patrol time: imports,
first laps planned); its CPU (user + system) from ``os.wait4`` when it exits.

``--probe S1,S2,...`` first flies ``--probe-hours`` at each speed-up and says which kept
up (the patrol not exhausted, every waypoint the next, p95 <= 0.5 m, the patrol's lag p95
< 1 s); the soak then runs at ``--speedup`` (give the highest that kept up). The patrol's
work per position fix sets the ceiling: it handles 10 fixes per simulated second.

``--vehicle copter`` flies the same campus loop as a copter (bench/patrol_runs.py
``COPTER_CAMPUS``): home, the take-off, the ring, the DO_JUMP back to the slot after the
take-off (``--capacity`` 103), ``--on-exhausted loiter``; the take-off is not in the key's
timetable, so the replay error is judged from 15 s of mission time on (as
tests/test_patrol_copter_sitl.py); a copter's lap is planned by stepping its kinematics
(seconds of CPU a lap, in the patrol's loop), which the ring's lead must cover.

Usage: ``python -m bench.bench_patrol_soak --hours 8 --speedup S [--vehicle copter]
[--probe 4,8,16] [--wall-budget-min M] [--write]`` (``--speedup 0``: the highest probe
that kept up). 8 h at speed-up S takes 8/S hours of wall time.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench import cpu_model, write_section  # noqa: E402
from bench import patrol_runs as pr  # noqa: E402

BEGIN = "<!-- section: patrol-soak (bench/bench_patrol_soak.py, mavlink/ring_writer.py, issue 17) -->"
END = "<!-- end section: patrol-soak -->"
SLOTS = 100


def soak(work: Path, hours: float, speedup: float, warm_s: float, log=print,
         vehicle: str = "rover") -> dict:
    fl = pr.flown(vehicle)
    outdir = fl.plan(work / "key")
    r = pr.run(outdir, work / "run", sitl_args=["--vehicle", fl.vehicle, "--capacity",
                                                str(fl.capacity(SLOTS)), "--speedup",
                                                f"{speedup:g}"],
               patrol_args=["--slots", str(SLOTS), "--hours", f"{hours:g}",
                            "--on-exhausted", fl.on_exhausted],
               timeout_s=hours * 3600.0 / speedup * 3 + 600.0, log=log)
    out: dict = {"vehicle": vehicle, "hours": hours, "speedup": speedup, "rc": r.returncode,
                 "wall_s": r.wall_s,
                 "summary": r.summary, "patrol_cpu_s": r.patrol_cpu_s,
                 "sitl_cpu_s": r.sitl_cpu_s, "maxrss_mb": r.patrol_maxrss_kb / 1024,
                 "stderr": r.stderr.strip().splitlines()[-3:]}
    if r.track is None or not (outdir / "start.json").exists():
        out["error"] = "no track or no start: " + " | ".join(out["stderr"])
        return out
    tr = pr.read_track(r.track)
    until = min(hours * 3600.0, float(tr["time_s"][-1] - pr.start_s(outdir)))
    replay = pr.key_replay(outdir)
    t, err = pr.replay_error(outdir, tr, replay)
    judged = t >= fl.judged_from_s  # a copter's take-off is not in the timetable
    t, err = t[judged], err[judged]
    out["flown_s"] = until
    out["p95_by_hour"] = pr.p95_by_hour(t, err, until)
    out["p95_all"] = float(np.percentile(err[t <= until], 95))
    out["order"] = pr.waypoint_order(outdir, tr, until, SLOTS, first_seq=fl.first_seq,
                                     replay=replay)
    out["rss"] = r.rss_kb
    out["rss_start_mb"], out["rss_end_mb"], out["rss_growth_mb"] = pr.rss_growth_mb(
        r.rss_kb, warm_s)
    out["sim_rate"] = until / max(1e-9, r.wall_s)
    s = r.summary or {}
    out["kept_up"] = bool(r.returncode == 0 and s and not s.get("exhausted")
                          and out["order"]["not_the_next"] == 0
                          and all(p <= 0.5 for _, p, _ in out["p95_by_hour"])
                          and (s.get("lag_p95_s") or 0.0) < 1.0)
    return out


def _rss_points(rss, n=6) -> str:
    if not rss:
        return "-"
    idx = np.linspace(0, len(rss) - 1, n).round().astype(int)
    return ", ".join(f"{rss[i][1] / 3600:.1f} h: {rss[i][2] / 1024:.1f}" for i in idx)


def render(args, probes, res, started, load0, load1) -> str:
    lines = [BEGIN, "", f"### Endless patrol: soak on a {SLOTS}-slot ring "
             f"({datetime.now(UTC):%Y-%m-%d})", "",
             f"Machine: {platform.machine()}, {cpu_model()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; `python -m bench.bench_patrol_soak "
             + " ".join(a for a in sys.argv[1:] if a != "--write")
             + f"` (started {started} UTC, under `flock /work/heavy.lock`); load average "
             f"{load0} at the start, {load1} at the end (the machine is shared: other "
             "engineers' work ran beside it).", "",
             f"The real `protean-mav patrol --slots {SLOTS} --hours H` (campus patrol, "
             f"endless key, {args.vehicle}) against `protean-sitl --vehicle {args.vehicle} "
             f"--capacity {pr.flown(args.vehicle).capacity(SLOTS)} --speedup S`; judged "
             "from the SITL's track (replay error against the key's timetable; every waypoint "
             "reached against the key's next) and the patrol process seen from outside (RSS "
             "from /proc, CPU from wait4).", ""]
    if probes:
        lines += ["Speed-up probes (the patrol keeps up: not exhausted, every waypoint the key's "
                  "next, p95 <= 0.5 m, the patrol's own lag p95 < 1 s):", "",
                  "| speed-up | patrol h | kept up | sim s per wall s | p95 m | waypoints in "
                  "order / flown | lag p95 s | items written | patrol CPU s per patrol h |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for p in probes:
            lines.append(_row(p))
        lines.append("")
    if res is not None:
        cut = res.get("hours_asked", res["hours"]) > res["hours"]
        lines += [f"Soak at speed-up {res['speedup']:g}"
                  + (f": {res['hours']:g} h of the {res['hours_asked']:g} h asked, cut to the "
                     f"wall time there was (`--wall-budget-min {args.wall_budget_min:g}`)"
                     if cut else "") + ":", "",
                  "| speed-up | patrol h | kept up | sim s per wall s | p95 m | waypoints in "
                  "order / flown | lag p95 s | items written | patrol CPU s per patrol h |",
                  "|---|---|---|---|---|---|---|---|---|", _row(res), ""]
        if "error" not in res:
            lines += ["| hour | replay p95 m | samples |", "|---|---|---|"]
            lines += [f"| {h} | {p:.3f} | {n} |" for h, p, n in res["p95_by_hour"]]
            lines += ["", f"Patrol RSS (MB, after {args.warm_s:g} s of patrol): "
                      f"{res['rss_start_mb']:.1f} -> {res['rss_end_mb']:.1f} at the end, "
                      f"largest growth {res['rss_growth_mb']:.1f} MB (max RSS "
                      f"{res['maxrss_mb']:.1f}); samples by patrol time: "
                      f"{_rss_points(res['rss'])}. CPU: patrol {res['patrol_cpu_s']:.0f} s "
                      f"({res['patrol_cpu_s'] / (res['flown_s'] / 3600):.0f} s per hour of "
                      f"patrol), SITL {res['sitl_cpu_s']:.0f} s, in {res['wall_s']:.0f} s of "
                      "wall time.", ""]
    lines.append(END)
    return "\n".join(lines)


def _row(r: dict) -> str:
    if "error" in r:
        return f"| {r['speedup']:g} | - | no: {r['error']} |" + " |" * 6
    s = r["summary"] or {}
    h = r["flown_s"] / 3600.0
    return (f"| {r['speedup']:g} | {h:.2f} | {'yes' if r['kept_up'] else '**no**'}"
            f"{' (exhausted)' if s.get('exhausted') else ''} | {r['sim_rate']:.2f} | "
            f"{r['p95_all']:.3f} | {r['order']['in_order']} / {r['order']['flown']} | "
            f"{s.get('lag_p95_s')} | {s.get('items_written')} | "
            f"{r['patrol_cpu_s'] / max(1e-9, h):.0f} |")


def _loop_line(r: dict) -> str:
    """The patrol loop's worst gap between two handled messages (its summary), and where
    its laps were planned (PROTEAN_MAV_LAP_WORKER; none: a patrol before the worker)."""
    s = r.get("summary") or {}
    return (f"loop: worst gap {s.get('loop_max_gap_s')} s (ending at t = "
            f"{s.get('loop_max_gap_t_s')} s), laps planned off the loop "
            f"{s.get('laps_planned_off_loop')}, lap waits {s.get('lap_waits')}, min lead "
            f"{s.get('min_lead_s')} s; worker {os.environ.get('PROTEAN_MAV_LAP_WORKER', '-')}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", choices=("rover", "copter"), default="rover",
                    help="the campus patrol flown by a rover, or by a copter (take-off, then "
                         "the ring; at 10 m; the replay judged after the first 15 s)")
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--speedup", type=float, default=None,
                    help="the soak's speed-up (0: the highest probe that kept up; none: only "
                         "the probes)")
    ap.add_argument("--fallback-speedup", type=float, default=None,
                    help="with --speedup 0: the soak's speed-up when no probe kept up")
    ap.add_argument("--wall-budget-min", type=float, default=None,
                    help="fly no longer than this many wall minutes (hours cut to fit)")
    ap.add_argument("--probe", default="", help="speed-ups to try first, e.g. 2,4,8")
    ap.add_argument("--probe-hours", type=float, default=0.2)
    ap.add_argument("--warm-s", type=float, default=600.0,
                    help="patrol seconds before RSS growth is counted")
    ap.add_argument("--work", type=Path, default=None,
                    help="keep the runs' files here (the patrol's progress lines, the track)")
    ap.add_argument("--write", action="store_true", help="update BENCHMARKS.md")
    args = ap.parse_args(argv)
    started = f"{datetime.now(UTC):%H:%M}"
    load0 = pr.load_str()
    probes, res = [], None
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        for k, sp in enumerate(float(v) for v in args.probe.split(",") if v):
            p = soak(work / f"probe{k}", args.probe_hours, sp, warm_s=0.0, log=None,
                     vehicle=args.vehicle)
            probes.append(p)
            print(_row(p), flush=True)
            print(_loop_line(p), flush=True)
        speedup = args.speedup
        if speedup == 0:  # the highest probe that kept up
            kept = [p["speedup"] for p in probes if p.get("kept_up")]
            speedup = max(kept) if kept else args.fallback_speedup
        if speedup:
            hours = args.hours
            if args.wall_budget_min:  # what fits the wall time there is (said in the result)
                hours = min(hours, round(speedup * args.wall_budget_min / 60.0, 2))
            res = soak(work / "soak", hours, speedup, args.warm_s, vehicle=args.vehicle)
            res["hours_asked"] = args.hours
            print(_row(res), flush=True)
            print(_loop_line(res), flush=True)
    text = render(args, probes, res, started, load0, pr.load_str())
    print(text)
    if args.write:
        write_section(BEGIN, END, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
