"""Benchmark (issue 21): the learned adversary and keyed timing, as a user runs `assess`.

1. Training + 10,000 shots per path: `protean-mav assess MISSION --train-keys 4 --shots 10000
   --flight-time 1` on every path (whole command, cold start; wall time, CPU and the peak
   RSS of the command and its worker processes).
2. Keyed timing (the planner option of planning/keyed_timing.py, key-format version 5): the
   keyed AWG path, planned and flown, with the learned predictor, for each (spread, group)
   option: the best of all six predictors, "knows the route" and the learned one, the
   required speed (the fastest keyed segment, capped at the cruise limit: top speed less
   the reserve), items per lap (every DO_CHANGE_SPEED the option's mission carries) and
   MAE / MAA (the path is the same for every option; only its timing changes). On the
   campus patrol (shots in the danger zone), the large-obstacle scene (shots near the
   obstacles) and case 2's square (sharp 90-degree corners, shots everywhere).

3. The floor under every predictor (`--part floor`, no training): on the same keyed AWG
   path of each option, the shots drawn as `assess` draws them (seed 0, 10,000), the share
   of shots an adversary who knew the vehicle's *true* position and velocity at the
   decision moment would hit by extrapolating that velocity in a straight line to the
   arrival (aim 1 s + T_f 1 s; hit radius 0.5 m) - the moments when the next seconds hold no
   turn and no speed change -, and, on the plan, the share of the exposed time whose next
   T_f = 1 s and next 2 s pass no waypoint and no speed change. The key moves neither
   without shorter segments (more items per lap).

Run: `flock /work/heavy.lock python -m bench.bench_learned [--quick] [--part training|options|floor]`
(prints Markdown for BENCHMARKS.md and docs/adversary.md; the raw JSON goes to
docs/adversary_learned_PART.json). `--part plot` draws docs/figures/adversary_pareto.png
from docs/adversary_learned_options.json and docs/adversary_replay_sitl.json (matplotlib;
no assessment runs). The hit rates do not depend on the machine's load (same
seed, same numbers); the times and memory do.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MISSIONS = ROOT / "missions"
#: (scene, exposure, keyed timing options (spread, group)): group 4 adds a DO_CHANGE_SPEED
#: per 4 zig-zag segments, at most 1.25x today's items; the campus patrol's speed headroom
#: (cruise limit / speed) is 1.51, the two scenes' 1.10: above it the speeds are capped.
SCENES = (("campus_patrol", ["--exposure", "danger"], (None, (0.4, 4), (0.6, 4))),
          ("scene_large", ["--exposure", "obstacles"], (None, (0.4, 4))),
          ("case2_square", ["--exposure", "everywhere"], (None, (0.4, 4))))


def assess(mission: str, extra: list[str]) -> tuple[dict, float, float, float]:
    """(result, wall s, CPU s of the command and its children, peak RSS MiB)."""
    exe = Path(sys.executable).with_name("protean-mav")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([str(exe), "assess", str(MISSIONS / f"{mission}.geojson"), *extra,
                           "--json", "-q"], check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return json.loads(proc.stdout), wall, cpu, after.ru_maxrss / 1024.0


def timing_figures(mission: str, option) -> tuple[float, float, float, float, float]:
    """(required speed, cruise limit, items per lap, MAE, MAA) of the keyed AWG plan of
    ``mission`` with the seed-0 key of assess, under keyed timing ``option``."""
    sys.path.insert(0, str(ROOT))
    from protean_mav.adversary.assess import derived_sources
    from protean_mav.chaos import KEYED_TIMING_VERSION, KeyedSource
    from protean_mav.mission.geojson import load_mission
    from protean_mav.planning.metrics import plan_metrics
    from protean_mav.planning.parameters import cruise_limit_mps, resolve_new_mission
    from protean_mav.planning.plan_mission import plan_geo_mission

    geo = resolve_new_mission(load_mission(MISSIONS / f"{mission}.geojson"))
    _cat, keyed = derived_sources(0)
    if option is not None:  # the planner option itself: the version 5 recipe
        keyed = KeyedSource(keyed.secret, KEYED_TIMING_VERSION, option)
    planned = plan_geo_mission(geo, source=keyed)
    plan = planned.plan
    sp = planned.segment_speeds_mps
    speed = plan.speed_mps if sp is None else float(sp.max())
    items = (len(plan.path) + len(planned.speed_changes)) / plan.laps  # waypoints + speeds
    m = plan_metrics(plan)
    limit = cruise_limit_mps(planned.local.params) or float("nan")
    return speed, limit, items, float(m.mae_m), float(m.maa_rad)


def best(rows, track: str):
    sel = [r for r in rows if r["track"] == track and r["flight_s"] == 1.0]
    top = max(sel, key=lambda r: r["rate"])
    return top, {r["predictor"]: r for r in sel}


def pct(r) -> str:
    return f"{100 * r['rate']:.1f} [{100 * r['ci99'][0]:.1f}, {100 * r['ci99'][1]:.1f}]"


def main() -> int:
    quick = "--quick" in sys.argv
    parts = ("training", "options")
    if "--part" in sys.argv:
        parts = (sys.argv[sys.argv.index("--part") + 1],)
    if parts == ("plot",):
        print(pareto_table())
        return plot()
    shots = "2000" if quick else "10000"
    out: dict = {"date": date.today().isoformat(), "shots": int(shots), "runs": []}
    lines = [f"### The learned adversary and keyed timing ({date.today().isoformat()})", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}; load average at the start "
             f"{os.getloadavg()[0]:.1f} (shared machine).", ""]
    if "training" in parts:
        lines += training(shots, out)
    if "options" in parts:
        lines += options(shots, out)
    if "floor" in parts:
        lines += floor(int(shots), out)
    print("\n".join(lines))
    if not quick:
        name = "_".join(parts)
        (ROOT / "docs" / f"adversary_learned_{name}.json").write_text(
            json.dumps(out, indent=1, sort_keys=True))
    return 0


def training(shots: str, out: dict) -> list[str]:
    """1. training + shots on every path of the campus patrol."""
    args = ["--train-keys", "4", "--shots", shots, "--flight-time", "1", "--seed", "0",
            "--workers", "2"]
    res, wall, cpu, rss = assess("campus_patrol", args)
    out["runs"].append({"mission": "campus_patrol", "args": args, "wall_s": wall,
                        "cpu_s": cpu, "rss_mib": rss, "result": res})
    lines = [f"`protean-mav assess missions/campus_patrol.geojson {' '.join(args)}`: "
              f"{wall:.1f} s wall, {cpu:.1f} s CPU (command and workers), peak RSS "
              f"{rss:.0f} MiB - 9 paths, {len(res['rows'])} rows, 4 training keys "
              f"(27 training paths planned or flown, 9 models of 2 outputs).", "",
              "| path | best hand-made | learned |", "|---|---:|---:|"]
    for path, track in sorted({(r["path"], r["track"]) for r in res["rows"]}):
        sel = [r for r in res["rows"] if r["path"] == path and r["track"] == track]
        hand = max((r for r in sel if r["predictor"] != "learned"), key=lambda r: r["rate"])
        lr = next(r for r in sel if r["predictor"] == "learned")
        lines.append(f"| {path} ({track}) | {hand['predictor']} {pct(hand)} | {pct(lr)} |")
    return lines


def options(shots: str, out: dict) -> list[str]:
    """2. keyed timing's options on each scene."""
    lines = ["", "| scene | keyed timing (spread, group) | best flown | knows-route flown | "
             "learned flown | best planned | required speed / limit (m/s) | items per lap | "
             "MAE (m) | MAA (rad) | wall s |", "|---|---|---|---:|---:|---|---:|---:|---:|---:|---:|"]
    for mission, exp, opts in SCENES:
        for option in opts:
            args = ["--method", "awg", "--source", "keyed", *exp, "--train-keys", "4",
                    "--shots", shots, "--flight-time", "1", "--seed", "0", "--workers", "2"]
            if option is not None:
                args += ["--keyed-timing", f"{option[0]},{option[1]}"]
            res, wall, cpu, rss = assess(mission, args)
            speed, limit, items, mae, maa = timing_figures(mission, option)
            out["runs"].append({"mission": mission, "args": args, "wall_s": wall, "cpu_s": cpu,
                                "rss_mib": rss, "required_speed_mps": speed,
                                "cruise_limit_mps": limit, "items_per_lap": items,
                                "mae_m": mae, "maa_rad": maa, "result": res})
            rows = [r for r in res["rows"] if r["path"] == "awg-keyed"]
            bf, by_f = best(rows, "flown")
            bp, _ = best(rows, "planned")
            name = "none (today)" if option is None else f"{option[0]}, {option[1]}"
            lines.append(
                f"| {mission} | {name} | {bf['predictor']} {pct(bf)} | "
                f"{pct(by_f['knows-route'])} | {pct(by_f['learned'])} | "
                f"{bp['predictor']} {pct(bp)} | {speed:.3f} / {limit:.3f} | {items:.1f} | "
                f"{mae:.3f} | {maa:.3f} | {wall:.0f} |")
            print(lines[-1], file=sys.stderr, flush=True)
    return lines


