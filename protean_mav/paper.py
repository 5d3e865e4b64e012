"""The seed paper's published settings and numbers (Curiac et al., "Novel Bioinspired
Approach Based on Chaotic Dynamics for Robot Patrolling Missions with Adversaries",
Entropy 20 (2018) 378), each defined once: what ``evaluate``, ``figures``, ``simulate`` and
the tests cite as the paper's."""

from __future__ import annotations

#: The cat-map initial state (x^0, y^0) of both case studies (Sec. 5.1).
PAPER_STATE: tuple[float, float] = (0.4, 0.644)

#: The paper's results (Sec. 5.1-5.2), by case and method.
PAPER = {
    "case1_awg": {"required_speed_mps": 0.9651, "mae_m": 0.9352, "maa_rad": 0.7815,
                  "andc": 0.4024, "ra": "(-pi, pi]"},
    "case2_awg": {"mae_m": 0.7120, "maa_rad": 0.7854, "andc": 0.4024, "ra": "(-pi, pi]"},
    "case2_fto": {"mae_m": 1.5769, "maa_rad": 0.3681, "andc": 0.4024, "ra": "[-pi/2, pi/2]"},
}
