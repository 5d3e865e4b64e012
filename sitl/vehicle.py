"""The SITL stand-in: one kinematic vehicle behind a MAVLink 2 UDP endpoint.

``SitlVehicle`` runs ``protean_mav.sim`` (the same follower and kinematics as the offline
``simulate_items``) in simulated time, K times faster than the wall clock (``speedup``; 0
runs as fast as possible), and speaks enough ArduPilot-flavoured MAVLink for MAVSDK,
MAVProxy and QGroundControl to treat it as a vehicle: heartbeat and telemetry streams, the
command, parameter and mission protocols, MAVLink 2 signing. Every timestamp it sends
(time_boot_ms, time_usec) is simulated time since boot.

Use it in-process (``start()`` / ``stop()``, or as a context manager) or as the
``protean-sitl`` program. One loop thread does everything (receive, physics, telemetry,
protocol timeouts, send), so a test sees a consistent vehicle and nothing races.
"""

from __future__ import annotations

import math
import os
import select
import struct
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: MAVLink 2 framing

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from protean_mav.errors import LinkError, MissionInputError  # noqa: E402
from protean_mav.frame import LocalFrame  # noqa: E402
from protean_mav.mavlink.items import (  # noqa: E402
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_MISSION_TYPE_MISSION,
    MissionItem,
    deg_to_e7,
)
from protean_mav.sim.follower import (  # noqa: E402
    MissionFollower,
    Mover,
    ReachedEvent,
    Target,
    targets_from_items,
    without_item_radius,
)
from protean_mav.sim.kinematics import COPTER, ROVER, VehicleLimits  # noqa: E402
from protean_mav.sim.navigation import Navigator  # noqa: E402

from . import missions as mp  # noqa: E402
from .link import Endpoint, LinkFaults, UdpLink  # noqa: E402
from .params import (  # noqa: E402
    COMMON_PARAMS,
    COPTER_PARAMS,
    MAV_PARAM_TYPE_REAL32,
    ROVER_PARAMS,
    ParamTable,
)

M = mavlink2

# ArduPilot custom modes
ROVER_MODES = {"MANUAL": 0, "HOLD": 4, "AUTO": 10, "RTL": 11, "GUIDED": 15}
COPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "RTL": 6, "LAND": 9}

#: Messages accepted without a signature on a signed link (MAVLink signing spec: the
#: receiver may accept RADIO_STATUS unsigned, it comes from the radio itself).
UNSIGNED_OK = frozenset({M.MAVLINK_MSG_ID_RADIO_STATUS})

