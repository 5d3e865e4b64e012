"""An autopilot holds only so many mission items (``plan --max-items``): fewer laps until
the mission fits.
"""

from __future__ import annotations

from dataclasses import replace

from ..errors import InfeasibleMissionError, MissionInputError
from .key import MissionKey
from .plan_mission import plan_geo_mission
from .planned import PlannedMission, item_count


def fit_capacity(planned: PlannedMission, key: MissionKey, max_items: int):
    """Reduce laps until the mission fits ``max_items`` (home included). Returns
    (planned, note) with a sentence saying what was reduced, or None."""
    if max_items < 2:
        raise MissionInputError(f"--max-items must be at least 2, got {max_items}")
    n = item_count(planned)
    if n <= max_items:
        return planned, None
    laps0 = planned.geo.params.laps
    laps = laps0
    while n > max_items and laps > 1:
        # Items grow about linearly with laps: jump close, then step.
        laps = max(1, min(laps - 1, int(laps * max_items / n)))
        geo = replace(planned.geo, params=replace(planned.geo.params, laps=laps))
        planned = plan_geo_mission(geo, source=key.entropy(), limits=None)  # fewer laps
        n = item_count(planned)
    while n <= max_items and laps < laps0:  # step back up to the most laps that fit
        geo = replace(planned.geo, params=replace(planned.geo.params, laps=laps + 1))
        trial = plan_geo_mission(geo, source=key.entropy(), limits=None)  # <= laps asked
        if item_count(trial) > max_items:
            break
        planned, laps, n = trial, laps + 1, item_count(trial)
    if n > max_items:
        raise InfeasibleMissionError(
            f"even one lap needs {n} mission items and the autopilot holds {max_items}; "
            "use a larger tau or alpha, a shorter route, or split the patrol"
        )
    return planned, (
        f"reduced laps from {laps0} to {laps} so the mission fits {max_items} items "
        f"({n} used, home included)"
    )
