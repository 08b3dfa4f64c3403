"""Every use of viser's private internals (and of the standard library's), in one place.

viser's public API has no hook for a request's headers, for a file upload's progress, or for its callback
pool; the visualiser needs all three.  They live here, each checked when the server starts, so that a viser
upgrade that moves one makes ``fds serve`` refuse to start with a message naming it, instead of silently
serving without its Origin and Host checks.  ``tests/test_viser_adapter.py`` runs the same checks, and
``pyproject.toml`` bounds viser to the versions they were written against (:data:`SUPPORTED`).

What this module relies on, in viser 1.1:

* ``viser.infra._infra`` serves HTTP and websockets with ``websockets.asyncio.server.serve(...,
  process_request=...)``, looked up through its module global ``websockets`` at each start.  That global is
  replaced, in that module only, by a stand-in whose ``serve`` puts a guard in front of viser's own
  ``process_request``: every HTTP request and every websocket handshake passes the guard first, and a
  refusal is an HTTP answer sent before viser sees the connection (so before any scene data).
* ``ViserServer._websock_server.register_handler(message_type, callback)``: every message a client sends,
  before viser's own handlers run; used with ``viser._messages.FileTransferPart``.
* ``GuiApi._current_file_upload_states``: the uploads in flight, by transfer id.
* ``WebsockServer._live_connections``: each client's websocket connection, for the address it came from.
* ``concurrent.futures.thread._threads_queues``: the thread-pool workers the interpreter joins at exit.
"""

from __future__ import annotations

import concurrent.futures.thread
import dataclasses
import http
import importlib
import inspect
import threading
from collections.abc import Callable, Collection
from typing import Any, NamedTuple

import viser
import websockets
import websockets.asyncio.server
from websockets.datastructures import Headers
from websockets.http11 import Request as WsRequest
from websockets.http11 import Response as WsResponse

from . import access

#: The viser versions this module was written against (keep in step with pyproject.toml).
SUPPORTED = (">=1.1", "<1.2")
_LOWEST, _BEYOND = (tuple(int(x) for x in spec.lstrip("<>=").split(".")) for spec in SUPPORTED)

Guard = Callable[[access.Request], access.Verdict]
#: ``(path, status, headers, body) -> new body or None``: may rewrite a page viser serves (the start page).
Rewrite = Callable[[str, int, Any, bytes], "bytes | None"]


class AdapterError(RuntimeError):
    """The installed viser no longer offers something this module relies on."""


def _version() -> tuple[int, ...]:
    parts = []
    for p in viser.__version__.split(".")[:3]:
        digits = "".join(ch for ch in p if ch.isdigit())
        parts.append(int(digits or 0))
    return tuple(parts)


def _infra() -> Any:
    return importlib.import_module("viser.infra._infra")


# -- the request guard -----------------------------------------------------------------------------------


class _Module:
    """A stand-in for a module: the names given, and every other name looked up on the module itself."""

    def __init__(self, module: Any, **names: Any) -> None:
        self._module = module
        self.__dict__.update(names)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


_lock = threading.Lock()  # one server starts at a time: the guard it gets is in _pending meanwhile
_pending: dict[str, Any] = {"guard": None, "calls": 0, "rewrite": None}


def _guarded_serve(handler: Any, *args: Any, process_request: Any = None, **kwargs: Any) -> Any:
    guard = _pending["guard"]
    if guard is not None:
        _pending["calls"] += 1
        process_request = _chain(guard, process_request, _pending["rewrite"])
    return websockets.asyncio.server.serve(handler, *args, process_request=process_request, **kwargs)


def _install() -> None:
    """Point viser's server module at the stand-in ``websockets`` (once; idempotent)."""
    infra = _infra()
    current = getattr(infra, "websockets", None)
    if isinstance(current, _Module):
        return
    if current is not websockets:
        raise AdapterError(
            f"viser {viser.__version__}: viser.infra._infra no longer serves through the websockets package"
            " (the hook for the Origin and Host checks)"
        )
    server = _Module(websockets.asyncio.server, serve=_guarded_serve)
    infra.websockets = _Module(websockets, asyncio=_Module(websockets.asyncio, server=server))


