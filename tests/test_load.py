"""The server under load and faults: many clients at once, garbage frames, a flood of changes, a failing
planning run, SIGTERM.

Every test runs a real viser server and talks to it over loopback only, with real websocket clients
(:class:`app.wsclient.RawClient`) and plain HTTP.  Every loop is bounded in count and in time; the bounds
asserted are the requirements (or generous limits on memory), never timing figures.  The figures these
tests measure are printed (``pytest -s``); ``scripts/soak.py`` measures them over minutes, for the README.
"""

from __future__ import annotations

import json
import os
import queue
import random
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from support import free_port, wait_for
from websockets.exceptions import ConnectionClosed
from wire import WireClient

from app import edits
from app.server import App
from app.session import Session
from app.wsclient import RawClient, camera_message
from fds_core.scenario import Scenario, load_scenario
from fds_core.search import plan

PRESET = "paper-static"
CLIENTS = 40


# -- helpers ------------------------------------------------------------------------------------------


def rss_mb() -> float:
    """This process's resident memory (the server runs in it)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS in /proc/self/status")


def session_threads(cids: set[int] | None = None) -> list[str]:
    """Live per-session threads: replanner-<id>, replanner-<id>-compare, dynamic-<id>, close-<id>."""
    out = []
    for t in threading.enumerate():
        kind, _, rest = t.name.partition("-")
        if kind in ("replanner", "dynamic", "close") and t.is_alive():
            cid = rest.split("-")[0]
            if cids is None or (cid.isdigit() and int(cid) in cids):
                out.append(t.name)
    return out


def http_get(port: int, timeout: float = 10.0) -> int:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=timeout) as r:
        r.read()
        return int(r.status)


class HttpProbe:
    """GET / every ``interval`` seconds in a thread (at most ``max_requests``), recording status and time."""

    def __init__(self, port: int, interval: float = 0.2, max_requests: int = 600) -> None:
        self.port, self.interval, self.max_requests = port, interval, max_requests
        self.results: list[tuple[int | str, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="http-probe", daemon=True)

    def __enter__(self) -> HttpProbe:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(15)

    def _run(self) -> None:
        while not self._stop.is_set() and len(self.results) < self.max_requests:
            t = time.monotonic()
            try:
                status: int | str = http_get(self.port)
            except Exception as e:  # recorded, and the assertions below fail on it
                status = repr(e)
            self.results.append((status, time.monotonic() - t))
            self._stop.wait(self.interval)

    def check(self) -> float:
        """Every request answered 200; returns the slowest answer's seconds."""
        assert self.results, "no HTTP request was made"
        bad = [r for r in self.results if r[0] != 200]
        assert not bad, f"HTTP failures while under load: {bad[:5]}"
        return max(s for _, s in self.results)


def encode(message: object) -> bytes:
    return msgspec.msgpack.encode(message)


def slider_message(handle: Any, value: Any) -> bytes:
    """What the browser sends when a slider moves (viser's GuiUpdateMessage)."""
    return encode({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {"value": value}})


def gizmo_message(session: Session, name: str, x: float, y: float) -> bytes:
    """What the browser sends while a gizmo is dragged (viser's TransformControlsUpdateMessage)."""
    return encode(
        {
            "type": "TransformControlsUpdateMessage",
            "name": name,
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [x, y, 0.0],
            "owner": str(session.client.client_id),
        }
    )


def settled(s: Session, scenario: Scenario | None = None) -> bool:
    snap = s.latest
    return snap is not None and snap.done and (scenario is None or snap.scenario == scenario)


def all_settled(sessions: list[Session]) -> bool:
    return all(settled(s) for s in sessions)


def no_threads(cids: set[int]) -> bool:
    return not session_threads(cids)


def new_session(app: App, known: set[int], timeout: float = 30.0) -> Session:
    """The session of the client that connected last (one not in ``known``)."""
    found: list[Session] = []

    def appeared() -> bool:
        with app._lock:
            fresh = [s for cid, s in app.sessions.items() if cid not in known]
        found[:] = fresh
        return len(fresh) == 1

    assert wait_for(appeared, timeout), "the client got no session"
    known.add(found[0].client.client_id)
    return found[0]


