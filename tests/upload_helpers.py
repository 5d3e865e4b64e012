"""Peers for the uploader's tests: MAVSDK as the autopilot, and the mission server with faults.

MAVSDK (``MissionRawServer`` in the autopilot role) is the independent judge of what
arrived. ``ScriptedVehicle`` exists only for behaviours MAVSDK cannot be made to show: a
vehicle that never answers, runs out of room (NO_SPACE) or drops the link halfway, asks
with the legacy MISSION_REQUEST, or asks out of order. It is the project's own server state
machine (the SITL's) behind a socket, with fault hooks, not a second implementation.
"""

from __future__ import annotations

import os
import random
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

os.environ["MAVLINK20"] = "1"

from protean_mav.cli import main as cli_main  # noqa: E402
from protean_mav.mavlink.mission_protocol.constants import MAV_MISSION_ACCEPTED  # noqa: E402
from protean_mav.mavlink.mission_protocol.server import ACK_REPEATS, MissionServer  # noqa: E402
from protean_mav.mavlink.mission_protocol.timer import RoundTripTimer  # noqa: E402
from protean_mav.mission.items import MissionItem, deg_to_e7  # noqa: E402
from protean_mav.mission.mavlink_enums import (  # noqa: E402
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
)

REPO = Path(__file__).resolve().parents[1]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def sample_items(n: int, *, copter: bool = False, seed: int = 1) -> list[MissionItem]:
    """n mission items around 47.3977 N 8.5456 E with awkward float params and NaN yaw."""
    rng = random.Random(seed)
    out = []
    for i in range(n):
        cmd = MAV_CMD_NAV_TAKEOFF if (copter and i == 0) else MAV_CMD_NAV_WAYPOINT
        out.append(MissionItem(
            seq=i, frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=cmd,
            current=1 if i == 0 else 0, autocontinue=1,
            param1=0.0, param2=round(rng.uniform(0.3, 2.0), 3), param3=0.0,
            param4=float("nan"),
            x=deg_to_e7(47.3977 + rng.uniform(-0.002, 0.002)),
            y=deg_to_e7(8.5456 + rng.uniform(-0.002, 0.002)),
            z=10.0 + rng.uniform(0, 5) if copter else 0.0,
        ))
    return out


def run_cli(*args: str, timeout_s: float = 60.0, env: dict | None = None):
    """Run ``protean-mav`` as a real subprocess; returns CompletedProcess (text)."""
    e = dict(os.environ)
    e.pop("MAVLINK20", None)  # the tool must select MAVLink 2 itself
    e.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "protean_mav", *args], cwd=REPO, capture_output=True,
        text=True, timeout=timeout_s, env=e,
    )


def plan_campus(out: Path, *args: str) -> Path:
    """`protean-mav plan` of the bundled campus patrol into ``out`` (a new key)."""
    proc = run_cli("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(out),
                   *args)
    assert proc.returncode == 0, proc.stderr
    return out


def stderr_lines(proc) -> list[str]:
    return [ln for ln in proc.stderr.splitlines() if ln.strip()]


# -- MAVSDK in the autopilot role -----------------------------------------------------------


class MavsdkAutopilot:
    """MAVSDK as a vehicle on udpin://127.0.0.1:PORT; records every mission it receives."""

    def __init__(self, port: int | None = None):
        from mavsdk.component_type import ComponentType
        from mavsdk.logging import log_subscribe
        from mavsdk.mavsdk import Configuration, Mavsdk
        from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer

        log_subscribe(lambda *a: True)  # keep MAVSDK's own log out of test output
        self.port = port or free_udp_port()
        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
        result = self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}")
        if int(result) != 0:
            raise RuntimeError(f"MAVSDK could not listen on {self.port}: {result}")
        self.server = MissionRawServer(self.mavsdk.server_component())
        self.missions: list[list] = []
        self._cond = threading.Condition()
        self.server.subscribe_incoming_mission(self._incoming)

    def _incoming(self, result, plan, _ud):
        with self._cond:
            self.missions.append((int(result), list(plan.mission_items)))
            self._cond.notify_all()

    def wait_missions(self, count: int, timeout_s: float = 10.0) -> list:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while len(self.missions) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cond.wait(left)
            return list(self.missions)

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def close(self):
        try:
            self.server.destroy()
        finally:
            self.mavsdk.destroy()


@contextmanager
def mavsdk_autopilot():
    ap = MavsdkAutopilot()
    try:
        yield ap
    finally:
        ap.close()


def as_key(item) -> tuple:
    """MissionItem.key() of a MAVSDK MissionItem (same field set)."""
    return MissionItem(
        seq=item.seq, frame=item.frame, command=item.command, current=item.current,
        autocontinue=item.autocontinue, param1=item.param1, param2=item.param2,
        param3=item.param3, param4=item.param4, x=item.x, y=item.y, z=item.z,
        mission_type=item.mission_type,
    ).key()


