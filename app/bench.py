"""The visualiser's figures for ``fds bench``: replan latency, streaming rate, memory per session.

Measured on a real viser server in this process with real websocket clients
(no browser): an edit is what a gizmo or slider event does once it reaches
the server, and a plan counts as sent when the session has pushed its last
snapshot (surface, path, readouts) to the client's queue.
"""

from __future__ import annotations

import socket
import statistics
import threading
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from fds_core.scenario import Scenario, load_scenario
from fds_core.scenes import random_scene
from fds_core.text import Progress
from fds_core.text import say as _say

from . import edits
from .server import App
from .wsclient import RawClient


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_mb() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def _wait(cond: Callable[[], bool], timeout: float = 60.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.001)
    return False


def _client(port: int) -> RawClient:
    return RawClient(port).connect()


def _converged(s: Any, target: Scenario) -> bool:
    return s.latest is not None and s.latest.done and s.latest.scenario == target


def latency(app: App, sc: Scenario, repeats: int = 7) -> dict[str, float]:
    """Obstacle-move event -> converged plan sent, median over ``repeats`` moves back and forth."""
    c = _client(app.port)
    try:
        _wait(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        s.replace(sc, reframe=True)
        _wait(lambda: s.latest is not None and s.latest.done and s.latest.scenario == sc)
        x0, y0 = sc.obstacles[0].reference_point()
        times, plans = [], []
        for k in range(repeats):
            dx = 0.05 * sc.bounds.size * (1 if k % 2 == 0 else 0)
            t0 = time.perf_counter()
            s.edit(partial(edits.move_obstacle, i=0, x=x0 + dx, y=y0))
            target = s.scenario
            _wait(partial(_converged, s, target))
            times.append((time.perf_counter() - t0) * 1000)
            assert s.latest is not None
            plans.append(s.latest.elapsed_ms)
        return {"median_ms": statistics.median(times), "planning_ms": statistics.median(plans), "repeats": repeats}
    finally:
        c.close()
        _wait(lambda: len(app.sessions) == 0)


def drag_rate(app: App, sc: Scenario, seconds: float = 3.0, events_hz: float = 60.0) -> dict[str, float]:
    """Frames of intermediate paths sent per second while an obstacle is dragged at ``events_hz``."""
    c = _client(app.port)
    try:
        _wait(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        s.replace(sc, reframe=True)
        _wait(lambda: s.latest is not None and s.latest.done)
        x0, y0 = sc.obstacles[0].reference_point()
        start_frames = s.view.frames_sent
        t0 = time.perf_counter()
        n = 0
        while time.perf_counter() - t0 < seconds:
            x = x0 + 0.1 * sc.bounds.size * ((n % 60) / 60)
            s.edit(partial(edits.move_obstacle, i=0, x=x, y=y0))
            n += 1
            time.sleep(1 / events_hz)
        elapsed = time.perf_counter() - t0
        frames = s.view.frames_sent - start_frames
        return {"frames_per_s": frames / elapsed, "events_per_s": n / elapsed}
    finally:
        c.close()
        _wait(lambda: len(app.sessions) == 0)


def memory_per_session(app: App, sessions: int = 8) -> dict[str, float]:
    before = _rss_mb()
    threads_before = threading.active_count()
    clients = [_client(app.port) for _ in range(sessions)]
    try:
        _wait(lambda: len(app.sessions) == sessions)
        _wait(lambda: all(s.latest is not None and s.latest.done for s in list(app.sessions.values())))
        after = _rss_mb()
        threads = threading.active_count() - threads_before
    finally:
        for c in clients:
            c.close()
    _wait(lambda: len(app.sessions) == 0)
    return {
        "sessions": sessions,
        "mb_per_session": (after - before) / sessions,
        "threads_per_session": threads / sessions,
    }


def run(progress: Progress = None) -> dict[str, Any]:
    app = App(load_scenario("paper-static"), "127.0.0.1", _free_port(), max_sessions=64)
    try:
        out: dict[str, Any] = {"latency": {}, "drag": {}}
        for name, sc in (
            ("paper-static", load_scenario("paper-static")),
            ("30 obstacles, 200 nodes", random_scene(30, 200)),
        ):
            _say(progress, f"bench: app: move -> converged plan sent, {name}")
            out["latency"][name] = latency(app, sc)
            _say(progress, f"bench: app: frames while dragging, {name}")
            out["drag"][name] = drag_rate(app, sc)
        _say(progress, "bench: app: memory per session")
        out["memory"] = memory_per_session(app)
        out["markdown"] = markdown(out)
        return out
    finally:
        app.stop()


def markdown(out: dict[str, Any]) -> str:
    lines = [
        "| scene | move → converged plan sent (median ms) | of which planning ms | frames / s while dragging |",
        "| --- | ---: | ---: | ---: |",
    ]
    for name, lat in out["latency"].items():
        d = out["drag"][name]
        lines.append(f"| {name} | {lat['median_ms']:.1f} | {lat['planning_ms']:.1f} | {d['frames_per_s']:.1f} |")
    m = out["memory"]
    lines += [
        "",
        f"Memory per session: {m['mb_per_session']:.1f} MB ({m['sessions']} sessions, RSS),"
        f" {m['threads_per_session']:.1f} threads per session.",
    ]
    return "\n".join(lines)
