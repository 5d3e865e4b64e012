"""Telemetry: the streams a ground station expects (heartbeat, position, attitude, status),
each at its own interval of simulated time, and the messages sent on request.

Owns the streams (message id -> interval, next due); reads the VehicleState and the body,
writes nothing of them. Also writes the ``--track`` row of each telemetry sample
(``TrackWriter``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from protean_mav.mission.items import MissionItem, deg_to_e7
from protean_mav.mission.mavlink_enums import MAV_MISSION_TYPE_FENCE

from .outbox import Send
from .state import MissionState, VehicleSetup, VehicleState
from .track import TrackWriter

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


class Telemetry:
    """The telemetry streams and the messages sent on request or on an event."""

    def __init__(self, state: VehicleState, setup: VehicleSetup, *, send: Send,
                 plans: Mapping[int, list[MissionItem]], send_mission_current: Callable[[], None],
                 system_time: Callable[[], Any], ftp: bool, track: TrackWriter | None = None):
        self.state = state
        self.setup = setup
        self._send = send
        self._plans = plans  # the mission service's (the fence's presence in SYS_STATUS)
        self._send_mission_current = send_mission_current  # the mission service's
        self._system_time = system_time  # the GPS clock's SYSTEM_TIME
        self.ftp = ftp  # the FTP service runs (AUTOPILOT_VERSION advertises it)
        self.track = track
        c = setup.config
        tel = 1.0 / c.telemetry_hz
        # Slower than real time, the heartbeat still goes at 1 Hz of wall time, or ground
        # stations (which time links out on the wall clock) would call the vehicle lost.
        hb = min(1.0, c.speedup) if c.speedup > 0 else 1.0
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
        self._pos_cache: tuple[float, float, float] | None = None

    def sample(self) -> None:
        """After a physics step: every stream that is due, and the track row."""
        st = self.state
        t = st.sim_t + 1e-9
        self._pos_cache = None
        cap = MIN_WALL_INTERVAL_S * self.setup.config.speedup
        dt = self.setup.dt_s
        for msg_id, s in self.streams.items():
            interval = s[0]
            if interval <= 0 or t < s[1]:
                continue
            s[1] = max(s[1] + max(interval, cap), t - dt)
            self.send_message(msg_id)
        if self.track is not None and t >= self._track_next:
            self._track_next += self._track_interval
            lat, lon, alt = self._position()
            cur = st.mission_current if st.mission_state == MissionState.ACTIVE else -1
            self.track.row(st.sim_t, lat, lon, alt, st.body.state.speed_mps, cur)

    def _position(self) -> tuple[float, float, float]:
        if self._pos_cache is None:
            s = self.state.body.state
            lon, lat = self.setup.frame.to_lonlat(s.x, s.y)
            self._pos_cache = (float(lat), float(lon), self.setup.home_alt + s.z)
        return self._pos_cache

    def _base_mode(self) -> int:
        b = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        name = self.setup.mode_name(self.state.custom_mode)
        if self.state.armed:
            b |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if name == "AUTO":
            b |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        elif name in ("GUIDED", "RTL", "LAND"):
            b |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        if name not in ("MANUAL",):
            b |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        return b

    def send_message(self, msg_id: int) -> bool:
        """Send message ``msg_id`` now; False for one this vehicle does not send."""
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            self._send_mission_current()
            return True
        msg = self._message(msg_id)
        if msg is None:
            return False
        self._send(msg)
        return True

    def _message(self, msg_id: int) -> Any:
        """The message ``msg_id`` as of now (None: not one this vehicle sends)."""
        st, setup = self.state, self.setup
        s = st.body.state
        copter = setup.is_copter
        tb_ms = int(st.sim_t * 1000) & 0xFFFFFFFF
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return M.MAVLink_heartbeat_message(
                M.MAV_TYPE_QUADROTOR if copter else M.MAV_TYPE_GROUND_ROVER,
                M.MAV_AUTOPILOT_ARDUPILOTMEGA, self._base_mode(), st.custom_mode,
                M.MAV_STATE_ACTIVE if st.armed else M.MAV_STATE_STANDBY, 3)
        if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            fence = M.MAV_SYS_STATUS_GEOFENCE if self._plans[MAV_MISSION_TYPE_FENCE] else 0
            # the geofence is reported healthy (never breached: no fence enforcement here)
            return M.MAVLink_sys_status_message(
                _SENSORS | fence, _SENSORS | fence, _SENSORS | M.MAV_SYS_STATUS_GEOFENCE, 100,
                65535, -1, -1, 0, 0, 0, 0, 0, 0)
        if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            if copter:
                landed = (M.MAV_LANDED_STATE_ON_GROUND if s.z <= 0.05 and not st.armed
                          or s.z <= 0.05 and s.vz <= 0 else M.MAV_LANDED_STATE_IN_AIR)
            else:
                landed = M.MAV_LANDED_STATE_ON_GROUND
            return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            return M.MAVLink_home_position_message(
                deg_to_e7(setup.home_lat), deg_to_e7(setup.home_lon),
                int(round(setup.home_alt * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                0.0, 0.0, 0.0, int(st.sim_t * 1e6))
        if msg_id == M.MAVLINK_MSG_ID_SYSTEM_TIME:
            return self._system_time()  # the clock service's
        if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            lat, lon, alt = self._position()
            cog = int(round(math.degrees(s.heading_rad) * 100)) % 36000
            return M.MAVLink_gps_raw_int_message(
                int(st.sim_t * 1e6), 3, deg_to_e7(lat), deg_to_e7(lon), int(round(alt * 1000)),
                80, 120, int(round(s.speed_mps * 100)), cog, 12)
        if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = self._position()
            hdg = int(round(math.degrees(s.heading_rad) * 100)) % 36000
            return M.MAVLink_global_position_int_message(
                tb_ms, deg_to_e7(lat), deg_to_e7(lon), int(round(alt * 1000)),
                int(round(s.z * 1000)), int(round(s.vy * 100)), int(round(s.vx * 100)),
                int(round(-s.vz * 100)), hdg)
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return M.MAVLink_local_position_ned_message(tb_ms, s.y, s.x, -s.z, s.vy, s.vx, -s.vz)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            yaw = s.heading_rad
            if yaw > math.pi:
                yaw -= 2 * math.pi
            return M.MAVLink_attitude_message(tb_ms, 0.0, 0.0, yaw, 0.0, 0.0, -s.yaw_rate_rps)
        if msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
            _, _, alt = self._position()
            throttle = int(min(100.0, 100.0 * s.speed_mps / st.body.limits.max_speed_mps))
            return M.MAVLink_vfr_hud_message(s.speed_mps, s.speed_mps,
                                             int(math.degrees(s.heading_rad)) % 360, throttle,
                                             alt, s.vz)
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            uid = 0x5052_4F54_0000_0000 | setup.config.sysid  # "PROT" + sysid
            caps = CAPABILITIES | (M.MAV_PROTOCOL_CAPABILITY_FTP if self.ftp else 0)
            fw = setup.config.firmware  # --copter-version, else our own version
            sw = fw.flight_sw_version if fw is not None else FLIGHT_SW_VERSION
            return M.MAVLink_autopilot_version_message(caps, sw, 0, 0, 0,
                                                       b"protean\0", [0] * 8, [0] * 8, 0, 0,
                                                       uid)
        return None

    def send_requested(self, msg_id: int) -> bool:
        """MAV_CMD_REQUEST_MESSAGE (parameters have their own protocol)."""
        if msg_id == M.MAVLINK_MSG_ID_PARAM_VALUE:
            return False
        self._pos_cache = None
        return self.send_message(msg_id)

    def set_interval(self, msg_id: int, interval_us: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 the default, else microseconds."""
        if msg_id not in self.streams:
            return M.MAV_RESULT_DENIED
        if not math.isfinite(interval_us):
            return M.MAV_RESULT_DENIED
        s = self.streams[msg_id]
        if interval_us == -1:
            s[0] = 0.0
        elif interval_us == 0:
            s[0] = self._default_intervals[msg_id]
        elif interval_us > 0:
            s[0] = max(interval_us / 1e6, self.setup.dt_s)
        else:
            return M.MAV_RESULT_DENIED
        s[1] = self.state.sim_t
        return M.MAV_RESULT_ACCEPTED
