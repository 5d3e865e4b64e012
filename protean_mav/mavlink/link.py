"""A MAVLink 2 connection from a pymavlink URL, with optional message signing.

URLs follow pymavlink's syntax, which is what MAVProxy and most field tools accept:

* ``udpin:HOST:PORT``  listen (the vehicle or a router sends to us),
* ``udpout:HOST:PORT`` send to a vehicle listening there,
* ``udp:HOST:PORT`` is pymavlink's alias of ``udpin``,
* ``tcp:HOST:PORT`` connect to a TCP server (ArduPilot SITL, mavlink-router),
* ``tcpin:HOST:PORT`` accept one TCP client,
* a serial device (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``, ``COM3``) with ``baud``.

MAVLink 2 is forced (``MAVLINK20=1`` before ``mavutil`` is first imported): signing, the
``mission_type`` extension of the mission messages and 24-bit message ids need it.

``Link`` wraps the pymavlink connection with what the mission client needs: a receive with
a deadline that never busy-waits, our own system/component id, and a signing setup that
rejects unsigned packets from the vehicle when a key is given. Its ``listeners`` see every
message in the order it arrived, whoever reads it (the vehicle's clock is followed so, see
``clock_feed``).
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import select
import sys
import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import LinkError
from ..mission.items import deg_to_e7

# Must be set before pymavlink.mavutil is imported anywhere in this process.
os.environ["MAVLINK20"] = "1"

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = M.MAV_COMP_ID_MISSIONPLANNER  # what ground stations use

_NET_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")
_NET_RE = re.compile(r"^(?P<scheme>[a-z]+):(?P<host>[^:]*):(?P<port>\d+)$")


def mavutil():
    """The pymavlink ``mavutil`` module, imported with MAVLink 2 in force.

    Its dialect is ardupilotmega (common + ArduPilot's messages, every one this tool reads)
    unless MAVLINK_DIALECT says otherwise: mavutil's default, "all", loads seven more
    dialect modules, about 0.2 s of a command's start and more of its exit."""
    os.environ["MAVLINK20"] = "1"
    os.environ.setdefault("MAVLINK_DIALECT", "ardupilotmega")
    _defer("pymavlink.mavexpression")
    from pymavlink import mavutil as _mavutil

    if not _mavutil.mavlink.WIRE_PROTOCOL_VERSION.startswith("2"):
        raise LinkError(
            "pymavlink was loaded with MAVLink 1 before protean-mav could select MAVLink 2; "
            "set MAVLINK20=1 in the environment"
        )
    return _mavutil


def _defer(name: str) -> None:
    """Import module ``name`` lazily (the standard library's ``importlib.util.LazyLoader``):
    it runs when first used. mavutil imports mavexpression (its ``evaluate_expression``,
    for MAVExplorer's graph expressions, which this tool never asks), and mavexpression
    imports numpy through mavextra and quaternion: 0.2-0.4 s of every command that opens a
    link (an FTP upload takes 2 s in all), for nothing."""
    if name in sys.modules:
        return
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
        return
    spec.loader = importlib.util.LazyLoader(spec.loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    parent, _, child = name.rpartition(".")
    if parent:  # `from parent import child` then takes it as it is, without loading it
        setattr(importlib.import_module(parent), child, module)


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection URL."""

    kind: str  # one of _NET_SCHEMES or "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 57600

    def pymavlink_url(self) -> str:
        if self.kind == "serial":
            return self.device
        return f"{self.kind}:{self.host}:{self.port}"

    def mavsdk_url(self) -> str:
        """The same endpoint in MAVSDK's URL syntax (``udpin://``, ``tcpout://``, ``serial://``)."""
        if self.kind == "serial":
            return f"serial://{self.device}:{self.baud}"
        host = self.host or "0.0.0.0"
        scheme = {"udp": "udpin", "udpin": "udpin", "udpout": "udpout", "tcp": "tcpout",
                  "tcpin": "tcpin"}[self.kind]
        return f"{scheme}://{host}:{self.port}"

    def __str__(self) -> str:
        return self.pymavlink_url() + (f" at {self.baud} baud" if self.kind == "serial" else "")


def parse_url(url: str, baud: int | None = None) -> Endpoint:
    """Parse a pymavlink-style connection URL; MissionInputError-free: LinkError on nonsense."""
    url = url.strip()
    m = _NET_RE.match(url)
    if m:
        scheme = m.group("scheme")
        if scheme not in _NET_SCHEMES:
            raise LinkError(
                f"connection {url!r}: unknown scheme {scheme!r} "
                f"(use udpin:, udpout:, tcp:, tcpin: or a serial device)"
            )
        port = int(m.group("port"))
        if not 0 < port < 65536:
            raise LinkError(f"connection {url!r}: port {port} out of range")
        if baud is not None:
            raise LinkError(f"connection {url!r}: --baud applies to serial devices only")
        host = m.group("host")
        if scheme == "udpout" and not host:
            raise LinkError(f"connection {url!r}: udpout needs a host (udpout:HOST:PORT)")
        return Endpoint(kind=scheme, host=host, port=port)
    if ":" in url and not url.startswith("/") and not re.match(r"^COM\d+$", url, re.I):
        # e.g. "serial:/dev/ttyUSB0:57600" is MAVProxy-ish but not pymavlink; be explicit.
        raise LinkError(
            f"connection {url!r} not understood: use udpin:HOST:PORT, udpout:HOST:PORT, "
            f"tcp:HOST:PORT, or a serial device path with --baud"
        )
    if not url:
        raise LinkError("empty connection URL")
    return Endpoint(kind="serial", device=url, baud=baud or 57600)


def _reject_unsigned(_mav, _msg_id) -> bool:
    return False


class Link:
    """One MAVLink 2 connection as a ground station (system 255, component 190 by default).

    ``recv(deadline)`` returns the next message (any sender) or None at the deadline
    (``time.monotonic()`` seconds). Bad-CRC and, with signing, unsigned or wrongly signed
    packets are dropped by pymavlink and counted.
    """

    def __init__(
        self,
        url: str,
        *,
        baud: int | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        signing_key: bytes | None = None,
        link_id: int = 0,
    ):
        self.endpoint = parse_url(url, baud)
        mu = mavutil()
        self._mu = mu
        try:
            kwargs = dict(
                source_system=source_system,
                source_component=source_component,
                autoreconnect=False,
                robust_parsing=True,
            )
            if self.endpoint.kind == "serial":
                kwargs["baud"] = self.endpoint.baud
            if self.endpoint.kind == "tcp":
                kwargs["retries"] = 1
            self.conn = mu.mavlink_connection(self.endpoint.pymavlink_url(), **kwargs)
        except OSError as exc:
            raise LinkError(f"cannot open {self.endpoint}: {exc.strerror or exc}") from None
        except Exception as exc:  # pymavlink raises bare Exceptions for e.g. serial errors
            raise LinkError(f"cannot open {self.endpoint}: {exc}") from None
        self.source_system = source_system
        self.source_component = source_component
        self.mav = self.conn.mav
        self.signed = False
        if signing_key is not None:
            self._setup_signing(signing_key, link_id)
        self._fd = getattr(self.conn, "fd", None)
        self._pending: list = []
        #: called with every message parsed, in arrival order, before any reader gets it
        self.listeners: list = []
        self._poller: select.poll | None = None

    # -- signing -------------------------------------------------------------------------
    def _setup_signing(self, key: bytes, link_id: int) -> None:
        """Sign everything we send; accept only correctly signed packets from the vehicle.

        The timestamp starts at the current time in 10 µs units since 2015-01-01 UTC, as the
        MAVLink signing spec requires (pymavlink computes it when ``initial_timestamp`` is
        None and then keeps it strictly increasing per packet).
        """
        if len(key) != 32:
            raise LinkError("signing key must be 32 bytes")
        self.conn.setup_signing(
            key,
            sign_outgoing=True,
            # Reject every unsigned packet. A callback that always says no (rather than
            # None) makes pymavlink count the rejects, which the error messages use.
            allow_unsigned_callback=_reject_unsigned,
            initial_timestamp=None,
            link_id=link_id,
        )
        self.signed = True

    @property
    def signing_rejects(self) -> int:
        """How many packets signing rejected (unsigned, bad signature, replayed)."""
        sig = getattr(self.mav, "signing", None)
        if sig is None or not self.signed:
            return 0
        return int(getattr(sig, "reject_count", 0))

    # -- what a ground station sends ----------------------------------------------------
    def gcs_heartbeat(self) -> None:
        """A ground station's HEARTBEAT (a udpout vehicle learns our address from it)."""
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def request_message(self, system: int, component: int, msg_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE for message ``msg_id`` (system 0: every vehicle)."""
        self.mav.command_long_send(system, component, M.MAV_CMD_REQUEST_MESSAGE, 0,
                                   msg_id, 0, 0, 0, 0, 0, 0)

    def set_message_interval(self, system: int, component: int, msg_id: int,
                             interval_us: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL, best effort: the answer is not awaited (ArduPilot
        streams positions by default on most links, protean-sitl always does)."""
        self.mav.command_long_send(system, component, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                   msg_id, interval_us, 0, 0, 0, 0, 0)

    # -- I/O -----------------------------------------------------------------------------
    def recv(self, deadline: float):
        """Next parsed message, or None once ``deadline`` (monotonic s) has passed."""
        while True:
            msg = self._next_message()
            if msg is not None:
                return msg
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._wait_readable(min(remaining, 0.1))

    def _next_message(self):
        """One message from what has arrived, without blocking.

        This is ``mavfile.recv_msg`` minus its ``post_message`` bookkeeping (per-message
        statistics this client never reads), which is a measurable share of the per-item
        cost on a fast link: read what the transport has (``mavfile.recv`` keeps
        pymavlink's address learning for udpin) and let pymavlink's parser frame,
        check and (with signing) authenticate it.
        """
        while True:
            if self._pending:
                return self._pending.pop(0)
            try:
                data = self.conn.recv(self.mav.bytes_needed())
            except ConnectionResetError:
                # UDP: ICMP port unreachable from the previous send; the peer isn't there (yet).
                return None
            except OSError as exc:
                raise LinkError(f"link {self.endpoint} failed: {exc.strerror or exc}") from None
            if not data:
                return None
            mav = self.mav
            m = mav.parse_char(data)
            while m is not None:
                if m.get_type() != "BAD_DATA":
                    self._pending.append(m)
                    for f in self.listeners:
                        f(m)
                if mav.buf_len() == 0:
                    break  # nothing left buffered: skip pymavlink's empty re-parse
                m = mav.parse_char(b"")

    def discard_backlog(self) -> int:
        """Drop what has arrived unread (bytes): a link left unread while other vehicles
        were served holds seconds of stale telemetry, which would delay the next answer
        (and at a simulator's speed-up, tens of seconds of its time). Reads raw, without
        parsing; a frame cut in half is dropped by the parser's robust mode."""
        self._pending.clear()
        n = 0
        if self._fd is None:
            return n
        poller = select.poll()
        poller.register(self._fd, select.POLLIN)
        while poller.poll(0):
            try:
                data = self.conn.recv(65535)
            except OSError:
                break
            if not data:
                break
            n += len(data)
        return n

    def fileno(self) -> int | None:
        """The socket's file descriptor, to wait on several links at once (None: a serial
        port without one)."""
        return self._fd

    def _wait_readable(self, timeout_s: float) -> None:
        if self._fd is not None:
            try:
                if self._poller is None:
                    self._poller = select.poll()
                    self._poller.register(self._fd, select.POLLIN)
                self._poller.poll(timeout_s * 1000.0)
                return
            except (OSError, ValueError, AttributeError):
                self._fd = None
        # Serial ports without a selectable fd: poll briefly (pymavlink does the same).
        time.sleep(min(timeout_s, 0.005))

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:  # noqa: BLE001 - closing a dead link must not raise
            pass

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_link(
    url: str,
    *,
    baud: int | None = None,
    signing_key: bytes | None = None,
    source_system: int = GCS_SYSTEM_ID,
    source_component: int = GCS_COMPONENT_ID,
) -> Link:
    """Open a MAVLink 2 ground-station link; LinkError with one clear line on failure."""
    return Link(
        url,
        baud=baud,
        signing_key=signing_key,
        source_system=source_system,
        source_component=source_component,
    )


class GhostVehicle:
    """A second MAVLink vehicle that shows where allies expect the real one to be.

    It has its own system id (default ``autopilot.DEFAULT_GHOST_SYSTEM_ID``, which the
    uploader ignores), sends HEARTBEAT once a second and GLOBAL_POSITION_INT whenever
    ``send_position`` is called, so QGroundControl or MAVProxy draw it as a vehicle.
    """

    def __init__(self, url: str, *, system_id: int, vehicle_type: int = 10):
        self.link = Link(url, source_system=system_id, source_component=1)
        self.system_id = system_id
        self.vehicle_type = vehicle_type
        self._autopilot = M.MAV_AUTOPILOT_GENERIC
        self._t0 = time.monotonic()
        self._next_hb = 0.0
        self.sent_positions = 0

    def tick(self) -> None:
        """Send the 1 Hz heartbeat when due (call often)."""
        now = time.monotonic()
        if now >= self._next_hb:
            # custom mode enabled and armed, so viewers draw it as an active vehicle
            self.link.mav.heartbeat_send(
                self.vehicle_type, self._autopilot,
                M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED, 0,
                M.MAV_STATE_ACTIVE)
            self._next_hb = now + 1.0

    def send_position(self, lat_deg: float, lon_deg: float, alt_amsl_m: float,
                      rel_alt_m: float, heading_deg: float | None = None) -> None:

        self.tick()
        hdg = 65535 if heading_deg is None else int(round(heading_deg % 360.0 * 100)) % 36000
        self.link.mav.global_position_int_send(
            int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF,
            deg_to_e7(lat_deg), deg_to_e7(lon_deg), int(round(alt_amsl_m * 1000)),
            int(round(rel_alt_m * 1000)), 0, 0, 0, hdg)
        self.sent_positions += 1

    def close(self) -> None:
        self.link.close()
