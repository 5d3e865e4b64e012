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

The vehicle is assembled from rooms, one module each, all sharing this one object:

=====================  ===========================================================
``config``             SitlConfig, mode tables, the ``--world`` navigator
``physics``            the loop (wall clock -> simulated steps) and one physics step
``telemetry``          the streams and on-request messages (+ the track row)
``commands``           COMMAND_LONG / COMMAND_INT, GUIDED targets
``modes``              flight modes, arming, the current mission item
``params``             the parameter table and its protocol
``mission_server``     the mission protocol (a driver of mission_protocol.server)
``ftp``                MAVLink FTP: the @MISSION/@FENCE/@RALLY files (mavlink.ftp.server)
``track``              the ``--track`` CSV writer
``link``               UDP with simulated faults (loss, latency, duplicates, baud)
=====================  ===========================================================

This module holds the assembly, the lifecycle (open, start, stop), receiving and
dispatching datagrams, and the counters tests read (``stats``).
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported: MAVLink 2 framing

from pymavlink.dialects.v20 import ardupilotmega as mavlink2  # noqa: E402

from protean_mav.errors import LinkError  # noqa: E402
from protean_mav.mission.frame import LocalFrame  # noqa: E402
from protean_mav.sim.follower import MissionFollower, Mover, ReachedEvent  # noqa: E402
from protean_mav.sim.kinematics import COPTER, ROVER  # noqa: E402

from .commands import CommandsRoom  # noqa: E402
from .config import COPTER_MODES, ROVER_MODES, SitlConfig  # noqa: E402
from .ftp import FtpRoom  # noqa: E402
from .link import Endpoint, LinkFaults, UdpLink  # noqa: E402
from .mission_server import MissionRoom  # noqa: E402
from .modes import ModesRoom  # noqa: E402
from .params import COMMON_PARAMS, COPTER_PARAMS, ROVER_PARAMS, ParamsRoom, ParamTable  # noqa: E402
from .physics import PhysicsRoom  # noqa: E402
from .telemetry import TelemetryRoom  # noqa: E402
from .track import TrackWriter  # noqa: E402

M = mavlink2

#: Messages accepted without a signature on a signed link (MAVLink signing spec: the
#: receiver may accept RADIO_STATUS unsigned, it comes from the radio itself).
UNSIGNED_OK = frozenset({M.MAVLINK_MSG_ID_RADIO_STATUS})


class _Writer:
    """pymavlink writes packed frames to ``file.write``: hand them to the link."""

    def __init__(self, vehicle):
        self.vehicle = vehicle

    def write(self, buf):
        self.vehicle._link.send(bytes(buf), self.vehicle._wall)



class SitlVehicle(PhysicsRoom, TelemetryRoom, CommandsRoom, ModesRoom, ParamsRoom, MissionRoom,
                  FtpRoom):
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
        self.on_reached = on_reached
        self.dt_s = 1.0 / c.physics_hz
        self.sim_t = 0.0
        self.steps = 0
        self.utc_at_boot_s: float | None = None  # set when the loop starts
        self.armed = False
        self.custom_mode = self.modes["HOLD" if self.kind == ROVER else "STABILIZE"]
        self.mission_current = 0
        self.mission_state = 1  # MISSION_STATE_NO_MISSION
        self.follower: MissionFollower | None = None  # AUTO
        self.mode_follower: MissionFollower | None = None  # GUIDED / RTL / LAND
        self.reached: list[ReachedEvent] = []
        self.counters = {"rx_messages": 0, "rx_bad": 0, "rx_unknown": 0, "ftp_naks": 0,
                         "commands": 0, "unsupported_commands": 0}
        self._link: UdpLink | None = None
        self._wall = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._error: BaseException | None = None
        self._track: TrackWriter | None = None
        self._pos_cache = None
        self._pending_once: set[int] = set()
        self._last_reject_report = 0
        self._next_reject_report = 0.0
        self._init_streams()
        self._init_missions()
        self._init_ftp()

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
            self._track = TrackWriter(c.track_path)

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
        if self._track is not None:
            self._track.finish()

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
        self._mission_message(msg, now)  # the mission protocol (and its lost-ACK repeats)
        handler = _HANDLERS.get(mtype)
        if handler is not None:
            handler(self, msg)

    def _for_me(self, msg, comp_field: str = "target_component") -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, comp_field, 0)
        return ts in (0, self.cfg.sysid) and tc in (0, self.cfg.compid)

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
            "mission_rerequests": self.missions.rerequests,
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


_HANDLERS = {
    "COMMAND_LONG": SitlVehicle._h_command_long,
    "COMMAND_INT": SitlVehicle._h_command_int,
    "SET_MODE": SitlVehicle._h_set_mode,
    "SET_POSITION_TARGET_GLOBAL_INT": SitlVehicle._h_set_position_target_global_int,
    "PARAM_REQUEST_LIST": SitlVehicle._h_param_request_list,
    "PARAM_REQUEST_READ": SitlVehicle._h_param_request_read,
    "PARAM_SET": SitlVehicle._h_param_set,
    "MISSION_SET_CURRENT": SitlVehicle._h_mission_set_current,
    "FILE_TRANSFER_PROTOCOL": SitlVehicle._h_file_transfer_protocol,
    "REQUEST_DATA_STREAM": SitlVehicle._h_request_data_stream,
}

__all__ = ["LinkError", "SitlConfig", "SitlVehicle"]
