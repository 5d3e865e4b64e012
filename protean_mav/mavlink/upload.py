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

from ..errors import LinkError, MissionInputError
from ..mission.items import (
    MAX_PLAN_ITEMS,
    MissionItem,
    compare_items,
    home_item,
    renumber,
    with_home_item,
)
from ..mission.layout import MissionLayout
from ..mission.mavlink_enums import MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_MISSION, TYPE_NAMES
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
    on_connected=None,
) -> UploadReport:
    """Find the vehicle, put mission and fence on it as one transaction, optionally verify
    and start it.

    ``source`` is a ``formats.mission_source.MissionSource`` (items, fence, home, outdir);
    the mavlink package does not import formats, so the dependency runs one way.

    The transaction (docs/upload.md): the 16-bit counts are checked before anything is
    sent; the vehicle's mission and fence are read first; the fence goes up before the
    mission (ArduPilot and protean-sitl keep a fence until a new one is complete, while
    ArduPilot writes mission items as they arrive); if either upload fails, what it may
    have changed is put back from what was read, so the vehicle ends with the old mission
    and fence or the new ones. A .plan says what the fence is, an empty one included (as
    QGroundControl's Upload writes mission, fence and rally points); a .waypoints file
    leaves the vehicle's fence alone.

    ``progress_factory(label)`` returns a ``Progress`` callable (or None); ``log(text)``
    receives one-line status messages; ``on_connected(vehicle)``, if given, is called once
    the vehicle is found, before the backup is read (to ask for what is needed after the
    upload while it runs). Every failure is a ProteanError.
    """
    def say(text):
        if log:
            log(text)

    def bar(label):
        return progress_factory(label) if progress_factory else None

    check_plan_sizes(source.layout.items, source.layout.fence_items)  # before connecting
    vehicle = backend.connect(heartbeat_timeout_s)
    if on_connected is not None:
        on_connected(vehicle)
    layout = source.layout.stored(vehicle.home_is_item0)
    say(f"found {vehicle.describe()}"
        + (f", home goes in item {layout.home}" if layout.home is not None else ""))
    items = with_home(source.items, vehicle, source.home_lonlat_alt)
    fence = renumber(source.fence, MAV_MISSION_TYPE_FENCE)
    check_plan_sizes(layout.items, layout.fence_items)  # ArduPilot's home item included
    check_fence_fits(fence, vehicle)

    tx = _Transaction(backend, layout, say, bar)
    tx.read_backup(with_fence=bool(fence) or getattr(source, "carries_fence", False),
                   need_fence=bool(fence))
    fres = None
    if fence or tx.backup.get(MAV_MISSION_TYPE_FENCE):
        fres = tx.write(fence, MAV_MISSION_TYPE_FENCE)
        if fence:
            say(f"fence: {fres.count} items uploaded in {fres.elapsed_s:.2f} s")
        else:
            say(f"fence: cleared the vehicle's {len(tx.backup[MAV_MISSION_TYPE_FENCE])} "
                "items (the plan has no fence)")
    res = tx.write(items, MAV_MISSION_TYPE_MISSION)
    note = " (acknowledgement lost; confirmed by reading back)" if res.confirmed_by_readback else ""
    say(f"mission: {res.count} items uploaded in {res.elapsed_s:.2f} s "
        f"({res.items_per_s:.0f} items/s, {res.retransmissions} re-sent){note}")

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
    return UploadReport(vehicle, res, fres if fence else None, verify, started, start_file,
                        tuple(items), layout)


def check_plan_sizes(mission_items: int, fence_items: int) -> None:
    """MAVLink's MISSION_COUNT is 16-bit: refuse a plan over 65,535 items before anything
    is sent (as uploaded: with the home item ArduPilot keeps at 0)."""
    for name, n in (("mission", mission_items), ("fence", fence_items)):
        if n > MAX_PLAN_ITEMS:
            raise MissionInputError(
                f"the {name} has {n:,} items; MAVLink counts them in 16 bits, at most "
                f"{MAX_PLAN_ITEMS:,} per plan: nothing was sent"
                + ("; simplify the boundary and obstacles" if name == "fence" else ""))


#: ArduPilot stores a fence polygon's vertex count in a uint8 (MissionItemProtocol_Fence.cpp,
#: convert_MISSION_ITEM_INT_to_AC_PolyFenceItem: param1 outside 0..255 is INVALID_PARAM1).
ARDUPILOT_MAX_POLYGON_VERTICES = 255


