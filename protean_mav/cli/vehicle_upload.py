"""One vehicle's upload as the `upload` command runs it (cli/upload.py for one mission,
cli/upload_fleet.py for each vehicle of a fleet): the flags that go together, the upload
with its report lines, and the check that a --keep-time key is the uploaded mission's."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import click

if TYPE_CHECKING:
    from ..mavlink.firmware import VersionWatch
    from ..mavlink.upload import UploadBackend


def check_flags(restore, start, verify, keep_time, backend) -> None:
    from ..errors import MissionInputError

    if restore and (start or verify or keep_time):
        raise MissionInputError("--restore-params uploads nothing: use it alone")
    if keep_time and backend != "pymavlink":
        raise MissionInputError("--keep-time needs --backend pymavlink")
    if restore and backend != "pymavlink":
        raise MissionInputError("--restore-params needs --backend pymavlink")


class VehicleUpload:
    """One vehicle's upload on its own link: ``send`` (the transaction, then the
    acceptance-radius parameter), ``start``, ``done`` (the status line), ``close``."""

    def __init__(self, src, url, target_system, *, baud, verify, signing_key, timeout_s,
                 backend, via, no_set_params, quiet_unsigned, label: str = ""):
        from ..mavlink.upload_path import ChosenPath

        self.src, self.verify, self.backend = src, verify, backend
        self.no_set_params, self.timeout_s = no_set_params, timeout_s
        self.deadline = time.monotonic() + timeout_s
        self.say = lambda text: click.echo(f"protean-mav: {label}{text}")
        key = None
        if signing_key is not None:
            from ..mavlink.signing import load_signing_key

            key = load_signing_key(signing_key)
        be: UploadBackend
        # AUTOPILOT_VERSION (whoever asks: the FTP check does) for the copter speed rule;
        # the mavsdk backend has no link of ours to watch (nor imports the other backend)
        self.versions: VersionWatch | None = None
        if backend == "mavsdk":
            from ..mavlink.mavsdk_backend import MavsdkBackend

            be = MavsdkBackend(url, baud=baud, signing_key=key, deadline=self.deadline,
                               target_system=target_system)
        else:
            from ..mavlink.firmware import VersionWatch
            from ..mavlink.upload import PymavlinkBackend

            be = PymavlinkBackend(url, baud=baud, signing_key=key, deadline=self.deadline,
                                  target_system=target_system)
            self.versions = VersionWatch(be.link)
        if key is None and not quiet_unsigned:
            self.say(UNSIGNED_WARNING)
        # the parameter protocol and keep-time talk on the mission-protocol backend's own
        # link; the mission itself goes the way --via chooses. Its ``link`` is used only
        # with the pymavlink backend (--restore-params and --keep-time refuse another).
        self.link_be: Any = be
        self.be = ChosenPath(be, via, log=self.say, read_mission_first=True)  # backup read
        self.report: Any = None

    def restore(self) -> None:
        from ..mavlink.params import ParamClient, restore_params

        vehicle = self.link_be.connect(min(10.0, self.timeout_s))
        self.say(restore_params(ParamClient(self.link_be.link, vehicle, deadline=self.deadline),
                                self.src.outdir))

    def send(self) -> None:
        from ..mavlink.params import (
            ParamClient,
            apply_acceptance_radius,
            mission_radius_m,
            radius_param,
        )
        from ..mavlink.takeoff_speed import check_takeoff_speed
        from ..mavlink.transfer_progress import TransferProgress
        from ..mavlink.upload import run_upload

        src, link_be = self.src, self.link_be
        params: dict[str, ParamClient] = {}

        def ask_radius_early(vehicle) -> None:
            # the radius parameter and the firmware version are asked for while the mission
            # goes up (a round trip less each)
            if self.versions is not None and vehicle.is_ardupilot and vehicle.is_copter:
                self.versions.ask(vehicle)
            rp = radius_param(vehicle)
            if self.backend == "pymavlink" and rp is not None and mission_radius_m(src.items):
                params["client"] = ParamClient(link_be.link, vehicle, deadline=self.deadline)
                params["client"].ask_early(rp.name)

        self.report = report = run_upload(
            src, self.be, verify=self.verify, start=False,
            heartbeat_timeout_s=min(10.0, self.timeout_s),
            progress_factory=TransferProgress,
            log=self.say,
            on_connected=ask_radius_early,
        )
        if self.backend != "pymavlink":
            copter = report.vehicle.is_ardupilot and report.vehicle.is_copter
            self.say("warning: the mavsdk backend does not check the vehicle's "
                     "acceptance-radius parameter" + (" nor its firmware (ArduCopter 4.2-4.4 "
                                                      "needs WPNAV_SPEED set)" if copter else "")
                     + "; use --backend pymavlink to have it set")
            return
        client = params.get("client") or ParamClient(link_be.link, report.vehicle,
                                                     deadline=self.deadline)
        radius_m = mission_radius_m(report.uploaded_items)
        if radius_m is not None:
            self.say(apply_acceptance_radius(client, radius_m, src.outdir,
                                             set_params=not self.no_set_params))
        for line in check_takeoff_speed(client, report.uploaded_items, src.outdir,
                                        deadline=self.deadline, versions=self.versions,
                                        set_params=not self.no_set_params):
            self.say(line)

    def start(self):
        from ..mavlink.control import write_start_file

        report = self.report
        started = self.be.start(report.uploaded_items, log=self.say)
        start_file = write_start_file(self.src, report.vehicle, started,
                                      len(report.uploaded_items))
        self.say(f"mission started at {started.started_iso} ({started.start.clock_name}; "
                 f"recorded in {start_file})")
        return started

    def done(self, started) -> None:
        report = self.report
        self.say(f"done: {report.mission.count} mission items"
                 + (f", {report.fence.count} fence items" if report.fence else "")
                 + (", verified" if report.verified else "")
                 + (f", started {started.started_iso}" if started else ""))

    def close(self) -> None:
        self.be.close()


UNSIGNED_WARNING = (
    "warning: unsigned link: anyone in radio range can send this vehicle a mission or a "
    "command; --signing-key FILE signs every packet (it does not encrypt: the waypoints "
    "cross the link in the clear either way); --no-signing-warning hides this")


def check_key_matches(replay, src) -> None:
    """The key must be the one this mission was planned with (allies replay from it)."""
    from ..errors import KeyFileError
    from ..planning.key_binding import key_mismatch

    why = key_mismatch(replay.planned, src.items, layout=src.layout)
    if why is not None:
        raise KeyFileError(f"the key belongs to another mission than the one uploaded: "
                           f"{src.path} has {why}")
