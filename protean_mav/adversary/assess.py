"""Hit probability of an adversary against the paths of one mission (``protean-mav assess``).

``build_scenario`` turns a planned mission into targets - the reference route, the AWG path
with each entropy source, FTO and the hybrid (flown only: they are navigators), and a random
walk of the same path length and speed - planned and flown, each with the public knowledge
its predictors use. ``shot_tasks`` cuts the Monte Carlo into tasks; ``run_task`` is a pure
function of (scenario, task) whose random numbers come from ``SeedSequence((seed, task
index))`` only, so any executor (a local pool, a Dask cluster) gives the same numbers;
``aggregate`` sums them into rates with 99 % Wilson intervals.

No I/O here; flying (protean_mav.sim) and planning are pure computations too.

This module is longer than 400 lines because the learned predictor's training targets
(issue 21) are built in the same executor pass as the assessed ones, from the same shared
state; the task runner (``Task`` to ``aggregate``) is the part to move out next.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, replace

import numpy as np
import shapely

from ..chaos import KEYED_TIMING_VERSION, CatMapSource, KeyedSource
from ..planning import keyed_timing
from ..planning.parameters import cruise_limit_mps, vehicle_limits
from ..planning.plan_mission import plan_geo_mission
from ..planning.planner import ADDITIONAL
from ..sim.fto import FtoNavigator
from ..sim.hybrid import HybridNavigator
from ..sim.kinematics import VehicleLimits, VehicleState
from ..sim.sensor import RangeSensor
from ..sim.simulate import simulate_items
from ..sim.tangentbug import TangentBug
from ..sim.world import World
from . import learned as learned_mod
from .parallel import LocalExecutor
from .predictors import ConstantTurnRate, ConstantVelocity, Kalman, KnowsMethod, KnowsRoute
from .recovery import flown_legs
from .shots import Observer, Shooter, Target, draw_shots, wilson_interval

PREDICTORS = ("constant-velocity", "ctrv", "kalman", "knows-route", "knows-method")
#: The sixth, trained in the run when training keys are asked for (``learned.py``).
LEARNED = learned_mod.NAME
PATHS = ("reference", "awg-catmap", "awg-keyed", "fto", "hybrid", "random-walk")
#: Shots per task: big enough for numpy to pay, small enough to spread over workers.
TASK_SHOTS = 500


@dataclass(frozen=True)
class TargetSpec:
    """A target and the public knowledge about it."""

    target: Target
    route_xy: np.ndarray  # one lap of the reference route (closed: first == last)
    closed: bool
    route_speed_mps: float  # eq. (9) v: the route's progress per second
    path_speed_mps: float  # the vehicle's speed along its own path
    legs: tuple = ()  # flown legs (lap, leg, M_i, LegFrame, end vertex) for knows-method
    learned: learned_mod.LearnedModel | None = None  # trained on other keys' targets


@dataclass(frozen=True)
class Scenario:
    specs: tuple[TargetSpec, ...]
    observer: Observer
    shooter: Shooter
    seed: int

    @property
    def predictors(self) -> tuple[str, ...]:
        """The hand-made five, and the learned one when it was trained."""
        return PREDICTORS + ((LEARNED,) if any(s.learned for s in self.specs) else ())


def _planned_target(name: str, plan) -> Target:
    return Target(name, False, plan.t_s, plan.path, plan.path, plan.t_s,
                  plan.lap.astype(np.int64), plan.leg.astype(np.int64),
                  plan.index.astype(np.int64))


def _fly(name: str, waypoints, limits, cruise_mps: float, acceptance_m: float, local,
         method: str = "none", plan=None, speeds_mps=None) -> Target:
    """Fly ``waypoints`` with protean_mav.sim's kinematics (the vehicle's limits), from rest
    on the first one - the SITL's own follower. Where the mission has obstacles (known or
    not) the navigator is TangentBug with a 0.5 m range sensor, braking within its range;
    ``method`` "fto" / "hybrid" adds the fictive temporary obstacles of docs/fto.md and
    docs/hybrid.md. A waypoint the navigator declares unreachable is skipped (as the SITL
    does), and so is an AWG waypoint not reached within twice its obstacle-free time (the
    paper's Sec. 4 rule) plus AWG_SKIP_SLACK_S for turning and accelerating. ``speeds_mps``
    (K - 1,): the cruise speed of each segment (keyed timing), set as the vehicle starts
    it, as a DO_CHANGE_SPEED before its waypoint would."""

    wp = np.asarray(waypoints, dtype=float)
    nav = None
    if local.obstacles or method in ("fto", "hybrid"):
        bug = TangentBug(RangeSensor(World.from_local_mission(local), radius_m=0.5),
                         max_accel_mps2=limits.max_accel_mps2)
        nav = {"fto": FtoNavigator, "hybrid": HybridNavigator}.get(method, lambda b: b)(bug)

    is_awg = np.zeros(len(wp), dtype=bool) if plan is None else plan.index > 0
    leg_len = np.concatenate([[0.0], np.hypot(*np.diff(wp, axis=0).T)])
    seg_speed = np.full(len(wp), cruise_mps) if speeds_mps is None else \
        np.concatenate([[speeds_mps[0]], speeds_mps])
    current = {"seq": -1, "since": 0.0}

    def skip_rule(follower) -> None:
        if follower.finished:
            return
        seq = follower.current_seq
        if seq != current["seq"]:
            current.update(seq=seq, since=follower.t_s)
            if speeds_mps is not None and 0 <= seq < len(wp):
                follower.set_speed(float(seg_speed[seq]))
        if nav is not None and nav.unreachable:
            follower.skip_current()
        elif 0 <= seq < len(wp) and is_awg[seq] and follower.t_s - current["since"] > \
                2.0 * leg_len[seq] / seg_speed[seq] + AWG_SKIP_SLACK_S:
            follower.skip_current()  # Sec. 4: an AWG waypoint not reached in 2x its free time

    tr = simulate_items(wp, limits, 0.05, acceptance_radius_m=acceptance_m,
                        cruise_speed_mps=cruise_mps, navigator=nav,
                        start_state=VehicleState(x=float(wp[0, 0]), y=float(wp[0, 1])),
                        tmax_s=4.0 * float(leg_len.sum()) / cruise_mps + 600.0, record_every=2,
                        on_step=skip_rule)
    if not tr.finished:
        raise ValueError(f"the simulated vehicle did not finish the {name} path")
    xy = np.column_stack([tr.x, tr.y])
    if plan is None:
        return Target(name, True, tr.t_s, xy)
    seqs = np.array([e.seq for e in tr.events if e.how == "reached"], dtype=np.int64)
    ts = np.array([e.t_s for e in tr.events if e.how == "reached"])
    # What an observer sees of a waypoint is the track where the vehicle turned for the
    # next one, within the acceptance radius of it. Knowing that radius (a public mission
    # parameter) and the heading it came in on, it puts the waypoint one radius further.
    at = np.column_stack([np.interp(ts, tr.t_s, xy[:, 0]), np.interp(ts, tr.t_s, xy[:, 1])])
    before = np.column_stack([np.interp(ts - 0.2, tr.t_s, xy[:, 0]),
                              np.interp(ts - 0.2, tr.t_s, xy[:, 1])])
    d = at - before
    n = np.hypot(d[:, 0], d[:, 1])
    seen = at + acceptance_m * d / np.where(n > 1e-9, n, 1.0)[:, None] * (n > 1e-9)[:, None]
    return Target(name, True, tr.t_s, xy, seen, ts, plan.lap[seqs].astype(np.int64),
                  plan.leg[seqs].astype(np.int64), plan.index[seqs].astype(np.int64))


def random_walk(plan, rng) -> Target:
    """A 2-D random walk from the route's start, of the AWG path's length and speed: steps
    of the mean length of the AWG path's zig-zag segments, i.i.d. uniform headings."""

    seg = np.hypot(*np.diff(plan.path, axis=0).T)
    zig = (plan.kind[:-1] == ADDITIONAL) | (plan.kind[1:] == ADDITIONAL)
    step = float(seg[zig].mean()) if np.any(zig) else float(seg.mean())
    n = max(2, int(round(float(seg.sum()) / step)))
    heading = rng.uniform(-np.pi, np.pi, n)
    steps = step * np.column_stack([np.cos(heading), np.sin(heading)])
    xy = np.vstack([plan.path[:1], plan.path[0] + np.cumsum(steps, axis=0)])
    t = np.arange(n + 1) * (step / plan.speed_mps)
    return Target("random-walk", False, t, xy)


def derived_sources(seed: int):
    """A cat-map and a keyed source derived from ``seed`` (for a mission given without a
    key: the assessment must be reproducible, and these keys are thrown away)."""


    h = hashlib.sha256(b"protean-mav assess v1\0" + str(int(seed)).encode()).digest()
    x0 = ((int.from_bytes(h[:7], "big") >> 3) | 1) / float(1 << 53)
    y0 = ((int.from_bytes(h[7:14], "big") >> 3) | 1) / float(1 << 53)
    return CatMapSource(x0, y0), KeyedSource(hashlib.sha256(h).digest())


EXPOSURES = ("danger", "obstacles", "everywhere")
#: Slack on the Sec. 4 skip rule for a vehicle with limits (turn on the spot, speed up).
AWG_SKIP_SLACK_S = 3.0
#: "Near an obstacle" for --exposure obstacles: within this many metres of one.
NEAR_OBSTACLE_M = 2.0


def exposure_zone(local, exposure: str):
    """Where the adversary shoots: "danger" - inside the mission's danger zones (everywhere
    when it has none); "obstacles" - within NEAR_OBSTACLE_M of an obstacle, known or not
    (the adversary sees the real world; this is where the hybrid differs from AWG);
    "everywhere". A shapely geometry in local metres, or None."""

    if exposure == "everywhere" or (exposure == "danger" and not local.danger):
        return None
    if exposure == "danger":
        return shapely.union_all([z.geometry for z in local.danger])
    if exposure == "obstacles":
        near = [o.geometry.buffer(NEAR_OBSTACLE_M) for o in local.obstacles]
        if not near:
            raise ValueError("the mission has no obstacles to be near")
        return shapely.union_all(near)
    raise ValueError(f"exposure must be one of {', '.join(EXPOSURES)}, got {exposure!r}")


def target_jobs(paths=PATHS, flown: bool = True) -> list[tuple[str, bool]]:
    """(path name, flown) of every target, in the order of the report."""
    jobs = []
    for name in PATHS:
        if name not in paths:
            continue
        if name in ("reference", "awg-catmap", "awg-keyed", "random-walk"):
            jobs.append((name, False))
        if flown and name in ("reference", "awg-catmap", "awg-keyed", "fto", "hybrid"):
            jobs.append((name, True))
    return jobs


_PLANS: dict = {}
#: Plans kept per worker: both sources of the scenario and of a training key or two.
_PLANS_KEPT = 6


def _planned(shared, source_name: str):
    """The mission planned with one of the shared sources (cached per worker). The entry
    holds ``shared`` itself, so its id cannot be reused by another object while cached."""

    geo, sources, _seed, _timing = shared
    key = (id(shared), source_name)
    if key not in _PLANS:
        while len(_PLANS) >= _PLANS_KEPT:
            del _PLANS[next(iter(_PLANS))]  # the oldest
        _PLANS[key] = (shared, plan_geo_mission(geo, source=sources[source_name]))
    return _PLANS[key][1]


def _timed(shared, plan):
    """(plan, per-segment speeds or None): the keyed AWG plan with keyed timing
    (``planning.keyed_timing``) when the scenario asks for it, (spread, group)."""
    _geo, sources, _seed, timing = shared
    if timing is None:
        return plan, None
    timed = KeyedSource(sources["keyed"].secret, KEYED_TIMING_VERSION, timing)
    # the planner option's own code (plan --keyed-timing), capped at the cruise limit
    params = _planned(shared, "keyed").local.params
    return keyed_timing.timed_plan(plan, timed, cruise_limit_mps(params))


def make_target(shared, job: tuple[str, bool]):
    """One target: (Target, path speed, legs, exposed). A pure function of (shared, job),
    shared = (GeoMission, {"catmap": source, "keyed": source}, seed, keyed timing or None),
    so the flights can run on any executor."""

    name, flown = job
    _geo, _sources, seed, _timing = shared
    base = _planned(shared, "catmap")
    plan0 = base.plan
    p = base.local.params
    limits = vehicle_limits(p) or replace(
        VehicleLimits.default(p.vehicle),
        max_speed_mps=p.max_speed_mps or VehicleLimits.default(p.vehicle).max_speed_mps)
    acc = p.acceptance_radius_m
    if name == "reference":
        ref = plan0.reference_path
        if flown:
            return _fly(name, ref, limits, plan0.v_mps, acc, base.local), plan0.v_mps, (), True
        seg = np.hypot(*np.diff(ref, axis=0).T)
        t = np.concatenate([[0.0], np.cumsum(seg)]) / plan0.v_mps
        return Target("reference", False, t, ref), plan0.v_mps, (), True
    if name.startswith("awg-") or name == "hybrid":
        # the hybrid flies the AWG waypoints of the cat-map source with FTOs on top
        plan = _planned(shared, "catmap" if name == "hybrid" else name[4:]).plan
        legs = flown_legs(plan)
        speeds = None
        if name == "awg-keyed":
            plan, speeds = _timed(shared, plan)
        if not flown:
            return _planned_target(name, plan), plan.speed_mps, legs, True
        tg = _fly(name, plan.path, limits, plan.speed_mps, acc, base.local,
                  "hybrid" if name == "hybrid" else "none", plan, speeds)
        return tg, float(np.hypot(*np.diff(tg.xy, axis=0).T).sum()) / tg.duration_s, legs, True
    if name == "fto":
        ref = plan0.reference_path
        return _fly(name, ref, limits, plan0.v_mps, acc, base.local, "fto"), plan0.v_mps, (), True
    if name == "random-walk":
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 2**31]))
        return random_walk(plan0, rng), plan0.speed_mps, (), False  # not tied to the zone
    raise ValueError(f"unknown path {name!r}")


