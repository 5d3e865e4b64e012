"""Find the autopilot on a link from its heartbeats, and what its flavour implies.

A link may carry other ground stations (MAV_TYPE_GCS), onboard components (cameras,
gimbals, companion computers: MAV_AUTOPILOT_INVALID) and the ghost vehicles that
``protean-mav watch --ghost`` broadcasts (which announce themselves with a system id in
``GHOST_SYSTEM_IDS`` unless told otherwise). Only a heartbeat from an actual flight
controller selects the target.

The flavour matters for the mission protocol: ArduPilot keeps the home position as
mission item 0 (the uploaded item 0 is overwritten by home), PX4 and generic MAVLink
autopilots do not. It also decides how flight modes are encoded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as M

from ..errors import LinkError
from ..mission.layout import MissionLayout
from .link import Link, mavutil

MAV_TYPE_GCS = M.MAV_TYPE_GCS
MAV_AUTOPILOT_GENERIC = M.MAV_AUTOPILOT_GENERIC
MAV_AUTOPILOT_ARDUPILOTMEGA = M.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_AUTOPILOT_INVALID = M.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_PX4 = M.MAV_AUTOPILOT_PX4

#: system ids used by ``watch --ghost`` by default; never taken for the real vehicle.
GHOST_SYSTEM_IDS = frozenset({241})
DEFAULT_GHOST_SYSTEM_ID = 241

_COPTER_TYPES = frozenset({M.MAV_TYPE_QUADROTOR, M.MAV_TYPE_COAXIAL, M.MAV_TYPE_HELICOPTER,
                           M.MAV_TYPE_HEXAROTOR, M.MAV_TYPE_OCTOROTOR, M.MAV_TYPE_TRICOPTER,
                           M.MAV_TYPE_DODECAROTOR})
_ROVER_TYPES = frozenset({M.MAV_TYPE_GROUND_ROVER, M.MAV_TYPE_SURFACE_BOAT})

_FLAVOUR_NAMES = {
    MAV_AUTOPILOT_GENERIC: "generic",
    MAV_AUTOPILOT_ARDUPILOTMEGA: "ArduPilot",
    MAV_AUTOPILOT_PX4: "PX4",
}


@dataclass(frozen=True)
class Vehicle:
    """The autopilot we talk to, as its heartbeat describes it."""

    system_id: int
    component_id: int
    autopilot: int  # MAV_AUTOPILOT
    vehicle_type: int  # MAV_TYPE
    base_mode: int = 0
    custom_mode: int = 0
    other_systems: tuple[int, ...] = field(default=())
    signed: bool = False  # the vehicle's heartbeat carried a MAVLink 2 signature

    @property
    def flavour(self) -> str:
        return _FLAVOUR_NAMES.get(self.autopilot, f"MAV_AUTOPILOT {self.autopilot}")

    @property
    def is_ardupilot(self) -> bool:
        return self.autopilot == MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def home_is_item0(self) -> bool:
        """ArduPilot stores home as mission item 0; PX4 and generic autopilots do not."""
        return self.is_ardupilot

    def layout_of(self, items: int) -> MissionLayout:
        """Where home is in a mission of ``items`` items as this vehicle stores it."""
        return MissionLayout.plain(items, home=self.home_is_item0)

    @property
    def is_copter(self) -> bool:
        return self.vehicle_type in _COPTER_TYPES

    @property
    def is_rover(self) -> bool:
        return self.vehicle_type in _ROVER_TYPES

    @property
    def type_name(self) -> str:
        if self.is_copter:
            return "copter"
        if self.is_rover:
            return "rover"
        return f"MAV_TYPE {self.vehicle_type}"

    def describe(self) -> str:
        return (
            f"{self.flavour} {self.type_name} (system {self.system_id}, "
            f"component {self.component_id})"
        )

    def auto_mode(self) -> tuple[int, int, int]:
        """(base_mode, custom_mode, custom_sub_mode) of the mission-following mode.

        ArduPilot: the ``AUTO`` entry of pymavlink's per-vehicle-type mode table.
        PX4 and generic MAVLink (MAVSDK) autopilots: PX4's AUTO main mode, MISSION sub mode.
        """
        mu = mavutil()
        if self.is_ardupilot:
            modes = mu.mode_mapping_byname(self.vehicle_type) or {}
            if "AUTO" not in modes:
                raise LinkError(
                    f"{self.describe()}: no AUTO mode known for this vehicle type"
                )
            return (mu.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(modes["AUTO"]), 0)
        return (
            mu.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            mu.PX4_CUSTOM_MAIN_MODE_AUTO,
            mu.PX4_CUSTOM_SUB_MODE_AUTO_MISSION,
        )

    def in_auto(self, base_mode: int, custom_mode: int) -> bool:
        """Whether a heartbeat's mode fields say the vehicle is in its mission mode."""
        _, main, sub = self.auto_mode()
        if self.is_ardupilot:
            return custom_mode == main
        return ((custom_mode >> 16) & 0xFF) == main and ((custom_mode >> 24) & 0xFF) == sub


