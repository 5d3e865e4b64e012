"""protean-mav serve: the live command post in a browser, for several vehicles."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import key_access_options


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
  protean-mav serve --fleet out/fleet/fleet.json --connect udpout:127.0.0.1:14560 \\
      --connect udpout:127.0.0.1:14570 --connect udpout:127.0.0.1:14580
  protean-mav serve --connect udpin:0.0.0.0:14550 --key out/campus --host 0.0.0.0 \\
      --access-token-file ~/.protean/post.token --tls-cert post.crt --tls-key post.key \\
      --allow-host post
  curl -s --cacert post.crt -H "Authorization: Bearer $(cat ~/.protean/post.token)" \\
      https://post:8765/api/state

\b
Each --key is an output folder of `plan`, a key file, or SYSID=FILE. A key is matched to
its vehicle by SYSID= or by the system id in the start.json that `upload --start` wrote
beside it (which also gives the start time); a key with neither goes to the first
vehicle heard that has none. The page (http://HOST:PORT/) shows each vehicle's actual
position from telemetry, its predicted position from its key, the error in metres, how
far behind schedule it is in seconds, its mission item, link state and the clock its
timetable is read on (the vehicle's GPS time or boot clock; this machine's clock only as
a last resort), pushed over a WebSocket at the telemetry rate. GET /api/state returns the
same as JSON: {"vehicles": [{"sysid", "actual": {"lat", "lon", "alt_m"} | null,
"predicted": {"lat", "lon"} | null, "error_m", "schedule_s", "current_item", "link_ok",
"clock"}], "t_utc"}. A clock here more than 1 s off a vehicle's GPS time is reported once.
Keys stay on this server: the page gets positions, never a secret, and not the future
path. serve binds to 127.0.0.1 unless --host says otherwise. Off loopback it needs
--access-token-file (the token, created with mode 0600 when absent and never printed, is
asked for once on /login; scripts send it as a bearer header) or --no-login (anyone who
can reach the port sees the positions); --tls-cert/--tls-key make it HTTPS. A request
is answered only when its Host header names this server: the bound address (on loopback
127.0.0.1, localhost or ::1; with --host 0.0.0.0 any IP address) or a name given with
--allow-host, so a web page cannot reach the command post through a name it controls
(DNS rebinding). The pages may not be framed (CSP frame-ancestors 'none'). Ctrl-C stops.

--fleet FLEET.json (a fleet planned with `plan --vehicles N`; its fleet key is --fleet-key,
default fleet.key beside it) shows the whole fleet: the file is checked against the fleet
key (MAC, every vehicle key derived from it), each vehicle's prediction is its key's
schedule at the fleet timetable's time (docs/fleet.md), the table adds each vehicle's gap
to the vehicle ahead and behind along the route (metres, and seconds of the timetable),
and a red x marks the point of the route unvisited longest now (a vehicle within
--sensor-range visits it; before telemetry the timetable's visits count, then only
telemetry's). /api/state then adds arc_m and gap_ahead_m/_s, gap_behind_m/_s per vehicle
and "fleet": {"mission_s", "lap_s", "route_length_m", "sensor_range_m", "idlest": {"lat",
"lon", "arc_m", "idle_s"}}.

An endless patrol's lap that cannot be flown in its t_max is said once on stderr, as the
prediction reaches it (the page shows the key's timetable, which the vehicle cannot keep
on that lap).""",
)
@click.option("--connect", "urls", required=True, multiple=True, metavar="URL",
              help="Vehicle link (pymavlink syntax); repeat for several links.")
@click.option("--key", "keys", multiple=True, metavar="[SYSID=]KEY",
              help="A mission key (or plan folder); repeat for several vehicles.")
@click.option("--fleet", "fleet_file", type=click.Path(dir_okay=False, path_type=Path),
              help="A fleet file (fleet.json of `plan --vehicles N`): the whole fleet.")
@click.option("--fleet-key", "fleet_key", type=click.Path(dir_okay=False, path_type=Path),
              help="The fleet key of --fleet (default: fleet.key beside it).")
@click.option("--sensor-range", "sensor_range_m", type=click.FloatRange(min=0.01),
              default=5.0, show_default=True,
              help="With --fleet: a point of the route is visited within this distance, m.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to listen on (127.0.0.1: this machine only).")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="Port to listen on (0: any free port, printed).")
@click.option("--allow-origin", "origins", multiple=True, metavar="HOST:PORT",
              help="Extra browser origin allowed on the WebSocket (with a non-loopback --host).")
@click.option("--allow-host", "hosts", multiple=True, metavar="NAME",
              help="A host name the pages may be reached by, besides the bound address "
                   "(every other Host header is refused: DNS rebinding); repeatable.")
