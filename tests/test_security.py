"""Who may use a running visualiser: Host, Origin and token checks, on a real server over loopback.

Every request here is written header by header (:mod:`tests.rawhttp`) so that a test can send a foreign
``Host`` or ``Origin``; every refusal is checked to be an HTTP 403 and nothing else: the bytes the server
sends are exactly that answer's head and body, no websocket frame, so no scene data.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Iterator

import pytest
from conftest import TESTS, assert_usage_error, run_fds
from hypothesis import given
from hypothesis import strategies as st
from rawhttp import Answer, request, websocket
from support import Served, free_port
from support import serve_logged as _start

from app.access import AccessError, AccessFlags, AccessPolicy, Request, normalize_origin, split_host
from app.server import startup_messages

SERVED_FOR = 1.5  # seconds a served websocket is read: the scene arrives well within it


@pytest.fixture(scope="module")
def local() -> Iterator[Served]:
    """The default: loopback, no token."""
    yield from _start()


@pytest.fixture(scope="module")
def proxied() -> Iterator[Served]:
    """Behind a reverse proxy named fds.example.com, with a second site allowed to embed it."""
    yield from _start(allow_hosts=["fds.example.com"], allow_origins=["https://app.example.org"])


TOKEN = "a-test-token-0123456789"


@pytest.fixture(scope="module")
def tokened() -> Iterator[Served]:
    yield from _start(token=TOKEN)


def assert_served(a: Answer) -> None:
    assert a.status == 101, f"HTTP {a.status}: {a.body[:200]!r}"
    # viser's scene and GUI, as websocket frames (binary, unmasked) after the handshake
    assert a.after_body > 1000, f"only {a.after_body} bytes after the handshake"


def assert_refused(a: Answer, s: Served, *needles: str, before: int) -> None:
    assert a.status == 403, f"HTTP {a.status}"
    assert a.after_body == 0, f"{a.after_body} bytes beyond the 403's body"
    assert a.total_bytes == a.head_bytes + len(a.body) < 1500
    assert b"\x82" not in a.body[:1]
    assert s.app.gate.refused == before + 1
    line = s.logs[-1]
    assert line.startswith("fds: refused a ") and "\n" not in line
    for n in needles:
        assert n in line, f"{n!r} not in {line!r}"


# -- the pure checks -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("localhost:8080", ("localhost", 8080)),
        ("LOCALHOST", ("localhost", None)),
        ("[::1]:9000", ("::1", 9000)),
        ("127.0.0.1", ("127.0.0.1", None)),
        ("fds.example.com:443", ("fds.example.com", 443)),
        ("evil.example:0", None),
        ("evil.example:99999", None),
        ("a b", None),
        ("[::1", None),
        ("", None),
        ("host:80:80", None),
    ],
)
def test_split_host(value: str, expected: tuple[str, int | None] | None) -> None:
    assert split_host(value) == expected


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("http://LocalHost:8080", "http://localhost:8080"),
        ("https://fds.example.com:443", "https://fds.example.com"),
        ("http://[::1]:80", "http://[::1]"),
        ("null", None),
        ("file://", None),
        ("ws://localhost:8080", None),
        ("http://localhost:8080/path", None),
        ("http://user@localhost:8080", None),
    ],
)
def test_normalize_origin(value: str, expected: str | None) -> None:
    assert normalize_origin(value) == expected


def test_a_token_exactly_when_beyond_loopback() -> None:
    for host in ("127.0.0.1", "localhost", "::1", "127.0.0.2"):
        assert AccessPolicy.build(host, 8080).token is None, host
    tokens = {AccessPolicy.build(host, 8080).token for host in ("0.0.0.0", "::", "192.0.2.7", "fds.lan")}
    assert None not in tokens and len(tokens) == 4  # random, each its own
    assert all(len(t) >= 16 for t in tokens if t)
    assert AccessPolicy.build("0.0.0.0", 8080, no_token=True).token is None
    assert AccessPolicy.build("127.0.0.1", 8080, token=TOKEN).token == TOKEN  # asked for: required on loopback too


def test_hosts_on_a_wildcard_bind() -> None:
    p = AccessPolicy.build("0.0.0.0", 8080, allow_hosts=["fds.lan"])
    for name in ("localhost", "127.0.0.1", "::1", "192.0.2.7", "0.0.0.0", "fds.lan"):
        assert p.host_allowed(name), name
    for name in ("evil.example", "192.0.2.7.evil.example", "fds.lan.evil.example"):
        assert not p.host_allowed(name), name
    q = AccessPolicy.build("192.0.2.7", 8080)
    assert q.host_allowed("192.0.2.7") and not q.host_allowed("192.0.2.8")


def test_settings_fall_back_on_the_environment() -> None:
    env = {"FDS_TOKEN": TOKEN, "FDS_ALLOW_ORIGINS": "https://a.example, https://b.example", "FDS_ALLOW_HOSTS": "a b"}
    p = AccessPolicy.from_settings("127.0.0.1", 8080, environ=env)
    assert p.token == TOKEN
    assert p.allow_origins == {"https://a.example", "https://b.example"}
    assert p.allow_hosts == {"a", "b"}
    flags = AccessPolicy.from_settings("127.0.0.1", 8080, AccessFlags(allow_hosts=["c"]), env)
    assert flags.allow_hosts == {"c"}  # a flag wins over its variable
    assert AccessPolicy.from_settings("0.0.0.0", 8080, environ={"FDS_NO_TOKEN": "1"}).token is None
    both = {"FDS_TOKEN": TOKEN, "FDS_NO_TOKEN": "1"}
    assert AccessPolicy.from_settings("0.0.0.0", 8080, AccessFlags(no_token=True), both).token is None
    assert AccessPolicy.from_settings("0.0.0.0", 8080, AccessFlags(token="x" * 8), both).token == "x" * 8


@pytest.mark.parametrize(
    ("kwargs", "env", "field"),
    [
        ({"token": "short"}, {}, "--token"),
        ({"token": "has spaces in it"}, {}, "--token"),
        ({}, {"FDS_TOKEN": "bad;token"}, "FDS_TOKEN"),
        ({"token": TOKEN, "no_token": True}, {}, "--no-token"),
        ({"allow_origins": ["fds.example.com"]}, {}, "--allow-origin"),
        ({}, {"FDS_ALLOW_ORIGINS": "https://ok.example http://x/y"}, "FDS_ALLOW_ORIGINS"),
        ({"allow_hosts": ["fds.example.com:443"]}, {}, "--allow-host"),
        ({}, {"FDS_ALLOW_HOSTS": "bad/name"}, "FDS_ALLOW_HOSTS"),
    ],
)
def test_bad_settings_name_their_field(kwargs: dict[str, object], env: dict[str, str], field: str) -> None:
    with pytest.raises(AccessError) as e:
        AccessPolicy.from_settings("127.0.0.1", 8080, AccessFlags(**kwargs), env)  # type: ignore[arg-type]
    assert field in str(e.value) and "\n" not in str(e.value)


_header = st.text(st.characters(min_codepoint=0x20, max_codepoint=0xFF), max_size=60)
_known = st.sampled_from(
    ["localhost:8080", "127.0.0.1", "[::1]:8080", "http://localhost:8080", "null", "websocket", TOKEN, ""]
)


@given(
    host=st.lists(_header | _known, max_size=2),
    origin=st.lists(_header | _known, max_size=2),
    upgrade=st.lists(_known | _header, max_size=1),
    cookie=st.lists(st.builds(lambda v: f"fds_token_8080={v}", _header | _known), max_size=2),
    path=st.builds(lambda q: "/?" + q, _header | st.just(f"token={TOKEN}")),
    token=st.sampled_from([None, TOKEN]),
)
def test_any_request_gets_an_answer_that_holds(
    host: list[str], origin: list[str], upgrade: list[str], cookie: list[str], path: str, token: str | None
) -> None:
    """Whatever the headers: no exception, and a request served only with one allowed Host, and a websocket
    only without a foreign Origin and (when there is one) with the token."""
    p = AccessPolicy.build("127.0.0.1", 8080, token=token)
    headers = {"host": tuple(host), "origin": tuple(origin), "upgrade": tuple(upgrade), "cookie": tuple(cookie)}
    req = Request(path=path, headers=headers, peer="127.0.0.1:1")
    v = p.decide(req)
    assert v.status in (None, 200, 403)
    if v.allowed:
        assert len(host) == 1 and split_host(host[0]) is not None and p.host_allowed(split_host(host[0])[0])
        if req.is_websocket:
            assert len(origin) <= 1 and (not origin or p.origin_allowed(origin[0], host[0]))
            if token:
                assert TOKEN in path or any(c.endswith("=" + TOKEN) for c in cookie)
    elif v.status == 200:
        assert not req.is_websocket and token is not None and TOKEN not in v.body


# -- HTTP: the Host check -----------------------------------------------------------------------------------


@pytest.mark.parametrize("host", ["localhost:{port}", "127.0.0.1:{port}", "[::1]:{port}", "localhost"])
def test_pages_for_loopback_names_are_served(local: Served, host: str) -> None:
    a = request(local.port, [("Host", host.format(port=local.port))])
    assert a.status == 200
    assert len(a.body) > 100_000 and b"<html" in a.body.lower()  # viser's client
    assert a.header("content-security-policy") == "frame-ancestors 'self'"  # no other site frames it
    assert a.header("referrer-policy") == "no-referrer"


@pytest.mark.parametrize(
    "headers",
    [
        [("Host", "evil.example:{port}")],
        [("Host", "localhost.evil.example:{port}")],
        [("Host", "127.0.0.1.evil.example")],
        [],
        [("Host", "localhost:{port}"), ("Host", "evil.example:{port}")],
    ],
    ids=["foreign", "lookalike", "lookalike-ip", "none", "two"],
)
def test_pages_for_other_names_are_refused(local: Served, headers: list[tuple[str, str]]) -> None:
    before = local.app.gate.refused
    a = request(local.port, [(k, v.format(port=local.port)) for k, v in headers])
    assert_refused(a, local, "request from 127.0.0.1:", "Host", before=before)
    assert b"<html" not in a.body


# -- websockets: Host and Origin ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "headers",
    [
        [("Host", "127.0.0.1:{port}")],  # a script: no Origin
        [("Host", "localhost:{port}"), ("Origin", "http://localhost:{port}")],  # the page's own origin
        [("Host", "localhost:{port}"), ("Origin", "http://127.0.0.1:{port}")],  # loopback, the server's port
        [("Host", "127.0.0.1:{port}"), ("Origin", "http://[::1]:{port}")],
    ],
    ids=["no-origin", "own-origin", "loopback-origin", "ipv6-loopback-origin"],
)
def test_websockets_allowed_are_served(local: Served, headers: list[tuple[str, str]]) -> None:
    assert_served(websocket(local.port, [(k, v.format(port=local.port)) for k, v in headers], read_for=SERVED_FOR))


@pytest.mark.parametrize(
    ("headers", "needle"),
    [
        ([("Host", "127.0.0.1:{port}"), ("Origin", "http://evil.example")], "Origin 'http://evil.example'"),
        ([("Host", "127.0.0.1:{port}"), ("Origin", "null")], "Origin 'null'"),
        ([("Host", "localhost:{port}"), ("Origin", "http://localhost:1")], "Origin 'http://localhost:1'"),
        ([("Host", "localhost:{port}"), ("Origin", "http://127.0.0.1.evil.example:{port}")], "--allow-origin"),
        ([("Host", "localhost:{port}"), ("Origin", "https://localhost:{port}.evil.example")], "--allow-origin"),
        ([("Host", "evil.example:{port}"), ("Origin", "http://evil.example:{port}")], "Host 'evil.example"),
        ([("Host", "evil.example:{port}")], "--allow-host"),
        ([("Origin", "http://localhost:{port}")], "0 Host headers"),
        (
            [("Host", "localhost:{port}"), ("Origin", "http://localhost:{port}"), ("Origin", "http://evil.example")],
            "2 Origin headers",
        ),
    ],
    ids=[
        "foreign",
        "null",
        "other-port",
        "lookalike",
        "lookalike-port",
        "rebinding",
        "rebinding-script",
        "no-host",
        "two",
    ],
)
def test_websockets_refused_before_any_scene_data(local: Served, headers: list[tuple[str, str]], needle: str) -> None:
    before = local.app.gate.refused
    a = websocket(local.port, [(k, v.format(port=local.port)) for k, v in headers])
    assert_refused(a, local, "websocket from 127.0.0.1:", needle, before=before)


def test_the_log_is_bounded(local: Served) -> None:
    """A page retrying in a loop, with a new Origin each time, gets each refusal, but the log gets one line per
    10 s for the same kind of refusal, whatever the value refused."""
    from app.serverlog import ServerLog

    n = len(local.logs)
    before = local.app.gate.refused
    kept = local.app.gate.log
    local.app.gate.log = ServerLog(local.logs.append, quiet=10.0)
    try:
        for i in range(5):
            origin = f"http://flood-{i}.example"
            assert websocket(local.port, [("Host", "127.0.0.1"), ("Origin", origin)]).status == 403
        assert local.app.gate.refused == before + 5
        assert len(local.logs) == n + 1
        local.app.gate.quiet = 0.0
        assert websocket(local.port, [("Host", "127.0.0.1"), ("Origin", "http://flood.example")]).status == 403
        assert len(local.logs) == n + 2 and local.logs[-1].endswith("(4 more like it not logged)")
    finally:
        local.app.gate.log = kept


# -- behind a reverse proxy: --allow-host and --allow-origin ------------------------------------------------


@pytest.mark.parametrize(
    "headers",
    [
        [("Host", "fds.example.com"), ("Origin", "https://fds.example.com")],  # TLS ends at the proxy
        [("Host", "fds.example.com"), ("Origin", "https://app.example.org")],
        [("Host", "FDS.example.com."), ("Origin", "https://app.example.org:443")],
    ],
)
def test_proxied_names_and_origins_are_served(proxied: Served, headers: list[tuple[str, str]]) -> None:
    page = request(proxied.port, [headers[0]])
    assert page.status == 200
    assert page.header("content-security-policy") == "frame-ancestors 'self' https://app.example.org"
    assert_served(websocket(proxied.port, headers, read_for=SERVED_FOR))


@pytest.mark.parametrize(
    "headers",
    [
        [("Host", "other.example.com"), ("Origin", "https://other.example.com")],
        [("Host", "fds.example.com"), ("Origin", "https://evil.example")],
        [("Host", "fds.example.com"), ("Origin", "http://app.example.org")],  # another scheme is another origin
    ],
)
def test_proxied_others_are_refused(proxied: Served, headers: list[tuple[str, str]]) -> None:
    before = proxied.app.gate.refused
    assert_refused(websocket(proxied.port, headers), proxied, before=before)


# -- the token --------------------------------------------------------------------------------------------------


def _cookie_of(a: Answer) -> str:
    cookie = a.header("set-cookie")
    assert cookie is not None
    return cookie


def test_the_token_in_the_url_serves_the_page_and_sets_the_cookie(tokened: Served) -> None:
    host = f"localhost:{tokened.port}"
    a = request(tokened.port, [("Host", host)], path=f"/?token={TOKEN}")
    assert a.status == 200 and len(a.body) > 100_000  # viser's client
    cookie = _cookie_of(a)
    attrs = [p.strip() for p in cookie.split(";")]
    assert attrs[0] == f"fds_token_{tokened.port}={TOKEN}"
    assert {"HttpOnly", "SameSite=Strict", "Path=/"} <= set(attrs)
    # with the cookie, the page and the websocket need no token in the URL
    b = request(tokened.port, [("Host", host), ("Cookie", f"other=1; {attrs[0]}")])
    assert b.status == 200 and len(b.body) > 100_000 and b.header("set-cookie") is None
    assert_served(
        websocket(
            tokened.port,
            [("Host", host), ("Origin", f"http://{host}"), ("Cookie", attrs[0])],
            read_for=SERVED_FOR,
        )
    )


def test_the_token_in_the_websocket_url_serves_a_script(tokened: Served) -> None:
    assert_served(websocket(tokened.port, [("Host", "127.0.0.1")], path=f"/?token={TOKEN}", read_for=SERVED_FOR))


def test_without_the_token_the_page_asks_for_it(tokened: Served) -> None:
    a = request(tokened.port, [("Host", "localhost")])
    assert a.status == 200  # the start page: a health check sees the server up
    assert b"asks for its token" in a.body and len(a.body) < 5000  # the form, not viser's client
    assert a.header("set-cookie") is None and a.header("content-security-policy") == "frame-ancestors 'self'"
    assert request(tokened.port, [("Host", "localhost")], path="/other.js").status == 403
    wrong = request(tokened.port, [("Host", "localhost")], path="/?token=not-the-token")
    assert wrong.status == 403 and b"not this server" in wrong.body and wrong.header("set-cookie") is None


@pytest.mark.parametrize(
    ("extra", "path", "needle"),
    [
        ([], "/", "no token"),
        ([], "/?token=not-the-token", "wrong token"),
        ([("Cookie", f"fds_token_1=not-{TOKEN}")], "/", "no token"),
        ([("Cookie", f"other={TOKEN}")], "/", "no token"),
    ],
    ids=["none", "wrong", "wrong-cookie", "other-cookie"],
)
def test_websockets_without_the_token_are_refused(
    tokened: Served, extra: list[tuple[str, str]], path: str, needle: str
) -> None:
    before = tokened.app.gate.refused
    host = f"localhost:{tokened.port}"
    a = websocket(tokened.port, [("Host", host), ("Origin", f"http://{host}"), *extra], path=path)
    assert_refused(a, tokened, needle, before=before)
    assert TOKEN.encode() not in a.body


# -- the command line ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--token", "short"], "--token"),
        (["--token", TOKEN, "--no-token"], "--no-token"),
        (["--allow-origin", "evil.example"], "--allow-origin"),
        (["--allow-host", "fds.example.com:80"], "--allow-host"),
    ],
)
def test_serve_refuses_bad_flags_in_one_line(args: list[str], field: str) -> None:
    assert_usage_error(run_fds("serve", "--port", str(free_port()), *args, timeout=60), field)


def _startup_lines(*args: str) -> list[str]:
    """Start ``fds serve ARGS``, read its output up to the "FDS Planner:" lines, stop it with SIGTERM."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "fds_core.cli", "serve", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        cwd=str(TESTS),
    )
    ours: list[str] = []
    try:
        assert proc.stdout is not None
        for _ in range(40):  # viser's banner first
            line = proc.stdout.readline()
            if line.startswith("FDS Planner:"):
                ours.append(line)
                break
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)
    return ours


