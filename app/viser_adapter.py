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
* ``viser.infra._infra._message_consumer(websocket, handle_message, message_class)``, the loop that reads and
  decodes each client's messages, looked up as a module global for each connection: replaced by one that
  decodes nothing for a connection turned away (:func:`mute`), and that answers a frame it cannot decode
  with one log line and a closed connection instead of a traceback.
* ``WebsockMessageHandler._handle_incoming_message``, where viser runs its handlers for a message: wrapped so
  that a handler failing on a client's bad value (an unknown property, ``"abc"`` for a number) is one log
  line and a message to that client's session, not a traceback.
* ``WebsockServer._live_connections``: each client's websocket connection, whose ``protocol.max_message_size``
  is the size limit of its next message (lowered for a muted connection, raised while a render is awaited),
  and whose address (and handshake's ``X-Forwarded-For``) names the client in the log; its handshake's
  ``fds_view`` cookie gives the window's size in CSS pixels (reached from ``ClientHandle._viser_server``).
* ``concurrent.futures.thread._threads_queues``: the thread-pool workers the interpreter joins at exit.
"""

from __future__ import annotations

import asyncio
import concurrent.futures.thread
import contextlib
import dataclasses
import http
import importlib
import inspect
import threading
import weakref
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

import viser
import websockets
import websockets.asyncio.server
import websockets.exceptions
from websockets.datastructures import Headers
from websockets.frames import CloseCode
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
_pending: dict[str, Any] = {"guard": None, "calls": 0, "limits": None, "rewrite": None}


def _guarded_serve(handler: Any, *args: Any, process_request: Any = None, **kwargs: Any) -> Any:
    guard, limits = _pending["guard"], _pending["limits"]
    if guard is not None:
        _pending["calls"] += 1
        process_request = _chain(guard, process_request, _pending["rewrite"])
    if limits is not None:  # instead of viser's 50 MB for every connection
        kwargs["max_size"], kwargs["max_queue"] = limits.max_message_bytes, limits.max_queue
        _limits_by_loop[asyncio.get_running_loop()] = limits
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
    _original["consumer"] = infra._message_consumer
    infra._message_consumer = _consumer
    handler_class = infra.WebsockMessageHandler
    handler_class._handle_incoming_message = _handled(handler_class._handle_incoming_message)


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
    host: str, port: int, guard: Guard, limits: Limits | None = None, rewrite: Rewrite | None = None, **kwargs: Any
) -> viser.ViserServer:
    """A started :class:`viser.ViserServer` whose every HTTP request and websocket handshake passes ``guard``,
    whose connections keep to ``limits`` (message sizes, what a bad message does; default :class:`Limits`),
    and whose pages pass ``rewrite``, when given.

    Raises :class:`AdapterError` (the server stopped again) when the guard could not be put in front of it,
    or when any other internal this module relies on is missing.
    """
    problems = static_problems()
    if problems:
        raise AdapterError("; ".join(problems))
    with _lock:
        _install()
        _pending["guard"], _pending["calls"], _pending["limits"] = guard, 0, limits or Limits()
        _pending["rewrite"] = rewrite
        try:
            server = viser.ViserServer(host=host, port=port, **kwargs)
        finally:
            calls = _pending["calls"]
            _pending["guard"] = _pending["limits"] = _pending["rewrite"] = None
    problems = [] if calls else [f"viser {viser.__version__} started its server without the request guard"]
    problems += server_problems(server)
    if problems:
        server.stop()
        raise AdapterError("; ".join(problems))
    from viser import _messages

    server._websock_server.register_handler(_messages.GetRenderResponseMessage, _check_render)
    return server


# -- connection limits, bad messages ----------------------------------------------------------------------

#: The largest message a client sends in normal use is an upload's part: 512 KiB of file and its envelope
#: (viser's browser client cuts files in parts of that size); a camera or GUI message is under 1 kB.
MAX_MESSAGE_BYTES = 2 * 1024 * 1024
#: Messages read ahead of the handlers per connection (websockets' default is 16).
MAX_QUEUE = 4
#: What a connection turned away may send (a camera message is about 200 bytes); nothing of it is decoded.
MUTED_MESSAGE_BYTES = 16 * 1024

#: The largest side of a render the server asks a browser for (Save PNG), in pixels.
MAX_RENDER_SIDE = 4096
#: The largest render message accepted while one is awaited: a 4096 x 4096 PNG, uncompressed, and its envelope.
RENDER_MESSAGE_BYTES = MAX_RENDER_SIDE * MAX_RENDER_SIDE * 4 + 64 * 1024


def render_size(width: int, height: int) -> tuple[int, int]:
    """A browser's canvas size as a render size: at most :data:`MAX_RENDER_SIDE` a side, the shape kept (what
    the client declares is not trusted to size the server's arrays)."""
    width, height = max(0, int(width)), max(0, int(height))
    scale = min(1.0, MAX_RENDER_SIDE / max(width, height, 1))
    return max(1, int(width * scale)) if width else 0, max(1, int(height * scale)) if height else 0


def image_size(payload: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's header, or None when ``payload`` is not a PNG."""
    if len(payload) < 24 or payload[:8] != b"\x89PNG\r\n\x1a\n" or payload[12:16] != b"IHDR":
        return None
    return int.from_bytes(payload[16:20], "big"), int.from_bytes(payload[20:24], "big")


def _check_render(client_id: int, message: Any) -> None:
    """Before viser decodes a render a client sent: a PNG over :data:`MAX_RENDER_SIDE` a side (a small file can
    declare 60,000 x 60,000 pixels, gigabytes once decoded) is replaced by viser's "no frame" answer."""
    size = image_size(bytes(message.payload[:32]))
    if size is None or max(size) > MAX_RENDER_SIDE:
        message.payload = b""


KIND_BAD_FRAME = "websockets closed for a frame that is not a message"
KIND_TOO_BIG = "websockets closed for a message over the size limit"
KIND_BAD_VALUE = "client messages ignored for a bad value"


@dataclass
class Limits:
    """What a server's connections may send, and where their faults are reported.

    ``log(kind, line)``: a fault, one line (bounded by the caller); ``bad_message(client_id, line)``: a
    message a handler could not use, for that client's session to show.
    """

    max_message_bytes: int = MAX_MESSAGE_BYTES
    max_queue: int = MAX_QUEUE
    muted_message_bytes: int = MUTED_MESSAGE_BYTES
    log: Callable[[str, str], None] | None = None
    bad_message: Callable[[int, str], None] | None = None
    largest: int = 0  # the largest message decoded so far, in bytes
    dropped: int = 0  # messages from muted connections, dropped undecoded

    def report(self, kind: str, line: str) -> None:
        if self.log is not None:
            self.log(kind, line)


_original: dict[str, Any] = {}  # viser's own message loop, for servers started some other way
_limits_by_loop: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, Limits] = weakref.WeakKeyDictionary()
_muted: weakref.WeakSet[Any] = weakref.WeakSet()  # connections whose messages are read and dropped


def _peer(websocket: Any) -> str:
    peer = getattr(websocket, "remote_address", None)
    return f"{peer[0]}:{peer[1]}" if isinstance(peer, tuple) and len(peer) >= 2 else "?"


async def _consumer(websocket: Any, handle_message: Callable[[Any], None], message_class: Any) -> None:
    """viser's message loop, bounded: a muted connection's messages are dropped undecoded; a frame that does not
    decode is one log line and closes the connection (code 1003); one over the size limit, the same (1009)."""
    limits = _limits_by_loop.get(asyncio.get_running_loop())
    if limits is None:  # a server not started through this module: viser's own loop
        await _original["consumer"](websocket, handle_message, message_class)
        return
    while True:
        try:
            raw = await websocket.recv()
        except websockets.exceptions.ConnectionClosed as e:
            if e.sent is not None and e.sent.code == CloseCode.MESSAGE_TOO_BIG:
                limit = websocket.protocol.max_message_size
                limits.report(
                    KIND_TOO_BIG, f"fds: closed a websocket from {_peer(websocket)}: a message over {limit} bytes"
                )
            raise
        if websocket in _muted:
            limits.dropped += 1
            continue
        try:
            if not isinstance(raw, bytes):
                raise TypeError("a text frame")
            message = message_class.deserialize(raw)
        except Exception as e:  # what a client sent, not a fault of the server: one line, no traceback
            what = str(e) if isinstance(e, TypeError) and str(e) == "a text frame" else type(e).__name__
            limits.report(KIND_BAD_FRAME, f"fds: closed a websocket from {_peer(websocket)}: not a message ({what})")
            await websocket.close(CloseCode.UNSUPPORTED_DATA, "not a message")
            continue  # the next recv() raises ConnectionClosed, and viser tears the connection down
        limits.largest = max(limits.largest, len(raw))
        handle_message(message)


def _handled(original: Any) -> Any:
    """viser's handler dispatch, with a handler's failure on a client's message reported instead of raised."""
    if getattr(original, "_fds_handled", False):
        return original

    async def _handle_incoming_message(self: Any, client_id: Any, message: Any) -> None:
        try:
            await original(self, client_id, message)
        except Exception as e:
            limits = _limits_by_loop.get(asyncio.get_running_loop())
            if limits is None:
                raise
            detail = access._shown(str(e), 60)[1:-1] if str(e) else type(e).__name__
            limits.report(KIND_BAD_VALUE, f"fds: client {int(client_id)}: {type(message).__name__} ignored ({detail})")
            if limits.bad_message is not None:
                limits.bad_message(int(client_id), detail)

    _handle_incoming_message._fds_handled = True  # type: ignore[attr-defined]
    return _handle_incoming_message


def _connection(server: viser.ViserServer, client_id: int) -> Any | None:
    live = getattr(server._websock_server, "_live_connections", {})
    return live.get(client_id)


def mute(server: viser.ViserServer, client_id: int, muted: bool = True) -> bool:
    """Stop (or start again) decoding what ``client_id`` sends; a muted connection may send only small messages.
    False when the client is gone."""
    conn = _connection(server, client_id)
    limits = _pending_limits(server)
    if conn is None:
        return False
    if muted:
        _muted.add(conn)
        conn.protocol.max_message_size = limits.muted_message_bytes
    else:
        _muted.discard(conn)
        conn.protocol.max_message_size = limits.max_message_bytes
    return True


def _pending_limits(server: viser.ViserServer) -> Limits:
    loop = getattr(server._websock_server, "_background_event_loop", None)
    return (_limits_by_loop.get(loop) if loop is not None else None) or Limits()


@contextlib.contextmanager
def larger_messages(client: Any, max_bytes: int) -> Iterator[None]:
    """While the block runs, ``client`` (a viser ClientHandle) may send one message of up to ``max_bytes``: the
    render the server asked it for."""
    server = client._viser_server
    conn = _connection(server, client.client_id)
    if conn is not None:
        conn.protocol.max_message_size = max(max_bytes, _pending_limits(server).max_message_bytes)
    try:
        yield
    finally:
        if conn is not None and conn not in _muted:
            conn.protocol.max_message_size = _pending_limits(server).max_message_bytes


def close_client(server: viser.ViserServer, client_id: int, reason: str) -> None:
    """Close ``client_id``'s websocket (code 1013, try again later) from any thread."""
    conn = _connection(server, client_id)
    loop = getattr(server._websock_server, "_background_event_loop", None)
    if conn is not None and loop is not None:
        asyncio.run_coroutine_threadsafe(conn.close(CloseCode.TRY_AGAIN_LATER, reason[:120]), loop)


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


def on_file_start(server: viser.ViserServer, callback: Callable[[int, str], None]) -> None:
    """Call ``callback(client_id, transfer_id)`` when a client starts an upload, before viser records it."""
    from viser import _messages

    def on_start(client_id: int, message: Any) -> None:
        callback(int(client_id), str(message.transfer_uuid))

    server._websock_server.register_handler(_messages.FileTransferStartUpload, on_start)


def uploads(gui: Any) -> list[str]:
    """The transfer ids of the uploads in flight on ``gui``."""
    return list(_uploads(gui))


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


def client_cookie(client: Any, name: str) -> str | None:
    """The value of the cookie ``name`` that a client's websocket handshake carried (None without one: a
    client that is not a browser, or a page without the script that sets it)."""
    ws = getattr(getattr(client, "_viser_server", None), "_websock_server", None)
    conn = getattr(ws, "_live_connections", {}).get(getattr(client, "client_id", None))
    headers = getattr(getattr(conn, "request", None), "headers", None)
    if headers is None:
        return None
    found = None
    for header in headers.get_all("cookie"):
        for pair in header.split(";"):
            key, sep, value = pair.strip().partition("=")
            if sep and key == name:
                found = value.strip().strip('"')
    return found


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
    problems += _consumer_problems(infra, source)
    try:
        from viser import _messages

        fields = set(getattr(_messages.FileTransferPart, "__annotations__", {}))
        if not {"transfer_uuid", "content"} <= fields:
            problems.append(f"viser {v}: FileTransferPart has no transfer_uuid and content")
        if "transfer_uuid" not in getattr(_messages.FileTransferStartUpload, "__annotations__", {}):
            problems.append(f"viser {v}: FileTransferStartUpload has no transfer_uuid")
        if "payload" not in getattr(_messages.GetRenderResponseMessage, "__annotations__", {}):
            problems.append(f"viser {v}: GetRenderResponseMessage has no payload")
    except (ImportError, AttributeError):
        problems.append(f"viser {v} has no viser._messages.FileTransferPart")
    if not isinstance(getattr(concurrent.futures.thread, "_threads_queues", None), Collection):
        problems.append("this Python has no concurrent.futures.thread._threads_queues")
    return problems


def _consumer_problems(infra: Any, worker_source: str | None) -> list[str]:
    """The message loop and the handler dispatch this module replaces: still where they were?"""
    v = viser.__version__
    problems = []
    consumer = getattr(infra, "_message_consumer", None)
    if consumer is not _consumer:
        params = list(inspect.signature(consumer).parameters) if callable(consumer) else []
        if params != ["websocket", "handle_message", "message_class"] or not inspect.iscoroutinefunction(consumer):
            problems.append(f"viser {v}: viser.infra._infra._message_consumer is gone or changed (the message limits)")
    if worker_source is not None and "_message_consumer(" not in worker_source:
        problems.append(f"viser {v}: WebsockServer no longer reads messages through _message_consumer")
    dispatch = getattr(getattr(infra, "WebsockMessageHandler", None), "_handle_incoming_message", None)
    if not inspect.iscoroutinefunction(dispatch):
        problems.append(f"viser {v}: WebsockMessageHandler._handle_incoming_message is gone (bad values' handling)")
    return problems


def server_problems(server: viser.ViserServer) -> list[str]:
    """What a started server lacks of the internals this module uses on it."""
    v = viser.__version__
    problems = []
    ws = getattr(server, "_websock_server", None)
    if not callable(getattr(ws, "register_handler", None)):
        problems.append(f"viser {v}: ViserServer._websock_server.register_handler is gone")
    if not isinstance(getattr(server.gui, "_current_file_upload_states", None), dict):
        problems.append(f"viser {v}: GuiApi._current_file_upload_states is gone")
    if not isinstance(getattr(ws, "_live_connections", None), dict):
        problems.append(f"viser {v}: WebsockServer._live_connections is gone (each client's message limit and address)")
    if not isinstance(getattr(ws, "_background_event_loop", None), asyncio.AbstractEventLoop):
        problems.append(f"viser {v}: WebsockServer._background_event_loop is gone")
    return problems
