"""Reproduce the seed paper's Sec. 5 end to end: fly missions offline with the four methods
and put our numbers beside the paper's.

- ``fly(planned, method, ...)`` flies one mission (a ``pipeline.PlannedMission``) with the
  offline robot (``sim.offline.run_offline``), TangentBug and the range sensor against
  *every* obstacle of the mission (known and unknown) -- method ``none`` (the reference
  route), ``awg`` (the planned protean path), ``fto`` (the reference route with fictive
  temporary obstacles, docs/fto.md) or ``hybrid`` (``sim.hybrid``: AWG, plus FTOs while the
  robot follows an obstacle boundary, docs/hybrid.md).
- ``track_metrics`` and ``near_obstacle_metrics`` measure a flown track;
- ``evaluate(quick=...)`` runs case studies 1 and 2 and the obstacle scenes of missions/
  and returns the results rows; ``results_markdown`` renders them with the paper's numbers.

Flown-track metrics (our definitions, docs/results.md): MAE is eq. (11) against the
reference route with L = 120 points per lap; MAA, RA and ANDC are computed on the track
sampled every tau_s = 1 s (the paper's tau; the raw track has one point per 0.05 s physics
step), a "direction change" there being a turn of more than 0.1 rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .metrics import angle_range, describe_range, direction_changes, maa, mae

METHODS = ("none", "awg", "fto", "hybrid")
PAPER_STATE = (0.4, 0.644)
POINTS_PER_LAP = 120
TRACK_SAMPLE_S = 1.0  # tau of the paper
TURN_MIN_RAD = 0.1  # a flown-track direction change
LARGE_AREA_M2 = 4.0  # an obstacle at least this big is "large" (near-obstacle metrics)
NEAR_M = 1.0  # "near" a large obstacle: within this distance of it
HUG_M = 0.3  # closer than this to an obstacle: hugging its boundary (TangentBug keeps 0.15)
#: Extra cat-map states of the seed study: (frac(k phi), frac(k sqrt 2)), k = 1..5 -- far
#: from the short periodic orbits of small-denominator rational states.
SEED_STATES = tuple((math.modf(k * 0.6180339887498949)[0], math.modf(k * 1.4142135623730951)[0])
                    for k in range(1, 6))
MISSIONS_DIR = Path(__file__).resolve().parent.parent / "missions"
SCENES = ("scene_small", "scene_medium", "scene_large", "scene_unknown")

#: The paper's numbers (Curiac et al. 2018, Sec. 5.1-5.2).
PAPER = {
    "case1_awg": {"required_speed_mps": 0.9651, "mae_m": 0.9352, "maa_rad": 0.7815,
                  "andc": 0.4024, "ra": "(-pi, pi]"},
    "case2_awg": {"mae_m": 0.7120, "maa_rad": 0.7854, "andc": 0.4024, "ra": "(-pi, pi]"},
    "case2_fto": {"mae_m": 1.5769, "maa_rad": 0.3681, "andc": 0.4024, "ra": "[-pi/2, pi/2]"},
}


@dataclass
class Flight:
    """One offline flight and what was measured on it."""

    name: str
    method: str
    run: object  # sim.offline.OfflineRun
    waypoints: np.ndarray
    reference: np.ndarray  # the reference route flown over all laps
    world: object  # sim.world.World
    speed_mps: float
    laps: int = 1
    fictive: list = field(default_factory=list)  # (polygon, onset mission time s)
    violations: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.run.ok and not self.violations


def load_planned(path, state=PAPER_STATE, laps: int | None = None):
    """Plan a mission file with cat-map state ``state`` - or an entropy source of
    protean_mav.chaos - optionally overriding its laps."""
    from .geo import load_mission
    from .pipeline import plan_geo_mission

    geo = load_mission(path)
    if laps is not None:
        geo = replace(geo, params=replace(geo.params, laps=int(laps)))
    if hasattr(state, "unit_points"):
        return plan_geo_mission(geo, source=state)
    return plan_geo_mission(geo, *state)


def robot_speed(planned) -> float:
    """The paper's robot flies at its top speed (1 m/s); without one, the plan's speed."""
    p = planned.local.params
    return float(p.max_speed_mps) if p.max_speed_mps else float(planned.plan.speed_mps)


def fly(planned, method: str, *, world=None, speed_mps: float | None = None,
        sensor_range_m: float = 0.5, reach_radius_m: float = 0.05, fto_params=None,
        progress: Callable[[float, int, int], None] | None = None, name: str = "") -> Flight:
    """Fly ``planned`` with ``method`` (see the module docstring). ``world`` defaults to all
    of the mission's obstacles; ``fto_params`` to the FTO's documented seed."""
    from .sim.fto import FtoNavigator
    from .sim.hybrid import HybridNavigator
    from .sim.offline import run_offline
    from .sim.sensor import RangeSensor
    from .sim.tangentbug import TangentBug
    from .sim.world import World

    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if world is None:
        world = World.from_local_mission(planned.local)
    plan = planned.plan
    reference = plan.reference_path
    speed = robot_speed(planned) if speed_mps is None else float(speed_mps)
    dt_s = min(0.05, 0.1 / speed)
    built: list = []

    def make(w):
        bug = TangentBug(RangeSensor(w, radius_m=sensor_range_m))
        if method == "fto":
            nav = FtoNavigator(bug, fto_params)
        elif method == "hybrid":
            nav = HybridNavigator(bug, fto_params)
        else:
            nav = bug
        built.append(nav)
        return nav

    if method in ("awg", "hybrid"):
        wp, is_awg = plan.path, plan.is_awg
    else:
        wp, is_awg = reference, np.zeros(len(reference), dtype=bool)
    run = run_offline(wp, world, make, speed, dt_s, is_awg=is_awg,
                      reach_radius_m=reach_radius_m, progress=progress)
    fictive = []
    nav = built[0]
    if method == "fto":
        fictive = [(e.polygon, e.draw.onset_s) for e in nav.events if e.polygon is not None]
    elif method == "hybrid":
        fictive = [(e.polygon, t) for e, t in zip(nav.events, nav.placed_at_s)
                   if e.polygon is not None]
    f = Flight(name or planned.geo.name, method, run, np.asarray(wp), reference, world, speed,
               int(plan.laps), fictive)
    f.violations = world.check_track(run.xy)
    return f


def sample_track(t_s: np.ndarray, xy: np.ndarray, every_s: float = TRACK_SAMPLE_S) -> np.ndarray:
    """The track's positions every ``every_s`` seconds (linear interpolation), end included."""
    ts = np.arange(0.0, float(t_s[-1]), every_s)
    ts = np.append(ts, t_s[-1])
    return np.column_stack([np.interp(ts, t_s, xy[:, 0]), np.interp(ts, t_s, xy[:, 1])])