#: Paths whose target does not depend on a key or a seed: one training target is enough.
KEYLESS_PATHS = ("reference", "fto")


def make_any_target(shared_all, job: tuple[str, bool, int]):
    """Target ``job`` = (path, flown, k): ``shared_all`` is the assessment's ``shared`` (see
    ``make_target``) then the training keys' own, k = -1 the assessed target, k >= 0 the one
    under training key k. One executor.map for all flights: one pool to start, not two."""
    name, flown, k = job
    return make_target(shared_all[k + 1], (name, flown))


def training_jobs(jobs, train_keys: int) -> list[tuple[str, bool, int]]:
    """(path, flown, training key) of every training target, key by key."""
    return [(name, flown, k) for k in range(train_keys) for name, flown in jobs
            if k == 0 or name not in KEYLESS_PATHS]


def build_scenario(geo, *, seed: int = 0, sources=None, paths=PATHS, flown: bool = True,
                   observer: Observer | None = None, shooter: Shooter | None = None,
                   progress=None, executor=None, on_done=None,
                   exposure: str = "danger", train_keys: int = 0,
                   train_shots: int = learned_mod.TRAIN_SHOTS, timing=None) -> Scenario:
    """The targets of ``geo`` (a GeoMission). ``sources``: {"catmap": src, "keyed": src}
    (default: derived from the seed); ``paths``: which of PATHS; ``flown``: also fly them
    (protean_mav.sim), the flights spread over ``executor`` (default: this process);
    ``exposure``: where shots are taken (see ``exposure_zone``); ``train_keys``: train the
    learned predictor of every target on the same path under that many training keys
    (``learned.training_sources``, never one of ``sources``), ``train_shots`` shots each;
    ``timing``: (spread, group) of keyed timing for the keyed AWG path, or None."""

    if train_keys < 0 or train_shots < 1:
        raise ValueError("training needs train_keys >= 0 and train_shots >= 1")
    if train_keys:
        learned_mod.require_sklearn()  # before any flight
    if sources is None:
        cat, keyed = derived_sources(seed)
        sources = {"catmap": cat, "keyed": keyed}
    shared = (geo, dict(sources), int(seed), None if timing is None else tuple(timing))
    base = _planned(shared, "catmap")
    jobs = target_jobs(paths, flown)
    executor = executor or LocalExecutor(1)
    shared_t = tuple(
        (geo, dict(zip(("catmap", "keyed"), learned_mod.training_sources(seed, k))),
         learned_mod.training_seed(seed, k), shared[3]) for k in range(train_keys))
    tjobs = training_jobs(jobs, train_keys)
    if progress:
        progress(f"planning and flying {len(jobs)} paths" + (
            f" and {len(tjobs)} training paths under {train_keys} training key(s)"
            if train_keys else "") + f" on {executor.describe()}")
    t_start = time.perf_counter()
    every = executor.map(make_any_target, (shared, *shared_t),
                         [(n, f, -1) for n, f in jobs] + tjobs, on_done=on_done)
    made = every[:len(jobs)]
    zone = exposure_zone(base.local, exposure)
    plan0 = base.plan
    observer = observer or Observer()
    shooter = shooter or Shooter()
    models: list = [None] * len(jobs)
    if train_keys:
        if progress:
            progress(f"{len(every)} paths in {time.perf_counter() - t_start:.1f} s; fitting "
                     f"{len(jobs)} learned models")
        models = _train(jobs, tjobs, every[len(jobs):], zone, plan0, observer, shooter,
                        seed, train_shots)
    specs = tuple(
        TargetSpec(target.exposed_in(zone) if exposed else target, route_xy=plan0.reference_xy,
                   closed=plan0.closed, route_speed_mps=plan0.v_mps, path_speed_mps=speed,
                   legs=legs, learned=model)
        for (target, speed, legs, exposed), model in zip(made, models))
    return Scenario(specs, observer, shooter, int(seed))


