"""Mission keys sealed with age (age-encryption.org/v1), the file-encryption format field
teams already use: under a passphrase (age's scrypt recipient) or to public keys (age's
X25519 recipients ``age1...`` and SSH ``ssh-ed25519`` / ``ssh-rsa`` keys), so that Debian's
``age`` CLI opens what we write and we open what it writes (tests/test_key_encryption.py).

The cryptography is pyrage's (Python binding of rage, the Rust implementation of age);
this module chooses recipients and identities, reads the header's stanza types for
``key info`` and words every failure as one sentence. The plaintext exists only in memory:
nothing here writes a file, and the only files read are the sealed key, identities and
recipient lists.

How a caller gets at passphrases and identities is an ``Unlock`` (the command line's asks on
the terminal, or reads ``--passphrase-file``: protean_mav.cli.key_access); the library never
prompts by itself.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from .errors import KeyFileError
from .fileio import secret_file_problem

AGE_MAGIC = b"age-encryption.org/v1"
ARMOR_BEGIN = b"-----BEGIN AGE ENCRYPTED FILE-----"
ARMOR_END = b"-----END AGE ENCRYPTED FILE-----"
SSH_KINDS = ("ssh-ed25519", "ssh-rsa")
#: How `key info` names each stanza type of the age spec (plugins keep their own name).
STANZA_NAMES = {"scrypt": "passphrase (scrypt)", "X25519": "age X25519 key",
                "ssh-ed25519": "SSH ed25519 key", "ssh-rsa": "SSH RSA key"}


def _age() -> Any:
    """pyrage (its ``passphrase``, ``ssh`` and ``x25519`` modules are attributes), imported
    on the first seal or open: most commands read plaintext keys, and a first `replay --at`
    paid 2-7 ms for it (BENCHMARKS.md, endless section; tests/test_architecture.py,
    LAZY_IMPORTS)."""
    import pyrage

    return pyrage


def is_sealed(data: bytes) -> bool:
    """True when ``data`` is an age file, binary or ASCII-armoured."""
    return data.startswith(AGE_MAGIC + b"\n") or data.lstrip().startswith(ARMOR_BEGIN)


# ---- the header: which recipients a file is sealed to --------------------------------------


@dataclass(frozen=True)
class Stanza:
    kind: str  # "scrypt", "X25519", "ssh-ed25519", "ssh-rsa", or a plugin's type
    tag: str | None = None  # SSH stanzas: 4-byte hash of the public key (base64), as age writes it

    def describe(self) -> str:
        name = STANZA_NAMES.get(self.kind, f"{self.kind} (plugin)")
        return f"{name} [tag {self.tag}]" if self.tag else name


@dataclass(frozen=True)
class Envelope:
    """What an age file's header says, without opening it."""

    armored: bool
    stanzas: tuple[Stanza, ...]

    @property
    def passphrase(self) -> bool:
        return any(s.kind == "scrypt" for s in self.stanzas)

    def describe(self) -> str:
        if self.passphrase:
            return "a passphrase (age scrypt)"
        n = len(self.stanzas)
        return f"{n} recipient{'s' if n != 1 else ''} (" + ", ".join(
            s.describe() for s in self.stanzas) + ")"


def read_envelope(data: bytes, name: str) -> Envelope:
    """The stanza types of an age header (age-encryption.org/v1, "Header").

    Written here because pyrage opens files but does not show their header; the header is
    text: the version line, then one ``-> TYPE ARGS...`` line per recipient stanza (its
    body lines are base64, which has no '-' or space), then ``--- MAC``. rage adds a
    random "grease" stanza that no one can open; it is not a recipient and is left out.
    """
    armored = not data.startswith(AGE_MAGIC + b"\n")
    if armored:
        data = _dearmor(data, name)
    lines = data.split(b"\n")
    if lines[0] != AGE_MAGIC:
        raise KeyFileError(f"{name} is damaged: no age header")
    stanzas = []
    for line in lines[1:]:
        if line.startswith(b"--- "):
            break
        if line.startswith(b"-> "):
            args = line[3:].decode("ascii", "replace").split(" ")
            kind = args[0]
            if kind.endswith("-grease"):
                continue
            tag = args[1] if kind in SSH_KINDS and len(args) > 1 else None
            stanzas.append(Stanza(kind, tag))
    else:
        raise KeyFileError(f"{name} is damaged or truncated: its age header does not end")
    if not stanzas:
        raise KeyFileError(f"{name} is damaged: its age header names no recipient")
    return Envelope(armored, tuple(stanzas))


def _dearmor(data: bytes, name: str) -> bytes:
    body = data.strip()
    if not (body.startswith(ARMOR_BEGIN) and body.endswith(ARMOR_END)):
        raise KeyFileError(f"{name} is damaged or truncated: its ASCII armour does not end")
    try:
        return base64.b64decode(b"".join(body[len(ARMOR_BEGIN):-len(ARMOR_END)].split()),
                                validate=True)
    except (binascii.Error, ValueError):
        raise KeyFileError(f"{name} is damaged: its ASCII armour is not base64") from None


