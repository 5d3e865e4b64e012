"""The mission-protocol client over a pymavlink link: a thin driver of
``mission_protocol.client`` (upload, download, clear).

The state machines decide what to send and when; this module owns the socket and the
clock: it feeds every message the link delivers, polls when a timeout is due, sends what
they return, and turns a failure into one LinkError sentence (adding, when the vehicle
never answered, a hint about MAVLink signing).
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from ..errors import LinkError
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from .autopilot import Vehicle
from .link import Link
from .mission_protocol.client import (
    Clear,
    Download,
    PartialWrite,
    PartialWriteResult,
    Progress,
    Upload,
    UploadResult,
)
from .mission_protocol.timer import RoundTripTimer

__all__ = ["DOWNLOAD_WINDOW", "MissionClient", "PartialWriteResult", "PartialWriteUnsupported",
           "UploadResult", "download_window", "write_partial"]


#: Item requests in flight in a download from ArduPilot: MAVProxy's ``wp list`` window
#: (MAVProxy/modules/lib/mission_item_protocol.py, ``missing_wps_to_request``), so the
#: vehicle's radio never holds more item answers than a real ground station asks for.
DOWNLOAD_WINDOW = 5


def download_window(vehicle: Vehicle) -> int:
    """Item requests a download from ``vehicle`` keeps in flight: ``DOWNLOAD_WINDOW`` on
    ArduPilot, which answers each request on its own, one at a time elsewhere (PX4 ends a
    download on a request out of turn; see ``mission_protocol.client.Download``)."""
    return DOWNLOAD_WINDOW if vehicle.is_ardupilot else 1


class PartialWriteUnsupported(LinkError):
    """The vehicle has no partial mission writes (MISSION_WRITE_PARTIAL_LIST answered
    MAV_MISSION_UNSUPPORTED, or ignored while its heartbeat came): a LinkError a caller can
    tell apart from a lost link or a refused write."""


class MissionClient:
    """Mission-protocol client for one vehicle on one link.

    ``deadline`` is an absolute ``time.monotonic()`` after which every operation gives up
    with a LinkError; ``step_timeout_s`` is the ceiling of the adaptive per-step timeout,
    ``retries`` the number of consecutive silent steps tolerated (see
    ``mission_protocol.client`` for how it stretches while the vehicle is still heard).
    """

    def __init__(
        self,
        link: Link,
        vehicle: Vehicle,
        *,
        deadline: float | None = None,
        step_timeout_s: float = 1.5,
        min_step_timeout_s: float = 0.02,
        retries: int = 8,
        link_lost_s: float = 3.0,
    ):
        self.link = link
        self.vehicle = vehicle
        self.deadline = deadline if deadline is not None else time.monotonic() + 3600.0
        self.retries = retries
        self.link_lost_s = link_lost_s
        self.timer = RoundTripTimer(floor_s=min_step_timeout_s, ceiling_s=step_timeout_s,
                                    initial_s=min(1.0, step_timeout_s))
        self.retransmissions = 0
        self.partial_writes_seen = False  # the vehicle has taken a partial write
        self._last_heard = time.monotonic()

    def _kw(self, mission_type: int, progress: Progress | None) -> dict:
        return dict(own=(self.link.source_system, self.link.source_component),
                    target=(self.vehicle.system_id, self.vehicle.component_id),
                    mission_type=mission_type, timer=self.timer, deadline=self.deadline,
                    retries=self.retries, link_lost_s=self.link_lost_s,
                    last_heard=self._last_heard, peer_name=self.vehicle.describe(),
                    progress=progress)

    @property
    def download_window(self) -> int:
        return download_window(self.vehicle)

    def _run(self, machine):
        for m in machine.start(time.monotonic()):
            self.link.mav.send(m)
        return self.finish(machine)

    def start_download(self, mission_type: int) -> Download:
        """Ask for the vehicle's ``mission_type`` plan and return the running download: the
        caller feeds it while it drives the link for something else (``feed``/``poll``,
        sending what they return), then ``finish`` drives it to its end."""
        machine = Download(window=self.download_window, **self._kw(mission_type, None))
        for m in machine.start(time.monotonic()):
            self.link.mav.send(m)
        return machine

    def finish(self, machine):
        """Drive a started state machine to its end: its result, or LinkError."""
        send = self.link.mav.send
        try:
            while not machine.done:
                msg = self.link.recv(machine.next_due())
                now = time.monotonic()
                out = machine.feed(msg, now) if msg is not None else []
                if not machine.done:
                    out += machine.poll(now)
                for m in out:
                    send(m)
        except KeyboardInterrupt:
            # Interrupted (Ctrl-C): MISSION_ACK(OPERATION_CANCELLED), so the vehicle stops
            # waiting for items and keeps its previous plan.
            for m in machine.cancel(time.monotonic()):
                send(m)
            raise
        finally:
            self.retransmissions += machine.retransmissions
            self._last_heard = machine.last_heard
        if machine.error is not None:
            if machine.error.kind == "unsupported":
                raise PartialWriteUnsupported(machine.error.text)
            raise LinkError(self._sentence(machine.error))
        return machine.result

    def _sentence(self, error) -> str:
        if error.kind != "no_answer":
            return error.text
        if not self.link.signed:
            return error.text + " — is the vehicle expecting signed MAVLink?"
        if self.link.signing_rejects:
            return (error.text + f" — {self.link.signing_rejects} packets came unsigned or "
                    f"signed with another key; does the vehicle use this signing key?")
        return error.text

    def upload(self, items: Sequence[MissionItem], mission_type: int = MAV_MISSION_TYPE_MISSION,
               progress: Progress | None = None) -> UploadResult:
        """Upload ``items`` (numbered 0..n-1 by the caller); LinkError on any failure."""
        return self._run(Upload(items, readback_window=self.download_window,
                                **self._kw(mission_type, progress)))

    def write_partial(self, items: Sequence[MissionItem], start_seq: int,
                      mission_type: int = MAV_MISSION_TYPE_MISSION,
                      progress: Progress | None = None) -> PartialWriteResult:
        """Replace slots ``start_seq..start_seq+len(items)-1`` of the stored plan with
        ``items`` (renumbered to those slots), the other slots untouched; one past the end
        appends. PartialWriteUnsupported when the vehicle has no partial writes, LinkError
        on any other failure (MAV_MISSION_* code in the sentence)."""
        # once this vehicle has taken a partial write, silence is loss, never "unsupported"
        result = self._run(PartialWrite(items, start_seq, known_supported=self.partial_writes_seen,
                                        readback_window=self.download_window,
                                        **self._kw(mission_type, progress)))
        self.partial_writes_seen = True
        return result

    def download(self, mission_type: int = MAV_MISSION_TYPE_MISSION,
                 progress: Progress | None = None) -> list[MissionItem]:
        """Read what the vehicle stores; LinkError on failure."""
        return self._run(Download(window=self.download_window,
                                  **self._kw(mission_type, progress)))

    def clear(self, mission_type: int = MAV_MISSION_TYPE_MISSION) -> None:
        self._run(Clear(**self._kw(mission_type, None)))


def write_partial(link: Link, items: Sequence[MissionItem], start_seq: int, *,
                  vehicle: Vehicle, mission_type: int = MAV_MISSION_TYPE_MISSION,
                  progress: Progress | None = None, **client_kw) -> PartialWriteResult:
    """One partial write over ``link`` to ``vehicle`` (see ``MissionClient.write_partial``;
    ``client_kw`` are MissionClient's: deadline, step_timeout_s, retries, ...). A caller
    writing again and again (the patrol) keeps one MissionClient instead, so the measured
    round trip carries over from one write to the next."""
    client = MissionClient(link, vehicle, **client_kw)
    return client.write_partial(items, start_seq, mission_type, progress)
