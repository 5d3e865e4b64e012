"""protean-mav upload: put a planned mission (and fence) on the vehicle, verify, start."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import click

from ..errors import ProteanError
from .key_access import key_access_options


@click.command(
    "upload",
    epilog="""\b
Examples:
  protean-mav upload out/campus --connect udpout:192.168.1.20:14550 --verify
  protean-mav upload out/campus/mission.plan --connect /dev/ttyUSB0 --baud 57600 \\
      --signing-key team.sig --verify --start
  protean-mav upload mission.waypoints --connect udpin:0.0.0.0:14550 --backend mavsdk
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --start --keep-time
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --restore-params
  protean-mav upload out/campus --connect udpout:127.0.0.1:14560 --via ftp --verify
  protean-mav upload out/fleet/fleet.json --connect udpin:0.0.0.0:14550 --start --keep-time
  protean-mav upload out/fleet/fleet.json --connect 11=udpout:10.0.0.11:14550 \
      --connect 12,13=udpout:10.0.0.12:14550 --verify --start

\b
SOURCE is a folder written by `protean-mav plan` (its mission.plan is used), a .plan
(mission and fence) or a .waypoints file. CONNECT uses pymavlink's syntax: udpin:HOST:PORT,
udpout:HOST:PORT, tcp:HOST:PORT, or a serial device with --baud. On ArduPilot the plan's
home goes in as item 0; PX4 and generic autopilots get the items as they are.
--via auto (the default) sends the mission as ArduPilot's @MISSION file over MAVLink FTP
when the vehicle offers it (many items per packet; --verify reads it back in a burst),
else by the mission protocol; the first status line names the path taken.
--start switches to AUTO, arms and starts the mission (each step confirmed by COMMAND_ACK)
and writes the acknowledged start time to OUTDIR/start.json for `watch` and ally replay.
ArduPilot Rover and Copter ignore the acceptance radius in the items and use WP_RADIUS /
WPNAV_RADIUS: when that is larger than the mission's radius, upload sets it (PARAM_SET
confirmed by PARAM_VALUE) and records the old value in OUTDIR/params-restore.json;
--restore-params puts it back (and uploads nothing); --no-set-params leaves it. PX4 honours
the items' radius. --keep-time (with --start) then runs `protean-mav keep-time` on this
link with OUTDIR/patrol.key until the mission ends.
The upload is one transaction: the vehicle's mission and fence are read first, the fence
goes up before the mission, and a failure puts the old ones back, so the vehicle ends with
the old mission and fence or the new ones (docs/upload.md says what holds where). A .plan
replaces the vehicle's fence, an empty one included; a .waypoints file leaves it.
Without --signing-key a one-line warning says the link is unsigned (MAVLink 2 signing
authenticates packets, it does not encrypt them).
Status goes to stdout, a failure to stderr as one line (exit code 3 for link problems).

\b
SOURCE may be a fleet file (plan --vehicles N; its folder's fleet.key checks it first):
every vehicle gets its own folder's mission, addressed by its system id (target_system),
over --connect given once (all vehicles on one link), once per vehicle (slot order) or as
SYSIDS=URL; --only SYSIDS takes some, in the order given. Each vehicle's upload is its own
transaction: one failing leaves its old mission and fence, the others keep what they
had before or were given, nothing is started, and the one line says which failed. With
--start the vehicles are started one after another once all are up; --keep-time then
holds them all to the fleet's one timetable (keep-time --fleet).""",
)
@click.argument("source", type=click.Path(path_type=Path))
@click.option("--connect", "urls", required=True, metavar="URL", multiple=True,
              help="Vehicle link, e.g. udpout:127.0.0.1:14550 or /dev/ttyUSB0 (with a fleet "
                   "file: once, once per vehicle, or SYSIDS=URL).")
@click.option("--baud", type=int, default=None, help="Serial baud rate (serial links only).")
@click.option("--verify", is_flag=True,
              help="Download the stored mission and compare it item by item, bit for bit.")
@click.option("--start", "start", is_flag=True,
              help="Set AUTO, arm, start the mission, record OUTDIR/start.json.")
@click.option("--signing-key", "signing_key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file (64 hex digits, mode 0600).")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=120.0,
              show_default=True, help="Upper bound on the whole command, seconds.")
