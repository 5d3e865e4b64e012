"""Flight modes (ArduPilot Rover/Copter custom modes), arming, and the current mission item.

Entering AUTO starts the mission follower once armed (ArduPilot flies nothing, not even a
DO item, before); leaving it pauses the mission; RTL and LAND fly their own targets.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mission.mavlink_enums import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_MISSION_TYPE_MISSION,
)
from protean_mav.sim.follower import (
    MissionFollower,
    Target,
    targets_from_items,
    without_item_radius,
)


class ModesRoom:
    """Owns ``custom_mode``, ``armed``, ``follower`` (AUTO), ``mission_current``/``_state``.

    One part of ``SitlVehicle`` (sitl/vehicle.py assembles the rooms).
    """

    def _h_set_mode(self, msg) -> None:
        if msg.target_system == self.cfg.sysid:
            self._set_mode(int(msg.custom_mode))

    def _set_mode(self, custom_mode: int, quiet: bool = False) -> bool:
        if custom_mode not in self.mode_names:
            return False
        changed = custom_mode != self.custom_mode
        self.custom_mode = custom_mode
        self._enter_mode(custom_mode)
        if changed and not quiet:
            self._statustext(6, f"Mode {self.mode_names[custom_mode]}")
        if changed:
            self._send_message(M.MAVLINK_MSG_ID_HEARTBEAT)
        return True

    def _enter_mode(self, custom_mode: int) -> None:
        name = self.mode_names[custom_mode]
        if name == "AUTO":
            plan = self.store.plans[MAV_MISSION_TYPE_MISSION]
            # the mission starts only once armed (nothing, not even a DO item, runs before)
            if self.armed and (self.follower is None or self.follower.finished):
                if len(plan) >= 2:
                    start = self.mission_current if self.mission_current >= 1 else 1
                    if self.mission_state == 5:
                        start = 1
                    self._start_follower(start)
            if self.follower is not None and self.armed and self.mission_state != 5:
                if self.mission_state != 3:
                    self.mission_state = 3
                    # say at once that it runs: this is the moment the mission starts (the
                    # ground station records it from the stamps around this message)
                    self._send_mission_current()
        else:
            if self.mission_state == 3:
                self.mission_state = 4  # paused
            if name == "RTL":
                self._mode_target([Target(0, MAV_CMD_NAV_RETURN_TO_LAUNCH)])
            elif name == "LAND":
                self._mode_target([Target(0, MAV_CMD_NAV_LAND)])
            elif name == "GUIDED":
                pass  # waits for a target (reposition, takeoff, guided mission item)
            else:
                self.mode_follower = None

    def _start_follower(self, start_seq: int) -> None:
        plan = self.store.plans[MAV_MISSION_TYPE_MISSION]
        # ArduPilot Rover/Copter ignore NAV_WAYPOINT's param2: WP_RADIUS / WPNAV_RADIUS rules
        targets = without_item_radius(targets_from_items(plan, self.frame, self.home_alt))
        self.follower = MissionFollower(
            targets, self.mover, acceptance_radius_m=self.acceptance_radius_m,
            cruise_speed_mps=self.cruise_mps, navigator=self.cfg.navigator,
            on_reached=self._on_follower_reached, start_seq=start_seq, t_s=self.sim_t)
        self.mission_state = 2  # not started (until armed in AUTO)
        if not self.follower.finished:
            self._set_mission_current(self.follower.current_seq, announce=True)

    def _disarm(self, why: str) -> None:
        if self.armed:
            self.armed = False
            self._statustext(6, f"Disarming motors ({why})")
            self._send_message(M.MAVLINK_MSG_ID_HEARTBEAT)

    def _set_mission_current(self, seq: int, announce: bool = True) -> bool:
        plan = self.store.plans[MAV_MISSION_TYPE_MISSION]
        if not 0 <= seq < len(plan):
            return False
        if seq != self.mission_current:
            self.mission_current = seq
            if self.follower is not None and self.follower.current_seq != seq and seq >= 1:
                self.follower.set_current(seq)
                if self.mission_state == 5:
                    self.mission_state = 3 if self.armed else 2
        if announce:
            self._send_mission_current()
        return True

    def _h_mission_set_current(self, msg) -> None:
        if not self._for_me(msg):
            return
        if not self._set_mission_current(int(msg.seq)):
            self._statustext(4, f"Mission item {msg.seq} does not exist")
            self._send_mission_current()
