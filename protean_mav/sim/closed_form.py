"""The rover's mission follower as a discrete-time system solved per segment: the kinematic
schedule of key-format version 3 without stepping every 20 ms physics step in Python.

``MissionFollower`` (sim/follower.py) with ``step_rover`` (sim/kinematics.py), at the SITL's
fixed step dt, is a discrete system. Between two waypoints (a *segment*) it passes through a
few *phases*, and in most of them the step-to-step recurrence has a closed form:

- **aligned** (the heading error is within one step's turn): the first step turns the rover
  onto the bearing of the goal, and from then on it drives the straight line to the goal, so
  the system is one-dimensional: distance d_j, speed v_j. Its speed is then, by ArduPilot's
  rule as the follower has it, ``min(v + a dt, want)`` or ``max(v - a dt, want)`` with
  ``want = min(cruise, sqrt(e^2 + 2 a d))`` (``approach_speed``). While the speed rises by
  exactly a dt per step (*accelerating*), stays at the cruise speed (*cruising*) or falls by
  exactly a dt (*braking above the braking curve*: the discrete braking curve lies below the
  continuous one, so a rover that joins it keeps braking at a dt per step), v_j and
  d_j = d_0 - dt (j v_0 + dv j (j + 1) / 2) are closed forms, the step at which the phase
  ends is the root of a quadratic (checked on the integers next to it), and so is the step at
  which the acceptance circle is entered (|d_j| <= r).
- every other step (turning at the yaw-rate limit, tracking the braking curve, the step
  that changes regime) is taken exactly as ``step_rover`` takes it, in plain floats.

Not the continuous-time motion: the discrete one, so a waypoint is reached at the same step
as the stepped follower reaches it (a continuous closed form would be off by up to a step
per waypoint, seconds over a lap of thousands). Positions differ from the stepped ones only
by float rounding (tests/test_closed_form.py bounds them); the step counts, so the reach
times, are the same.

Supported missions are what the planner makes for a rover: DO_CHANGE_SPEED and plain
NAV_WAYPOINTs (no hold). ``schedule_rover`` returns None for anything else; the caller flies
the stepped follower then.

Cost: O(steps not in a closed-form phase + phases) per mission; for the zig-zag of a 12 km
perimeter about a third of the steps (the turns) are taken one by one. That is about 0.85 s
of CPU in Python for the lap's 14,000 s of flight, so the same system is also compiled:
``sim/_rover_kernel.c``, this module's phases and float operations in the same order in C
(``math.hypot`` and the arc's complex end asked of Python), built by ``pip install`` as an
optional extension. It returns the very arrays this module computes, bit for bit
(tests/test_closed_form.py), in about a tenth of the time; where it is not built, this
module flies the mission with the same results. This module stays the specification.

This module is longer than 400 lines because it is one discrete system: the piecewise track
it produces, the per-segment phases that must agree step for step with the stepped
follower, and the turning run's hot loop written out once per speed rule (the schedule's
CPU is spent there; a shared loop with a branch per step was measured slower).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from ..mission.mavlink_enums import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT
from .events import ReachedEvent
from .kinematics import ROVER, VehicleLimits
from .piecewise import ARC, LINE, POINTS, PiecewiseTrack, arc_sums
from .targets import Target, corner_speed, through_last_nav

_TWO_PI = 2.0 * math.pi

_kernel: ModuleType | None
try:  # the compiled kernel (sim/_rover_kernel.c), built by `pip install`; optional
    from . import _rover_kernel as _kernel
except ImportError:  # not built (no C compiler): this module's Python, the same numbers
    _kernel = None
# the kernel's target codes
_T_WAYPOINT, _T_SPEED, _T_HOLD, _T_OTHER = 0, 1, 2, 3


def _wrap_pi(a: float) -> float:
    """Angle to [-pi, pi), as sim.kinematics does it."""
    return (a + math.pi) % _TWO_PI - math.pi


def schedule_rover(targets: Sequence[Target], limits: VehicleLimits, dt_s: float, *,
                   acceptance_radius_m: float, cruise_speed_mps: float | None,
                   max_steps: int, start_seq: int = 1) -> PiecewiseTrack | None:
    """The track ``simulate_items`` flies for a rover mission of DO_CHANGE_SPEED and plain
    NAV_WAYPOINT targets, from rest at the origin, per segment in closed form where the
    discrete system has one. None when the mission or vehicle is not of that kind."""
    if limits.kind != ROVER:
        return None
    targets = list(targets)
    if _kernel is not None:
        fields = [(t.seq, t.command, t.x, t.y, t.z, t.radius_m, t.hold_s, t.speed_mps)
                  for t in targets]
        return _fly_compiled(fields, limits, dt_s, acceptance_radius_m, cruise_speed_mps,
                             max_steps, start_seq)
    flight = _RoverFlight(limits, dt_s, acceptance_radius_m, cruise_speed_mps, max_steps)
    return flight.fly(targets, start_seq)


def schedule_rover_fields(fields: Sequence[tuple], limits: VehicleLimits, dt_s: float, *,
                          acceptance_radius_m: float, cruise_speed_mps: float | None,
                          max_steps: int, start_seq: int = 1) -> PiecewiseTrack | None:
    """``schedule_rover`` of the targets whose fields are ``fields`` (``Target``'s order, as
    ``targets.target_fields`` gives them): the compiled kernel reads them as they are, no
    Target built (a 12 km lap has 6,000)."""
    if limits.kind == ROVER and _kernel is not None:
        return _fly_compiled(fields, limits, dt_s, acceptance_radius_m, cruise_speed_mps,
                             max_steps, start_seq)
    return schedule_rover([Target(*f) for f in fields], limits, dt_s,
                          acceptance_radius_m=acceptance_radius_m,
                          cruise_speed_mps=cruise_speed_mps, max_steps=max_steps,
                          start_seq=start_seq)


def _fly_compiled(fields: Sequence[tuple], lim: VehicleLimits, dt_s: float, radius_m: float,
                  cruise_speed_mps: float | None, max_steps: int,
                  start_seq: int) -> PiecewiseTrack | None:
    """``_RoverFlight.fly`` by the compiled kernel (sim/_rover_kernel.c): the same track,
    every float bit for bit (tests/test_closed_form.py). ``fields``: each target's seq,
    command, x, y, z, radius_m, hold_s, speed_mps (Target's first eight, in order)."""
    fields = fields[:through_last_nav([f[1] for f in fields])]
    n = len(fields)
    if n:
        cols = list(zip(*fields))
        seq = cols[0]
        cmd = np.array(cols[1], dtype=np.int64)
        tx, ty, tr, hold, ts = (np.array(cols[c], dtype=np.float64) for c in (2, 3, 5, 6, 7))
    else:
        seq, cmd = (), np.zeros(0, dtype=np.int64)
        tx = ty = tr = hold = ts = np.zeros(0)
    # the kernel's code of each target: what _RoverFlight.fly and turn_speed ask of it
    waypoint = (cmd == MAV_CMD_NAV_WAYPOINT) & ~(np.isnan(tx) | np.isnan(ty))
    codes = np.full(n, _T_OTHER, dtype=np.int8)
    codes[waypoint] = np.where(hold[waypoint] > 0.0, _T_HOLD, _T_WAYPOINT)
    codes[cmd == MAV_CMD_DO_CHANGE_SPEED] = _T_SPEED
    vmax = lim.max_speed_mps
    mt = math.radians(lim.max_yaw_rate_dps) * dt_s
    zl, zr = cmath.exp(1j * mt), cmath.exp(-1j * mt)
    assert _kernel is not None  # called only with the kernel built
    out = _kernel.fly(codes, tx, ty, tr, ts, float(dt_s), lim.max_accel_mps2, mt, vmax,
                      float(radius_m), min(vmax, cruise_speed_mps or vmax), int(max_steps),
                      zl.real, zl.imag, zr.real, zr.imag, int(start_seq), math.hypot,
                      _arc_offset)
    if out is None:
        return None
    k, finished, ev_i, ev_k, k0, kind, pi, px, py, line, arc = out
    dt = float(dt_s)
    events = tuple(ReachedEvent(seq[i], j * dt, "reached")
                   for i, j in zip(np.frombuffer(ev_i, np.int64).tolist(),
                                   np.frombuffer(ev_k, np.int64).tolist()))
    return PiecewiseTrack(
        dt_s=dt, n_steps=k, events=events, finished=bool(finished),
        piece_k0=np.frombuffer(k0, np.int64), piece_kind=np.frombuffer(kind, np.int8),
        piece_i=np.frombuffer(pi, np.int64), px=np.frombuffer(px), py=np.frombuffer(py),
        line=np.frombuffer(line).reshape(-1, 6), arc=np.frombuffer(arc).reshape(-1, 7))


def _arc_offset(zr: float, zi: float, n: int, wr: float, wi: float, v0: float, inc: float,
                dt: float) -> tuple[float, float]:
    """Where a turning run of n steps ends, relative to its start: ``_RoverFlight._turning``'s
    own complex arithmetic, for the compiled kernel (so that it is the same to the bit)."""
    S1, S2 = arc_sums(complex(zr, zi), n)
    q = dt * complex(wr, wi) * (v0 * S1 + inc * S2)
    return q.real, q.imag


class _RoverFlight:
    def __init__(self, lim: VehicleLimits, dt_s: float, radius_m: float,
                 cruise_speed_mps: float | None, max_steps: int):
        self.dt = float(dt_s)
        self.a = lim.max_accel_mps2
        self.dv = lim.max_accel_mps2 * dt_s
        self.mt = math.radians(lim.max_yaw_rate_dps) * dt_s
        self.vmax = lim.max_speed_mps
        self.radius = float(radius_m)
        self.cruise = min(self.vmax, cruise_speed_mps or self.vmax)
        self.max_steps = max_steps
        # state: position, course, speed; steps taken
        self.x = self.y = self.yaw = self.v = 0.0
        self.k = 0
        # pieces
        self.piece_k0: list[int] = []
        self.piece_kind: list[int] = []
        self.piece_i: list[int] = []
        self.px: list[float] = []
        self.py: list[float] = []
        self.lines: list[tuple[float, ...]] = []
        self.arcs: list[tuple[float, ...]] = []
        self._open_points = False
        self._z = {1.0: cmath.exp(1j * self.mt), -1.0: cmath.exp(-1j * self.mt)}

    # ---- pieces ----------------------------------------------------------------------
    def _record_step(self) -> None:
        """The state after step self.k was taken one by one."""
        if not self._open_points:
            self.piece_k0.append(self.k)
            self.piece_kind.append(POINTS)
            self.piece_i.append(len(self.px))
            self._open_points = True
        self.px.append(self.x)
        self.py.append(self.y)

    def _record_line(self, ux: float, uy: float, v0: float, dv: float) -> None:
        """A line piece starting at the current state (step self.k)."""
        self.piece_k0.append(self.k)
        self.piece_kind.append(LINE)
        self.piece_i.append(len(self.lines))
        self.lines.append((self.x, self.y, ux, uy, v0, dv))
        self._open_points = False

    def _record_arc(self, turn: float, v0: float, dv: float) -> None:
        self.piece_k0.append(self.k)
        self.piece_kind.append(ARC)
        self.piece_i.append(len(self.arcs))
        self.arcs.append((self.x, self.y, self.yaw, v0, dv, turn, 0.0))
        self._open_points = False

    # ---- mission ---------------------------------------------------------------------
    def fly(self, targets: list[Target], start_seq: int) -> PiecewiseTrack | None:
        targets = targets[:through_last_nav([t.command for t in targets])]
        events: list[ReachedEvent] = []
        self._record_step()  # the start
        finished = True
        i = min(start_seq, len(targets))
        while i < len(targets):
            tgt = targets[i]
            if tgt.command == MAV_CMD_DO_CHANGE_SPEED:
                if tgt.speed_mps > 0 and math.isfinite(tgt.speed_mps):
                    self.cruise = min(float(tgt.speed_mps), self.vmax)
                events.append(ReachedEvent(tgt.seq, self.k * self.dt, "reached"))
                i += 1
                continue
            if tgt.command != MAV_CMD_NAV_WAYPOINT or not tgt.has_xy or tgt.hold_s > 0.0:
                return None
            r = tgt.radius_m if tgt.radius_m > 0 else self.radius
            e = self._corner_speed(targets, i)
            if not self._segment(tgt.x, tgt.y, r, e):
                finished = False
                break
            events.append(ReachedEvent(tgt.seq, self.k * self.dt, "reached"))
            i += 1
        return PiecewiseTrack(
            dt_s=self.dt, n_steps=self.k, events=tuple(events), finished=finished,
            piece_k0=np.array(self.piece_k0, dtype=np.int64),
            piece_kind=np.array(self.piece_kind, dtype=np.int8),
            piece_i=np.array(self.piece_i, dtype=np.int64),
            px=np.array(self.px), py=np.array(self.py),
            line=np.array(self.lines, dtype=np.float64).reshape(-1, 6),
            arc=np.array(self.arcs, dtype=np.float64).reshape(-1, 7),
        )

    def _corner_speed(self, targets: list[Target], i: int) -> float:
        """MissionFollower._corner_speed for a plain waypoint (no hold)."""
        return corner_speed(targets, i, self.x, self.y, self.cruise)

    # ---- one segment -----------------------------------------------------------------
    def _segment(self, gx: float, gy: float, r: float, e: float) -> bool:
        """Fly to (gx, gy) until inside radius r; False if max_steps ran out first."""
        r2 = r * r
        mt, atan2, pi, two_pi = self.mt, math.atan2, math.pi, _TWO_PI
        while self.k < self.max_steps:
            dx, dy = gx - self.x, gy - self.y
            err = 0.0
            if dx != 0.0 or dy != 0.0:
                err = (atan2(dy, dx) - self.yaw + pi) % two_pi - pi  # _wrap_pi, inlined
                run = None
                if -1e-9 < err < 1e-9:
                    run = self._aligned(gx, gy, r, e)
                elif err > mt or err < -mt:
                    run = self._turning(gx, gy, r, e, err, dx, dy)
                if run is not None:
                    if run:
                        return True
                    continue
            self._step(gx, gy, e, err, dx, dy)
            dx, dy = gx - self.x, gy - self.y
            if dx * dx + dy * dy <= r2:
                return True
        return False

    def _step(self, gx: float, gy: float, e: float, err: float, dx: float,
              dy: float) -> None:
        """One physics step exactly as MissionFollower.step + step_rover take it (the speed
        carried, not recomputed from its components); (dx, dy) is the goal from the
        current position and ``err`` the heading error to it, as ``_segment`` has them."""
        x, y, yaw, v = self.x, self.y, self.yaw, self.v
        dist = math.hypot(dx, dy)
        want = min(self.cruise, math.sqrt(e * e + 2.0 * self.a * dist))  # approach_speed
        if dx != 0.0 or dy != 0.0:
            mt = self.mt
            turn = -mt if err < -mt else (mt if err > mt else err)
            yaw = _wrap_pi(yaw + turn)
            c = math.cos(err - turn)
            want = max(0.0, min(want, self.vmax)) * (c if c > 0.0 else 0.0)
        else:
            want = 0.0
        dv = self.dv
        v = min(v + dv, want) if want >= v else max(v - dv, want)
        self.x = x + v * math.cos(yaw) * self.dt
        self.y = y + v * math.sin(yaw) * self.dt
        self.yaw, self.v = yaw, v
        self.k += 1
        self._record_step()

    def _aligned(self, gx: float, gy: float, r: float, e: float) -> bool | None:
        """Heading on the bearing of the goal: take the longest run of steps whose speed
        rule has a closed form (accelerating, cruising, braking at a dt per step), ending
        at the acceptance circle if it comes first. True when the circle was entered, False
        when the run ended before it, None when no such run starts here (the caller takes
        one step). Every run end is the root of a linear or quadratic equation in the step
        number, checked on the integers next to it."""
        d0 = math.hypot(gx - self.x, gy - self.y)
        if d0 <= r:
            return None
        v0, dv, dt, a, cruise = self.v, self.dv, self.dt, self.a, self.cruise
        e2 = e * e
        A0 = math.sqrt(e2 + 2.0 * a * d0)
        if A0 > cruise:
            A0 = cruise
        if v0 + dv <= A0:
            inc = dv  # accelerating
        elif v0 == cruise and A0 == cruise:
            inc = 0.0  # cruising
        elif v0 - dv >= A0 and v0 <= cruise:
            inc = -dv  # braking above the braking curve
        else:
            return None
        half = 0.5 * inc
        # s(j) = dt (j v0 + half j (j + 1)): the distance covered in j steps (written out
        # below, not as a closure: this runs ~13,000 times on a 12 km lap)
        # the run's rule: the last step n that keeps it (unbounded while braking: f(j) of
        # the module docstring grows, so a rover above the braking curve stays above it)
        if inc > 0:
            # v0 + j dv <= cruise, and (v0 + j dv)^2 <= e^2 + 2 a (d0 - s(j - 1))
            qa = dv * dv + a * dt * dv
            qb = 2.0 * v0 * dv + 2.0 * a * dt * v0 - a * dt * dv
            qc = v0 * v0 - e2 - 2.0 * a * d0 - 2.0 * a * dt * v0
            root = (-qb + math.sqrt(max(0.0, qb * qb - 4.0 * qa * qc))) / (2.0 * qa)
            guess = min((cruise - v0) / dv, root)
            n = max(0, min(int(guess), 1 << 40))  # then checked on the integers next to it
            while n > 0:
                vj = v0 + n * inc
                jm = n - 1
                if vj <= cruise and vj * vj <= e2 + 2.0 * a * (
                        d0 - dt * (jm * v0 + half * jm * (jm + 1))):
                    break
                n -= 1
            while True:
                vj = v0 + (n + 1) * inc
                if not (vj <= cruise and vj * vj <= e2 + 2.0 * a * (
                        d0 - dt * (n * v0 + half * n * (n + 1)))):
                    break
                n += 1
        elif inc == 0:
            c2 = cruise * cruise
            n = max(0, min(int(1.0 + (d0 - (c2 - e2) / (2.0 * a)) / (cruise * dt)), 1 << 40))
            while n > 0 and not e2 + 2.0 * a * (d0 - (n - 1) * cruise * dt) >= c2:
                n -= 1
            while e2 + 2.0 * a * (d0 - n * cruise * dt) >= c2:
                n += 1
        else:
            n = 1 << 62
        if n < 1:
            return None
        # the circle: the first j with s(j) >= d0 - r (braking always gets there: its speed
        # stays above sqrt(2 a r) > 0 outside the circle)
        target = d0 - r
        if inc == 0:
            jc = target / (dt * v0)
        else:
            qb = v0 + half
            disc = qb * qb + 2.0 * inc * target / dt
            jc = (-qb + math.sqrt(max(0.0, disc))) / inc if disc >= 0 else 1e18
        j = max(1, min(int(math.ceil(jc)) if jc < 1e18 else 1 << 40, 1 << 40))
        while j > 1 and dt * ((j - 1) * v0 + half * (j - 1) * j) >= target:
            j -= 1
        while not dt * (j * v0 + half * j * (j + 1)) >= target:
            j += 1
        jc = j
        steps = min(n, jc, self.max_steps - self.k)
        if steps < 1:
            return None
        dist = dt * (steps * v0 + half * steps * (steps + 1))
        inside = steps == jc and d0 - dist >= -r
        ux, uy = (gx - self.x) / d0, (gy - self.y) / d0
        self._record_line(ux, uy, v0, inc)
        self.x += ux * dist
        self.y += uy * dist
        self.yaw = math.atan2(uy, ux)
        self.v = v0 + steps * inc
        self.k += steps
        return inside

    def _turning(self, gx: float, gy: float, r: float, e: float, err: float, dx: float,
                 dy: float) -> bool | None:
        """Turning at the yaw-rate limit (heading error beyond one step's turn) while the
        speed rises or falls by a dt per step, or pivots at rest: the course is
        yaw0 + j turn and the position after j steps a closed form (``arc_sums``), stored
        as one ARC piece. Where the run ends depends on the bearing of the goal, which has
        no closed form, so the run's rule is checked at every step - in plain floats, the
        course turned by one complex multiplication, without the follower's objects (about
        a fifth of a stepped follower step). (Conservative advancement - bounds on how fast
        the bearing, the wanted speed and the distance can change, to jump several steps at
        a time - was measured slower: the runs are about 16 steps long.) True / False /
        None as for ``_aligned``; (dx, dy) and ``err`` as for ``_step``."""
        mt, dv, dt, a, cruise, vmax = self.mt, self.dv, self.dt, self.a, self.cruise, self.vmax
        x, y, yaw0, v0 = self.x, self.y, self.yaw, self.v
        ee2, a2 = e * e, 2.0 * a
        r2 = r * r
        sign = 1.0 if err > 0 else -1.0
        turn = sign * mt
        dist = math.hypot(dx, dy)
        want = min(cruise, math.sqrt(ee2 + a2 * dist))
        c = math.cos(err - turn)
        want = max(0.0, min(want, vmax)) * (c if c > 0.0 else 0.0)
        if v0 + dv <= want:
            inc = dv
        elif v0 - dv >= want:
            inc = -dv
        elif v0 == 0.0 and want == 0.0:
            inc = 0.0  # pivoting at rest
        else:
            return None
        z = self._z[sign]
        w = complex(math.cos(yaw0), math.sin(yaw0))
        n, inside = _turn_run(sign, w, z, x, y, gx, gy, v0, inc, dv, dt, ee2, a2, r2, cruise,
                              self.max_steps - self.k)
        if n == 0:
            return None
        self._record_arc(turn, v0, inc)
        S1, S2 = arc_sums(z, n)
        q = dt * w * (v0 * S1 + inc * S2)
        self.x, self.y = self.x + q.real, self.y + q.imag
        self.yaw = _wrap_pi(yaw0 + n * turn)
        self.v = v0 + n * inc
        self.k += n
        return inside


def _turn_run(sign: float, w: complex, z: complex, x: float, y: float, gx: float, gy: float,
              v0: float, inc: float, dv: float, dt: float, ee2: float, a2: float, r2: float,
              cruise: float, left: int) -> tuple[int, bool]:
    """The steps of a turning run (course w z^j, speed v0 + j inc) and whether it ends
    inside the circle, the run's rule checked at every step in plain floats.

    The heading error after a step's turn without atan2 or cos: that turned course is the
    next step's, w' = w z, and with the goal at (dx, dy), w' x (dx, dy) = D sin(err - turn),
    w' . (dx, dy) = D cos(err - turn), the quantities the follower computes with atan2 and
    cos, to rounding. The turn stays at the rate limit while sign (err - turn) lies in
    (0, pi - mt] (sign err in (mt, pi]: beyond pi the error wraps to the other side).
    A right turn (sign -1) is solved as the left turn of the mirror image (y -> -y, exact
    in floats: every product below only changes sign), so the loop has one sense; it has
    one speed rule too (accelerating, braking; pivoting at rest in the general loop), the
    rule's test folded into the loop (this is the hot loop of a zig-zag's schedule)."""
    if sign < 0:
        y, gy, w, z = -y, -gy, w.conjugate(), z.conjugate()
    sqrt = math.sqrt
    zr, zi = z.real, z.imag
    wr, wi = w.real * zr - w.imag * zi, w.real * zi + w.imag * zr
    vdt, idt = v0 * dt, inc * dt
    n = 0
    if inc > 0:
        while n < left:
            n += 1
            vdt += idt
            x += vdt * wr
            y += vdt * wi
            dx, dy = gx - x, gy - y
            d2 = dx * dx + dy * dy
            if d2 <= r2:
                return n, True
            pr, pi_ = wr, wi  # this step's course, then the next one's
            wr, wi = pr * zr - pi_ * zi, pr * zi + pi_ * zr
            if wr * dy - wi * dx <= 0.0:
                return n, False  # err <= mt: the turn is no longer at the rate limit
            cs = wr * dx + wi * dy  # D cos(err - turn)
            if cs <= 0.0:
                return n, False  # wraps (pr x d < 0), or want = 0 < v + dv
            dist = sqrt(d2)
            want = sqrt(ee2 + a2 * dist)
            if want > cruise:
                want = cruise
            if v0 + n * inc + dv > want * (cs / dist):
                return n, False
        return n, False
    if inc < 0:
        while n < left:
            n += 1
            vdt += idt
            x += vdt * wr
            y += vdt * wi
            dx, dy = gx - x, gy - y
            d2 = dx * dx + dy * dy
            if d2 <= r2:
                return n, True
            pr, pi_ = wr, wi
            wr, wi = pr * zr - pi_ * zi, pr * zi + pi_ * zr
            if wr * dy - wi * dx <= 0.0:
                return n, False
            cs = wr * dx + wi * dy
            if cs <= 0.0:
                if pr * dy - pi_ * dx < 0.0:
                    return n, False  # err beyond pi: it wrapped to the other side
                if v0 + n * inc - dv < 0.0:
                    return n, False  # want = 0
                continue
            dist = sqrt(d2)
            want = sqrt(ee2 + a2 * dist)
            if want > cruise:
                want = cruise
            if v0 + n * inc - dv < want * (cs / dist):
                return n, False
        return n, False
    while n < left:  # pivoting at rest: the position stays, the rule is want == 0
        n += 1
        pr, pi_ = wr, wi
        wr, wi = pr * zr - pi_ * zi, pr * zi + pi_ * zr
        dx, dy = gx - x, gy - y
        if dx * dx + dy * dy <= r2:
            return n, True
        if wr * dy - wi * dx <= 0.0:
            return n, False
        if wr * dx + wi * dy > 0.0 or pr * dy - pi_ * dx < 0.0:
            return n, False  # want > 0, or wrapped
    return n, False