def _train(jobs, tjobs, tmade, zone, plan0, observer, shooter, seed, train_shots) -> list:
    """One learned model per job on its training targets, fitted in this process: the same
    trees whatever the executor (one OpenMP thread, fixed seeds: see learned.fit). Fitting
    on the executor was tried: on a local pool it meant a third pool to start and
    scikit-learn imported in each of its workers, which cost more than the fits of a small
    run (19 s against 1 s for the tests' training sets)."""
    route = KnowsRoute(plan0.reference_xy, plan0.closed, plan0.v_mps)
    models = []
    for i, job in enumerate(jobs):
        targets = [tg.exposed_in(zone) if exposed else tg
                   for (tg, _speed, _legs, exposed), tj in zip(tmade, tjobs) if tj[:2] == job]
        models.append(learned_mod.train(route, targets, observer, shooter,
                                        seed=int(seed) * 1000 + i, shots=train_shots))
    return models


def predictors_for(spec: TargetSpec, observer: Observer) -> dict:
    route = KnowsRoute(spec.route_xy, spec.closed, spec.route_speed_mps)
    method = KnowsMethod(spec.target, spec.legs, spec.path_speed_mps, route) if spec.legs \
        else route
    out = {
        "constant-velocity": ConstantVelocity(),
        "ctrv": ConstantTurnRate(),
        "kalman": Kalman(observer.sigma_m),
        "knows-route": route,
        "knows-method": method,
    }
    if spec.learned is not None:
        out[LEARNED] = learned_mod.LearnedPredictor(spec.learned, route)
    return out


