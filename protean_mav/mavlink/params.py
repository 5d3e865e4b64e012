"""The MAVLink parameter protocol, client side: read one parameter, set one and see it set.

mavlink.io "Parameter Protocol": PARAM_REQUEST_READ (by name, ``param_index`` -1) is
answered with PARAM_VALUE; PARAM_SET is answered with PARAM_VALUE carrying the value now in
force, which is the only confirmation there is (a vehicle that refuses a value answers with
the old one). Either message may be lost, so both are re-sent a few times. pymavlink has no
parameter client of its own beyond the raw messages (``mavutil``'s ``param_fetch_all``
fetches every parameter and confirms nothing), hence this small module.

Which parameter holds a vehicle's waypoint acceptance radius is also said here: ArduPilot
Rover and Copter ignore param2 of NAV_WAYPOINT (libraries/AP_Mission/AP_Mission.cpp keeps it
only for Plane) and use ``WP_RADIUS`` (m, libraries/AR_WPNav/AR_WPNav.cpp) and
``WPNAV_RADIUS`` (cm, libraries/AC_WPNav/AC_WPNav.cpp); PX4 honours param2.
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import LinkError
from ..fileio import write_atomic
from .autopilot import Vehicle
from .link import Link

MAV_PARAM_TYPE_REAL32 = M.MAV_PARAM_TYPE_REAL32


@dataclass(frozen=True)
class ParamValue:
    name: str
    value: float
    param_type: int


def _f32(v: float) -> float:
    """The value as a REAL32 parameter carries it."""
    return struct.unpack("<f", struct.pack("<f", float(v)))[0]


def _name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


class ParamClient:
    """Read and set single parameters of ``vehicle`` over ``link``, with retries."""

    def __init__(self, link: Link, vehicle: Vehicle, *, deadline: float,
                 step_timeout_s: float = 1.0, retries: int = 4):
        self.link = link
        self.vehicle = vehicle
        self.deadline = deadline
        self.step_timeout_s = step_timeout_s
        self.retries = retries
        self._early: dict[str, ParamValue] = {}  # answers to ask_early, by name
        self._keepers: dict = {}  # name -> the link listener that keeps its answer

    def ask_early(self, name: str) -> None:
        """PARAM_REQUEST_READ now, while the link is busy with something else (an upload):
        a link listener keeps the answer whenever it arrives, whoever reads the link, so
        the ``read`` that follows costs no round trip when it came (and asks as usual when
        it was lost)."""
        vid = self.vehicle.system_id

        def keep(msg) -> None:
            if (msg.get_type() == "PARAM_VALUE" and msg.get_srcSystem() == vid
                    and _name(msg.param_id) == name):
                self._early[name] = ParamValue(name, float(msg.param_value),
                                               int(msg.param_type))
        self._keepers[name] = keep
        self.link.listeners.append(keep)
        self.link.mav.param_request_read_send(vid, self.vehicle.component_id,
                                              name.encode("ascii"), -1)

    def _await_value(self, name: str, until: float) -> tuple[ParamValue | None, bool]:
        """(the PARAM_VALUE for ``name`` before ``until`` or None, whether anything else
        was heard from the vehicle meanwhile)."""
        heard = False
        while True:
            msg = self.link.recv(until)
            if msg is None:
                return None, heard
            if msg.get_srcSystem() != self.vehicle.system_id:
                continue
            if msg.get_type() == "PARAM_VALUE" and _name(msg.param_id) == name:
                return ParamValue(name, float(msg.param_value), int(msg.param_type)), heard
            heard = True

    def _exchange(self, name: str, send, what: str) -> ParamValue:
        """Send until the PARAM_VALUE comes: ``retries`` + 1 tries, four times as many while
        the vehicle is still heard (a lossy radio, not a lost link: the same rule as the
        mission client's)."""
        tries, budget = 0, self.retries + 1
        while tries < budget and time.monotonic() < self.deadline:
            send()
            tries += 1
            got, heard = self._await_value(
                name, min(self.deadline, time.monotonic() + self.step_timeout_s))
            if got is not None:
                return got
            if heard:
                budget = 4 * (self.retries + 1)
        raise LinkError(f"{what}: no PARAM_VALUE for {name} from {self.vehicle.describe()} "
                        f"after {tries} tries")

    def read(self, name: str, *, what: str | None = None) -> ParamValue:
        """PARAM_REQUEST_READ by name; LinkError when the vehicle never answers (also what
        an unknown parameter looks like: the protocol has no negative answer)."""
        keep = self._keepers.pop(name, None)
        if keep is not None:
            self.link.listeners.remove(keep)
        early = self._early.pop(name, None)
        if early is not None:
            return early
        v = self.vehicle
        return self._exchange(
            name,
            lambda: self.link.mav.param_request_read_send(v.system_id, v.component_id,
                                                          name.encode("ascii"), -1),
            what or f"reading {name}")

    def set(self, name: str, value: float, param_type: int = MAV_PARAM_TYPE_REAL32) -> ParamValue:
        """PARAM_SET, confirmed when a PARAM_VALUE carries the new value; LinkError when the
        vehicle keeps another value (it refused) or never answers."""
        v = self.vehicle
        want = _f32(value)
        got: ParamValue | None = None
        for _ in range(self.retries + 1):
            got = self._exchange(
                name,
                lambda: self.link.mav.param_set_send(v.system_id, v.component_id,
                                                     name.encode("ascii"), want, param_type),
                f"setting {name}")
            if _f32(got.value) == want:
                return got
        assert got is not None  # the loop ran at least once and _exchange returns or raises
        raise LinkError(f"setting {name} to {value:g}: {v.describe()} kept {got.value:g}")


@dataclass(frozen=True)
class RadiusParam:
    """The parameter that holds a vehicle's waypoint acceptance radius."""

    name: str
    per_metre: float  # parameter units per metre

    def to_metres(self, value: float) -> float:
        return value / self.per_metre

    def from_metres(self, radius_m: float) -> float:
        return radius_m * self.per_metre


def radius_param(vehicle: Vehicle) -> RadiusParam | None:
    """The acceptance-radius parameter the vehicle uses instead of NAV_WAYPOINT's param2, or
    None when param2 is honoured (PX4) or the autopilot is not known to ignore it."""
    if not vehicle.is_ardupilot:
        return None
    if vehicle.is_copter:
        return RadiusParam("WPNAV_RADIUS", 100.0)
    if vehicle.is_rover:
        return RadiusParam("WP_RADIUS", 1.0)
    return None


RESTORE_FILE_NAME = "params-restore.json"
RESTORE_FILE_FORMAT = "protean-mav params"


def mission_radius_m(items) -> float | None:
    """The acceptance radius a mission's NAV_WAYPOINT items carry (param2; the smallest)."""
    radii = [float(it.param2) for it in items if it.command == M.MAV_CMD_NAV_WAYPOINT
             and it.param2 > 0]
    return min(radii) if radii else None


def apply_acceptance_radius(client: ParamClient, radius_m: float, restore_dir, *,
                            set_params: bool = True) -> str:
    """Make the vehicle use at most ``radius_m``: read its radius parameter and, when it is
    larger, set it (confirmed by PARAM_VALUE) and record the old value in
    ``restore_dir/params-restore.json`` for ``restore_params``. Returns the sentence to show;
    with ``set_params`` False nothing is set and the sentence is a warning."""
    vehicle = client.vehicle
    rp = radius_param(vehicle)
    if rp is None:
        return (f"{vehicle.describe()} honours each waypoint's acceptance radius "
                f"({radius_m:g} m); no parameter set")
    try:
        old = client.read(rp.name)
    except LinkError:
        if set_params:
            raise
        return (f"warning: not checked (--no-set-params): this autopilot ignores the items' "
                f"{radius_m:g} m and uses {rp.name}; if that is larger the zig-zag will be cut")
    old_m = rp.to_metres(old.value)
    if old_m <= radius_m + 1e-6:
        return f"{rp.name} is {old.value:g} ({old_m:g} m), within the mission's {radius_m:g} m"
    if not set_params:
        return (f"warning: {rp.name} is {old.value:g} ({old_m:g} m) and this autopilot ignores "
                f"the items' {radius_m:g} m: the zig-zag will be cut (--no-set-params)")
    path = record_old_value(restore_dir, vehicle, old)
    new = client.set(rp.name, rp.from_metres(radius_m), old.param_type)
    return (f"{rp.name} set from {old.value:g} to {new.value:g} ({radius_m:g} m, confirmed); "
            f"the old value is in {path} (`upload --restore-params` puts it back)")


def record_old_value(restore_dir, vehicle: Vehicle, old: ParamValue) -> Path:
    """Keep a parameter's value from before we set it in ``restore_dir/params-restore.json``
    (for ``restore_params``): written before the PARAM_SET, and a second upload keeps the
    value from before the first."""
    path = Path(restore_dir) / RESTORE_FILE_NAME
    doc: dict[str, Any] = {"format": RESTORE_FILE_FORMAT, "version": 1,
                           "system_id": vehicle.system_id, "params": {}}
    if path.exists():
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            pass
    doc.setdefault("params", {}).setdefault(old.name, {"value": old.value,
                                                       "type": old.param_type})
    write_atomic(path, json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return path


def restore_params(client: ParamClient, restore_dir) -> str:
    """Set back every parameter recorded by ``record_old_value``; remove the record."""
    path = Path(restore_dir) / RESTORE_FILE_NAME
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        params = doc["params"]
    except FileNotFoundError:
        raise LinkError(f"nothing to restore: {path} does not exist") from None
    except (OSError, ValueError, KeyError, TypeError):
        raise LinkError(f"{path} is not a parameter record written by `upload`") from None
    done = []
    for name, rec in sorted(params.items()):
        got = client.set(name, float(rec["value"]), int(rec.get("type", MAV_PARAM_TYPE_REAL32)))
        done.append(f"{name} = {got.value:g}")
    path.unlink()
    return "restored " + ", ".join(done) + " (confirmed)"