def floor(shots: int, out: dict) -> list[str]:
    """3. the straight-line floor of each option (module docstring)."""
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from protean_mav.adversary.assess import build_scenario
    from protean_mav.adversary.shots import draw_shots, wilson_interval
    from protean_mav.mission.geojson import load_mission
    from protean_mav.planning.parameters import resolve_new_mission

    lines = ["", "| scene | keyed timing (spread, group) | straight-line floor, flown (true "
             "velocity, 2 s) | same, planned | planned: next 1 s / 2 s without a waypoint or "
             "speed change |", "|---|---|---:|---:|---:|"]
    for mission, exp, opts in SCENES:
        geo = resolve_new_mission(load_mission(MISSIONS / f"{mission}.geojson"))
        for option in opts:
            sc = build_scenario(geo, seed=0, paths=("awg-keyed",), flown=True,
                                exposure=exp[1], timing=option)
            row: dict = {"mission": mission, "option": option}
            cells = []
            for spec in sc.specs:  # planned, then flown
                tg = spec.target
                rng = np.random.default_rng(np.random.SeedSequence([0, 7]))
                t0, _obs, truth, _wp = draw_shots(tg, sc.observer, sc.shooter, shots, rng)
                h = float(sc.shooter.horizons_s[0])  # aim + T_f = 1 s
                eps = 0.05  # the true velocity: the track's over the last 50 ms
                now = tg.at(t0)
                vel = (now - tg.at(t0 - eps)) / eps
                hit = np.hypot(*(now + h * vel - truth[:, 0]).T) <= sc.shooter.radius_m
                k = int(hit.sum())
                lo, hi = wilson_interval(k, shots)
                track = "flown" if tg.flown else "planned"
                row[track] = {"rate": k / shots, "hits": k, "ci99": [lo, hi]}
                cells.append((track, pct(row[track])))
                if not tg.flown:  # the plan: no waypoint (a turn) and no speed change ahead
                    turns = np.asarray(tg.t_s, dtype=float)  # every planned point is a turn
                    for w in (1.0, h):
                        nxt = np.searchsorted(turns, t0, side="right")
                        clear = turns[np.minimum(nxt, len(turns) - 1)] > t0 + w
                        row[f"planned_clear_{w:g}s"] = float(np.mean(clear))
            by = dict(cells)
            name = "none (today)" if option is None else f"{option[0]}, {option[1]}"
            lines.append(f"| {mission} | {name} | {by['flown']} | {by['planned']} | "
                         f"{100 * row['planned_clear_1s']:.1f} / "
                         f"{100 * row[f'planned_clear_{h:g}s']:.1f} % |")
            out["runs"].append(row)
            print(lines[-1], file=sys.stderr, flush=True)
    return lines