@click.option("--backend", type=click.Choice(["pymavlink", "mavsdk"]), default="pymavlink",
              show_default=True, help="Mission-protocol client to use.")
@click.option("--target-system", type=click.IntRange(1, 255), default=None,
              help="System id of the vehicle, when several are on the link.")
@click.option("--via", type=click.Choice(["auto", "ftp", "mission"]), default="auto",
              show_default=True,
              help="MAVLink FTP (@MISSION file) when the vehicle has it, or insist on one path.")
@click.option("--no-set-params", "no_set_params", is_flag=True,
              help="Leave the vehicle's acceptance-radius parameter alone (warns).")
@click.option("--restore-params", "restore", is_flag=True,
              help="Put back the parameters an earlier upload changed; upload nothing.")
@click.option("--keep-time", "keep_time", is_flag=True,
              help="After --start, hold the vehicle to the key's timetable (keep-time).")
@click.option("--key", "key_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Mission key for --keep-time (default: OUTDIR/patrol.key).")
@click.option("--no-signing-warning", "quiet_unsigned", is_flag=True,
              help="Do not warn that the link is unsigned (no --signing-key).")
@click.option("--only", "only", default=None, metavar="SYSIDS",
              help="With a fleet file: these vehicles only, in this order (e.g. 13,11).")
@click.option("--drop-after", "drop_after_s", type=click.FloatRange(min=1.0), default=20.0,
              show_default=True, help="With a fleet file and --keep-time: drop a vehicle "
                                      "whose link is lost this long (its time, s).")
@key_access_options
def command(source, urls, baud, verify, start, signing_key, timeout_s, backend, target_system,
            via, no_set_params, restore, keep_time, key_path, quiet_unsigned, unlock, only,
            drop_after_s):
    """Upload a planned mission (and fence) to an autopilot over MAVLink."""
    from ..errors import MissionInputError
    from ..formats.mission_source import load_mission_source

    opts = dict(baud=baud, verify=verify, signing_key=signing_key, timeout_s=timeout_s,
                backend=backend, via=via, no_set_params=no_set_params,
                quiet_unsigned=quiet_unsigned)
    fleet_file = _fleet_file(source)
    if fleet_file is not None:
        if restore or target_system or key_path:
            raise MissionInputError("with a fleet file, --restore-params, --target-system "
                                    "and --key do not apply (each vehicle's come from it)")
        _upload_fleet(fleet_file, urls, only, start=start, keep_time=keep_time,
                      unlock=unlock, drop_after_s=drop_after_s, **opts)
        return
    if only:
        raise MissionInputError("--only picks vehicles of a fleet file")
    if len(urls) != 1:
        raise MissionInputError("--connect is given once (several only with a fleet file)")
    src = load_mission_source(source)

    if keep_time and not start:
        raise MissionInputError("--keep-time needs --start (it holds a started mission)")
    _check_flags(restore, start, verify, keep_time, backend)
    replay = None
    if keep_time:
        from ..planning.replay import Replay

        replay = Replay.from_key_file(key_path or Path(src.outdir) / "patrol.key", None, unlock)
        _check_key_matches(replay, src)
    up = _Upload(src, urls[0], target_system, **opts)
    try:
        if restore:
            up.restore()
            return
        up.send()
        started = up.start() if start else None
        up.done(started)
        if keep_time:
            from ..mavlink.keeper_link import run_keeper
            from ..planning.replay import Replay

            assert replay is not None and started is not None  # --keep-time needs --start
            run_keeper(up.link_be.link, up.report.vehicle, Replay(replay.planned, started.start))
    finally:
        up.close()


def _check_flags(restore, start, verify, keep_time, backend) -> None:
    from ..errors import MissionInputError

    if restore and (start or verify or keep_time):
        raise MissionInputError("--restore-params uploads nothing: use it alone")
    if keep_time and backend != "pymavlink":
        raise MissionInputError("--keep-time needs --backend pymavlink")
    if restore and backend != "pymavlink":
        raise MissionInputError("--restore-params needs --backend pymavlink")


