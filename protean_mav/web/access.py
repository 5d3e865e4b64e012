"""Who may see the command post: an access token, asked for on a login page.

The page shows where our own vehicles are and where their keys say they will be: on an
address other than loopback that is what an adversary on the same network wants. So
``serve`` off loopback asks for an access token (or is told ``--no-login``).

- The token lives in a file of its own, created when absent with 256 bits from
  ``secrets`` (mode 0600, like every secret here) and never printed: the operator
  passes the file on, or reads it out.
- Browsers: ``/login`` takes the token once and sets a signed cookie (Tornado's
  ``set_signed_cookie``, signed with a secret drawn at each start, so a restart logs
  everybody out; it holds no part of the token).
- Scripts send ``Authorization: Bearer TOKEN``.
- The checks are Bokeh's own: its ``AuthProvider`` hooks guard the page and its
  WebSocket (``@authenticated`` in Bokeh's handlers), and Bokeh signs its session tokens;
  ``/api/state`` asks the same provider.

The login form is the only HTML written by hand here: a page with one password field and
nothing fetched.
"""

from __future__ import annotations

import hmac
import html
import secrets
import ssl
from pathlib import Path
from urllib.parse import urlsplit

from bokeh.server.auth_provider import AuthProvider
from tornado.web import RequestHandler

from ..errors import KeyFileError, OutputError
from ..fileio import secret_file_problem, write_atomic

__all__ = ["COOKIE", "TokenAuth", "load_or_create_token", "tls_context"]

COOKIE = "protean_mav_access"
COOKIE_DAYS = 1  # a shift; then the token is asked for again
MIN_TOKEN_CHARS = 16


def load_or_create_token(path: str | Path) -> tuple[str, bool]:
    """(token, created): read the token in ``path``, or write a new one there."""
    p = Path(path)
    if not p.exists():
        token = secrets.token_urlsafe(32)  # 256 bits
        try:
            write_atomic(p, token + "\n", secret=True)
        except OutputError as exc:
            raise KeyFileError(f"cannot write access token {p}: {exc.reason}") from None
        return token, True
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyFileError(f"cannot read access token {p}: {exc.__class__.__name__}") from None
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    if len(lines) != 1 or len(lines[0]) < MIN_TOKEN_CHARS or any(c.isspace() for c in lines[0]):
        raise KeyFileError(f"access token {p}: expected one line of at least "
                           f"{MIN_TOKEN_CHARS} characters without spaces")
    problem = secret_file_problem(p)
    if problem:
        raise KeyFileError(f"access token {problem}")
    return lines[0], False


def tls_context(cert: str | Path, key: str | Path | None = None) -> ssl.SSLContext:
    """A server-side TLS context (the standard library's defaults) for a PEM certificate
    chain and its private key."""
    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    try:
        ctx.load_cert_chain(str(cert), None if key is None else str(key))
    except (OSError, ssl.SSLError) as exc:
        raise KeyFileError(f"cannot use certificate {cert}"
                           + ("" if key is None else f" with key {key}")
                           + f": {getattr(exc, 'reason', None) or exc.__class__.__name__}"
                           ) from None
    return ctx


def _same(a: str, b: str) -> bool:
    return hmac.compare_digest(a.encode("utf-8"), b.encode("utf-8"))


class TokenAuth(AuthProvider):
    """Bokeh's authentication hooks for one access token."""

    def __init__(self, token: str):
        self._token = token
        self.cookie_secret = secrets.token_bytes(32)  # for the Tornado application
        # Bokeh signs its session tokens with this, so that a WebSocket client cannot make
        # up a session of its own (Bokeh's default is unsigned tokens)
        self.session_secret = secrets.token_bytes(32)
        super().__init__()

    def user_of(self, handler: RequestHandler) -> str | None:
        """"script" (a right bearer token), "operator" (a right cookie) or None."""
        scheme, _, value = handler.request.headers.get("Authorization", "").partition(" ")
        if scheme.lower() == "bearer" and _same(value.strip(), self._token):
            return "script"
        cookie = handler.get_signed_cookie(COOKIE, max_age_days=COOKIE_DAYS)
        return "operator" if cookie == b"operator" else None

    def token_is(self, given: str) -> bool:
        return _same(given.strip(), self._token)

    @property
    def get_user(self):
        return self.user_of

    @property
    def login_url(self) -> str:
        return "/login"

    @property
    def login_handler(self):
        return _LoginHandler

    @property
    def logout_url(self) -> str:
        return "/logout"

    @property
    def logout_handler(self):
        return _LogoutHandler


_FORM = """<!doctype html>
<html><head><meta charset="utf-8"><title>protean-mav command post: login</title>
<style>body{{font-family:sans-serif;margin:4em auto;max-width:26em}}
input{{font-size:1.1em;width:100%;margin:.4em 0}}.bad{{color:#b00}}</style></head>
<body><h1>protean-mav command post</h1>
<p>Enter the access token from the file that <code>serve --access-token-file</code>
names.</p>{message}
<form method="post" action="/login">
<input type="hidden" name="next" value="{next}">
<input type="password" name="token" autocomplete="current-password" autofocus
 aria-label="access token">
<input type="submit" value="Log in"></form></body></html>
"""


def _next_path(value: str) -> str:
    """Only a path on this server: the login cannot send a browser elsewhere.

    Browsers drop tabs and newlines from a URL and read a backslash as a slash (the WHATWG
    URL parser), so "/", TAB, "/evil.example" is ``//evil.example``, another host: a path with
    any control character, space, backslash or a second leading slash is refused, and
    what is left must parse as a path with neither scheme nor host."""
    if (not value.startswith("/") or value.startswith("//")
            or any(c in value for c in "\\ ") or any(ord(c) < 0x21 or ord(c) == 0x7F
                                                       for c in value)):
        return "/"
    parts = urlsplit(value)
    if parts.scheme or parts.netloc:
        return "/"
    return value


class _LoginHandler(RequestHandler):
    def _form(self, message: str = "") -> None:
        nxt = _next_path(self.get_argument("next", "/"))
        self.set_header("Cache-Control", "no-store")
        self.write(_FORM.format(message=message, next=html.escape(nxt, quote=True)))

    def get(self) -> None:
        self._form()

    def post(self) -> None:
        auth = self.application.auth_provider  # type: ignore[attr-defined]
        if not auth.token_is(self.get_body_argument("token", "")):
            self.set_status(403)
            self._form('<p class="bad">That is not the access token.</p>')
            return
        self.set_signed_cookie(COOKIE, "operator", expires_days=COOKIE_DAYS, httponly=True,
                               samesite="Strict", secure=self.request.protocol == "https")
        self.redirect(_next_path(self.get_body_argument("next", "/")))


class _LogoutHandler(RequestHandler):
    def get(self) -> None:
        self.clear_cookie(COOKIE)
        self.redirect("/login")
