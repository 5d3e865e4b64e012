"""protean-mav patrol: fly an endless patrol, the key's items written into a ring of the
vehicle's mission slots as it flies them."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import key_access_options


@click.command(
    "patrol",
    epilog="""\b
Examples:
  protean-mav plan missions/campus_patrol.geojson -o out/night --endless
  protean-mav patrol out/night --connect udpout:127.0.0.1:14550 --hours 8
  protean-mav patrol out/night --connect /dev/ttyUSB0 --baud 57600 --slots 100 --on-exhausted hold
  protean-mav patrol out/night --connect udpout:127.0.0.1:14550 --resume   # after a crash
  protean-mav replay out/night/patrol.key --at 2026-12-18T03:10:00Z --start-file out/night

\b
OUTDIR holds the endless key (`plan --endless`). The vehicle gets a ring of the key's items,
as many as its mission storage holds (asked of it, or --slots), closed by a DO_JUMP back to
the first slot; as it flies, the slots it has passed are written again with the next items
(MISSION_WRITE_PARTIAL_LIST), never the item it flies nor the next one it has loaded.
Behind the last fresh item there is always a sentinel: when refills stop (link lost, this
program killed) the vehicle flies the fresh path it has, then --on-exhausted: it never
flies a slot a second time. Time is kept as `keep-time` does. One progress line a second
(lap, slot, items written, lead: seconds of fresh path on the vehicle, lag behind the
timetable); JSON lines when not on a terminal. Ends after --hours / --laps, on Ctrl-C or
SIGTERM (the vehicle then flies its fresh path and the sentinel), or when the fresh path
ran out. --resume carries on a patrol the vehicle is flying (it reads the ring back; a
mission that is not this key's ends the run in one line, nothing written). See
docs/patrol.md.""",
)
@click.argument("outdir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--connect", "url", required=True, metavar="URL",
              help="Vehicle link (pymavlink syntax), e.g. udpout:127.0.0.1:14550.")
@click.option("--baud", type=int, default=None, help="Serial baud rate (serial links only).")
@click.option("--hours", type=float, default=None, help="Stop after this many hours of patrol.")
@click.option("--laps", type=int, default=None, help="Stop after this many laps.")
@click.option("--slots", type=click.IntRange(min=1), default=None,
              help="Ring slots to use (default: as many as the vehicle stores).")
@click.option("--on-exhausted", type=click.Choice(["rtl", "hold", "loiter"]), default="rtl",
              show_default=True, help="What the vehicle does when its fresh path runs out.")
@click.option("--resume", "resume_", is_flag=True,
              help="The vehicle already patrols: read its ring back and carry on.")
@click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file for the vehicle link.")
@click.option("--target-system", type=click.IntRange(1, 255), default=None,
              help="System id of the vehicle, when several are on the link.")
@click.option("--timeout", "timeout_s", type=click.FloatRange(min=1.0), default=15.0,
              show_default=True, help="How long to wait for the vehicle's heartbeat, s.")
@key_access_options
def command(outdir, url, baud, hours, laps, slots, on_exhausted, resume_, signing_key,
            target_system, timeout_s, unlock):
    """Fly an endless patrol: refill a ring of mission slots as the vehicle flies."""
    from ..mavlink.patrol_session import run_patrol
    from ..mavlink.ring_writer import PatrolOptions, check_options

    options = PatrolOptions(slots=slots, on_exhausted=on_exhausted, hours=hours, laps=laps)
    check_options(options)
    run_patrol(outdir, url, options, baud=baud, resume=resume_, signing_key=signing_key,
               target_system=target_system, timeout_s=timeout_s, unlock=unlock)
