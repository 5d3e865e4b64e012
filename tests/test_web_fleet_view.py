"""The command post's view of a fleet's route (web/fleet_view.py), pure: gaps ahead and
behind along a 240 m square, and the idlest point: seeded from a timetable, then moved by
telemetry alone (a vehicle that stops leaves its stretch growing idle)."""

from __future__ import annotations

import numpy as np
import pytest

from protean_mav.mission.frame import LocalFrame
from protean_mav.web.fleet_view import RouteWatch

SQUARE = np.array([[0, 0], [60, 0], [60, 60], [0, 60], [0, 0]], dtype=float)
LAP_S = 120.0


def _at(arc_m: np.ndarray) -> np.ndarray:
    cum = np.array([0.0, 60, 120, 180, 240])
    s = np.mod(arc_m, 240.0)
    return np.stack([np.interp(s, cum, SQUARE[:, 0]), np.interp(s, cum, SQUARE[:, 1])], -1)


@pytest.fixture
def watch():
    frame = LocalFrame(8.54, 47.39)
    # a slow first side (a zig-zag there): half the lap's time for a quarter of its length
    return RouteWatch(SQUARE, frame, LAP_S,
                      lambda a: np.interp(np.mod(a, 240.0), [0, 60, 240], [0, 60, 120]))


def latlon(watch, e, n):
    lon, lat = watch.frame.to_lonlat(np.array([e]), np.array([n]))
    return float(lat[0]), float(lon[0])


def test_gaps_ahead_and_behind_add_up_to_the_route_and_the_lap(watch):
    pos = {1: latlon(watch, 30, 0), 2: latlon(watch, 60, 30), 3: latlon(watch, 0, 30)}
    g = watch.gaps(pos)
    assert g[1]["gap_ahead_m"] == pytest.approx(60, abs=0.1)  # 30 m on, 30 m up
    assert g[2]["gap_ahead_m"] == pytest.approx(120, abs=0.1)
    assert g[3]["gap_ahead_m"] == pytest.approx(60, abs=0.1)  # across the first vertex
    assert g[2]["gap_behind_m"] == g[1]["gap_ahead_m"]
    assert sum(v["gap_ahead_m"] for v in g.values()) == pytest.approx(240, abs=0.2)
    # seconds of the timetable: arc 30 m -> 30 s, arc 90 m -> 70 s
    assert g[1]["gap_ahead_s"] == pytest.approx(40, abs=0.1)
    assert sum(v["gap_ahead_s"] for v in g.values()) == pytest.approx(LAP_S, abs=0.2)
    one = watch.gaps({1: pos[1]})
    assert one[1]["gap_ahead_m"] is None and one[1]["arc_m"] == pytest.approx(30, abs=0.1)


def test_idlest_point_from_the_timetable_then_from_telemetry(watch):
    assert watch.idlest(10.0) is None  # nothing known yet

    def two_vehicles(t):  # half a lap apart, 2 m/s
        t = np.atleast_1d(t)
        return np.stack([_at(2.0 * t), _at(2.0 * t + 120.0)])

    watch.seed(two_vehicles, 200.0)
    idle = watch.idlest(200.0)
    # the longest idle points are just ahead of each vehicle, out of its sensor range:
    # last seen half a lap (60 s) ago less the 2 x 5 m of sensor circle at 2 m/s
    assert idle["idle_s"] == pytest.approx(55.0, abs=1.5)
    ahead = {float(np.mod(2.0 * 200.0, 240.0)), float(np.mod(2.0 * 200.0 + 120.0, 240.0))}
    assert min(abs(idle["arc_m"] - a) for a in ahead) < 8.0, idle
    # from now on only telemetry: vehicle at arc 160 stops there, the other flies on
    for t in np.arange(200.5, 260.0, 0.5):
        watch.visit(t, *latlon(watch, *_at(np.array([2.0 * t + 120.0]))[0]))
        watch.visit(t, *latlon(watch, *_at(np.array([160.0]))[0]))
    idle = watch.idlest(260.0)
    # the stretch ahead of the stopped vehicle (arc 165 on) was last seen by the other
    # one, which passed arc 165 at t = 142.5 s: idle 260 - 142.5 - 2.5 s there
    assert idle["idle_s"] == pytest.approx(115.0, abs=2.0), idle
    assert idle["arc_m"] == pytest.approx(166.0, abs=4.0), idle