class _Upload:
    """One vehicle's upload on its own link: ``send`` (the transaction, then the
    acceptance-radius parameter), ``start``, ``done`` (the status line), ``close``."""

    def __init__(self, src, url, target_system, *, baud, verify, signing_key, timeout_s,
                 backend, via, no_set_params, quiet_unsigned, label: str = ""):
        from ..mavlink.upload import UploadBackend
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
        if backend == "mavsdk":
            from ..mavlink.mavsdk_backend import MavsdkBackend

            be = MavsdkBackend(url, baud=baud, signing_key=key, deadline=self.deadline,
                               target_system=target_system)
        else:
            from ..mavlink.upload import PymavlinkBackend

            be = PymavlinkBackend(url, baud=baud, signing_key=key, deadline=self.deadline,
                                  target_system=target_system)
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
        from ..mavlink.transfer_progress import TransferProgress
        from ..mavlink.upload import run_upload

        src, link_be = self.src, self.link_be
        params: dict[str, ParamClient] = {}

        def ask_radius_early(vehicle) -> None:
            # the radius parameter is read while the mission goes up (one round trip less)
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
            self.say("warning: the mavsdk backend does not check the vehicle's "
                     "acceptance-radius parameter; use --backend pymavlink to have it set")
            return
        radius_m = mission_radius_m(report.uploaded_items)
        if radius_m is not None:
            client = params.get("client") or ParamClient(link_be.link, report.vehicle,
                                                         deadline=self.deadline)
            self.say(apply_acceptance_radius(client, radius_m, src.outdir,
                                             set_params=not self.no_set_params))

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


class FleetUploadError(ProteanError):
    """One vehicle of a fleet failed; the message says which and what the others hold."""

    def __init__(self, text: str, exit_code: int):
        super().__init__(text)
        self.exit_code = exit_code


def _fleet_file(source: Path) -> Path | None:
    """SOURCE as a fleet file: FILE.json of format protean-mav-fleet, or a folder holding
    fleet.json (and no mission.plan of its own)."""
    p = Path(source)
    if p.is_dir() and (p / "fleet.json").is_file() and not (p / "mission.plan").exists():
        return p / "fleet.json"
    if p.suffix == ".json" and p.is_file():
        from ..fleet.document import FORMAT

        try:
            head = p.read_bytes()[:4096]
        except OSError:
            return None
        if FORMAT.encode() in head:
            return p
    return None


def _upload_fleet(fleet_file: Path, urls, only, *, start, keep_time, unlock, drop_after_s,
                  **opts) -> None:
    """Every vehicle of the fleet (or --only's, in that order): all uploaded, then (with
    --start) all started one after another; a failing one stops the run before any start,
    naming it. Then --keep-time holds them all to the fleet's timetable."""
    from ..errors import MissionInputError
    from ..fleet.checks import check_fleet_folder, system_ids
    from ..fleet.records import connect_map
    from ..formats.mission_source import load_mission_source

    if keep_time and not start:
        raise MissionInputError("--keep-time needs --start (it holds a started mission)")
    _check_flags(False, start, opts["verify"], keep_time, opts["backend"])
    doc, _ = check_fleet_folder(fleet_file, fleet_file.parent / "fleet.key", unlock)
    ids = system_ids(doc)
    links = connect_map(urls, ids)
    order = ids if not only else _only(only, ids)
    by_id = {v["system_id"]: v for v in doc["vehicles"]}
    base = fleet_file.parent
    ups: list[tuple[int, _Upload]] = []
    done: list[int] = []
    try:
        for sid in order:
            src = load_mission_source(base / by_id[sid]["folder"])
            up = _Upload(src, links[sid], sid, label=f"vehicle {sid}: ", **opts)
            ups.append((sid, up))
            try:
                up.send()
            except ProteanError as exc:
                rest = [s for s in order if s != sid]
                held = (f"vehicle(s) {', '.join(map(str, done))} hold their new missions, "
                        if done else "")
                untouched = [s for s in rest if s not in done]
                raise FleetUploadError(
                    f"vehicle {sid}: {exc} (it keeps its old mission and fence; "
                    + held + (f"{', '.join(map(str, untouched))} untouched, " if untouched
                              else "")
                    + "none started)", exc.exit_code) from None
            done.append(sid)
        members = _fleet_members(doc, base, ups, unlock) if keep_time else None
        begun: list[int] = []
        for sid, up in ups:
            try:
                if start and opts["backend"] == "pymavlink":
                    up.link_be.link.discard_backlog()  # unread since its upload
                started = up.start() if start else None
            except ProteanError as exc:
                raise FleetUploadError(
                    f"vehicle {sid}: not started: {exc} (every vehicle holds its new "
                    f"mission; started: {', '.join(map(str, begun)) or 'none'})",
                    exc.exit_code) from None
            up.done(started)
            begun.append(sid)
            if members is not None:
                members[sid].start(started)
        click.echo(f"protean-mav: fleet: {len(ups)} vehicle(s) uploaded"
                   + (", started" if start else ""))
        if members is not None:
            from ..fleet.checks import load_fleet_key
            from ..mavlink.fleet_flight import open_fleet_links
            from ..mavlink.fleet_keeper import FleetKeeper
            from ..mission.start_time import parse_utc

            fkey = load_fleet_key(fleet_file.parent / "fleet.key", unlock)
            first = parse_utc(fkey.start_utc, source="fleet key").timestamp() \
                if fkey.start_utc else None
            # the time-keeper reads each link once: the vehicles sharing one are told
            # apart by system id (each upload had its own socket)
            for _, up in ups:
                up.close()
            shared = open_fleet_links({s: links[s] for s, _ in ups}, baud=opts["baud"],
                                      signing_key=opts["signing_key"])
            try:
                FleetKeeper(fleet_file.parent, fkey,
                            [m.member_on(shared[links[sid]]) for sid, m in members.items()],
                            float(doc["lap_s"]), start_unix_s=first,
                            drop_after_s=drop_after_s).run()
            finally:
                for link in shared.values():
                    link.close()
    finally:
        for _, up in ups:
            up.close()


