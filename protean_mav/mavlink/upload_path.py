"""Which way a mission travels: MAVLink FTP (ArduPilot's @MISSION file) or the mission
protocol, chosen per vehicle (``--via auto|ftp|mission``) and reported.

``ChosenPath`` wraps a mission-protocol backend (``upload.PymavlinkBackend`` or the
MAVSDK one) with the same interface ``upload.run_upload`` uses. With FTP chosen, the
mission is written as one file and every plan is read back as a file (a burst read, not
one round trip per item); the fence still goes up by the mission protocol, because
ArduPilot applies an uploaded file to the mission whatever its name (see sitl/ftp.py).

``auto`` takes FTP when the vehicle advertises MAV_PROTOCOL_CAPABILITY_FTP in
AUTOPILOT_VERSION *and* ``@MISSION/mission.dat`` opens (PX4 advertises FTP but has no such
file); otherwise the mission protocol. ``ftp`` insists (a one-line error if either check
fails), ``mission`` never asks.
"""

from __future__ import annotations

import time

from ..errors import LinkError
from ..mission.mavlink_enums import MAV_MISSION_TYPE_FENCE, MAV_MISSION_TYPE_MISSION
from .ftp import mission_dat as mf
from .ftp.client import FtpError
from .ftp.protocol import ERR_FILE_NOT_FOUND
from .ftp_transfer import FtpAdvert, FtpLink, NoSpaceError, decode_plan, read_plan, write_mission
from .mission_client import MissionClient, UploadResult
from .mission_protocol.client import Download

VIA_CHOICES = ("auto", "ftp", "mission")


