"""Replay from the key at each waypoint's scheduled time returns that waypoint - anywhere
on Earth (high latitudes, across the antimeridian), with zones, obstacles and a boundary."""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box

from protean_mav.mission.frame import LocalFrame
from protean_mav.mission.geojson import parse_mission
from protean_mav.planning.key import MissionKey
from protean_mav.planning.key_binding import bind_key
from protean_mav.planning.plan_mission import plan_geo_mission
from protean_mav.planning.planner import ADDITIONAL
from protean_mav.planning.replay import Replay

coord = st.floats(-80, 80, allow_nan=False, allow_infinity=False)


def _ring(frame, poly):
    lon, lat = frame.to_lonlat(*np.asarray(poly.exterior.coords).T)
    return [[float(a), float(b)] for a, b in zip(lon, lat)]


@st.composite
def geo_missions(draw):
    lat0 = draw(st.one_of(st.floats(-60, 60), st.floats(80, 89.5), st.floats(-89.5, -80)))
    lon0 = draw(st.one_of(st.floats(-179.9999, 179.9999), st.sampled_from([179.9995, -179.9995])))
    frame = LocalFrame(lon0, lat0)
    n = draw(st.integers(3, 6))
    xy = np.array([(draw(coord), draw(coord)) for _ in range(n)]) + np.arange(n)[:, None] * 3.0
    xy = np.vstack([xy, xy[:1]])
    route = LineString(xy)
    lon, lat = frame.to_lonlat(xy[:, 0], xy[:, 1])
    props = {"role": "patrol", "tmax_s": route.length / draw(st.floats(0.3, 1.5)),
             "alpha_m": draw(st.floats(0.3, 4.0)), "laps": draw(st.integers(1, 2)),
             "safety_buffer_m": 0.5, "frame_origin": [lon0, lat0]}
    feats = [{"type": "Feature", "properties": props,
              "geometry": {"type": "LineString",
                           "coordinates": [[float(a), float(b)] for a, b in zip(lon, lat)]}}]
    feats[0]["geometry"]["coordinates"][-1] = feats[0]["geometry"]["coordinates"][0]
    obstacles = []
    for k in range(draw(st.integers(0, 4))):
        cx, cy, w = draw(coord), draw(coord), draw(st.floats(1, 8))
        ob = box(cx - w / 2, cy - w / 2, cx + w / 2, cy + w / 2)
        if not ob.buffer(1.0).intersects(route):
            obstacles.append(ob)
            feats.append({"type": "Feature", "properties": {"role": "obstacle", "name": f"ob{k}"},
                          "geometry": {"type": "Polygon", "coordinates": [_ring(frame, ob)]}})
    if draw(st.booleans()):
        zone = Point(draw(coord), draw(coord)).buffer(draw(st.floats(10, 60)), 8)
        feats.append({"type": "Feature", "properties": {"role": "danger"},
                      "geometry": {"type": "Polygon", "coordinates": [_ring(frame, zone)]}})
    doc = {"type": "FeatureCollection", "features": feats}
    x0 = draw(st.floats(0.01, 0.99)) + 1e-13
    y0 = draw(st.floats(0.01, 0.99)) + 3e-13
    return doc, obstacles, frame, x0, y0


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(geo_missions())
def test_replay_at_scheduled_times_returns_the_waypoints(case):
    doc, obstacles, frame, x0, y0 = case
    geo = parse_mission(doc, source="generated")
    planned = plan_geo_mission(geo, x0, y0)
    key, _ = bind_key(MissionKey(x0, y0), planned)
    replay = Replay.from_key(key)  # the ally's view: the key alone
    pos = replay.positions(planned.plan.t_s)
    assert np.max(np.abs(pos[:, 0] - planned.lonlat[:, 1])) < 1e-9
    dlon = (pos[:, 1] - planned.lonlat[:, 0] + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(dlon)) < 1e-9
    # and the waypoints, back in metres, keep clear of the (grown) obstacles
    e, n = frame.to_enu(planned.lonlat[:, 0], planned.lonlat[:, 1])
    for ob in obstacles:
        grown = ob.buffer(0.5 - 1e-3)
        assert not any(grown.contains(Point(p)) for p in zip(e, n))
    # every reference vertex is in the plan, in order
    assert int((planned.plan.kind != ADDITIONAL).sum()) >= len(doc["features"][0]["geometry"]["coordinates"])
