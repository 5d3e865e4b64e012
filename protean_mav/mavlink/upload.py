"""The whole upload: mission file -> vehicle -> verify -> start, over either backend.

``run_upload`` finds the vehicle, puts the mission as that vehicle stores it (home as item
0 on ArduPilot: ``with_home``) and the fence on it, optionally reads both back and compares
them item by item, and optionally starts the mission. The backend is ours
(``PymavlinkBackend``, the ``MissionClient``) or MAVSDK's (``mavsdk_backend``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from ..errors import LinkError
from ..mission.items import MissionItem, compare_items, home_item, renumber, with_home_item
from ..mission.layout import MissionLayout
from ..mission.mavlink_enums import MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_MISSION
from .autopilot import Vehicle, find_autopilot
from .control import StartRecord, start_mission, write_start_file
from .link import open_link
from .mission_client import MissionClient, UploadResult
from .mission_protocol.client import Progress


def with_home(
    items: Sequence[MissionItem], vehicle: Vehicle, home_lonlat_alt
) -> list[MissionItem]:
    """The mission as this vehicle stores it: renumbered, with home as item 0 on ArduPilot.

    ArduPilot reserves item 0 for home (absolute altitude, MAV_FRAME_GLOBAL) and overwrites
    it with the home it sets itself at arming; PX4 and generic autopilots take the items
    as they are.
    """
    if vehicle.home_is_item0:
        if home_lonlat_alt is None:
            raise LinkError(
                f"{vehicle.describe()} keeps home as item 0, but the mission file has no home"
            )
        lon, lat, alt = home_lonlat_alt
        return with_home_item(items, home_item((lon, lat), alt))
    return renumber(items, MAV_MISSION_TYPE_MISSION)


@dataclass(frozen=True)
class UploadReport:
    vehicle: Vehicle
    mission: UploadResult
    fence: UploadResult | None
    verified: bool
    started: StartRecord | None
    start_file: str | None
    uploaded_items: tuple[MissionItem, ...]
    layout: MissionLayout  # of uploaded_items: where home is on this vehicle


class UploadBackend(Protocol):
    """The seam between ``run_upload`` and a mission-protocol implementation: ours
    (``PymavlinkBackend``) or MAVSDK's (``mavsdk_backend.MavsdkBackend``). Every failure is
    a LinkError with one sentence."""

    name: str

    def connect(self, heartbeat_timeout_s: float) -> Vehicle:
        """Find the autopilot (heartbeat) and return what it is."""
        ...

    def upload(self, items: Sequence[MissionItem], mission_type: int,
               progress: Progress | None = None) -> UploadResult:
        """Put ``items`` (numbered 0..n-1) on the vehicle as ``mission_type``."""
        ...

    def download(self, mission_type: int, progress: Progress | None = None
                 ) -> list[MissionItem]:
        """Read what the vehicle stores as ``mission_type``."""
        ...

    def start(self, items: Sequence[MissionItem], log: Callable[[str], None] | None = None
              ) -> StartRecord:
        """AUTO, arm, start; each step acknowledged."""
        ...

    def close(self) -> None: ...


class PymavlinkBackend:
    """Our own mission-protocol client over a pymavlink link (the default backend)."""

    name = "pymavlink"

    def __init__(self, url: str, *, baud: int | None = None, signing_key: bytes | None = None,
                 deadline: float, target_system: int | None = None):
        self.deadline = deadline
        self.target_system = target_system
        self.link = open_link(url, baud=baud, signing_key=signing_key)
        self.vehicle: Vehicle | None = None
        self.client: MissionClient | None = None

    def connect(self, heartbeat_timeout_s: float) -> Vehicle:
        wait_s = max(0.0, min(heartbeat_timeout_s, self.deadline - time.monotonic()))
        self.vehicle = find_autopilot(self.link, timeout_s=wait_s,
                                      target_system=self.target_system)
        self.client = MissionClient(self.link, self.vehicle, deadline=self.deadline)
        return self.vehicle

    def _connected(self) -> tuple[MissionClient, Vehicle]:
        if self.client is None or self.vehicle is None:
            raise LinkError("not connected to a vehicle (connect first)")
        return self.client, self.vehicle

    def upload(self, items: Sequence[MissionItem], mission_type: int,
               progress: Progress | None = None) -> UploadResult:
        return self._connected()[0].upload(items, mission_type, progress)

    def download(self, mission_type: int, progress: Progress | None = None
                 ) -> list[MissionItem]:
        return self._connected()[0].download(mission_type, progress)

    def start(self, items: Sequence[MissionItem], log: Callable[[str], None] | None = None
              ) -> StartRecord:
        return start_mission(self.link, self._connected()[1], items, deadline=self.deadline,
                             log=log)

    def close(self) -> None:
        self.link.close()


def run_upload(
    source,
    backend: UploadBackend,
    *,
    verify: bool = False,
    start: bool = False,
    heartbeat_timeout_s: float = 10.0,
    progress_factory=None,
    log=None,
) -> UploadReport:
    """Find the vehicle, upload mission (+ fence), optionally verify and start it.

    ``source`` is a ``formats.mission_source.MissionSource`` (items, fence, home, outdir);
    the mavlink package does not import formats, so the dependency runs one way.

    ``progress_factory(label)`` returns a ``Progress`` callable (or None); ``log(text)``
    receives one-line status messages. Every failure is a ProteanError.
    """
    def say(text):
        if log:
            log(text)

    def bar(label):
        return progress_factory(label) if progress_factory else None

    vehicle = backend.connect(heartbeat_timeout_s)
    layout = source.layout.stored(vehicle.home_is_item0)
    say(f"found {vehicle.describe()}"
        + (f", home goes in item {layout.home}" if layout.home is not None else ""))
    items = with_home(source.items, vehicle, source.home_lonlat_alt)
    fence = renumber(source.fence, MAV_MISSION_TYPE_FENCE)

    p = bar("mission upload")
    res = backend.upload(items, MAV_MISSION_TYPE_MISSION, p)
    _finish(p)
    note = " (acknowledgement lost; confirmed by reading back)" if res.confirmed_by_readback else ""
    say(f"mission: {res.count} items uploaded in {res.elapsed_s:.2f} s "
        f"({res.items_per_s:.0f} items/s, {res.retransmissions} re-sent){note}")
    fres = None
    if fence:
        p = bar("fence upload")
        fres = backend.upload(fence, MAV_MISSION_TYPE_FENCE, p)
        _finish(p)
        say(f"fence: {fres.count} items uploaded in {fres.elapsed_s:.2f} s")

    if verify:
        p = bar("mission verify")
        stored = backend.download(MAV_MISSION_TYPE_MISSION, p)
        _finish(p)
        diff = compare_items(items, stored, home=layout.home)
        if diff:
            raise LinkError(f"verify failed: {diff}")
        if fence:
            stored_f = backend.download(MAV_MISSION_TYPE_FENCE)
            diff = compare_items(fence, stored_f)
            if diff:
                raise LinkError(f"verify failed (fence): {diff}")
        skipped = (f" (item {layout.home}, home, is the vehicle's own)"
                   if layout.home is not None else "")
        say(f"verified: the vehicle holds exactly the planned {len(items)} items"
            + (f" and {len(fence)} fence items" if fence else "") + skipped)

    started = None
    start_file = None
    if start:
        started = backend.start(items, log=say)
        start_file = str(write_start_file(source, vehicle, started, len(items)))
        say(f"mission started at {started.started_iso} (recorded in {start_file})")
    return UploadReport(vehicle, res, fres, verify, started, start_file, tuple(items), layout)


def _finish(p) -> None:
    if p is not None and hasattr(p, "finish"):
        p.finish()