# -- the mission server state machine as a vehicle, with fault hooks ------------------------


class ScriptedVehicle(threading.Thread):
    """A minimal vehicle on udpin:127.0.0.1:PORT: the project's mission server state machine
    (``mission_protocol.server.MissionServer``) behind a pymavlink socket, with heartbeats,
    COMMAND_ACKs, and faults injected at the seams:

      "normal"    the server as it is (requests in order, ACK at the end)
      "silent"    heartbeats only, never answers mission messages
      "mute"      no heartbeat, nothing at all
      "no_space"  NO_SPACE for any MISSION_COUNT above ``capacity`` (the server's own rule)
      "drop"      stop answering (and stop heartbeats) after ``drop_after`` requests
      "legacy"    ask with MISSION_REQUEST instead of MISSION_REQUEST_INT
      "shuffle"   ask in random order, some items twice, then ACK
      "lose_ack"  never send an upload's final MISSION_ACK (but answer downloads)
      "deny_speed" like "normal", streams GLOBAL_POSITION_INT (parked at 47.3977, 8.5456)
                  and answers MAV_CMD_DO_CHANGE_SPEED with MAV_RESULT_DENIED

    ``drop_type`` makes "drop" count only the requests of that plan type (mid-fence);
    ``nak=(mission_type, seq, code)`` refuses that item, once, with that MISSION_ACK code;
    ``ardupilot_mission`` stores mission items as they arrive, as ArduPilot does
    (``MissionServer(store_as_received=...)``); ``plans`` is what it holds at the start.
    """

    def __init__(self, behaviour="normal", *, autopilot=12, vehicle_type=10, capacity=1000,
                 drop_after=5, sysid=1, seed=0, signing_key: bytes | None = None,
                 drop_type: int | None = None, nak: tuple[int, int, int] | None = None,
                 ardupilot_mission: bool = False, plans: dict | None = None,
                 custom_mode: int | None = None):
        super().__init__(daemon=True)
        from pymavlink import mavutil

        self.port = free_udp_port()
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.port}",
                                               source_system=sysid, source_component=1)
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=None)
        self.behaviour = behaviour
        self.autopilot = autopilot
        self.vehicle_type = vehicle_type
        # the HEARTBEAT's custom mode: "deny_speed" flies its mission (10, a rover's AUTO;
        # out of AUTO the time-keeper commands nothing), the others 0
        self.custom_mode = custom_mode if custom_mode is not None else (
            10 if behaviour == "deny_speed" else 0)
        self.drop_after = drop_after
        self.drop_type = drop_type
        rng = random.Random(seed)

        def shuffled(n):
            order = list(range(n))
            rng.shuffle(order)
            return order + rng.sample(range(n), k=min(n, 5))

        self.server = MissionServer(
            (sysid, 1), capacity=capacity,
            timer=RoundTripTimer(floor_s=0.1, ceiling_s=0.4, initial_s=0.1, backoff_after=None),
            request_order=shuffled if behaviour == "shuffle" else None,
            legacy_requests=behaviour == "legacy",
            ack_repeats=0 if behaviour == "lose_ack" else ACK_REPEATS,
            check_item=_refusing(nak),
            **({"store_as_received": frozenset({0})} if ardupilot_mission else {}))
        for mtype, items in (plans or {}).items():
            self.server.replace(mtype, list(items))
        self.requests = 0  # requests sent
        self.counts_seen: list[int] = []
        self.commands: list[int] = []
        self._halt = threading.Event()
        self._peer_known = False

    @property
    def stored(self) -> dict[int, list[MissionItem]]:
        return self.server.store.plans

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def stop(self):
        self._halt.set()
        self.join(timeout=5)
        self.conn.close()

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def _dropped(self) -> bool:
        return self.behaviour == "drop" and self.requests >= self.drop_after

    def _answers(self) -> bool:
        return self.behaviour not in ("silent", "mute") and not self._dropped()

    def _send(self, msgs) -> None:
        for m in msgs:
            t = m.get_type()
            if (self.behaviour == "lose_ack" and t == "MISSION_ACK"
                    and m.type == MAV_MISSION_ACCEPTED):
                continue
            if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                if self._dropped():
                    continue
                if self.drop_type is None or m.mission_type == self.drop_type:
                    self.requests += 1
            self.conn.mav.send(m)

    def run(self):
        next_hb = next_fix = 0.0
        t0 = time.monotonic()
        while not self._halt.is_set():
            now = time.monotonic()
            if self.behaviour == "deny_speed" and self._peer_known and now >= next_fix:
                next_fix = now + 0.1
                self.conn.mav.global_position_int_send(int((now - t0) * 1000), 473977000,
                                                       85456000, 0, 0, 0, 0, 0, 0)
            if now >= next_hb:
                if self._peer_known and self.behaviour != "mute" and not self._dropped():
                    self.conn.mav.heartbeat_send(self.vehicle_type, self.autopilot, 0,
                                                 self.custom_mode, 0)
                next_hb = now + 0.5
            due = self.server.next_due()
            wait_s = 0.05 if due is None else min(0.05, max(0.0, due - now))
            m = self.conn.recv_match(blocking=True, timeout=wait_s)
            now = time.monotonic()
            if m is not None and m.get_type() != "BAD_DATA":
                self._peer_known = True
                if self._answers():
                    self._message(m, now)
            if self._answers():
                self._send(self.server.poll(now))

    def _message(self, m, now: float) -> None:
        t = m.get_type()
        if t == "MISSION_COUNT":
            self.counts_seen.append(m.count)
        elif t == "COMMAND_LONG":
            self.commands.append(m.command)
            result = 2 if self.behaviour == "deny_speed" and m.command == 178 else 0
            self.conn.mav.command_ack_send(m.command, result, 0, 0, m.get_srcSystem(),
                                           m.get_srcComponent())
        self._send(self.server.feed(m, now))