def assert_shows_plan(s: Session, expected: Any) -> None:
    """The path shown is ``expected``'s, and the readouts show its numbers."""
    snap = s.latest
    assert snap is not None
    np.testing.assert_allclose(snap.path, expected.path, atol=1e-12)
    assert np.all(np.isfinite(snap.path))
    md = s.run_panel.readout_md.content
    for figure in (expected.final_energy, expected.path_length, expected.min_clearance):
        assert f"{figure:.4f}" in md, (figure, md)
    assert f"| iteration | {expected.history[-1].iteration} |" in md, md


@pytest.fixture
def app() -> Iterator[App]:
    a = App(load_scenario(PRESET), "127.0.0.1", free_port(), max_sessions=CLIENTS + 8)
    yield a
    a.stop()


# -- many clients -------------------------------------------------------------------------------------


def _connect_all(port: int, n: int) -> list[RawClient]:
    """``n`` clients connecting at once (released together by a barrier)."""
    clients: list[RawClient | None] = [None] * n
    errors: list[BaseException] = []
    barrier = threading.Barrier(n)

    def one(i: int) -> None:
        try:
            barrier.wait(10)
            clients[i] = RawClient(port).connect()
        except BaseException as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert not errors, f"{len(errors)} clients failed to connect: {errors[:3]}"
    assert all(c is not None for c in clients)
    return [c for c in clients if c is not None]


def test_forty_clients_at_once_are_all_served_and_leave_nothing_behind(app: App) -> None:
    expected = plan(load_scenario(PRESET))
    # Warm up (imports, the planner's first run) with one client, so the figures are per session.
    c = RawClient(app.port).connect()
    assert wait_for(lambda: len(app.sessions) == 1 and settled(next(iter(app.sessions.values()))))
    c.close()
    assert wait_for(lambda: not app.sessions and not session_threads())
    base = rss_mb()
    figures = []
    for round_ in range(2):  # twice: what a round leaves behind must not grow with the rounds
        with HttpProbe(app.port) as probe:
            t0 = time.monotonic()
            clients = _connect_all(app.port, CLIENTS)
            try:
                assert wait_for(lambda: len(app.sessions) == CLIENTS, 60), f"{len(app.sessions)} sessions"
                sessions = list(app.sessions.values())
                assert wait_for(partial(all_settled, sessions), 90), "not every session planned"
                served = time.monotonic() - t0
                cids = {s.client.client_id for s in sessions}
                for s in sessions:  # each one served the same, right answer, and nothing else went wrong
                    np.testing.assert_allclose(s.latest.path, expected.path, atol=1e-12)  # type: ignore[union-attr]
                    assert s.error == ""
                assert all(cl.received > 0 for cl in clients)
                assert len({name for name in session_threads(cids) if not name.startswith("close-")}) == 2 * CLIENTS
                peak = rss_mb()
            finally:
                for cl in clients:
                    cl.close()
            assert wait_for(lambda: not app.sessions, 30), f"{len(app.sessions)} sessions left"
            left = session_threads(cids)
            assert wait_for(partial(no_threads, cids), 30), f"threads left: {left[:6]}"
            slowest = probe.check()
        after = rss_mb()
        figures.append((served, peak, after, slowest, len(probe.results)))
        print(
            f"\nround {round_ + 1}: {CLIENTS} clients served in {served:.1f} s; RSS {base:.0f} -> {peak:.0f} MB "
            f"({(peak - base) / CLIENTS:.1f} MB per session), {after:.0f} MB after they left; "
            f"slowest of {len(probe.results)} HTTP GETs {slowest * 1000:.0f} ms"
        )
        assert (peak - base) / CLIENTS < 50.0, "memory per session"
    # Bounded: the second round's peak and remainder stay near the first's (no leak per session).
    (_, peak1, after1, _, _), (_, peak2, after2, _, _) = figures
    assert peak2 < peak1 + 100.0 and after2 < after1 + 100.0, figures
    # And the server still serves a new client.
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1 and settled(next(iter(app.sessions.values()))))
    finally:
        c.close()


# -- garbage ------------------------------------------------------------------------------------------


