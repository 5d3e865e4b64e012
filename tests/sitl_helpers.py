"""Shared helpers for the SITL tests: start the vehicle, build missions, a pymavlink GCS."""

from __future__ import annotations

import math
import os
import time
from contextlib import contextmanager

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

if not mavutil.mavlink.__name__.startswith("pymavlink.dialects.v20."):
    # mavutil was imported (by whoever came first in this process) before MAVLINK20 was
    # set: it speaks MAVLink 1, which cannot sign. Reload its dialect as MAVLink 2.
    mavutil.set_dialect(mavutil.current_dialect)

from dataclasses import replace  # noqa: E402

from protean_mav.mavlink.mission_protocol.client import Download, Upload  # noqa: E402
from protean_mav.mavlink.mission_protocol.timer import RoundTripTimer  # noqa: E402
from protean_mav.mission.frame import LocalFrame  # noqa: E402
from protean_mav.mission.items import MissionItem, deg_to_e7  # noqa: E402
from protean_mav.mission.mavlink_enums import (  # noqa: E402
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_INT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    MAV_FRAME_MISSION,
)

HOME = (47.397742, 8.545594, 488.0)


def zigzag_mission(n_items: int, *, copter: bool, spacing_m: float = 4.0,
                   speed_mps: float = 9.0, home=HOME) -> list[MissionItem]:
    """Item 0 home, then (copter) a takeoff, a speed change, and waypoints in a gentle
    zig-zag heading east, ``spacing_m`` apart, ``n_items`` in all."""
    lat0, lon0, alt0 = home
    frame = LocalFrame(lon0, lat0)
    items = [MissionItem(0, MAV_FRAME_GLOBAL_INT, MAV_CMD_NAV_WAYPOINT, current=1,
                         x=deg_to_e7(lat0),
                         y=deg_to_e7(lon0), z=alt0)]
    if copter:
        items.append(MissionItem(1, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV_CMD_NAV_TAKEOFF,
                                 x=deg_to_e7(lat0), y=deg_to_e7(lon0), z=10.0))
    items.append(MissionItem(len(items), MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED,
                             param1=1.0, param2=speed_mps, param3=-1.0))
    k = 0
    while len(items) < n_items:
        k += 1
        e = k * spacing_m * math.cos(math.radians(10))
        n = (spacing_m * 0.17) if k % 2 else 0.0
        lon, lat = frame.to_lonlat(e, n)
        items.append(MissionItem(len(items), MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 MAV_CMD_NAV_WAYPOINT, param2=1.0, x=deg_to_e7(float(lat)),
                                 y=deg_to_e7(float(lon)), z=10.0 if copter else 0.0))
    return items


@contextmanager
def sitl_process(*args: str, timeout_s: float = 15.0):
    """Run ``python -m protean_mav.sitl --connect udpin:127.0.0.1:0 ...``; yield (proc, port).

    The one SITL launcher of the tests is upload_helpers.Sitl; this keeps the
    (proc, port) form the SITL's own tests use."""
    from upload_helpers import Sitl

    with Sitl(*args, startup_timeout_s=timeout_s) as sitl:
        yield sitl.proc, sitl.port


def gcs(port: int, source_system: int = 255):
    """A pymavlink ground station talking to the SITL at 127.0.0.1:port."""
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=source_system,
                                   source_component=190)
    return m


def wait_heartbeat(m, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                             0, 0, 0)
        hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        if hb is not None and hb.get_srcComponent() == 1:
            return hb
    raise AssertionError("no heartbeat from the SITL")


def recv(m, types, timeout_s: float, cond=None):
    """Next message of ``types`` (satisfying ``cond``) before the deadline, else None."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        msg = m.recv_match(type=types, blocking=True, timeout=min(left, 0.5))
        if msg is not None and (cond is None or cond(msg)):
            return msg


def _mine(m):
    """Replies addressed to this ground station (the vehicle answers every peer it has)."""
    return lambda x: getattr(x, "target_system", 0) in (0, m.mav.srcSystem)


def _drive(m, machine, target, mission_type, timeout_s):
    """Run one of the project's client state machines (mission_protocol.client) over the
    pymavlink connection ``m``: the same client the uploader drives, not a second one."""
    now = time.monotonic()
    transfer = machine(own=(m.mav.srcSystem, m.mav.srcComponent), target=target,
                       mission_type=mission_type,
                       timer=RoundTripTimer(floor_s=0.02, ceiling_s=1.5, initial_s=1.0),
                       deadline=now + timeout_s, last_heard=now)
    for x in transfer.start(now):
        m.mav.send(x)
    while not transfer.done:
        left = transfer.next_due() - time.monotonic()
        msg = m.recv_match(blocking=True, timeout=min(max(left, 0.0), 0.5))
        now = time.monotonic()
        out = transfer.feed(msg, now) if msg is not None and msg.get_type() != "BAD_DATA" else []
        if not transfer.done:
            out += transfer.poll(now)
        for x in out:
            m.mav.send(x)
    return transfer


def upload(m, items, mission_type: int = 0, timeout_s: float = 30.0, target=(1, 1)):
    """Upload with the plain mission protocol, answering the vehicle's requests.
    Returns the MISSION_ACK type."""
    items = [replace(it, mission_type=mission_type) for it in items]
    up = _drive(m, lambda **kw: Upload(items, **kw), target, mission_type, timeout_s)
    if up.error is None:
        return mavutil.mavlink.MAV_MISSION_ACCEPTED
    if up.error.result is not None:
        return up.error.result
    raise AssertionError(f"upload did not finish: {up.error.text}")


def download(m, mission_type: int = 0, timeout_s: float = 30.0, target=(1, 1)):
    """Download with MISSION_REQUEST_LIST / MISSION_REQUEST_INT; returns MissionItems."""
    dl = _drive(m, Download, target, mission_type, timeout_s)
    assert dl.error is None, dl.error.text
    return dl.result


def command(m, cmd: int, *params, timeout_s: float = 5.0, target=(1, 1)):
    p = list(params) + [0.0] * (7 - len(params))
    m.mav.command_long_send(*target, cmd, 0, *p)
    ack = recv(m, "COMMAND_ACK", timeout_s, lambda a: a.command == cmd and _mine(m)(a))
    assert ack is not None, f"no COMMAND_ACK for command {cmd}"
    return ack.result


# ---- an in-process Vehicle stepped by hand (no loop thread) ---------------------------------
def fly(v, sim_s: float) -> None:
    """Step ``v``'s physics for ``sim_s`` simulated seconds."""
    for _ in range(int(round(sim_s / v.setup.dt_s))):
        v.flight.step()


def mission_speed(v) -> float:
    """The speed the mission's follower flies now (it must be flying)."""
    f = v.mission.follower
    assert f is not None and not f.finished
    return f.cruise_mps


def param_set(v, name: str, value: float) -> None:
    """A ground station's PARAM_SET, through the parameter service's own handler."""
    v.params.handlers()["PARAM_SET"](mavutil.mavlink.MAVLink_param_set_message(
        1, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32))
