"""Helpers the tests share: a free port, waiting for a condition, the command line's choices, and the
browser tests' Chromium (Debian's, driven by Playwright) with its tab, screenshots and settling.

Only the standard library is imported here at first, so ``scripts/soak.py`` uses it too; Playwright and
pytest are imported by the browser helpers that need them.
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np
    from playwright.sync_api import Browser, Page

    from app.server import App

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"


def free_port() -> int:
    """A loopback port nothing listens on (the OS's pick)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(cond: Callable[[], object], timeout: float = 30.0, interval: float = 0.02) -> bool:
    """Ask ``cond`` every ``interval`` seconds until it holds; whether it did within ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(interval)
    return bool(cond())


def expect(cond: Callable[[], object], timeout: float = 30.0, what: str = "condition") -> None:
    """:func:`wait_for`, failing the test (naming ``what``) when ``cond`` does not come to hold."""
    if not wait_for(cond, timeout, interval=0.05):
        raise AssertionError(f"timed out waiting for {what}")


class Served:
    """A running app, the lines it logged (those of sessions opened and closed apart) and its port."""

    def __init__(self, app: App, logs: list[str], sessions: list[str] | None = None) -> None:
        self.app, self.logs, self.port = app, logs, app.port
        self.session_lines = sessions if sessions is not None else []


def serve_logged(**policy: object) -> Iterator[Served]:
    """paper-static served on a free loopback port, under the access ``policy`` given
    (:meth:`AccessPolicy.build`'s keywords; the app's default without any), every refusal logged; for
    ``yield from`` in a fixture, which stops the app after."""
    from app.access import AccessPolicy
    from app.server import App
    from fds_core.scenario import load_scenario

    port = free_port()
    logs: list[str] = []
    sessions: list[str] = []  # the sessions opened and closed, apart: they come as tabs come and go

    def log(line: str) -> None:
        (sessions if line.startswith("fds: session ") else logs).append(line)

    access = AccessPolicy.build("127.0.0.1", port, **policy) if policy else None  # type: ignore[arg-type]
    app = App(load_scenario("paper-static"), "127.0.0.1", port, access=access, log=log)
    app.gate.quiet = 0.0  # every refusal logged: each test checks its own line
    try:
        yield Served(app, logs, sessions)
    finally:
        app.stop()


@contextmanager
def serving(preset: str, **options: Any) -> Iterator[App]:
    """The visualiser on ``preset``, on a free loopback port, in this process; stopped after."""
    from app.server import App
    from fds_core.scenario import load_scenario

    app = App(load_scenario(preset), "127.0.0.1", free_port(), **options)
    try:
        yield app
    finally:
        app.stop()


def choices(parser: argparse.ArgumentParser, command: str, dest: str) -> list[str]:
    """What the command line offers for ``fds COMMAND --DEST`` (read from the parser itself)."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    action = next(a for a in sub.choices[command]._actions if a.dest == dest)
    return list(action.choices or [])


# -- the browser tests ----------------------------------------------------------------------------------------

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
VIEWPORT = {"width": 1000, "height": 650}


def need_chromium() -> None:
    """Skip the calling test module on a machine without Chromium (in CI, fail: it must be there)."""
    if CHROMIUM is None:
        if os.environ.get("CI"):
            raise RuntimeError("Chromium is missing in CI: scripts/test.sh installs Debian's chromium")
        import pytest

        pytest.skip("no Chromium on this machine (scripts/test.sh installs Debian's chromium)", allow_module_level=True)


@contextmanager
def chromium() -> Iterator[Browser]:
    """Debian's Chromium, headless, with the tests' flags."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@contextmanager
def open_tab(browser: Browser, app: App, fixed_dpr: bool = True, **context: Any) -> Iterator[Page]:
    """A tab on ``app``'s page once its first plan shows and its session is open, with the "software
    WebGL" notice (not part of the view) closed.  ``context``: Playwright's context options.  ``fixed_dpr``
    False: viser draws as it does for a user (at devicePixelRatio, lowered when frames come slowly)."""
    ARTIFACTS.mkdir(exist_ok=True)
    ctx = browser.new_context(**context)
    try:
        page = ctx.new_page()
        # fixedDpr=1 (viser's own URL setting) holds the drawing at the page's resolution: viser's client lowers
        # it when frames come slowly (a loaded machine), which blurs the labels and text the tests look at.
        page.goto(f"http://127.0.0.1:{app.port}/" + ("?fixedDpr=1" if fixed_dpr else ""))
        page.wait_for_selector("text=collision-free", timeout=60_000)
        expect(lambda: len(app.sessions) == 1, what="a session")
        # A new tab's gizmos show just after its first plan (app.panels.obstacles): the tests drag them.
        expect(lambda: not session(app).obstacles_panel.held, what="the folders and gizmos shown")
        close = page.locator(".mantine-Notification-closeButton")
        if close.count():  # a click event, not a pointer at it: the notice may be sliding in under the panel
            from playwright.sync_api import TimeoutError as PlaywrightTimeout

            try:
                close.first.dispatch_event("click", timeout=5_000)
            except PlaywrightTimeout:
                pass  # it closed on its own meanwhile
        yield page
    finally:
        ctx.close()


def session(app: App) -> Any:
    """The app's one session (the tab's)."""
    return next(iter(app.sessions.values()))


def shot(page: Page, name: str) -> np.ndarray:
    """A screenshot saved as ``test-artifacts/NAME``, as RGB values (int16, so differences may be negative)."""
    import numpy as np
    from PIL import Image

    path = ARTIFACTS / name
    page.screenshot(path=str(path))
    return np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)


def settle(page: Page, timeout: float = 15.0) -> None:
    """Wait until two screenshots half a second apart agree (the scene has faded in and stopped moving)."""
    from io import BytesIO

    import numpy as np
    from PIL import Image

    def grab() -> np.ndarray:
        return np.asarray(Image.open(BytesIO(page.screenshot())).convert("RGB"), dtype=np.int16)

    deadline = time.monotonic() + timeout
    last = grab()
    while time.monotonic() < deadline:
        time.sleep(0.5)
        now = grab()
        if (np.abs(now - last).sum(axis=-1) > 30).mean() < 0.001:
            return
        last = now


def serpentine() -> np.ndarray:
    """An occupancy array of 11 × 11 cells: one-cell walls on rows 1, 3, 5, 7, 9 (from the top), open at
    alternate ends, so the one way through winds along one-cell corridors."""
    import numpy as np

    occ = np.zeros((11, 11), dtype=bool)
    for k, row in enumerate((1, 3, 5, 7, 9)):
        if k % 2 == 0:
            occ[row, :10] = True  # open at the right
        else:
            occ[row, 1:] = True  # open at the left
    return occ
