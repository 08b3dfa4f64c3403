"""The token and the Origin check in a real headless Chromium (Debian's), driven by Playwright.

The URL with the token opens the visualiser and leaves a cookie that opens it again; the page without the
token asks for it and opens no session; a page from another origin cannot open a websocket to the server.
"""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator
from typing import Any

import pytest
import viser
from support import Served, expect, need_chromium, serve_logged

TOKEN = "browser-test-token-42"


# The browser, its flags and the small helpers, shared with the other browser tests (skips as they do).
need_chromium()


@pytest.fixture(scope="module")
def tokened() -> Iterator[Served]:
    yield from serve_logged(token=TOKEN)


@pytest.fixture(scope="module")
def local() -> Iterator[Served]:
    yield from serve_logged(token=None)


def test_the_url_with_the_token_opens_the_visualiser_and_the_cookie_keeps_it(browser: Any, tokened: Served) -> None:
    ctx = browser.new_context()
    try:
        page = ctx.new_page()
        page.goto(f"http://127.0.0.1:{tokened.port}/?token={TOKEN}")
        page.wait_for_selector("text=collision-free", timeout=60_000)
        expect(lambda: len(tokened.app.sessions) == 1, what="a session")
        (cookie,) = [c for c in ctx.cookies() if c["name"].startswith("fds_token")]
        assert cookie["value"] == TOKEN and cookie["httpOnly"] and cookie["sameSite"] == "Strict"
        # The token is not readable from scripts (the page's own view cookie, fds_view, holds no secret).
        assert "fds_token" not in page.evaluate("document.cookie")
        # the same browser, the address without the token: the cookie opens it
        again = ctx.new_page()
        again.goto(f"http://127.0.0.1:{tokened.port}/")
        again.wait_for_selector("text=collision-free", timeout=60_000)
        expect(lambda: len(tokened.app.sessions) == 2, what="a second session")
    finally:
        ctx.close()
    expect(lambda: len(tokened.app.sessions) == 0, what="the sessions to close")


def test_the_page_without_the_token_asks_for_it_and_opens_no_session(browser: Any, tokened: Served) -> None:
    ctx = browser.new_context()
    try:
        page = ctx.new_page()
        sockets: list[str] = []
        page.on("websocket", lambda ws: sockets.append(ws.url))
        refused = len(tokened.logs)
        page.goto(f"http://127.0.0.1:{tokened.port}/")
        page.wait_for_selector("text=asks for its token", timeout=30_000)
        assert page.locator("canvas").count() == 0  # not viser's client
        # A page with no script, loaded whole, can never open viser's websocket: no session can come later.
        page.wait_for_load_state("load")
        assert page.evaluate("document.scripts.length") == 0 and sockets == []
        assert len(tokened.app.sessions) == 0 and ctx.cookies() == []
        assert len(tokened.logs) == refused  # a page load is not a refusal worth a log line
        # a wrong token: still no
        page.fill("input[name=token]", "not-the-token")
        page.click("button[type=submit]")
        page.wait_for_selector("text=not this server's", timeout=30_000)
        assert len(tokened.app.sessions) == 0 and ctx.cookies() == []
        # the token pasted into the form: the visualiser
        page.fill("input[name=token]", TOKEN)
        page.click("button[type=submit]")
        page.wait_for_selector("text=collision-free", timeout=60_000)
        expect(lambda: len(tokened.app.sessions) == 1, what="a session")
    finally:
        ctx.close()
    expect(lambda: len(tokened.app.sessions) == 0, what="the session to close")


class _ForeignPage(http.server.BaseHTTPRequestHandler):
    """A page on another origin that tries to open a websocket to the visualiser, as any site could."""

    target = ""

    def do_GET(self) -> None:
        body = f"""<!doctype html><title>elsewhere</title><script>
window.result = "pending";
const ws = new WebSocket({self.target!r}, ["viser-v{viser.__version__}"]);
ws.binaryType = "arraybuffer";
let bytes = 0;
ws.onopen = () => {{ window.result = "open"; }};
ws.onmessage = (e) => {{ bytes += e.data.byteLength || e.data.length; window.bytes = bytes; }};
ws.onclose = (e) => {{ if (window.result !== "open") window.result = "refused " + e.code; }};
</script>""".encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *args: Any) -> None:
        pass


@pytest.mark.parametrize("with_token", [False, True])
def test_a_page_from_another_origin_cannot_open_a_websocket(
    browser: Any, local: Served, tokened: Served, with_token: bool
) -> None:
    """Another site's page (here: another port on loopback, so a different origin) is refused, even one that
    knows the token: the Origin check does not depend on it."""
    target = tokened if with_token else local
    query = f"/?token={TOKEN}" if with_token else "/"
    handler = type("Foreign", (_ForeignPage,), {"target": f"ws://127.0.0.1:{target.port}{query}"})
    site = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=site.serve_forever, daemon=True).start()
    ctx = browser.new_context()
    try:
        page = ctx.new_page()
        before = target.app.gate.refused
        page.goto(f"http://localhost:{site.server_address[1]}/")
        expect(lambda: page.evaluate("window.result") != "pending", what="the websocket's fate")
        assert page.evaluate("window.result").startswith("refused"), page.evaluate("window.result")
        assert page.evaluate("window.bytes || 0") == 0  # no scene data reached the page
        assert target.app.gate.refused == before + 1
        assert f"Origin 'http://localhost:{site.server_address[1]}' is not allowed" in target.logs[-1]
        assert len(target.app.sessions) == 0
    finally:
        ctx.close()
        site.shutdown()
        site.server_close()


class _FramingPage(http.server.BaseHTTPRequestHandler):
    """A page on another origin that frames the visualiser, to have the user click in it unawares."""

    target = ""

    def do_GET(self) -> None:
        body = f'<!doctype html><title>elsewhere</title><iframe src="{self.target}" width=800 height=600></iframe>'
        data = body.encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html; charset=utf-8")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args: Any) -> None:
        pass


def test_another_site_cannot_frame_the_visualiser(browser: Any, local: Served) -> None:
    """A framed page is its own origin, so its websocket would pass the Origin check: the browser must refuse
    to show it in another site's frame at all."""
    handler = type("Framing", (_FramingPage,), {"target": f"http://127.0.0.1:{local.port}/"})
    site = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=site.serve_forever, daemon=True).start()
    ctx = browser.new_context()
    try:
        page = ctx.new_page()
        page.goto(f"http://localhost:{site.server_address[1]}/")
        expect(lambda: len(page.frames) == 2, what="the frame")
        frame = page.frames[1]
        sockets: list[str] = []
        page.on("websocket", lambda ws: sockets.append(ws.url))
        # Refused by frame-ancestors, the frame holds the browser's own error page, with none of viser's
        # script: no websocket, no session, now or later (without frame-ancestors, this very page opens one).
        expect(lambda: frame.url.startswith("chrome-error://"), what="the frame refused")
        frame.wait_for_load_state("load")
        assert frame.evaluate("document.querySelectorAll('script[src]').length") == 0 and sockets == []
        assert len(local.app.sessions) == 0
    finally:
        ctx.close()
        site.shutdown()
        site.server_close()
