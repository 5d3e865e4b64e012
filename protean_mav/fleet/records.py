"""A flown fleet's records beside its fleet file, and which link reaches which vehicle.

``fleet-start.json`` (written by ``keep-time --fleet``) says where the fleet's one timetable
starts: the earliest vehicle start (each vehicle's start.json, ``ground_station_utc``, or the
fleet key's ``start_utc`` when it has one) and, per vehicle, its clock rate and its offset,
the fleet mission time at which it was started. A vehicle started ``d`` ground-station
seconds after the first is ``d x rate`` seconds behind the fleet's timetable at its own
start, and the time-keeper brings it on (what the issue calls "started one after another,
seconds apart"). Under a simulator's speed-up the vehicles' own clocks run apart (each
simulator counts its GPS time from its own boot: ArduPilot's SIM_GPS.cpp does the same), so
the ground station's clock is the one they share: the offset's error is the start
acknowledgement's latency times the rate.

``drop.json`` (``fleet drop SYSID``, or ``keep-time --fleet`` when a vehicle's link stays
lost past ``--drop-after``) records a vehicle lost and the fleet mission time of the drop,
authenticated by the fleet key as the fleet file is: with the fleet key and this record,
allies replay the re-spaced timetable (protean_mav.fleet.drop, ``fleet where``).

Pure: documents as bytes, and read back from bytes.
"""

from __future__ import annotations

import hmac
import json
import re

from ..errors import MissionInputError
from .document import FleetFileError, parse_document
from .keys import FleetKey

__all__ = ["DROP_FILE", "FLEET_START_FILE", "connect_map", "drop_document", "read_drop",
           "read_start", "start_document"]

FLEET_START_FILE = "fleet-start.json"
DROP_FILE = "drop.json"
DROP_FORMAT = "protean-mav fleet drop"
START_FORMAT = "protean-mav fleet start"
_IDS = re.compile(r"^\d+(,\d+)*$")


def connect_map(specs: list[str] | tuple[str, ...], system_ids: list[int]) -> dict[int, str]:
    """Which link reaches which vehicle: ``--connect URL`` once (every vehicle on one link,
    told apart by system id), once per vehicle in slot order, or ``SYSID[,SYSID]=URL``.
    One MissionInputError sentence when the specs do not cover every vehicle once."""
    specs = list(specs)
    if not specs:
        raise MissionInputError("a fleet needs --connect (one link, or one per vehicle)")
    named = [s for s in specs if "=" in s and _IDS.match(s.split("=", 1)[0])]
    if named and len(named) != len(specs):
        raise MissionInputError("--connect: give every link as SYSIDS=URL, or none")
    out: dict[int, str] = {}
    if named:
        for s in named:
            ids, url = s.split("=", 1)
            for sid in (int(x) for x in ids.split(",")):
                if sid not in system_ids:
                    raise MissionInputError(f"--connect {s}: no vehicle {sid} in this fleet "
                                            f"({', '.join(map(str, system_ids))})")
                if sid in out:
                    raise MissionInputError(f"--connect: vehicle {sid} is given two links")
                out[sid] = url
        missing = [s for s in system_ids if s not in out]
        if missing:
            raise MissionInputError(f"--connect: no link for vehicle "
                                    f"{', '.join(map(str, missing))}")
        return out
    if len(specs) == 1:
        return {sid: specs[0] for sid in system_ids}
    if len(specs) != len(system_ids):
        raise MissionInputError(f"--connect given {len(specs)} times for {len(system_ids)} "
                                "vehicles: once (one link for all), once per vehicle (slot "
                                "order), or as SYSIDS=URL")
    return dict(zip(system_ids, specs, strict=True))


def start_document(start_unix_s: float, source: str, vehicles: dict[int, dict]) -> bytes:
    """fleet-start.json: the timetable's start (ground station UTC, UNIX s), what it was
    taken from, and per system id ``{"offset_s", "rate", "ground_start_unix_s"}``."""
    doc = {"format": START_FORMAT, "version": 1, "start_unix_s": round(start_unix_s, 6),
           "start_from": source,
           "vehicles": {str(k): v for k, v in sorted(vehicles.items())}}
    return (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode()


def read_start(raw: bytes, name: str) -> dict:
    return parse_document(raw, name, START_FORMAT, "a fleet start record")


def _mac_body(doc: dict) -> bytes:
    body = {k: v for k, v in doc.items() if k != "mac"}
    return b"drop\0" + json.dumps(body, sort_keys=True, separators=(",", ":")).encode()


def drop_document(fkey: FleetKey, system_id: int, slot: int, drop_s: float, reason: str
                  ) -> bytes:
    """drop.json: vehicle ``system_id`` (``slot``) lost at fleet mission time ``drop_s``."""
    doc = {"format": DROP_FORMAT, "version": 1, "system_id": int(system_id), "slot": int(slot),
           "drop_s": round(float(drop_s), 3), "reason": reason}
    doc["mac"] = "hmac-sha256:" + fkey.mac(_mac_body(doc))
    return (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode()


def read_drop(raw: bytes, name: str, fkey: FleetKey) -> dict:
    """The drop record, checked against the fleet key; one FleetFileError otherwise."""
    doc = parse_document(raw, name, DROP_FORMAT, "a fleet drop record")
    want = "hmac-sha256:" + fkey.mac(_mac_body(doc))
    if not isinstance(doc.get("mac"), str) or not hmac.compare_digest(doc["mac"], want):
        raise FleetFileError(f"{name} was not written with this fleet key (its MAC does not "
                             "match)")
    return doc
