"""Reproduce the seed paper's Sec. 5 end to end: fly missions offline with the four methods
and put our numbers beside the paper's.

- ``fly(planned, method, ...)`` flies one mission (a ``planning.planned.PlannedMission``) with the
  offline robot (``sim.offline.run_offline``), TangentBug and the range sensor against
  *every* obstacle of the mission (known and unknown) -- method ``none`` (the reference
  route), ``awg`` (the planned protean path), ``fto`` (the reference route with fictive
  temporary obstacles, docs/fto.md) or ``hybrid`` (``sim.hybrid``: AWG, plus FTOs while the
  robot follows an obstacle boundary, docs/hybrid.md).
- ``track_metrics`` and ``near_obstacle_metrics`` measure a flown track;
- ``evaluate(quick=...)`` runs case studies 1 and 2 and the obstacle scenes of missions/
  and returns the results rows; ``paper.report.results_markdown`` renders them with the paper's
  numbers.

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
from types import SimpleNamespace

import numpy as np
import shapely
from shapely.geometry import LineString

from ..formats.track_csv import offline_track_csv
from ..mission import bundled
from ..mission.geojson import load_mission
from ..planning.awg import awg
from ..planning.metrics import (
    angle_range,
    describe_range,
    direction_changes,
    maa,
    mae,
    plan_metrics,
    segment_angles,
)
from ..planning.plan_mission import plan_geo_mission
from ..planning.planner import lap_sequence, polyline_length
from ..sim.fto import FtoParams
from ..sim.hybrid import HYBRID_PARAMS
from ..sim.offline import METHODS, REACH_RADIUS_M, SENSOR_RANGE_M, OfflineRun, fly_plan
from ..sim.world import Obstacle, World
from .published import PAPER, PAPER_STATE, case2_obstacles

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
SCENES = ("scene_small", "scene_medium", "scene_large", "scene_unknown")

@dataclass
class Flight:
    """One offline flight and what was measured on it."""

    name: str
    method: str
    run: OfflineRun
    waypoints: np.ndarray
    reference: np.ndarray  # the reference route flown over all laps
    world: World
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
        sensor_range_m: float = SENSOR_RANGE_M, reach_radius_m: float = REACH_RADIUS_M,
        fto_params=None, progress: Callable[[float, int, int], None] | None = None,
        name: str = "") -> Flight:
    """Fly ``planned`` with ``method`` (``sim.offline.fly_plan``) and keep what the metrics
    need. ``world`` defaults to all of the mission's obstacles; ``speed_mps`` to the robot's
    (``robot_speed``); ``fto_params`` to the FTO's documented seed."""

    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    if world is None:
        world = World.from_local_mission(planned.local)
    plan = planned.plan
    speed = robot_speed(planned) if speed_mps is None else float(speed_mps)
    flown = fly_plan(plan, method, world, speed, sensor_range_m=sensor_range_m,
                     reach_radius_m=reach_radius_m, fto_params=fto_params, progress=progress)
    f = Flight(name or planned.geo.name, method, flown.run, flown.waypoints,
               plan.reference_path, world, speed, int(plan.laps), list(flown.fictive))
    f.violations = world.check_track(flown.run.xy)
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

    big = large_obstacles(flight.world)
    if not big:
        return None
    zone = shapely.union_all([p.buffer(NEAR_M) for p in big])
    run = flight.run
    inside = shapely.contains_xy(zone, run.xy[:, 0], run.xy[:, 1])
    dt = np.diff(run.t_s, prepend=run.t_s[0])
    out: dict[str, float | None] = {"near_time_s": float(dt[inside].sum())}
    clr = flight.world.clearance(run.xy[inside])
    near_s = float(dt[inside].sum())
    out["near_hug_frac"] = (float(dt[inside][clr < HUG_M].sum()) / near_s
                            if near_s > 0 else None)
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

    return World(Obstacle(n, g, False) for n, g in case2_obstacles())


