"""`protean-mav patrol` from start to end: the key, the link, a new ring (probe, upload,
waypoint radius, start) or a resumed one, then ``ring_writer.PatrolRun``."""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

from ..errors import KeyFileError, LinkError, ProteanError
from ..mission.items import MissionItem
from ..mission.mavlink_enums import MAV_MISSION_TYPE_MISSION
from ..mission.start_time import read_start
from ..patrol.lap_worker import WORKER_KINDS, LapWorker
from ..planning.key import open_key
from ..planning.lap_fit import LapFitNotes
from ..planning.replay import EndlessReplay
from ..planning.vehicle_clock import VehicleClock
from .autopilot import find_autopilot
from .control import start_mission, write_start_file
from .keeper_link import open_vehicle_link
from .mission_client import MissionClient
from .params import ParamClient, apply_acceptance_radius
from .ring_start import before_ring, home_of, resume_ring, upload_ring
from .ring_writer import PatrolOptions, PatrolRun, _SourceFile, check_options, say
from .takeoff_speed import check_takeoff_speed


def probe_partial_write(client: MissionClient, stored: list[MissionItem],
                        home: MissionItem) -> None:
    """Does the vehicle accept MISSION_WRITE_PARTIAL_LIST? Its last item written again with
    the content it already has (nothing changes); on an empty mission, home appended as
    item 0 (what the ring's upload writes there anyway). LinkError naming why not."""
    last = stored[-1] if stored else replace(home, seq=0)
    try:
        client.write_partial([last], last.seq)
    except LinkError as exc:
        raise LinkError(f"{client.vehicle.describe()} does not accept a partial mission write "
                        f"(MISSION_WRITE_PARTIAL_LIST: {exc}); an endless patrol needs one "
                        "(ArduPilot has it; MAVSDK's MissionRawServer does not)") from None


#: Where the patrol plans its laps (patrol/lap_worker.py): a child ``process`` (the
#: default), a ``thread``, or ``loop`` (in the message loop, as before the worker: kept to
#: measure against, BENCHMARKS.md "Copter lap planning"). PROTEAN_MAV_LAP_WORKER sets it.
LAP_WORKER_ENV = "PROTEAN_MAV_LAP_WORKER"


def lap_worker(patrol) -> LapWorker | None:
    kind = os.environ.get(LAP_WORKER_ENV, "process")
    if kind == "loop":
        return None
    if kind not in WORKER_KINDS:
        raise ProteanError(f"{LAP_WORKER_ENV} must be one of {', '.join(WORKER_KINDS)} or "
                           f"loop, not {kind!r}")
    return LapWorker(patrol, kind, on_error=lambda L, why: say(
        f"lap {L} could not be planned off the loop ({why}); the loop plans it"))


def run_patrol(outdir: Path, url: str, options: PatrolOptions, *, baud=None, resume=False,
               signing_key=None, target_system=None, timeout_s: float = 15.0, unlock=None,
               stream=None, clock_rate: float | None = None) -> dict:
    """`protean-mav patrol`: the whole run; its summary."""
    check_options(options)
    key_path = Path(outdir) / "patrol.key"
    key = open_key(key_path, unlock).key
    if not key.endless:
        raise KeyFileError(f"{key_path} is a bounded mission's key; plan an endless patrol "
                           "with `protean-mav plan MISSION -o OUTDIR --endless`")
    start = read_start(outdir) if resume else None
    # a lap that overruns its t_max: said once, as the patrol plans it (planning.lap_fit)
    replay = EndlessReplay(key, start, fit_watch=LapFitNotes(lambda text: say(f"warning: {text}")))
    link = open_vehicle_link(url, baud=baud, signing_key=signing_key)
    worker: LapWorker | None = None
    try:
        vehicle = find_autopilot(link, timeout_s=timeout_s, target_system=target_system)
        copter_key = replay.patrol.params.vehicle == "copter"
        if copter_key != vehicle.is_copter:
            raise ProteanError(f"the key is a {replay.patrol.params.vehicle}'s patrol and "
                               f"{vehicle.describe()} is not one: nothing written")
        client = MissionClient(link, vehicle, deadline=time.monotonic() + 3600.0 * 24 * 365)
        stored = client.download(MAV_MISSION_TYPE_MISSION)
        if resume:
            assert replay.start_record is not None
            clock = VehicleClock(replay.start_record, rate=clock_rate)
            ring = resume_ring(stored, link, vehicle, replay, options, clock,
                               time.monotonic() + timeout_s)
            say(f"resumed: the vehicle flies slot {ring.layout.seq_of(ring.flying)} "
                f"(lap {ring.stream.pos(ring.flying).lap}), {ring.written - ring.flying} "  # type: ignore[attr-defined]
                "fresh items ahead")
        else:
            probe_partial_write(client, stored, home_of(replay))
            ring = upload_ring(client, replay, vehicle, options)
            # the vehicle's own waypoint radius (ArduPilot Rover keeps no per-item one), as
            # `upload` sets it: the timetable's zig-zag is flown with the mission's radius
            params = ParamClient(link, vehicle, deadline=time.monotonic() + 30.0)
            say(apply_acceptance_radius(params, replay.patrol.params.acceptance_radius_m,
                                        Path(outdir)))
            items = before_ring(replay, vehicle) + [ring._item(n) for n in range(ring.written)]
            # ArduCopter 4.2-4.4 would fly the ring at WPNAV_SPEED (takeoff_speed.py)
            for line in check_takeoff_speed(params, items, Path(outdir),
                                            deadline=time.monotonic() + 3.0):
                say(line)
            record = start_mission(link, vehicle, items, deadline=time.monotonic() + 30.0,
                                   log=say)
            path = write_start_file(_SourceFile(Path(outdir)), vehicle, record,
                                    ring.layout.count)
            replay = replay.started_at(record.start)
            say(f"patrol started at {record.started_iso}: ring of {ring.layout.slots} slots "
                f"(recorded in {path})")
        # laps from here on are planned off the loop; the first it asks for is needed about
        # a lap's flight later (not before the ring is found: a resume must be quick)
        worker = lap_worker(replay.patrol)
        ring.stream.planner = worker  # type: ignore[attr-defined]
        run = PatrolRun(link, vehicle, replay, ring, client, options=options, stream=stream,
                        clock_rate=clock_rate)
        summary = run.run()
        out = stream if stream is not None else sys.stdout
        if not run.tty:
            out.write(json.dumps({"summary": summary}) + "\n")
            out.flush()
        if ring.exhausted:
            say(f"the vehicle ran out of fresh path and flies its on-exhausted action "
                f"({options.on_exhausted}); plan and start a new patrol")
        return summary
    finally:
        if worker is not None:
            worker.close()
        link.close()
