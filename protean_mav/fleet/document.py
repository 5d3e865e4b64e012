"""The fleet file, ``fleet.json``: which vehicle flies which slot, with what key, where.

    {"format": "protean-mav-fleet", "version": 1,
     "mission": NAME, "route_digest": HEX, "fleet_key_fingerprint": "xxxx-xxxx-xxxx",
     "start_utc": ISO | null, "vehicle": "rover", "lap_s": t_max, "laps": L,
     "route_length_m": ..., "min_separation_m": ..., "min_separation_rule": "...",
     "separation": {"closest_m", "bound_m", "t_s", "between": [SYSID, SYSID],
                    "sample_step_s", "v_max_mps"},
     "timetable": {"rule": "...", "knot_m", "speed_factor_min", "speed_factor_max"},
     "vehicles": [{"slot": 0, "system_id": 1, "folder": "vehicle-1", "phase": 0.0,
                   "offset_m": 0.0, "key": "vehicle-1/patrol.key",
                   "key_fingerprint": "...", "mission_digest": HEX,
                   "files": [...], "tmax_s": ..., "duration_s": ...}, ...],
     "mac": "hmac-sha256:HEX"}

``timetable`` states the fleet timetable's rule (protean_mav.fleet.spacing.arc_timetable:
every vehicle at each knot of the route at lap / N intervals) and the range of speed factors
it asks of the vehicles; the timetable itself is recomputed from the plans (the command
post and the time-keeper re-plan each vehicle from its key). Paths are relative to the
fleet file's folder. ``mac`` authenticates everything else
(HMAC-SHA256 of the canonical JSON without it, under a key derived from the fleet key:
protean_mav.fleet.keys): the command post, holding the fleet key, knows the file is the one
planned; a hand edit (another system id, a swapped folder) is refused in one line. What
``upload --fleet`` and ``keep-time --fleet`` will need (issue 19, item 3) is here: each
vehicle's system id, its key and mission files, and the fleet's one start.

Pure: the document as bytes, and checked from bytes.
"""

from __future__ import annotations

import hmac
import json
import math

from ..errors import ProteanError
from .keys import FleetKey
from .plan import SAMPLE_STEP_S, FleetPlan

__all__ = ["FORMAT", "FleetFileError", "fleet_document", "read_fleet_document",
           "vehicle_folder"]

FORMAT = "protean-mav-fleet"
VERSION = 1
MAC_PREFIX = "hmac-sha256:"


class FleetFileError(ProteanError):
    """A fleet file that is not what was planned."""


def vehicle_folder(system_id: int) -> str:
    return f"vehicle-{system_id}"


def _canonical(doc: dict) -> bytes:
    body = {k: v for k, v in doc.items() if k != "mac"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def fleet_document(fleet: FleetPlan, files: dict[int, list[str]],
                   key_names: dict[int, str]) -> bytes:
    """The fleet file's bytes; ``files`` and ``key_names``: each slot's paths, relative."""
    a = fleet.approach
    p = fleet.vehicles[0].planned.geo.params
    vehicles = []
    for v in fleet.vehicles:
        vehicles.append({
            "slot": v.slot, "system_id": v.system_id,
            "folder": vehicle_folder(v.system_id),
            "phase": round(v.phase, 9), "offset_m": round(v.offset_m, 3),
            "key": key_names[v.slot], "key_fingerprint": v.key.fingerprint(),
            "mission_digest": v.key.mission_digest(),
            "files": files[v.slot],
            "tmax_s": v.planned.geo.params.tmax_s,  # its own: the fleet's duration (plan.py)
            "duration_s": round(float(v.planned.track.duration_s if v.planned.track is not None
                                      else v.planned.plan.duration_s), 3),
        })
    doc = {
        "format": FORMAT, "version": VERSION, "mission": fleet.geo.name,
        "route_digest": fleet.fleet_key.mission_digest,
        "fleet_key_fingerprint": fleet.fleet_key.fingerprint(),
        "start_utc": fleet.fleet_key.start_utc, "vehicle": p.vehicle,
        "lap_s": fleet.lap_s, "laps": p.laps,
        "route_length_m": round(fleet.route_length_m, 3),
        "min_separation_m": round(fleet.min_separation_m, 3),
        "min_separation_rule": fleet.separation_rule,
        "separation": {"closest_m": _finite(a.distance_m), "bound_m": _finite(a.bound_m),
                       "t_s": round(a.t_s, 3),
                       "between": [fleet.vehicles[k].system_id for k in a.pair]
                       if len(fleet.vehicles) > 1 else [],
                       "sample_step_s": SAMPLE_STEP_S, "v_max_mps": fleet.v_max_mps},
        "timetable": _timetable(fleet),
        "vehicles": vehicles,
    }
    doc["mac"] = MAC_PREFIX + fleet.fleet_key.mac(_canonical(doc))
    return (json.dumps(doc, sort_keys=True, indent=1, allow_nan=False) + "\n").encode()


def _timetable(fleet: FleetPlan) -> dict:
    tt = fleet.timetable
    lo, hi = tt.speed_range()
    return {"rule": (f"each vehicle at every {tt.knot_m:.2f} m of route at lap / N "
                     f"intervals, speed factor within [{tt.low:.3f}, {tt.cap:.3f}]"),
            "knot_m": round(tt.knot_m, 3), "speed_factor_min": round(lo, 4),
            "speed_factor_max": round(hi, 4)}


def _finite(v: float) -> float | None:
    """Metres rounded to the millimetre; None for a fleet of one (no pair)."""
    return round(v, 3) if math.isfinite(v) else None


def parse_document(raw: bytes, name: str, fmt: str, what: str) -> dict:
    """The JSON object ``raw`` whose ``format`` is ``fmt``; one FleetFileError sentence
    (``name`` is not ``what``) otherwise. The fleet's records share it (fleet.records)."""
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise FleetFileError(f"{name} is not {what} (not JSON)") from None
    if not isinstance(doc, dict) or doc.get("format") != fmt:
        raise FleetFileError(f"{name} is not {what}")
    return doc


def read_fleet_document(raw: bytes, name: str, fleet_key: FleetKey | None) -> dict:
    """The fleet file's document, checked: its format, and, with the fleet key, its MAC and
    that the key is the fleet's. One FleetFileError sentence for every problem."""
    doc = parse_document(raw, name, FORMAT, "a protean-mav fleet file")
    if doc.get("version") != VERSION:
        raise FleetFileError(f"{name} is a version {doc.get('version')!r} fleet file; this "
                             f"protean-mav reads version {VERSION}")
    if fleet_key is not None:
        if doc.get("fleet_key_fingerprint") != fleet_key.fingerprint():
            raise FleetFileError(f"{name} belongs to another fleet key (fingerprint "
                                 f"{doc.get('fleet_key_fingerprint')!r}, this key's is "
                                 f"{fleet_key.fingerprint()})")
        mac = doc.get("mac")
        want = MAC_PREFIX + fleet_key.mac(_canonical(doc))
        if not isinstance(mac, str) or not hmac.compare_digest(mac, want):
            raise FleetFileError(f"{name} was changed after it was planned (its MAC does not "
                                 "match the fleet key): plan the fleet again rather than "
                                 "edit the file")
    vehicles = doc.get("vehicles")
    if not isinstance(vehicles, list) or not vehicles:
        raise FleetFileError(f"{name} names no vehicle")
    ids = [v.get("system_id") for v in vehicles if isinstance(v, dict)]
    if len(set(ids)) != len(ids) or len(ids) != len(vehicles):
        raise FleetFileError(f"{name}: two vehicles share a system id, or one is damaged")
    return doc
