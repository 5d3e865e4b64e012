"""Telemetry: the streams a ground station expects (heartbeat, position, attitude, status),
each at its own interval of simulated time, and the messages sent on request.

Also writes the ``--track`` row of each telemetry sample (``TrackWriter``).
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mavlink.mission_protocol import codec
from protean_mav.mission.items import deg_to_e7
from protean_mav.mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from protean_mav.sim.kinematics import COPTER

#: Capabilities actually implemented (AUTOPILOT_VERSION). MAVLink FTP (the three virtual
#: mission files, sitl/ftp.py) is added unless --no-ftp; without it FTP requests are
#: answered with a NAK so ground stations fall back to the mission protocol.
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)

FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 0xFF  # 0.1.0 official
MIN_WALL_INTERVAL_S = 1.0 / 50.0  # a stream never goes faster than 50 Hz of wall time
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)


class TelemetryRoom:
    """Owns ``streams`` (message id -> [interval_s, next due]) and the track sampling.

    One part of ``SitlVehicle`` (sitl/vehicle.py assembles the rooms).
    """

    def _init_streams(self) -> None:
        tel = 1.0 / self.cfg.telemetry_hz
        # Slower than real time, the heartbeat still goes at 1 Hz of wall time, or ground
        # stations (which time links out on the wall clock) would call the vehicle lost.
        hb = min(1.0, self.cfg.speedup) if self.cfg.speedup > 0 else 1.0
        # message id -> [interval_s (sim time; 0 = off), next due sim time]
        self.streams = {
            M.MAVLINK_MSG_ID_HEARTBEAT: [hb, 0.0],
            M.MAVLINK_MSG_ID_SYS_STATUS: [1.0, 0.0],
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: [1.0, 0.0],
            M.MAVLINK_MSG_ID_MISSION_CURRENT: [1.0, 0.0],
            M.MAVLINK_MSG_ID_HOME_POSITION: [5.0, 0.0],
            M.MAVLINK_MSG_ID_SYSTEM_TIME: [1.0, 0.0],
            M.MAVLINK_MSG_ID_GPS_RAW_INT: [tel, 0.0],
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: [tel, 0.0],
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: [tel, 0.0],
            M.MAVLINK_MSG_ID_ATTITUDE: [tel, 0.0],
            M.MAVLINK_MSG_ID_VFR_HUD: [tel, 0.0],
        }
        self._default_intervals = {k: v[0] for k, v in self.streams.items()}
        self._track_interval = tel
        self._track_next = 0.0

    def _telemetry(self) -> None:
        t = self.sim_t + 1e-9
        self._pos_cache = None
        cap = MIN_WALL_INTERVAL_S * self.cfg.speedup
        for msg_id, st in self.streams.items():
            interval = st[0]
            if interval <= 0 or t < st[1]:
                continue
            st[1] = max(st[1] + max(interval, cap), t - self.dt_s)
            self._send_message(msg_id)
        if self._track is not None and t >= self._track_next:
            self._track_next += self._track_interval
            lat, lon, alt = self._position()
            cur = self.mission_current if self.mission_state == 3 else -1
            self._track.row(self.sim_t, lat, lon, alt, self.mover.state.speed_mps, cur)

    def gps_utc_s(self) -> float:
        """The simulated GPS time (UNIX s): UTC when the simulation began plus simulated
        time since boot (ArduPilot's SIM_GPS.cpp ``simulation_timeval``)."""
        return self.utc_at_boot_s + self.sim_t

    def _position(self):
        if self._pos_cache is None:
            s = self.mover.state
            lon, lat = self.frame.to_lonlat(s.x, s.y)
            self._pos_cache = (float(lat), float(lon), self.home_alt + s.z)
        return self._pos_cache

    def _base_mode(self) -> int:
        b = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        name = self.mode_names.get(self.custom_mode, "")
        if self.armed:
            b |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if name == "AUTO":
            b |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        elif name in ("GUIDED", "RTL", "LAND"):
            b |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if name not in ("MANUAL",):
            b |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        return b

    def _send_message(self, msg_id: int) -> bool:
        mav = self.mav
        s = self.mover.state
        tb_ms = int(self.sim_t * 1000) & 0xFFFFFFFF
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            mav.heartbeat_send(
                M.MAV_TYPE_QUADROTOR if self.kind == COPTER else M.MAV_TYPE_GROUND_ROVER,
                M.MAV_AUTOPILOT_ARDUPILOTMEGA, self._base_mode(), self.custom_mode,
                M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY)
        elif msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            fence = M.MAV_SYS_STATUS_GEOFENCE if self.store.plans[1] else 0
            # the geofence is reported healthy (never breached: no fence enforcement here)
            mav.sys_status_send(_SENSORS | fence, _SENSORS | fence,
                                _SENSORS | M.MAV_SYS_STATUS_GEOFENCE, 100, 65535, -1, -1,
                                0, 0, 0, 0, 0, 0)
        elif msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            if self.kind == COPTER:
                landed = (M.MAV_LANDED_STATE_ON_GROUND if s.z <= 0.05 and not self.armed
                          or s.z <= 0.05 and s.vz <= 0 else M.MAV_LANDED_STATE_IN_AIR)
            else:
                landed = M.MAV_LANDED_STATE_ON_GROUND
            mav.extended_sys_state_send(M.MAV_VTOL_STATE_UNDEFINED, landed)
        elif msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            self._send_mission_current()
        elif msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            mav.home_position_send(deg_to_e7(self.home_lat), deg_to_e7(self.home_lon),
                                   int(round(self.home_alt * 1000)), 0.0, 0.0, 0.0,
                                   [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                   int(self.sim_t * 1e6))
        elif msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            # as ArduPilot: the GPS time its RTC keeps, which under SITL is the host's UTC at
            # boot plus simulated time since boot (so it runs `speedup` times as fast)
            mav.system_time_send(int(round(self.gps_utc_s() * 1e6)), tb_ms)
        elif msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt = self._position()
            cog = int(round(math.degrees(s.heading_rad) * 100)) % 36000
            mav.gps_raw_int_send(int(self.sim_t * 1e6), 3, deg_to_e7(lat), deg_to_e7(lon),
                                 int(round(alt * 1000)), 80, 120,
                                 int(round(s.speed_mps * 100)), cog, 12)
        elif msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = self._position()
            hdg = int(round(math.degrees(s.heading_rad) * 100)) % 36000
            mav.global_position_int_send(tb_ms, deg_to_e7(lat), deg_to_e7(lon),
                                         int(round(alt * 1000)), int(round(s.z * 1000)),
                                         int(round(s.vy * 100)), int(round(s.vx * 100)),
                                         int(round(-s.vz * 100)), hdg)
        elif msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            mav.local_position_ned_send(tb_ms, s.y, s.x, -s.z, s.vy, s.vx, -s.vz)
        elif msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            yaw = s.heading_rad
            if yaw > math.pi:
                yaw -= 2 * math.pi
            mav.attitude_send(tb_ms, 0.0, 0.0, yaw, 0.0, 0.0, -s.yaw_rate_rps)
        elif msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
            _, _, alt = self._position()
            mav.vfr_hud_send(s.speed_mps, s.speed_mps, int(math.degrees(s.heading_rad)) % 360,
                             int(min(100.0, 100.0 * s.speed_mps / self.mover.limits.max_speed_mps)),
                             alt, s.vz)
        elif msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            uid = 0x5052_4F54_0000_0000 | self.cfg.sysid  # "PROT" + sysid
            caps = CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_FTP if self.ftp else 0)
            mav.autopilot_version_send(caps, FLIGHT_SW_VERSION, 0, 0, 0,
                                       b"protean\0", [0] * 8, [0] * 8, 0, 0, uid)
        else:
            return False
        return True

    def _send_mission_current(self) -> None:
        n = len(self.store.plans[MAV_MISSION_TYPE_MISSION])
        total = max(0, n - 1)  # ArduPilot: home (item 0) is not counted
        state = self.mission_state if n > 1 else 1
        mode = 1 if self.mode_names.get(self.custom_mode) == "AUTO" else 2
        self.mav.mission_current_send(self.mission_current, total, state, mode)

    def _statustext(self, severity: int, text: str) -> None:
        self.mav.send(codec.statustext_message(severity, text))

    def _send_requested(self, msg_id: int) -> bool:
        if msg_id == M.MAVLINK_MSG_ID_PARAM_VALUE:
            return False
        self._pos_cache = None
        return self._send_message(msg_id)

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in self.streams:
            return M.MAV_RESULT_DENIED
        if not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED
        if interval_us == -1:
            self.streams[msg_id][0] = 0.0
        elif interval_us == 0:
            self.streams[msg_id][0] = self._default_intervals[msg_id]
        elif interval_us > 0:
            self.streams[msg_id][0] = max(interval_us / 1e6, self.dt_s)
        else:
            return M.MAV_RESULT_DENIED
        self.streams[msg_id][1] = self.sim_t
        return M.MAV_RESULT_ACCEPTED