@click.option("--access-token-file", "token_file",
              type=click.Path(dir_okay=False, path_type=Path),
              help="Ask for the access token in this file on a login page (a new random "
                   "token is written there, mode 0600, if it does not exist).")
@click.option("--no-login", is_flag=True,
              help="With a non-loopback --host: serve without login (anyone who can reach "
                   "the port sees the vehicles).")
@click.option("--tls-cert", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="PEM certificate (chain): serve HTTPS and WSS.")
@click.option("--tls-key", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="PEM private key of --tls-cert (default: in the same file).")
@click.option("--tiles", is_flag=True, help="Background map tiles (the browser fetches them).")
@click.option("--telemetry-hz", type=click.FloatRange(min=0.5, max=50.0), default=10.0,
              show_default=True, help="GLOBAL_POSITION_INT rate to ask each vehicle for.")
@click.option("--signing-key", type=click.Path(dir_okay=False, path_type=Path),
              help="MAVLink 2 signing key file for the vehicle links.")
@click.option("--duration", "duration_s", type=click.FloatRange(min=0.0), default=None,
              help="Stop after this many seconds (default: until Ctrl-C).")
@key_access_options
def command(urls, keys, fleet_file, fleet_key, sensor_range_m, host, port, origins, hosts,
            token_file, no_login, tls_cert, tls_key, tiles, telemetry_hz, signing_key,
            duration_s, unlock):
    """Live map of several vehicles beside where their keys say they are."""
    import signal
    import sys

    from ..errors import MissionInputError
    from ..mavlink.link import open_link, parse_url
    from ..web import is_loopback, require_bokeh
    from ..web.fleet import Fleet, FleetReader, assign_keys
    from ..web.sources import load_mission

    # The arguments and keys are checked before Bokeh and tornado are imported (1-2 s): a
    # mistyped argument is one line at once.
    for u in urls:
        parse_url(u)  # a bad URL is one line before anything is loaded
    loopback = is_loopback(host)
    if token_file is None and not loopback and not no_login:
        raise MissionInputError(
            f"--host {host} would show the vehicles to anyone who can reach it: give "
            "--access-token-file FILE (a login page; FILE is created if absent) or --no-login")
    if token_file is not None and no_login:
        raise MissionInputError("--access-token-file and --no-login exclude each other")
    if tls_key is not None and tls_cert is None:
        raise MissionInputError("--tls-key needs --tls-cert")
    sign = None
    if signing_key is not None:
        from ..mavlink.signing import load_signing_key

        sign = load_signing_key(signing_key)
    from .options import late_lap_warnings

    explicit, implicit = {}, []
    for value in keys:
        sysid, path = _parse_key(value)
        # an endless lap that overruns its t_max: one line, as a prediction reaches it
        m = load_mission(path, unlock, late_lap_warnings(f"protean-mav serve: {path}"))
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
    loaded_fleet = None
    if fleet_file is not None:
        if keys:
            raise MissionInputError("--fleet names every vehicle's key: give it without --key")
        from ..web.sources import load_fleet

        loaded_fleet = load_fleet(fleet_file, fleet_key, unlock, sensor_range_m)
        missions = loaded_fleet.missions
    elif fleet_key is not None:
        raise MissionInputError("--fleet-key goes with --fleet FLEET.json")
    elif not keys:
        raise MissionInputError("give --key KEY (one per vehicle) or --fleet FLEET.json")
    require_bokeh()
    from tornado.ioloop import IOLoop

    from ..web.access import TokenAuth, load_or_create_token, tls_context
    from ..web.server import CommandPost

    ssl_context = None if tls_cert is None else tls_context(tls_cert, tls_key)
    fleet = Fleet(missions, spare) if loaded_fleet is None else \
        Fleet(missions, watch=loaded_fleet.watch,
              timetable_xy_at=loaded_fleet.timetable_xy_at)
    auth, created = None, False
    if token_file is not None:
        token, created = load_or_create_token(token_file)
        auth = TokenAuth(token)
    post = CommandPost(fleet, host=host, port=port, tiles=tiles, allow_origins=origins,
                       auth=auth, ssl_context=ssl_context, allow_hosts=hosts)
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
    fleet.on_note = lambda sysid, line: loop.add_callback(say, f"system {sysid}: {line}")
    scope = ("loopback only, this machine; --host 0.0.0.0 to serve others"
             if post.loopback else f"reachable by anyone who can reach {host}:{post.port}")
    if auth is not None:
        scope += f"; login with the access token in {token_file}"
    click.echo(f"serving {post.url} ({scope})")
    sys.stdout.flush()
    if created:
        say(f"wrote a new access token to {token_file} (mode 0600); give it to the operators")
    if not loopback and ssl_context is None:
        say("plain HTTP: the positions" + (" and the access token" if auth else "") +
            " cross the network unencrypted; --tls-cert/--tls-key to encrypt them")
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