# ---- recipients (public keys to seal to) ---------------------------------------------------


@dataclass(frozen=True)
class Recipient:
    kind: str  # "X25519", "ssh-ed25519" or "ssh-rsa"
    text: str  # the public key as age reads it (an SSH key's comment dropped)
    comment: str = ""

    @property
    def tag(self) -> str | None:
        """The SSH key's stanza tag (age spec: first 4 bytes of SHA-256 of the key blob),
        which `key info` shows for each SSH stanza: matching them tells who can open a file."""
        if self.kind not in SSH_KINDS:
            return None
        blob = base64.b64decode(self.text.split()[1])
        return base64.b64encode(hashlib.sha256(blob).digest()[:4]).decode().rstrip("=")

    def describe(self) -> str:
        if self.kind == "X25519":
            return f"{self.text[:12]}...{self.text[-6:]} (age X25519)"
        return f"{self.kind} {self.comment or '(no comment)'} [tag {self.tag}]"

    def age(self) -> Any:
        age = _age()
        return (age.x25519.Recipient.from_str(self.text) if self.kind == "X25519"
                else age.ssh.Recipient.from_str(self.text))


def parse_recipient(text: str, where: str = "recipient") -> Recipient:
    """An age recipient ``age1...`` or an SSH public key line (``ssh-ed25519 AAAA... comment``)."""
    text = text.strip()
    words = text.split()
    if not words:
        raise KeyFileError(f"{where}: empty recipient")
    if words[0].startswith("age1") and len(words) == 1:
        r = Recipient("X25519", words[0])
    elif words[0] in SSH_KINDS and len(words) >= 2:
        r = Recipient(words[0], f"{words[0]} {words[1]}", " ".join(words[2:]))
    else:
        raise KeyFileError(f"{where}: {_clip(text)!r} is not an age1... recipient or an "
                           "ssh-ed25519 / ssh-rsa public key")
    try:
        r.age()
        r.tag  # noqa: B018 - the key blob must be base64 too
    except (_age().RecipientError, binascii.Error, ValueError, IndexError):
        raise KeyFileError(f"{where}: {_clip(text)!r} is not a valid {r.kind} public key") \
            from None
    return r


