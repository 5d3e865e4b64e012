"""`protean-mav serve` with a login: off loopback it refuses to start without one, the
token file is a secret (mode 0600, never printed), the page, its WebSocket and /api/state
each refuse a visitor without the token, and with a certificate it all goes over
HTTPS/WSS. Every server here listens on 127.0.0.1 (a login is asked for there too when a
token file is given), so no test needs another address."""

from __future__ import annotations

import asyncio
import json
import shutil
import ssl
import stat
import subprocess
import urllib.error

import pytest
from upload_helpers import run_cli
from web_helpers import (
    Serve,
    browser_page,
    needs_chromium,
    one_line_error,
    planned_campus,
    serve_args,
)

from protean_mav.web.access import TokenAuth, load_or_create_token


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    return planned_campus(tmp_path_factory, "access")


def status_of(srv, path, headers=None, context=None) -> int:
    try:
        srv.get(path, headers=headers, context=context)
    except urllib.error.HTTPError as exc:
        return exc.code
    return 200


def test_off_loopback_without_login_is_refused_before_binding(planned, tmp_path):
    one_line_error(run_cli("serve", *serve_args(planned, "--host", "0.0.0.0")),
                   "--access-token-file", "--no-login")
    one_line_error(run_cli("serve", *serve_args(planned, "--access-token-file",
                                                str(tmp_path / "t"), "--no-login")),
                   "exclude")
    one_line_error(run_cli("serve", *serve_args(planned, "--tls-key", str(planned /
                                                                         "mission.plan"))),
                   "--tls-cert")
    assert not (tmp_path / "t").exists()  # nothing written by a refused start


def test_bad_token_files_and_certificates_are_one_line(planned, tmp_path):
    loose = tmp_path / "loose.token"
    loose.write_text("x" * 40 + "\n")
    loose.chmod(0o644)
    one_line_error(run_cli("serve", *serve_args(planned, "--access-token-file", str(loose))),
                   "chmod 600")
    short = tmp_path / "short.token"
    short.write_text("abc\n")
    short.chmod(0o600)
    one_line_error(run_cli("serve", *serve_args(planned, "--access-token-file", str(short))),
                   "at least 16")
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    one_line_error(run_cli("serve", *serve_args(planned, "--access-token-file",
                                                str(a_file / "t"))),
                   "cannot write access token")
    not_pem = tmp_path / "cert.pem"
    not_pem.write_text("not a certificate\n")
    one_line_error(run_cli("serve", *serve_args(planned, "--tls-cert", str(not_pem))),
                   "cannot use certificate")


def test_token_file_is_created_as_a_secret_and_reused(tmp_path):
    path = tmp_path / "post.token"
    token, created = load_or_create_token(path)
    assert created and len(token) >= 40
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    again, created_again = load_or_create_token(path)
    assert again == token and not created_again
    auth = TokenAuth(token)
    assert auth.token_is(token + "\n") and not auth.token_is(token[:-1])


def _websocket_answers(url: str, token: str) -> dict:
    """Open Bokeh's WebSocket (/ws) with a session token of a logged-in page, once with the
    login cookie and once without, and with the cookie but a token of the client's own
    making; {"cookie", "none", "forged"}: "message" when Bokeh answered (its ACK), else
    how it ended."""
    import re

    from bokeh.util.token import generate_jwt_token, generate_session_id
    from tornado.httpclient import AsyncHTTPClient, HTTPClientError, HTTPRequest
    from tornado.websocket import websocket_connect

    async def go():
        http = AsyncHTTPClient()
        login = await http.fetch(url + "login", method="POST", follow_redirects=False,
                                 raise_error=False, body=f"token={token}&next=/")
        assert login.code == 302
        cookie = login.headers["Set-Cookie"].split(";")[0]
        page = await http.fetch(url, headers={"Cookie": cookie})
        (session,) = set(re.findall(r'"token":"([^"]+)"', page.body.decode()))
        forged = generate_jwt_token(generate_session_id())
        out = {}
        for name, headers, tok in (("cookie", {"Cookie": cookie}, session),
                                   ("none", {}, session),
                                   ("forged", {"Cookie": cookie}, forged)):
            req = HTTPRequest(url.replace("http", "ws", 1) + "ws", headers=headers,
                              connect_timeout=10, request_timeout=10)
            try:
                conn = await websocket_connect(req, subprotocols=["bokeh", tok])
            except HTTPClientError as exc:
                out[name] = f"HTTP {exc.code}"
                continue
            msg = await asyncio.wait_for(conn.read_message(), 10)
            out[name] = "message" if msg is not None else "closed"
            conn.close()
        return out

    return asyncio.run(go())