def _refusing(nak):
    """A MissionServer ``check_item`` refusing item ``seq`` of ``mission_type`` with
    ``code`` the first time it arrives (a vehicle's NAK of one item of the new plan; the
    old plan written back later is accepted), accepting everything else."""
    pending = [nak]

    def check(item, mission_type):
        if pending[0] is not None and (mission_type, item.seq) == pending[0][:2]:
            code, pending[0] = pending[0][2], None
            return code
        return 0
    return check


# -- the project's SITL stand-in (protean-sitl) as a subprocess -------------------------------


class Sitl:
    """``protean-sitl`` on an ephemeral udpin port; ``url`` is the uploader's side."""

    def __init__(self, *args: str, startup_timeout_s: float = 20.0):
        import select

        e = dict(os.environ)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "protean_mav.sitl", "--connect", "udpin:127.0.0.1:0", *args],
            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=e,
        )
        deadline = time.monotonic() + startup_timeout_s
        line = ""
        while not line.endswith("\n"):
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None:
                err = self.proc.stderr.read() if self.proc.poll() is not None else ""
                self.close()
                raise RuntimeError(f"protean-sitl did not start: {line!r} {err}")
            ready, _, _ = select.select([self.proc.stdout], [], [], left)
            if ready:
                ch = self.proc.stdout.readline()
                if not ch:
                    continue
                line += ch
        if not line.startswith("listening on "):
            self.close()
            raise RuntimeError(f"unexpected protean-sitl banner {line!r}")
        self.port = int(line.rsplit(":", 1)[1])

    @property
    def url(self) -> str:
        return f"udpout:127.0.0.1:{self.port}"

    def close(self) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        out = self.proc.stdout.read() if self.proc.stdout and not self.proc.stdout.closed else ""
        for f in (self.proc.stdout, self.proc.stderr):
            if f:
                f.close()
        return out

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def stored_mission(url):
    """Read the vehicle's mission back with a fresh client (independent of the upload)."""
    import time

    from protean_mav.mavlink.autopilot import find_autopilot
    from protean_mav.mavlink.link import open_link
    from protean_mav.mavlink.mission_client import MissionClient

    with open_link(url) as link:
        v = find_autopilot(link, timeout_s=10)
        return MissionClient(link, v, deadline=time.monotonic() + 60).download()


# consecutive lossy uploads per test: 10 in the suite; `python -m bench.bench_suite_soaks
# lossy-uploads` runs the 20 (and more) the transfer issues asked for (PROTEAN_MAV_LOSSY_RUNS)
LOSSY_RUNS = int(os.environ.get("PROTEAN_MAV_LOSSY_RUNS", "10"))


def consecutive_lossy_runs(capsys, outdir, items, *, seed: int, via: str, said: str,
                           runs: int = LOSSY_RUNS):
    """``runs`` (LOSSY_RUNS) consecutive `upload --verify --via VIA` on one SITL losing 20 % each way; each
    must print ``said`` and verify; then the stored mission, read by a fresh client, must
    be the plan bit for bit (item 0 is home on the ArduPilot flavour). Returns it."""
    with Sitl("--loss", "0.2", "--seed", str(seed)) as sitl:
        for run in range(runs):
            rc = cli_main(["upload", str(outdir), "--connect", sitl.url, "--verify",
                           "--timeout", "90", "--via", via])
            out, err = capsys.readouterr()
            assert rc == 0, f"run {run}: {err}"
            assert said in out
            assert f"verified: the vehicle holds exactly the planned {len(items) + 1} items" \
                in out
        stored = stored_mission(sitl.url)
    assert len(stored) == len(items) + 1
    assert [s.key()[1:] for s in stored[1:]] == [i.key()[1:] for i in items]
    return stored
