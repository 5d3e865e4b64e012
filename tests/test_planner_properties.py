"""Property tests over random routes, danger zones, obstacles and boundaries."""

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box

from protean_mav.planning.planner import ADDITIONAL, plan_local

coord = st.floats(-60, 60, allow_nan=False, allow_infinity=False)


@st.composite
def missions(draw):
    n = draw(st.integers(3, 7))
    pts = np.array([(draw(coord), draw(coord)) for _ in range(n)])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    if np.any(seg < 1.0):
        pts = pts + np.arange(n)[:, None] * 2.0  # keep vertices apart
    assume(np.all(np.hypot(*np.diff(pts, axis=0).T) >= 0.5))
    assume(np.hypot(*(pts[-1] - pts[0])) >= 0.5)
    closed = draw(st.booleans())
    if closed:
        pts = np.vstack([pts, pts[:1]])
    route = LineString(pts)
    buffer_m = draw(st.sampled_from([0.0, 0.3, 1.0]))
    obstacles = []
    for k in range(draw(st.integers(0, 6))):
        cx, cy = draw(coord), draw(coord)
        w, h = draw(st.floats(0.5, 8)), draw(st.floats(0.5, 8))
        ob = box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)
        if not ob.buffer(buffer_m + 1e-6).intersects(route):
            obstacles.append((f"ob{k}", ob))
    danger = None
    if draw(st.booleans()):
        cx, cy, r = draw(coord), draw(coord), draw(st.floats(5, 60))
        danger = [Point(cx, cy).buffer(r)]
    boundary = None
    if draw(st.booleans()):
        x0, y0, x1, y1 = route.bounds
        m = buffer_m + draw(st.floats(0.2, 3.0))
        boundary = box(x0 - m, y0 - m, x1 + m, y1 + m)
    tmax_s = route.length / draw(st.floats(0.2, 2.0))
    alpha_m = draw(st.floats(0.2, 5.0))
    laps = draw(st.integers(1, 3))
    x0 = draw(st.floats(0.01, 0.99)) + 1e-13  # never a short dyadic value
    y0 = draw(st.floats(0.01, 0.99)) + 3e-13
    return dict(points_xy=pts, tmax_s=tmax_s, x0=x0, y0=y0, alpha_m=alpha_m, laps=laps,
                closed=closed, danger=danger, obstacles=obstacles, boundary=boundary,
                safety_buffer_m=buffer_m)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(missions())
def test_plan_is_safe_complete_and_timed(m):
    plan = plan_local(**m)
    path = plan.path
    grown = [ob.buffer(m["safety_buffer_m"]) if m["safety_buffer_m"] else ob
             for _, ob in m["obstacles"]]
    # no waypoint inside an obstacle, no leg cutting one
    for g in grown:
        assert not any(g.contains(Point(p)) for p in path)
        for a, b in zip(path[:-1], path[1:]):
            s = LineString([a, b])
            assert not (s.intersects(g) and not s.touches(g))
    # every point and leg inside the boundary
    if m["boundary"] is not None:
        inner = m["boundary"].buffer(-m["safety_buffer_m"]) if m["safety_buffer_m"] else m["boundary"]
        assert all(inner.covers(Point(p)) for p in path)
        for a, b in zip(path[:-1], path[1:]):
            assert inner.covers(LineString([a, b]))
    # every reference waypoint visited, in order, lap after lap
    ref = path[plan.kind != ADDITIONAL]
    user = np.asarray(m["points_xy"])
    it = iter(map(tuple, ref))
    for lap in range(plan.laps):
        seq = user if (m["closed"] or lap % 2 == 0) else user[::-1]
        if lap > 0:
            seq = seq[1:]
        for v in seq:
            assert any(tuple(v) == r for r in it), f"reference vertex {v} missing in lap {lap}"
    # the schedule: strictly increasing, t_max per lap, replay at t_k returns point k
    assert np.all(np.diff(plan.t_s) > 0)
    assert abs(plan.t_s[-1] - plan.laps * plan.tmax_s) < 1e-6 * plan.t_s[-1]
    x = np.interp(plan.t_s, plan.t_s, path[:, 0])
    y = np.interp(plan.t_s, plan.t_s, path[:, 1])
    np.testing.assert_allclose(np.column_stack([x, y]), path, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(missions())
def test_same_inputs_same_bytes(m):
    a = plan_local(**m)
    b = plan_local(**m)
    assert a.path.tobytes() == b.path.tobytes() and a.t_s.tobytes() == b.t_s.tobytes()
