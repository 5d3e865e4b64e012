"""An endless key whose lap 0 cannot be flown in t_max, shared by the lap-fit tests and the
endless golden vectors: case study 2's square with tau 1.2 s and no speed reserve, seed "g"
(sha256 of the letter as the keyed secret), bound as `plan --endless` binds it. Lap 0 takes
~2.4 s more than t_max (the rover near its top speed, slowing for the zig-zag's turns);
lap 1 can make that up, lap 2 fits (found by a scan of taus and seeds: at tau 1.1-1.2 s a
third to a half of the laps overrun, at 1.25 s and above none of 48)."""

from __future__ import annotations

import hashlib
from dataclasses import replace

from protean_mav.mission.bundled import resolve
from protean_mav.mission.geojson import load_mission, mission_document
from protean_mav.planning.endless import with_patrol_radius
from protean_mav.planning.key import MissionKey
from protean_mav.planning.plan_mission import plan_new_mission


def late_endless_key(version: int = 6) -> MissionKey:
    """The key in key-format ``version``: 6 (made now: the lap after a late one catches up)
    or 4 (as acc0b9c and earlier releases made it: the same document but its version)."""
    geo = load_mission(resolve("missions/case2_square.geojson"))
    geo = replace(geo, params=replace(geo.params, tau_s=1.2, speed_reserve_pct=0.0))
    key = MissionKey(None, None, source="keyed", keyed_secret=hashlib.sha256(b"g").digest())
    planned, _ = with_patrol_radius(plan_new_mission(geo, source=key.entropy()), None)
    key = key.bound_to(mission_document(planned.geo)).as_endless()
    return key if version == key.version else replace(key, version=version)
