"""``fds serve`` with a timeline of its first tab, for ``scripts/first_tab.py --trace``.

    python scripts/first_tab_trace.py TRACE.jsonl serve --host 127.0.0.1 --port 8123

Runs the ordinary ``fds serve`` after wrapping, in this process only, the places a first tab passes through;
each writes one JSON line to ``TRACE.jsonl`` with the wall clock (``time.time()``, comparable with the page's
``performance.timeOrigin + performance.now()``): every HTTP answer (path, bytes, the server's ms), every
window of websocket messages sent (the messages' types, each one's size on the wire), the session's build,
its first snapshots, and the kernel's load and compile.  The timestamps cost microseconds; measuring each
message's size serialises it once more (milliseconds for the landscape's mesh).
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
import types
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

_out: Any = None
_lock = threading.Lock()


def log(event: str, **fields: Any) -> None:
    line = json.dumps({"t": time.time(), "event": event, "thread": threading.current_thread().name, **fields})
    with _lock:
        _out.write(line + "\n")
        _out.flush()


def _timed(owner: Any, name: str, event: str, detail: Callable[..., dict[str, Any]] | None = None) -> None:
    """Wrap ``owner.name`` so that each call logs its start and its end."""
    inner = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        extra = detail(*args, **kwargs) if detail is not None else {}
        log(event + ":start", **extra)
        c0 = time.thread_time()
        try:
            return inner(*args, **kwargs)
        finally:
            log(event + ":end", cpu_ms=(time.thread_time() - c0) * 1000.0, **extra)

    setattr(owner, name, wrapper)


def _app_module(name: str) -> Any:
    """The app's module ``name`` as ``fds serve`` imports it: through the installed package's entry point
    (``fds_planner.app``) when there is one, else this checkout's ``app``."""
    import importlib

    try:
        return importlib.import_module(f"fds_planner.app.{name}")
    except ImportError:
        return importlib.import_module(f"app.{name}")


def _http() -> None:
    viser_adapter = _app_module("viser_adapter")

    chain = viser_adapter._chain

    def timed_chain(*args: Any, **kwargs: Any) -> Any:
        inner = chain(*args, **kwargs)

        def process_request(connection: Any, request: Any) -> Any:
            t0 = time.time()
            response = inner(connection, request)
            if response is None:
                log("ws:handshake", path=request.path)
            else:
                enc = response.headers.get("Content-Encoding", "identity")
                n = len(response.body or b"")
                log("http", path=request.path, bytes=n, encoding=enc, ms=(time.time() - t0) * 1000.0)
            return response

        return process_request

    viser_adapter._chain = timed_chain


def _websocket() -> None:
    import msgspec
    from viser.infra import _infra

    producer = _infra._message_producer

    def size(message: Any) -> int:
        buffers: list[memoryview] = []
        body = msgspec.msgpack.encode(message.as_serializable_dict(buffers))
        return len(body) + sum(b.nbytes for b in buffers)

    class Buffer:
        def __init__(self, inner: Any, client_id: int, kind: str) -> None:
            self._inner, self._client, self._kind = inner, client_id, kind

        @property
        def done(self) -> bool:
            return bool(self._inner.done)

        def window_generator(self, *args: Any, **kwargs: Any) -> AsyncIterator[Any]:
            gen = self._inner.window_generator(*args, **kwargs)

            async def windows() -> AsyncIterator[Any]:
                try:
                    async for out in gen:
                        msgs = [{"type": type(m).__name__, "bytes": size(m)} for m in out]
                        log("ws:window", client=self._client, buffer=self._kind, messages=msgs)
                        yield out
                finally:
                    await gen.aclose()

            return windows()

    async def traced(websocket: Any, buffer: Any, client_id: int, backlog_done_message: Any = None) -> None:
        kind = "broadcast" if backlog_done_message is not None else "client"
        log("ws:producer", client=client_id, buffer=kind)
        await producer(websocket, Buffer(buffer, client_id, kind), client_id, backlog_done_message)

    _infra._message_producer = traced


def _app() -> None:
    from fds_core import engines

    replanner, server, session = (_app_module(n) for n in ("replanner", "server", "session"))

    _timed(session.Session, "__init__", "session")
    _timed(session.Session, "_build", "session.build")
    _timed(server.App, "__init__", "app")
    _timed(engines, "_load_anyway", "kernel.load")
    _timed(engines, "compile_in_child", "kernel.child")

    def snap_detail(self: Any, snap: Any) -> dict[str, Any]:
        return {"done": snap.done, "engine": snap.field.engine, "iteration": snap.iteration, "run": snap.run}

    _timed(session.Session, "_on_snapshot", "snapshot", snap_detail)
    _timed(replanner.Replanner, "_run_plan", "plan", lambda self, sc, run, warm: {"run": run})