def track_metrics(flight: Flight) -> dict:
    """MAE (eq. 11, L = 120 per lap, against the reference route), and MAA, RA, ANDC of
    the track sampled every tau = 1 s."""
    run = flight.run
    L = POINTS_PER_LAP * flight.laps
    s = sample_track(run.t_s, run.xy)
    turns = direction_changes(s, "heading")
    n_turns = int(np.count_nonzero(np.abs(turns) > TURN_MIN_RAD))
    lo, hi = angle_range(s, "heading")
    return {
        "mae_m": mae(flight.reference, run.xy, L), "L": L,
        "maa_rad": maa(s, "orientation"), "maa_heading_rad": maa(s, "heading"),
        "andc_per_s": n_turns / float(run.t_s[-1]),
        "ra_rad": [lo, hi], "ra": describe_range(lo, hi),
        "time_s": float(run.t_s[-1]),
    }


def large_obstacles(world) -> list:
    return [o.polygon for o in world.obstacles if o.polygon.area >= LARGE_AREA_M2]


def near_obstacle_metrics(flight: Flight, predictable: Flight | None) -> dict | None:
    """Near large obstacles (within NEAR_M of one of at least LARGE_AREA_M2): time spent
    there, mean distance of the track there from ``predictable`` (the method-none track:
    TangentBug alone, the detour an adversary can foresee), and the MAA (line orientation)
    of the 1 s-sampled track there. None when the scene has no large obstacle."""
    import shapely
    from shapely.geometry import LineString

    big = large_obstacles(flight.world)
    if not big:
        return None
    zone = shapely.union_all([p.buffer(NEAR_M) for p in big])
    run = flight.run
    inside = shapely.contains_xy(zone, run.xy[:, 0], run.xy[:, 1])
    dt = np.diff(run.t_s, prepend=run.t_s[0])
    out = {"near_time_s": float(dt[inside].sum())}
    clr = flight.world.clearance(run.xy[inside])
    out["near_hug_frac"] = (float(dt[inside][clr < HUG_M].sum()) / out["near_time_s"]
                            if out["near_time_s"] > 0 else None)
    if predictable is not None and inside.any():
        line = LineString(predictable.run.xy)
        d = shapely.distance(shapely.points(run.xy[inside]), line)
        out["near_dev_from_none_m"] = float(d.mean())
    s = sample_track(run.t_s, run.xy)
    s_in = shapely.contains_xy(zone, s[:, 0], s[:, 1])
    # orientation changes at sample k (between segments k-1 and k) where sample k is near
    seg = np.diff(s, axis=0)
    ok = np.hypot(seg[:, 0], seg[:, 1]) > 0
    if ok.sum() >= 2:
        from .metrics import segment_angles

        th = segment_angles(s, "orientation")
        idx = np.flatnonzero(ok)[1:]  # the sample starting each later non-degenerate segment
        d = np.diff(th)
        d = np.abs(-((-d + math.pi / 2) % math.pi - math.pi / 2))
        near = s_in[idx]
        out["near_maa_rad"] = float(d[near].mean()) if near.any() else None
    return out