#: Capabilities actually implemented (AUTOPILOT_VERSION). No MAVLink FTP: it is answered
#: with a NAK so ground stations fall back to the mission protocol.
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
UPLOAD_RETRY_MIN_S = 0.1  # see _retry_s
UPLOAD_RETRY_MAX_S = 0.4
ACK_REPEATS = 3  # extra sends of an upload's final MISSION_ACK
#: Mission messages after which a ground station evidently is past the last upload's ACK.
_MOVES_ON = frozenset({"MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
                       "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                       "COMMAND_LONG", "COMMAND_INT"})
_SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
_MAVLINK_EPOCH_S = 1420070400  # signing timestamps count from 2015-01-01


@dataclass
class SitlConfig:
    connect: str = "udpin:127.0.0.1:14560"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)  # lat, lon, alt AMSL
    vehicle: str = ROVER
    speedup: float = 1.0  # simulated seconds per wall second; 0 = as fast as possible
    physics_hz: float = 50.0
    telemetry_hz: float = 10.0  # position/attitude streams
    capacity: int = 1000  # items per plan (mission, fence, rally)
    sysid: int = 1
    compid: int = 1
    track_path: str | None = None
    signing_key: bytes | None = None
    loss: float = 0.0
    latency_ms: float = 0.0
    duplicate: float = 0.0
    baud: int = 0
    seed: int = 0
    navigator: Navigator | None = None
    disturbance: object | None = None  # protean_mav.sim.disturbance.Disturbance

    def validate(self) -> None:
        if self.vehicle not in (ROVER, COPTER):
            raise MissionInputError(f"--vehicle must be rover or copter, got {self.vehicle!r}")
        lat, lon, alt = self.home
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise MissionInputError(f"--home {lat},{lon},{alt} is not a valid LAT,LON,ALT")
        if not (math.isfinite(self.speedup) and self.speedup >= 0):
            raise MissionInputError("--speedup must be >= 0 (0 runs as fast as possible)")
        if not (self.physics_hz > 0 and self.telemetry_hz > 0):
            raise MissionInputError("physics and telemetry rates must be positive")
        if not 1 <= self.capacity <= 65535:
            raise MissionInputError("--capacity must be between 1 and 65535 items")
        if not (1 <= self.sysid <= 255 and 0 <= self.compid <= 255):
            raise MissionInputError("--sysid must be between 1 and 255")


class _Writer:
    """pymavlink writes packed frames to ``file.write``: hand them to the link."""

    def __init__(self, vehicle):
        self.vehicle = vehicle

    def write(self, buf):
        self.vehicle._link.send(bytes(buf), self.vehicle._wall)


class SitlVehicle:
    def __init__(self, config: SitlConfig, on_reached: Callable[[ReachedEvent], None] | None = None):
        config.validate()
        self.cfg = c = config
        self.kind = c.vehicle
        self.modes = COPTER_MODES if self.kind == COPTER else ROVER_MODES
        self.mode_names = {v: k for k, v in self.modes.items()}
        lat, lon, alt = c.home
        self.home_lat, self.home_lon, self.home_alt = float(lat), float(lon), float(alt)
        self.frame = LocalFrame(self.home_lon, self.home_lat)
        self.params = ParamTable((COPTER_PARAMS if self.kind == COPTER else ROVER_PARAMS)
                                 + COMMON_PARAMS)
        self.params.set("SYSID_THISMAV", float(c.sysid), force=True)
        self.params.set("SIM_SPEEDUP", float(c.speedup), force=True)
        self.mover = Mover(self._limits(), disturbance=c.disturbance)
        if c.navigator is not None and getattr(c.navigator, "max_accel_mps2", False) is None:
            # an obstacle-avoiding navigator (--world) must brake within its sensor range
            c.navigator.max_accel_mps2 = self.mover.limits.max_accel_mps2
        self.store = mp.PlanStore(c.capacity)
        self.on_reached = on_reached
        self.dt_s = 1.0 / c.physics_hz
        self.sim_t = 0.0
        self.steps = 0
        self.armed = False
        self.custom_mode = self.modes["HOLD" if self.kind == ROVER else "STABILIZE"]
        self.mission_current = 0
        self.mission_state = 1  # MISSION_STATE_NO_MISSION
        self.follower: MissionFollower | None = None  # AUTO
        self.mode_follower: MissionFollower | None = None  # GUIDED / RTL / LAND
        self.reached: list[ReachedEvent] = []
        self.upload: mp.Upload | None = None
        self.completed: mp.CompletedUpload | None = None
        self.counters = {"rx_messages": 0, "rx_bad": 0, "rx_unknown": 0, "ftp_naks": 0,
                         "commands": 0, "unsupported_commands": 0, "mission_rerequests": 0}
        self._rtt_s: float | None = None  # request -> item round trip (EWMA)
        self._ack_repeat: list | None = None  # [peer, mission_type, sends left, due]
        self._link: UdpLink | None = None
        self._wall = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._track_fh = None
        self._track_tmp = None
        self._pos_cache = None
        self._pending_once: set[int] = set()
        self._last_reject_report = 0
        self._next_reject_report = 0.0
        self._init_streams()

    # ---- configuration -----------------------------------------------------------------
    def _limits(self) -> VehicleLimits:
        p = self.params
        if self.kind == COPTER:
            return VehicleLimits(
                kind=COPTER, max_speed_mps=p["SIM_SPEED_MAX"],
                max_accel_mps2=p["WPNAV_ACCEL"] / 100.0,
                max_climb_mps=p["WPNAV_SPEED_UP"] / 100.0,
                max_descent_mps=p["WPNAV_SPEED_DN"] / 100.0,
                max_vert_accel_mps2=p["WPNAV_ACCEL_Z"] / 100.0,
            )
        return VehicleLimits(kind=ROVER, max_speed_mps=p["SIM_SPEED_MAX"],
                             max_accel_mps2=p["ATC_ACCEL_MAX"],
                             max_yaw_rate_dps=p["ATC_STR_RAT_MAX"])

    @property
    def acceptance_radius_m(self) -> float:
        if self.kind == COPTER:
            return self.params["WPNAV_RADIUS"] / 100.0
        return self.params["WP_RADIUS"]

    @property
    def cruise_mps(self) -> float:
        if self.kind == COPTER:
            return self.params["WPNAV_SPEED"] / 100.0
        return self.params["WP_SPEED"]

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
            M.MAVLINK_MSG_ID_SYSTEM_TIME: [5.0, 0.0],
            M.MAVLINK_MSG_ID_GPS_RAW_INT: [tel, 0.0],
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: [tel, 0.0],
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: [tel, 0.0],
            M.MAVLINK_MSG_ID_ATTITUDE: [tel, 0.0],
            M.MAVLINK_MSG_ID_VFR_HUD: [tel, 0.0],
        }
        self._default_intervals = {k: v[0] for k, v in self.streams.items()}
        self._track_interval = tel
        self._track_next = 0.0

    # ---- lifecycle ---------------------------------------------------------------------
    def open(self) -> None:
        """Bind the endpoint and prepare the MAVLink object (no thread yet)."""
        c = self.cfg
        self._link = UdpLink(Endpoint.parse(c.connect),
                             LinkFaults(c.loss, c.latency_ms, c.duplicate, c.baud, c.seed))
        self.mav = M.MAVLink(_Writer(self), srcSystem=c.sysid, srcComponent=c.compid)
        self.mav.robust_parsing = False
        if c.signing_key is not None:
            s = self.mav.signing
            s.secret_key = bytes(c.signing_key)
            s.sign_outgoing = True
            s.link_id = 0
            s.timestamp = self._signing_now()
            s.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_OK
        if c.track_path:
            target = Path(c.track_path)
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, self._track_tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp",
                                                   dir=target.parent)
            self._track_fh = os.fdopen(fd, "w", encoding="utf-8")
            os.fchmod(self._track_fh.fileno(), 0o644)
            self._track_fh.write("time_s,lat_deg,lon_deg,alt_m,speed_mps,current_item\n")

    @property
    def port(self) -> int:
        return self._link.port

    @property
    def address(self) -> str:
        return f"{self._link.host}:{self._link.port}"

    def start(self) -> SitlVehicle:
        """Open the endpoint and run the loop in a background thread."""
        if self._link is None:
            self.open()
        self._thread = threading.Thread(target=self._run_guarded, name="protean-sitl",
                                        daemon=True)
        self._thread.start()
        self._started.wait(5.0)
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        self.close()

    def close(self) -> None:
        if self._link is not None:
            self._link.close()
        self._finish_track()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def request_stop(self) -> None:
        self._stop.set()

    def _run_guarded(self):
        try:
            self.run()
        except BaseException as exc:  # kept for stats(); the loop itself never raises
            self._error = exc
            raise

    def _finish_track(self) -> None:
        fh, self._track_fh = self._track_fh, None
        if fh is None:
            return
        fh.flush()
        os.fsync(fh.fileno())
        fh.close()
        os.replace(self._track_tmp, self.cfg.track_path)

    # ---- main loop ---------------------------------------------------------------------
    def run(self, sim_seconds: float | None = None) -> None:
        """Serve until ``stop()`` (or ``sim_seconds`` of simulated time have passed)."""
        if self._link is None:
            self.open()
        speedup = self.cfg.speedup
        wall0 = time.monotonic()
        step0 = self.steps
        self._started.set()
        end_step = None if sim_seconds is None else self.steps + int(round(sim_seconds / self.dt_s))
        while not self._stop.is_set():
            now = self._wall = time.monotonic()
            self._receive(now)
            if speedup > 0:
                due = step0 + int((now - wall0) * speedup / self.dt_s)
                if due - self.steps > 5000:  # cannot keep up: slip instead of bursting
                    step0 -= due - self.steps - 5000
                    due = self.steps + 5000
            else:
                due = self.steps + 10
            if end_step is not None:
                due = min(due, end_step)
            while self.steps < due:
                self._physics_step()
                self._telemetry()
            self._timeouts(now)
            if self.cfg.signing_key is not None:
                self.mav.signing.timestamp = max(self.mav.signing.timestamp, self._signing_now())
                self._report_rejects()
            self._link.flush(now)
            if end_step is not None and self.steps >= end_step:
                break
            if speedup > 0:
                next_step_wall = wall0 + (self.steps + 1 - step0) * self.dt_s / speedup
                wake = [next_step_wall, now + 0.05]
                nd = self._link.next_due()
                if nd is not None:
                    wake.append(nd)
                if self.upload is not None:
                    wake.append(self.upload.deadline)
                if self._ack_repeat is not None:
                    wake.append(self._ack_repeat[3])
                timeout = max(0.0, min(wake) - time.monotonic())
                if timeout > 0:
                    try:
                        select.select([self._link.fileno()], [], [], timeout)
                    except (OSError, ValueError):
                        break

    def _signing_now(self) -> int:
        return int((time.time() - _MAVLINK_EPOCH_S) * 100_000)

    # ---- physics -----------------------------------------------------------------------
    def _physics_step(self) -> None:
        dt = self.dt_s
        name = self.mode_names.get(self.custom_mode, "")
        stepped = None
        if not self.armed:
            self.mover.brake(dt)
        elif name == "AUTO" and self.follower is not None:
            f = stepped = self.follower
            f.step(dt)
            if getattr(self.cfg.navigator, "unreachable", False) and not f.finished:
                self._statustext(4, f"Item {f.current_seq} unreachable (obstacle): skipped")
                f.skip_current()
            if f.current_seq >= 0 and f.current_seq != self.mission_current:
                self._set_mission_current(f.current_seq, announce=True)
            if f.finished and self.mission_state == 3:
                self._mission_complete()
        elif name in ("GUIDED", "RTL", "LAND") and self.mode_follower is not None:
            stepped = self.mode_follower
            self.mode_follower.step(dt)
            if self.mode_follower.finished and self.kind == COPTER and name in ("RTL", "LAND"):
                if self.mover.state.z <= 0.05:
                    self._disarm("landed")
        else:
            self.mover.brake(dt)
        for f in (self.follower, self.mode_follower):
            if f is not None and f is not stepped:
                f.t_s += dt  # paused followers keep simulated time (event times, holds)
        self.steps += 1
        self.sim_t = self.steps * dt

    def _on_follower_reached(self, ev: ReachedEvent) -> None:
        self.reached.append(ev)
        if ev.how != "skipped":  # an item given up (unreachable) was not reached
            self.mav.mission_item_reached_send(ev.seq)
        if self.on_reached is not None:
            self.on_reached(ev)

    def _mission_complete(self) -> None:
        self.mission_state = 5  # MISSION_STATE_COMPLETE
        items = self.store.plans[MAV_MISSION_TYPE_MISSION]
        self._statustext(6, f"Mission complete: {len(items) - 1} items")
        self._send_mission_current()
        if self.kind == ROVER:
            self._set_mode(self.modes["HOLD"], quiet=True)
        elif self.mover.state.z <= 0.05 and self.armed:
            self._disarm("landed")

    # ---- telemetry ---------------------------------------------------------------------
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
        if self._track_fh is not None and t >= self._track_next:
            self._track_next += self._track_interval
            lat, lon, alt = self._position()
            s = self.mover.state
            cur = self.mission_current if self.mission_state == 3 else -1
            self._track_fh.write(f"{self.sim_t:.3f},{lat:.8f},{lon:.8f},{alt:.3f},"
                                 f"{s.speed_mps:.3f},{cur}\n")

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
            mav.system_time_send(0, tb_ms)  # 0: no GPS wall clock (simulated time only)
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
            mav.autopilot_version_send(CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0,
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
        self.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    # ---- receive -----------------------------------------------------------------------
    def _receive(self, now: float) -> None:
        for data, addr in self._link.poll(now):
            self._datagram(data, addr, now)

    def _datagram(self, data: bytes, addr, now: float) -> None:
        """Parse one datagram; nothing in it can stop the loop."""
        mav = self.mav
        msgs = []
        sig = mav.signing
        if sig.secret_key is not None:
            # pymavlink records a stream's timestamp before it checks the signature, so one
            # forged packet with a future timestamp would lock the real sender out (and
            # forged streams would pile up): undo what badly signed packets recorded.
            streams = dict(sig.stream_timestamps)
            bad0 = sig.badsig_count
        try:
            m = mav.parse_char(data)
            while m is not None:
                msgs.append(m)
                m = mav.parse_char(b"")
        except Exception:  # noqa: BLE001 - garbage, bad CRC, bad signature: count, go on
            self.counters["rx_bad"] += 1
        if sig.secret_key is not None and sig.badsig_count != bad0:
            sig.stream_timestamps = streams
        # A UDP datagram holds whole frames: never let a truncated one swallow the next.
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = M.HEADER_LEN_V1 + 2
        for msg in msgs:
            try:
                self._message(msg, addr, now)
            except Exception:  # noqa: BLE001 - a malformed field must not kill the vehicle
                self.counters["rx_bad"] += 1

    def _message(self, msg, addr, now: float) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counters["rx_bad"] += 1
            return
        self.counters["rx_messages"] += 1
        if msg.get_srcSystem() == self.cfg.sysid and msg.get_srcComponent() == self.cfg.compid:
            return  # our own echo
        if mtype.startswith("UNKNOWN"):
            # pymavlink hands out unknown ids before checking CRC or signature: such a
            # packet proves nothing about its sender, so it does not make one a peer
            self.counters["rx_unknown"] += 1
            return
        self._link.accept_peer(addr, now)
        rep = self._ack_repeat
        if (rep is not None and mtype in _MOVES_ON
                and (msg.get_srcSystem(), msg.get_srcComponent()) == rep[0]):
            self._ack_repeat = None  # it heard the ACK (or has given up): stop repeating
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, msg)

    def _for_me(self, msg, comp_field: str = "target_component") -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, comp_field, 0)
        return ts in (0, self.cfg.sysid) and tc in (0, self.cfg.compid)

    # ---- commands ----------------------------------------------------------------------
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
        item = MissionItem(0, frame if frame is not None else 3, MAV_CMD_NAV_WAYPOINT,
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
        if msg.coordinate_frame in mp.GEO_FRAMES:
            self._goto_items([item])

    # ---- modes -------------------------------------------------------------------------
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
                self.mission_state = 3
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

    # ---- parameters --------------------------------------------------------------------
    def _send_param(self, name: str) -> None:
        self.mav.param_value_send(name.encode("ascii"), self.params[name],
                                  MAV_PARAM_TYPE_REAL32, len(self.params),
                                  self.params.index(name))

    def _h_param_request_list(self, msg) -> None:
        if self._for_me(msg):
            for spec in self.params.specs:
                self._send_param(spec.name)

    def _h_param_request_read(self, msg) -> None:
        if not self._for_me(msg):
            return
        if msg.param_index >= 0:
            name = self.params.name_at(msg.param_index)
        else:
            name = _param_name(msg.param_id)
        if name is not None and name in self.params:
            self._send_param(name)

    def _h_param_set(self, msg) -> None:
        if not self._for_me(msg):
            return
        name = _param_name(msg.param_id)
        if name not in self.params:
            self._statustext(4, f"Unknown parameter {name[:30]}")
            return
        if self.params.set(name, float(msg.param_value)):
            self.mover.limits = self._limits()
            for f in (self.follower, self.mode_follower):
                if f is not None:
                    f.acceptance_radius_m = self.acceptance_radius_m
                    f.set_speed(self.cruise_mps)
        self._send_param(name)  # the value now in force (unchanged if refused)

    # ---- mission protocol --------------------------------------------------------------
    def _mack(self, peer, result: int, mission_type: int) -> None:
        self.mav.mission_ack_send(peer[0], peer[1], result, mission_type)

    def _retry_s(self) -> float:
        """How long to wait for a requested item before asking again.

        A ground station charges every resend against a budget (MAVSDK sends one item at
        most 5 times, and also counts its own 0.5 s timeouts), so asking again while the
        item is still on its way wastes that budget, and asking too late lets its timeout
        fire. The wait is 3x the measured request->item round trip (first answers only,
        as in Karn's algorithm), at least 0.1 s and at most 0.4 s -- or, before any
        measurement, 0.1 s plus the configured latency and a request's air time.
        """
        c = self.cfg
        floor = UPLOAD_RETRY_MIN_S + 2.0 * c.latency_ms / 1000.0 + (
            300.0 / c.baud * 10 if c.baud else 0.0)
        if self._rtt_s is None:
            return floor
        return max(floor, min(3.0 * self._rtt_s, max(UPLOAD_RETRY_MAX_S, floor)))

    def _request_next(self) -> None:
        u = self.upload
        u.sent_at = time.monotonic()
        u.deadline = u.sent_at + self._retry_s()
        if u.retries:
            self.counters["mission_rerequests"] += 1
        if u.legacy:
            self.mav.mission_request_send(u.peer[0], u.peer[1], u.next_seq, u.mission_type)
        else:
            self.mav.mission_request_int_send(u.peer[0], u.peer[1], u.next_seq, u.mission_type)

    def _h_mission_count(self, msg) -> None:
        if not self._for_me(msg):
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if mtype not in mp.MISSION_TYPES:
            self._mack(peer, mp.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if self.upload is not None and self.upload.peer != peer:
            self._mack(peer, mp.MAV_MISSION_DENIED, mtype)
            return
        if msg.count > self.store.capacity:
            self.upload = None
            self._mack(peer, mp.MAV_MISSION_NO_SPACE, mtype)
            self._statustext(4, f"Mission upload refused: {msg.count} items > capacity "
                                f"{self.store.capacity}")
            return
        if msg.count == 0:
            self.upload = None
            self._replace_plan(mtype, [])
            self._mack(peer, mp.MAV_MISSION_ACCEPTED, mtype)
            return
        self.upload = mp.Upload(mtype, msg.count, peer)
        self._request_next()

    def _h_mission_item_int(self, msg) -> None:
        self._mission_item(msg, legacy=False)

    def _h_mission_item(self, msg) -> None:
        self._mission_item(msg, legacy=True)

    def _mission_item(self, msg, legacy: bool) -> None:
        if not self._for_me(msg):
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        u = self.upload
        if u is None or u.peer != peer or u.mission_type != mtype:
            done = self.completed
            if (done is not None and done.peer == peer and done.mission_type == mtype
                    and msg.seq == done.last_seq):
                self._mack(peer, mp.MAV_MISSION_ACCEPTED, mtype)  # our ACK was lost
            elif u is None and msg.current == 2 and mtype == 0:
                self._guided_item(msg, legacy)
            return
        if msg.seq != u.next_seq:
            if msg.seq > u.next_seq:
                self._mack(peer, mp.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return  # a duplicate: the re-request timer asks again
        u.legacy = legacy
        item = mp.item_from_msg(msg, legacy)
        code = mp.check_item(item, mtype)
        if code != mp.MAV_MISSION_ACCEPTED:
            self.upload = None
            self._mack(peer, code, mtype)
            self._statustext(4, f"Mission upload refused: item {msg.seq} (code {code})")
            return
        u.items.append(item)
        if u.retries == 0:  # answered at the first asking: a clean round-trip sample
            rtt = time.monotonic() - u.sent_at
            self._rtt_s = rtt if self._rtt_s is None else 0.8 * self._rtt_s + 0.2 * rtt
        u.retries = 0
        if u.next_seq < u.count:
            self._request_next()
            return
        self.upload = None
        self._replace_plan(mtype, u.items)
        self.completed = mp.CompletedUpload(mtype, u.count - 1, peer)
        self._mack(peer, mp.MAV_MISSION_ACCEPTED, mtype)
        # A lost final ACK fails the whole upload for a ground station that does not send
        # its last item again (MAVSDK just waits): repeat it a few times, until the ground
        # station moves on to anything else mission-related.
        self._ack_repeat = [peer, mtype, ACK_REPEATS, time.monotonic() + self._retry_s()]
        self._statustext(6, f"Received {u.count} {mp.MISSION_TYPE_NAMES[mtype]} items")

    def _guided_item(self, msg, legacy: bool) -> None:
        """ArduPilot's "guided mode goto": a MISSION_ITEM(_INT) with current=2."""
        item = mp.item_from_msg(msg, legacy)
        ok = self.armed and item.frame in mp.GEO_FRAMES
        if ok:
            self._goto_items([item])
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        self._mack(peer, mp.MAV_MISSION_ACCEPTED if ok else mp.MAV_MISSION_ERROR, 0)

    def _replace_plan(self, mtype: int, items) -> None:
        self.store.replace(mtype, items)
        if mtype == MAV_MISSION_TYPE_MISSION:
            self.follower = None
            self.mission_current = 0
            self.mission_state = 2 if len(items) > 1 else 1
            if self.mode_names.get(self.custom_mode) == "AUTO":
                self._enter_mode(self.custom_mode)
            self._send_mission_current()

    def _timeouts(self, now: float) -> None:
        rep = self._ack_repeat
        if rep is not None and now >= rep[3]:
            self._mack(rep[0], mp.MAV_MISSION_ACCEPTED, rep[1])
            rep[2] -= 1
            rep[3] = now + self._retry_s()
            if rep[2] <= 0:
                self._ack_repeat = None
        u = self.upload
        if u is None or now < u.deadline:
            return
        u.retries += 1
        if u.retries > mp.MAX_RETRIES:
            self.upload = None
            self._mack(u.peer, mp.MAV_MISSION_OPERATION_CANCELLED, u.mission_type)
            self._statustext(4, "Mission upload timed out; plan unchanged")
            return
        self._request_next()

    def _h_mission_ack(self, msg) -> None:
        u = self.upload
        if (u is not None and self._for_me(msg) and u.peer == (msg.get_srcSystem(),
                                                                msg.get_srcComponent())
                and getattr(msg, "mission_type", 0) == u.mission_type):
            self.upload = None  # the ground station cancelled the upload

    def _h_mission_request_list(self, msg) -> None:
        if not self._for_me(msg):
            return
        mtype = getattr(msg, "mission_type", 0)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in mp.MISSION_TYPES:
            self._mack(peer, mp.MAV_MISSION_UNSUPPORTED, mtype)
            return
        self.mav.mission_count_send(peer[0], peer[1], len(self.store.plans[mtype]), mtype)

    def _h_mission_request_int(self, msg) -> None:
        self._send_item(msg, legacy=False)

    def _h_mission_request(self, msg) -> None:
        self._send_item(msg, legacy=True)

    def _send_item(self, msg, legacy: bool) -> None:
        if not self._for_me(msg):
            return
        mtype = getattr(msg, "mission_type", 0)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in mp.MISSION_TYPES:
            self._mack(peer, mp.MAV_MISSION_UNSUPPORTED, mtype)
            return
        plan = self.store.plans[mtype]
        if not 0 <= msg.seq < len(plan):
            self._mack(peer, mp.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = plan[msg.seq]
        args = (peer[0], peer[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4)
        if legacy:
            geo = it.frame in mp.GEO_FRAMES
            self.mav.mission_item_send(*args, it.x / 1e7 if geo else float(it.x),
                                       it.y / 1e7 if geo else float(it.y), it.z, mtype)
        else:
            self.mav.mission_item_int_send(*args, it.x, it.y, it.z, mtype)

    def _h_mission_clear_all(self, msg) -> None:
        if not self._for_me(msg):
            return
        mtype = getattr(msg, "mission_type", 0)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in mp.MISSION_TYPES and mtype != mp.MAV_MISSION_TYPE_ALL:
            self._mack(peer, mp.MAV_MISSION_UNSUPPORTED, mtype)
            return
        types = mp.MISSION_TYPES if mtype == mp.MAV_MISSION_TYPE_ALL else (mtype,)
        for t in types:
            self._replace_plan(t, [])
        self._mack(peer, mp.MAV_MISSION_ACCEPTED, mtype)

    # ---- FTP: not implemented, say so ---------------------------------------------------
    def _h_file_transfer_protocol(self, msg) -> None:
        if msg.target_system not in (0, self.cfg.sysid):
            return
        req = bytes(msg.payload)
        seq = struct.unpack_from("<H", req, 0)[0] if len(req) >= 2 else 0
        session = req[2] if len(req) > 2 else 0
        opcode = req[3] if len(req) > 3 else 0
        # header: seq, session, opcode=NAK(129), size=1, req_opcode, burst_complete, padding,
        # offset; data[0] = FTP error code UnknownCommand (7)
        nak = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, 129, 1, opcode, 0, 0, 0)
        payload = list(nak + bytes([7])) + [0] * (251 - len(nak) - 1)
        self.counters["ftp_naks"] += 1
        self.mav.file_transfer_protocol_send(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                             payload)

    def _h_request_data_stream(self, msg) -> None:
        """Legacy stream requests (MAVProxy sends them): honoured as "all streams on/off"."""
        return None

    # ---- stats -------------------------------------------------------------------------
    def _report_rejects(self) -> None:
        n = self.mav.signing.reject_count
        if n != self._last_reject_report and self._wall >= self._next_reject_report:
            self._last_reject_report = n
            self._next_reject_report = self._wall + 2.0  # at most every 2 s of wall time
            self._statustext(4, f"Signing: {n} packets rejected")

    def stats(self) -> dict:
        """Counters a test can assert on (read from another thread: a snapshot)."""
        sig = self.mav.signing if getattr(self, "mav", None) else None
        ls = self._link.stats if self._link else None
        return {
            **self.counters,
            "sim_time_s": self.sim_t,
            "steps": self.steps,
            "armed": self.armed,
            "mode": self.mode_names.get(self.custom_mode, str(self.custom_mode)),
            "mission_items": len(self.store.plans[0]),
            "fence_items": len(self.store.plans[1]),
            "rally_items": len(self.store.plans[2]),
            "mission_current": self.mission_current,
            "mission_state": self.mission_state,
            "items_reached": len(self.reached),
            "signing_rejected": sig.reject_count if sig is not None else 0,
            "signing_good": sig.goodsig_count if sig is not None else 0,
            "tx_datagrams": ls.tx_datagrams if ls else 0,
            "tx_lost": ls.tx_lost if ls else 0,
            "rx_datagrams": ls.rx_datagrams if ls else 0,
            "rx_lost": ls.rx_lost if ls else 0,
            "error": repr(self._error) if self._error else None,
        }

    def wait_for(self, predicate: Callable[[SitlVehicle], bool], timeout_s: float) -> bool:
        """Poll ``predicate(self)`` until true or the deadline (for tests)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate(self):
                return True
            if self._thread is not None and not self._thread.is_alive():
                return predicate(self)
            self._stop.wait(0.01)
        return predicate(self)


def _param_name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


_HANDLERS = {
    "COMMAND_LONG": SitlVehicle._h_command_long,
    "COMMAND_INT": SitlVehicle._h_command_int,
    "SET_MODE": SitlVehicle._h_set_mode,
    "SET_POSITION_TARGET_GLOBAL_INT": SitlVehicle._h_set_position_target_global_int,
    "PARAM_REQUEST_LIST": SitlVehicle._h_param_request_list,
    "PARAM_REQUEST_READ": SitlVehicle._h_param_request_read,
    "PARAM_SET": SitlVehicle._h_param_set,
    "MISSION_COUNT": SitlVehicle._h_mission_count,
    "MISSION_ITEM_INT": SitlVehicle._h_mission_item_int,
    "MISSION_ITEM": SitlVehicle._h_mission_item,
    "MISSION_ACK": SitlVehicle._h_mission_ack,
    "MISSION_REQUEST_LIST": SitlVehicle._h_mission_request_list,
    "MISSION_REQUEST_INT": SitlVehicle._h_mission_request_int,
    "MISSION_REQUEST": SitlVehicle._h_mission_request,
    "MISSION_CLEAR_ALL": SitlVehicle._h_mission_clear_all,
    "MISSION_SET_CURRENT": SitlVehicle._h_mission_set_current,
    "FILE_TRANSFER_PROTOCOL": SitlVehicle._h_file_transfer_protocol,
    "REQUEST_DATA_STREAM": SitlVehicle._h_request_data_stream,
}

__all__ = ["LinkError", "SitlConfig", "SitlVehicle"]


def world_navigator(mission_path, frame: LocalFrame, sensor_range_m: float = 0.5):
    """``--world``: TangentBug with a ``sensor_range_m`` range sensor against every obstacle
    (known and unknown) of a mission file, projected into the SITL's local ``frame``."""
    import numpy as np
    import shapely

    from protean_mav.geo import load_mission
    from protean_mav.sim.sensor import RangeSensor
    from protean_mav.sim.tangentbug import TangentBug
    from protean_mav.sim.world import Obstacle, World

    geo = load_mission(mission_path)
    if not geo.obstacles:
        raise MissionInputError(f"--world {mission_path}: the mission has no obstacle")

    def enu(lonlat):
        return np.column_stack(frame.to_enu(lonlat[:, 0], lonlat[:, 1]))

    world = World(Obstacle(o.name, shapely.transform(o.geometry, enu), o.known)
                  for o in geo.obstacles)
    try:
        return TangentBug(RangeSensor(world, radius_m=sensor_range_m))
    except ValueError as exc:  # a sensor range TangentBug cannot work with
        raise MissionInputError(f"--sensor-range-m {sensor_range_m:g}: {exc}") from None