def _garbage(good: Session, bad: Session) -> list[tuple[str, bytes | str]]:
    rng = random.Random(7)
    t_bad = bad.planner_panel.controls["T"]
    nodes_bad = bad.planner_panel.controls["nodes"]
    frames: list[tuple[str, bytes | str]] = [
        ("random bytes", bytes(rng.randrange(256) for _ in range(64))),
        ("random bytes, long", bytes(rng.randrange(256) for _ in range(200_000))),
        ("empty frame", b""),
        ("text frame", "hello"),
        ("msgpack list", encode([1, 2, 3])),
        ("msgpack number", encode(12)),
        ("no type", encode({"uuid": "x"})),
        ("unknown type", encode({"type": "NoSuchMessage", "x": 1})),
        ("fields missing", encode({"type": "GuiUpdateMessage"})),
        ("wrong field types", encode({"type": "GuiUpdateMessage", "uuid": 5, "updates": [1]})),
        ("unknown uuid", encode({"type": "GuiUpdateMessage", "uuid": "nope", "updates": {"value": 1.0}})),
        ("unknown property", slider_message(t_bad, 1.0).replace(b"value", b"vaLue")),
        ("T: not a number", slider_message(t_bad, "abc")),
        ("T: a dict", slider_message(t_bad, {"a": 1})),
        ("T: NaN", slider_message(t_bad, float("nan"))),
        ("T: infinite", slider_message(t_bad, float("inf"))),
        ("T: huge", slider_message(t_bad, 1e300)),
        ("T: negative", slider_message(t_bad, -1.0)),
        ("nodes: huge", slider_message(nodes_bad, 10**9)),
        ("nodes: NaN", slider_message(nodes_bad, float("nan"))),
        ("gizmo: NaN", gizmo_message(bad, "/gizmos/obstacle-0", float("nan"), 1.0)),
        ("gizmo: unknown", gizmo_message(bad, "/gizmos/nothing", 1.0, 1.0)),
        ("gizmo: short position", gizmo_message(bad, "/gizmos/goal", 1.0, 1.0).replace(b"\x93", b"\x92", 1)),
        ("another session's slider", slider_message(good.planner_panel.controls["T"], 0.9)),
        ("another session's gizmo", gizmo_message(good, "/gizmos/obstacle-0", 1.0, 1.0)),
        ("a camera message with garbage", encode({"type": "ViewerCameraMessage", "wxyz": "x"})),
    ]
    return frames


def test_a_client_sending_garbage_does_not_disturb_the_others(app: App) -> None:
    known: set[int] = set()
    good_client = RawClient(app.port).connect()
    good = new_session(app, known)
    bad_client = RawClient(app.port).connect()
    try:
        bad = new_session(app, known)
        assert wait_for(lambda: settled(good) and settled(bad))
        frames = _garbage(good, bad)
        closed_by_server = 0
        with HttpProbe(app.port, interval=0.1) as probe:
            for i, (what, frame) in enumerate(frames):
                try:
                    bad_client.send_raw(frame)  # type: ignore[arg-type]
                except ConnectionClosed:  # the server dropped the last one: a new tab carries on
                    closed_by_server += 1
                    bad_client.close()
                    bad_client = RawClient(app.port).connect()
                    bad = new_session(app, known)
                    bad_client.send_raw(frame)  # type: ignore[arg-type]
                # Meanwhile the good session keeps planning each change it is given.
                good.edit(partial(edits.move_obstacle, i=0, x=3.0 + 0.1 * i, y=6.0))
                target = good.scenario
                assert wait_for(partial(settled, good, target), 30), f"the good session stalled after {what!r}"
                assert good.error == "", (what, good.error)
        probe.check()
        # The good session: exactly its own edits, planned as a fresh plan from its warm start would be.
        assert good.scenario.obstacles[0].reference_point() == (3.0 + 0.1 * (len(frames) - 1), 6.0)
        assert good.scenario.planner.T is None, "another client's message reached this session"
        assert_shows_plan(good, plan(good.scenario, path=good.latest.initial_path))  # type: ignore[union-attr]
        print(f"\n{len(frames)} garbage frames; the server dropped the sender {closed_by_server} times")
        # The server still takes new clients, and the sessions of dropped senders are gone with their threads.
        fresh = RawClient(app.port).connect()
        try:
            s = new_session(app, known)
            assert wait_for(lambda: settled(s))
        finally:
            fresh.close()
        live = {good.client.client_id, bad.client.client_id}  # the last sender may have been dropped too
        assert wait_for(lambda: set(app.sessions) <= live), f"sessions left: {sorted(app.sessions)}"
        assert good.client.client_id in app.sessions
        assert wait_for(lambda: not session_threads(known - live)), session_threads(known - live)
    finally:
        good_client.close()
        bad_client.close()