def flight_row(case: str, flight: Flight, predictable: Flight | None = None,
               paper_key: str | None = None) -> dict:
    run = flight.run
    row = {"case": case, "method": flight.method, "path": "flown",
           "obstacles": len(flight.world), "ok": bool(run.ok),
           "reference_in_order": bool(run.reference_reached_in_order),
           "violations": len(flight.violations), "dropped": len(run.dropped),
           "additional": int(run.is_awg.sum()), "fictive": len(flight.fictive),
           "speed_mps": flight.speed_mps}
    row.update(track_metrics(flight))
    if flight.world.obstacles:
        near = near_obstacle_metrics(flight, predictable)
        if near is not None:
            row.update(near)
    if paper_key:
        row["paper"] = PAPER[paper_key]
    return row


def plan_row(case: str, planned, paper_key: str | None = None, *, maa_one_lap=None) -> dict:
    from .metrics import plan_metrics

    m = plan_metrics(planned.plan, POINTS_PER_LAP)
    row = {"case": case, "method": "awg", "path": "planned", "obstacles": 0, "laps":
           planned.plan.laps, "mae_m": m.mae_m, "L": m.L, "maa_rad": m.maa_rad,
           "maa_heading_rad": m.maa_heading_rad, "andc_per_s": m.andc_per_s,
           "ra_rad": list(m.ra_rad), "ra": describe_range(*m.ra_rad),
           "required_speed_mps": planned.plan.speed_mps, "v_mps": planned.plan.v_mps}
    if maa_one_lap is not None:
        row["maa_rad_one_lap"] = maa_one_lap
    if paper_key:
        row["paper"] = PAPER[paper_key]
    return row


def _fig11_world():
    from .figures import case2_obstacles
    from .sim.world import Obstacle, World

    return World(Obstacle(n, g, False) for n, g in case2_obstacles())


