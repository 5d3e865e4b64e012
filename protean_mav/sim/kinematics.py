"""Vehicle kinematics in local ENU metres: a rover (unicycle) and a copter (3-D point mass).

Both models are pure and deterministic: the same state, command and time step give the
bit-identical next state on every run (plain IEEE float arithmetic in a fixed order, no
randomness, no clocks). They are deliberately simple -- enough to make accelerations and
yaw-rate limits cost time the way a real vehicle does, which is what the ally replay and
the paper's timing need -- and they are shared by the offline simulation and the live SITL.

Coordinates: ``x`` east, ``y`` north, ``z`` up (metres above home). ``yaw_rad`` is the ENU
course angle (0 = east, counter-clockwise); ``heading_rad`` gives the compass heading
(0 = north, clockwise) that MAVLink messages carry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ROVER = "rover"
COPTER = "copter"
KINDS = (ROVER, COPTER)


@dataclass(frozen=True)
class VehicleLimits:
    """Physical limits of the simulated vehicle (SI units)."""

    kind: str = ROVER
    max_speed_mps: float = 5.0  # horizontal
    max_accel_mps2: float = 2.0  # horizontal, both speeding up and braking
    max_yaw_rate_dps: float = 90.0  # rover only
    max_climb_mps: float = 2.5  # copter only, up
    max_descent_mps: float = 1.5  # copter only, down
    max_vert_accel_mps2: float = 2.0  # copter only

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"vehicle kind {self.kind!r} is not one of {', '.join(KINDS)}")
        for name in ("max_speed_mps", "max_accel_mps2", "max_yaw_rate_dps", "max_climb_mps",
                     "max_descent_mps", "max_vert_accel_mps2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"vehicle limit {name} must be a positive number, got {v!r}")

    @classmethod
    def default(cls, kind: str) -> VehicleLimits:
        """The vehicle type's default limits: ArduPilot's own parameter defaults, which
        protean-sitl starts with and `plan` assumes when a mission gives none.

        - Rover ``ATC_ACCEL_MAX`` 1.0 m/s^2 (``AR_ATTCONTROL_THR_ACCEL_MAX``) and
          ``ATC_STR_RAT_MAX`` 120 deg/s (``AR_ATTCONTROL_STEER_RATE_MAX``),
          libraries/APM_Control/AR_AttitudeControl.cpp;
        - Copter ``WPNAV_ACCEL`` 250 cm/s^2 (``WPNAV_ACCELERATION``) and ``WPNAV_SPEED``
          1000 cm/s (``WPNAV_WP_SPEED``), libraries/AC_WPNav/AC_WPNav.h.
        ArduPilot has no top-speed parameter for a rover; 5 m/s is protean-sitl's own
        ``SIM_SPEED_MAX``.
        """
        if kind == COPTER:
            return cls(kind=COPTER, max_speed_mps=10.0, max_accel_mps2=2.5)
        return cls(kind=ROVER, max_speed_mps=5.0, max_accel_mps2=1.0, max_yaw_rate_dps=120.0)


@dataclass
class VehicleState:
    """Mutable kinematic state. ``speed_mps`` is the horizontal ground speed."""

    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    vz: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_rps: float = 0.0

    @property
    def speed_mps(self) -> float:
        return math.hypot(self.vx, self.vy)

    @property
    def heading_rad(self) -> float:
        """Compass heading in [0, 2*pi): 0 north, clockwise (MAVLink's convention)."""
        return (math.pi / 2.0 - self.yaw_rad) % (2.0 * math.pi)

    def copy(self) -> VehicleState:
        return VehicleState(self.x, self.y, self.z, self.vx, self.vy, self.vz, self.yaw_rad,
                            self.yaw_rate_rps)


def _wrap_pi(a: float) -> float:
    """Angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def approach_speed(dist_m: float, end_speed_mps: float, cruise_mps: float,
                   accel_mps2: float) -> float:
    """Fastest speed from which the vehicle can still slow to ``end_speed_mps`` in ``dist_m``."""
    v2 = end_speed_mps * end_speed_mps + 2.0 * accel_mps2 * max(dist_m, 0.0)
    return min(cruise_mps, math.sqrt(v2))


def step_rover(s: VehicleState, lim: VehicleLimits, aim_x: float, aim_y: float,
               want_speed_mps: float, dt_s: float) -> None:
    """Advance a unicycle rover by ``dt_s`` towards the aim point, in place.

    The rover turns towards the aim point at no more than the yaw-rate limit and changes
    speed by no more than ``max_accel * dt``. Its wanted speed is scaled by the cosine of the
    heading error (zero beyond 90 degrees, so it pivots rather than orbiting a point inside
    its turning circle).
    """
    dx = aim_x - s.x
    dy = aim_y - s.y
    v = math.hypot(s.vx, s.vy)
    if dx != 0.0 or dy != 0.0:
        err = _wrap_pi(math.atan2(dy, dx) - s.yaw_rad)
        max_turn = math.radians(lim.max_yaw_rate_dps) * dt_s
        turn = max(-max_turn, min(max_turn, err))
        s.yaw_rad = _wrap_pi(s.yaw_rad + turn)
        s.yaw_rate_rps = turn / dt_s
        c = math.cos(err - turn)
        want = max(0.0, min(want_speed_mps, lim.max_speed_mps)) * (c if c > 0.0 else 0.0)
    else:
        s.yaw_rate_rps = 0.0
        want = 0.0
    dv = lim.max_accel_mps2 * dt_s
    v = min(v + dv, want) if want >= v else max(v - dv, want)
    s.vx = v * math.cos(s.yaw_rad)
    s.vy = v * math.sin(s.yaw_rad)
    s.x += s.vx * dt_s
    s.y += s.vy * dt_s
    s.vz = 0.0


def step_copter(s: VehicleState, lim: VehicleLimits, aim_x: float, aim_y: float,
                want_speed_mps: float, aim_z: float, dt_s: float) -> None:
    """Advance a 3-D point-mass copter by ``dt_s`` towards the aim point, in place.

    Horizontal: the velocity vector moves towards ``want_speed`` along the aim direction by
    at most ``max_accel * dt`` (vector change). Vertical: the climb rate moves towards the
    rate that arrives at ``aim_z`` without overshoot, within the climb/descent and vertical
    acceleration limits. The copter's yaw follows its course while it moves.
    """
    dx = aim_x - s.x
    dy = aim_y - s.y
    d = math.hypot(dx, dy)
    want = max(0.0, min(want_speed_mps, lim.max_speed_mps))
    if d > 1e-9:
        wx, wy = want * dx / d, want * dy / d
    else:
        wx = wy = 0.0
    ex, ey = wx - s.vx, wy - s.vy
    e = math.hypot(ex, ey)
    dv = lim.max_accel_mps2 * dt_s
    if e > dv:
        ex, ey = ex * dv / e, ey * dv / e
    s.vx += ex
    s.vy += ey
    s.x += s.vx * dt_s
    s.y += s.vy * dt_s
    speed = math.hypot(s.vx, s.vy)
    if speed > 0.05:
        new_yaw = math.atan2(s.vy, s.vx)
        s.yaw_rate_rps = _wrap_pi(new_yaw - s.yaw_rad) / dt_s
        s.yaw_rad = new_yaw
    else:
        s.yaw_rate_rps = 0.0
    # vertical
    dz = aim_z - s.z
    vz_want = math.copysign(
        math.sqrt(2.0 * lim.max_vert_accel_mps2 * abs(dz)), dz) if dz != 0.0 else 0.0
    vz_want = max(-lim.max_descent_mps, min(lim.max_climb_mps, vz_want))
    dvz = lim.max_vert_accel_mps2 * dt_s
    s.vz = min(s.vz + dvz, vz_want) if vz_want >= s.vz else max(s.vz - dvz, vz_want)
    s.z += s.vz * dt_s
    if s.z < 0.0:  # the ground
        s.z = 0.0
        if s.vz < 0.0:
            s.vz = 0.0
