"""One key, one mission: a key is bound to the mission it plans (the mission's normalised
GeoJSON, ``mission.geojson.mission_document``, stored in the key), a key bound to another
mission is refused, and the mission is recomputed from the key alone (what an ally does).
"""

from __future__ import annotations

from ..errors import KeyFileError, MissionInputError
from ..mission.geojson import mission_document, parse_mission
from .key import MissionKey, mission_digest
from .plan_mission import plan_geo_mission
from .planned import PlannedMission


def bind_key(key: MissionKey, planned: PlannedMission) -> tuple[MissionKey, bool]:
    """The key bound to this mission; (key, changed). A key bound to another mission is a
    KeyFileError: one key, one mission."""
    doc = mission_document(planned.geo)
    if key.mission is None:
        return key.bound_to(doc), True
    if mission_digest(key.mission) != mission_digest(doc):
        name = (key.mission.get("features") or [{}])[0].get("properties", {}).get("name", "?")
        raise KeyFileError(
            f"this key belongs to another mission ({name!r}, or other parameters); "
            "make a new one with `protean-mav keygen` or plan without --key"
        )
    return key, False


def planned_from_key(key: MissionKey) -> PlannedMission:
    """Recompute the mission from the key alone (what an ally does)."""

    if key.mission is None:
        raise KeyFileError("this key is not bound to a mission yet; run `protean-mav plan --key`")
    try:
        geo = parse_mission(key.mission, source="key")
    except MissionInputError as exc:
        raise KeyFileError(f"the key's mission is damaged: {exc}") from None
    return plan_geo_mission(geo, source=key.entropy(), limits=None)  # planned within them
