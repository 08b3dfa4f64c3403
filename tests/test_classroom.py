"""``fds serve`` for a class: the session cap's settings, the token kept in a file, the address printed, the
log lines for sessions opened, closed and refused, the count in ``/healthz``, the client's address behind a
trusted proxy, and the page's script."""

from __future__ import annotations

import gzip
import json
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from conftest import assert_usage_error, run_fds
from rawhttp import request
from support import expect, free_port, serving

from app import classroom
from app.access import AccessFlags, AccessPolicy, Request
from app.classroom import SettingError, TrustedProxies
from app.server import DEFAULT_MAX_SESSIONS, App, classroom_settings, startup_messages
from app.wsclient import RawClient
from fds_core import backend
from fds_core.scenario import load_scenario

TOKEN = "class-token-0123456789"
TAIL = f"  (planner: {backend.name()}; Ctrl-C to stop)"


# -- settings ---------------------------------------------------------------------------------------------


def test_the_cap_from_the_flag_the_variable_or_the_default() -> None:
    assert classroom_settings(None, AccessFlags(), {})[0] == DEFAULT_MAX_SESSIONS
    assert classroom_settings(None, AccessFlags(), {"FDS_MAX_SESSIONS": " 30 "})[0] == 30
    assert classroom_settings(12, AccessFlags(), {"FDS_MAX_SESSIONS": "30"})[0] == 12  # the flag wins


@pytest.mark.parametrize(
    ("flag", "env", "field"),
    [
        (None, "thirty", "FDS_MAX_SESSIONS"),
        (None, "0", "FDS_MAX_SESSIONS"),
        (None, "-3", "FDS_MAX_SESSIONS"),
        (None, "1e3", "FDS_MAX_SESSIONS"),
        (None, "9" * 5000, "FDS_MAX_SESSIONS"),
        (0, "", "--max-sessions"),
        (100_000, "", "--max-sessions"),
    ],
)
def test_bad_caps_name_their_field(flag: int | None, env: str, field: str) -> None:
    with pytest.raises(SettingError, match=field):
        classroom_settings(flag, AccessFlags(), {"FDS_MAX_SESSIONS": env})


