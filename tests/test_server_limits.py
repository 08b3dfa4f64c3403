"""The server within bounds whatever one client sends (issue 22's F2, F3, F4, F6, F8's GUI values and F10).

Real servers on loopback and real websocket clients (:class:`app.wsclient.RawClient`); each wait is a condition
polled with a deadline.  ``tests/test_limits.py`` holds the input side (files, numbers, degenerate scenes).
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from conftest import assert_usage_error
from rawhttp import websocket
from support import Served, free_port, serve_logged, wait_for
from wire import RenderingClient, encode
from wire import png_bytes as _png

from app import viser_adapter
from app.access import AccessError, AccessFlags, AccessPolicy, Request
from app.server import App, PortInUse, check_port_free
from app.serverlog import ServerLog
from app.session import Session
from app.wsclient import RawClient, camera_message
from fds_core.scenario import MAX_FILE_BYTES, load_scenario


def new_session(app: App, known: set[int], timeout: float = 30.0) -> Session:
    found: list[Session] = []

    def appeared() -> bool:
        with app._lock:
            found[:] = [s for cid, s in app.sessions.items() if cid not in known]
        return len(found) == 1

    assert wait_for(appeared, timeout), "the client got no session"
    known.add(found[0].client.client_id)
    return found[0]


def closed(c: RawClient) -> int | None:
    """The close code of ``c``'s connection once it is closed, else None."""
    assert c.ws is not None
    return c.ws.protocol.close_code if c.ws.protocol.state.name == "CLOSED" else None


@pytest.fixture
def served() -> Iterator[Served]:
    yield from serve_logged()


# -- uploads: one in flight, within the cap, expiring (F2) -----------------------------------------------------


def _start(c: RawClient, s: Session, transfer: str, size: int, parts: int, name: str = "big.json") -> None:
    c.send_raw(
        encode(
            {
                "type": "FileTransferStartUpload",
                "source_component_uuid": s.scenario_panel.upload._impl.uuid,
                "transfer_uuid": transfer,
                "filename": name,
                "mime_type": "application/json",
                "part_count": parts,
                "size_bytes": size,
            }
        )
    )


def _part(c: RawClient, s: Session, transfer: str, index: int, body: bytes) -> None:
    c.send_raw(
        encode(
            {
                "type": "FileTransferPart",
                "source_component_uuid": s.scenario_panel.upload._impl.uuid,
                "transfer_uuid": transfer,
                "part_index": index,
                "content": body,
            }
        )
    )


def _pending_bytes(s: Session) -> int:
    states = s.gui._current_file_upload_states
    return sum(len(p) for st in list(states.values()) for p in list(st["parts"].values()))


def test_a_client_holds_one_upload_at_a_time_within_the_cap(served: Served) -> None:
    """200 unfinished 990 kB transfers from one client (the finding: 1,000 held +950 MB) leave one in flight."""
    c = RawClient(served.port).connect()
    try:
        s = new_session(served.app, set())
        chunk = b" " * 490_000
        for i in range(200):
            _start(c, s, f"t{i}", 990_000, parts=3)
            _part(c, s, f"t{i}", 0, chunk)
            _part(c, s, f"t{i}", 1, chunk)
        states = s.gui._current_file_upload_states
        assert wait_for(lambda: list(states) == ["t199"] and _pending_bytes(s) == 2 * len(chunk), 30), list(states)[:5]
        assert _pending_bytes(s) <= MAX_FILE_BYTES
        # The last one completes and loads as any upload: the limits drop only what is over them.
        good = load_scenario("two-obstacles").model_dump_json().encode()
        _start(c, s, "good", len(good), parts=1, name="two.json")
        _part(c, s, "good", 0, good)
        assert wait_for(lambda: s.scenario.name == "two-obstacles", 20), s.error
        assert not states
    finally:
        c.close()


def test_a_stalled_upload_expires(served: Served) -> None:
    served.app.upload_stall = 0.5
    c = RawClient(served.port).connect()
    try:
        s = new_session(served.app, set())
        _start(c, s, "slow", 600_000, parts=2, name="slow.json")
        _part(c, s, "slow", 0, b" " * 300_000)
        states = s.gui._current_file_upload_states
        assert wait_for(lambda: "slow" in states, 10)
        assert wait_for(lambda: "slow" not in states, 10), "the stalled upload is still held"
        assert "slow.json" in s.error and "stalled" in s.error
        # An announced size over the cap, with no part ever sent, is dropped by the same sweep.
        _start(c, s, "liar", 50 * MAX_FILE_BYTES, parts=100, name="liar.json")
        assert wait_for(lambda: "liar.json" in s.error and "larger than" in s.error, 10), s.error
        assert "liar" not in states
    finally:
        c.close()