def _chain(guard: Guard, inner: Any, rewrite: Rewrite | None = None) -> Callable[[Any, WsRequest], Any]:
    def process_request(connection: Any, request: WsRequest) -> Any:
        verdict = guard(_request(connection, request))
        if not verdict.allowed:
            return _response(verdict)
        response = inner(connection, request) if inner is not None else None
        if rewrite is not None and isinstance(response, WsResponse) and response.body:
            body = rewrite(request.path, response.status_code, response.headers, bytes(response.body))
            if body is not None:
                if "Content-Length" in response.headers:  # (a multi-dict: setting it would add a second)
                    del response.headers["Content-Length"]
                response.headers["Content-Length"] = str(len(body))
                response = dataclasses.replace(response, body=body)
        if verdict.headers and isinstance(response, WsResponse):
            for name, value in verdict.headers.items():
                response.headers[name] = value
        return response

    return process_request


def _request(connection: Any, request: WsRequest) -> access.Request:
    names = ("host", "origin", "upgrade", "cookie", "x-forwarded-for")
    headers = {n: tuple(request.headers.get_all(n)) for n in names}
    peer = getattr(connection, "remote_address", None)
    shown = f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) and len(peer) >= 2 else "?"
    return access.Request(path=request.path, headers=headers, peer=shown)


def _response(verdict: access.Verdict) -> WsResponse:
    assert verdict.status is not None
    body = verdict.body.encode("utf-8")
    headers = Headers(
        [
            ("Content-Type", verdict.content_type),
            ("Content-Length", str(len(body))),
            ("Cache-Control", "no-store"),
            ("X-Content-Type-Options", "nosniff"),
            ("Connection", "close"),
        ]
    )
    for name, value in verdict.headers.items():
        headers[name] = value
    return WsResponse(verdict.status, http.HTTPStatus(verdict.status).phrase, headers, body)


def start_server(
    host: str, port: int, guard: Guard, rewrite: Rewrite | None = None, **kwargs: Any
) -> viser.ViserServer:
    """A started :class:`viser.ViserServer` whose every HTTP request and websocket handshake passes ``guard``
    (and whose pages pass ``rewrite``, when given).

    Raises :class:`AdapterError` (the server stopped again) when the guard could not be put in front of it,
    or when any other internal this module relies on is missing.
    """
    problems = static_problems()
    if problems:
        raise AdapterError("; ".join(problems))
    with _lock:
        _install()
        _pending["guard"], _pending["calls"], _pending["rewrite"] = guard, 0, rewrite
        try:
            server = viser.ViserServer(host=host, port=port, **kwargs)
        finally:
            calls = _pending["calls"]
            _pending["guard"] = _pending["rewrite"] = None
    problems = [] if calls else [f"viser {viser.__version__} started its server without the request guard"]
    problems += server_problems(server)
    if problems:
        server.stop()
        raise AdapterError("; ".join(problems))
    return server


# -- messages from clients, uploads in flight --------------------------------------------------------------


class Upload(NamedTuple):
    filename: str
    total_bytes: int  # as announced by the client
    received_bytes: int  # so far, before the part being handled


def on_file_part(server: viser.ViserServer, callback: Callable[[int, str, int], None]) -> None:
    """Call ``callback(client_id, transfer_id, part_bytes)`` for each part of an upload, before viser stores it."""
    from viser import _messages

    def on_part(client_id: int, message: Any) -> None:
        callback(int(client_id), str(message.transfer_uuid), len(message.content))

    server._websock_server.register_handler(_messages.FileTransferPart, on_part)


def upload(gui: Any, transfer_id: str) -> Upload | None:
    """The upload ``transfer_id`` in flight on ``gui`` (a client's or the server's GuiApi), if any."""
    state = _uploads(gui).get(transfer_id)
    if state is None:
        return None
    return Upload(
        str(state.get("filename", "")), int(state.get("total_bytes", 0)), int(state.get("transferred_bytes", 0))
    )