def pareto_table() -> str:
    """docs/adversary.md's Pareto table from the two raw JSON files: per scene and option the
    best of six flown and planned, the cost (speed, items) and the SITL replay p95."""
    runs = json.loads((ROOT / "docs" / "adversary_learned_options.json").read_text())["runs"]
    sitl_file = ROOT / "docs" / "adversary_replay_sitl.json"
    sitl = json.loads(sitl_file.read_text())["rows"] if sitl_file.exists() else []
    floor_file = ROOT / "docs" / "adversary_learned_floor.json"
    floors = json.loads(floor_file.read_text())["runs"] if floor_file.exists() else []
    base = {r["mission"]: r["items_per_lap"] for r in runs if "--keyed-timing" not in r["args"]}
    lines = ["| scene | keyed timing (spread, group) | best flown | best planned | straight-line "
             "floor, flown | required speed / limit (m/s) | items per lap (x without) | "
             "replay p95 on the SITL (m) | MAE (m) / MAA (rad) |",
             "|---|---|---|---|---:|---:|---:|---:|---:|"]
    for r in runs:
        opt = (r["args"][r["args"].index("--keyed-timing") + 1]
               if "--keyed-timing" in r["args"] else None)
        rows = [x for x in r["result"]["rows"] if x["path"] == "awg-keyed"]
        bf, _ = best(rows, "flown")
        bp, _ = best(rows, "planned")
        want = None if opt is None else [float(v) for v in opt.split(",")]
        fl = [x for x in sitl if x["mission"] == r["mission"] and
              (x["option"] is None if want is None else
               x["option"] is not None and [float(v) for v in x["option"]] == want)]
        p95 = f"{fl[0]['p95_m']:.3f}" if fl else "not flown"
        fo = [x for x in floors if x["mission"] == r["mission"] and
              (x["option"] is None if want is None else
               x["option"] is not None and [float(v) for v in x["option"]] == want)]
        floor = f"{100 * fo[0]['flown']['rate']:.1f}" if fo else "-"
        lines.append(
            f"| {r['mission']} | {'none (today)' if opt is None else opt.replace(',', ', ')} | "
            f"{bf['predictor']} {pct(bf)} | {bp['predictor']} {pct(bp)} | {floor} | "
            f"{r['required_speed_mps']:.3f} / {r['cruise_limit_mps']:.3f} | "
            f"{r['items_per_lap']:.1f} ({r['items_per_lap'] / base[r['mission']]:.2f}x) | "
            f"{p95} | {r['mae_m']:.3f} / {r['maa_rad']:.3f} |")
    return "\n".join(lines)


