"""`serve` answers only its own pages (issue 22, finding 5): a request naming another Host
is refused (DNS rebinding), the login's ``next`` stays on this server (open redirect), and
the pages carry a CSP with frame-ancestors 'none' and X-Frame-Options (clickjacking).

Raw HTTP (http.client, the Host header written by hand) and Chromium, whose own resolver
is told that evil.example is 127.0.0.1 (``--host-resolver-rules``), as a rebinding
attacker's DNS would answer. Every server listens on 127.0.0.1."""

from __future__ import annotations

import http.client
import json
from urllib.parse import quote, urlsplit

import pytest
from web_helpers import Serve, browser_page, needs_chromium, planned_campus, serve_args

from protean_mav.web.access import _next_path
from protean_mav.web.guard import allowed_hosts, host_allowed

EVIL = "evil.example"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    return planned_campus(tmp_path_factory, "guard")


def raw(srv, path: str, host: str, method: str = "GET", body: str | None = None,
        headers: dict | None = None) -> http.client.HTTPResponse:
    u = urlsplit(srv.url)
    conn = http.client.HTTPConnection(u.hostname, u.port, timeout=10)
    conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
    conn.putheader("Host", host)
    for k, v in (headers or {}).items():
        conn.putheader(k, v)
    data = body.encode() if body is not None else None
    if data is not None:
        conn.putheader("Content-Type", "application/x-www-form-urlencoded")
        conn.putheader("Content-Length", str(len(data)))
    conn.endheaders(data)
    resp = conn.getresponse()
    resp.body = resp.read()  # type: ignore[attr-defined]
    conn.close()
    return resp


def port_of(srv) -> int:
    return urlsplit(srv.url).port


def test_host_rules():
    names = allowed_hosts("127.0.0.1")
    for ok in ("127.0.0.1:8765", "localhost:8765", "[::1]:8765", "LOCALHOST", "localhost."):
        assert host_allowed(ok, names, 8765, any_ip=False), ok
    for bad in (f"{EVIL}:8765", EVIL, "127.0.0.1:9999", "", None, "127.0.0.1.evil.example",
                "[::1", "localhost:80x", "10.0.0.1:8765"):
        assert not host_allowed(bad, names, 8765, any_ip=False), bad
    wild = allowed_hosts("0.0.0.0", ["post"])
    assert host_allowed("192.168.1.20:8765", wild, 8765, any_ip=True)
    assert host_allowed("post:8765", wild, 8765, any_ip=True)
    assert not host_allowed(f"{EVIL}:8765", wild, 8765, any_ip=True)


def test_next_stays_on_this_server():
    assert _next_path("/") == "/" and _next_path("/?bokeh-session-id=x") == "/?bokeh-session-id=x"
    for bad in ("/\t/evil.example", "//evil.example", "/\\evil.example", "\\\\evil.example",
                "http://evil.example/", "/\n/evil.example", " /x", "/a b", "evil.example",
                "/\x00/evil.example", "https:evil.example"):
        assert _next_path(bad) == "/", bad


def test_another_host_is_refused_over_raw_http(planned):
    """DNS rebinding, as a page on evil.example would make the operator's browser ask: a
    loopback server without a login answered /api/state to it."""
    with Serve(*serve_args(planned, "--allow-host", "post.example")) as srv:
        port = port_of(srv)
        for host in (f"127.0.0.1:{port}", f"localhost:{port}", f"post.example:{port}"):
            r = raw(srv, "/api/state", host)
            assert r.status == 200, (host, r.status)
            assert "vehicles" in json.loads(r.body)
        for host in (f"{EVIL}:1234", f"{EVIL}:{port}", f"127.0.0.1:{port + 1}"):
            for path in ("/api/state", "/", "/static/js/bokeh.min.js", "/login"):
                r = raw(srv, path, host)
                assert r.status == 421, (host, path, r.status)
                assert b"vehicles" not in r.body and b"Bokeh" not in r.body
        # Bokeh's WebSocket upgrade is refused at the same door
        r = raw(srv, "/ws", f"{EVIL}:{port}", headers={
            "Upgrade": "websocket", "Connection": "Upgrade", "Sec-WebSocket-Version": "13",
            "Sec-WebSocket-Key": "dGhlIHNhbXBsZSBub25jZQ==", "Origin": f"http://{EVIL}"})
        assert r.status == 421


