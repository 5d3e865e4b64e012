"""protean-mav key: inspect, share, re-protect, encrypt and decrypt mission key files."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .key_access import (
    key_access_options,
    passphrase_file_option,
    recipient_options,
    seal_options,
)

EPILOG = """\b
Examples:
  protean-mav key info out/campus/patrol.key
  protean-mav key share out/campus/patrol.key -R ally_tablet.pub -o ally.key.age \\
      --to age1ql3z7hjy54pw3hyww5ayyfg7zqgvc7w3j2elw8zmrj2kg5sfn9aqmcac8p
  age -d -i ~/.ssh/id_ed25519 -o patrol.json ally.key.age     # the ally, with the standard tool
  protean-mav replay ally.key.age --identity ~/.ssh/id_ed25519 --at 42.5
  protean-mav key encrypt out/campus/patrol.key --passphrase
  protean-mav key rewrap out/campus/patrol.key --passphrase     # a new passphrase
  protean-mav key decrypt out/campus/patrol.key -o plain.key

\b
Encrypted keys are age files (age-encryption.org/v1): under a passphrase (age's scrypt
recipient: `age -d` asks for it) or to recipients (age1... keys from age-keygen, or SSH
ssh-ed25519 / ssh-rsa public keys: `age -d -i` with the private key). Every command
that reads a key opens either kind: a passphrase from --passphrase-file FILE,
$PROTEAN_MAV_PASSPHRASE or the terminal (never the command line), an identity from
--identity FILE. The plaintext is never written, except by `key decrypt`. The fingerprint
is the key's, so it stays the same however the file is protected. See docs/keys.md."""


@click.group("key", epilog=EPILOG)
def command():
    """Inspect, share, re-protect, encrypt and decrypt mission key files."""


@command.command("info", epilog=EPILOG)
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@key_access_options
def info(path: Path, as_json: bool, unlock):
    """What a key file holds, never its secret: format, version, source, mission, laps,
    fingerprint, start time, and whether it is encrypted and to whom.

    An encrypted key is opened as every command opens one; a key encrypted to recipients is
    described from its header alone when no --identity is given."""
    from ..encryption import is_sealed, read_envelope
    from ..planning.key import open_key
    from .key_access import has_terminal

    try:
        raw = path.read_bytes()
    except OSError as exc:
        from ..errors import KeyFileError

        raise KeyFileError(f"cannot read key {path}: {exc.strerror or exc}") from None
    doc: dict = {"file": str(path), "encrypted": None}
    locked = False
    if is_sealed(raw):
        env = read_envelope(raw, str(path))
        doc["encrypted"] = {
            "to": "passphrase" if env.passphrase else "recipients",
            "armored": env.armored,
            "stanzas": [{"type": s.kind, **({"tag": s.tag} if s.tag else {})}
                        for s in env.stanzas],
            "description": env.describe(),
        }
        locked = (not unlock.identities() if not env.passphrase
                  else unlock.given_passphrase() is None and not has_terminal())
    if not locked:
        doc.update(_contents(open_key(path, unlock).key))
    if as_json:
        click.echo(json.dumps(doc, indent=2, sort_keys=True))
        return
    enc = doc["encrypted"]
    lines = [f"file          {path}",
             "encrypted     " + ("no (plaintext JSON, mode 0600)" if enc is None else
                                 f"yes, to {enc['description']}"
                                 + (" (ASCII armour)" if enc["armored"] else ""))]
    if locked:
        lines.append("contents      locked: give --identity FILE (or the passphrase) to see "
                     "the mission and fingerprint")
    else:
        lines += [
            f"format        {doc['format']} version {doc['version']}",
            f"source        {doc['source']}",
            f"mission       {doc['mission'] or '(none: not bound yet; plan binds it)'}"
            + ((f" ({doc['vehicle']}, endless)" if doc["laps"] == "endless" else
                f" ({doc['vehicle']}, {doc['laps']} lap(s))") if doc["mission"] else ""),
            f"patrol        {doc['patrol']}",
            f"fingerprint   {doc['fingerprint']}",
            f"start         {doc['start_utc'] or '(not set)'}",
        ]
    click.echo("\n".join(lines))


def _contents(key) -> dict:
    """The key's public facts (no secret)."""
    from ..planning.key import FORMAT

    out = {"format": FORMAT, "version": key.version,
           "source": key.source, "fingerprint": key.fingerprint(),
           "start_utc": key.start_utc, "mission": None, "vehicle": None, "laps": None,
           "patrol": "endless (laps of t_max without end)" if key.endless else "bounded"}
    if key.mission is not None:
        from ..mission.geojson import parse_mission

        geo = parse_mission(key.mission, source="key")
        out.update(mission=geo.name, vehicle=geo.params.vehicle,
                   laps="endless" if key.endless else geo.params.laps)
    return out


