"""Flight control: the physics step, flight modes (ArduPilot Rover/Copter custom modes),
arming, and the targets of GUIDED, RTL and LAND.

Owns ``sim_t``, ``steps``, ``armed`` and ``custom_mode`` of the VehicleState, and the body's
limits. In AUTO it steps the mission service's follower (the mission is the mission
service's: entering AUTO starts it once armed, leaving AUTO pauses it); in GUIDED, RTL and
LAND its own follower flies the target (a reposition, a take-off, home, the landing point);
otherwise, or disarmed, the body brakes where it is. One step is ``dt_s`` of simulated
time, the same step ``simulate_items`` takes offline.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import (
    GLOBAL_FRAMES,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
)
from protean_mav.sim.follower import MissionFollower
from protean_mav.sim.targets import Target, targets_from_items

from .mission import MissionService
from .outbox import SEVERITY_INFO, Send, say
from .params import (
    ParamTable,
    acceptance_radius_m,
    cruise_mps,
    rtl_mps,
    vehicle_limits,
)
from .state import VehicleSetup, VehicleState

#: Modes in which flight control's own follower flies (a target, home, the landing point).
GUIDED_MODES = ("GUIDED", "RTL", "LAND")
LANDED_Z_M = 0.05
AIRBORNE_Z_M = 0.5  # a copter above this refuses a disarm without the force code
FORCE_DISARM = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms in the air
#: Rover's ``AR_WPNav::set_speed_max`` refuses less (AR_WPNav.cpp, ``AR_WPNAV_SPEED_MIN``)
ROVER_SPEED_MIN_MPS = 0.05
#: Rover modes whose ``set_desired_speed`` reaches WPNav (``ModeAuto``, ``ModeGuided`` with a
#: target, ``ModeRTL``); ``Mode::set_desired_speed`` of the others refuses
ROVER_SPEED_MODES = ("AUTO", "GUIDED", "RTL")


class FlightControl:
    """Modes, arming and the physics step of one vehicle (see the module docstring)."""

    def __init__(self, state: VehicleState, setup: VehicleSetup, params: ParamTable,
                 mission: MissionService, *, send: Send, announce: Callable[[int], bool]):
        self.state = state
        self.setup = setup
        self.params = params
        self.mission = mission
        self._send = send
        self._announce = announce  # telemetry: send this message id now
        self.guided: MissionFollower | None = None  # GUIDED / RTL / LAND
        #: the cruise parameter the followers last took (a copter's WPNAV_SPEED applies in
        #: flight only when it changes: ``params_changed``)
        self._taken_cruise_mps = cruise_mps(params, setup.kind)
        #: a copter's commanded climb / descent rate (DO_CHANGE_SPEED speed type 2 / 3, m/s),
        #: over WPNAV_SPEED_UP / _DN until the next mode change (``change_speed``)
        self._vertical_mps: dict[str, float] = {}
        state.custom_mode = setup.initial_mode

    @property
    def mode(self) -> str:
        return self.setup.mode_name(self.state.custom_mode)

    @property
    def acceptance_radius_m(self) -> float:
        return acceptance_radius_m(self.params, self.setup.kind)

    @property
    def cruise_mps(self) -> float:
        return cruise_mps(self.params, self.setup.kind)

    @property
    def airborne(self) -> bool:
        return self.setup.is_copter and self.state.body.state.z > AIRBORNE_Z_M

    # -- the physics step ------------------------------------------------------------------
    def step(self) -> None:
        st, dt = self.state, self.setup.dt_s
        body = st.body
        name = self.mode
        flew_mission = flew_guided = False
        if not st.armed:
            body.brake(dt)
        elif name == "AUTO" and self.mission.flying:
            flew_mission = True
            if self.mission.fly(dt):
                self._mission_complete()
        elif name in GUIDED_MODES and self.guided is not None:
            flew_guided = True
            self.guided.step(dt)
            if self.guided.finished and self.setup.is_copter and name in ("RTL", "LAND"):
                if body.state.z <= LANDED_Z_M:
                    self.disarm("landed")
        else:
            body.brake(dt)
        # a follower not flown this step keeps simulated time (event times, holds)
        if not flew_mission:
            self.mission.idle(dt)
        if not flew_guided and self.guided is not None:
            self.guided.t_s += dt
        st.steps += 1
        st.sim_t = st.steps * dt

    def _mission_complete(self) -> None:
        """What the vehicle does at the end of its mission: a rover holds, a landed copter
        disarms."""
        if not self.setup.is_copter:
            self.set_mode(self.setup.modes["HOLD"], quiet=True)
        elif self.state.body.state.z <= LANDED_Z_M and self.state.armed:
            self.disarm("landed")

    # -- modes and arming --------------------------------------------------------------------
    def set_mode(self, custom_mode: int, quiet: bool = False) -> bool:
        if custom_mode not in self.setup.mode_names:
            return False
        changed = custom_mode != self.state.custom_mode
        self.state.custom_mode = custom_mode
        if changed and self._vertical_mps:
            self._vertical_mps.clear()
            self.state.body.limits = vehicle_limits(self.params, self.setup.kind)
        if changed and self.mode == "AUTO":
            # copter: ModeAuto::init -> wp_and_spline_init(); rover: ModeAuto::_enter ->
            # g2.wp_nav.init() (no speed: WP_SPEED, the parameter read now)
            self.mission.auto_entered_again()
        if changed and not self.setup.is_copter:
            self.guided = None  # ModeGuided / ModeRTL::_enter: wp_nav.init() (WP_SPEED)
        self._enter_mode()
        if changed and not quiet:
            say(self._send, SEVERITY_INFO, f"Mode {self.setup.mode_names[custom_mode]}")
        if changed:
            self._announce(M.MAVLINK_MSG_ID_HEARTBEAT)
        return True

    def _enter_mode(self) -> None:
        name = self.mode
        if name == "AUTO":
            self.mission.enter_auto()
            return
        self.mission.leave_auto()
        if name == "RTL":
            self._fly_to([Target(0, MAV_CMD_NAV_RETURN_TO_LAUNCH)])
        elif name == "LAND":
            self._fly_to([Target(0, MAV_CMD_NAV_LAND)])
        elif name != "GUIDED":  # GUIDED waits for a target (reposition, take-off, goto)
            self.guided = None

    def arm(self) -> None:
        if not self.state.armed:
            self.state.armed = True
            say(self._send, SEVERITY_INFO, "Arming motors")
            self._enter_mode()  # AUTO starts its mission now

    def disarm(self, why: str) -> None:
        if self.state.armed:
            self.state.armed = False
            say(self._send, SEVERITY_INFO, f"Disarming motors ({why})")
            self._announce(M.MAVLINK_MSG_ID_HEARTBEAT)

    def h_set_mode(self, msg) -> None:
        """SET_MODE (the legacy message; DO_SET_MODE is a command)."""
        if msg.target_system == self.setup.config.sysid:
            self.set_mode(int(msg.custom_mode))

    # -- targets ---------------------------------------------------------------------------
    def takeoff(self, alt_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF: a copter in GUIDED climbs to ``alt_m`` (10 m if not given)."""
        if not self.setup.is_copter:
            return M.MAV_RESULT_UNSUPPORTED
        if not self.state.armed or self.mode != "GUIDED":
            return M.MAV_RESULT_DENIED
        alt = float(alt_m) if math.isfinite(alt_m) and alt_m > 0 else 10.0
        self._fly_to([Target(0, MAV_CMD_NAV_TAKEOFF, z=alt)])
        return M.MAV_RESULT_ACCEPTED

    def reposition(self, p: Sequence[float], frame: int | None) -> int:
        """MAV_CMD_DO_REPOSITION: fly to lat/lon(/alt) in GUIDED."""
        if not self.state.armed:
            return M.MAV_RESULT_DENIED
        if frame is None:  # COMMAND_LONG: degrees as floats
            lat, lon = p[4], p[5]
        else:
            lat, lon = p[4] / 1e7, p[5] / 1e7
        if not (math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180):
            return M.MAV_RESULT_DENIED
        item = MissionItem(0, frame if frame is not None else MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           MAV_CMD_NAV_WAYPOINT,
                           x=deg_to_e7(lat), y=deg_to_e7(lon),
                           z=p[6] if math.isfinite(p[6]) else self.state.body.state.z)
        self._goto([item])
        return M.MAV_RESULT_ACCEPTED

    def guided_item(self, item: MissionItem) -> bool:
        """ArduPilot's "guided mode goto": a MISSION_ITEM(_INT) with current=2, armed only."""
        ok = self.state.armed and item.frame in GLOBAL_FRAMES
        if ok:
            self._goto([item])
        return ok

    def h_set_position_target_global_int(self, msg) -> None:
        if not self.state.armed:
            return
        if msg.type_mask & 0b111:  # position ignored: velocity/acceleration setpoints unsupported
            return
        item = MissionItem(0, msg.coordinate_frame, MAV_CMD_NAV_WAYPOINT, x=msg.lat_int,
                           y=msg.lon_int, z=msg.alt)
        if msg.coordinate_frame in GLOBAL_FRAMES:
            self._goto([item])

    def _goto(self, items: list[MissionItem]) -> None:
        try:
            targets = targets_from_items(items, self.setup.frame, self.setup.home_alt)
        except Exception:  # noqa: BLE001 - off the map: refuse quietly
            return
        self.set_mode(self.setup.modes["GUIDED"], quiet=True)
        self._fly_to(targets)

    def _guided_cruise_mps(self) -> float:
        """RTL flies RTL_SPEED (0: WPNAV_SPEED), GUIDED and LAND WPNAV_SPEED."""
        p, kind = self.params, self.setup.kind
        return rtl_mps(p, kind) if self.mode == "RTL" else cruise_mps(p, kind)

    def _fly_to(self, targets: Sequence[Target]) -> None:
        """Fly ``targets`` in GUIDED / RTL / LAND. A rover's new target in the mode it is in
        keeps the speed WPNav has (``ModeGuided::set_desired_location`` does not call
        ``wp_nav.init()``; only entering the mode does: ``set_mode`` drops the follower)."""
        p, kind = self.params, self.setup.kind
        speed = self._guided_cruise_mps()
        if not self.setup.is_copter and self.guided is not None:
            speed = self.guided.cruise_mps
        self.guided = MissionFollower(
            targets, self.state.body, acceptance_radius_m=acceptance_radius_m(p, kind),
            cruise_speed_mps=speed, navigator=self.setup.config.navigator,
            start_seq=0, t_s=self.state.sim_t)

    # -- speed and parameters ----------------------------------------------------------------
    def change_speed(self, speed_type: float, speed_mps: float) -> int:
        """MAV_CMD_DO_CHANGE_SPEED as a command (COMMAND_LONG or COMMAND_INT): param1 the
        speed type, param2 the speed (m/s); the MAV_RESULT. Neither vehicle writes its cruise
        parameter: the speed lasts until WPNav is set up again (docs/sitl.md, "Speeds
        commanded").

        Rover (``GCS_MAVLINK_Rover::handle_command_int_packet``): a climb or descent speed
        (2, 3) and SPEED_TYPE_ENUM_END are DENIED, airspeed is taken as ground speed; then
        ``control_mode->set_desired_speed(param2)``, FAILED when it refuses: in AUTO, RTL
        and GUIDED with a target it is ``AR_WPNav::set_speed_max`` (refuses below 0.05 m/s;
        sets ``_base_speed_max``, never ``WP_SPEED``); HOLD, MANUAL and GUIDED without a
        target refuse. Copter (master's ``handle_MAV_CMD_DO_CHANGE_SPEED``): param2 not
        positive or SPEED_TYPE_ENUM_END DENIED; 0 and 1 the horizontal speed
        (``set_speed_NE_ms``; pre-4.5 ``wp_nav->set_speed_xy``), 2 the climb rate
        (``set_speed_up``), 3 the descent rate (``set_speed_down``), over WPNAV_SPEED_UP /
        _DN until the next mode change sets the controllers up from the parameters; any
        other type FAILED."""
        kind = int(speed_type) if math.isfinite(speed_type) else M.SPEED_TYPE_ENUM_END
        if self.setup.is_copter:
            return self._copter_change_speed(kind, speed_mps)
        if kind in (M.SPEED_TYPE_CLIMB_SPEED, M.SPEED_TYPE_DESCENT_SPEED,
                    M.SPEED_TYPE_ENUM_END):
            return M.MAV_RESULT_DENIED
        name = self.mode
        if not (math.isfinite(speed_mps) and speed_mps >= ROVER_SPEED_MIN_MPS) \
                or name not in ROVER_SPEED_MODES:
            return M.MAV_RESULT_FAILED
        if name == "AUTO":
            self.mission.set_speed(float(speed_mps))
        elif self.guided is None:  # GUIDED waiting for a target: ModeGuided's Stop submode
            return M.MAV_RESULT_FAILED
        else:
            self.guided.set_speed(float(speed_mps))
        return M.MAV_RESULT_ACCEPTED

    def _copter_change_speed(self, kind: int, speed_mps: float) -> int:
        if not (math.isfinite(speed_mps) and speed_mps > 0) or kind == M.SPEED_TYPE_ENUM_END:
            return M.MAV_RESULT_DENIED
        if kind in (M.SPEED_TYPE_AIRSPEED, M.SPEED_TYPE_GROUNDSPEED):
            self.mission.set_speed(float(speed_mps))
            if self.guided is not None:
                self.guided.set_speed(float(speed_mps))
            return M.MAV_RESULT_ACCEPTED
        if kind not in (M.SPEED_TYPE_CLIMB_SPEED, M.SPEED_TYPE_DESCENT_SPEED):
            return M.MAV_RESULT_FAILED
        self._vertical_mps["climb" if kind == M.SPEED_TYPE_CLIMB_SPEED else "descent"] = \
            float(speed_mps)
        self.state.body.limits = self._limits()
        return M.MAV_RESULT_ACCEPTED

    def _limits(self):
        """The body's limits: the parameters', with a commanded climb / descent rate."""
        lim = vehicle_limits(self.params, self.setup.kind)
        v = self._vertical_mps
        if not v:
            return lim
        return replace(lim, max_climb_mps=v.get("climb", lim.max_climb_mps),
                       max_descent_mps=v.get("descent", lim.max_descent_mps))

    def params_changed(self) -> None:
        """A parameter was set: limits and acceptance radius at once. A rover's speed does
        not change: ``AR_WPNav`` reads ``WP_SPEED`` only in ``init()`` (entering AUTO,
        GUIDED or RTL), and ``update_speed_max`` follows ``_base_speed_max``, not the
        parameter, so a new WP_SPEED is flown from the next mode change into AUTO / GUIDED.
        A copter's followers take WPNAV_SPEED only when it changed, and then only where
        WPNav runs on its default (``AC_WPNav::update_wpnav`` compares it with the value it
        last took, under ``_check_wp_speed_change``): a PARAM_SET of any other parameter
        leaves a commanded speed alone, and RTL flying its own RTL_SPEED keeps it."""
        p, kind = self.params, self.setup.kind
        self.state.body.limits = self._limits()
        radius, cruise = acceptance_radius_m(p, kind), cruise_mps(p, kind)
        changed = cruise != self._taken_cruise_mps
        self._taken_cruise_mps = cruise
        copter = self.setup.is_copter
        self.mission.retune(radius, cruise if changed and copter else None)
        g = self.guided
        if g is None:
            return
        g.acceptance_radius_m = radius
        if copter and changed and not (self.mode == "RTL" and p["RTL_SPEED"] > 0):
            g.wpnav_speed_changed(cruise)