def plot() -> int:
    """docs/figures/adversary_pareto.png: the best flown hit rate (99 % interval) of each
    keyed timing option against its items per lap (relative to the scene's plan without it)
    and its required speed against the cruise limit, one colour per scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = json.loads((ROOT / "docs" / "adversary_learned_options.json").read_text())["runs"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    colours = {"campus_patrol": "tab:blue", "scene_large": "tab:red", "case2_square": "tab:green"}
    base = {r["mission"]: r["items_per_lap"] for r in runs if "--keyed-timing" not in r["args"]}
    for r in runs:
        rows = [x for x in r["result"]["rows"] if x["path"] == "awg-keyed"]
        top, _ = best(rows, "flown")
        opt = (r["args"][r["args"].index("--keyed-timing") + 1]
               if "--keyed-timing" in r["args"] else "none")
        y, lo, hi = (100 * top["rate"], 100 * top["ci99"][0], 100 * top["ci99"][1])
        xs = (r["items_per_lap"] / base[r["mission"]],
              r["required_speed_mps"] / r["cruise_limit_mps"])
        for ax, x in zip(axes, xs):
            ax.errorbar([x], [y], yerr=[[y - lo], [hi - y]], fmt="o", capsize=3,
                        color=colours[r["mission"]])
            ax.annotate(opt, (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
    for ax in axes:
        ax.axhline(20.0, ls="--", color="grey", lw=1)
        ax.grid(alpha=0.3)
    axes[0].axvline(1.25, ls=":", color="grey", lw=1)
    axes[0].set_xlabel("items per lap / without keyed timing (bound 1.25)")
    axes[1].set_xlabel("fastest segment / cruise limit (bound 1)")
    axes[0].set_ylabel("best of six predictors, flown, T_f = 1 s (%)")
    for name, c in colours.items():
        axes[1].plot([], [], "o", color=c, label=name)
    axes[1].legend(fontsize=8, loc="lower left")
    axes[1].set_xlim(right=1.06)
    fig.suptitle("Keyed timing (spread, group): hit rate against its cost; dashed: the 20 % "
                 "target", fontsize=10)
    fig.tight_layout()
    out = ROOT / "docs" / "figures" / "adversary_pareto.png"
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