@command.command("share", epilog=EPILOG)
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@recipient_options
@click.option("-o", "--output", "out", required=True,
              type=click.Path(dir_okay=False, path_type=Path), help="The file to write.")
@click.option("--force", is_flag=True, help="Overwrite an existing output file.")
@key_access_options
def share(path: Path, to, recipients_files, out: Path, armor: bool, force: bool, unlock):
    """Encrypt a key to allies' public keys, so each opens it with their own identity and
    no passphrase travels."""
    from ..errors import KeyFileError
    from .key_access import protection

    if not to and not recipients_files:
        raise KeyFileError("give at least one --to RECIPIENT or --recipients-file FILE")
    seal = protection(unlock, out, False, to, recipients_files, armor)
    _write(path, out, seal, unlock, force, same_ok=False)


def _output_options(f):
    """-o/--output (default: replace PATH atomically) and --force."""
    f = click.option("--force", is_flag=True, help="Overwrite an existing --output file.")(f)
    return click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
                        help="Write here (mode 0600) instead of replacing PATH.")(f)


@command.command("rewrap", epilog=EPILOG)
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@seal_options
@click.option("--new-passphrase-file", type=click.Path(dir_okay=False, path_type=Path),
              help="File whose first line is the new passphrase (else asked twice on the "
                   "terminal).")
@_output_options
@key_access_options
def rewrap(path: Path, passphrase: bool, to, recipients_files, armor: bool,
           new_passphrase_file: Path | None, out: Path | None, force: bool, unlock):
    """Change an encrypted key's passphrase or recipients; the key itself (and its
    fingerprint) stays the same."""
    from ..errors import KeyFileError
    from .key_access import protection

    target = out or path
    if not (passphrase or new_passphrase_file or to or recipients_files):
        raise KeyFileError("say how to encrypt it now: --passphrase, --to or --recipients-file")
    kf = _open(path, unlock, want_sealed=True)
    seal = protection(unlock, target, passphrase, to, recipients_files, armor,
                      new_passphrase_file, reuse_given=False)
    _write(path, target, seal, unlock, force, same_ok=True, opened=kf)


@command.command("encrypt", epilog=EPILOG)
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@seal_options
@_output_options
@passphrase_file_option
def encrypt(path: Path, passphrase: bool, to, recipients_files, armor: bool,
            out: Path | None, force: bool, unlock):
    """Encrypt a plaintext key (in place, or to --output)."""
    from ..errors import KeyFileError
    from .key_access import protection

    if not (passphrase or to or recipients_files):
        raise KeyFileError("say how to encrypt it: --passphrase, --to or --recipients-file")
    kf = _open(path, unlock, want_sealed=False)
    seal = protection(unlock, out or path, passphrase, to, recipients_files, armor)
    _write(path, out or path, seal, unlock, force, same_ok=True, opened=kf)


@command.command("decrypt", epilog=EPILOG)
@click.argument("path", type=click.Path(dir_okay=False, path_type=Path))
@_output_options
@key_access_options
def decrypt(path: Path, out: Path | None, force: bool, unlock):
    """Write an encrypted key back as plaintext JSON (mode 0600): the one command that puts
    the plaintext on the disk, because you asked."""
    kf = _open(path, unlock, want_sealed=True)
    _write(path, out or path, None, unlock, force, same_ok=True, opened=kf)


def _open(path: Path, unlock, want_sealed: bool):
    from ..encryption import is_sealed
    from ..errors import KeyFileError
    from ..planning.key import open_key

    try:
        sealed = is_sealed(path.read_bytes())
    except OSError:
        sealed = want_sealed  # open_key says what is wrong with the file
    if want_sealed and not sealed:
        raise KeyFileError(f"{path} is not encrypted (plaintext JSON): use "
                           "`protean-mav key encrypt`")
    if not want_sealed and sealed:
        raise KeyFileError(f"{path} is already encrypted: use `protean-mav key rewrap` to "
                           "change how")
    return open_key(path, unlock)


def _write(path: Path, target: Path, seal, unlock, force: bool, same_ok: bool,
           opened=None) -> None:
    """Open ``path`` (unless ``opened``), write its key to ``target`` sealed by ``seal``
    (None: plaintext), say what was written."""
    from ..errors import KeyFileError
    from ..planning.key import open_key, save_key

    same = target.resolve() == path.resolve() if target.exists() else False
    if same and not same_ok:
        raise KeyFileError(f"{target} is the key itself: use `protean-mav key rewrap` to "
                           "change how it is encrypted")
    if target.exists() and not same and not force:
        raise KeyFileError(f"{target} exists; pass --force to replace it")
    kf = opened or open_key(path, unlock)
    save_key(kf.key, target, seal)
    how = seal.describe() if seal is not None else "plaintext"
    click.echo(f"wrote {target} (mode 0600, {how}), fingerprint {kf.key.fingerprint()}")