def evaluate(quick: bool = False, log: Callable[[str], None] | None = None,
             missions_dir: str | Path = MISSIONS_DIR) -> dict:
    """Run the case studies and scenes; returns {"rows": [...], "settings": {...}}.

    ``quick``: one lap everywhere and only the large-obstacle scene (for tests); the full
    run flies 12 laps on the obstacle-free square (as the paper's L = 1440) and every scene.
    """
    say = log or (lambda s: None)
    md = Path(missions_dir)
    laps = 1 if quick else 12
    rows: list[dict] = []

    say("case study 1: planning the octagon")
    c1 = load_planned(md / "case1_octagon.geojson", laps=laps)
    c1_one = load_planned(md / "case1_octagon.geojson", laps=1)
    r = plan_row("case 1 octagon", c1, "case1_awg", maa_one_lap=maa(c1_one.plan.path))
    r["required_speed_mps"] = c1_one.plan.speed_mps  # the paper's figure is for one lap
    rows.append(r)
    say("case study 1: flying AWG (obstacle-free)")
    rows.append(flight_row("case 1 octagon", fly(c1_one, "awg")))

    say(f"case study 2: planning the square ({laps} laps)")
    c2 = load_planned(md / "case2_square.geojson", laps=laps)
    rows.append(plan_row("case 2 square", c2, "case2_awg"))
    for method in ("awg", "fto"):
        say(f"case study 2: flying {method.upper()} obstacle-free ({laps} laps)")
        rows.append(flight_row("case 2 square", fly(c2, method), paper_key=f"case2_{method}"))

    c2_one = load_planned(md / "case2_square.geojson", laps=1)
    w11 = _fig11_world()
    none11 = fly(c2_one, "none", world=w11)
    rows.append(flight_row("case 2 + Fig. 11 obstacles", none11, none11))
    for method in ("awg", "fto", "hybrid"):
        say(f"case study 2 with the Fig. 11 obstacles: flying {method.upper()}")
        rows.append(flight_row("case 2 + Fig. 11 obstacles", fly(c2_one, method, world=w11),
                               none11))

    for scene in (("scene_large",) if quick else SCENES):
        planned = load_planned(md / f"{scene}.geojson")
        none = fly(planned, "none", name=scene)
        rows.append(flight_row(scene, none, none))
        for method in ("awg", "fto", "hybrid"):
            say(f"{scene}: flying {method.upper()}")
            rows.append(flight_row(scene, fly(planned, method, name=scene), none))
    seeds = [] if quick else seed_study(md, say)
    return {"quick": quick, "rows": rows, "seed_study": seeds, "settings": {
        "cat_map_state": list(PAPER_STATE), "fto_seed": "docs/fto.md defaults (0.18, 1/sqrt 2)",
        "hybrid_fto_interval_s": [0.5, 3.0], "sensor_range_m": 0.5,
        "reach_radius_m": 0.05, "points_per_lap": POINTS_PER_LAP,
        "track_sample_s": TRACK_SAMPLE_S, "turn_min_rad": TURN_MIN_RAD,
        "large_area_m2": LARGE_AREA_M2, "near_m": NEAR_M, "hug_m": HUG_M,
        "seed_states": [list(x) for x in SEED_STATES]}}


def seed_study(md: Path, say: Callable[[str], None]) -> list[dict]:
    """Near-large-obstacle metrics of AWG, FTO and hybrid over the paper's state and the
    SEED_STATES (AWG path and FTO stream both from the state, as ``FtoParams.from_key``
    does for a key; the paper's state keeps the FTO's documented seed)."""
    from types import SimpleNamespace

    from .sim.fto import FtoParams
    from .sim.hybrid import HYBRID_PARAMS

    scenes = [("case 2 + Fig. 11 obstacles", md / "case2_square.geojson", _fig11_world()),
              ("scene_large", md / "scene_large.geojson", None)]
    out = []
    for label, path, world in scenes:
        per: dict[str, list[dict]] = {m: [] for m in ("none", "awg", "fto", "hybrid")}
        for k, state in enumerate((PAPER_STATE,) + SEED_STATES):
            say(f"seed study: {label}, state {k + 1}/{len(SEED_STATES) + 1}")
            planned = load_planned(path, state, laps=1)
            ns = SimpleNamespace(x0=state[0], y0=state[1])
            fto = None if k == 0 else FtoParams.from_key(ns)
            hyb = None if k == 0 else FtoParams.from_key(ns, interval_s=HYBRID_PARAMS.interval_s)
            none = fly(planned, "none", world=world)
            per["none"].append(flight_row(label, none, none))
            for method, params in (("awg", None), ("fto", fto), ("hybrid", hyb)):
                per[method].append(flight_row(label, fly(planned, method, world=world,
                                                         fto_params=params), none))
        for method, rs in per.items():
            row = {"case": label, "method": method, "runs": len(rs),
                   "ok": sum(1 for r in rs if r["ok"] and not r["violations"])}
            for key in ("near_maa_rad", "near_hug_frac", "near_dev_from_none_m", "near_time_s",
                        "mae_m", "maa_rad", "time_s"):
                v = np.array([r[key] for r in rs if r.get(key) is not None], dtype=float)
                row[key] = [float(v.mean()), float(v.std())] if v.size else None
            out.append(row)
    return out


# ---- the results table ------------------------------------------------------------------

