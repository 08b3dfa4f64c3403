"""A student's tab in a real headless Chromium (Debian's): the token leaves the address bar, the scenario comes
back after a reload and after a server restart, and a tab that lost its server says so and reconnects."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from support import expect, free_port, need_chromium

from app.access import AccessPolicy
from app.server import App
from fds_core.scenario import load_scenario

need_chromium()

TOKEN = "classroom-browser-token-7"


def _start(port: int) -> App:
    return App(
        load_scenario("paper-static"), "127.0.0.1", port, access=AccessPolicy.build("127.0.0.1", port, token=TOKEN)
    )


@pytest.fixture()
def port() -> Iterator[int]:
    yield free_port()


def _only_session(app: App) -> Any:
    expect(lambda: len(app.sessions) == 1, 60, "one session")
    return next(iter(app.sessions.values()))


def test_a_student_keeps_the_link_and_the_scenario(browser: Any, port: int) -> None:
    app = _start(port)
    ctx = browser.new_context()
    try:
        page = ctx.new_page()
        page.goto(f"http://127.0.0.1:{port}/?token={TOKEN}")
        page.wait_for_selector("text=collision-free", timeout=60_000)
        # the cookie holds the token now: the address bar does not
        expect(lambda: "token" not in page.url, 10, "the token to leave the address bar")
        assert page.url == f"http://127.0.0.1:{port}/"

        # the student loads another preset and moves one of its obstacles
        s = _only_session(app)
        s.load_preset("narrow-passage")
        s.edit(lambda sc: sc.model_copy(update={"name": "my narrow passage"}))
        kept = "() => Object.keys(localStorage).some(k => (localStorage[k] || '').includes('my narrow passage'))"
        expect(lambda: page.evaluate(kept), 20, "the scenario kept in the browser")

        # a reload: a new session, the same scenario
        page.reload()
        page.wait_for_selector("text=collision-free", timeout=60_000)
        expect(
            lambda: len(app.sessions) == 1 and _only_session(app).scenario.name == "my narrow passage",
            30,
            "the scenario restored after a reload",
        )

        # the server stops: the tab says so
        app.stop()
        banner = page.locator("#fds-connection")
        banner.wait_for(state="visible", timeout=30_000)
        assert "reconnecting" in banner.inner_text()

        # ... and it comes back on the same port with the same token: the tab reconnects, with its work
        app = _start(port)
        expect(lambda: len(app.sessions) == 1, 60, "the tab to reconnect")
        expect(
            lambda: _only_session(app).scenario.name == "my narrow passage", 30, "the scenario restored after a restart"
        )
        banner.wait_for(state="hidden", timeout=30_000)
    finally:
        ctx.close()
        app.stop()