def _experiment(what: str) -> None:
    """``FDS_FIRST_TAB_EXPERIMENT`` (comma-separated): a change to time its share.

    ``before``: the first tab as served before it was timed step by step (``bgload,nonice,shadow,shownfirst``);
    ``shadow``: viser's default lights casting shadows (as served before); ``shownfirst``: a new tab's gizmos and
    folders under Run shown from the start (as served before: app.firstpaint); ``nogizmos``: no gizmos at all;
    ``hiddengizmos``: gizmos made hidden and never shown; ``latefolders``: the folders under Run made hidden and
    never shown; ``fewpanels``: no Obstacles, Dynamic or Compare folder, and Help empty; ``atomic``: the
    session's panels in one window of messages (tried, and left: no sooner painted); ``noshadow``, ``nolights``,
    ``noenv``: viser's default lights without shadows, without lights, without the environment map;
    ``nosurface``: no landscape mesh; ``coarse``: the landscape at 40 cells a side; ``nosession``: viser's page
    alone."""
    what = what.replace("before", "bgload,nonice,shadow,shownfirst")
    server = _app_module("server")
    init = server.App.__init__

    def patched(self: Any, *args: Any, **kwargs: Any) -> None:
        init(self, *args, **kwargs)
        scene = self.server.scene
        for w in what.split(","):
            if w == "shadow":  # viser's default lights, casting shadows (as served before)
                scene.configure_default_lights(True, cast_shadow=True)
            elif w == "noshadow":
                scene.configure_default_lights(True, cast_shadow=False)
            elif w == "nolights":
                scene.configure_default_lights(False, cast_shadow=False)
            elif w == "noenv":
                scene.configure_environment_map(None)

    if "atomic" in what.split(","):  # tried: the session's panels sent in one window of messages (client.atomic)
        session = _app_module("session")
        build = session.Session._build

        def atomic_build(self: Any, client: Any, scenario: Any) -> None:
            with client.atomic():
                build(self, client, scenario)

        session.Session._build = atomic_build
    if "nosurface" in what.split(","):  # no landscape mesh at all: the most a lighter first landscape can win
        scene = _app_module("scene")
        scene.SceneView._update_surface = lambda self, field, force: None
    if "coarse" in what.split(","):  # the landscape at 40 cells a side (a sixteenth of the vertices)
        landscape = _app_module("landscape")
        landscape.SURFACE_MAX_CELLS = 40

    class Null:  # stands in for a panel or a handle left out
        def __getattr__(self, name: str) -> Any:
            return self

        def __call__(self, *args: Any, **kwargs: Any) -> Any:
            return self

        def __getitem__(self, i: int) -> float:
            return 0.0

    if "nogizmos" in what.split(","):  # no gizmo (viser's transform controls) on the obstacles, start and goal
        obstacles = _app_module("panels.obstacles")
        obstacles.ObstaclesPanel._gizmo = lambda self, *a, **k: Null()
    if "shownfirst" in what.split(","):  # the gizmos and the folders under Run shown from the start
        firstpaint = _app_module("firstpaint")
        firstpaint.Held.start = lambda self: self._show()
    if "latefolders" in what.split(","):  # the folders under Run made hidden (never shown: what they cost)
        viser = __import__("viser")
        add_folder = viser.GuiApi.add_folder
        late = {"Obstacles", "Dynamic", "Compare", "Help"}
        viser.GuiApi.add_folder = lambda self, label, **k: add_folder(
            self, label, **{**k, "visible": label not in late}
        )
    if "hiddengizmos" in what.split(","):  # the gizmos made hidden (never shown: what hiding them costs)
        viser = __import__("viser")
        add = viser.SceneApi.add_transform_controls
        viser.SceneApi.add_transform_controls = lambda self, *a, **k: add(self, *a, **{**k, "visible": False})
    if "fewpanels" in what.split(","):  # no Obstacles, Dynamic, Compare or Help folder: what the rest costs
        session = _app_module("session")

        for name in ("ObstaclesPanel", "DynamicPanel", "ComparePanel", "help_text"):
            setattr(session, name, lambda *a, **k: Null() if a[:1] != () or k else "")
    if "nosession" in what.split(","):  # viser's page alone: no session, no scene, no GUI of ours
        server.App._connect = lambda self, client: None
    from fds_core import engines

    for w in what.split(","):
        if w == "nonice":  # the kernel's compile in the child at the server's priority, in the server's session
            nice = engines.CHILD_NICE
            code = engines.CHILD_CODE.replace(f"os.nice({nice})", "os.nice(0)")
            engines.CHILD_CODE = code.replace(f'f.write("{nice}")', 'f.write("0")')
            popen = subprocess.Popen
            engines.subprocess = types.SimpleNamespace(  # type: ignore[assignment]
                **{**vars(subprocess), "Popen": lambda *a, _p=popen, **k: _p(*a, **{**k, "start_new_session": False})}
            )
        elif w == "bgload":  # the kernel loaded from the cache beside the first tab, not before serving
            engines.load_for_serving = lambda wait=0.0: engines.load_in_background() or engines.loaded()

    server.App.__init__ = patched


def main() -> int:
    global _out
    trace, argv = sys.argv[1], sys.argv[2:]
    _out = open(trace, "a", encoding="utf-8")  # open for the process's life
    log("process")
    _http()
    _websocket()
    _app()
    import os

    if os.environ.get("FDS_FIRST_TAB_EXPERIMENT"):
        _experiment(os.environ["FDS_FIRST_TAB_EXPERIMENT"])
    from fds_core.cli import main as fds

    return fds(argv)


if __name__ == "__main__":
    raise SystemExit(main())