class ChosenPath:
    def __init__(self, backend, via: str = "auto", log=None, *,
                 read_mission_first: bool = False):
        if via not in VIA_CHOICES:
            raise ValueError(f"via must be one of {VIA_CHOICES}")
        self.backend = backend
        self.via = via
        # upload reads the vehicle's mission first (its backup): with FTP, that read is
        # the probe of @MISSION, and the first download(mission) returns it
        self.read_mission_first = read_mission_first
        self._read_first: bytes | None = None
        self._fence_read: Download | None = None  # a mission-protocol fence read, running
        self.log = log or (lambda _text: None)
        self.name = backend.name
        self.path = "mission"  # decided in connect()
        self.ftp: FtpLink | None = None

    def connect(self, heartbeat_timeout_s: float):
        vehicle = self.backend.connect(heartbeat_timeout_s)
        self.vehicle = vehicle
        self.path, self.why = self._choose(vehicle)
        self._told = False
        return vehicle

    def _tell(self) -> None:
        """Say once, before the first transfer, which path this run takes."""
        if self._told:
            return
        self._told = True
        if self.path == "ftp":
            self.log("path: MAVLink FTP (ArduPilot's @MISSION/@FENCE/@RALLY files)")
        else:
            self.log(f"path: mission protocol ({self.why})")

    def _choose(self, vehicle) -> tuple[str, str]:
        if self.via == "mission":
            return "mission", "--via mission"
        link = getattr(self.backend, "link", None)
        if link is None:
            return self._no_ftp(f"the {self.backend.name} backend has no MAVLink FTP client")
        deadline = self.backend.deadline
        ftp = FtpLink(link, vehicle, deadline=deadline)
        # The advertisement and the file are asked for at once (one round trip, not two,
        # and no 3 s wait for a vehicle that never answers AUTOPILOT_VERSION but serves
        # the file); the file that opens decides, the advertisement says why when not.
        now = time.monotonic()
        adv = FtpAdvert(link, vehicle, now, timer=ftp.client.timer,
                        timeout_s=min(3.0, max(0.0, deadline - now)))
        path = mf.PATHS[MAV_MISSION_TYPE_MISSION]
        start = (ftp.client.read(path, now) if self.read_mission_first
                 else ftp.client.probe(path, now))
        client = getattr(self.backend, "client", None)
        if self.read_mission_first and isinstance(client, MissionClient):
            # the fence's backup meanwhile, by the mission protocol (one FTP file at a time)
            self._fence_read = client.start_download(MAV_MISSION_TYPE_FENCE)
        try:
            got = ftp.run(start, beside=_Beside(link, adv, self._fence_read))
        except (FtpError, LinkError) as exc:
            self._fence_read = None  # its answers may be missed from here: asked again
            if adv.wait(deadline) is not True:
                return self._no_ftp(f"{vehicle.describe()} does not advertise MAVLink FTP")
            if isinstance(exc, FtpError) and exc.nak == ERR_FILE_NOT_FOUND:
                return self._no_ftp(f"{vehicle.describe()} serves FTP but has no {path}")
            return self._no_ftp(f"FTP probe of {path} failed: {exc}")
        if got is None:  # abandoned: no FTP answer, and no FTP advertised (or no answer)
            return self._no_ftp(f"{vehicle.describe()} does not advertise MAVLink FTP")
        if self.read_mission_first:
            self._read_first = got
        self.ftp = ftp
        return "ftp", ""

    def _no_ftp(self, why: str) -> tuple[str, str]:
        if self.via == "ftp":
            raise LinkError(f"--via ftp: {why}")
        return "mission", why

    def upload(self, items, mission_type, progress=None) -> UploadResult:
        self._tell()
        self._read_first = self._fence_read = None  # no longer what the vehicle holds
        if self.path != "ftp" or mission_type != MAV_MISSION_TYPE_MISSION:
            if self.path == "ftp":
                self.log("fence: by the mission protocol (ArduPilot applies an FTP upload "
                         "to the mission only)")
            return self.backend.upload(items, mission_type, progress)
        ftp = self.ftp
        assert ftp is not None  # path "ftp" is chosen only with a link
        t0 = time.monotonic()
        r0 = ftp.client.retransmissions
        try:
            write_mission(ftp, items, progress)
        except NoSpaceError:
            # FTP cannot say how many items fit; the mission protocol's NO_SPACE answer and
            # capacity probe can, so the user learns by how much to shorten the mission
            self.log("mission: no room for the file; asking by the mission protocol")
            return self.backend.upload(items, mission_type, progress)
        if progress is not None:
            progress(len(items), len(items))
        return UploadResult(len(items), time.monotonic() - t0,
                            ftp.client.retransmissions - r0)

    def download(self, mission_type, progress=None):
        self._tell()
        if mission_type == MAV_MISSION_TYPE_FENCE and self._fence_read is not None:
            machine, self._fence_read = self._fence_read, None
            items = self.backend.client.finish(machine)
            if progress is not None:
                progress(len(items), len(items))
            return items
        if self.path != "ftp":
            return self.backend.download(mission_type, progress)
        assert self.ftp is not None
        if mission_type == MAV_MISSION_TYPE_MISSION and self._read_first is not None:
            raw, self._read_first = self._read_first, None
            return decode_plan(raw, mission_type, progress)
        return read_plan(self.ftp, mission_type, progress)

    def start(self, items, log=None):
        return self.backend.start(items, log=log)

    def close(self) -> None:
        self.backend.close()


class _Beside:
    """What runs beside the FTP probe on the same link: the advertisement question, and
    (for an upload) the mission-protocol download of the fence, whose messages are
    sent and fed here until ``MissionClient.finish`` takes it over."""

    def __init__(self, link, adv: FtpAdvert, machine=None):
        self.link, self.adv, self.machine = link, adv, machine

    def _send(self, out) -> None:
        for m in out:
            self.link.mav.send(m)

    def stop(self, heard_ftp: bool, now: float) -> bool:
        return self.adv.stop(heard_ftp, now)

    def poll(self, now: float) -> None:
        self.adv.poll(now)
        if self.machine is not None and not self.machine.done:
            self._send(self.machine.poll(now))

    def feed(self, msg, now: float) -> None:
        self.adv.feed(msg, now)
        if self.machine is not None and not self.machine.done:
            self._send(self.machine.feed(msg, now))

    @property
    def next_due(self) -> float | None:
        due = [d for d in (self.adv.next_due,
                           self.machine.next_due() if self.machine is not None
                           and not self.machine.done else None) if d is not None]
        return min(due) if due else None
