"""TangentBug (Kamon, Rivlin & Rimon 1998; Choset et al., *Principles of Robot Motion*, ch. 2)
as a ``Navigator`` for the mission follower, with a limited-range sensor (paper: 0.5 m).

Two behaviours, as in the book:

- **motion-to-goal**: head straight for the goal while the sensed corridor towards it is
  clear; when an obstacle blocks it, head for the endpoint ``O_i`` of the sensed boundary
  that minimises the heuristic distance ``d(x, O_i) + d(O_i, goal)``. When that heuristic
  starts to increase (a local minimum), switch to boundary following.
- **boundary-following**: follow the blocking obstacle in the direction of the last chosen
  endpoint, keeping ``clearance_m`` from it, while recording ``d_followed`` (the smallest
  distance to the goal seen on the followed boundary). Leave when ``d_reach`` -- the goal
  distance of the best point reachable in a straight line: along the free ray to the goal,
  or else the closest sensed point of the followed boundary -- falls below ``d_followed``.

Robustness additions (ours, documented in docs/tangentbug.md):

- the robot is a point kept away from obstacles: the endpoint headings are rotated so the
  robot passes each endpoint at ``clearance_m``, and a final guard never returns a heading
  whose straight corridor comes closer than ``min_clearance_m`` to any sensed point (it
  picks the nearest safe ray direction instead, or holds position);
- concave obstacles: the followed boundary is tracked from step to step (the sensed piece
  nearest to last step's followed point), so inner corners and the far wall of a passage
  do not make it flip sides; an obstacle closer than ``clearance_m`` takes over (a gap
  narrower than twice the clearance is closed and both obstacles are followed as one);
- chatter: back at the same local minimum with no progress since, it commits to boundary
  following until it has followed the boundary away from there;
- inertia (``max_accel_mps2`` given): the aim becomes the vehicle's own position (the
  follower brakes) whenever its straight stopping path is not clear;
- termination: coming back to a point where boundary following started, having followed
  the boundary without a break since (the book's test) -- or, across interrupted follows,
  without having come any closer to the goal since the last pass -- means a full loop round
  the obstacle: the goal is reported unreachable (``unreachable`` / ``reason``) instead of
  looping for ever; so does exceeding a travel budget (``max_travel_m``).

When unreachable, ``steer`` returns the current position (hold); the caller decides (the
offline run skips the waypoint).

This module is longer than 400 lines because TangentBug is one state machine: its two
behaviours, the robustness additions above and their shared geometry read the same state
every step, and splitting them would pass that state between modules.
"""

from __future__ import annotations

import math

import numpy as np

from .sensor import EdgeSet, RangeSensor, Scan

MOTION_TO_GOAL = "motion-to-goal"
BOUNDARY_FOLLOWING = "boundary-following"
UNREACHABLE = "unreachable"
_FIFTHS = np.arange(5.0)  # the brake guard's five directions, from the velocity to the aim


def _corridor_clear(pts: np.ndarray, pos: np.ndarray, dirs: np.ndarray, length_m: float,
                    margin_m: float) -> np.ndarray:
    """Per unit direction (D, 2): does the segment pos -> pos + length*dir stay at least
    ``margin_m`` from every point of ``pts`` (M, 2)?"""
    if len(pts) == 0:
        return np.ones(len(dirs), dtype=bool)
    rel = pts - pos  # (M, 2)
    p = rel @ dirs.T  # (M, D) projections
    s = np.minimum(np.maximum(p, 0.0), length_m)  # np.clip, without its wrapper's cost
    d2 = (rel * rel).sum(axis=1)[:, None] - 2.0 * s * p + s * s
    return d2.min(axis=0) >= margin_m * margin_m


