"""protean-mav keygen: a fresh secret mission key."""

from __future__ import annotations

from pathlib import Path

import click

from .key_access import passphrase_file_option


@click.command(
    "keygen",
    epilog="""\b
Examples:
  protean-mav keygen team.key
  protean-mav plan area.geojson -o out/area --key team.key
  protean-mav keygen paper.key --state 0.4,0.644   # the paper's case-study state
  protean-mav keygen old.key --source catmap       # a random cat-map key (version 1)
  protean-mav keygen team.key --passphrase         # encrypted (age scrypt): age -d opens it
  protean-mav keygen kt.key --keyed-timing 0.4,4   # keyed timing (version 5, docs/adversary.md)

The key holds a secret drawn from the operating system's CSPRNG (256 bits for the keyed
source, the default; a cat-map state for --source catmap or --state); it is
written with mode 0600 and never printed; with --passphrase it is written encrypted
(age's scrypt recipient, so `age -d` with the passphrase gives back the same JSON) and every
command that reads it asks for the passphrase (or reads --passphrase-file /
$PROTEAN_MAV_PASSPHRASE). Its fingerprint is safe to read aloud. `plan`
binds the key to the mission it plans; share the bound key with allies for `replay`.""",
)
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--force", is_flag=True, help="Overwrite an existing key file.")
@click.option("--start", "start_utc", help="Planned mission start (ISO-8601), for replay in absolute time.")
@click.option("--state", "state", metavar="X0,Y0",
              help="Use this cat-map initial state instead of a random one - for reproducing "
                   "published results (e.g. the paper's 0.4,0.644), never for a real patrol.")
@click.option("--source", type=click.Choice(["keyed", "catmap"]),
              help="Entropy source: keyed (HMAC-SHA256 of a 256-bit secret, the default) or "
                   "the paper's catmap (implied by --state).")
@click.option("--passphrase", is_flag=True,
              help="Write the key encrypted under a passphrase (asked twice on the terminal, "
                   "or --passphrase-file / $PROTEAN_MAV_PASSPHRASE).")
@click.option("--keyed-timing", "keyed_timing_text", metavar="SPREAD,GROUP",
              help="A key with keyed timing (key-format version 5, docs/adversary.md): the "
                   "zig-zag's speed drawn from the key too, one factor in 1 +- SPREAD per "
                   "GROUP segments; e.g. 0.4,4. Keyed source only.")
@passphrase_file_option
def command(path: Path, force: bool, start_utc: str | None, state: str | None,
            source: str | None, passphrase: bool, keyed_timing_text: str | None, unlock):
    """Create a new secret mission key (mode 0600)."""
    from ..chaos import check_initial_state
    from ..errors import ProteanError
    from ..planning.key import DEFAULT_SOURCE, MissionKey, new_key, parse_start, save_key
    from .options import parse_timing

    if path.exists() and not force:
        raise ProteanError(f"{path} exists; pass --force to replace it (the old key is lost)")
    if state is not None and source == "keyed":
        raise ProteanError("--state is a cat-map state; it cannot make a keyed key")
    timing = parse_timing(keyed_timing_text)
    if timing is not None and (state is not None or source == "catmap"):
        raise ProteanError("--keyed-timing needs the keyed source (a cat-map key has no "
                           "keyed timing): leave out --state and --source catmap")
    if state is not None:
        try:
            x0, y0 = (float(v) for v in state.split(","))
        except ValueError:
            raise ProteanError(f"--state wants X0,Y0 (two numbers), got {state!r}") from None
        check_initial_state(x0, y0)
        key = MissionKey(x0=x0, y0=y0)
    else:
        key = new_key(source or DEFAULT_SOURCE, timing=timing)
    if start_utc:
        parse_start(start_utc)
        key = key.with_start(start_utc)
    seal = None
    if passphrase:
        from ..encryption import Protection

        seal = Protection(passphrase=unlock.new_passphrase(path))
    save_key(key, path, seal)
    click.echo(f"wrote {path} (mode 0600{', encrypted under a passphrase' if seal else ''}), "
               f"fingerprint {key.fingerprint()}")
