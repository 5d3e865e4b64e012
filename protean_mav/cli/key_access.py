"""How every command opens an encrypted mission key, and how the writers seal one.

One pair of options, ``--passphrase-file`` and ``--identity``, is added to every command that
reads a key (``key_access_options``; ``flight_options`` carries it for watch and keep-time),
and arrives as one ``unlock`` keyword: a ``KeyAccess``, the command line's
``protean_mav.encryption.Unlock``. A passphrase comes from ``--passphrase-file`` (its first
line), else from the environment variable PROTEAN_MAV_PASSPHRASE (for services), else from
the terminal, asked without echo. Never from the command line itself: argv is visible to
every user of the machine (``ps``).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from pathlib import Path

import click

PASSPHRASE_ENV = "PROTEAN_MAV_PASSPHRASE"


class KeyAccess:
    """Passphrases and identities for opening keys, from the options, the environment or
    the terminal (``protean_mav.encryption.Unlock``)."""

    def __init__(self, passphrase_file: Path | None = None,
                 identity_files: tuple[Path, ...] = ()):
        self.passphrase_file = passphrase_file
        self.identity_files = tuple(identity_files)
        self._given: str | None = None
        self._accepted: list[str] = []
        self._identities: list | None = None

    # -- protean_mav.encryption.Unlock --

    def passphrases(self, name: str) -> Iterator[str]:
        given = self.given_passphrase()
        if given is not None:
            yield given
            return
        yield from list(self._accepted)  # serve: one passphrase for several keys, asked once
        yield ask_hidden(f"Passphrase for {name}: ", _no_terminal(name))

    def accepted(self, passphrase: str) -> None:
        if passphrase not in self._accepted:
            self._accepted.append(passphrase)

    def identities(self) -> list:
        if self._identities is None:
            from ..encryption import read_identities

            def asker(f: Path):  # a protected SSH key's passphrase, asked as age asks it
                return lambda prompt: ask_hidden(
                    prompt, f"identity {f} is a passphrase-protected SSH key and there is no "
                            "terminal to ask its passphrase on: use an age identity or an "
                            "unprotected SSH key")

            self._identities = [i for f in self.identity_files
                                for i in read_identities(f, asker(f))]
        return self._identities

    def identity_names(self) -> str:
        return ", ".join(map(str, self.identity_files))

    # -- for the commands that write a sealed key --

    def given_passphrase(self) -> str | None:
        """The passphrase of --passphrase-file or $PROTEAN_MAV_PASSPHRASE, if either is set."""
        if self._given is None:
            if self.passphrase_file is not None:
                self._given = read_passphrase_file(self.passphrase_file)
            elif os.environ.get(PASSPHRASE_ENV):
                self._given = os.environ[PASSPHRASE_ENV]
        return self._given

    def new_passphrase(self, target: Path, from_file: Path | None = None,
                       reuse_given: bool = True) -> str:
        """The passphrase to seal ``target`` with: ``from_file``, else (``reuse_given``) the
        one given for reading, else asked twice on the terminal."""
        if from_file is not None:
            return read_passphrase_file(from_file)
        if reuse_given and self.given_passphrase() is not None:
            return self.given_passphrase()  # type: ignore[return-value]
        first = ask_hidden(f"New passphrase for {target}: ", _no_terminal(target))
        if not first:
            from ..errors import KeyFileError

            raise KeyFileError("an empty passphrase protects nothing; nothing written")
        if ask_hidden("Repeat the passphrase: ", _no_terminal(target)) != first:
            from ..errors import KeyFileError

            raise KeyFileError("the two passphrases differ; nothing written")
        return first


def has_terminal() -> bool:
    """True when this process has a controlling terminal to ask on."""
    try:
        fd = os.open("/dev/tty", os.O_RDWR | os.O_NOCTTY)
    except OSError:
        return False
    os.close(fd)
    return True


def ask_hidden(prompt: str, without_terminal: str) -> str:
    """Ask on the controlling terminal with echo off (getpass); without one, the error
    ``without_terminal`` rather than getpass's fallback to an echoing stdin."""
    if not has_terminal():
        from ..errors import KeyFileError

        raise KeyFileError(without_terminal)
    import getpass  # its termios: only when a passphrase is asked for

    return getpass.getpass(prompt)


def _no_terminal(name) -> str:
    return (f"{name} needs a passphrase and there is no terminal to ask it on: give "
            f"--passphrase-file FILE or set {PASSPHRASE_ENV}")


