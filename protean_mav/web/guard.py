"""What the command post answers, and how its pages may be used by a browser.

* **Host**: every request (page, BokehJS, WebSocket, /api/state, login) must name this
  server in its ``Host`` header: the address it is bound to (any of 127.0.0.1, localhost
  and ::1 on loopback; any IP literal when bound to all interfaces) or a name given with
  ``--allow-host``, and, when a port is given, the bound port. A page elsewhere that makes
  the operator's browser resolve its own name to 127.0.0.1 (DNS rebinding) sends its own
  name as Host and gets ``421 Misdirected Request``; without this, a loopback server
  without a login showed it the vehicles' positions. An IP literal cannot be rebound, so
  accepting any on a wildcard bind opens nothing.
* **Pages**: a Content-Security-Policy (scripts, styles, data and the WebSocket from this
  server only; no plugin, no ``<base>``, forms post here; ``frame-ancestors 'none'``),
  ``X-Frame-Options: DENY`` for browsers without CSP 3, ``nosniff`` and no referrer.
  Bokeh's page bootstraps with inline scripts, so scripts allow ``'unsafe-inline'`` (from
  this origin's pages only: nothing on them comes from a visitor). With ``--tiles`` the
  tile server's origin is allowed for images.

Both hook into Tornado where it is meant to be extended: an
``HTTPServerConnectionDelegate`` in front of the application (so a refused Host never
reaches a handler, the WebSocket upgrade included) and an ``OutputTransform``.
"""

from __future__ import annotations

import ipaddress
from collections.abc import Iterable
from urllib.parse import urlsplit

from tornado import httputil
from tornado.web import OutputTransform

from .figure import TILE_PROVIDER

__all__ = ["HostGuard", "allowed_hosts", "content_security_policy", "host_allowed",
           "security_headers"]

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
WILDCARDS = ("0.0.0.0", "::", "")


def allowed_hosts(bound_host: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """The Host names this server answers to (lower case, no brackets or port)."""
    names = {_bare(h) for h in extra if h.strip()}
    bound = _bare(bound_host)
    if bound in LOOPBACK_NAMES:
        names.update(LOOPBACK_NAMES)
    elif bound not in WILDCARDS:
        names.add(bound)
    return frozenset(names)


def _bare(host: str) -> str:
    h = host.strip().lower().rstrip(".")
    return h[1:-1] if h.startswith("[") and h.endswith("]") else h


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def host_allowed(header: str | None, names: frozenset[str], port: int, *,
                 any_ip: bool) -> bool:
    """Whether a request's Host header names this server."""
    if not header:
        return False
    value = header.strip().lower()
    if value.startswith("["):  # [v6]:port
        end = value.find("]")
        if end < 0:
            return False
        name, rest = value[1:end], value[end + 1:]
        if rest and not rest.startswith(":"):
            return False
        port_text = rest[1:]
    elif value.count(":") == 1:
        name, port_text = value.split(":")
    elif ":" in value:  # a bare IPv6 literal (not valid in Host, but unambiguous)
        name, port_text = value, ""
    else:
        name, port_text = value, ""
    name = name.rstrip(".")
    if port_text and (not port_text.isdigit() or int(port_text) != port):
        return False
    return name in names or (any_ip and _is_ip(name))


class HostGuard(httputil.HTTPServerConnectionDelegate):
    """In front of the Tornado application: a request whose Host is not this server's is
    answered 421 and never reaches a handler."""

    def __init__(self, app, names: frozenset[str], port: int, *, any_ip: bool):
        self.app = app
        self.names = names
        self.port = port
        self.any_ip = any_ip

    def start_request(self, server_conn, request_conn) -> httputil.HTTPMessageDelegate:
        return _CheckedRequest(self, self.app.start_request(server_conn, request_conn),
                               request_conn)

    def on_close(self, server_conn) -> None:
        self.app.on_close(server_conn)


class _CheckedRequest(httputil.HTTPMessageDelegate):
    def __init__(self, guard: HostGuard, inner, conn):
        self.guard, self.inner, self.conn = guard, inner, conn
        self.refused = False

    def headers_received(self, start_line, headers):
        g = self.guard
        if host_allowed(headers.get("Host"), g.names, g.port, any_ip=g.any_ip):
            return self.inner.headers_received(start_line, headers)
        self.refused = True
        body = b"421 Misdirected Request: this server does not answer to that Host name\n"
        self.conn.write_headers(
            httputil.ResponseStartLine("HTTP/1.1", 421, "Misdirected Request"),
            httputil.HTTPHeaders({"Content-Type": "text/plain; charset=utf-8",
                                  "Content-Length": str(len(body)), "Connection": "close",
                                  **security_headers(())}),
            body)
        self.conn.finish()
        return None

    def data_received(self, chunk):
        if not self.refused:
            return self.inner.data_received(chunk)
        return None

    def finish(self) -> None:
        if not self.refused:
            self.inner.finish()

    def on_connection_close(self) -> None:
        if not self.refused:
            self.inner.on_connection_close()


def content_security_policy(image_origins: Iterable[str] = ()) -> str:
    images = " ".join(["'self'", "data:", "blob:", *image_origins])
    return ("default-src 'self'; script-src 'self' 'unsafe-inline'; "
            "style-src 'self' 'unsafe-inline'; "
            f"img-src {images}; font-src 'self' data:; connect-src 'self'; "
            "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")


def security_headers(image_origins: Iterable[str]) -> dict[str, str]:
    return {"Content-Security-Policy": content_security_policy(image_origins),
            "X-Frame-Options": "DENY", "X-Content-Type-Options": "nosniff",
            "Referrer-Policy": "no-referrer"}


def tile_origins(tiles: bool) -> tuple[str, ...]:
    """The origin of the background tiles the pages may show (``--tiles``)."""
    if not tiles:
        return ()
    u = urlsplit(TILE_PROVIDER.build_url())
    return (f"{u.scheme}://{u.netloc}",)


def header_transform(image_origins: Iterable[str]):
    """An OutputTransform class adding the security headers to every response."""
    headers = security_headers(tuple(image_origins))

    class SecurityHeaders(OutputTransform):
        def transform_first_chunk(self, status_code, response_headers, chunk, finishing):
            for name, value in headers.items():
                response_headers.setdefault(name, value)
            return status_code, response_headers, chunk

    return SecurityHeaders