def drop_upload(gui: Any, transfer_id: str) -> None:
    """Forget the upload ``transfer_id``: viser ignores its remaining parts."""
    _uploads(gui).pop(transfer_id, None)


def _uploads(gui: Any) -> dict[str, Any]:
    states = getattr(gui, "_current_file_upload_states", None)
    return states if isinstance(states, dict) else {}


# -- a client's connection ----------------------------------------------------------------------------------


def client_peer(server: viser.ViserServer, client_id: int) -> tuple[str | None, tuple[str, ...]]:
    """The address a client connected from, and the ``X-Forwarded-For`` values its handshake carried."""
    ws = getattr(server, "_websock_server", None)
    conn = getattr(ws, "_live_connections", {}).get(client_id)
    if conn is None:
        return None, ()
    peer = getattr(conn, "remote_address", None)
    addr = str(peer[0]) if isinstance(peer, tuple) and peer else None
    request = getattr(conn, "request", None)
    headers = getattr(request, "headers", None)
    forwarded = tuple(headers.get_all("x-forwarded-for")) if headers is not None else ()
    return addr, forwarded


# -- the interpreter's thread pools ------------------------------------------------------------------------


def pool_workers() -> Collection[threading.Thread]:
    """The live workers of every thread pool (viser's callback pool among them): the interpreter joins them at
    exit, each after its current task."""
    return getattr(concurrent.futures.thread, "_threads_queues", {})


# -- the checks ---------------------------------------------------------------------------------------------


def static_problems() -> list[str]:
    """What this module relies on and the installed viser (or Python) lacks; empty when all is there."""
    v = viser.__version__
    problems: list[str] = []
    if not _LOWEST <= _version()[:2] < _BEYOND:
        problems.append(f"viser {v} is outside the supported {','.join(SUPPORTED)}")
    try:
        infra = _infra()
    except ImportError:
        return [*problems, f"viser {v} has no viser.infra._infra (its websocket server)"]
    current = getattr(infra, "websockets", None)
    if current is not websockets and not isinstance(current, _Module):
        problems.append(f"viser {v}: viser.infra._infra does not import the websockets package")
    worker = getattr(getattr(infra, "WebsockServer", None), "_background_worker", None)
    try:
        source: str | None = inspect.getsource(worker) if worker is not None else ""
    except (OSError, TypeError):  # no source installed: start_server's own count still catches a bypass
        source = None
    if source is not None and ("websockets.asyncio.server.serve(" not in source or "process_request=" not in source):
        problems.append(
            f"viser {v}: WebsockServer._background_worker no longer calls websockets.asyncio.server.serve"
            " with process_request (the hook for the Origin and Host checks)"
        )
    try:
        from viser import _messages

        fields = set(getattr(_messages.FileTransferPart, "__annotations__", {}))
        if not {"transfer_uuid", "content"} <= fields:
            problems.append(f"viser {v}: FileTransferPart has no transfer_uuid and content")
    except (ImportError, AttributeError):
        problems.append(f"viser {v} has no viser._messages.FileTransferPart")
    if not isinstance(getattr(concurrent.futures.thread, "_threads_queues", None), Collection):
        problems.append("this Python has no concurrent.futures.thread._threads_queues")
    return problems


def server_problems(server: viser.ViserServer) -> list[str]:
    """What a started server lacks of the internals this module uses on it."""
    v = viser.__version__
    problems = []
    ws = getattr(server, "_websock_server", None)
    if not callable(getattr(ws, "register_handler", None)):
        problems.append(f"viser {v}: ViserServer._websock_server.register_handler is gone")
    if not isinstance(getattr(ws, "_live_connections", None), dict):
        problems.append(f"viser {v}: WebsockServer._live_connections is gone (the clients' addresses)")
    if not isinstance(getattr(server.gui, "_current_file_upload_states", None), dict):
        problems.append(f"viser {v}: GuiApi._current_file_upload_states is gone")
    return problems