def _f(v, nd: int = 4) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "**NO**"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def _paper(row: dict, key: str) -> str:
    p = row.get("paper") or {}
    return _f(p.get(key)) if key in p else "n/a"


NOTES = {
    "case1_awg": (
        "Point counts and v match exactly; required speed and MAE differ because we take "
        "eq. (3)'s theta = atan(dy/dx) literally, which points the cat-map square backwards "
        "on the three octagon legs heading towards -x (README.md: with atan2 MAE is 0.8971, "
        "the paper lies between the two readings)."),
    "case2_awg": "Reproduces the paper's planned path within 0.2 % (MAE) and 0.1 % (MAA).",
    "case2_fto": (
        "FTO is our reconstruction of ref. [35] (docs/fto.md): its MAE depends on the FTO "
        "sizes and placement [35] defines and the seed does not; same seed as documented. "
        "Our fictive walls (0.6-1.6 m wide, 0.3-2.5 s) push the robot off the route by well "
        "under a metre, so MAE stays near the AWG path's rather than the paper's 1.58 m. Our "
        "flown RA goes beyond +-pi/2 because the 1 s-sampled track also turns at the "
        "square's corners and back onto the route behind a fictive wall."),
    "flown": (
        "Flown AWG tracks differ from the planned path by the robot's 1 m/s (the plan's own "
        "speed is lower), corner cutting within the 0.05 m reach radius, and, with "
        "obstacles, the dropped waypoints and the detours: so compare flown with flown."),
    "andc": (
        "ANDC: we count direction changes per second (about one per tau on planned paths; "
        "turns > 0.1 rad of the 1 s-sampled track on flown ones); the paper's 0.4024 is "
        "numerically its v of eq. (9), a unit we cannot reconcile with a count per second."),
}