def test_serve_prints_the_token_in_its_url() -> None:
    port = free_port()
    (line,) = _startup_lines("--port", str(port), "--token", TOKEN)
    assert f"at http://localhost:{port}/?token={TOKEN} " in line
    port = free_port()
    (line,) = _startup_lines("--port", str(port))
    assert f"at http://localhost:{port} " in line and "token" not in line


def test_startup_messages() -> None:
    from fds_core import backend

    tail = f"  (planner: {backend.name()}; Ctrl-C to stop)"  # the engine's name, as fds serve's banner says
    notes, lines = startup_messages("paper-static", "127.0.0.1", 8080, None)
    assert notes == [] and lines == [f"FDS Planner: paper-static at http://localhost:8080{tail}"]
    notes, lines = startup_messages("paper-static", "0.0.0.0", 8080, TOKEN)  # no LAN address known
    assert len(notes) == 2 and "all interfaces" in notes[0] and "has the token" in notes[0]
    assert "FDS_PUBLIC_URL" in notes[1]
    assert lines == [f"FDS Planner: paper-static at http://localhost:8080/?token={TOKEN}{tail}"]
    notes, lines = startup_messages("x", "::", 8080, None)  # --no-token on every interface: two warnings
    assert len(notes) == 3 and "--no-token" in notes[1] and lines == [f"FDS Planner: x at http://localhost:8080{tail}"]
    notes, lines = startup_messages("x", "192.0.2.7", 8080, None)
    assert len(notes) == 1 and "--no-token" in notes[0] and len(lines) == 1