def evaluate(quick: bool = False, log: Callable[[str], None] | None = None,
             missions_dir: str | Path | None = None) -> dict:
    """Run the case studies and scenes; returns {"rows": [...], "settings": {...}}.

    ``quick``: one lap everywhere and only the large-obstacle scene (for tests); the full
    run flies 12 laps on the obstacle-free square (as the paper's L = 1440) and every scene.
    """
    say = log or (lambda s: None)
    md = bundled.missions_dir() if missions_dir is None else Path(missions_dir)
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
    fto = FtoParams()
    y0 = "1/sqrt 2" if fto.y0 == 0.5**0.5 else f"{fto.y0:g}"
    return {"quick": quick, "rows": rows, "seed_study": seeds,
            "readings": readings(c1, c1_one, c2), "settings": {
        "cat_map_state": list(PAPER_STATE), "fto_seed": f"docs/fto.md defaults ({fto.x0:g}, {y0})",
        "hybrid_fto_interval_s": list(HYBRID_PARAMS.interval_s),
        "sensor_range_m": SENSOR_RANGE_M,
        "reach_radius_m": REACH_RADIUS_M, "points_per_lap": POINTS_PER_LAP,
        "track_sample_s": TRACK_SAMPLE_S, "turn_min_rad": TURN_MIN_RAD,
        "large_area_m2": LARGE_AREA_M2, "near_m": NEAR_M, "hug_m": HUG_M,
        "seed_states": [list(x) for x in SEED_STATES]}}


def seed_study(md: Path, say: Callable[[str], None]) -> list[dict]:
    """Near-large-obstacle metrics of AWG, FTO and hybrid over the paper's state and the
    SEED_STATES (AWG path and FTO stream both from the state, as ``FtoParams.from_key``
    does for a key; the paper's state keeps the FTO's documented seed)."""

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


def atan2_path(plan) -> np.ndarray:
    """The altered path of an obstacle-free, all-in-danger ``plan`` re-made with eq. (3)'s
    theta = atan2(dy, dx) instead of the paper's atan. Rotating the cat-map square by
    theta + pi flips the sign of every alpha term of eq. (7) while the drag (pseudocode lines
    4-5) keeps its sign, so this is AWG with -alpha on the legs heading towards -x, the state
    carried leg to leg and lap to lap as the planner does (README: the two readings)."""
    if (not plan.closed or not plan.leg_in_danger.all() or plan.dropped_obstacle
            or plan.dropped_boundary):
        raise ValueError("the atan2 reading is made for obstacle-free all-danger plans")
    ref = plan.reference_xy
    points = [ref[0]]
    x, y = plan.x0, plan.y0
    for lap in lap_sequence(ref, plan.laps, plan.closed):
        for k, (p, q) in enumerate(zip(lap[:-1], lap[1:])):
            alpha = -plan.alpha_m if q[0] - p[0] < 0 else plan.alpha_m
            Q, x, y = awg(p, q, int(plan.M_i[k]), x, y, plan.v_mps * plan.tau_s, alpha)
            points.extend(Q)
            points.append(q)
    return np.asarray(points, dtype=float)


def readings(c1, c1_one, c2) -> dict:
    """The case studies under the atan2 reading of eq. (3) (``atan2_path``): MAE over the
    run's laps, case 1's required speed for one lap, and how many legs head towards -x."""
    def atan2_mae(planned) -> float:
        plan = planned.plan
        return mae(plan.reference_path, atan2_path(plan), POINTS_PER_LAP * plan.laps)

    one = atan2_path(c1_one.plan)
    ref = c1.plan.reference_xy
    return {"case1_atan2_mae_m": atan2_mae(c1),
            "case1_atan2_required_speed_mps": polyline_length(one) / c1_one.plan.tmax_s,
            "case1_legs_towards_minus_x": int(np.count_nonzero(np.diff(ref[:, 0]) < 0)),
            "case2_atan2_mae_m": atan2_mae(c2)}


def simulate_track_csv(flight: Flight, frame) -> str:
    """The flown track as CSV (``formats.track_csv.OFFLINE_COLUMNS``): local ENU, WGS84 via
    ``frame``, and the clearance to the nearest obstacle."""
    xy = flight.run.xy
    lon, lat = frame.to_lonlat(xy[:, 0], xy[:, 1])
    return offline_track_csv(flight.run.t_s, xy, lat, lon, flight.world.clearance(xy))
