"""protean-mav serve: the live command post in a browser, for several vehicles."""

from __future__ import annotations

from pathlib import Path

import click


def _parse_key(value: str):
    """``FILE`` or ``SYSID=FILE`` -> (sysid or None, path)."""
    from ..errors import MissionInputError

    head, sep, tail = value.partition("=")
    if sep and head.strip().isdigit():
        sysid = int(head)
        if not 1 <= sysid <= 255:
            raise MissionInputError(f"--key {value}: system id {sysid} is not in 1..255")
        return sysid, Path(tail)
    return None, Path(value)


@click.command(
    "serve",
    epilog="""\b
Examples:
  protean-mav serve --connect udpin:0.0.0.0:14550 --key out/campus
  protean-mav serve --connect udpout:127.0.0.1:14560 --connect udpout:127.0.0.1:14570 \\
      --key 1=out/alpha/patrol.key --key 2=out/bravo/patrol.key --port 8765
  curl -s http://127.0.0.1:8765/api/state

\b
Each --key is an output folder of `plan`, a key file, or SYSID=FILE. A key is matched to
its vehicle by SYSID= or by the system id in the start.json that `upload --start` wrote
beside it (which also gives the start time); a key with neither goes to the first
vehicle heard that has none. The page (http://HOST:PORT/) shows each vehicle's actual
position from telemetry, its predicted position from its key, the error in metres, how
far behind schedule it is in seconds, its mission item and link state, pushed over a
WebSocket at the telemetry rate. GET /api/state returns the same as JSON:
{"vehicles": [{"sysid", "actual": {"lat", "lon", "alt_m"} | null, "predicted": {"lat",
"lon"} | null, "error_m", "schedule_s", "current_item", "link_ok"}], "t_utc"}.
Keys stay on this server: the page gets positions, never a secret, and not the future
path. serve binds to 127.0.0.1 unless --host says otherwise (then anyone who can reach
the port sees the positions). Ctrl-C stops.""",
)
@click.option("--connect", "urls", required=True, multiple=True, metavar="URL",
              help="Vehicle link (pymavlink syntax); repeat for several links.")
@click.option("--key", "keys", required=True, multiple=True, metavar="[SYSID=]KEY",
              help="A mission key (or plan folder); repeat for several vehicles.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (127.0.0.1: this machine only).")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="Port to listen on (0: any free port, printed).")
@click.option("--allow-origin", "origins", multiple=True, metavar="HOST:PORT",
              help="Extra browser origin allowed on the WebSocket (with a non-loopback --host).")
@click.option("--tiles", is_flag=True, help="Background map tiles (the browser fetches them).")
@click.option("--telemetry-hz", type=click.FloatRange(min=0.5, max=50.0), default=10.0,
              show_default=True, help="GLOBAL_POSITION_INT rate to ask each vehicle for.")
@click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file for the vehicle links.")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: until Ctrl-C).")
def command(urls, keys, host, port, origins, tiles, telemetry_hz, signing_key, duration_s):
    """Live map of several vehicles beside where their keys say they are."""
    import signal
    import sys

    from ..errors import MissionInputError
    from ..web import require_bokeh

    require_bokeh()
    from tornado.ioloop import IOLoop

    from ..mavlink.link import open_link, parse_url
    from ..web.fleet import Fleet, FleetReader, assign_keys
    from ..web.server import CommandPost
    from ..web.sources import load_mission

    for u in urls:
        parse_url(u)  # a bad URL is one line before anything is loaded
    sign = None
    if signing_key is not None:
        from ..mavlink.signing import load_signing_key

        sign = load_signing_key(signing_key)
    explicit, implicit = {}, []
    for value in keys:
        sysid, path = _parse_key(value)
        m = load_mission(path)
        if sysid is None:
            implicit.append(m)
            continue
        if m.system_id is not None and m.system_id != sysid:
            raise MissionInputError(
                f"--key {value}: the start.json beside it says that mission was started on "
                f"system {m.system_id}, not {sysid}: is it the key of another vehicle?")
        if sysid in explicit:
            raise MissionInputError(f"two keys for system {sysid}")
        explicit[sysid] = m
    missions, spare = assign_keys(implicit, explicit)
    fleet = Fleet(missions, spare)
    post = CommandPost(fleet, host=host, port=port, tiles=tiles, allow_origins=origins)
    loop = IOLoop.current()
    post.start()  # binds first: a port in use is one line, before any link is opened
    links = []
    try:
        for u in urls:
            links.append(open_link(u, signing_key=sign))
    except Exception:
        for lk in links:
            lk.close()
        post.stop()
        raise
    reader = FleetReader(fleet, links, telemetry_hz=telemetry_hz,
                         on_error=lambda exc: loop.add_callback(loop.stop))

    def say(text):
        click.echo(f"protean-mav serve: {text}", err=True)

    def on_new(sysid, m):
        loop.add_callback(say, f"system {sysid} heard" +
                          (f", given {m.key_path}" if m else " (no key for it)"))

    fleet.on_new_vehicle = on_new
    scope = ("loopback only, this machine; --host 0.0.0.0 to serve others"
             if post.loopback else f"reachable by anyone who can reach {host}:{post.port}")
    click.echo(f"serving {post.url} ({scope})")
    sys.stdout.flush()
    for s, m in sorted(missions.items()):
        say(f"system {s}: {m.key_path}" + ("" if m.replay.start else
                                           " (no start time: prediction off)"))
    for m in spare:
        say(f"{m.key_path}: for the first vehicle heard without a key")
    reader.start()

    def stop(*_):
        loop.add_callback_from_signal(loop.stop)

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    if duration_s is not None:
        loop.call_later(duration_s, loop.stop)
    try:
        loop.start()
    finally:
        reader.stop()
        post.stop()
    if reader.error is not None:
        raise reader.error
