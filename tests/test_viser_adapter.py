"""The adapter that holds viser's internals: fails loudly when a viser upgrade moves what it relies on.

If one of these fails after upgrading viser, do not loosen the test: read the new viser's
``viser/infra/_infra.py`` (how it serves HTTP and websockets), ``_gui_api.py`` (uploads) and ``_viser.py``,
move ``app/viser_adapter.py`` to what they do now, and raise the bound in ``pyproject.toml`` with it.
"""

from __future__ import annotations

import importlib
import re
import socket
import tomllib
from collections.abc import Iterator
from pathlib import Path

import pytest
import viser
import websockets
from rawhttp import request, websocket
from support import free_port, wait_for

from app import access, viser_adapter

ROOT = Path(__file__).resolve().parent.parent


def test_pyproject_bounds_viser_as_the_adapter_says() -> None:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (spec,) = [d for d in deps if re.match(r"viser\b", d)]
    assert spec.replace(" ", "") == "viser" + ",".join(viser_adapter.SUPPORTED)
    assert "<" in spec, "viser needs an upper bound: the adapter relies on its internals"


def test_the_installed_viser_has_everything_the_adapter_uses() -> None:
    assert viser_adapter.static_problems() == [], f"viser {viser.__version__}"


class Recorder:
    """A guard that lets everything through and keeps what it saw."""

    def __init__(self, refuse: bool = False) -> None:
        self.seen: list[access.Request] = []
        self.refuse = refuse

    def __call__(self, req: access.Request) -> access.Verdict:
        self.seen.append(req)
        return access.Verdict(403, "no\n") if self.refuse else access.Verdict(headers={"X-Guarded": "yes"})


@pytest.fixture
def started() -> Iterator[tuple[viser.ViserServer, Recorder, int]]:
    port = free_port()
    guard = Recorder()
    server = viser_adapter.start_server("127.0.0.1", port, guard, verbose=False)
    try:
        yield server, guard, port
    finally:
        server.stop()


def test_the_guard_sees_every_request_and_every_handshake(started: tuple[viser.ViserServer, Recorder, int]) -> None:
    server, guard, port = started
    assert viser_adapter.server_problems(server) == []
    page = request(port, [("Host", "localhost")])
    assert page.status == 200 and page.header("x-guarded") == "yes"  # the guard's headers on viser's answer
    ws = websocket(port, [("Host", "localhost"), ("Origin", "http://localhost")], read_for=1.0)
    assert ws.status == 101 and ws.after_body > 0
    assert [r.is_websocket for r in guard.seen] == [False, True]
    assert guard.seen[1].values("origin") == ("http://localhost",)
    assert guard.seen[0].peer.startswith("127.0.0.1:")


def test_a_refusal_comes_before_viser_sees_the_connection() -> None:
    port = free_port()
    guard = Recorder(refuse=True)
    server = viser_adapter.start_server("127.0.0.1", port, guard, verbose=False)
    connected: list[object] = []
    server.on_client_connect(connected.append)
    try:
        for a in (request(port, [("Host", "localhost")]), websocket(port, [("Host", "localhost")], read_for=1.0)):
            assert a.status == 403 and a.body == b"no\n" and a.after_body == 0
        assert connected == [] and server.get_clients() == {}
    finally:
        server.stop()


def test_a_viser_that_bypasses_the_hook_does_not_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """Stands in for an upgrade that serves some other way than through the hook: the adapter refuses to
    hand out a server that would run without its checks."""
    infra = importlib.import_module("viser.infra._infra")
    monkeypatch.setattr(infra, "websockets", websockets)  # viser's own module again: the hook is gone
    monkeypatch.setattr(viser_adapter, "_install", lambda: None)
    port = free_port()
    with pytest.raises(viser_adapter.AdapterError, match="without the request guard"):
        viser_adapter.start_server("127.0.0.1", port, Recorder(), verbose=False)
    with socket.socket() as s:  # ... and the server it started is stopped again
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))


def test_a_viser_that_drops_the_hook_from_its_source_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    infra = importlib.import_module("viser.infra._infra")

    def _background_worker(self: object, ready: object) -> None:  # serves without process_request
        pass

    monkeypatch.setattr(infra.WebsockServer, "_background_worker", _background_worker)
    problems = viser_adapter.static_problems()
    assert any("process_request" in p for p in problems), problems
    with pytest.raises(viser_adapter.AdapterError, match="process_request"):
        viser_adapter.start_server("127.0.0.1", free_port(), Recorder(), verbose=False)


def test_a_viser_outside_the_bound_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(viser, "__version__", "1.2.0")
    assert any("outside the supported" in p and "1.2.0" in p for p in viser_adapter.static_problems())


def test_servers_started_without_the_adapter_are_left_alone() -> None:
    """The hook changes nothing for a ViserServer started some other way (no guard: viser's own handling)."""
    viser_adapter._install()
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        a = request(port, [("Host", "evil.example")])
        assert a.status == 200 and a.header("x-guarded") is None
    finally:
        server.stop()


def test_a_viser_whose_message_loop_moved_is_caught(monkeypatch: pytest.MonkeyPatch) -> None:
    """The message limits replace viser's read loop and wrap its handler dispatch: either gone, and the
    server refuses to start without them."""
    infra = importlib.import_module("viser.infra._infra")

    async def _message_consumer(websocket: object, handle: object) -> None:  # another signature
        pass

    monkeypatch.setattr(infra, "_message_consumer", _message_consumer)
    assert any("_message_consumer" in p for p in viser_adapter.static_problems())
    monkeypatch.undo()
    monkeypatch.delattr(infra.WebsockMessageHandler, "_handle_incoming_message")
    assert any("_handle_incoming_message" in p for p in viser_adapter.static_problems())


def test_a_started_server_keeps_its_limits(started: tuple[viser.ViserServer, Recorder, int]) -> None:
    server, _, port = started
    from app.wsclient import RawClient

    c = RawClient(port).connect()
    try:
        assert wait_for(lambda: server.get_clients() != {}, 10)
        (cid,) = server.get_clients()
        conn = server._websock_server._live_connections[cid]
        assert conn.protocol.max_message_size == viser_adapter.MAX_MESSAGE_BYTES
        assert viser_adapter.mute(server, cid)
        assert conn.protocol.max_message_size == viser_adapter.MUTED_MESSAGE_BYTES
        viser_adapter.mute(server, cid, muted=False)
        assert conn.protocol.max_message_size == viser_adapter.MAX_MESSAGE_BYTES
    finally:
        c.close()
