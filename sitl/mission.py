"""The mission service: the plans the vehicle stores, the protocol that fills them, and the
mission flown in AUTO.

Storage and protocol are the shared sans-IO ``mission_protocol.server.MissionServer``
(uploads item by item, re-requests, ACK codes, downloads, clearing, the lost-final-ACK
repeats); what is this vehicle's is here:

* which items it flies (``check_item``: ArduPilot's frames and commands per plan type),
* the re-request timer's floor: 0.1 s plus the configured link latency both ways and a
  request's air time at the configured baud, so the vehicle does not ask again for an
  item that is still on its way (a ground station charges every re-send against its
  budget: MAVSDK sends one item at most 5 times),
* the mission in AUTO (``MissionFollower``, the code ``simulate_items`` runs offline): it
  starts only once armed (ArduPilot flies nothing, not even a DO item, before), from item 1
  (item 0 is home) or the current item, pauses when AUTO is left, and reports each item
  reached (MISSION_ITEM_REACHED) and the current one (MISSION_CURRENT),
* what a new mission does (``_plan_changed``): the flown mission is dropped, the current
  item goes back to 0, AUTO restarts from item 1 at the speed flown (``_carry_speed``;
  ArduPilot goes on at the current index instead: docs/sitl.md, "Speeds commanded").

Owns ``mission_current`` and ``mission_state`` of the VehicleState, the follower and the
items reached. Reads the flight's ``armed`` and ``custom_mode``; it never changes them:
``fly`` says when the mission completed and flight control decides what the vehicle does.

The endless patrol (issue 17). A whole upload, a clear or an FTP write reaches the flown
mission through ``_plan_changed`` (a restart). A partial write (MISSION_WRITE_PARTIAL_LIST,
ArduPilot's ``MissionItemProtocol::handle_mission_write_partial_list``: items
``start..end`` replaced in place, one past the end appended, the shared server) does not:
each item stored reaches ``_item_written``, which hands the follower the new targets
(``MissionFollower.replace_targets``: ArduPilot's ``AP_Mission::replace_cmd`` - the item
flown and the next navigation item already loaded stay as loaded). DO_JUMP and its repeat
counts are ``protean_mav.sim.follower``'s, so the SITL and ``simulate_items`` fly the same
code.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mavlink.mission_protocol.constants import (
    MAV_MISSION_ACCEPTED,
    MAV_MISSION_INVALID,
    MAV_MISSION_INVALID_PARAM1,
    MAV_MISSION_UNSUPPORTED,
    MAV_MISSION_UNSUPPORTED_FRAME,
)
from protean_mav.mavlink.mission_protocol.server import MissionServer, PlanStore
from protean_mav.mavlink.mission_protocol.timer import RoundTripTimer
from protean_mav.mission.items import MissionItem
from protean_mav.mission.mavlink_enums import (
    FENCE_COMMANDS,
    GLOBAL_FRAMES,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_RALLY_POINT,
    MAV_FRAME_MISSION,
    MAV_MISSION_TYPE_FENCE,
    MAV_MISSION_TYPE_MISSION,
    xy_is_latlon,
)
from protean_mav.sim.follower import MissionFollower, ReachedEvent
from protean_mav.sim.late_rule import LateWaypointRule
from protean_mav.sim.targets import targets_from_items, without_item_radius

from .outbox import SEVERITY_INFO, SEVERITY_WARNING, ForMe, Send, say
from .params import ParamTable, acceptance_radius_m, cruise_mps
from .state import MissionState, VehicleSetup, VehicleState

UPLOAD_RETRY_MIN_S = 0.1
UPLOAD_RETRY_MAX_S = 0.4

#: Frames the vehicle flies: the global ones (TERRAIN: flat ground here, so like relative
#: altitude) and MISSION (no position).
MISSION_FRAMES = GLOBAL_FRAMES | {MAV_FRAME_MISSION}

#: Fence items whose param1 is their polygon's vertex count.
POLYGON_VERTEX_COMMANDS = (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                           MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)


def check_item(item: MissionItem, mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED or the error code for an item of a plan of ``mission_type``."""
    if mission_type == MAV_MISSION_TYPE_MISSION:
        if item.frame not in MISSION_FRAMES:
            return MAV_MISSION_UNSUPPORTED_FRAME
        if item.command in FENCE_COMMANDS or item.command == MAV_CMD_NAV_RALLY_POINT:
            return MAV_MISSION_UNSUPPORTED
    else:
        if item.frame not in GLOBAL_FRAMES:
            return MAV_MISSION_UNSUPPORTED_FRAME
        if mission_type == MAV_MISSION_TYPE_FENCE:
            if item.command not in FENCE_COMMANDS:
                return MAV_MISSION_UNSUPPORTED
            # a vertex count or radius that is not a finite number: refused before the
            # command is looked at (MissionItemProtocol_Fence.cpp, the same function)
            if not math.isfinite(item.param1):
                return MAV_MISSION_INVALID_PARAM1
            # ArduPilot keeps a polygon's vertex count in a uint8 and refuses param1 outside
            # 0..255 (MissionItemProtocol_Fence.cpp, convert_MISSION_ITEM_INT_to_AC_Poly-
            # FenceItem); the whole fence upload then fails, the old fence stays
            if item.command in POLYGON_VERTEX_COMMANDS and not 0 <= item.param1 <= 255:
                return MAV_MISSION_INVALID_PARAM1
        elif item.command != MAV_CMD_NAV_RALLY_POINT:
            return MAV_MISSION_UNSUPPORTED
    if xy_is_latlon(item.frame, item.command) and not (
            abs(item.x) <= 900_000_000 and abs(item.y) <= 1_800_000_000):
        return MAV_MISSION_INVALID
    return MAV_MISSION_ACCEPTED


