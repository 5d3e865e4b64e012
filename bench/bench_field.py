"""Benchmark: field scale (issue 23) - a 12.3 km perimeter, today's code and this tree
side by side in the same run.

The route: a 64-vertex closed perimeter of 12.3 km (an irregular ring, fixed seed), written
as a QGroundControl rover mission (.plan) and imported with `protean-mav import`, then
planned at 2 m/s (`plan --speed 2`: v of eq. (9); about 6,100 waypoints per lap), as the
issue's user did. The baseline is another git revision of this repository (default `main`),
unpacked with `git archive` into a temporary folder and run with PYTHONPATH pointing at it,
so both run on the same machine at the same time, alternating.

Measured:
- `plan` cold (a fresh interpreter per run, whole command, a fresh key each time);
- the kinematic schedule of one rover lap alone (in a fresh process: `kinematic_track` on the
  same planned mission - the cat-map state and alpha fixed so both revisions fly the same
  waypoints), in simulated seconds per CPU second and per wall second;
- `replay --at` cold at the start, the middle and the end of the planned lap;
- entropy sources: AWG points per second of `plan_local` (5 km square, 5 laps, 250,000
  points) with the cat map and the keyed source of new keys (version 2's HMAC per point
  before, version 3's SHAKE256 streams now);
- alpha_max (Sec. 4: 20 laps) on the field route.

Run: `python -m bench.bench_field [--baseline REV] [--repeats N] [--write]`; `--write`
replaces the section in BENCHMARKS.md. Record figures under `flock /work/heavy.lock`.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from datetime import date
from pathlib import Path

from bench import cpu_model

ROOT = Path(__file__).resolve().parent.parent
BEGIN = "<!-- section: field (bench/bench_field.py, planning/, sim/closed_form.py, chaos.py) -->"
END = "<!-- end section: field -->"

PERIMETER_M = 12_300.0
VERTICES = 64


def field_plan(path: Path) -> None:
    """Write the perimeter as a QGroundControl rover mission (.plan)."""
    import numpy as np
    from pyproj import Geod

    rng = np.random.default_rng(23)
    lon0, lat0 = 8.54, 47.39
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, VERTICES))
    r = 1900.0 * (1.0 + 0.15 * np.sin(3.0 * ang) + 0.05 * rng.standard_normal(VERTICES))
    x, y = r * np.cos(ang), 0.75 * r * np.sin(ang)
    length = np.hypot(np.diff(np.r_[x, x[0]]), np.diff(np.r_[y, y[0]])).sum()
    x, y = x * PERIMETER_M / length, y * PERIMETER_M / length
    lon, lat, _ = Geod(ellps="WGS84").fwd(np.full(VERTICES, lon0), np.full(VERTICES, lat0),
                                           np.degrees(np.arctan2(x, y)), np.hypot(x, y))
    ring = [*zip(lon.tolist(), lat.tolist())]
    ring.append(ring[0])
    items = [{"AMSLAltAboveTerrain": None, "Altitude": 0, "AltitudeMode": 1,
              "autoContinue": True, "command": 16, "doJumpId": k, "frame": 3,
              "params": [0, 0, 0, None, la, lo, 0], "type": "SimpleItem"}
             for k, (lo, la) in enumerate(ring, start=1)]
    doc = {"fileType": "Plan", "geoFence": {"circles": [], "polygons": [], "version": 2},
           "groundStation": "QGroundControl",
           "mission": {"cruiseSpeed": 15, "firmwareType": 3, "globalPlanAltitudeMode": 1,
                       "hoverSpeed": 5, "items": items,
                       "plannedHomePosition": [ring[0][1], ring[0][0], 400.0],
                       "vehicleType": 10, "version": 2},
           "rallyPoints": {"points": [], "version": 2}, "version": 1}
    path.write_text(json.dumps(doc, indent=4))


# Run inside each revision (PYTHONPATH = its tree): APIs both have.
PROBE = textwrap.dedent('''
    import json, sys, time
    from dataclasses import replace
    import numpy as np
    import protean_mav
    from protean_mav.mission.geojson import load_mission
    from protean_mav.planning import plan_mission as pm
    from protean_mav.planning.parameters import resolve_new_mission
    from protean_mav.planning.planner import plan_local, estimate_alpha_max
    from protean_mav.planning.schedule import kinematic_track
    from protean_mav.chaos import CatMapSource, KeyedSource
    what, mission = sys.argv[1], sys.argv[2]

    def best_of(fn, n):
        """(best seconds, last result) of n calls of fn()."""
        best = 1e9
        for _ in range(n):
            t0 = time.perf_counter()
            result = fn()
            best = min(best, time.perf_counter() - t0)
        return best, result

    def field_route(mission):
        """The field route in local metres (closed) and t_max at 2 m/s."""
        geo = resolve_new_mission(load_mission(mission))
        local = __import__("protean_mav.mission.geojson", fromlist=["localize"]).localize(
            replace(geo, params=replace(geo.params, speed_mps=2.0)))[0]
        route = np.asarray(local.route_xy, float)
        if not np.array_equal(route[0], route[-1]):
            route = np.vstack([route, route[:1]])
        return route, float(np.hypot(*np.diff(route, axis=0).T).sum()) / 2.0

    out = {"tree": protean_mav.__file__}
    if what in ("schedule", "schedule_py"):
        from protean_mav.sim import closed_form
        if what == "schedule_py":  # this tree's Python closed form, the kernel not used
            closed_form._kernel = None
        out["kernel"] = getattr(closed_form, "_kernel", None) is not None
        geo = resolve_new_mission(load_mission(mission))
        p = replace(geo.params, speed_mps=2.0, alpha_m=6.0, timing="constant-speed")
        planned = pm.plan_geo_mission(replace(geo, params=p), 0.4, 0.644)
        planned = replace(planned, geo=replace(planned.geo, params=replace(
            planned.geo.params, timing="kinematic")))
        c0, w0 = time.process_time(), time.perf_counter()
        track = kinematic_track(planned)
        out.update(cpu_s=time.process_time() - c0, wall_s=time.perf_counter() - w0,
                   flown_s=float(track.t_s[-1]) if hasattr(track, "t_s") else track.duration_s,
                   waypoints=len(planned.plan.path),
                   reach_s=[e.t_s for e in track.events])
    elif what == "stepped":  # the follower stepped at 50 Hz, as the SITL flies it
        geo = resolve_new_mission(load_mission(mission))
        p = replace(geo.params, speed_mps=2.0, alpha_m=6.0, timing="constant-speed")
        planned = pm.plan_geo_mission(replace(geo, params=p), 0.4, 0.644)
        planned = replace(planned, geo=replace(planned.geo, params=replace(
            planned.geo.params, timing="kinematic")))
        c0 = time.process_time()
        track = kinematic_track(planned, key_version=2)
        out.update(cpu_s=time.process_time() - c0, reach_s=[e.t_s for e in track.events])
    elif what == "sources":
        square = np.array([(0, 0), (0, 5000), (5000, 5000), (5000, 0), (0, 0)], dtype=float)
        for src in (CatMapSource(0.4, 0.644), KeyedSource(bytes(range(32)))):
            best, plan = best_of(lambda: plan_local(square, 20000 / 0.4, 0.4, 0.644, 1.7, laps=5,
                                                    source=src), 5)
            laps_, legs_ = np.repeat(np.arange(5), 4), np.tile(np.arange(4), 5)
            alone, _ = best_of(lambda: src.unit_points(laps_, legs_, np.full(20, 12500)), 5)
            out[src.name] = {"points": int(plan.is_awg.sum()), "best_s": best,
                             "alone_best_s": alone, "alone_points": 250000}
    elif what == "scaling":
        # plan_local's cost against route vertices N (a ring, M_i ~ 2 per leg) and against
        # the points K of the field route (laps 1, 4, 16), this tree only
        rows = []
        for n in (1000, 4000, 16000):
            ang = np.linspace(0.0, 2.0 * np.pi, n + 1)
            ring = np.column_stack([np.cos(ang), np.sin(ang)]) * (n * 3.0 / (2.0 * np.pi))
            ring[-1] = ring[0]
            L = float(np.hypot(*np.diff(ring, axis=0).T).sum())
            best, plan = best_of(lambda: plan_local(ring, L, 0.4, 0.644, 0.5, laps=1), 3)
            rows.append({"vertices": n, "points": len(plan.path), "best_s": best})
        out["vertices"] = rows
        route, tmax = field_route(mission)
        rows = []
        for laps in (1, 4, 16):
            best, plan = best_of(lambda: plan_local(route, tmax, 0.4, 0.644, 6.0, laps=laps), 3)
            rows.append({"laps": laps, "points": len(plan.path), "best_s": best})
        out["points"] = rows
    elif what == "alpha":
        route, tmax = field_route(mission)
        try:  # version 2's keyed points, which both revisions draw
            keyed = KeyedSource(bytes(range(32)), key_version=2)
        except TypeError:
            keyed = KeyedSource(bytes(range(32)))
        for name, src in (("catmap", CatMapSource(0.4, 0.644)), ("keyed", keyed)):
            best, a = best_of(lambda: estimate_alpha_max(route, tmax, None, None, 4.25, source=src,
                                                         sim_laps=20), 3)
            out[name] = {"alpha_max_m": a, "best_s": best}
    print(json.dumps(out))
''')


def run_probe(tree: Path, what: str, mission: Path, probe: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, str(probe), what, str(mission)], env=env,
                          capture_output=True, text=True, check=True, cwd=tempfile.gettempdir())
    return json.loads(proc.stdout)


def cli(tree: Path, *args: str, cache: str | None = None) -> tuple[float, str, float, float]:
    """Wall seconds, stdout, CPU seconds and peak resident MiB of one cold
    `python -m protean_mav ...` run of ``tree``; ``cache``: its schedule cache folder
    (PROTEAN_MAV_CACHE_DIR; "off": none)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    if cache is not None:
        env["PROTEAN_MAV_CACHE_DIR"] = cache
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-m", "protean_mav", *args], env=env,
                                stdout=out, stderr=err, text=True, cwd=tempfile.gettempdir())
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if proc.returncode != 0:
        raise RuntimeError(f"protean-mav {' '.join(args)} failed: {stderr.strip()}")
    return wall, stdout, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def unpack(rev: str, dest: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    # the package reaches missions/ and sitl/ through symlinks, which git archive keeps
    build_extensions(dest)
    compile_bytecode(dest)
    return dest


def build_extensions(tree: Path) -> None:
    """Build the revision's compiled extensions (the schedule kernel, where it has one) in
    place, as `pip install` builds them from pyproject.toml's [tool.setuptools.ext-modules]:
    a `git archive` holds their sources only."""
    import tomllib

    cfg = tomllib.loads((tree / "pyproject.toml").read_text())
    mods = cfg.get("tool", {}).get("setuptools", {}).get("ext-modules", [])
    if not mods:
        return
    spec = [(m["name"], [str(tree / f) for f in m["sources"]], m.get("extra-compile-args", []))
            for m in mods]
    with tempfile.TemporaryDirectory() as tmp:  # not in the tree: its pyproject is not read
        code = ("from setuptools import Extension, setup; "
                f"setup(name='bench-build', ext_modules=[Extension(n, s, extra_compile_args=a) "
                f"for n, s, a in {spec!r}], script_args=['-q', 'build_ext', '--build-lib', "
                f"{str(tree)!r}, '--build-temp', {tmp!r}])")
        subprocess.run([sys.executable, "-c", code], cwd=tmp, check=True, capture_output=True)


def compile_bytecode(tree: Path) -> None:
    """Byte-compile the tree's package, as `pip install` leaves an installed one: a cold
    run then reads bytecode instead of compiling ~80 modules (about 0.2 s here), which a
    user's machine does once, not per command (PYTHONDONTWRITEBYTECODE, set on some
    machines, would otherwise make every run compile)."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(tree / "protean_mav")],
                   check=True, capture_output=True)


def fmt(xs: list[float]) -> str:
    return f"{min(xs):.2f} / {statistics.median(xs):.2f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="main", help="git revision of today's code")
    ap.add_argument("--revision", default=None,
                    help="git revision of the new code (default: this working tree)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="replace the section in BENCHMARKS.md")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    started = time.strftime("%H:%M UTC", time.gmtime())
    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        base_dir = tmp / "baseline"
        base_dir.mkdir()
        new_tree = ROOT
        if not args.revision:
            compile_bytecode(ROOT)
        if args.revision:
            new_tree = tmp / "revision"
            new_tree.mkdir()
            unpack(args.revision, new_tree)
        trees = {"today": unpack(args.baseline, base_dir), "this tree": new_tree}
        field_plan(tmp / "field.plan")
        mission = tmp / "field.geojson"
        cli(new_tree, "import", str(tmp / "field.plan"), "-o", str(mission))
        probe = tmp / "probe.py"
        probe.write_text(PROBE)
        cache = tmp / "cache"  # the schedule cache `plan` fills and `replay` reads
        for label in trees:
            rows[label] = {"plan": [], "plan_cpu": [], "plan_rss": [], "replay": {},
                           "replay_cpu": {}, "info": None}
        for k in range(args.repeats):
            for label, tree in trees.items():
                out = tmp / f"{label.replace(' ', '_')}_{k}"
                wall, stdout, cpu, rss = cli(tree, "plan", str(mission), "-o", str(out),
                                             "--speed", "2", "--json", cache=str(cache))
                rows[label]["plan"].append(wall)
                rows[label]["plan_cpu"].append(cpu)
                rows[label]["plan_rss"].append(rss)
                rows[label]["info"] = json.loads(stdout)
                rows[label]["key"] = out / "patrol.key"
                print(f"plan {label}: {wall:.2f} s", file=sys.stderr, flush=True)
        for label in trees:
            flown = rows[label]["info"]["flown_duration_s"]
            rows[label]["at"] = {"start": 10.0, "middle": 0.5 * flown, "end": flown - 10.0}
            for where in rows[label]["at"]:
                for kind in ("", "off "):
                    rows[label]["replay"][kind + where] = []
                    rows[label]["replay_cpu"][kind + where] = []
        for where in ("start", "middle", "end"):
            for _ in range(args.repeats):
                for label, tree in trees.items():
                    for kind, c in (("", str(cache)), ("off ", "off")):
                        if kind and label == "today":
                            continue  # today's code has no cache: its one row is this
                        r = cli(tree, "replay", str(rows[label]["key"]), "--at",
                                f"{rows[label]['at'][where]:.1f}", cache=c)
                        rows[label]["replay"][kind + where].append(r[0])
                        rows[label]["replay_cpu"][kind + where].append(r[2])
        for label in trees:
            print(f"replay {label}: {rows[label]['replay']}", file=sys.stderr, flush=True)
        # the probes alternate between the trees, each repeated: the best of the runs is
        # the least disturbed by whatever else the machine is doing
        for label in trees:
            rows[label].update(schedule=[], sources=[])
        for _ in range(args.repeats):
            for label, tree in trees.items():
                rows[label]["schedule"].append(run_probe(tree, "schedule", mission, probe))
                rows[label]["sources"].append(run_probe(tree, "sources", mission, probe))
        for label, tree in trees.items():
            rows[label]["sources"] = {
                name: {"points": runs[0][name]["points"],
                       "alone_points": runs[0][name]["alone_points"],
                       "best_s": min(r[name]["best_s"] for r in runs),
                       "alone_best_s": min(r[name]["alone_best_s"] for r in runs)}
                for runs in [rows[label]["sources"]] for name in ("catmap", "keyed")}
            rows[label]["alpha"] = run_probe(tree, "alpha", mission, probe)
            if label == "this tree":
                rows[label]["schedule_py"] = [run_probe(tree, "schedule_py", mission, probe)
                                              for _ in range(args.repeats)]
                rows[label]["scaling"] = run_probe(tree, "scaling", mission, probe)
                rows[label]["stepped"] = run_probe(tree, "stepped", mission, probe)
            print(f"probes {label}: done", file=sys.stderr, flush=True)
    load1 = os.getloadavg()
    text = report(rows, args, load0, load1, started)
    print(text)
    if args.write:
        sys.path.insert(0, str(ROOT))
        from bench import write_section

        write_section(BEGIN, END, text)
    return 0


def report(rows: dict, args, load0, load1, started: str) -> str:
    today, new = rows["today"], rows["this tree"]
    lines = [BEGIN, "",
             f"### Field scale: a 12.3 km perimeter, today's code and this tree ({date.today()})",
             "",
             f"Machine: {platform.machine()}, {cpu_model()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; `python -m bench.bench_field --baseline "
             f"{args.baseline}{' --revision ' + args.revision if args.revision else ''} "
             f"--repeats {args.repeats}` (started {started}); load average "
             f"{load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} at the start, "
             f"{load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} at the end (the machine is "
             "shared with other engineers' work). Today = `" + args.baseline + "`, run from "
             "`git archive` in the same run, alternating with this tree.", ""]
    ti, ni = today["info"], new["info"]
    lines += ["Route: 64-vertex closed perimeter, 12,300 m, a QGroundControl rover .plan "
              "imported with `protean-mav import`, planned with `plan --speed 2 --json` "
              f"(fresh key per run). Last run: today {ti['waypoints']:,} waypoints, alpha_max "
              f"{ti['alpha_max_m']} m, alpha {ti['alpha_m']} m, flown {ti['flown_duration_s']:,} s; "
              f"this tree {ni['waypoints']:,} waypoints, alpha_max {ni['alpha_max_m']} m, alpha "
              f"{ni['alpha_m']} m, flown {ni['flown_duration_s']:,} s.", ""]
    lines += ["| measure | today | this tree | target |", "|---|---|---|---|"]
    lines.append(f"| `plan` cold, whole command, best / median s | {fmt(today['plan'])} | "
                 f"{fmt(new['plan'])} | <= 1.5 s |")
    lines.append(f"| ... CPU s (user + system), best / median | {fmt(today['plan_cpu'])} | "
                 f"{fmt(new['plan_cpu'])} | |")
    lines.append(f"| ... peak resident MiB, max | {max(today['plan_rss']):.0f} | "
                 f"{max(new['plan_rss']):.0f} | |")
    for where in ("start", "middle", "end"):
        lines.append(f"| `replay --at` cold, {where} of the lap, schedule cache filled by "
                     "`plan`, best / median s (CPU s best) | "
                     f"{fmt(today['replay'][where])} ({min(today['replay_cpu'][where]):.2f}) | "
                     f"{fmt(new['replay'][where])} ({min(new['replay_cpu'][where]):.2f}) "
                     "| < 0.5 s |")
    for where in ("start", "middle", "end"):
        w = "off " + where
        lines.append(f"| `replay --at` cold, {where} of the lap, no cache (first replay on "
                     f"a machine), best / median s (CPU s best) | (as above) | "
                     f"{fmt(new['replay'][w])} ({min(new['replay_cpu'][w]):.2f}) | < 0.5 s |")

    def sched(rs):
        cpu = min(r["cpu_s"] for r in rs)
        wall = min(r["wall_s"] for r in rs)
        flown = rs[0]["flown_s"]
        return cpu, wall, flown

    tc, tw, tf = sched(today["schedule"])
    nc, nw, nf = sched(new["schedule"])
    lines.append(f"| kinematic schedule of the lap ({tf:,.0f} s of flight), best CPU s / wall s "
                 f"| {tc:.2f} / {tw:.2f} | {nc:.2f} / {nw:.2f} | |")
    lines.append(f"| ... x real time (CPU / wall) | {tf / tc:,.0f}x / {tf / tw:,.0f}x | "
                 f"{nf / nc:,.0f}x / {nf / nw:,.0f}x | >= 20,000x |")
    pc, pw, pf = sched(new["schedule_py"])
    lines.append(f"| ... this tree without the compiled kernel (its Python closed form), best "
                 f"CPU s / wall s, x real time (CPU) | - | {pc:.2f} / {pw:.2f}, {pf / pc:,.0f}x | |")
    lines.append(f"| ... compiled kernel in use | {'yes' if today['schedule'][0].get('kernel') else 'no'} "
                 f"| {'yes' if new['schedule'][0].get('kernel') else 'no'} | |")
    same = today["schedule"][0]["reach_s"]
    mine = new["schedule"][0]["reach_s"]
    steps_differ = sum(1 for a, b in zip(same, mine) if round(a / 0.02) != round(b / 0.02))
    lines.append(f"| waypoints reached at another physics step than today's schedule "
                 f"| - | {steps_differ + abs(len(same) - len(mine))} of {len(mine):,} | 0 |")
    py_reach = new["schedule_py"][0]["reach_s"]
    lines.append(f"| ... than this tree's Python closed form | - | "
                 f"{sum(1 for a, b in zip(py_reach, mine) if a != b) + abs(len(py_reach) - len(mine))}"
                 f" of {len(mine):,} | 0 |")
    stepped = new["stepped"]["reach_s"]
    off = sum(1 for a, b in zip(stepped, mine) if round(a / 0.02) != round(b / 0.02))
    lines.append(f"| ... than the follower stepped at 50 Hz (the SITL's; {new['stepped']['cpu_s']:.1f} "
                 f"s CPU) | - | {off + abs(len(stepped) - len(mine))} of {len(mine):,} | 0 |")
    for what, pts, best in (("`plan_local` AWG points/s (5 km square, 5 laps)", "points",
                             "best_s"),
                            ("the source alone (`unit_points`, 250,000 points) points/s",
                             "alone_points", "alone_best_s")):
        for name in ("catmap", "keyed"):
            t, n = today["sources"][name], new["sources"][name]
            lines.append(f"| {what}, {name} | {t[pts] / t[best]:,.0f} | {n[pts] / n[best]:,.0f} "
                         f"| {'>= 2,000,000' if name == 'keyed' else 'unchanged'} |")
    for name in ("catmap", "keyed"):
        ta, na = today["alpha"][name], new["alpha"][name]
        lines.append(f"| alpha_max, field route, 20 laps, 4.25 m/s, {name} (v2 points): best s "
                     f"(value m) | {ta['best_s']:.2f} ({ta['alpha_max_m']!r}) | "
                     f"{na['best_s']:.3f} ({na['alpha_max_m']!r}) | same value |")
    sc = new["scaling"]
    lines += ["", "Planner (`plan_local`, no danger zone, no obstacle) against its input, this "
              "tree, best of 3:", "", "| route vertices | points | best s | us per point |",
              "|---|---|---|---|"]
    for r in sc["vertices"]:
        lines.append(f"| {r['vertices']:,} | {r['points']:,} | {r['best_s']:.3f} | "
                     f"{1e6 * r['best_s'] / r['points']:.1f} |")
    lines += ["", "| field route, laps | points | best s | us per point |", "|---|---|---|---|"]
    for r in sc["points"]:
        lines.append(f"| {r['laps']} | {r['points']:,} | {r['best_s']:.3f} | "
                     f"{1e6 * r['best_s'] / r['points']:.1f} |")
    lines += ["", END]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
