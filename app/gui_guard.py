"""GUI values a browser never sends, stopped before viser reads them.

viser casts a client's GUI value to its handle's type (``float("abc")`` raises) and asserts that every
property it is sent exists; either ends in a traceback in the server's log and nothing on the page.  A
browser's own client sends neither, but anything that speaks the websocket can.  :func:`watch` puts a check
in front of viser's own handler, once per server: an update that names a property the control does not
have, or a value of another type than the control's (text for a number, a number for a checkbox, a
boolean for a number), is dropped whole; the tab's session shows one line saying what was
ignored, and the server logs one line for that client, once.
"""

from __future__ import annotations

import sys
import threading
import weakref
from collections.abc import Callable
from typing import Any

import viser
from viser import _messages

_lock = threading.Lock()
_servers: weakref.WeakSet[Any] = weakref.WeakSet()
#: By client id: the client, where its session shows a message, and whether its log line is written.
_watchers: dict[int, tuple[viser.ClientHandle, Callable[[str], None], list[bool]]] = {}


def watch(client: viser.ClientHandle, show: Callable[[str], None]) -> None:
    """Check ``client``'s GUI updates from now on; ``show`` gets the one-line message of a dropped one."""
    server = client._viser_server
    with _lock:
        _watchers[int(client.client_id)] = (client, show, [False])
        if server in _servers:
            return
        _servers.add(server)
    server._websock_server.register_handler(_messages.GuiUpdateMessage, _check)


def forget(client_id: int) -> None:
    with _lock:
        _watchers.pop(int(client_id), None)


def problem(state: Any, updates: dict[str, Any]) -> str:
    """Why viser cannot take ``updates`` for a control whose state is ``state`` ("" when it can)."""
    for prop, value in updates.items():
        if not hasattr(state, prop):
            return f"no property {prop!r}"
        if prop == "value" and not _fits(getattr(state, prop), value):
            return f"{_shown(value)} is not a {_kind(getattr(state, prop))}"
    return ""


def _fits(current: Any, new: Any) -> bool:
    if isinstance(current, bool):
        return isinstance(new, bool)
    if isinstance(current, int | float):
        return isinstance(new, int | float) and not isinstance(new, bool)
    if isinstance(current, str):
        return isinstance(new, str)
    if isinstance(current, tuple):
        return (
            isinstance(new, list | tuple)
            and len(new) == len(current)
            and all(_fits(c, n) for c, n in zip(current, new, strict=True))
        )
    return True


def _kind(current: Any) -> str:
    if isinstance(current, bool):
        return "yes / no"
    if isinstance(current, int | float):
        return "number"
    if isinstance(current, str):
        return "text"
    return f"{type(current).__name__} like {_shown(current)}"


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check(client_id: Any, message: _messages.GuiUpdateMessage) -> None:
    with _lock:
        watcher = _watchers.get(int(client_id))
    if watcher is None:
        return
    client, show, logged = watcher
    handle = client.gui._gui_input_handle_from_uuid.get(message.uuid)
    if handle is None:
        return
    updates = message.updates if isinstance(message.updates, dict) else {}
    why = problem(handle._impl, updates) if isinstance(message.updates, dict) else "not a set of properties"
    if not why:
        return
    label = getattr(handle, "label", None) or "a control"
    message.uuid = ""  # viser's own handler finds no control for it and drops it
    message.updates = {}
    show(f"ignored a value for {label}: {why}")
    if not logged[0]:
        logged[0] = True
        print(f"FDS Planner: client {client_id}: ignored a GUI update for {label}: {why}", file=sys.stderr)