@pytest.mark.parametrize(
    ("args", "env", "field"),
    [
        (["--max-sessions", "0"], {}, "--max-sessions"),
        (["--max-sessions", "many"], {}, "--max-sessions"),
        ([], {"FDS_MAX_SESSIONS": "abc"}, "FDS_MAX_SESSIONS"),
        ([], {"FDS_PUBLIC_URL": "192.168.1.20:8080"}, "FDS_PUBLIC_URL"),
        ([], {"FDS_TRUSTED_PROXIES": "10.0.0.0/33"}, "FDS_TRUSTED_PROXIES"),
        ([], {"FDS_TOKEN_FILE": "/proc/version"}, "FDS_TOKEN_FILE"),
    ],
)
def test_serve_refuses_bad_class_settings_in_one_line(
    args: list[str], env: dict[str, str], field: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert_usage_error(run_fds("serve", "--port", str(free_port()), *args, timeout=60), field)


def test_serve_help_states_the_cap_and_its_default() -> None:
    out = run_fds("serve", "--help", timeout=60).stdout
    assert "--max-sessions" in out and "FDS_MAX_SESSIONS" in out
    assert f"default {DEFAULT_MAX_SESSIONS}" in " ".join(out.split())


def test_the_token_file_is_created_once_then_read(tmp_path: Path) -> None:
    path = tmp_path / "token"
    first = classroom.stable_token(str(path))
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert classroom.stable_token(str(path)) == first == path.read_text().strip()
    path.write_text("short\n")
    with pytest.raises(SettingError, match="FDS_TOKEN_FILE"):
        classroom.stable_token(str(path))
    with pytest.raises(SettingError, match="FDS_TOKEN_FILE"):
        classroom.stable_token(str(tmp_path / "no-such-folder" / "token"))


def test_which_token_serves(tmp_path: Path) -> None:
    """The token file is made once when a token is wanted; the flags, FDS_TOKEN and FDS_NO_TOKEN win over it."""
    path = str(tmp_path / "token")

    def token(tok: str | None = None, no_token: bool = False, **env: str) -> str | None:
        access_env = classroom.access_environment(tok, None, no_token, {"FDS_TOKEN_FILE": path, **env})
        return AccessPolicy.from_settings("0.0.0.0", 8080, AccessFlags(tok, no_token), access_env).token

    kept = token()
    assert kept is not None and kept == Path(path).read_text().strip()
    assert token() == kept  # a restart: the same
    assert token(TOKEN) == TOKEN  # the flag wins
    assert token(FDS_TOKEN=TOKEN) == TOKEN
    assert token(FDS_NO_TOKEN="1") is None
    assert token(no_token=True) is None


def test_the_address_students_open_is_printed_once() -> None:
    notes, lines = startup_messages("paper-static", "127.0.0.1", 8080, None)
    assert notes == [] and lines == [f"FDS Planner: paper-static at http://localhost:8080{TAIL}"]
    # on every interface: this machine's LAN address
    notes, lines = startup_messages("p", "0.0.0.0", 8080, TOKEN, lan="192.168.1.20")
    assert lines == [f"FDS Planner: p at http://192.168.1.20:8080/?token={TOKEN}{TAIL}"]
    assert "all interfaces" in notes[0] and "localhost:8080 works too" in notes[1]
    # in a container: its own port, and how to print the students' address
    notes, lines = startup_messages("p", "0.0.0.0", 8080, TOKEN, lan="10.88.0.5", container=True)
    assert lines == [f"FDS Planner: p at http://localhost:8080/?token={TOKEN}{TAIL}"]
    assert "FDS_PUBLIC_URL" in notes[-1] and "container" in notes[-1]
    # FDS_PUBLIC_URL: that address, with the token
    public = classroom.public_url({"FDS_PUBLIC_URL": "https://fds.example.com/class/"})
    notes, lines = startup_messages("p", "0.0.0.0", 8080, TOKEN, public=public, container=True)
    assert lines == [f"FDS Planner: p at https://fds.example.com/class/?token={TOKEN}{TAIL}"]
    assert not any("FDS_PUBLIC_URL" in n for n in notes)


def test_the_client_behind_a_trusted_proxy() -> None:
    none = TrustedProxies("")
    assert none.client("10.89.0.3", ["203.0.113.9"]) == "10.89.0.3"  # no proxy trusted: the peer
    proxies = TrustedProxies("10.89.0.0/16, 127.0.0.1")
    assert proxies.client("10.89.0.3", ["203.0.113.9"]) == "203.0.113.9"
    assert proxies.client("10.89.0.3", ["1.2.3.4, 203.0.113.9"]) == "203.0.113.9"  # the proxy's own hop
    assert proxies.client("10.89.0.3", ["203.0.113.9, 127.0.0.1"]) == "203.0.113.9"
    assert proxies.client("192.0.2.50", ["203.0.113.9"]) == "192.0.2.50"  # not a proxy: its say is ignored
    assert proxies.client("10.89.0.3", ["not-an-address"]) == "10.89.0.3"
    assert proxies.client("10.89.0.3", []) == "10.89.0.3"
    by_name = TrustedProxies("localhost")  # a proxy container by its service name, looked up when asked
    assert by_name.client("127.0.0.1", ["203.0.113.9"]) == "203.0.113.9"
    assert by_name.client("10.89.0.3", ["203.0.113.9"]) == "10.89.0.3"
    with pytest.raises(SettingError, match="FDS_TRUSTED_PROXIES"):
        TrustedProxies("10.0.0.0/8, not a name!")
    req = Request("/", {"x-forwarded-for": ("203.0.113.9",)}, peer="10.89.0.3:5151")
    assert classroom.forwarded_peer(req, proxies).peer == "203.0.113.9"


# -- a running server ---------------------------------------------------------------------------------------


@contextmanager
def _served(port: int, **options: Any) -> Iterator[App]:
    """paper-static on ``port`` (which the access policy given names)."""
    app = App(load_scenario("paper-static"), "127.0.0.1", port, **options)
    try:
        yield app
    finally:
        app.stop()


def _wait_lines(logs: list[str], needle: str, n: int = 1) -> list[str]:
    expect(lambda: sum(needle in line for line in logs) >= n, 30, f"{n} log line(s) with {needle!r}")
    return [line for line in logs if needle in line]


def _health(port: int) -> dict[str, int]:
    a = request(port, [("Host", f"127.0.0.1:{port}")], path="/healthz")
    assert a.status == 200, a.body[:200]
    return json.loads(a.body)


def test_sessions_opened_closed_and_refused_are_logged_and_counted() -> None:
    logs: list[str] = []
    with serving("paper-static", max_sessions=2, log=logs.append) as app:
        app.log.quiet = 0.0
        assert _health(app.port) == {"status": "ok", "sessions": 0, "starting": 0, "max_sessions": 2}
        a, b = RawClient(app.port).connect(), RawClient(app.port).connect()
        opened = _wait_lines(logs, "opened for 127.0.0.1", 2)
        assert "(2 of 2 live)" in opened[-1]
        assert _health(app.port)["sessions"] == 2
        c = RawClient(app.port).connect()
        (refused,) = _wait_lines(logs, "refused a session for 127.0.0.1")
        assert "server full (2 sessions)" in refused and "in line" in refused
        a.close()
        (closed,) = _wait_lines(logs, "closed for 127.0.0.1")
        assert "(1 of 2 live)" in closed
        # the tab in line joins the freed slot: opened, and counted
        _wait_lines(logs, "opened for 127.0.0.1", 3)
        expect(lambda: _health(app.port)["sessions"] == 2, what="the health count back at 2")
        for client in (b, c):
            client.close()
        _wait_lines(logs, "closed for 127.0.0.1", 3)
        expect(lambda: _health(app.port)["sessions"] == 0, what="the health count down to 0")


def test_health_answers_without_the_token_but_not_for_other_names() -> None:
    port = free_port()
    policy = AccessPolicy.build("127.0.0.1", port, token=TOKEN)
    with _served(port, access=policy):
        assert _health(port)["sessions"] == 0
        a = request(port, [("Host", "evil.example")], path="/healthz")
        assert a.status == 403


def test_behind_a_trusted_proxy_the_log_names_the_client() -> None:
    logs: list[str] = []
    port = free_port()
    policy = AccessPolicy.build("127.0.0.1", port, allow_origins=[])
    with _served(port, access=policy, log=logs.append, proxies=TrustedProxies("127.0.0.1")) as app:
        app.log.quiet = 0.0
        a = request(port, [("Host", "evil.example"), ("X-Forwarded-For", "203.0.113.9")])
        assert a.status == 403
        _wait_lines(logs, "from 203.0.113.9: Host")


def test_the_page_carries_the_script_before_viser_s_own() -> None:
    with serving("paper-static") as app:
        for enc in ("gzip", "identity"):
            a = request(app.port, [("Host", f"127.0.0.1:{app.port}"), ("Accept-Encoding", enc)], read_for=2)
            assert a.status == 200
            body = gzip.decompress(a.body) if enc == "gzip" else a.body
            head = body[: body.index(b"</head>")]
            assert head.index(b"fds-connection") < head.index(b"<script", head.index(b"</script>"))
            assert b"fds-box-note" in head[: head.index(b"</script>")], "static/controls.js in the same script"
            assert a.header("content-length") == str(len(a.body))


def test_kept_scenarios_belong_to_their_lesson() -> None:
    paper, narrow = load_scenario("paper-static"), load_scenario("narrow-passage")
    lesson = classroom.lesson_key(paper)
    text = classroom.stored_form(lesson, narrow, narrow, "preset")
    assert text is not None
    assert classroom.parse_stored(text, lesson) == (narrow, narrow, "preset")
    assert classroom.parse_stored(text, classroom.lesson_key(narrow)) is None  # another lesson
    assert classroom.parse_stored(text.replace('"preset"', '"javascript:"'), lesson) is None
    assert classroom.parse_stored(json.dumps({"lesson": lesson, "source": "preset"}), lesson) is None
    assert classroom.parse_stored("not json", lesson) is None