# -- message sizes; a full tab decodes nothing and joins when a slot frees (F4, F10) ------------------------------


def test_a_message_over_the_limit_closes_that_connection_only(served: Served) -> None:
    known: set[int] = set()
    good = RawClient(served.port).connect()
    new_session(served.app, known)
    bad = RawClient(served.port).connect()
    try:
        new_session(served.app, known)
        bad.send_raw(b"\x00" * (viser_adapter.MAX_MESSAGE_BYTES + 1))
        assert wait_for(lambda: closed(bad) == 1009, 10), closed(bad)
        assert wait_for(lambda: any("a message over" in line for line in served.logs), 10), served.logs[-3:]
        assert closed(good) is None and wait_for(lambda: len(served.app.sessions) == 1, 10)
        # The largest message a browser sends (an upload's 512 KiB part) fits.
        assert viser_adapter.MAX_MESSAGE_BYTES > 512 * 1024 + 4096
    finally:
        good.close()
        bad.close()


def test_a_full_server_decodes_nothing_from_the_tab_it_turns_away_and_lets_it_in_later() -> None:
    logs: list[str] = []
    app = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=1, log=logs.append)
    app.gate.quiet = 0.0
    first = RawClient(app.port).connect()
    second = RawClient(app.port).connect()
    third = None
    try:
        known: set[int] = set()
        s1 = new_session(app, known)
        assert wait_for(lambda: len(app.waiting) == 1, 20)
        waiting_id = next(iter(app.waiting))
        # Garbage from the waiting tab is not decoded (no "not a message", the connection stays), and a large
        # message is over its small limit.
        second.send_raw(b"\xc1 not msgpack")
        assert wait_for(lambda: any("server full" in line for line in logs), 10)
        assert wait_for(lambda: app.limits.dropped == 1, 10)
        assert closed(second) is None and not any("not a message" in line for line in logs)
        # A slot frees: the tab that waited longest joins, without a reload.
        first.close()
        assert wait_for(lambda: waiting_id in app.sessions, 30), (list(app.sessions), list(app.waiting))
        s2 = app.sessions[waiting_id]
        assert wait_for(lambda: s2.latest is not None and s2.latest.done, 60)
        assert s1.client.client_id not in app.sessions
        # Once in, its messages are decoded again: garbage now closes it, with one line.
        third = RawClient(app.port).connect()
        assert wait_for(lambda: len(app.waiting) == 1, 20)
        third_id = next(iter(app.waiting))
        third.send_raw(b"\x00" * (viser_adapter.MUTED_MESSAGE_BYTES + 1))
        assert wait_for(lambda: closed(third) == 1009, 10)
        assert wait_for(lambda: third_id not in app.waiting, 10)
        second.send_raw(b"\xc1 not msgpack")
        assert wait_for(lambda: closed(second) == 1003, 10)
        assert any("not a message" in line for line in logs)
    finally:
        for c in (first, second, third):
            if c is not None:
                c.close()
        app.stop()


# -- Save PNG: the size asked of the browser is clamped, a render bomb is refused (F3) ------------------------


def _bomb_header(width: int, height: int) -> bytes:
    """A PNG's signature and header declaring ``width`` x ``height`` (no pixel data: never decoded here)."""
    import struct
    import zlib

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + chunk + struct.pack(">I", zlib.crc32(chunk))


def test_save_png_asks_at_most_4096_a_side_whatever_the_canvas_declares(served: Served) -> None:
    r = RenderingClient(served.port, reply=lambda w, h: _png(64, 32))
    r.client.connect(send_camera=False)
    try:
        r.client.send_raw(camera_message(width=20_000, height=10_000))
        s = new_session(served.app, set())
        assert wait_for(lambda: s.client.camera.image_width == 20_000, 10)
        downloads: list[int] = []
        original = s.client.send_file_download

        def record(name: str, content: bytes, **kw: Any) -> None:
            downloads.append(len(content))
            original(name, content, **kw)

        s.client.send_file_download = record  # type: ignore[method-assign,assignment]
        t = threading.Thread(target=s._save_png, daemon=True)
        t.start()
        t.join(60)
        # (8, 8): the request the page answers once it has drawn its first plan (app.firstpaint).
        assert [a for a in r.asked if a != (8, 8)] == [(4096, 2048)], r.asked
        assert downloads and s.error == "", s.error
    finally:
        r.client.close()