@dataclass(frozen=True)
class Task:
    index: int  # global task number: the seed of its random numbers
    target: int  # index into Scenario.specs
    shots: int


def shot_tasks(scenario: Scenario, shots: int, task_shots: int = TASK_SHOTS) -> list[Task]:
    """``shots`` shots at every target, in tasks of at most ``task_shots``."""
    if shots <= 0:
        raise ValueError("the number of shots must be positive")
    tasks: list[Task] = []
    for k in range(len(scenario.specs)):
        left = shots
        while left > 0:
            n = min(task_shots, left)
            tasks.append(Task(len(tasks), k, n))
            left -= n
    return tasks


def run_task(scenario: Scenario, task: Task) -> np.ndarray:
    """Hits (predictor, flight time) of one task: a pure function of its arguments."""
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, task.index]))
    spec = scenario.specs[task.target]
    t0, obs, truth, wp_noise = draw_shots(spec.target, scenario.observer, scenario.shooter,
                                          task.shots, rng)
    rel = scenario.observer.rel_t_s
    hz = scenario.shooter.horizons_s
    hits = np.zeros((len(scenario.predictors), len(hz)), dtype=np.int64)
    for i, pr in enumerate(predictors_for(spec, scenario.observer).values()):
        pred = pr.predict(rel, obs, t0, hz, wp_noise)
        err = np.hypot(*(pred - truth).transpose(2, 0, 1))
        hits[i] = np.count_nonzero(err <= scenario.shooter.radius_m, axis=0)
    return hits


def aggregate(scenario: Scenario, tasks: list[Task], results: list[np.ndarray]) -> list[dict]:
    """Rows: one per (target, predictor, flight time) with rate and 99 % interval."""
    F = len(scenario.shooter.flight_times_s)
    names = scenario.predictors
    hits = np.zeros((len(scenario.specs), len(names), F), dtype=np.int64)
    n = np.zeros(len(scenario.specs), dtype=np.int64)
    for task, res in zip(tasks, results):
        hits[task.target] += res
        n[task.target] += task.shots
    rows = []
    for k, spec in enumerate(scenario.specs):
        for i, pname in enumerate(names):
            for f, tf in enumerate(scenario.shooter.flight_times_s):
                h = int(hits[k, i, f])
                lo, hi = wilson_interval(h, int(n[k]))
                rows.append({"path": spec.target.name,
                             "track": "flown" if spec.target.flown else "planned",
                             "predictor": pname, "flight_s": float(tf), "shots": int(n[k]),
                             "hits": h, "rate": h / int(n[k]), "ci99": [lo, hi]})
    return rows