def is_autopilot_heartbeat(msg, ignore_systems=GHOST_SYSTEM_IDS) -> bool:
    """A heartbeat from a flight controller (not a GCS, not a peripheral, not a ghost)."""
    if msg.get_type() != "HEARTBEAT":
        return False
    if msg.type == MAV_TYPE_GCS or msg.autopilot == MAV_AUTOPILOT_INVALID:
        return False
    return msg.get_srcSystem() not in ignore_systems


def find_autopilot(
    link: Link,
    *,
    timeout_s: float = 10.0,
    target_system: int | None = None,
    ignore_systems=GHOST_SYSTEM_IDS,
    on_wait=None,
) -> Vehicle:
    """Wait for an autopilot's heartbeat; LinkError naming what was seen if none comes.

    For a ``udpout``/``tcp`` link the vehicle only learns our address from our packets,
    so a GCS heartbeat is sent every second while waiting.
    """
    deadline = time.monotonic() + timeout_s
    next_hb = 0.0
    seen_others: dict[int, str] = {}
    while True:
        now = time.monotonic()
        if now >= next_hb:
            link.gcs_heartbeat()
            # Ask every component for a heartbeat now rather than waiting up to a second
            # for the next 1 Hz one.
            link.request_message(0, 0, M.MAVLINK_MSG_ID_HEARTBEAT)
            next_hb = now + 1.0
        msg = link.recv(min(deadline, next_hb))
        if msg is None:
            if time.monotonic() >= deadline:
                break
            continue
        if msg.get_type() != "HEARTBEAT":
            continue
        sysid = msg.get_srcSystem()
        if sysid == link.source_system and msg.get_srcComponent() == link.source_component:
            continue
        if not is_autopilot_heartbeat(msg, ignore_systems=ignore_systems):
            if msg.type == MAV_TYPE_GCS:
                seen_others.setdefault(sysid, "a ground station")
            elif sysid in ignore_systems:
                seen_others.setdefault(sysid, "a ghost vehicle")
            continue
        if target_system is not None and sysid != target_system:
            seen_others.setdefault(sysid, "another vehicle")
            continue
        return Vehicle(
            system_id=sysid,
            component_id=msg.get_srcComponent(),
            autopilot=msg.autopilot,
            vehicle_type=msg.type,
            base_mode=msg.base_mode,
            custom_mode=msg.custom_mode,
            other_systems=tuple(sorted(seen_others)),
            signed=bool(getattr(msg, "_signed", False)),
        )
    what = f"vehicle {target_system}" if target_system is not None else "an autopilot"
    seen = ""
    if seen_others:
        seen = " (heard only " + ", ".join(f"{v} as system {k}" for k, v in
                                          sorted(seen_others.items())) + ")"
    hint = ""
    if link.signing_rejects:
        hint = (f"; {link.signing_rejects} packets came unsigned or signed with another "
                f"key — does the vehicle use this signing key?")
    elif not seen_others and link.signed:
        hint = ("; no answer — does the vehicle have this signing key "
                "(a vehicle ignores wrongly signed packets), is it on, is the address right?")
    elif not seen_others:
        hint = ("; no answer — is the vehicle expecting signed MAVLink? "
                "(else: is it on, is the address right?)")
    raise LinkError(
        f"no heartbeat from {what} on {link.endpoint} within {timeout_s:.0f} s{seen}{hint}"
    )