def results_markdown(result: dict) -> str:
    rows = result["rows"]
    s = result["settings"]
    out = [
        "# Results: the seed paper's Sec. 5, reproduced",
        "",
        "Generated by `protean-mav evaluate`"
        + (" --quick (one lap, one scene)" if result.get("quick") else "")
        + "; do not edit by hand (docs/results.json holds the same rows with every field).",
        f"AWG cat-map state {tuple(s['cat_map_state'])} (the paper's); FTO seed: "
        f"{s['fto_seed']}; hybrid FTO onsets every {s['hybrid_fto_interval_s'][0]:g}-"
        f"{s['hybrid_fto_interval_s'][1]:g} s of boundary following (docs/hybrid.md). "
        f"Robot: a point at the mission's top speed (1 m/s), TangentBug with a "
        f"{s['sensor_range_m']:g} m range sensor, waypoint reached within "
        f"{s['reach_radius_m']:g} m, every obstacle unknown to it unless the mission maps it.",
        "",
        "Metrics. Planned paths: `protean_mav.metrics` on the waypoints (MAE eq. 11 with "
        f"L = {s['points_per_lap']} points per lap; MAA eq. 12 on line orientations; RA of "
        "signed heading changes). Flown tracks: MAE against the reference route the same way; "
        f"MAA, RA and ANDC on the track sampled every {s['track_sample_s']:g} s (tau).",
        "",
        "## Ours beside the paper's numbers",
        "",
        "| case | method | path | laps (L) | MAE m (paper) | MAA rad (paper) | RA (paper) "
        "| ANDC /s (paper) | required speed m/s (paper) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "paper" not in r:
            continue
        p = r["paper"]
        maa_v = r.get("maa_rad_one_lap", r["maa_rad"])
        maa_note = " (1 lap)" if "maa_rad_one_lap" in r else ""
        out.append(
            f"| {r['case']} | {r['method'].upper()} | {r['path']} | "
            f"{r['L'] // s['points_per_lap']} ({r['L']}) | "
            f"{_f(r['mae_m'])} ({_paper(r, 'mae_m')}) | {_f(maa_v)}{maa_note} "
            f"({_paper(r, 'maa_rad')}) | {r['ra']} ({p.get('ra', 'n/a')}) | "
            f"{_f(r['andc_per_s'])} ({_paper(r, 'andc')}) | "
            f"{_f(r.get('required_speed_mps'))} ({_paper(r, 'required_speed_mps')}) |")
    out += ["", "Why ours differs, as far as we know:", ""]
    out += [f"- **{k}**: {v}" for k, v in NOTES.items()]
    out += [
        "",
        "## Flown tracks, with and without obstacles",
        "",
        "`ok`: every reference waypoint reached in order; `enters`: track segments inside "
        "an obstacle (shapely, World.check_track). `dropped`: additional waypoints dropped "
        "(2x obstacle-free time, unreachable, or inside a mapped obstacle). Near large "
        f"obstacles (>= {s['large_area_m2']:g} m2, within {s['near_m']:g} m): time there, "
        "mean distance of the track there from the method-none track (TangentBug alone: the "
        "detour an adversary can foresee), and MAA of the 1 s-sampled track there; `hug`: "
        f"share of that time closer than {s['hug_m']:g} m to an obstacle. The Fig. 11 "
        "obstacles are ours (`figures.case2_obstacles`: the paper draws its own without "
        "coordinates), unknown to the robot; the scenes are missions/scene_*.geojson.",
        "",
        "| case | method | ok | enters | dropped / additional | FTOs | time s | MAE m "
        "| MAA rad | RA | ANDC /s | near s | hug | dev. from none m | near MAA rad |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["path"] != "flown":
            continue
        out.append(
            f"| {r['case']} | {r['method']} | {_f(r['ok'])} | {r['violations']} | "
            f"{r['dropped']} / {r['additional']} | {r['fictive']} | {r['time_s']:.1f} | "
            f"{_f(r['mae_m'])} | {_f(r['maa_rad'])} | {r['ra']} | {_f(r['andc_per_s'])} | "
            f"{_f(r.get('near_time_s'), 1)} | {_f(r.get('near_hug_frac'), 2)} | "
            f"{_f(r.get('near_dev_from_none_m'), 3)} | "
            f"{_f(r.get('near_maa_rad'), 3)} |")
    if result.get("seed_study"):
        out += [
            "",
            "## Does the hybrid pay? Near large obstacles, over six cat-map states",
            "",
            f"Mean +- standard deviation over the paper's state and {len(s['seed_states'])} "
            "more (docs/hybrid.md). `hug`: share of the time near a large obstacle spent "
            f"closer than {s['hug_m']:g} m to it (following its boundary, predictable).",
            "",
            "| case | method | ok | near MAA rad | hug | dev. from none m | near s | MAE m "
            "| MAA rad | time s |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in result["seed_study"]:
            def ms(key, nd=3, r=r):
                v = r.get(key)
                return "-" if v is None else f"{v[0]:.{nd}f} +- {v[1]:.{nd}f}"
            out.append(
                f"| {r['case']} | {r['method']} | {r['ok']}/{r['runs']} | {ms('near_maa_rad')} "
                f"| {ms('near_hug_frac', 2)} | {ms('near_dev_from_none_m')} | "
                f"{ms('near_time_s', 1)} | {ms('mae_m')} | {ms('maa_rad')} | "
                f"{ms('time_s', 1)} |")
    out.append("")
    return "\n".join(out)


def results_json(result: dict) -> str:
    import json

    return json.dumps(result, indent=1, sort_keys=True, allow_nan=False) + "\n"


def write_results(result: dict, outdir: str | Path) -> list[Path]:
    """docs/results.md and docs/results.json, both or neither (atomic)."""
    from .fileio import write_many_atomic

    d = Path(outdir)
    d.mkdir(parents=True, exist_ok=True)
    return write_many_atomic({d / "results.md": results_markdown(result),
                              d / "results.json": results_json(result)})


def simulate_track_csv(flight: Flight, frame) -> str:
    """The flown track as CSV: t_s, x_m, y_m (local ENU), lat, lon (WGS84, via ``frame``),
    clearance_m (distance to the nearest obstacle; empty when there is none)."""
    xy = flight.run.xy
    lon, lat = frame.to_lonlat(xy[:, 0], xy[:, 1])
    clr = flight.world.clearance(xy)
    lines = ["t_s,x_m,y_m,lat,lon,clearance_m"]
    for t, (x, y), la, lo, c in zip(flight.run.t_s, xy, lat, lon, clr):
        lines.append(f"{t:.3f},{x:.4f},{y:.4f},{la:.9f},{lo:.9f},"
                     + (f"{c:.4f}" if math.isfinite(c) else ""))
    return "\n".join(lines) + "\n"