def check_fence_fits(fence: Sequence[MissionItem], vehicle: Vehicle) -> None:
    """Refuse, before anything is sent, a fence polygon ArduPilot would NAK part-way."""
    if not vehicle.home_is_item0:  # ArduPilot (what keeps home as item 0)
        return
    for it in fence:
        if it.param1 > ARDUPILOT_MAX_POLYGON_VERTICES:
            raise MissionInputError(
                f"fence polygon of {int(it.param1)} vertices (from item {it.seq}): ArduPilot "
                f"takes at most {ARDUPILOT_MAX_POLYGON_VERTICES} per polygon; simplify the "
                "boundary or obstacle in the mission file: nothing was sent")


class _Transaction:
    """The vehicle's plans before the upload, the writes done, and putting them back."""

    def __init__(self, backend: UploadBackend, layout: MissionLayout, say, bar):
        self.backend = backend
        self.layout = layout  # the mission as the vehicle stores it
        self.say = say
        self.bar = bar
        self.backup: dict[int, list[MissionItem]] = {}
        self.written: list[int] = []

    def read_backup(self, *, with_fence: bool, need_fence: bool) -> None:
        """Read what the vehicle holds now. A vehicle that will not give its fence, when
        the plan has none, keeps it untouched (nothing to put back then)."""
        kinds = [MAV_MISSION_TYPE_MISSION] + ([MAV_MISSION_TYPE_FENCE] if with_fence else [])
        for mtype in kinds:
            try:
                self.backup[mtype] = list(self.backend.download(mtype))
            except LinkError as exc:
                if mtype == MAV_MISSION_TYPE_FENCE and not need_fence:
                    self.say(f"fence: left as it is (reading it failed: {exc})")
                    continue
                raise LinkError(f"{exc} (reading the vehicle's plans before the upload: "
                                "nothing was sent)") from None
        held = [f"{len(self.backup[t])} {TYPE_NAMES[t]} items" for t in self.backup]
        self.say(f"backup: the vehicle holds {' and '.join(held)}; they are put back if "
                 "this upload fails")

    def write(self, items: Sequence[MissionItem], mtype: int) -> UploadResult:
        p = self.bar(f"{TYPE_NAMES[mtype]} upload")
        try:
            res = self.backend.upload(items, mtype, p)
        except LinkError as exc:
            _finish(p)
            raise LinkError(f"{exc}; {self.roll_back(mtype)}") from None
        _finish(p)
        self.written.append(mtype)
        return res

    def roll_back(self, failed: int) -> str:
        """Put the vehicle back as it was; a sentence saying what it holds now."""
        changed = []
        try:
            # the failed plan: changed only on a vehicle that stores items as they arrive
            # (ArduPilot's mission, also after a NO_SPACE capacity probe): read and compare
            now = self.backend.download(failed)
            home = self.layout.home if failed == MAV_MISSION_TYPE_MISSION else None
            if compare_items(self.backup[failed], now, home=home) is not None:
                self.backend.upload(self.backup[failed], failed)
                changed.append(TYPE_NAMES[failed])
            for mtype in reversed(self.written):  # complete writes: put the old plan back
                self.backend.upload(self.backup[mtype], mtype)
                changed.append(TYPE_NAMES[mtype])
        except LinkError:
            return self._unknown(failed)
        if changed:
            return (f"put back the vehicle's previous {' and '.join(changed)}: it holds its "
                    "old mission and fence")
        return "nothing was changed: the vehicle keeps its old mission and fence"

    def _unknown(self, failed: int) -> str:
        """What the vehicle may hold when it could not be read or written back."""
        if failed == MAV_MISSION_TYPE_FENCE and not self.written:
            return ("the vehicle did not answer again; the mission was not touched, and "
                    "ArduPilot and protean-sitl keep the old fence until a new one is "
                    "complete (docs/upload.md)")
        fence = " the new fence with" if MAV_MISSION_TYPE_FENCE in self.written else ""
        return (f"the vehicle did not answer again to take its old plans back: it may hold"
                f"{fence} its old mission (protean-sitl) or{fence and ' with'} part of the "
                "new mission (ArduPilot); upload again when the link is back")


def _finish(p) -> None:
    if p is not None and hasattr(p, "finish"):
        p.finish()
