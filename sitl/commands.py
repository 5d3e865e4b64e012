"""Commands: COMMAND_LONG / COMMAND_INT (arm, mode, mission start, take-off, speed, reposition,
message requests and intervals) and SET_POSITION_TARGET_GLOBAL_INT, each answered with a
COMMAND_ACK the way ArduPilot answers it.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import (
    GLOBAL_FRAMES,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
)
from protean_mav.sim.follower import MissionFollower, Target, targets_from_items
from protean_mav.sim.kinematics import COPTER


class CommandsRoom:
    """Command handlers and the GUIDED targets they set (``mode_follower``).

    One part of ``SitlVehicle`` (sitl/vehicle.py assembles the rooms).
    """

    def _h_command_long(self, msg) -> None:
        if not self._for_me(msg):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(msg, msg.command, p, None)

    def _h_command_int(self, msg) -> None:
        if not self._for_me(msg):
            return
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        self._command(msg, msg.command, p, msg.frame)

    def _ack(self, msg, command: int, result: int) -> None:
        self.mav.command_ack_send(command, result, 0, 0, msg.get_srcSystem(),
                                  msg.get_srcComponent())

    def _command(self, msg, cmd: int, p, frame) -> None:
        self.counters["commands"] += 1
        A, D, U = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
        r = U
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                r = A
                if not self.armed:
                    self.armed = True
                    self._statustext(6, "Arming motors")
                    self._enter_mode(self.custom_mode)
            else:
                airborne = self.kind == COPTER and self.mover.state.z > 0.5
                if airborne and int(p[1]) != 21196:
                    r = D
                else:
                    r = A
                    self._disarm("commanded")
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            r = A if self._set_mode(int(p[1])) else D
        elif cmd == M.MAV_CMD_MISSION_START:
            if len(self.store.plans[0]) < 2:
                r = D
            else:
                first = int(p[0]) if p[0] >= 1 else 0
                if 1 <= first < len(self.store.plans[0]):
                    self._set_mission_current(first)
                self._set_mode(self.modes["AUTO"])
                r = A
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            if self.kind != COPTER:
                r = U
            elif not self.armed or self.mode_names.get(self.custom_mode) != "GUIDED":
                r = D
            else:
                alt = float(p[6]) if math.isfinite(p[6]) and p[6] > 0 else 10.0
                self._mode_target([Target(0, MAV_CMD_NAV_TAKEOFF, z=alt)])
                r = A
        elif cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            if p[1] > 0 and math.isfinite(p[1]):
                self._set_cruise(float(p[1]))
                r = A
            else:
                r = D
        elif cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = int(p[0]) if math.isfinite(p[0]) else -1
            r = A if self._set_mission_current(seq) else D
        elif cmd == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            r = A if self._set_mode(self.modes["RTL"]) else D
        elif cmd == M.MAV_CMD_NAV_LAND and self.kind == COPTER:
            r = A if self._set_mode(self.modes["LAND"]) else D
        elif cmd == M.MAV_CMD_DO_REPOSITION:
            r = self._reposition(p, frame)
        elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            r = A if self._send_requested(mid) else D
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            r = A
        elif cmd == M.MAV_CMD_GET_HOME_POSITION:
            self._send_message(M.MAVLINK_MSG_ID_HOME_POSITION)
            r = A
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            r = self._set_interval(int(p[0]) if math.isfinite(p[0]) else -1, p[1])
        if r == U:
            self.counters["unsupported_commands"] += 1
        self._ack(msg, cmd, r)

    def _set_cruise(self, speed_mps: float) -> None:
        if self.kind == COPTER:
            self.params.set("WPNAV_SPEED", min(5000.0, speed_mps * 100.0))
        else:
            self.params.set("WP_SPEED", min(50.0, speed_mps))
        for f in (self.follower, self.mode_follower):
            if f is not None:
                f.set_speed(speed_mps)

    def _reposition(self, p, frame) -> int:
        """MAV_CMD_DO_REPOSITION: fly to lat/lon(/alt) in GUIDED."""
        if not self.armed:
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
                           z=p[6] if math.isfinite(p[6]) else self.mover.state.z)
        self._goto_items([item])
        return M.MAV_RESULT_ACCEPTED

    def _goto_items(self, items) -> None:
        try:
            targets = targets_from_items(items, self.frame, self.home_alt)
        except Exception:  # noqa: BLE001 - off the map: refuse quietly
            return
        self._set_mode(self.modes["GUIDED"], quiet=True)
        self._mode_target(targets)

    def _mode_target(self, targets) -> None:
        self.mode_follower = MissionFollower(
            targets, self.mover, acceptance_radius_m=self.acceptance_radius_m,
            cruise_speed_mps=self.cruise_mps, navigator=self.cfg.navigator, start_seq=0,
            t_s=self.sim_t)

    def _h_set_position_target_global_int(self, msg) -> None:
        if not self._for_me(msg) or not self.armed:
            return
        if msg.type_mask & 0b111:  # position ignored: velocity/acceleration setpoints unsupported
            return
        item = MissionItem(0, msg.coordinate_frame, MAV_CMD_NAV_WAYPOINT, x=msg.lat_int,
                           y=msg.lon_int, z=msg.alt)
        if msg.coordinate_frame in GLOBAL_FRAMES:
            self._goto_items([item])