def retry_timer(latency_ms: float, baud: int) -> RoundTripTimer:
    """The vehicle's re-request timer: 3x the measured round trip (one sample; RFC 6298
    after), between the floor above and max(0.4 s, floor), never backing off."""
    floor = UPLOAD_RETRY_MIN_S + 2.0 * latency_ms / 1000.0 + (300.0 / baud * 10 if baud else 0.0)
    return RoundTripTimer(floor_s=floor, ceiling_s=max(UPLOAD_RETRY_MAX_S, floor),
                          initial_s=floor, backoff_after=None)


class MissionService:
    """The vehicle's plans (mission, fence, rally), their protocol, and the AUTO mission."""

    def __init__(self, state: VehicleState, setup: VehicleSetup, params: ParamTable, *,
                 send: Send, for_me: ForMe,
                 on_reached: Callable[[ReachedEvent], None] | None = None):
        self.state = state
        self.setup = setup
        self.params = params
        self._send = send
        self._for_me = for_me
        self.on_reached = on_reached
        c = setup.config
        self.server = MissionServer(
            (c.sysid, c.compid), capacity=c.capacity, timer=retry_timer(c.latency_ms, c.baud),
            check_item=check_item, on_replaced=self._plan_changed,
            on_written=self._item_written, on_guided_item=self._guided_item)
        #: ArduPilot's "guided goto" (a MISSION_ITEM with current=2) is flight control's:
        #: the vehicle wires its handler here; True when the vehicle flies to the item.
        self.guided_goto: Callable[[MissionItem], bool] | None = None
        self.follower: MissionFollower | None = None  # the mission flown in AUTO
        self._late: LateWaypointRule | None = None  # --world: Sec. 4's time rule
        self._speed_held = False
        self._unknown_world = True
        #: a rover's DO_CHANGE_SPEED command in AUTO before its mission runs (disarmed):
        #: ``AR_WPNav::set_speed_max`` holds it until ``wp_nav.init()`` (AUTO entered again)
        self._rover_speed_mps: float | None = None
        self.reached: list[ReachedEvent] = []

    # -- storage and protocol -------------------------------------------------------------
    @property
    def store(self) -> PlanStore:
        return self.server.store

    @property
    def plans(self) -> Mapping[int, list[MissionItem]]:
        """mission type -> the items stored (read them; change them with ``replace_plan``)."""
        return self.server.store.plans

    @property
    def mission(self) -> list[MissionItem]:
        return self.server.store.plans[MAV_MISSION_TYPE_MISSION]

    def handlers(self) -> dict[str, Callable[[Any], None]]:
        return {"MISSION_SET_CURRENT": self._h_mission_set_current}

    def feed(self, msg, now: float) -> None:
        """Every message passes here (a ground station moving on stops the ACK repeats)."""
        for m in self.server.feed(msg, now):
            self._send(m)

    def poll(self, now: float) -> None:
        for m in self.server.poll(now):
            self._send(m)

    def next_due(self) -> float | None:
        return self.server.next_due()

    def replace_plan(self, mission_type: int, items: list[MissionItem]) -> None:
        """Store ``items`` as the plan of ``mission_type``, as a completed upload does."""
        self.server.replace(mission_type, items)

    def _plan_changed(self, mission_type: int, items: list[MissionItem]) -> None:
        """A plan was stored: a new mission drops the flown one (see the module's note on
        partial writes)."""
        if mission_type != MAV_MISSION_TYPE_MISSION:
            return
        st = self.state
        flown, self.follower = self.follower, None
        st.mission_current = 0
        st.mission_state = MissionState.NOT_STARTED if len(items) > 1 else MissionState.NO_MISSION
        if self.setup.mode_name(st.custom_mode) == "AUTO":
            self.enter_auto()
            if flown is not None and self.follower is not None:
                _carry_speed(flown, self.follower)
        self.send_current()

    def _item_written(self, mission_type: int, items: list[MissionItem], seq: int) -> None:
        """One item of a partial write stored (slot ``seq`` replaced, or appended): the
        flown mission goes on with it, the item flown and the next navigation item the
        follower loaded kept as they were (ArduPilot's ``replace_cmd``); not a restart."""
        if mission_type != MAV_MISSION_TYPE_MISSION:
            return
        st = self.state
        if self.follower is not None:
            self.follower.replace_targets(self._targets())
        elif st.mission_state == MissionState.NO_MISSION and len(items) > 1:
            st.mission_state = MissionState.NOT_STARTED

    def _targets(self):
        # ArduPilot Rover/Copter ignore NAV_WAYPOINT's param2: WP_RADIUS / WPNAV_RADIUS rules
        return without_item_radius(targets_from_items(self.mission, self.setup.frame,
                                                      self.setup.home_alt))

    def _guided_item(self, item: MissionItem) -> bool:
        return self.guided_goto is not None and self.guided_goto(item)

    # -- the mission in AUTO ---------------------------------------------------------------
    def enter_auto(self) -> None:
        """AUTO was entered (or the vehicle armed in AUTO, or a mission arrived in AUTO)."""
        st = self.state
        f = self.follower
        if st.armed and (f is None or f.finished) and len(self.mission) >= 2:
            start = st.mission_current if st.mission_current >= 1 else 1
            if st.mission_state == MissionState.COMPLETE:
                start = 1
            self._start(start)
        if self.follower is not None and st.armed and st.mission_state not in (
                MissionState.COMPLETE, MissionState.ACTIVE):
            st.mission_state = MissionState.ACTIVE
            # say at once that it runs: this is the moment the mission starts (the ground
            # station records it from the stamps around this message)
            self.send_current()

    def leave_auto(self) -> None:
        if self.state.mission_state == MissionState.ACTIVE:
            self.state.mission_state = MissionState.PAUSED

    @property
    def flying(self) -> bool:
        """A mission to fly exists (AUTO steps it; otherwise the vehicle brakes)."""
        return self.follower is not None

    def fly(self, dt_s: float) -> bool:
        """One physics step of the mission in AUTO; True when it completed in this step."""
        f = self.follower
        assert f is not None  # flight control flies the mission only when there is one
        st = self.state
        nav = self.setup.config.navigator
        self._keep_stoppable(f, nav, dt_s)
        f.step(dt_s)
        if not f.finished and getattr(nav, "unreachable", False):
            say(self._send, SEVERITY_WARNING, f"Item {f.current_seq} unreachable (obstacle): skipped")
            f.skip_current()
        elif self._late is not None and self._late.late(f, dt_s):
            # STATUSTEXT holds 50 characters
            say(self._send, SEVERITY_WARNING,
                f"Item {f.current_seq} late {self._late.factor:g}x (obstacle): skipped")
            f.skip_current()
        if f.current_seq >= 0 and f.current_seq != st.mission_current:
            self.set_current(f.current_seq, announce=True)
        if f.finished and st.mission_state == MissionState.ACTIVE:
            st.mission_state = MissionState.COMPLETE
            say(self._send, SEVERITY_INFO, f"Mission complete: {len(self.mission) - 1} items")
            self.send_current()
            return True
        return False

    def _keep_stoppable(self, f: MissionFollower, nav, dt_s: float) -> None:
        """With an obstacle-avoiding navigator (--world), no faster than the vehicle can stop
        within its sensor's range (TangentBug's ``safe_speed_mps``) while the world holds an
        obstacle the plan does not know: faster, it drives into one before it can brake, as ArduPilot's proximity avoidance limits the
        speed by the distance it can stop in (libraries/AC_Avoidance/AC_Avoid.cpp,
        ``get_max_speed``). Said once per mission."""
        safe = getattr(nav, "safe_speed_mps", None)
        if safe is None or not self._unknown_world:
            return
        v = safe(dt_s)
        if f.cruise_mps > v:
            f.cruise_mps = v
            if not self._speed_held:
                self._speed_held = True
                say(self._send, SEVERITY_WARNING,
                    f"Speed held at {v:.2f} m/s to stop in sensor range")

    def idle(self, dt_s: float) -> None:
        """A step not flown in AUTO: a paused mission keeps simulated time (event times,
        holds)."""
        if self.follower is not None:
            self.follower.t_s += dt_s

    def _start(self, start_seq: int) -> None:
        p, kind = self.params, self.setup.kind
        self.follower = MissionFollower(
            self._targets(), self.state.body, acceptance_radius_m=acceptance_radius_m(p, kind),
            cruise_speed_mps=cruise_mps(p, kind), navigator=self.setup.config.navigator,
            on_reached=self._on_follower_reached, start_seq=start_seq, t_s=self.state.sim_t,
            takeoff_drops_speed=self.setup.config.takeoff_drops_speed)
        nav = self.setup.config.navigator
        world = getattr(getattr(nav, "sensor", None), "world", None)
        # both --world rules are for obstacles the plan does not know: among known ones only
        # (kept off by the planner) the vehicle flies its mission as planned
        self._unknown_world = world is None or bool(world.unknown)
        ref = self.setup.config.reference_xy
        self._late = None if ref is None or not self._unknown_world else LateWaypointRule(
            ref, max_accel_mps2=self.state.body.limits.max_accel_mps2)
        self._speed_held = False
        if self._rover_speed_mps is not None and not self.setup.is_copter:
            self.follower.set_speed(self._rover_speed_mps)
        self.state.mission_state = MissionState.NOT_STARTED  # until armed in AUTO
        if not self.follower.finished:
            self.set_current(self.follower.current_seq, announce=True)

    def set_current(self, seq: int, announce: bool = True) -> bool:
        """Make item ``seq`` current (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT, a
        MISSION_START's first item); False when there is no such item."""
        st = self.state
        if not 0 <= seq < len(self.mission):
            return False
        if seq != st.mission_current:
            st.mission_current = seq
            f = self.follower
            if f is not None and f.current_seq != seq and seq >= 1:
                f.set_current(seq)
                if st.mission_state == MissionState.COMPLETE:
                    st.mission_state = MissionState.ACTIVE if st.armed else MissionState.NOT_STARTED
        if announce:
            self.send_current()
        return True

    def retune(self, acceptance_radius: float, cruise: float | None) -> None:
        """The parameters changed: the flown mission takes the new radius at once, and a
        copter's changed WPNAV_SPEED ``cruise`` (m/s) when flight control hands it over
        (``wpnav_speed_changed``; None: not). A rover's is never handed over: Rover reads
        WP_SPEED only when WPNav is set up (``auto_entered_again``)."""
        f = self.follower
        if f is None:
            return
        f.acceptance_radius_m = acceptance_radius
        if cruise is not None:
            f.wpnav_speed_changed(cruise)

    def auto_entered_again(self) -> None:
        """AUTO entered from another mode. A copter: ``ModeAuto::init`` sets WPNav up at
        WPNAV_SPEED (and 4.5 clears its speed override); a rover: ``ModeAuto::_enter`` calls
        ``g2.wp_nav.init()``, whose ``_base_speed_max`` is WP_SPEED as it is now. Either way
        the mission goes on at the cruise parameter until its next speed item (docs/sitl.md).
        """
        self._rover_speed_mps = None
        f = self.follower
        if f is None:
            return
        if not self.setup.is_copter:
            f.default_cruise_mps = cruise_mps(self.params, self.setup.kind)
        f.restart_wpnav()

    def set_speed(self, speed_mps: float) -> None:
        """MAV_CMD_DO_CHANGE_SPEED's horizontal speed, in AUTO (flight control checks it)."""
        if self.follower is not None:
            self.follower.set_speed(speed_mps)
        elif not self.setup.is_copter:
            self._rover_speed_mps = speed_mps

    def _on_follower_reached(self, ev: ReachedEvent) -> None:
        self.reached.append(ev)
        if ev.how != "skipped":  # an item given up (unreachable) was not reached
            self._send(M.MAVLink_mission_item_reached_message(ev.seq))
        if self.on_reached is not None:
            self.on_reached(ev)

    def send_current(self) -> None:
        """MISSION_CURRENT (also the telemetry stream's)."""
        st = self.state
        n = len(self.mission)
        total = max(0, n - 1)  # ArduPilot: home (item 0) is not counted
        state = st.mission_state if n > 1 else MissionState.NO_MISSION
        mode = 1 if self.setup.mode_name(st.custom_mode) == "AUTO" else 2
        self._send(M.MAVLink_mission_current_message(st.mission_current, total, state, mode))

    def _h_mission_set_current(self, msg) -> None:
        if not self._for_me(msg):
            return
        if not self.set_current(int(msg.seq)):
            say(self._send, SEVERITY_WARNING, f"Mission item {msg.seq} does not exist")
            self.send_current()


def _carry_speed(flown: MissionFollower, new: MissionFollower) -> None:
    """A whole upload in AUTO: the new mission's follower flies on at the speed the old one
    had. Neither autopilot sets WPNav up again for it (Rover's ``ModeAuto::update`` and
    Copter's ``ModeAuto::run``: a mission change restarts the current navigation command,
    ``AP_Mission::restart_current_nav_cmd``, and neither calls ``wp_nav.init()`` /
    ``wp_and_spline_init`` there)."""
    new.cruise_mps = min(flown.cruise_mps, new._top_speed_mps())
    new.default_cruise_mps = flown.default_cruise_mps
    new.speed_commanded = flown.speed_commanded
    new.speed_follows_param = flown.speed_follows_param