def test_bad_values_from_a_real_client_show_an_error_and_change_nothing(app: App) -> None:
    c = RawClient(app.port).connect()
    try:
        s = new_session(app, set())
        assert wait_for(lambda: settled(s))
        before = s.scenario
        for value, field in [(float("nan"), "planner.T"), (1e300, "planner.T"), (-1.0, "planner.T")]:
            s.error = ""
            c.send_raw(slider_message(s.planner_panel.controls["T"], value))
            assert wait_for(lambda: s.error != "", 10), value
            assert field in s.error and s.scenario == before
            assert field in s.scenario_panel.error_md.content
        c.send_raw(slider_message(s.planner_panel.controls["nodes"], 10**9))
        assert wait_for(lambda: "planner.nodes" in s.error, 10)
        assert s.scenario == before
    finally:
        c.close()


# -- uploads over the wire ------------------------------------------------------------------------------


def _upload(client: RawClient, s: Session, name: str, body: bytes, parts: int, declared: int | None = None) -> str:
    """Send a file to the session's *Load scenario* button as the browser does: a start, then its parts."""
    transfer = f"t-{random.random()}"
    button = s.scenario_panel.upload._impl.uuid
    client.send_raw(
        encode(
            {
                "type": "FileTransferStartUpload",
                "source_component_uuid": button,
                "transfer_uuid": transfer,
                "filename": name,
                "mime_type": "application/json",
                "part_count": parts,
                "size_bytes": len(body) if declared is None else declared,
            }
        )
    )
    size = -(-len(body) // parts) if parts else 0
    for i in range(parts):
        chunk = body[i * size : (i + 1) * size]
        client.send_raw(
            encode(
                {
                    "type": "FileTransferPart",
                    "source_component_uuid": button,
                    "transfer_uuid": transfer,
                    "part_index": i,
                    "content": chunk,
                }
            )
        )
    return transfer


def handled(c: RawClient, s: Session, x: float) -> None:
    """Send a camera report placed at ``x`` and wait until the session has it: viser handles a connection's
    messages in order, so everything the client sent before has been handled too."""
    c.send_raw(camera_message(x))
    assert wait_for(lambda: s.client.camera.position[0] == x, 20), "the camera report never arrived"


def test_uploads_over_the_wire_are_size_capped_while_they_stream_and_validated(app: App) -> None:
    from fds_core.scenario import MAX_FILE_BYTES

    c = RawClient(app.port).connect()
    try:
        s = new_session(app, set())
        assert wait_for(lambda: settled(s))
        transfers = s.gui._current_file_upload_states
        before = s.scenario
        # A good file, in two parts, loads.
        good = load_scenario("two-obstacles").model_dump_json().encode()
        _upload(c, s, "/home/someone/two.json", good, parts=2)
        assert wait_for(lambda: s.scenario.name == "two-obstacles", 20)
        assert wait_for(lambda: settled(s, s.scenario), 30) and s.error == ""
        loaded = s.scenario
        # A file that does not validate: its own name and the field, nothing loaded.
        bad = json.dumps({"bounds": {"xmin": 0, "xmax": 1, "ymin": 0, "ymax": 1}, "start": [0, 0]}).encode()
        _upload(c, s, "/srv/secret/bad.json", bad, parts=1)
        assert wait_for(lambda: "not loaded" in s.error, 20)
        assert "goal" in s.error and "/srv" not in s.error
        assert s.scenario == loaded
        # 8 MB announced and sent in 512 kB parts: refused at the first part, never buffered whole.
        big = b" " * (8 * 1024 * 1024)
        t = _upload(c, s, "big.json", big, parts=16)
        assert wait_for(lambda: "larger than" in s.error, 20), s.error
        assert "big.json" in s.error
        handled(c, s, 6.0)  # the upload's last part has been handled too
        assert t not in transfers, "the oversized upload is still buffered"
        # A client that announces a small file and sends a big one is caught as the bytes arrive.
        t = _upload(c, s, "liar.json", b" " * (2 * MAX_FILE_BYTES), parts=8, declared=1000)
        assert wait_for(lambda: "liar.json" in s.error and "larger than" in s.error, 20), s.error
        handled(c, s, 7.0)
        assert t not in transfers, "the lying upload is still buffered"
        assert s.scenario == loaded != before
        assert s.replanner.alive
    finally:
        c.close()


# -- a flood of changes -------------------------------------------------------------------------------


def test_a_thousand_changes_in_ten_seconds_end_on_the_plan_of_the_last(app: App) -> None:
    c = RawClient(app.port).connect()
    try:
        s = new_session(app, set())
        assert wait_for(lambda: settled(s))
        initial = s.scenario
        t_slider = s.planner_panel.controls["T"]
        w_slider = s.planner_panel.controls["collision_weight"]
        n, seconds = 1000, 10.0
        messages: list[bytes] = []
        final_T = final_w = 0.0
        final_xy = (0.0, 0.0)
        for i in range(n):
            kind = i % 3
            if kind == 0:
                final_T = round(0.1 + 0.005 * (i % 61), 6)
                messages.append(slider_message(t_slider, final_T))
            elif kind == 1:
                final_w = round(0.5 + 0.1 * (i % 37), 6)
                messages.append(slider_message(w_slider, final_w))
            else:  # drag the obstacle round a circle
                a = 2 * np.pi * i / 300
                final_xy = (round(5.0 + 1.5 * float(np.cos(a)), 6), round(5.0 + 1.5 * float(np.sin(a)), 6))
                messages.append(gizmo_message(s, "/gizmos/obstacle-0", *final_xy))
        final = edits.move_obstacle(edits.set_planner(initial, T=final_T, collision_weight=final_w), 0, *final_xy)
        t0 = time.monotonic()
        for i, m in enumerate(messages):  # paced: n messages over ``seconds``
            delay = t0 + i * seconds / n - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            c.send_raw(m)
        sent = time.monotonic() - t0
        assert wait_for(lambda: settled(s, final), 60), "the session never showed the last change's plan"
        absorbed = time.monotonic() - t0
        print(f"\n{n} changes sent in {sent:.1f} s, all absorbed and planned in {absorbed:.1f} s")
        assert s.scenario == final and s.error == ""
        # The plan shown is a fresh plan of the final parameters from the path the session warm-started from...
        assert_shows_plan(s, plan(final, path=s.latest.initial_path))  # type: ignore[union-attr]
        # ... and the same parameters submitted afresh (cold) give exactly the plan from the straight line.
        run = s.latest.run  # type: ignore[union-attr]
        s.replace(final)
        assert wait_for(lambda: settled(s, final) and s.latest.run > run, 30)  # type: ignore[union-attr]
        assert_shows_plan(s, plan(final))
        assert s.replanner.alive and s.player.alive
    finally:
        c.close()


# -- a failing planning run ---------------------------------------------------------------------------


def test_an_exception_in_a_planning_run_shows_in_that_session_and_all_goes_on(app: App) -> None:
    known: set[int] = set()
    c1 = RawClient(app.port).connect()
    s1 = new_session(app, known)
    c2 = RawClient(app.port).connect()
    s2 = new_session(app, known)
    try:
        assert wait_for(lambda: settled(s1) and settled(s2))
        real = s1.replanner._planner
        faults = {"left": 1}

        def faulty(field: Any, cancel: Any, path: Any) -> Iterator[Any]:
            states = real(field, cancel, path)
            if faults["left"] <= 0:
                yield from states
                return
            faults["left"] -= 1
            yield next(states)  # one state shown, then the fault, mid-run
            raise RuntimeError("injected fault in the planner")

        s1.replanner._planner = faulty
        with HttpProbe(app.port, interval=0.1) as probe:
            s1.edit(lambda sc: edits.move_obstacle(sc, 0, 4.0, 6.0))
            assert wait_for(lambda: "injected fault" in s1.error, 30)
            assert "planning failed" in s1.error and "RuntimeError" in s1.error
            assert "injected fault" in s1.scenario_panel.error_md.content, "the error is shown in the GUI"
            assert s1.replanner.alive
            # The other session is untouched and goes on planning.
            assert s2.error == ""
            s2.edit(lambda sc: edits.move_obstacle(sc, 0, 6.0, 4.0))
            assert wait_for(lambda: settled(s2, s2.scenario), 30)
            assert_shows_plan(s2, plan(s2.scenario, path=s2.latest.initial_path))  # type: ignore[union-attr]
            # The next change in the failing session plans normally and clears the error.
            s1.edit(lambda sc: edits.move_obstacle(sc, 0, 4.5, 6.0))
            assert wait_for(lambda: settled(s1, s1.scenario), 30)
            assert s1.error == "" and s1.scenario_panel.error_md.content == ""
            assert_shows_plan(s1, plan(s1.scenario, path=s1.latest.initial_path))  # type: ignore[union-attr]
        probe.check()
        # And the server takes a new client.
        c3 = RawClient(app.port).connect()
        try:
            s3 = new_session(app, known)
            assert wait_for(lambda: settled(s3))
        finally:
            c3.close()
    finally:
        c1.close()
        c2.close()


# -- SIGTERM ------------------------------------------------------------------------------------------


def _heavy_scenario(path: Path) -> Path:
    """The costliest scenario the caps allow: 500 obstacles (a big GUI to build), 5,000 nodes."""
    rng = np.random.default_rng(1)
    centers = rng.uniform(0.5, 9.5, size=(500, 2))
    data = {
        "name": "heavy",
        "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
        "start": [0, 0],
        "goal": [10, 10],
        "obstacles": [{"type": "circle", "center": [float(x), float(y)], "radius": 0.1} for x, y in centers],
        "planner": {"nodes": 5000},
    }
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("scenario, clients", [("paper-static", 3), ("heavy", 3)])
def test_sigterm_stops_the_server_cleanly_within_two_seconds(tmp_path: Path, scenario: str, clients: int) -> None:
    """Idle sessions, and sessions still being built and planning the heaviest scenario allowed."""
    port = free_port()
    name = str(_heavy_scenario(tmp_path / "heavy.json")) if scenario == "heavy" else scenario
    proc = subprocess.Popen(
        [sys.executable, "-m", "fds_core.cli", "serve", "--port", str(port), "--scenario", name],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=str(tmp_path),
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    lines: queue.Queue[str] = queue.Queue()

    def read() -> None:
        assert proc.stdout is not None
        for x in proc.stdout:
            lines.put(x)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    conns: list[WireClient] = []
    try:
        deadline = time.monotonic() + 60
        out: list[str] = []
        while not any("FDS Planner:" in x for x in out):
            assert time.monotonic() < deadline and proc.poll() is None, "the server did not start"
            try:
                out.append(lines.get(timeout=0.5))
            except queue.Empty:
                pass
        conns = [WireClient(port) for _ in range(clients)]
        assert wait_for(lambda: all(c.all() for c in conns), 30), "no session started"
        if scenario == "paper-static":  # idle sessions: each tab's readouts show its plan converged
            for c in conns:
                c.wait_for(lambda m: m.get("type") == "GuiUpdateMessage" and "converged" in str(m["updates"]), 60)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)
            pytest.fail("the server was still running 2 s after SIGTERM")
        took = time.monotonic() - t0
        reader.join(5)
        while not lines.empty():
            out.append(lines.get())
        err = proc.stderr.read()  # type: ignore[union-attr]
        print(f"\n{scenario}, {clients} clients: exit {code} {took:.2f} s after SIGTERM")
        assert code == 0, err
        assert any("FDS Planner stopped" in x for x in out), out
        assert "Traceback" not in err, err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        for c in conns:
            c.close()