def test_pages_forbid_framing_and_foreign_scripts(planned, tmp_path):
    token_file = tmp_path / "post.token"
    with Serve(*serve_args(planned, "--access-token-file", str(token_file))) as srv:
        host = f"127.0.0.1:{port_of(srv)}"
        for path in ("/login", "/", "/api/state"):
            r = raw(srv, path, host)
            csp = r.getheader("Content-Security-Policy") or ""
            assert "frame-ancestors 'none'" in csp and "default-src 'self'" in csp, (path, csp)
            assert r.getheader("X-Frame-Options") == "DENY", path
            assert r.getheader("X-Content-Type-Options") == "nosniff", path


def test_login_next_cannot_leave_over_raw_http(planned, tmp_path):
    token_file = tmp_path / "post.token"
    with Serve(*serve_args(planned, "--access-token-file", str(token_file))) as srv:
        token = token_file.read_text().strip()
        host = f"127.0.0.1:{port_of(srv)}"
        for nxt in ("/\t/evil.example", "//evil.example", "/\\evil.example"):
            r = raw(srv, "/login", host, "POST", f"token={token}&next={quote(nxt)}")
            assert r.status == 302 and r.getheader("Location") == "/", (nxt, r.getheader(
                "Location"))
        r = raw(srv, "/login", host, "POST", f"token={token}&next={quote('/?x=1')}")
        assert r.getheader("Location") == "/?x=1"


@needs_chromium
def test_rebinding_is_refused_in_chromium(planned):
    """The attacker's name, resolved to 127.0.0.1 by the browser itself."""
    with Serve(*serve_args(planned)) as srv:
        with browser_page(loopback_names=[EVIL]) as P:
            resp = P.page.goto(f"http://{EVIL}:{port_of(srv)}/")
            assert resp.status == 421
            assert P.page.evaluate("() => typeof window.Bokeh") == "undefined"
            assert "protean-mav command post" not in P.page.content()


@needs_chromium
def test_login_next_cannot_leave_in_chromium(planned, tmp_path):
    """``next`` = "/", TAB, "/evil.example": Chromium drops the tab and would go to
    http://evil.example/ (a phishing page asking for the token again)."""
    token_file = tmp_path / "post.token"
    with Serve(*serve_args(planned, "--access-token-file", str(token_file))) as srv:
        token = token_file.read_text().strip()
        with browser_page() as P:
            page = P.page
            page.goto(f"{srv.url}login?next={quote(chr(47) + chr(9) + '/' + EVIL)}")
            page.fill("input[name=token]", token)
            with page.expect_navigation():
                page.click("input[type=submit]")
            page.wait_for_load_state("load")
            assert urlsplit(page.url).hostname == "127.0.0.1", page.url
            assert not [u for u in P.blocked if EVIL in u], P.blocked


@needs_chromium
def test_a_page_cannot_frame_the_command_post(planned, tmp_path):
    token_file = tmp_path / "post.token"
    with Serve(*serve_args(planned, "--access-token-file", str(token_file))) as srv:
        frame_page = tmp_path / "frame.html"
        frame_page.write_text(f'<iframe src="{srv.url}login" width="600" height="400">'
                              '</iframe>')
        with browser_page() as P:
            page = P.page
            page.goto(frame_page.as_uri())
            page.wait_for_load_state("load")
            (inner,) = [f for f in page.frames if f != page.main_frame]
            # Chromium puts its own error page in a frame the server forbids
            assert "access token" not in inner.content(), inner.url


@needs_chromium
def test_an_allowed_name_serves_the_page_and_its_websocket(planned):
    with Serve(*serve_args(planned, "--allow-host", EVIL)) as srv:
        with browser_page(loopback_names=[EVIL]) as P:
            page = P.page
            page.goto(f"http://{EVIL}:{port_of(srv)}/")
            page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                                   "Bokeh.documents[0].get_model_by_name('vehicles')")
        assert P.console_errors == [] and P.blocked == [], (P.console_errors, P.blocked)
