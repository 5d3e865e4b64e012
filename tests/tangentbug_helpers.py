"""Obstacle scenes shared by the sensor / TangentBug / FTO / offline-run tests.

The patrol is the seed paper's Sec. 5.2 square: P1(1, 1), P2(1, 11), P3(11, 11), P4(11, 1)
in a 12 x 12 m workspace (closed: back to P1). The obstacles are ours (the paper's Fig. 11
is a picture without coordinates), sized small / medium / large as its text says, plus
concave ones a bug algorithm can be trapped in.
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import Point, Polygon, box

from protean_mav.sim.world import World

ROUTE = np.array([(1.0, 1.0), (1.0, 11.0), (11.0, 11.0), (11.0, 1.0), (1.0, 1.0)])

SCENES = {
    # discs 0.5-0.7 m across, right on the route
    "small": [Point(1.1, 4.0).buffer(0.3), Point(6.0, 11.05).buffer(0.25),
              Point(10.9, 6.0).buffer(0.35), Point(4.0, 0.95).buffer(0.3)],
    # 1.2-2 m boxes and a quadrilateral straddling the route
    "medium": [box(0.3, 5.0, 1.6, 6.2), Polygon([(5, 10.2), (7, 10.4), (6.5, 11.8), (5.2, 11.6)]),
               box(10.2, 4.0, 11.9, 5.5), Polygon([(6, 0.2), (7.5, 0.6), (7.2, 1.8), (5.8, 1.5)])],
    # 3-4 m blocks: long boundary following
    "large": [box(-0.5, 3.0, 2.5, 6.0), box(4.0, 9.5, 8.0, 12.5),
              Polygon([(9.5, 3.0), (12.5, 3.0), (12.5, 8.0), (9.5, 7.0)])],
    # a cup whose mouth faces the robot (it drives in and must get out), and an L
    "concave": [Polygon([(0, 5), (0.5, 5), (0.5, 6.5), (1.5, 6.5), (1.5, 5), (2, 5), (2, 7),
                         (0, 7)]),
                Polygon([(4, 10.2), (4.5, 10.2), (4.5, 11.5), (7, 11.5), (7, 12), (4, 12)])],
    # a deep, wide cup: the sensor (0.5 m) cannot see its rim from the bottom
    "deep_cup": [Polygon([(-1, 4), (-0.6, 4), (-0.6, 7), (2.6, 7), (2.6, 4), (3, 4),
                          (3, 7.4), (-1, 7.4)])],
}


def scene(name: str, known: bool = False) -> World:
    return World.from_polygons(SCENES[name], known=known, prefix=name)


def assert_never_inside(world: World, xy: np.ndarray, extra=()) -> None:
    """shapely's verdict: no track point inside, no track segment touching an obstacle."""
    bad = world.check_track(xy, extra=extra)
    assert not bad, f"{len(bad)} violations, first: {bad[0]}"


def paper_plan():
    """The AWG plan of the paper's Sec. 5.2 comparison: alpha = 1.3, one lap.

    t_max = 100 s gives v = 0.4 m/s by eq. (9) (the paper's ANDC = 0.4024 direction changes
    per second); the cat-map state is the paper's Sec. 5.1 one, (0.4, 0.644).
    """
    from protean_mav.planning.planner import plan_local

    return plan_local(ROUTE, 100.0, 0.4, 0.644, 1.3)
