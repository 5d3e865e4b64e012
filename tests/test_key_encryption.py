"""Issue 20: mission keys encrypted at rest and shared by public key, judged by the real
`age` CLI (Debian's age 1.1.1, installed by .ci/run) in both directions.

Everything runs as a new user would: age, age-keygen and ssh-keygen as subprocesses,
protean-mav as one wherever the process matters (a prompt on a pseudo-terminal, no terminal
at all, the child's TMPDIR, the passphrase in its environment) and in this process
(``run_here``) where its secret comes from a file on its command line; passphrases are
typed on a pseudo-terminal (the way a person types them) or read from a --passphrase-file,
never given on a command line.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
from cli_helpers import MISSIONS, run_cli_here
from key_helpers import (
    AGE,
    PROTEAN,
    age_seal_fast,
    cli_env,
    files_holding,
    listing,
    needs_age,
    one_line_error,
    pty_run,
    run_cli,
    run_here,
    secret_file,
)

# one worker runs this module: its module-scoped fixtures are built once (Makefile: loadgroup)
pytestmark = pytest.mark.xdist_group("key_encryption")

PASSPHRASE = "correct horse battery staple"
MISSION = MISSIONS / "case1_octagon.geojson"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """The octagon planned with a fresh plaintext key: (folder, key bytes, secret hex)."""
    d = tmp_path_factory.mktemp("plain")
    run_here("plan", MISSION, "-o", d / "o", check=True)
    key = d / "o" / "patrol.key"
    raw = key.read_bytes()
    hx = json.loads(raw)["secret"]["keyed"]
    assert len(hx) == 64
    return d / "o", raw, hx


@pytest.fixture(scope="module")
def identities(tmp_path_factory):
    """An age identity and SSH ed25519 and RSA keys: {kind: (private file, public text)}."""
    d = tmp_path_factory.mktemp("ids")
    out = {}
    if shutil.which("age-keygen"):
        p = subprocess.run(["age-keygen", "-o", d / "age.txt"], capture_output=True, text=True,
                           check=True)
        out["age"] = (d / "age.txt", p.stderr.split("Public key: ")[1].strip())
    for kind, extra in (("ed25519", []), ("rsa", ["-b", "3072"])):
        f = d / f"id_{kind}"
        subprocess.run(["ssh-keygen", "-q", "-t", kind, *extra, "-N", "", "-C",
                        f"ally-{kind}", "-f", f], check=True)
        out[kind] = (f, (d / f"id_{kind}.pub").read_text().strip())
    return out


def replay_lines(key: Path, *extra: str) -> list[str]:
    proc = run_here("replay", key, "--from", "0", "--to", "120", "--step", "7.5", *extra)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.splitlines()


# ---- 1. interoperability with the real age CLI, both ways ----------------------------------


@needs_age
def test_age_opens_a_key_we_share_to_age_and_ssh_recipients(planned, identities, tmp_path):
    out, raw, hx = planned
    pubs = tmp_path / "allies.txt"
    pubs.write_text(f"# the command post's tablet\n{identities['ed25519'][1]}\n\n"
                    f"{identities['rsa'][1]}\n")
    for armor in ([], ["--armor"]):
        shared = tmp_path / f"ally{len(armor)}.key.age"
        proc = run_here("key", "share", out / "patrol.key", "--to", identities["age"][1],
                       "-R", pubs, "-o", shared, *armor)
        assert proc.returncode == 0, proc.stderr
        assert hx not in proc.stdout + proc.stderr
        assert (shared.stat().st_mode & 0o777) == 0o600
        head = shared.read_bytes()[:40]
        assert head.startswith(b"-----BEGIN AGE ENCRYPTED FILE-----" if armor
                               else b"age-encryption.org/v1\n")
        for kind in ("age", "ed25519", "rsa"):
            dec = tmp_path / f"dec_{kind}{len(armor)}.json"
            p = subprocess.run([AGE, "-d", "-i", identities[kind][0], "-o", dec, shared],
                               capture_output=True, text=True, timeout=60)
            assert p.returncode == 0, p.stderr
            assert dec.read_bytes() == raw, kind  # byte-identical JSON


@needs_age
def test_we_open_keys_age_encrypted_and_plan_the_same_files(planned, identities, tmp_path):
    out, raw, hx = planned
    plain_key = out / "patrol.key"
    want = replay_lines(plain_key)
    to_recipient = tmp_path / "r.age"
    subprocess.run([AGE, "-r", identities["age"][1], "-o", to_recipient, plain_key],
                   check=True, timeout=60)
    to_ssh = tmp_path / "s.age"
    subprocess.run([AGE, "-R", str(identities["ed25519"][0]) + ".pub", "-a", "-o", to_ssh,
                    plain_key], check=True, timeout=60)
    under_passphrase = tmp_path / "p.age"
    rc, shown = pty_run([AGE, "-p", "-o", under_passphrase, plain_key],
                        [("Enter passphrase", PASSPHRASE), ("Confirm passphrase", PASSPHRASE)])
    assert rc == 0, shown
    pw = secret_file(tmp_path / "pw", PASSPHRASE + "\n")

    assert replay_lines(to_recipient, "--identity", identities["age"][0]) == want
    assert replay_lines(to_ssh, "-i", identities["ed25519"][0]) == want
    assert replay_lines(under_passphrase, "--passphrase-file", pw) == want
    rc, shown = pty_run([*PROTEAN, "replay", under_passphrase, "--from", "0", "--to", "120",
                         "--step", "7.5"], [("Passphrase for", PASSPHRASE)], env=cli_env())
    assert rc == 0, shown
    assert [ln for ln in shown.replace("\r", "").splitlines() if ln.startswith("{")] == want

    for name, key, extra in (("r", to_recipient, ["-i", identities["age"][0]]),
                             ("s", to_ssh, ["-i", identities["ed25519"][0]]),
                             ("p", under_passphrase, ["--passphrase-file", pw])):
        before = key.read_bytes()
        proc = run_here("plan", MISSION, "-o", tmp_path / name, "--key", key, *extra)
        assert proc.returncode == 0, proc.stderr
        for f in ("mission.plan", "mission.waypoints", "path.geojson"):
            assert (tmp_path / name / f).read_bytes() == (out / f).read_bytes(), (name, f)
        assert key.read_bytes() == before  # bound already: nothing to rewrite
        assert not files_holding([tmp_path / name], hx, 0)


@needs_age
def test_age_opens_keygen_and_plan_passphrase_keys_as_the_same_json(tmp_path):
    pw = secret_file(tmp_path / "pw", PASSPHRASE + "\n")
    proc = run_here("keygen", tmp_path / "k.key", "--passphrase", "--passphrase-file", pw)
    assert proc.returncode == 0, proc.stderr
    assert "encrypted under a passphrase" in proc.stdout
    proc = run_here("plan", MISSION, "-o", tmp_path / "o", "--passphrase-file", pw,
                   "--passphrase", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["key_encrypted"] is True
    for key in (tmp_path / "k.key", tmp_path / "o" / "patrol.key"):
        assert key.read_bytes().startswith(b"age-encryption.org/v1\n-> scrypt ")
        assert (key.stat().st_mode & 0o777) == 0o600
        dec = tmp_path / (key.name + ".json")
        rc, shown = pty_run([AGE, "-d", "-o", dec, key], [("passphrase", PASSPHRASE)])
        assert rc == 0, shown
        doc = json.loads(dec.read_text())
        assert doc["format"] == "protean-mav-key"
        # the fingerprint is the key's (its JSON), not the ciphertext's
        if key.parent.name == "o":
            dec.chmod(0o600)
            info = json.loads(run_here("key", "info", dec, "--json", check=True).stdout)
            assert info["fingerprint"] == summary["key_fingerprint"]
            assert info["encrypted"] is None
    assert not files_holding([tmp_path / "o"], doc["secret"]["keyed"], 0)


# ---- 2. replay from an encrypted key: same lines, no plaintext anywhere -----------------------


def test_replay_from_an_encrypted_key_writes_no_plaintext(planned, tmp_path):
    out, raw, hx = planned
    folder = tmp_path / "field"
    folder.mkdir()
    plain = folder / "plain.key"
    plain.write_bytes(raw)
    plain.chmod(0o600)
    pw = secret_file(tmp_path / "pw", PASSPHRASE)
    sealed = folder / "patrol.key"
    proc = run_here("key", "encrypt", plain, "-o", sealed, "--passphrase",
                   "--passphrase-file", pw)
    assert proc.returncode == 0, proc.stderr
    plain.unlink()  # from here on, only the sealed key exists
    want = None
    own_tmp = tmp_path / "tmp"  # the child's temporary folder (TMPDIR): nothing else writes it
    own_tmp.mkdir()
    system_tmp = Path(tempfile.gettempdir())
    before = {"key folder": listing(folder), "TMPDIR": listing(own_tmp)}
    t0 = time.time_ns()
    env = cli_env(TMPDIR=str(own_tmp))
    proc = run_cli("replay", sealed, "--from", "0", "--to", "120", "--step", "7.5",
                   "--passphrase-file", pw, env=env)
    assert proc.returncode == 0, proc.stderr
    rc, shown = pty_run([*PROTEAN, "replay", sealed, "--from", "0", "--to", "120", "--step",
                         "7.5"], [("Passphrase for", PASSPHRASE)], env=env, cwd=tmp_path)
    assert rc == 0, shown
    after = {"key folder": listing(folder), "TMPDIR": listing(own_tmp)}
    assert after == before
    want = replay_lines(out / "patrol.key")
    assert proc.stdout.splitlines() == want
    assert [ln for ln in shown.replace("\r", "").splitlines() if ln.startswith("{")] == want
    # every file written meanwhile, here and in the system's temporary folder
    assert files_holding([tmp_path, system_tmp], hx, t0) == []
    assert hx not in proc.stdout + proc.stderr + shown


# ---- 3. failures: one line each, non-zero, nothing written -----------------------------------


@pytest.fixture(scope="module")
def sealed_keys(planned, identities, tmp_path_factory):
    """The planned key under a passphrase (at a low scrypt work factor: the tests below
    open it some 15 times; protean-mav's own sealing is tested in section 2) and to the age
    identity (via protean-mav)."""
    out, raw, _ = planned
    d = tmp_path_factory.mktemp("sealed")
    secret_file(d / "p.key", "").write_bytes(age_seal_fast(raw, PASSPHRASE))
    run_here("key", "share", out / "patrol.key", "-o", d / "r.key", "--to",
            identities["ed25519"][1], check=True)
    return d


def _altered(src: Path, dst: Path, how: str) -> Path:
    data = bytearray(src.read_bytes())
    if how == "truncated":
        data = data[: len(data) - 40]
    elif how == "truncated-header":
        data = data[:50]
    elif how == "tampered-payload":
        data[-30] ^= 0x01
    elif how == "tampered-mac":
        at = data.index(b"\n--- ") + 8
        data[at] = ord("A") if data[at] != ord("A") else ord("B")
    dst.write_bytes(bytes(data))
    dst.chmod(0o600)
    return dst


@pytest.mark.parametrize("how,words", [
    ("wrong-passphrase", ["wrong passphrase"]),
    ("wrong-identity", ["none of the identities", "SSH ed25519 key"]),
    ("no-identity", ["give --identity"]),
    ("truncated", ["damaged or truncated"]),
    ("truncated-header", ["truncated"]),
    ("tampered-payload", ["damaged or truncated"]),
    ("tampered-mac", ["altered"]),
])
def test_bad_secrets_and_damaged_files_are_one_line_and_write_nothing(
        how, words, sealed_keys, identities, tmp_path):
    pw = secret_file(tmp_path / "pw", PASSPHRASE)
    if how == "wrong-passphrase":
        key, extra = sealed_keys / "p.key", ["--passphrase-file",
                                             secret_file(tmp_path / "bad", "not it")]
    elif how == "wrong-identity":
        key, extra = sealed_keys / "r.key", ["--identity", identities["rsa"][0]]
    elif how == "no-identity":
        key, extra = sealed_keys / "r.key", []
    else:
        src = sealed_keys / ("r.key" if how == "tampered-mac" else "p.key")
        key = _altered(src, tmp_path / "k.key", how)
        extra = (["-i", identities["ed25519"][0]] if how == "tampered-mac"
                 else ["--passphrase-file", pw])
    before = listing(tmp_path)
    proc = run_here("replay", key, "--at", "10", *extra)
    one_line_error(proc, *words)
    assert proc.stdout == ""
    proc = run_here("plan", MISSION, "-o", tmp_path / "o", "--key", key, *extra)
    one_line_error(proc, *words)
    assert not (tmp_path / "o").exists()
    assert listing(tmp_path) == before


def test_no_terminal_and_no_passphrase_file_is_one_line(sealed_keys):
    proc = run_cli("replay", sealed_keys / "p.key", "--at", "1")  # no stdin, no tty in CI
    one_line_error(proc, "no terminal", "--passphrase-file", "PROTEAN_MAV_PASSPHRASE")


def test_the_environment_variable_serves_services(planned, sealed_keys):
    proc = run_cli("replay", sealed_keys / "p.key", "--from", "0", "--to", "120", "--step",
                   "7.5", env=cli_env(PROTEAN_MAV_PASSPHRASE=PASSPHRASE))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == replay_lines(planned[0] / "patrol.key")


# ---- 4. prompts never echo; no passphrase on any command line -------------------------------


def test_prompts_do_not_echo_and_the_passphrase_is_in_no_argv(sealed_keys, tmp_path):
    seen = {}

    def look(pid):  # while replay waits at its prompt: every command line on the machine
        seen["ps"] = subprocess.run(["ps", "-eww", "-o", "args="], capture_output=True,
                                    text=True).stdout
        seen["cmdline"] = Path(f"/proc/{pid}/cmdline").read_bytes().decode("utf-8", "replace")
        seen["replay_running"] = "replay" in seen["cmdline"]

    rc, shown = pty_run([*PROTEAN, "replay", sealed_keys / "p.key", "--at", "30"],
                        [("Passphrase for", PASSPHRASE)], env=cli_env(), at_prompt=look)
    assert rc == 0, shown
    assert seen["replay_running"]
    assert PASSPHRASE not in seen["ps"] and PASSPHRASE not in seen["cmdline"]
    assert PASSPHRASE not in shown  # the terminal never showed what was typed
    assert '"t_s": 30.0' in shown

    new = tmp_path / "new.key"
    rc, shown = pty_run([*PROTEAN, "keygen", new, "--passphrase"],
                        [("New passphrase for", "s3cret pass"), ("Repeat", "s3cret pass")],
                        env=cli_env())
    assert rc == 0, shown
    assert "s3cret" not in shown and new.read_bytes().startswith(b"age-encryption.org/v1")
    rc, shown = pty_run([*PROTEAN, "keygen", tmp_path / "no.key", "--passphrase"],
                        [("New passphrase for", "one"), ("Repeat", "two")], env=cli_env())
    assert rc != 0 and "differ" in shown and not (tmp_path / "no.key").exists()


def test_no_command_takes_a_passphrase_on_its_command_line():
    """Every option named like a passphrase is a flag or a file: the value never sits in argv."""
    import click

    from protean_mav.cli import COMMANDS, cli

    ctx = click.Context(cli)
    checked = 0
    stack = [cli.get_command(ctx, name) for name in COMMANDS]
    while stack:
        cmd = stack.pop()
        if isinstance(cmd, click.Group):
            stack += list(cmd.commands.values())
            continue
        for p in cmd.params:
            if any("passphrase" in o for o in p.opts):
                checked += 1
                assert (getattr(p, "is_flag", False)
                        or isinstance(p.type, click.Path)), (cmd.name, p.opts)
    assert checked >= 15


# ---- 5. every command that reads a key reads an encrypted one ---------------------------------

KEY_READERS = ["plan", "replay", "metrics", "watch", "keep-time", "serve", "upload", "assess",
               "simulate", "plot", "preview"]


@pytest.mark.parametrize("name", KEY_READERS)
def test_every_key_reader_has_the_shared_options(name):
    proc = run_cli_here(name, "--help")  # a help text: in this process
    assert proc.returncode == 0, proc.stderr
    assert "--passphrase-file" in proc.stdout and "--identity" in proc.stdout


def test_offline_readers_give_the_same_results_from_an_encrypted_key(planned, sealed_keys,
                                                                    identities, tmp_path):
    out, _, _ = planned
    pw = secret_file(tmp_path / "pw", PASSPHRASE)
    plain = run_here("metrics", out / "patrol.key", "--json", check=True).stdout
    sealed = run_here("metrics", sealed_keys / "p.key", "--json", "--passphrase-file", pw,
                     check=True).stdout
    assert sealed == plain
    shared = run_here("metrics", sealed_keys / "r.key", "--json", "-i", identities["ed25519"][0],
                     check=True).stdout
    assert shared == plain
    proc = run_here("plot", sealed_keys / "p.key", "-o", tmp_path / "p.png",
                   "--passphrase-file", pw)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    args = ["--shots", "40", "--planned-only", "--method", "awg", "--workers", "1", "-q",
            "--json"]
    folder = tmp_path / "sealed_plan"
    shutil.copytree(out, folder)
    shutil.copy(sealed_keys / "p.key", folder / "patrol.key")
    a = run_here("assess", out, *args, check=True).stdout
    b = run_here("assess", folder, "--passphrase-file", pw, *args, check=True).stdout
    assert json.loads(a) == json.loads(b)


# ---- 6. key info, rewrap, encrypt/decrypt ------------------------------------------------------


def test_key_info_tells_everything_but_the_secret(planned, sealed_keys, identities, tmp_path):
    out, raw, hx = planned
    pw = secret_file(tmp_path / "pw", PASSPHRASE)
    plain = json.loads(run_here("key", "info", out / "patrol.key", "--json", check=True).stdout)
    assert plain["encrypted"] is None and plain["source"] == "keyed"
    assert plain["mission"] and plain["laps"] >= 1 and plain["version"] == 3
    p = run_here("key", "info", sealed_keys / "p.key", "--passphrase-file", pw, "--json",
                check=True).stdout
    info = json.loads(p)
    assert info["encrypted"]["to"] == "passphrase"
    assert [s["type"] for s in info["encrypted"]["stanzas"]] == ["scrypt"]
    assert info["fingerprint"] == plain["fingerprint"]  # the key's, not the ciphertext's
    both = tmp_path / "both.age"
    run_here("key", "share", out / "patrol.key", "--to", identities["rsa"][1], "--to",
            identities["age"][1], "-R", str(identities["ed25519"][0]) + ".pub", "-o", both,
            check=True)
    text = run_here("key", "info", both, check=True).stdout  # no identity: the header alone
    assert "3 recipients" in text and "locked" in text
    head = json.loads(run_here("key", "info", both, "--json", check=True).stdout)
    kinds = sorted(s["type"] for s in head["encrypted"]["stanzas"])
    assert kinds == ["X25519", "ssh-ed25519", "ssh-rsa"]
    share_said = run_here("key", "share", out / "patrol.key", "--to", identities["rsa"][1],
                         "-o", tmp_path / "x.age", check=True).stdout
    rsa_tag = next(s["tag"] for s in head["encrypted"]["stanzas"] if s["type"] == "ssh-rsa")
    assert f"[tag {rsa_tag}]" in share_said  # who it is for can be checked against the header
    opened = json.loads(run_here("key", "info", both, "--json", "-i", identities["age"][0],
                                check=True).stdout)
    assert opened["fingerprint"] == plain["fingerprint"]
    for doc in (p, text, share_said, json.dumps(opened)):
        assert hx not in doc.lower()


def test_rewrap_changes_the_protection_not_the_key(planned, sealed_keys, identities, tmp_path):
    out, raw, _ = planned
    old = secret_file(tmp_path / "old", PASSPHRASE)
    new = secret_file(tmp_path / "new", "another passphrase")
    key = tmp_path / "k.key"
    shutil.copy(sealed_keys / "p.key", key)
    fp = json.loads(run_here("key", "info", out / "patrol.key", "--json",
                            check=True).stdout)["fingerprint"]
    said = run_here("key", "rewrap", key, "--passphrase-file", old, "--new-passphrase-file", new,
                   check=True).stdout
    assert fp in said
    one_line_error(run_here("replay", key, "--at", "1", "--passphrase-file", old),
                   "wrong passphrase")
    assert run_here("replay", key, "--at", "1", "--passphrase-file", new,
                   check=True).stdout == run_here("replay", out / "patrol.key", "--at", "1",
                                                 check=True).stdout
    run_here("key", "rewrap", key, "--passphrase-file", new, "--to", identities["age"][1],
            check=True)
    info = json.loads(run_here("key", "info", key, "-i", identities["age"][0], "--json",
                              check=True).stdout)
    assert info["encrypted"]["to"] == "recipients" and info["fingerprint"] == fp
    # plan cannot bind a mission to a key only its recipients can seal again
    run_here("keygen", tmp_path / "unbound.key", check=True)
    run_here("key", "share", tmp_path / "unbound.key", "--to", identities["age"][1], "-o",
            tmp_path / "unbound.age", check=True)
    other = run_here("plan", MISSION, "-o", tmp_path / "o", "--key", tmp_path / "unbound.age",
                    "-i", identities["age"][0])
    one_line_error(other, "encrypted to recipients", "nothing written")
    assert not (tmp_path / "o").exists()
    # decrypt gives back the very bytes the key was
    run_here("key", "decrypt", key, "-o", tmp_path / "back.key", "-i", identities["age"][0],
            check=True)
    assert (tmp_path / "back.key").read_bytes() == raw
    assert ((tmp_path / "back.key").stat().st_mode & 0o777) == 0o600
    one_line_error(run_here("key", "encrypt", key, "--passphrase", "--passphrase-file", new),
                   "already encrypted")
    one_line_error(run_here("key", "rewrap", tmp_path / "back.key", "--passphrase",
                           "--new-passphrase-file", new), "not encrypted")


def test_plan_binds_a_passphrase_keygen_key_and_keeps_it_sealed(tmp_path):
    pw = secret_file(tmp_path / "pw", PASSPHRASE)
    run_here("keygen", tmp_path / "team.key", "--passphrase", "--passphrase-file", pw,
            check=True)
    before = tmp_path / "team.key"
    # alpha below what any key fits on this mission (up to ~1.66-1.86 m by key): a fresh
    # random key whose path is longer than average must not fail this test
    proc = run_here("plan", MISSION, "-o", tmp_path / "o", "--key", before, "--alpha", "1.0",
                   "--passphrase-file", pw, "--json")
    assert proc.returncode == 0, proc.stderr
    assert before.read_bytes().startswith(b"age-encryption.org/v1\n-> scrypt ")
    info = json.loads(run_here("key", "info", before, "--passphrase-file", pw, "--json",
                              check=True).stdout)
    assert info["mission"] and info["fingerprint"] == json.loads(proc.stdout)["key_fingerprint"]
    from protean_mav.cli.key_access import KeyAccess
    from protean_mav.planning.key import open_key

    hx = open_key(before, KeyAccess(pw)).key.keyed_secret.hex()
    assert not files_holding([tmp_path], hx, 0)


@needs_age
def test_a_passphrase_protected_ssh_identity_is_asked_for_as_age_asks(planned, tmp_path):
    """--identity ~/.ssh/id_ed25519 with a passphrase: asked on the terminal, without echo,
    and the key age encrypted to its public half opens."""
    out, _, _ = planned
    ssh_key = tmp_path / "id_ed25519"
    subprocess.run(["ssh-keygen", "-q", "-t", "ed25519", "-N", "ssh key words", "-f", ssh_key],
                   check=True)
    sealed = tmp_path / "to_ssh.age"
    subprocess.run([AGE, "-R", str(ssh_key) + ".pub", "-o", sealed, out / "patrol.key"],
                   check=True, timeout=60)
    argv = [*PROTEAN, "replay", sealed, "--from", "0", "--to", "120", "--step", "7.5",
            "--identity", ssh_key]
    rc, shown = pty_run(argv, [("Passphrase for SSH key", "ssh key words")], env=cli_env())
    assert rc == 0, shown
    assert "ssh key words" not in shown
    assert ([ln for ln in shown.replace("\r", "").splitlines() if ln.startswith("{")]
            == replay_lines(out / "patrol.key"))
    rc, shown = pty_run(argv, [("Passphrase for SSH key", "not the words")], env=cli_env())
    assert rc != 0 and "wrong passphrase for SSH key" in shown and '"t_s"' not in shown
    one_line_error(run_cli(*argv[3:]), "SSH key", "no terminal")


def test_plan_passphrase_on_a_plaintext_key_encrypts_it_in_place(planned, tmp_path):
    out, raw, hx = planned
    key = tmp_path / "k.key"
    key.write_bytes(raw)
    key.chmod(0o600)
    pw = secret_file(tmp_path / "pw", PASSPHRASE)
    proc = run_here("plan", MISSION, "-o", tmp_path / "o", "--key", key, "--passphrase",
                   "--passphrase-file", pw, "--json")
    assert proc.returncode == 0, proc.stderr
    assert key.read_bytes().startswith(b"age-encryption.org/v1\n-> scrypt ")
    assert hx.encode() not in key.read_bytes()
    assert json.loads(proc.stdout)["key_fingerprint"] == json.loads(
        run_here("key", "info", out / "patrol.key", "--json", check=True).stdout)["fingerprint"]
    for f in ("mission.plan", "mission.waypoints", "path.geojson"):
        assert (tmp_path / "o" / f).read_bytes() == (out / f).read_bytes()