@needs_chromium
def test_login_guards_page_websocket_and_api(planned, tmp_path):
    token_file = tmp_path / "post.token"
    with Serve(*serve_args(planned, "--access-token-file", str(token_file))) as srv:
        token = token_file.read_text().strip()
        assert stat.S_IMODE(token_file.stat().st_mode) == 0o600
        assert "login with the access token in" in srv.banner
        # /api/state: the bearer token or nothing
        assert status_of(srv, "/api/state") == 401
        assert status_of(srv, "/api/state", {"Authorization": "Bearer " + "x" * 43}) == 401
        st = json.loads(srv.get("/api/state", {"Authorization": f"Bearer {token}"}))
        assert "vehicles" in st
        # Bokeh's WebSocket, with a page's own session token: it answers only with the
        # cookie (its open() is @authenticated; without a user it fails and Tornado closes)
        answers = _websocket_answers(srv.url, token)
        assert answers["cookie"] == "message" and answers["none"] != "message", answers
        # a session token made up by the client (Bokeh's default, unsigned) is refused
        # even with the cookie: serve has Bokeh sign its session tokens
        assert answers["forged"] != "message", answers
        with browser_page() as P:
            page = P.page
            page.goto(srv.url)
            assert "/login" in page.url and page.locator("input[name=token]").count() == 1
            assert page.evaluate("() => typeof window.Bokeh") == "undefined"
            page.fill("input[name=token]", "not-the-token-at-all-00000")
            with page.expect_navigation() as nav:
                page.click("input[type=submit]")
            assert nav.value.status == 403 and "not the access token" in page.content()
            # chromium logs the 403 of that answer; nothing else may be logged
            assert [e for e in P.console_errors if "403" not in e] == []
            P.console_errors.clear()
            page.fill("input[name=token]", token)
            page.click("input[type=submit]")
            page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                   "Bokeh.documents[0].get_model_by_name('vehicles')")
            assert "/login" not in page.url
            html = page.content()
            cookies = page.context.cookies()
        assert P.console_errors == [] and P.blocked == []
        assert [c["name"] for c in cookies] == ["protean_mav_access"]
        assert cookies[0]["httpOnly"] and cookies[0]["sameSite"] == "Strict"
        for seen in (html, *P.websocket_frames, cookies[0]["value"]):
            assert token not in seen
    assert token not in srv.banner and token not in srv.stderr


def _self_signed(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl absent (apt-get install openssl) to make a test certificate")
    cert, key = tmp_path / "post.crt", tmp_path / "post.key"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
                    "-subj", "/CN=127.0.0.1", "-addext", "subjectAltName=IP:127.0.0.1",
                    "-keyout", str(key), "-out", str(cert)], check=True,
                   capture_output=True)
    return cert, key


@needs_chromium
def test_tls_serves_https_and_wss(planned, tmp_path):
    cert, key = _self_signed(tmp_path)
    token_file = tmp_path / "post.token"
    with Serve(*serve_args(planned, "--access-token-file", str(token_file),
                           "--tls-cert", str(cert), "--tls-key", str(key))) as srv:
        assert srv.url.startswith("https://127.0.0.1:")
        token = token_file.read_text().strip()
        trust = ssl.create_default_context(cafile=str(cert))
        st = json.loads(srv.get("/api/state", {"Authorization": f"Bearer {token}"},
                                context=trust))
        assert "vehicles" in st
        with pytest.raises(urllib.error.URLError):  # no certificate trusted: refused
            srv.get("/api/state", {"Authorization": f"Bearer {token}"},
                    context=ssl.create_default_context())
        with browser_page(ignore_https_errors=True) as P:
            page = P.page
            page.goto(srv.url)
            page.fill("input[name=token]", token)
            page.click("input[type=submit]")
            page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                   "Bokeh.documents[0].get_model_by_name('vehicles')")
            cookies = page.context.cookies()
        assert P.console_errors == [] and P.blocked == []
        assert P.websocket_urls and all(u.startswith("wss://127.0.0.1:")
                                        for u in P.websocket_urls)
        assert cookies[0]["secure"]