class _Member:
    """A vehicle the time-keeper will hold once it is started: its key's schedule is
    computed before any vehicle starts (seconds of re-planning each), so the keeper runs
    from the first start on."""

    def __init__(self, slot, up, replay):
        self.slot, self.up, self.replay = slot, up, replay
        self.started: Any = None

    def start(self, started) -> None:
        self.started = started

    def member_on(self, link):
        """Its FleetMember on ``link`` (the one link of its URL)."""
        from ..mavlink.fleet_keeper import FleetMember
        from ..mavlink.keeper_link import KeeperRun
        from ..planning.replay import Replay

        vehicle, started = self.up.report.vehicle, self.started
        assert started is not None  # every member was started before the keeper runs
        run = KeeperRun(link, vehicle, Replay(self.replay.planned, started.start))
        return FleetMember(self.slot, vehicle.system_id, link, run,
                           started.started_utc.timestamp())


def _fleet_members(doc, base: Path, ups, unlock) -> dict:
    from ..planning.replay import Replay

    by_id = {v["system_id"]: v for v in doc["vehicles"]}
    out = {}
    for sid, up in ups:
        v = by_id[sid]
        replay = Replay.from_key_file(base / v["key"], None, unlock)
        _check_key_matches(replay, up.src)
        out[sid] = _Member(v["slot"], up, replay)
    return out


def _only(text: str, ids: list[int]) -> list[int]:
    from ..errors import MissionInputError

    try:
        out = [int(x) for x in text.split(",")]
    except ValueError:
        raise MissionInputError(f"--only takes system ids, e.g. 13,11, got {text!r}") from None
    bad = [s for s in out if s not in ids]
    if bad or len(set(out)) != len(out):
        raise MissionInputError(f"--only {text}: not each a vehicle of this fleet once "
                                f"({', '.join(map(str, ids))})")
    return out


#: Said once per upload without --signing-key (docs/upload.md, "Signing").
UNSIGNED_WARNING = (
    "warning: unsigned link: anyone in radio range can send this vehicle a mission or a "
    "command; --signing-key FILE signs every packet (it does not encrypt: the waypoints "
    "cross the link in the clear either way); --no-signing-warning hides this")


def _check_key_matches(replay, src) -> None:
    """The key must be the one this mission was planned with (allies replay from it)."""
    from ..errors import KeyFileError
    from ..planning.key_binding import key_mismatch

    why = key_mismatch(replay.planned, src.items, layout=src.layout)
    if why is not None:
        raise KeyFileError(f"the key belongs to another mission than the one uploaded: "
                           f"{src.path} has {why}")
