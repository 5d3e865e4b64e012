"""Which firmware a vehicle runs: AUTOPILOT_VERSION's ``flight_sw_version``, and what a
firmware release is known to do wrong with our missions.

mavlink.io (common.xml, AUTOPILOT_VERSION): ``flight_sw_version`` packs major, minor and
patch in its three high bytes and a FIRMWARE_VERSION_TYPE (dev, alpha, beta, rc,
official) in the low one; ArduPilot fills it from ``FIRMWARE_VERSION`` in
``ArduCopter/version.h`` (``GCS_MAVLINK::send_autopilot_version``).

The answer is usually in already: the upload's MAVLink FTP check asks for AUTOPILOT_VERSION
(``ftp_transfer.FtpAdvert``). ``VersionWatch`` is a link listener that keeps whatever
AUTOPILOT_VERSION comes from the vehicle, whoever asked; ``read`` asks only when none came.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as M

from .autopilot import Vehicle
from .link import Link

_TYPE_NAMES = {
    M.FIRMWARE_VERSION_TYPE_DEV: "dev",
    M.FIRMWARE_VERSION_TYPE_ALPHA: "alpha",
    M.FIRMWARE_VERSION_TYPE_BETA: "beta",
    M.FIRMWARE_VERSION_TYPE_RC: "rc",
    M.FIRMWARE_VERSION_TYPE_OFFICIAL: "official",
}


@dataclass(frozen=True, order=True)
class FirmwareVersion:
    major: int
    minor: int
    patch: int
    kind: int = M.FIRMWARE_VERSION_TYPE_OFFICIAL  # FIRMWARE_VERSION_TYPE

    @classmethod
    def from_flight_sw_version(cls, raw: int) -> FirmwareVersion:
        raw = int(raw) & 0xFFFF_FFFF
        return cls((raw >> 24) & 0xFF, (raw >> 16) & 0xFF, (raw >> 8) & 0xFF, raw & 0xFF)

    @classmethod
    def parse(cls, text: str) -> FirmwareVersion:
        """"4.4" or "4.4.4" (an official release); ValueError for anything else."""
        parts = text.strip().split(".")
        if not 2 <= len(parts) <= 3 or not all(p.isdigit() for p in parts):
            raise ValueError(f"expected MAJOR.MINOR[.PATCH], got {text!r}")
        nums = [int(p) for p in parts] + [0] * (3 - len(parts))
        if any(n > 255 for n in nums):
            raise ValueError(f"{text!r}: each part of a version is at most 255")
        return cls(*nums)

    @property
    def flight_sw_version(self) -> int:
        return (self.major << 24) | (self.minor << 16) | (self.patch << 8) | (self.kind & 0xFF)

    @property
    def release(self) -> tuple[int, int, int]:
        return (self.major, self.minor, self.patch)

    def __str__(self) -> str:
        kind = _TYPE_NAMES.get(self.kind, f"type {self.kind}")
        return f"{self.major}.{self.minor}.{self.patch}" + ("" if kind == "official"
                                                            else f"-{kind}")


def copter_loses_takeoff_speed(version: FirmwareVersion) -> bool:
    """ArduCopter 4.2.0 up to 4.4.x loses the DO_CHANGE_SPEED after NAV_TAKEOFF."""
    return (4, 2, 0) <= version.release < (4, 5, 0)


def loses_takeoff_speed(vehicle: Vehicle, version: FirmwareVersion | None) -> bool | None:
    """Does this vehicle fly the first leg after NAV_TAKEOFF at WPNAV_SPEED whatever
    DO_CHANGE_SPEED said? ArduCopter 4.2.0 up to 4.4.x (ArduPilot issue #21080, fixed by
    PR #25654 for 4.5; docs/sitl.md, "copter versions"). None when the version is unknown
    (an ArduPilot copter that did not say); False for every other vehicle."""
    if not (vehicle.is_ardupilot and vehicle.is_copter):
        return False
    if version is None:
        return None
    return copter_loses_takeoff_speed(version)


class VersionWatch:
    """Keeps the AUTOPILOT_VERSION a vehicle sends on ``link`` (a link listener), so the
    answer to anyone's request is kept; ``read`` asks itself only if none came."""

    def __init__(self, link: Link):
        self.link = link
        self.versions: dict[int, FirmwareVersion] = {}
        link.listeners.append(self._keep)

    def _keep(self, msg) -> None:
        if msg.get_type() == "AUTOPILOT_VERSION":
            self.versions[msg.get_srcSystem()] = FirmwareVersion.from_flight_sw_version(
                msg.flight_sw_version)

    def close(self) -> None:
        if self._keep in self.link.listeners:
            self.link.listeners.remove(self._keep)

    def ask(self, vehicle: Vehicle) -> None:
        """One MAV_CMD_REQUEST_MESSAGE now (the answer is kept when it comes)."""
        self.link.request_message(vehicle.system_id, vehicle.component_id,
                                  M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def read(self, vehicle: Vehicle, *, deadline: float, timeout_s: float = 1.5
             ) -> FirmwareVersion | None:
        """The vehicle's version: the one already heard, else MAV_CMD_REQUEST_MESSAGE every
        0.25 s (a lossy radio loses some) for up to ``timeout_s``; None if it never says."""
        sid = vehicle.system_id
        end = min(deadline, time.monotonic() + timeout_s)
        next_ask = 0.0
        while sid not in self.versions:
            now = time.monotonic()
            if now >= end:
                return None
            if now >= next_ask:
                self.ask(vehicle)
                next_ask = now + 0.25
            self.link.recv(min(end, next_ask))  # the listener keeps the answer
        return self.versions[sid]
