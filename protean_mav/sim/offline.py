"""An offline robot run, as in the paper's Sec. 5 simulations: fly a list of waypoints in an
obstacle world with a navigator (TangentBug, FTO ...) and return the flown track.

``run_offline(waypoints_xy, world, navigator_factory, speed_mps, dt_s, is_awg=...)`` flies
the waypoints with the project's ``MissionFollower`` (the same AUTO mode the SITL runs) and
either the paper's robot -- a point moving at ``speed_mps`` straight towards the aim point,
no inertia (``vehicle=None``) -- or the kinematic rover/copter (``vehicle=VehicleLimits``);
then TangentBug is told the vehicle's braking (``max_accel_mps2``) and a speed at which the
vehicle could not stop within the sensor's range is refused.

The unknown-obstacle rule of the paper's Sec. 4 / 5.2 is applied to additional (AWG)
waypoints:

- one inside a *known* obstacle is dropped before flying (``"inside known obstacle"``);
- one not reached within ``timeout_factor`` (2) times its obstacle-free time -- its
  straight-line distance from where the robot was when it became the target, divided by
  the speed -- is dropped on the fly (``"not reached in time"``);
- one the navigator declares unreachable is dropped too (``"unreachable"``).

Reference waypoints are never dropped: one the navigator gives up on is skipped and
reported in ``unreachable`` (the run then has ``ok == False``).

``fly_plan(plan, method, world, speed_mps)`` is the one "fly offline" entry point that
``protean-mav simulate``, ``evaluate`` and ``figures`` use: it builds the method's
navigator -- ``none`` (the reference route) and ``awg`` (the planned path) with TangentBug,
``fto`` (the reference route with fictive temporary obstacles, docs/fto.md), ``hybrid``
(AWG plus FTOs while following a boundary, docs/hybrid.md) -- and flies ``run_offline``
with the paper's settings (SENSOR_RANGE_M, REACH_RADIUS_M).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from .follower import MissionFollower, Mover
from .fto import FtoNavigator, FtoParams
from .hybrid import HybridNavigator
from .kinematics import VehicleLimits, VehicleState
from .navigation import Navigator
from .sensor import RangeSensor
from .simulate import fly_follower
from .tangentbug import TangentBug
from .targets import targets_from_xy
from .world import TrackViolation, World

METHODS = ("none", "awg", "fto", "hybrid")
#: The paper's obstacle sensor range (Sec. 5.1, 5.2).
SENSOR_RANGE_M = 0.5
#: A waypoint counts as reached within this radius in ``fly_plan``: small next to the
#: ~0.4-0.8 m zig-zag steps (run_offline's default of 0.2 m cuts a visible corner at every
#: waypoint).
REACH_RADIUS_M = 0.05
#: Longest physics step in ``fly_plan`` (metres per step stay below the sensor's reach).
MAX_DT_S = 0.05

INSIDE_KNOWN = "inside known obstacle"
TIMEOUT = "not reached in time"
UNREACHABLE = "unreachable"


class PointMover(Mover):
    """The paper's robot: a point that moves ``cruise`` m/s straight at the aim point and
    stops on it (never overshoots), with no acceleration or turn-rate limit."""

    def __init__(self, max_speed_mps: float, state: VehicleState | None = None):
        super().__init__(VehicleLimits(max_speed_mps=max_speed_mps, max_accel_mps2=1e9),
                         state)

    def move(self, aim_x: float, aim_y: float, aim_z: float, dist_m: float,
             end_speed_mps: float, cruise_mps: float, dt_s: float) -> None:
        s = self.state
        dx, dy = aim_x - s.x, aim_y - s.y
        d = math.hypot(dx, dy)
        step = min(cruise_mps * dt_s, d)
        if d > 0.0:
            s.vx, s.vy = dx / d * step / dt_s, dy / d * step / dt_s
            s.x += dx / d * step
            s.y += dy / d * step
            s.yaw_rad = math.atan2(dy, dx)
        else:
            s.vx = s.vy = 0.0

    def brake(self, dt_s: float, aim_z: float | None = None) -> None:
        self.state.vx = self.state.vy = 0.0


@dataclass(frozen=True)
class Dropped:
    index: int  # into the input waypoints
    reason: str  # INSIDE_KNOWN, TIMEOUT, UNREACHABLE
    t_s: float  # when it was dropped (0 for the pre-flight drop)


@dataclass(frozen=True)
class OfflineRun:
    """The result of ``run_offline``.

    ``t_s``, ``xy``: the flown track, one row per physics step (the start included).
    ``reached``: (input index, time) of every waypoint reached, in flying order.
    ``dropped``: additional waypoints left out, and why. ``unreachable``: reference
    waypoints the navigator gave up on. ``finished``: the last waypoint was dealt with
    before ``max_time_s``.
    """

    t_s: np.ndarray
    xy: np.ndarray
    is_awg: np.ndarray
    reached: tuple[tuple[int, float], ...]
    dropped: tuple[Dropped, ...]
    unreachable: tuple[int, ...]
    finished: bool
    info: dict = field(default_factory=dict)

    @property
    def x(self) -> np.ndarray:
        return self.xy[:, 0]

    @property
    def y(self) -> np.ndarray:
        return self.xy[:, 1]

    @property
    def reference_indices(self) -> np.ndarray:
        return np.flatnonzero(~self.is_awg)

    @property
    def reference_reached_in_order(self) -> bool:
        """Every reference waypoint was reached, each after the one before it."""
        ref = [int(i) for i in self.reference_indices]
        got = [i for i, _ in self.reached if not self.is_awg[i]]
        return self.finished and got == ref

    @property
    def ok(self) -> bool:
        return self.reference_reached_in_order and not self.unreachable

    def violations(self, world: World) -> list[TrackViolation]:
        return world.check_track(self.xy)


def run_offline(
    waypoints_xy: ArrayLike,
    world: World,
    navigator_factory: Callable[[World], Navigator],
    speed_mps: float,
    dt_s: float = 0.05,
    *,
    is_awg: Sequence[bool] | np.ndarray | None = None,
    start_xy: ArrayLike | None = None,
    reach_radius_m: float = 0.2,
    timeout_factor: float = 2.0,
    vehicle: VehicleLimits | None = None,
    max_time_s: float | None = None,
    max_step_m: float = 0.1,
    progress: Callable[[float, int, int], None] | None = None,
    progress_every_s: float = 10.0,
) -> OfflineRun:
    """Fly ``waypoints_xy`` (K, 2) in ``world``; see the module docstring.

    ``navigator_factory(world)`` builds the navigator once for the run (it is ``reset`` at
    every new target by the follower). ``is_awg`` marks additional waypoints (default: none,
    all are reference). The robot starts at ``start_xy`` (default: the first waypoint, which
    then counts as reached on the first step). ``speed_mps * dt_s`` may not exceed ``max_step_m``: a
    longer physics step would outrun the 0.5 m sensor. ``max_time_s`` (default: 20 times
    the obstacle-free time plus 10 minutes) bounds the run. ``progress(t_s, done, total)`` is
    called every ``progress_every_s`` of simulated time.
    """
    wp = np.asarray(waypoints_xy, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) == 0 or not np.all(np.isfinite(wp)):
        raise ValueError(f"waypoints must be a non-empty finite (K, 2) array, got {wp.shape}")
    for name, v in (("speed_mps", speed_mps), ("dt_s", dt_s), ("reach_radius_m", reach_radius_m),
                    ("timeout_factor", timeout_factor)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    if speed_mps * dt_s > max_step_m:
        raise ValueError(
            f"speed {speed_mps:g} m/s x dt {dt_s:g} s = {speed_mps * dt_s:.3g} m per step exceeds "
            f"{max_step_m:g} m; use a smaller dt_s")
    awg = np.zeros(len(wp), dtype=bool) if is_awg is None else np.asarray(is_awg, dtype=bool)
    if awg.shape != (len(wp),):
        raise ValueError(f"is_awg must have one flag per waypoint ({len(wp)}), got {awg.shape}")

    dropped: list[Dropped] = []
    keep = np.ones(len(wp), dtype=bool)
    if world.known and awg.any():
        in_known = world.inside(wp, known_only=True) & awg
        for k in np.flatnonzero(in_known):
            dropped.append(Dropped(int(k), INSIDE_KNOWN, 0.0))
        keep &= ~in_known
    fly_idx = np.flatnonzero(keep)  # follower seq k flies input waypoint fly_idx[k]
    if fly_idx.size == 0:
        raise ValueError("every waypoint is an additional one inside a known obstacle")

    start = wp[fly_idx[0]] if start_xy is None else np.asarray(start_xy, dtype=float)
    state = VehicleState(x=float(start[0]), y=float(start[1]))
    if len(fly_idx) > 1:
        d = wp[fly_idx[1]] - start
        state.yaw_rad = math.atan2(d[1], d[0])
    if vehicle is None:
        mover: Mover = PointMover(speed_mps, state)
    else:
        mover = Mover(vehicle, state)
    nav = navigator_factory(world)
    bug: Any = getattr(nav, "inner", nav)  # the FTO baseline wraps a TangentBug
    if vehicle is not None and getattr(bug, "max_accel_mps2", False) is None:
        bug.max_accel_mps2 = vehicle.max_accel_mps2  # let TangentBug brake in time
    if vehicle is not None and hasattr(bug, "safe_speed_mps"):
        v_safe = bug.safe_speed_mps(dt_s)
        if speed_mps > v_safe:
            raise ValueError(
                f"at {speed_mps:g} m/s a vehicle braking at {vehicle.max_accel_mps2:g} m/s^2 "
                f"cannot stop within its {bug.sensor.radius_m:g} m sensor range; fly at most "
                f"{math.floor(v_safe * 100) / 100:g} m/s")
    follower = MissionFollower(
        targets_from_xy(wp[fly_idx]), mover, acceptance_radius_m=reach_radius_m,
        cruise_speed_mps=speed_mps, navigator=nav, start_seq=0,
    )
    free_time = float(np.hypot(*np.diff(np.vstack([start, wp[fly_idx]]), axis=0).T).sum()
                      ) / speed_mps
    if max_time_s is None:
        max_time_s = 20.0 * free_time + 600.0
    accel_s = 0.0 if vehicle is None else speed_mps / vehicle.max_accel_mps2

    timed_out: set[int] = set()
    gave_up: set[int] = set()
    cur = [-1]  # the follower seq whose obstacle-free clock runs
    deadline = [math.inf]
    next_progress = [progress_every_s]
    n_steps = [0]

    def drop_late(f: MissionFollower) -> None:
        """The 2x obstacle-free time rule, before each step (skips may cascade)."""
        while not f.finished:
            seq = f.current_seq
            if seq != cur[0]:  # a new target: start its obstacle-free clock
                cur[0] = seq
                g = wp[fly_idx[seq]]
                d = math.hypot(g[0] - mover.state.x, g[1] - mover.state.y)
                deadline[0] = f.t_s + timeout_factor * (d / speed_mps + accel_s)
            if not (awg[int(fly_idx[seq])] and f.t_s >= deadline[0]):
                return
            timed_out.add(seq)
            f.skip_current()

    def after_step(f: MissionFollower) -> None:
        n_steps[0] += 1
        if getattr(nav, "unreachable", False) and not f.finished and f.current_seq == cur[0]:
            gave_up.add(cur[0])
            f.skip_current()
        if progress is not None and f.t_s >= next_progress[0]:
            progress(f.t_s, len(f.events), len(fly_idx))
            next_progress[0] += progress_every_s

    track = fly_follower(follower, dt_s, until_s=max_time_s, before_step=drop_late,
                         on_step=after_step)
    unreachable: list[int] = []
    reached = []
    for ev in follower.events:
        i = int(fly_idx[ev.seq])
        if ev.how == "reached":
            reached.append((i, ev.t_s))
        elif ev.seq in timed_out:
            dropped.append(Dropped(i, TIMEOUT, ev.t_s))
        elif ev.seq in gave_up:
            if awg[i]:
                dropped.append(Dropped(i, UNREACHABLE, ev.t_s))
            else:
                unreachable.append(i)
    if progress is not None:
        progress(follower.t_s, len(follower.events), len(fly_idx))
    info = {"steps": n_steps[0], "sim_time_s": follower.t_s}
    for key in ("stats", "reason"):
        if hasattr(nav, key):
            info[key] = getattr(nav, key)
    return OfflineRun(
        t_s=track.t_s, xy=np.column_stack([track.x, track.y]), is_awg=awg,
        reached=tuple(reached), dropped=tuple(sorted(dropped, key=lambda d: d.index)),
        unreachable=tuple(unreachable), finished=follower.finished, info=info,
    )


def tangentbug_factory(radius_m: float = SENSOR_RANGE_M, n_rays: int = 180, **kwargs: Any
                       ) -> Callable[[World], Navigator]:
    """A ``navigator_factory`` for ``run_offline``: TangentBug with a ``radius_m`` sensor."""

    def make(world: World) -> Navigator:
        return TangentBug(RangeSensor(world, radius_m=radius_m, n_rays=n_rays), **kwargs)

    return make


class PlanPaths(Protocol):
    """What ``fly_plan`` reads of a ``planning.planner.Plan``; a Protocol, so that sim/ stays
    below planning/ (planning's kinematic schedule flies with sim)."""

    @property
    def path(self) -> np.ndarray: ...  # (K, 2) the altered path, metres

    @property
    def is_awg(self) -> np.ndarray: ...  # (K,) bool: an additional (AWG) waypoint

    @property
    def reference_path(self) -> np.ndarray: ...  # the reference route over all laps


@dataclass(frozen=True)
class FlownPlan:
    """What ``fly_plan`` flew: the run, the waypoints given to the robot, and (fto,
    hybrid) every fictive obstacle placed, as (shapely polygon, onset mission time s)."""

    method: str
    run: OfflineRun
    waypoints: np.ndarray
    fictive: tuple = ()


def method_navigator(method: str, sensor_range_m: float = SENSOR_RANGE_M,
                     fto_params: FtoParams | None = None) -> Callable[[World], Navigator]:
    """The ``navigator_factory`` of a ``fly_plan`` method; the navigator it built last is
    kept in ``factory.built``."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")

    def make(world: World) -> Navigator:
        bug = TangentBug(RangeSensor(world, radius_m=sensor_range_m))
        nav: Navigator = bug
        if method == "fto":
            nav = FtoNavigator(bug, fto_params)
        elif method == "hybrid":
            nav = HybridNavigator(bug, fto_params)
        make.built = nav  # type: ignore[attr-defined]
        return nav

    make.built = None  # type: ignore[attr-defined]
    return make


def fly_plan(plan: PlanPaths, method: str, world: World, speed_mps: float, *,
             sensor_range_m: float = SENSOR_RANGE_M, reach_radius_m: float = REACH_RADIUS_M,
             fto_params: FtoParams | None = None,
             progress: Callable[[float, int, int], None] | None = None) -> FlownPlan:
    """Fly a ``planner.Plan`` with ``method`` (see the module docstring) in ``world`` at
    ``speed_mps``: ``awg`` and ``hybrid`` fly ``plan.path`` (its additional waypoints
    droppable), ``none`` and ``fto`` its reference route over all laps. ``fto_params``
    defaults to the FTO's documented seed (docs/fto.md; the hybrid's own interval)."""
    factory = method_navigator(method, sensor_range_m, fto_params)
    if method in ("awg", "hybrid"):
        wp, is_awg = plan.path, plan.is_awg
    else:
        ref = plan.reference_path
        wp, is_awg = ref, np.zeros(len(ref), dtype=bool)
    speed = float(speed_mps)
    run = run_offline(wp, world, factory, speed, min(MAX_DT_S, 0.1 / speed), is_awg=is_awg,
                      reach_radius_m=reach_radius_m, progress=progress)
    nav = factory.built  # type: ignore[attr-defined]
    fictive: tuple = ()
    if method == "fto":
        fictive = tuple((e.polygon, e.draw.onset_s) for e in nav.events if e.polygon is not None)
    elif method == "hybrid":
        fictive = tuple((e.polygon, t) for e, t in zip(nav.events, nav.placed_at_s)
                        if e.polygon is not None)
    return FlownPlan(method, run, np.asarray(wp), fictive)