def read_passphrase_file(path: Path) -> str:
    """The first line of ``path`` (without its line end); refused when a regular file that
    others can read, as a key is."""
    from ..errors import KeyFileError
    from ..fileio import secret_file_problem

    try:
        problem = secret_file_problem(path) if path.is_file() else None
        if problem:  # mode, owner, folders, as for a key
            raise KeyFileError(f"passphrase file {problem}")
        with open(path, encoding="utf-8") as fh:  # also /dev/fd/N of a shell's <(...)
            line = fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"cannot read passphrase file {path}: "
                           f"{getattr(exc, 'strerror', None) or exc.__class__.__name__}") from None
    passphrase = line.rstrip("\r\n")
    if not passphrase:
        raise KeyFileError(f"passphrase file {path} is empty")
    return passphrase


PASSPHRASE_FILE_HELP = ("File whose first line is the passphrase of an encrypted key (else "
                        f"${PASSPHRASE_ENV}, else asked on the terminal).")
IDENTITY_HELP = ("Age identity file or SSH private key that opens a key encrypted to you "
                 "(repeatable).")


def key_access_options(f):
    """--passphrase-file and --identity, arriving as one ``unlock`` keyword (a KeyAccess)."""

    @functools.wraps(f)
    def wrapper(*args, passphrase_file, identities, **kwargs):
        return f(*args, unlock=KeyAccess(passphrase_file, identities), **kwargs)

    wrapper = click.option("-i", "--identity", "identities", multiple=True, metavar="FILE",
                           type=click.Path(dir_okay=False, path_type=Path),
                           help=IDENTITY_HELP)(wrapper)
    return click.option("--passphrase-file", type=click.Path(dir_okay=False, path_type=Path),
                        help=PASSPHRASE_FILE_HELP)(wrapper)


def passphrase_file_option(f):
    """--passphrase-file alone (commands that seal a new key but read none), arriving as
    ``unlock``, a KeyAccess without identities."""

    @functools.wraps(f)
    def wrapper(*args, passphrase_file, **kwargs):
        return f(*args, unlock=KeyAccess(passphrase_file), **kwargs)

    return click.option("--passphrase-file", type=click.Path(dir_okay=False, path_type=Path),
                        help="File whose first line is the passphrase for --passphrase (else "
                             f"${PASSPHRASE_ENV}, else asked twice on the terminal).")(wrapper)


def seal_options(f):
    """--passphrase and the recipient options of the commands that seal a key, arriving as
    the keywords ``passphrase``, ``to``, ``recipients_files``, ``armor``."""
    f = recipient_options(f)
    return click.option("--passphrase", is_flag=True,
                        help="Encrypt under a passphrase (asked twice on the terminal, or "
                             f"--passphrase-file / ${PASSPHRASE_ENV}); age -d reads it.")(f)


def recipient_options(f):
    """--to / --recipients-file / --armor, arriving as ``to``, ``recipients_files``, ``armor``."""
    opts = [
        click.option("--to", "to", multiple=True, metavar="RECIPIENT",
                     help="Encrypt to this age1... recipient or SSH public key "
                          "('ssh-ed25519 AAAA...'); repeatable."),
        click.option("-R", "--recipients-file", "recipients_files", multiple=True,
                     type=click.Path(dir_okay=False, path_type=Path),
                     help="Encrypt to every recipient in FILE (one per line, # comments; an "
                          "SSH .pub file works); repeatable."),
        click.option("--armor", is_flag=True,
                     help="ASCII-armoured output (for pasting into a message)."),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def protection(unlock: KeyAccess, target: Path, passphrase: bool, to=(), recipients_files=(),
               armor: bool = False, new_passphrase_file: Path | None = None,
               reuse_given: bool = True):
    """The Protection the seal options ask for, or None (plaintext)."""
    from ..encryption import Protection, parse_recipient, read_recipients_file
    from ..errors import KeyFileError

    recipients = [parse_recipient(t, "--to") for t in to]
    for f in recipients_files:
        recipients += read_recipients_file(f)
    if passphrase and recipients:
        raise KeyFileError("encrypt under a passphrase or to recipients, not both (age's "
                           "scrypt recipient stands alone)")
    if passphrase or new_passphrase_file is not None:
        pw = unlock.new_passphrase(target, new_passphrase_file, reuse_given)
        return Protection(passphrase=pw, armored=armor)
    if recipients:
        return Protection(recipients=tuple(dict.fromkeys(recipients)), armored=armor)
    if armor:
        raise KeyFileError("--armor needs --passphrase, --to or --recipients-file")
    return None
