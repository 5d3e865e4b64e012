"""The seed paper's published settings and numbers (Curiac et al., "Novel Bioinspired
Approach Based on Chaotic Dynamics for Robot Patrolling Missions with Adversaries",
Entropy 20 (2018) 378), each defined once: what ``evaluate``, ``figures``, ``simulate`` and
the tests cite as the paper's; and our stand-ins for what the paper only draws
(``case2_obstacles``)."""

from __future__ import annotations

from shapely.geometry import Point, Polygon, box

#: The cat-map initial state (x^0, y^0) of both case studies (Sec. 5.1).
PAPER_STATE: tuple[float, float] = (0.4, 0.644)

#: The paper's results (Sec. 5.1-5.2), by case and method.
PAPER = {
    "case1_awg": {"required_speed_mps": 0.9651, "mae_m": 0.9352, "maa_rad": 0.7815,
                  "andc": 0.4024, "ra": "(-pi, pi]"},
    "case2_awg": {"mae_m": 0.7120, "maa_rad": 0.7854, "andc": 0.4024, "ra": "(-pi, pi]"},
    "case2_fto": {"mae_m": 1.5769, "maa_rad": 0.3681, "andc": 0.4024, "ra": "[-pi/2, pi/2]"},
}


def case2_obstacles() -> list[tuple[str, Polygon]]:
    """Not the paper's: our obstacles for Figs. 11 and 13, which the paper draws without
    coordinates (``figures`` draws these, ``evaluate`` flies among them). 'Various shapes
    and sizes' on the 12 x 12 m workspace - three small ones (discs of
    0.6-0.7 m, a 0.9 m disc), a medium quadrilateral, and two large blocks of about 3 x 3 m,
    every one on or next to the route, none covering a reference waypoint."""
    return [
        ("small disc", Point(1.2, 3.5).buffer(0.3)),
        ("small disc", Point(4.5, 11.0).buffer(0.35)),
        ("medium quad", Polygon([(0.2, 7.0), (1.8, 6.6), (2.2, 8.2), (0.6, 8.6)])),
        ("large block", box(6.8, 10.0, 9.6, 12.3)),
        ("large quad", Polygon([(9.6, 3.0), (12.4, 3.2), (12.2, 6.8), (9.8, 6.0)])),
        ("disc", Point(6.5, 1.0).buffer(0.45)),
    ]
