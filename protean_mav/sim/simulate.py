"""Offline flight: the one physics loop that flies a ``MissionFollower`` without network or
clock, and ``simulate_items``, the track the SITL would fly.

``fly_follower`` steps a follower at a fixed physics step and records the track; every
offline flight of the project goes through it: ``simulate_items`` (the kinematic schedule
the replay uses), and ``sim.offline.run_offline`` (the paper's robot with a navigator and
the unknown-obstacle rules) behind ``sim.offline.fly_plan``, which ``simulate``,
``evaluate`` and ``figures`` call. ``simulate_items`` runs exactly the follower and
kinematics the live SITL runs (same ``MissionFollower.step``), so the replay can predict
what a vehicle really does once accelerations and yaw-rate limits cost time.
Deterministic: the same inputs give a bit-identical track.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..mission.frame import LocalFrame
from ..mission.items import MissionItem
from .disturbance import Disturbance
from .follower import MissionFollower, Mover, ReachedEvent
from .kinematics import VehicleLimits, VehicleState
from .navigation import Navigator
from .targets import targets_from_items, targets_from_xy, without_item_radius


@dataclass(frozen=True)
class Track:
    """A flown track, one row per recorded physics step (ENU metres, simulated seconds).

    ``current_seq`` is the mission item being flown at that instant (-1 once finished).
    ``events`` are the items reached, in order; ``finished`` says whether the mission ended
    before ``tmax_s``.
    """

    t_s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    speed_mps: np.ndarray
    current_seq: np.ndarray
    events: tuple[ReachedEvent, ...]
    finished: bool

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def duration_s(self) -> float:
        """Time of the last recorded step (the mission's end if ``finished``)."""
        return float(self.t_s[-1])


def simulate_items(
    items: Sequence[MissionItem] | np.ndarray,
    limits: VehicleLimits,
    dt_s: float = 0.02,
    *,
    frame: LocalFrame | None = None,
    home_alt_m: float = 0.0,
    start_seq: int | None = None,
    acceptance_radius_m: float = 2.0,
    cruise_speed_mps: float | None = None,
    navigator: Navigator | None = None,
    start_state: VehicleState | None = None,
    tmax_s: float = 86_400.0,
    record_every: int = 1,
    on_step: Callable[[MissionFollower], None] | None = None,
    disturbance: Disturbance | None = None,
    item_radius: bool = True,
) -> Track:
    """Fly ``items`` and return the track.

    ``items`` is either a sequence of ``MissionItem`` (then ``frame``, the LocalFrame around
    home, is required, ``home_alt_m`` is home's AMSL altitude and, by the ArduPilot
    convention, item 0 is home so flying starts at ``start_seq=1``), or an (N, 2) / (N, 3)
    array of ENU waypoints in metres (flown from the first, ``start_seq=0``).

    The vehicle starts at rest at home (ENU origin) unless ``start_state`` is given.
    ``record_every`` keeps one physics step in that many (the last one is always kept).
    ``on_step(follower)`` is called after every step (e.g. to apply the paper's "skip an
    additional waypoint not reached in 2x its obstacle-free time" rule with
    ``follower.skip_current()``). ``disturbance`` (sim.disturbance.Disturbance) adds wind
    and a speed factor. ``item_radius=False`` flies as ArduPilot Rover/Copter do: NAV_WAYPOINT's
    param2 is ignored and every waypoint uses ``acceptance_radius_m``. The run stops when the mission is finished or at ``tmax_s``.
    """
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise ValueError("dt_s must be a positive number of seconds")
    if isinstance(items, np.ndarray):
        targets = targets_from_xy(items)
        first = 0 if start_seq is None else start_seq
    else:
        if frame is None:
            raise ValueError("simulate_items needs the LocalFrame around home for mission items")
        targets = targets_from_items(list(items), frame, home_alt_m)
        if not item_radius:
            targets = without_item_radius(targets)
        first = 1 if start_seq is None else start_seq
    mover = Mover(limits, start_state.copy() if start_state is not None else VehicleState(),
                  disturbance)
    follower = MissionFollower(
        targets, mover, acceptance_radius_m=acceptance_radius_m,
        cruise_speed_mps=cruise_speed_mps, navigator=navigator, start_seq=first,
    )
    return fly_follower(follower, dt_s, max_steps=int(math.ceil(tmax_s / dt_s)),
                        on_step=on_step, record_every=record_every)


def fly_follower(
    follower: MissionFollower,
    dt_s: float,
    *,
    max_steps: int | None = None,
    until_s: float | None = None,
    before_step: Callable[[MissionFollower], None] | None = None,
    on_step: Callable[[MissionFollower], None] | None = None,
    record_every: int = 1,
) -> Track:
    """Step ``follower`` by ``dt_s`` until its mission is finished, ``max_steps`` steps were
    taken or its clock reached ``until_s``; return the track (the start, then one row per
    ``record_every`` steps, the last step always kept).

    ``before_step(follower)`` may skip targets before a step (the run ends if that finishes
    the mission); ``on_step(follower)`` is called after every step, before it is recorded.
    """
    mover = follower.mover
    cols: list[list[float]] = [[] for _ in range(6)]
    s = mover.state

    def record() -> None:
        cols[0].append(follower.t_s)
        cols[1].append(s.x)
        cols[2].append(s.y)
        cols[3].append(s.z)
        cols[4].append(math.hypot(s.vx, s.vy))
        cols[5].append(follower.current_seq)

    record()
    k = 0
    while (not follower.finished and (max_steps is None or k < max_steps)
           and (until_s is None or follower.t_s < until_s)):
        if before_step is not None:
            before_step(follower)
            if follower.finished:
                break
        follower.step(dt_s)
        k += 1
        if on_step is not None:
            on_step(follower)
        if k % record_every == 0 or follower.finished:
            record()
    return Track(
        t_s=np.array(cols[0]), x=np.array(cols[1]), y=np.array(cols[2]), z=np.array(cols[3]),
        speed_mps=np.array(cols[4]), current_seq=np.array(cols[5], dtype=np.int64),
        events=tuple(follower.events), finished=follower.finished,
    )