def test_a_render_declaring_a_huge_image_is_not_decoded(served: Served) -> None:
    r = RenderingClient(served.port, reply=lambda w, h: _bomb_header(60_000, 60_000))
    r.client.connect()
    try:
        s = new_session(served.app, set())
        t = threading.Thread(target=s._save_png, daemon=True)
        t.start()
        t.join(60)
        assert r.asked and "could not be rendered" in s.error, s.error
    finally:
        r.client.close()


def test_render_sizes() -> None:
    assert viser_adapter.render_size(1280, 720) == (1280, 720)
    assert viser_adapter.render_size(20_000, 20_000) == (4096, 4096)
    assert viser_adapter.render_size(8192, 100) == (4096, 50)
    assert viser_adapter.render_size(0, 720) == (0, 720)
    assert viser_adapter.image_size(_png(7, 5)) == (7, 5)
    assert viser_adapter.image_size(b"GIF89a" + b"\0" * 30) is None


# -- the log: counted by kind, rate-limited, one line per fault (F6) ---------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def test_the_log_writes_one_line_per_kind_and_interval_and_counts_the_rest() -> None:
    lines: list[str] = []
    clock = Clock()
    log = ServerLog(lines.append, quiet=10.0, per_minute=60, clock=clock)
    for i in range(40_000):
        log.note("host", f"fds: refused a request: Host 'h{i}.example'")
    assert lines == ["fds: refused a request: Host 'h0.example'"]
    clock.t += 10.0
    assert log.flush() == 1 and "39999 more host" in lines[-1]
    log.note("host", "fds: refused a request: Host 'again.example'")
    assert len(lines) == 2  # within 10 s of the summary
    # Many kinds at once: at most per_minute lines in any minute, whatever the kinds.
    for k in range(200):
        clock.t += 0.01
        log.note(f"kind {k}", f"line {k}\nwith a newline \x1b[31m")
    written = lines[2:]
    assert len(written) <= 60 and all("\n" not in line and "\x1b" not in line for line in written)
    assert log.counts["host"] == 40_001 and sum(log.counts.values()) == 40_201


def test_a_flood_of_refusals_with_new_hosts_is_a_few_lines(served: Served) -> None:
    served.app.gate.quiet = 10.0
    n = len(served.logs)
    before = served.app.gate.refused
    for i in range(300):
        assert websocket(served.port, [("Host", f"rebind-{i}.example:{served.port}")]).status == 403
    assert served.app.gate.refused == before + 300
    assert len(served.logs) - n <= 2, served.logs[n:]


def test_garbage_frames_are_one_line_each_at_most_and_never_a_traceback(
    served: Served, capfd: pytest.CaptureFixture[str]
) -> None:
    known: set[int] = set()
    for frame in (b"\xc1", encode([1, 2]), encode({"type": "NoSuchMessage"}), b""):
        c = RawClient(served.port).connect()
        new_session(served.app, known)
        c.send_raw(frame)
        assert wait_for(lambda c=c: closed(c) == 1003, 10), closed(c)
        c.close()
    err = capfd.readouterr().err
    assert "Traceback" not in err
    assert sum("not a message" in line for line in served.logs) == 4


