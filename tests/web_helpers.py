"""Debian's chromium driven by playwright for the browser tests of `preview` and `serve`.

Nothing is downloaded: the browser is /usr/bin/chromium (installed by .ci/run). Every
request that is not a file: URL or to 127.0.0.1 is aborted and recorded, so a page that
needs the network shows up as a failed request, not as a slow test.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import urllib.request
from contextlib import contextmanager
from urllib.parse import urlparse

import pytest
from upload_helpers import REPO, run_cli

CHROMIUM = "/usr/bin/chromium"
# The flags that keep chromium from calling home on a machine with no network
# (/work/.library/env/machines/python.md, "Known to work").
CHROMIUM_ARGS = ["--no-sandbox", "--headless", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]

needs_chromium = pytest.mark.skipif(shutil.which(CHROMIUM) is None,
                                    reason=f"{CHROMIUM} absent (apt-get install chromium)")


class Page:
    """A playwright page with its console errors and blocked requests recorded.

    ``loopback_names`` are host names the browser resolves to 127.0.0.1 (as a DNS
    rebinding attacker's name would), whose requests are let through."""

    def __init__(self, page, loopback_names=()):
        self.page = page
        self.loopback_names = set(loopback_names)
        self.console_errors: list[str] = []
        self.blocked: list[str] = []
        self.websocket_frames: list[str] = []
        self.websocket_urls: list[str] = []
        page.on("console", lambda m: m.type == "error" and self.console_errors.append(m.text))
        page.on("pageerror", lambda e: self.console_errors.append(str(e)))
        page.on("websocket", self._on_ws)
        page.route("**/*", self._route)

    def _on_ws(self, ws):
        self.websocket_urls.append(ws.url)
        ws.on("framereceived", lambda payload: self.websocket_frames.append(
            payload if isinstance(payload, str) else payload.decode("utf-8", "replace")))

    def _route(self, route):
        url = route.request.url
        u = urlparse(url)
        if (u.scheme in ("file", "data", "blob") or u.hostname == "127.0.0.1"
                or u.hostname in self.loopback_names):
            route.continue_()
        else:
            self.blocked.append(url)
            route.abort()


@contextmanager
def browser_page(width: int = 1200, height: int = 900, ignore_https_errors: bool = False,
                 loopback_names=()):
    from playwright.sync_api import sync_playwright

    args = list(CHROMIUM_ARGS)
    if loopback_names:  # Chromium's own resolver rule: these names are 127.0.0.1
        args.append("--host-resolver-rules=" + ", ".join(
            f"MAP {name} 127.0.0.1" for name in loopback_names))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=args)
        try:
            page = browser.new_page(viewport={"width": width, "height": height},
                                    ignore_https_errors=ignore_https_errors)
            yield Page(page, loopback_names)
        finally:
            browser.close()


def colour_pixels(png: bytes, rgb: tuple[int, int, int], tol: int = 10):
    """(count, (mean x, mean y)) of the screenshot's pixels within ``tol`` of ``rgb``."""
    import io

    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    mask = (np.abs(img - np.array(rgb)) <= tol).all(axis=2)
    n = int(mask.sum())
    if n == 0:
        return 0, None
    ys, xs = np.nonzero(mask)
    return n, (float(xs.mean()), float(ys.mean()))


def blend(hex_colour: str, alpha: float, under=(255, 255, 255)) -> tuple[int, int, int]:
    """The colour a fill of ``hex_colour`` at ``alpha`` shows over ``under``."""
    c = [int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)]
    return tuple(round(alpha * a + (1 - alpha) * b) for a, b in zip(c, under))


def secrets_of(key_path) -> list[str]:
    """The key's secret as the key file writes it, and as Python would print it: a keyed
    key's 256-bit secret (hex, both halves), or a cat-map key's state (hex floats, repr)."""
    sec = json.loads(key_path.read_text())["secret"]
    if "keyed" in sec:
        hx = sec["keyed"]
        assert len(hx) == 64
        return [hx, hx[:32], hx[32:], hx.upper()]
    out = [sec["x0"], sec["y0"]]
    for v in sec.values():
        f = float.fromhex(v)
        out += [repr(f), repr(f)[:10]]
    return out


def one_line_error(proc, *words):
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode != 0 and len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for w in words:
        assert w in lines[0], lines[0]


class Serve:
    """`protean-mav serve ... --port 0` as a subprocess; ``url`` from its first line."""

    def __init__(self, *args: str, startup_timeout_s: float = 60.0):
        import select

        self.proc = subprocess.Popen(
            [sys.executable, "-m", "protean_mav", "serve", "--port", "0", *args], cwd=REPO,
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], startup_timeout_s)
        self.banner = self.proc.stdout.readline() if ready else ""
        if not self.banner.startswith("serving "):
            err = self.close()
            raise RuntimeError(f"serve did not start: {self.banner!r} {err}")
        self.url = self.banner.split()[1]

    def get(self, path: str, headers: dict | None = None, context=None) -> str:
        req = urllib.request.Request(self.url + path.lstrip("/"), headers=headers or {})
        with urllib.request.urlopen(req, timeout=10, context=context) as r:
            return r.read().decode("utf-8")

    def close(self) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            _, err = self.proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            _, err = self.proc.communicate()
        self.returncode = self.proc.returncode
        return err

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stderr = self.close()


def planned_campus(tmp_path_factory, name: str):
    """The bundled campus patrol planned into a fresh folder (what a served key points at)."""
    d = tmp_path_factory.mktemp(name) / "alpha"
    p = run_cli("plan", str(REPO / "missions" / "campus_patrol.geojson"), "-o", str(d))
    assert p.returncode == 0, p.stderr
    return d


def serve_args(planned, *extra):
    """`serve` arguments for one key and a link that never answers (udpout to the discard
    port: no vehicle is needed); port 0 in case a start that should be refused is not.
    ``Serve`` stops the server when the test is done; --duration only ends one a killed
    test leaves behind. It was 60 s, which a browser test at load 5 could outlast: the
    server stopped under it ("connection refused" in the login test)."""
    return ("--connect", "udpout:127.0.0.1:9", "--key", str(planned), "--duration", "600",
            "--port", "0", *extra)