class TangentBug:
    """TangentBug navigator; see the module docstring.

    ``sensor``: the ``RangeSensor`` it sees the world with. ``extra``: edges of temporary
    obstacles (set by the FTO baseline before every ``steer``), seen by the same sensor.
    """

    def __init__(
        self,
        sensor: RangeSensor,
        *,
        clearance_m: float = 0.15,
        min_clearance_m: float = 0.05,
        lookahead_m: float = 0.25,
        tolerance_m: float = 0.02,
        loop_tol_m: float = 0.1,
        max_travel_m: float | None = None,
        max_hold_steps: int = 400,
        max_accel_mps2: float | None = None,
    ):
        R = sensor.radius_m
        if not 0 < min_clearance_m < clearance_m < R:
            raise ValueError(
                f"need 0 < min_clearance_m ({min_clearance_m}) < clearance_m ({clearance_m}) "
                f"< sensor radius ({R})")
        if not 0 < lookahead_m <= R - min_clearance_m:
            raise ValueError(f"lookahead_m must be in (0, {R - min_clearance_m:g}] "
                             "(sensor radius minus min_clearance_m)")
        self.sensor = sensor
        self.clearance_m = float(clearance_m)
        self.min_clearance_m = float(min_clearance_m)
        self.visible_margin_m = 0.5 * (self.clearance_m + self.min_clearance_m)
        self.lookahead_m = float(lookahead_m)
        self.tolerance_m = float(tolerance_m)
        self.loop_tol_m = float(loop_tol_m)
        self.loop_away_m = 3.0 * float(loop_tol_m)
        self.max_travel_m = max_travel_m
        self.max_hold_steps = int(max_hold_steps)
        if max_accel_mps2 is not None and not (math.isfinite(max_accel_mps2)
                                               and max_accel_mps2 > 0):
            raise ValueError("max_accel_mps2 must be a positive number (or None: no inertia)")
        self.max_accel_mps2 = max_accel_mps2
        self._vel = np.zeros(2)  # estimated from successive steer() calls
        self._t_last: float | None = None
        self._dt_s = 0.0
        self.extra: EdgeSet | None = None
        self.last_scan: Scan | None = None
        self.stats = {"boundary_follows": 0, "leaves": 0, "commits": 0, "holds": 0,
                      "guard_turns": 0, "brakes": 0}
        self._goal: np.ndarray | None = None
        self.reset(np.zeros(2), np.zeros(2))

    # ---- Navigator protocol ------------------------------------------------------------
    def reset(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> None:
        start = np.asarray(start_xy, dtype=float).reshape(2).copy()
        self._goal = np.asarray(goal_xy, dtype=float).reshape(2).copy()
        self.mode = MOTION_TO_GOAL
        self.reason = ""
        self._sub = ""  # motion-to-goal: "goal" (straight) or "endpoint"
        self._h_min = math.inf
        self._o_best: np.ndarray | None = None
        self._dir = 1  # +1: obstacle on the right (turn counter-clockwise around it)
        self._d_followed = math.inf
        self._follow_pt: np.ndarray | None = None
        self._commit_at: np.ndarray | None = None  # no leaving until followed away from here
        # where boundary following started, as the boundary point followed then (the
        # robot's own distance to the boundary varies): x, y, d_best then, has-been-away
        # flag, and "followed the boundary without a break since"
        self._entries = np.empty((0, 5))
        self._d_best = float(np.hypot(*(self._goal - start)))
        self._travel_m = 0.0
        self._last = start
        self._holds = 0
        d0 = self._d_best
        self._budget_m = (float(self.max_travel_m) if self.max_travel_m is not None
                          else 100.0 + 20.0 * d0)

    @property
    def unreachable(self) -> bool:
        return self.mode == UNREACHABLE

    def steer(self, pos_xy: np.ndarray, goal_xy: np.ndarray, t_s: float) -> np.ndarray:
        pos = np.asarray(pos_xy, dtype=float).reshape(2)
        goal = np.asarray(goal_xy, dtype=float).reshape(2)
        if self._goal is None or goal[0] != self._goal[0] or goal[1] != self._goal[1]:
            self.reset(pos, goal)  # a caller that changed the goal without reset()
        step = float(np.hypot(*(pos - self._last)))
        self._travel_m += step
        if self._t_last is not None and t_s > self._t_last:
            self._dt_s = t_s - self._t_last
            self._vel = (pos - self._last) / self._dt_s
        self._t_last = float(t_s)
        self._last = pos.copy()
        dg = float(np.hypot(*(goal - pos)))
        self._d_best = min(self._d_best, dg)
        if self.mode == UNREACHABLE:
            return pos.copy()
        if dg < 1e-9:
            return goal.copy()
        if self._travel_m > self._budget_m:
            return self._give_up(pos, f"travelled {self._travel_m:.0f} m without reaching it")
        scan = self.sensor.scan(pos, self.extra)
        self.last_scan = scan
        if self._loop_closed(scan, pos):
            return self._give_up(pos, "went once around an obstacle without getting closer")
        target = None
        left = False
        if self.mode == BOUNDARY_FOLLOWING:
            target = self._follow(scan, pos, goal, dg)
            left = target is None
        if target is None:
            target = self._motion_to_goal(scan, pos, goal, dg, allow_follow=not left)
        if target is None:  # motion-to-goal hit a local minimum
            self._enter_follow(scan, pos, goal)
            target = self._follow(scan, pos, goal, dg, leaving_allowed=False)
        return self._brake_guard(scan, pos, self._guard(scan, pos, target))

    # ---- behaviours --------------------------------------------------------------------
    def _motion_to_goal(self, scan: Scan, pos, goal, dg, allow_follow=True):
        self.mode = MOTION_TO_GOAL
        if not scan.any_hit:
            self._sub = "goal"
            return goal.copy()
        R = scan.radius_m
        pts = scan.hit_points
        u = (goal - pos) / dg
        if dg <= R - self.clearance_m:  # final approach: the goal itself is in view
            free = _corridor_clear(pts, pos, u[None], dg, self.min_clearance_m)[0]
        else:
            free = _corridor_clear(pts, pos, u[None], R - self.clearance_m,
                                   self.visible_margin_m)[0]
        if free:
            self._sub = "goal"
            return goal.copy()
        cands = self._endpoints(scan, pos)
        if self._sub != "endpoint":
            self._sub = "endpoint"
            self._h_min = math.inf
        if len(cands):
            h = np.hypot(*(cands - pos).T) + np.hypot(*(goal - cands).T)
            k = int(np.argmin(h))
            if h[k] <= self._h_min + self.tolerance_m or not allow_follow:
                self._h_min = min(self._h_min, float(h[k]))
                self._o_best = cands[k]
                return cands[k].copy()
        if not allow_follow:  # just left the boundary: hold the heading for one step
            return goal.copy()
        return None

    def _endpoints(self, scan: Scan, pos) -> np.ndarray:
        """Endpoints O_i of the sensed boundary pieces, each rotated away from its piece so
        that heading for it passes the end at ``clearance_m``; only those whose straight
        corridor is clear."""
        ang, rng, sgn = [], [], []
        for seg in scan.segments:
            if seg.closed:
                continue
            for ray, s in ((seg.rays[0], -1.0), (seg.rays[-1], 1.0)):
                ang.append(scan.angles[ray])
                rng.append(scan.ranges_m[ray])
                sgn.append(s)
        if not ang:
            return np.empty((0, 2))
        ang_a = np.asarray(ang)
        rng_a = np.asarray(rng)
        delta = np.arcsin(np.minimum(1.0, self.clearance_m / np.maximum(rng_a, 1e-9)))
        phi = ang_a + np.asarray(sgn) * delta
        dirs = np.stack([np.cos(phi), np.sin(phi)], axis=1)
        reach = np.minimum(rng_a, scan.radius_m - self.clearance_m)
        ok = np.array([
            _corridor_clear(scan.hit_points, pos, dirs[i:i + 1], reach[i],
                            self.visible_margin_m)[0] for i in range(len(dirs))
        ])
        return (pos + dirs * rng_a[:, None])[ok]

    def _enter_follow(self, scan: Scan, pos, goal) -> None:
        self.mode = BOUNDARY_FOLLOWING
        self.stats["boundary_follows"] += 1
        k, r = scan.nearest()
        q = scan.points[k]
        n = (q - pos) / r
        ref = self._o_best if (self._sub == "endpoint" and self._o_best is not None) else goal
        v = ref - pos
        self._dir = 1 if n[0] * v[1] - n[1] * v[0] >= 0.0 else -1
        self._follow_pt = q.copy()
        seg = self._segment_of(scan, k)
        self._d_followed = float(np.hypot(*(seg.points - goal).T).min())
        self._commit_at = None
        if len(self._entries):
            near = np.hypot(*(self._entries[:, :2] - q).T) < self.loop_tol_m
            if near.any():  # same place as an earlier start: follow on from there
                e = self._entries
                if (self._d_best >= e[near, 2] - self.tolerance_m).all():
                    # back at the same local minimum with no progress since: motion-to-goal
                    # and boundary following are chasing each other here. Commit to the
                    # boundary until it has been followed away from this spot.
                    self._commit_at = q.copy()
                    self.stats["commits"] += 1
                e[near, 2] = np.minimum(e[near, 2], self._d_best)
                e[near, 4] = 1.0
                return
        self._entries = np.vstack([self._entries, [q[0], q[1], self._d_best, 0.0, 1.0]])

    def _follow(self, scan: Scan, pos, goal, dg, leaving_allowed=True):
        if not scan.any_hit:  # the boundary vanished (a temporary obstacle went away)
            self.mode = MOTION_TO_GOAL
            self._sub = ""
            return None
        seg, q = self._followed(scan, pos)
        seg_d = float(np.hypot(*(seg.points - goal).T).min())
        if self._commit_at is not None and np.hypot(*(q - self._commit_at)) > self.loop_away_m:
            self._commit_at = None
        if leaving_allowed and self._commit_at is None:
            R = scan.radius_m
            reach = min(dg, R - self.clearance_m)
            u = (goal - pos) / dg
            margin = self.min_clearance_m if dg <= reach else self.visible_margin_m
            if _corridor_clear(scan.hit_points, pos, u[None], reach, margin)[0]:
                d_reach = dg - reach
            else:
                d_reach = seg_d
            if d_reach < self._d_followed - self.tolerance_m:
                self.mode = MOTION_TO_GOAL
                self._sub = ""
                self.stats["leaves"] += 1
                return None
        self._d_followed = min(self._d_followed, seg_d)
        self._follow_pt = q.copy()
        v = q - pos
        r = float(np.hypot(*v))
        n = v / r
        t = self._dir * np.array((-n[1], n[0]))
        corr = max(-1.0, min(1.0, (r - self.clearance_m) / self.clearance_m))
        h = t + corr * n
        k_near, r_near = scan.nearest()
        if r_near < self.clearance_m and r_near < r - 1e-9:
            # something else is closer than the clearance: keep away from it as well
            m = (scan.points[k_near] - pos) / r_near
            h = h + (r_near - self.clearance_m) / self.clearance_m * m
        nh = float(np.hypot(*h))
        h = h / nh if nh > 1e-9 else t
        return pos + self.lookahead_m * h

    def _segment_of(self, scan: Scan, ray: int):
        k = int(scan.ray_segment[ray])
        if k < 0:
            raise AssertionError("a hit ray belongs to no boundary piece")  # pragma: no cover
        return scan.segments[k]

    def _followed(self, scan: Scan, pos):
        """The boundary piece being followed and its point nearest to the robot.

        The piece is tracked from step to step (the one holding the hit nearest to last
        step's followed point), so the far wall of a passage does not capture the follower;
        but another piece closer than ``clearance_m``, and closer than the followed one by a
        quarter of it (hysteresis), takes over: a gap narrower than twice the clearance is
        closed and the two obstacles are followed as one (``_follow`` also keeps away from
        the nearer wall).
        """
        pts = scan.points
        hit = scan.hit
        ray = -1
        if self._follow_pt is not None:
            d = np.where(hit, np.hypot(*(pts - self._follow_pt).T), np.inf)
            k = int(np.argmin(d))
            if d[k] <= 2.0 * self.lookahead_m:
                ray = k
        k_near, r_near = scan.nearest()
        if ray < 0:
            ray = k_near
        seg = self._segment_of(scan, ray)
        dist = np.hypot(*(seg.points - pos).T)
        j = int(np.argmin(dist))
        # hysteresis: squeezed between two pieces, do not hop from one to the other
        if (r_near < min(float(dist[j]) - 0.25 * self.clearance_m, self.clearance_m)
                and scan.ray_segment[k_near] != scan.ray_segment[ray]):
            seg = self._segment_of(scan, k_near)
            j = int(np.argmin(np.hypot(*(seg.points - pos).T)))
        return seg, seg.points[j]

    # ---- safety and termination --------------------------------------------------------
    def _guard(self, scan: Scan, pos, target) -> np.ndarray:
        """Never head into an obstacle: keep ``min_clearance_m`` along the next stretch."""
        d = target - pos
        L = float(np.hypot(*d))
        if L < 1e-12 or not scan.any_hit:
            self._holds = 0
            return target
        pts = scan.hit_points
        r0 = float(np.sqrt(((pts - pos) ** 2).sum(axis=1).min()))
        margin = min(self.min_clearance_m, r0 * (1.0 - 1e-6))  # already closer: move away
        check = min(L, scan.radius_m - self.min_clearance_m)
        if _corridor_clear(pts, pos, (d / L)[None], check, margin)[0]:
            self._holds = 0
            return target
        length = min(check, self.lookahead_m)
        dirs = self.sensor.dirs
        ok = _corridor_clear(pts, pos, dirs, length, margin)
        if not ok.any():
            self._holds += 1
            self.stats["holds"] += 1
            if self._holds > self.max_hold_steps:
                return self._give_up(pos, "boxed in: no direction is clear")
            return pos.copy()
        self._holds = 0
        self.stats["guard_turns"] += 1
        score = np.where(ok, dirs @ (d / L), -np.inf)
        return pos + length * dirs[int(np.argmax(score))]

    def safe_speed_mps(self, dt_s: float = 0.0) -> float:
        """Top speed at which a vehicle braking at ``max_accel_mps2`` still stops within
        what the sensor sees, ``min_clearance_m`` short (inf for the inertia-free robot)."""
        if self.max_accel_mps2 is None:
            return math.inf
        a = self.max_accel_mps2
        s = self.sensor.radius_m - self.min_clearance_m
        # v^2 / (2a) + v dt = s
        return -a * dt_s + math.sqrt((a * dt_s) ** 2 + 2.0 * a * s)

    def _brake_guard(self, scan: Scan, pos, aim) -> np.ndarray:
        """A vehicle with inertia (``max_accel_mps2`` given) must always be able to stop in
        clear space: while its straight stopping path -- along its present velocity and
        every direction between it and the aim -- is not clear by ``min_clearance_m``, the
        aim is its own position, which makes the follower brake."""
        if self.max_accel_mps2 is None or not scan.any_hit:
            return aim
        v = float(np.hypot(*self._vel))
        if v < 1e-6:
            return aim
        stop_m = v * v / (2.0 * self.max_accel_mps2) + v * self._dt_s
        # beyond what the sensor can vouch for: brake for anything in range on the way
        length = stop_m if stop_m < scan.radius_m - self.min_clearance_m else scan.radius_m
        a0 = math.atan2(self._vel[1], self._vel[0])
        d = aim - pos
        span = 0.0
        if np.hypot(*d) > 1e-9:
            span = (math.atan2(d[1], d[0]) - a0 + math.pi) % (2.0 * math.pi) - math.pi
        ang = a0 + _FIFTHS * (span / 4.0)  # np.linspace(0, span, 5), bit for bit
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        pts = scan.hit_points
        r0 = float(np.sqrt(((pts - pos) ** 2).sum(axis=1).min()))
        margin = min(self.min_clearance_m, r0 * (1.0 - 1e-6))
        if _corridor_clear(pts, pos, dirs, length, margin).all():
            return aim
        self.stats["brakes"] += 1
        return pos.copy()

    def _loop_closed(self, scan: Scan, pos) -> bool:
        """Back at a boundary point where boundary following started, after having been
        away: a full loop round the obstacle if the robot followed it without a break since
        (the book's test), or if it has come no closer to the goal since it was last there.
        The robot's place on the boundary is the point it follows (or the nearest hit)."""
        e = self._entries
        if not len(e) or not scan.any_hit:
            return False
        if self.mode != BOUNDARY_FOLLOWING:
            e[:, 4] = 0.0
        if self.mode == BOUNDARY_FOLLOWING and self._follow_pt is not None:
            here = self._follow_pt
        else:
            here = scan.points[scan.nearest()[0]]
        dist = np.hypot(e[:, 0] - here[0], e[:, 1] - here[1])
        e[:, 3] = np.where(dist > self.loop_away_m, 1.0, e[:, 3])
        back = (e[:, 3] > 0) & (dist < self.loop_tol_m)
        if not back.any():
            return False
        no_progress = self._d_best >= e[:, 2] - self.tolerance_m
        if (back & ((e[:, 4] > 0) | no_progress)).any():
            return True
        e[back, 2] = self._d_best  # came closer meanwhile: judge the next pass against now
        e[back, 3] = 0.0
        return False

    def _give_up(self, pos, why: str) -> np.ndarray:
        self.mode = UNREACHABLE
        self.reason = f"goal unreachable: {why}"
        return pos.copy()