def test_a_bad_gui_value_is_one_line_and_a_message_in_that_session(served: Served) -> None:
    c = RawClient(served.port).connect()
    try:
        s = new_session(served.app, set())
        assert wait_for(lambda: s.latest is not None and s.latest.done, 60)
        before = s.scenario
        handle = s.planner_panel.controls["T"]
        for updates in ({"value": "abc"}, {"vaLue": 1.0}):
            n = len(served.logs)
            s.error = ""
            c.send_raw(encode({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": updates}))
            # app.gui_guard stops the value before viser reads it: a message in this tab, at most one log
            # line for the client (the dispatch's own "GuiUpdateMessage ignored" line is the fallback).
            assert wait_for(lambda: "ignored a value for T" in s.error or "cannot use" in s.error, 10), s.error
            assert len(served.logs) <= n + 1
            assert not any("Traceback" in line for line in served.logs)
        assert s.scenario == before and closed(c) is None
    finally:
        c.close()


# -- the port on both address families, the cookie per port, the token file, printed names (F10) ----------------


def _ipv6_loopback() -> bool:
    try:
        with socket.socket(socket.AF_INET6) as s:
            s.bind(("::1", 0))
        return True
    except OSError:
        return False


def test_a_port_held_on_one_address_family_is_in_use_on_the_other() -> None:
    if not _ipv6_loopback():
        pytest.skip("no IPv6 loopback on this machine")
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        for host in ("::1", "localhost", "127.0.0.1"):
            with pytest.raises(PortInUse):
                check_port_free(host, port)
    with socket.socket(socket.AF_INET6) as held6:
        held6.bind(("::1", 0))
        held6.listen()
        with pytest.raises(PortInUse, match="same name"):
            check_port_free("127.0.0.1", held6.getsockname()[1])


def test_each_port_reads_only_its_own_cookie() -> None:
    policy = AccessPolicy.build("0.0.0.0", 8080, token="right-token-8080")

    def page(cookie: str) -> int | None:
        return policy.decide(Request("/", {"host": ("10.0.0.1:8080",), "cookie": (cookie,)})).status

    assert page("fds_token_8080=right-token-8080") is None
    assert page("fds_token_8081=right-token-8080") == 200  # the token page, not the app
    assert page("fds_token=right-token-8080") == 200


def test_the_token_from_a_file(tmp_path: Any) -> None:
    f = tmp_path / "token"
    f.write_text("from-a-file-123\n")
    policy = AccessPolicy.from_settings("0.0.0.0", 8080, AccessFlags(token_file=str(f)), {})
    assert policy.token == "from-a-file-123"
    env = {"FDS_TOKEN_FILE": str(f)}
    assert AccessPolicy.from_settings("0.0.0.0", 8080, environ=env).token == "from-a-file-123"
    for bad, needle in (("/dev/zero", "device"), (str(tmp_path), "folder"), (str(tmp_path / "none"), "cannot read")):
        with pytest.raises(AccessError, match=needle):
            AccessPolicy.from_settings("0.0.0.0", 8080, AccessFlags(token_file=bad), {})
    with pytest.raises(AccessError, match="together"):
        AccessPolicy.from_settings("0.0.0.0", 8080, AccessFlags("another-one", token_file=str(f)), {})


def test_control_characters_in_a_name_print_escaped_and_a_token_file_serves(tmp_path: Any) -> None:
    import json

    from conftest import run_fds
    from test_security import _startup_lines

    name = "red\x1b[31m\nline"
    f = tmp_path / "named.json"
    sc = {"name": name, "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10}, "start": [0, 0], "goal": [10, 10]}
    f.write_text(json.dumps(sc))
    proc = run_fds("plan", str(f), "--nodes", "5", "--max-iterations", "2")
    assert proc.returncode == 0, proc.stderr
    assert "\x1b" not in proc.stdout and "red\\x1b[31m\\nline" in proc.stdout
    token = tmp_path / "token"
    token.write_text("a-token-from-a-file\n")
    port = free_port()
    (line,) = _startup_lines("--port", str(port), "--scenario", str(f), "--token-file", str(token))
    assert "\x1b" not in line and "red\\x1b[31m\\nline" in line
    assert f"http://localhost:{port}/?token=a-token-from-a-file " in line
    assert_usage_error(run_fds("serve", "--port", str(free_port()), "--token-file", "/dev/zero", timeout=60), "device")


def test_the_largest_message_decoded_in_normal_use_is_recorded(served: Served) -> None:
    c = RawClient(served.port).connect()
    try:
        s = new_session(served.app, set())
        good = load_scenario("two-obstacles").model_dump_json().encode()
        _start(c, s, "g", len(good), parts=1, name="two.json")
        _part(c, s, "g", 0, good)
        assert wait_for(lambda: s.scenario.name == "two-obstacles", 20)
        assert len(good) < served.app.limits.largest < viser_adapter.MAX_MESSAGE_BYTES
        assert np.isfinite(served.app.limits.largest)
    finally:
        c.close()


def test_a_full_tab_in_a_browser_is_told_and_joins_when_a_slot_frees() -> None:
    from support import CHROMIUM, chromium

    if CHROMIUM is None:
        pytest.skip("no Chromium on this machine (scripts/test.sh installs Debian's chromium)")
    logs: list[str] = []
    app = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=1, log=logs.append)
    try:
        with chromium() as browser:
            first = browser.new_context()
            page = first.new_page()
            page.goto(f"http://127.0.0.1:{app.port}/")
            page.wait_for_selector("text=collision-free", timeout=90_000)
            second = browser.new_context()
            waiting = second.new_page()
            waiting.goto(f"http://127.0.0.1:{app.port}/")
            waiting.wait_for_selector("text=This server is full", timeout=60_000)
            assert waiting.locator("text=joins by itself").count() == 1
            first.close()  # a slot frees: the waiting tab gets the session, without a reload
            waiting.wait_for_selector("text=collision-free", timeout=90_000)
            assert waiting.locator("text=This server is full").count() == 0
            assert len(app.sessions) == 1 and not app.waiting
            second.close()
    finally:
        app.stop()