def read_recipients_file(path: str | Path) -> list[Recipient]:
    """A recipients file as age's ``-R`` reads it: one recipient per line, blank lines and
    lines starting with '#' ignored (an SSH ``.pub`` file is such a file)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"cannot read recipients file {p}: "
                           f"{getattr(exc, 'strerror', None) or exc.__class__.__name__}") from None
    out = [parse_recipient(line, f"{p}:{n}")
           for n, line in enumerate(text.splitlines(), 1)
           if line.strip() and not line.lstrip().startswith("#")]
    if not out:
        raise KeyFileError(f"recipients file {p} names no recipient")
    return out


# ---- identities (private keys to open with) ------------------------------------------------


def read_identities(path: str | Path,
                    ask_passphrase: Callable[[str], str] | None = None) -> list[Any]:
    """The identities in an age identity file (``AGE-SECRET-KEY-1...`` lines, '#' comments,
    as ``age-keygen`` writes) or an SSH private key (ed25519 or RSA); the passphrase of a
    protected SSH key comes from ``ask_passphrase(prompt)``, as age asks for it."""
    p = Path(path)
    try:
        data = p.read_bytes()
        problem = secret_file_problem(p)  # mode, owner, folders
    except OSError as exc:
        raise KeyFileError(f"cannot read identity {p}: {exc.strerror or exc}") from None
    if problem:
        raise KeyFileError(f"identity {problem}")
    age = _age()
    if b"PRIVATE KEY-----" in data:
        try:
            return [age.ssh.Identity.from_buffer(data)]
        except age.IdentityError as exc:
            if "decrypted first" not in str(exc):
                raise KeyFileError(f"identity {p} is not an SSH ed25519 or RSA private key "
                                   "age can use") from None
        if ask_passphrase is None:
            raise KeyFileError(f"identity {p} is a passphrase-protected SSH key and nothing "
                               "here can ask for its passphrase")
        return [age.ssh.Identity.from_buffer(
            _unlocked_ssh_key(data, ask_passphrase(f"Passphrase for SSH key {p}: "), p))]
    if is_sealed(data):
        raise KeyFileError(f"identity {p} is itself encrypted; this release reads plain "
                           "age identity files and SSH keys")
    out = []
    for n, raw in enumerate(data.decode("utf-8", "replace").splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        try:
            out.append(age.x25519.Identity.from_str(line))
        except age.IdentityError:
            raise KeyFileError(f"identity {p}:{n} is not an AGE-SECRET-KEY-1... line") from None
    if not out:
        raise KeyFileError(f"identity {p} holds no identity")
    return out


def _unlocked_ssh_key(data: bytes, passphrase: str, p: Path) -> bytes:
    """A passphrase-protected OpenSSH private key, unlocked in memory for pyrage (which reads
    only unprotected ones): cryptography decrypts it (bcrypt-pbkdf, the OpenSSH format) and
    writes it back unprotected, to a bytes object, never to a file."""
    from cryptography.hazmat.primitives import serialization as ser  # 110 ms: only here

    try:
        key = ser.load_ssh_private_key(data, passphrase.encode("utf-8"))
    except ValueError:
        raise KeyFileError(f"wrong passphrase for SSH key {p} (or not an OpenSSH key)") from None
    except ImportError:  # pragma: no cover - bcrypt is a dependency
        raise KeyFileError("unlocking an SSH key needs the bcrypt package") from None
    return key.private_bytes(ser.Encoding.PEM, ser.PrivateFormat.OpenSSH,
                             ser.NoEncryption())


# ---- sealing and opening -------------------------------------------------------------------


class Unlock(Protocol):
    """Where passphrases and identities come from (the command line: protean_mav.cli.key_access)."""

    def passphrases(self, name: str) -> Iterator[str]:
        """Passphrases to try on the file ``name``, in order (a prompt comes last, once)."""
        ...

    def accepted(self, passphrase: str) -> None:
        """The passphrase that opened a file (tried first on the next one)."""
        ...

    def identities(self) -> Sequence[Any]:
        """pyrage identities to open a file sealed to recipients (may be empty)."""
        ...

    def identity_names(self) -> str:
        """The identity files given, for messages ('' when none)."""
        ...


@dataclass(frozen=True)
class Protection:
    """How a key file is sealed: under a passphrase, or to recipients."""

    passphrase: str | None = field(default=None, repr=False)
    recipients: tuple[Recipient, ...] = ()
    armored: bool = False

    def __post_init__(self):
        if (self.passphrase is None) == (not self.recipients):
            raise ValueError("a Protection is a passphrase or recipients, exactly one")
        if self.passphrase is not None and not self.passphrase:
            raise KeyFileError("an empty passphrase protects nothing")

    def seal(self, plaintext: bytes) -> bytes:
        age = _age()
        if self.passphrase is not None:
            return age.passphrase.encrypt(plaintext, self.passphrase, armored=self.armored)
        return age.encrypt(plaintext, [r.age() for r in self.recipients],
                              armored=self.armored)

    def describe(self) -> str:
        if self.passphrase is not None:
            return "encrypted under a passphrase (age scrypt)"
        return ("encrypted to " + ", ".join(r.describe() for r in self.recipients))


def open_sealed(data: bytes, name: str,
                unlock: Unlock | None) -> tuple[bytes, Envelope, Protection | None]:
    """(plaintext, envelope, protection) of an age file. ``protection`` seals it again the
    same way (the passphrase that opened it); None for a file sealed to recipients, whose
    public keys the file does not hold. Every failure is one KeyFileError sentence."""
    env = read_envelope(data, name)
    if unlock is None:
        raise KeyFileError(f"{name} is encrypted to {env.describe()}, and nothing here can "
                           "ask for the means to open it")
    age = _age()
    if env.passphrase:
        tried = False
        for pw in unlock.passphrases(name):
            tried = True
            try:
                plain = age.passphrase.decrypt(data, pw)
            except age.DecryptError as exc:
                if str(exc) == "Decryption failed":
                    continue  # the scrypt stanza does not open: wrong passphrase
                raise _damaged(name, exc) from None
            unlock.accepted(pw)
            return plain, env, Protection(passphrase=pw, armored=env.armored)
        if not tried:
            raise KeyFileError(f"{name} is encrypted under a passphrase: give "
                               "--passphrase-file FILE or run on a terminal")
        raise KeyFileError(f"wrong passphrase for {name} (or the file was altered)")
    identities = unlock.identities()
    if not identities:
        raise KeyFileError(f"{name} is encrypted to {env.describe()}: give --identity FILE "
                           "(your age identity or SSH private key)")
    try:
        plain = age.decrypt(data, list(identities))
    except age.DecryptError as exc:
        if str(exc) == "No matching keys found":
            raise KeyFileError(f"none of the identities given ({unlock.identity_names()}) "
                               f"opens {name}; it is encrypted to {env.describe()}") from None
        raise _damaged(name, exc) from None
    return plain, env, None


def _damaged(name: str, exc: Exception) -> KeyFileError:
    text = str(exc)
    if "Excessive work" in text:
        return KeyFileError(f"{name}: its scrypt work factor is above what this release "
                            "accepts (about 15 s of work)")
    if "MAC" in text:
        return KeyFileError(f"{name} was altered: its age header does not authenticate")
    if "Incomplete" in text or "fill whole buffer" in text:
        return KeyFileError(f"{name} is truncated (its age header is incomplete)")
    return KeyFileError(f"{name} is damaged or truncated: the encrypted data does not "
                        "authenticate")


def _clip(text: str, n: int = 60) -> str:
    return text if len(text) <= n else text[:n] + "..."
