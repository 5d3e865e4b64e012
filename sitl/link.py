"""The vehicle's UDP endpoint, with the link faults a field radio has (loss, latency,
duplication, a bandwidth cap), reproducible from a seed.

URLs follow pymavlink's syntax: ``udpin:HOST:PORT`` (also ``udp:``) listens and answers
whoever talks to it; ``udpout:HOST:PORT`` sends to a ground station (as PX4's SITL does)
from an ephemeral local port. Port 0 in ``udpin`` binds an ephemeral port (see ``port``).

The socket is our own (not ``mavutil``'s) because the faults sit between the socket and the
MAVLink parser: every datagram is dropped, delayed or duplicated here before pymavlink sees
it, and outgoing bytes wait in a queue released at the configured baud rate.
"""

from __future__ import annotations

import heapq
import random
import socket
from dataclasses import dataclass, field

from protean_mav.errors import LinkError

MAX_PEERS = 16
PEER_TIMEOUT_S = 30.0
#: Outgoing backlog a telemetry radio buffers before it drops (seconds of air time).
MAX_BACKLOG_S = 2.0
RECV_BURST = 512  # datagrams read per poll, so a flood cannot starve the physics


@dataclass(frozen=True)
class Endpoint:
    mode: str  # "udpin" or "udpout"
    host: str
    port: int

    @classmethod
    def parse(cls, url: str) -> Endpoint:
        kind, sep, rest = url.partition(":")
        host, sep2, port_s = rest.rpartition(":")
        if not sep or not sep2 or kind not in ("udpin", "udp", "udpout"):
            raise LinkError(f"endpoint {url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
        try:
            port = int(port_s)
        except ValueError:
            raise LinkError(f"endpoint {url!r}: port {port_s!r} is not a number") from None
        if not 0 <= port <= 65535 or (kind == "udpout" and port == 0):
            raise LinkError(f"endpoint {url!r}: port {port} out of range")
        return cls("udpout" if kind == "udpout" else "udpin", host or "0.0.0.0", port)


@dataclass
class LinkFaults:
    loss: float = 0.0  # probability a datagram is lost, each direction
    latency_ms: float = 0.0  # one-way delay, each direction
    duplicate: float = 0.0  # probability a datagram arrives twice, each direction
    baud: int = 0  # outgoing bandwidth cap (bits/s, 10 bits per byte); 0 = unlimited
    seed: int = 0

    def __post_init__(self):
        for name in ("loss", "duplicate"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise LinkError(f"--{name} must be a probability in [0, 1], got {v}")
        if self.latency_ms < 0:
            raise LinkError(f"--latency-ms must be >= 0, got {self.latency_ms}")
        if self.baud < 0:
            raise LinkError(f"--baud must be >= 0, got {self.baud}")


@dataclass
class LinkStats:
    rx_datagrams: int = 0
    rx_lost: int = 0  # dropped by the simulated loss
    tx_datagrams: int = 0
    tx_lost: int = 0
    tx_overflow: int = 0  # dropped because the radio backlog was full
    tx_bytes: int = 0
    #: Bytes on the air by MAVLink message id: what the vehicle's radio transmitted (lost
    #: frames too, before the backlog check) and what reached its antenna (lost ones too).
    tx_air: dict[int, list[int]] = field(default_factory=dict)  # id -> [frames, bytes]
    rx_air: dict[int, list[int]] = field(default_factory=dict)
    peers: list = field(default_factory=list)


def tally_frames(data: bytes, into: dict[int, list[int]]) -> None:
    """Add each MAVLink frame of a datagram to ``into`` (message id -> [frames, bytes]), read from
    the frame headers (v2: 0xFD, 10-byte header, 2 CRC, 13 more when signed; v1: 0xFE,
    6-byte header, 2 CRC). Bytes that are no frame count under id -1."""
    i, n = 0, len(data)
    while i < n:
        b = data[i]
        if b == 0xFD and i + 10 <= n:
            size = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        elif b == 0xFE and i + 6 <= n:
            size, msgid = 8 + data[i + 1], data[i + 5]
        else:
            into.setdefault(-1, [0, 0])[1] += n - i
            return
        size = min(size, n - i)
        tally = into.setdefault(msgid, [0, 0])
        tally[0] += 1
        tally[1] += size
        i += size


def tally_by_name(by_id: dict[int, list[int]], mavlink_map) -> dict[str, list[int]]:
    """``tally_frames``' counts by message name (pymavlink's ``mavlink_map``: id -> class); a
    copy, as the loop thread goes on counting."""
    out: dict[str, list[int]] = {}
    for msgid, (frames, size) in list(by_id.items()):
        cls = mavlink_map.get(msgid)
        name = cls.msgname if cls is not None else ("(not a frame)" if msgid < 0 else str(msgid))
        tally = out.setdefault(name, [0, 0])
        tally[0] += frames
        tally[1] += size
    return out

class UdpLink:
    """A non-blocking UDP socket plus fault injection; ``poll`` and ``flush`` are driven by
    the vehicle's loop with the wall-clock time (``time.monotonic()``)."""

    def __init__(self, endpoint: Endpoint, faults: LinkFaults | None = None):
        self.endpoint = endpoint
        self.faults = faults or LinkFaults()
        self._rng = random.Random(self.faults.seed)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if endpoint.mode == "udpin":
                self._sock.bind((endpoint.host, endpoint.port))
            else:
                self._sock.bind(("0.0.0.0", 0))
                self._fixed_peer = (socket.gethostbyname(endpoint.host), endpoint.port)
        except OSError as exc:
            self._sock.close()
            raise LinkError(f"cannot open {endpoint.mode}:{endpoint.host}:{endpoint.port}: "
                            f"{exc.strerror or exc}") from None
        self._sock.setblocking(False)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self._peers: dict[tuple, float] = {}
        self._rxq: list[tuple[float, int, bytes, tuple]] = []  # delayed incoming (heap)
        self._txq: list[tuple[float, int, bytes, tuple]] = []  # scheduled outgoing (heap)
        self._n = 0
        self._tx_free_at = 0.0
        self.stats = LinkStats()

    # ---- addresses ---------------------------------------------------------------------
    @property
    def port(self) -> int:
        return self._sock.getsockname()[1]

    @property
    def host(self) -> str:
        return self._sock.getsockname()[0]

    def fileno(self) -> int:
        return self._sock.fileno()

    def accept_peer(self, addr: tuple, now: float) -> None:
        """Answer ``addr`` from now on (udpin learns its ground stations from accepted
        packets only, so a sender whose packets are rejected is never answered)."""
        if self.endpoint.mode != "udpin":
            return
        if addr not in self._peers and len(self._peers) >= MAX_PEERS:
            oldest = min(self._peers, key=lambda a: self._peers[a])
            del self._peers[oldest]
        self._peers[addr] = now

    def peers(self, now: float) -> list[tuple]:
        if self.endpoint.mode == "udpout":
            return [self._fixed_peer]
        for a in [a for a, t in self._peers.items() if now - t > PEER_TIMEOUT_S]:
            del self._peers[a]
        return list(self._peers)

    # ---- receive -----------------------------------------------------------------------
    def poll(self, now: float) -> list[tuple[bytes, tuple]]:
        """Datagrams due now: read the socket, apply loss/duplication/latency."""
        f = self.faults
        delay = f.latency_ms / 1000.0
        for _ in range(RECV_BURST):
            try:
                data, addr = self._sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable reported on a later recv
                continue
            self.stats.rx_datagrams += 1
            tally_frames(data, self.stats.rx_air)
            copies = 1
            if f.loss and self._rng.random() < f.loss:
                self.stats.rx_lost += 1
                copies = 0
            elif f.duplicate and self._rng.random() < f.duplicate:
                copies = 2
            for _c in range(copies):
                self._n += 1
                heapq.heappush(self._rxq, (now + delay, self._n, data, addr))
        out = []
        while self._rxq and self._rxq[0][0] <= now:
            _, _, data, addr = heapq.heappop(self._rxq)
            out.append((data, addr))
        return out

    # ---- send --------------------------------------------------------------------------
    def send(self, data: bytes, now: float) -> None:
        """Queue one MAVLink frame for every peer, through the faults.

        The radio transmits a frame once and every ground station in range hears it, so
        the frame's air time at ``baud`` is charged once, not once a peer: charged a peer,
        a ground station that had just left (its address is kept PEER_TIMEOUT_S) halved
        the next one's bandwidth, and a 301-item mission read took 17.5 s instead of 7.1.
        Loss and duplication stay per peer (each receiver has its own reception); a
        duplicate is a second transmission and is charged again."""
        f = self.faults
        peers = self.peers(now)
        if not peers:
            return
        tally_frames(data, self.stats.tx_air)
        first = self._on_air(data, now)
        for addr in peers:
            if f.loss and self._rng.random() < f.loss:
                self.stats.tx_lost += 1
                continue
            copies = 2 if (f.duplicate and self._rng.random() < f.duplicate) else 1
            for c in range(copies):
                at = first if c == 0 else self._on_air(data, now)
                if at is None:
                    self.stats.tx_overflow += 1
                elif at <= now and not self._txq:
                    self._sendto(data, addr)
                else:
                    self._n += 1
                    heapq.heappush(self._txq, (at, self._n, data, addr))

    def _on_air(self, data: bytes, now: float) -> float | None:
        """When one transmission of ``data`` reaches the ground (None: the backlog is full
        and the radio drops it)."""
        f = self.faults
        if not f.baud:
            return now + f.latency_ms / 1000.0
        start = max(self._tx_free_at, now)
        if start - now > MAX_BACKLOG_S:
            return None
        self._tx_free_at = start + len(data) * 10.0 / f.baud
        return self._tx_free_at + f.latency_ms / 1000.0

    def flush(self, now: float) -> None:
        while self._txq and self._txq[0][0] <= now:
            _, _, data, addr = heapq.heappop(self._txq)
            self._sendto(data, addr)

    def _sendto(self, data: bytes, addr: tuple) -> None:
        try:
            self._sock.sendto(data, addr)
            self.stats.tx_datagrams += 1
            self.stats.tx_bytes += len(data)
        except OSError:  # full buffer or unreachable peer: a lost datagram, like radio
            self.stats.tx_lost += 1

    def next_due(self) -> float | None:
        """Wall time of the next delayed datagram, either direction."""
        times = [q[0][0] for q in (self._rxq, self._txq) if q]
        return min(times) if times else None

    def close(self) -> None:
        self._sock.close()
