"""Independent judges of a SITL flight shared by the flight tests: a pymavlink ground
station that reads (or sets) one parameter, and the replay error of a flown track."""

from __future__ import annotations

import os
import time

from protean_mav.mission.frame import LocalFrame
from protean_mav.planning.replay import Replay
from protean_mav.planning.track_vs_plan import replay_error


def error(planned, flown, from_s=0.0):
    """The key's replay against the flown track (tests/test_keeper_sitl.py's measure)."""
    frame = LocalFrame(*planned.home_lonlat)
    return replay_error(Replay(planned), frame, flown.t_s, flown.lat_deg, flown.lon_deg,
                        flown.speed_mps, from_s=from_s, alt_m=flown.alt_m)


def read_param(port: int, name: str) -> float:
    """An independent pymavlink ground station reads one parameter."""
    return _param(port, name, None)


def set_param(port: int, name: str, value: float) -> None:
    """An independent pymavlink ground station sets one parameter and sees it set."""
    _param(port, name, value)


def _param(port: int, name: str, value: float | None) -> float:
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=251)
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            if value is None:
                m.mav.param_request_read_send(1, 1, name.encode(), -1)
            else:
                m.mav.param_set_send(1, 1, name.encode(), value, 9)  # MAV_PARAM_TYPE_REAL32
            p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if p is not None and p.param_id == name and value in (None, p.param_value):
                return float(p.param_value)
        raise AssertionError(f"no PARAM_VALUE for {name}" + ("" if value is None
                                                             else f" of {value}"))
    finally:
        m.close()
