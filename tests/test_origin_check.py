"""tests/container/origin_check.py, the container smoke test's Origin check, against real servers here."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest
import viser
from conftest import TESTS
from support import free_port

from app.access import AccessPolicy
from app.server import App
from fds_core.scenario import load_scenario

SCRIPT = TESTS / "container" / "origin_check.py"
TOKEN = "origin-check-token-7"


def check(*args: str, stdin: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], input=stdin, capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def tokened() -> Iterator[App]:
    port = free_port()
    app = App(
        load_scenario("paper-static"),
        "127.0.0.1",
        port,
        access=AccessPolicy.build("127.0.0.1", port, token=TOKEN),
        log=lambda line: None,
    )
    yield app
    app.stop()


def test_passes_on_the_visualiser() -> None:
    port = free_port()
    app = App(load_scenario("paper-static"), "127.0.0.1", port, log=lambda line: None)
    try:
        r = check(f"http://127.0.0.1:{port}/", "--viser-version", viser.__version__)
        assert r.returncode == 0, r.stderr
        assert "403" in r.stdout and "101" in r.stdout and "first message" in r.stdout
    finally:
        app.stop()


def test_takes_the_token_from_the_url_or_the_log(tokened: App) -> None:
    url = f"http://127.0.0.1:{tokened.port}/"
    assert check(url + f"?token={TOKEN}").returncode == 0
    log = f"(viser) banner\nFDS Planner: paper-static at http://0.0.0.0:8080/?token={TOKEN}  (Ctrl-C to stop)\n"
    r = check(url, "--log", "-", stdin=log)
    assert r.returncode == 0, r.stderr
    r = check(url)  # no token: its own page is refused, and it says so
    assert r.returncode == 1 and "own origin" in r.stderr and "no token" in r.stderr


def test_fails_on_a_server_that_serves_any_origin() -> None:
    """viser on its own (no checks): the foreign page is served, and the script says so."""
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        r = check(f"http://127.0.0.1:{port}/")
        assert r.returncode == 1 and "http://evil.example was not refused" in r.stderr
    finally:
        server.stop()


def test_reads_the_token_from_fds_serves_own_output() -> None:
    """As the container smoke test does: the server's log piped in, the token taken from its start-up line."""
    port = free_port()
    env = {**os.environ, "FDS_TOKEN": TOKEN}
    proc = subprocess.Popen(
        [sys.executable, "-m", "fds_core.cli", "serve", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
        cwd=str(TESTS),
    )
    try:
        assert proc.stdout is not None
        log = ""
        for _ in range(40):
            log += proc.stdout.readline()
            if "FDS Planner:" in log:
                break
        assert f"?token={TOKEN}" in log
        r = check(f"http://127.0.0.1:{port}/", "--log", "-", "--viser-version", viser.__version__, stdin=log)
        assert r.returncode == 0, r.stderr
        assert "with the token" in r.stdout
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
