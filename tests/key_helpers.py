"""Helpers of the encrypted-key tests (tests/test_key_encryption*.py): protean-mav and age
run as a person runs them, on a pseudo-terminal or with no terminal at all."""

from __future__ import annotations

import os
import pty
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
AGE = shutil.which("age")
#: Skipped on a developer's machine without age; in CI (.ci/run installs it) a missing age
#: fails instead, so a green CI cannot hide the judge's absence.
needs_age = pytest.mark.skipif(AGE is None and not os.environ.get("CI"),
                               reason="age absent (apt-get install age)")


def pty_run(argv, answers=(), *, cwd=None, env=None, timeout_s=90.0, at_prompt=None):
    """Run ``argv`` with a new pseudo-terminal as its controlling terminal (what a person's
    shell gives it). For each (prompt, text) of ``answers``: wait until ``prompt`` appears in
    the output, then type ``text`` and Enter. ``at_prompt(pid)`` is called once, while the
    program waits at its first prompt. -> (exit code, everything the terminal showed)."""
    pid, fd = pty.fork()
    if pid == 0:  # the child
        try:
            if cwd is not None:
                os.chdir(cwd)
            os.execvpe(argv[0], [str(a) for a in argv], dict(os.environ if env is None else env))
        finally:
            os._exit(127)
    out, pos, pending = b"", 0, list(answers)
    deadline = time.monotonic() + timeout_s
    finished = False
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{argv[:3]} timed out; the terminal showed {out!r}")
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                continue
            try:
                chunk = os.read(fd, 4096)
            except OSError:  # EIO: the child has closed the terminal
                break
            if not chunk:
                break
            out += chunk
            while pending:
                at = out.find(pending[0][0].encode(), pos)
                if at < 0:
                    break
                pos = at + len(pending[0][0])
                if at_prompt is not None:
                    at_prompt(pid)
                    at_prompt = None
                os.write(fd, pending.pop(0)[1].encode() + b"\n")
        finished = True
    finally:
        if not finished:  # timed out or failed: it must not outlive the test
            os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)  # after EOF on its terminal the child is exiting
        os.close(fd)
    return os.waitstatus_to_exitcode(status), out.decode("utf-8", "replace")


PROTEAN = [sys.executable, "-m", "protean_mav"]


def cli_env(**extra) -> dict:
    env = dict(os.environ, MPLBACKEND="Agg", **extra)
    if "PROTEAN_MAV_PASSPHRASE" not in extra:
        env.pop("PROTEAN_MAV_PASSPHRASE", None)
    return env


def run_cli(*args, check=False, timeout=120, env=None) -> subprocess.CompletedProcess:
    """protean-mav in a session of its own: no controlling terminal, so nothing can prompt
    (as under CI or a service manager); passphrases come from files here."""
    proc = subprocess.run([*PROTEAN, *map(str, args)], capture_output=True, text=True,
                          env=env or cli_env(), timeout=timeout, cwd=ROOT,
                          stdin=subprocess.DEVNULL, start_new_session=True)
    if check and proc.returncode != 0:
        raise AssertionError(f"protean-mav {' '.join(map(str, args))} failed:\n{proc.stderr}")
    return proc


def run_here(*args, check=False) -> subprocess.CompletedProcess:
    """``run_cli`` in this process (``cli_helpers.run_cli_here``), no passphrase in the
    environment: for a command whose key is plaintext or whose secret comes from a file on
    its command line (--passphrase-file, --identity), which never asks a terminal. What is
    about the process (a prompt on a terminal, no terminal at all, the child's TMPDIR, the
    environment variable) keeps ``run_cli``. A Python start-up less per call (0.5-1.5 s
    under the suite's load; test_key_encryption.py makes some 40 such calls)."""
    from cli_helpers import run_cli_here

    return run_cli_here(*args, check=check, env={"PROTEAN_MAV_PASSPHRASE": None})


def secret_file(path: Path, text: str) -> Path:
    path.write_text(text)
    path.chmod(0o600)
    return path


def one_line_error(proc, *words) -> str:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode != 0 and len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def listing(folder: Path) -> dict:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def files_holding(roots, needle: str, since_ns: int) -> list[str]:
    """Files under ``roots`` modified since ``since_ns`` whose bytes contain ``needle``
    (in any case), however they were written."""
    hits = []
    # os.walk, not rglob: it skips a folder another process removes while it is read
    # (a parallel test's pymp- folder vanished under rglob's scan of /tmp)
    for root in roots:
        for folder, _, names in os.walk(root):
            for name in names:
                p = Path(folder) / name
                try:
                    if not p.is_file() or p.stat().st_mtime_ns < since_ns:
                        continue
                    data = p.read_bytes().lower()
                except OSError:
                    continue  # another user's file, or gone meanwhile
                if needle.lower().encode() in data:
                    hits.append(str(p))
    return hits


#: The scrypt work factor (log2 N) of the test-only passphrase keys of ``age_seal_fast``:
#: rage calibrates its own to about a second of work on this machine (15 here, 2 s under
#: the suite's load) for every seal and every open; 10 costs some 30 ms. The product's
#: calibrated default is still sealed and opened by the tests that encrypt through
#: protean-mav (key encrypt, keygen --passphrase, plan --passphrase, rewrap).
FAST_WORK_FACTOR = 10


def age_seal_fast(plaintext: bytes, passphrase: str,
                  work_factor: int = FAST_WORK_FACTOR) -> bytes:
    """An age v1 file under ``passphrase`` with a low scrypt work factor, for fixtures that
    are opened many times (pyrage has no work-factor argument). Written to the age spec
    (age-encryption.org/v1: the scrypt recipient stanza, the header HMAC, the STREAM
    payload of one final chunk, so ``plaintext`` must be at most 64 KiB) with the
    ``cryptography`` package; age 1.1.1 and pyrage open it (checked when it was written).
    """
    import base64
    import hashlib
    import hmac

    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.ciphers.aead import ChaCha20Poly1305
    from cryptography.hazmat.primitives.kdf.hkdf import HKDF

    assert len(plaintext) <= 64 * 1024

    def b64(data: bytes) -> bytes:
        return base64.b64encode(data).rstrip(b"=")

    def hkdf(ikm: bytes, salt: bytes, info: bytes) -> bytes:
        return HKDF(hashes.SHA256(), 32, salt, info).derive(ikm)

    file_key, salt, nonce = os.urandom(16), os.urandom(16), os.urandom(16)
    wrap_key = hashlib.scrypt(passphrase.encode(), salt=b"age-encryption.org/v1/scrypt" + salt,
                              n=2 ** work_factor, r=8, p=1, dklen=32,
                              maxmem=256 * 2 ** work_factor * 8 + 2 ** 20)
    body = b64(ChaCha20Poly1305(wrap_key).encrypt(b"\0" * 12, file_key, None))
    header = (b"age-encryption.org/v1\n-> scrypt " + b64(salt) + b" %d\n" % work_factor
              + body + b"\n---")
    mac = hmac.new(hkdf(file_key, b"", b"header"), header, hashlib.sha256).digest()
    payload = ChaCha20Poly1305(hkdf(file_key, nonce, b"payload")).encrypt(
        b"\0" * 11 + b"\x01", plaintext, None)  # chunk 0, the last one
    return header + b" " + b64(mac) + b"\n" + nonce + payload
