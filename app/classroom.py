"""``fds serve`` for a class: settings, the address students open, who is connected, and work kept in the
browser.

* **A stable link**: ``FDS_TOKEN_FILE`` names a file that holds the token; the first start creates it
  (random, mode 600), every later start reads it, so a link handed out keeps working after a restart.
* **The address students use**, printed once: ``FDS_PUBLIC_URL`` (the address as the class reaches it, say
  through a published port or a proxy), else this machine's LAN address when it listens on every interface.
* **Who is connected**: a log line for each session opened, closed or refused, with the client's address
  (from ``X-Forwarded-For`` when the peer is one of ``FDS_TRUSTED_PROXIES``), and the count of live
  sessions at ``/healthz``.
* **Work that survives**: each session's scenario is written to the browser's localStorage (viser's
  :attr:`ClientHandle.local_storage`) as it changes, and read back when the tab connects again, after a
  reload or a server restart.  It is kept only while the server serves the same default scenario (the
  lesson), so a new lesson starts from its own scenario.
* **The page** gets ``static/classroom.js``: the token leaves the address bar once the cookie holds it,
  and a tab that lost its server says so and keeps trying to reconnect.  It gets ``static/controls.js`` too:
  a number box left without a number shows the value in force again, and Delete removes the selected obstacle.
"""

from __future__ import annotations

import gzip
import hashlib
import ipaddress
import json
import os
import re
import secrets
import socket
import stat
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fds_core import backend
from fds_core.scenario import Scenario, ScenarioError, parse_scenario_text

from . import viser_adapter
from .access import Request, Verdict, is_loopback, is_wildcard
from .serverlog import ServerLog

#: The localStorage key (viser adds its own prefix) a session's scenario is kept under.
STORE_KEY = "fds-planner-scenario"
#: Seconds between two looks at the sessions' scenarios to write the changed ones to their browsers.
SAVE_EVERY = 1.0
#: Seconds a connecting tab has to answer with the scenario it keeps (a browser answers in milliseconds).
RESTORE_WAIT = 5.0
#: The largest scenario written to a browser (localStorage holds about 5 MB per site).
MAX_STORED_BYTES = 1_000_000
_STATIC = Path(__file__).resolve().parent.parent / "static"
#: The page scripts, in this order: the connection and the token; then the number boxes and the Delete key;
#: then the window's size in CSS pixels, for framing the map (a cookie the websocket's handshake carries).
PAGE_SCRIPT_FILES = (_STATIC / "classroom.js", _STATIC / "controls.js", _STATIC / "view.js")
_TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{8,512}")
_HOST_RE = re.compile(r"[a-z0-9_]([a-z0-9_-]*[a-z0-9_])?(\.[a-z0-9_]([a-z0-9_-]*[a-z0-9_])?)*")


class SettingError(ValueError):
    """A bad classroom setting: the message names the flag or variable."""


def stable_token(path: str) -> str:
    """The token kept in the file ``path``: read it, or on the first start create it (random, mode 600).

    The class's setting: the image keeps the file on a volume, so every restart serves the same link."""
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        token = secrets.token_urlsafe(24)
        try:
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:  # another replica created it meanwhile: use theirs
            return stable_token(path)
        except OSError as e:
            raise SettingError(f"FDS_TOKEN_FILE: cannot create {path}: {e.strerror}") from None
        with os.fdopen(fd, "w", encoding="ascii") as f:
            f.write(token + "\n")
        return token
    except OSError as e:
        raise SettingError(f"FDS_TOKEN_FILE: cannot read {path}: {e.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SettingError(f"FDS_TOKEN_FILE: {path} is not a regular file")
    try:
        with open(p, encoding="ascii", errors="replace") as f:
            text = f.read(600).strip()
    except OSError as e:
        raise SettingError(f"FDS_TOKEN_FILE: cannot read {path}: {e.strerror}") from None
    if not text:  # created but not yet written by another replica: give it a moment
        time.sleep(0.2)
        with open(p, encoding="ascii", errors="replace") as f:
            text = f.read(600).strip()
    if not _TOKEN_RE.fullmatch(text):
        raise SettingError(
            f"FDS_TOKEN_FILE: {path} does not hold a token (8 to 512 of A-Z a-z 0-9 . _ ~ -);"
            " delete it to make a new one"
        )
    return text


def access_environment(
    token: str | None, token_file: str | None, no_token: bool, environ: Mapping[str, str]
) -> dict[str, str]:
    """The environment :meth:`app.access.AccessPolicy.from_settings` reads, with ``FDS_TOKEN_FILE`` made: when
    no flag names a token and a token is wanted, the file is created once with a random token (the image sets
    the variable).  ``FDS_TOKEN`` and ``FDS_NO_TOKEN`` win over it, as the flags do: it is left out then."""
    env = dict(environ)
    opted_out = no_token or env.get("FDS_NO_TOKEN", "").strip().lower() in ("1", "true", "yes")
    if token is None and token_file is None and env.get("FDS_TOKEN_FILE"):
        if opted_out or env.get("FDS_TOKEN"):
            del env["FDS_TOKEN_FILE"]
        else:
            stable_token(env["FDS_TOKEN_FILE"])
    return env


def public_url(environ: Mapping[str, str]) -> str | None:
    """``FDS_PUBLIC_URL`` without a trailing slash, checked: the address students open, if set."""
    value = environ.get("FDS_PUBLIC_URL", "").strip()
    if not value:
        return None
    try:
        parts = urlsplit(value)
        parts.port  # noqa: B018  (raises on a bad port)
    except ValueError:
        parts = None
    if parts is None or parts.scheme not in ("http", "https") or not parts.hostname or parts.query or parts.fragment:
        raise SettingError(f"FDS_PUBLIC_URL: {value[:80]!r} is not an address such as http://192.168.1.20:8080")
    return value.rstrip("/")


def in_container() -> bool:
    return os.path.exists("/.dockerenv") or os.path.exists("/run/.containerenv")


def lan_address() -> str | None:
    """This machine's address on its local network (the interface of its default route), if it has one.

    A UDP socket is "connected" to a documentation address, which sends nothing: it only asks the kernel
    which local address that route leaves from."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.connect(("192.0.2.1", 9))
            addr = str(s.getsockname()[0])
    except OSError:
        return None
    return None if addr.startswith("127.") or addr == "0.0.0.0" else addr


def with_token(url: str, token: str | None) -> str:
    return url + (f"/?token={token}" if token else "")


def address(host: str, port: int, token: str | None = None) -> str:
    """The URL to open for a server bound to ``host``: with its token, when it asks for one."""
    name = "localhost" if host in ("127.0.0.1", "::1") else host.strip("[]")
    if ":" in name:
        name = f"[{name}]"
    return f"http://{name}:{port}" + (f"/?token={token}" if token else "")


def startup_messages(
    name: str,
    host: str,
    port: int,
    token: str | None,
    *,
    public: str | None = None,
    lan: str | None = None,
    container: bool = False,
) -> tuple[list[str], list[str]]:
    """What ``fds serve`` says when it starts: (warnings and notes for stderr, the address line for stdout).

    The address line is the one students open, once: ``public`` (``FDS_PUBLIC_URL``) when given; on every
    interface, this machine's ``lan`` address; in a ``container`` without ``public``, the container's own
    port on this machine, with a note saying how to print the students' address."""
    notes = []
    if is_wildcard(host):
        who = "anyone who can reach this machine" + (" and has the token" if token else "")
        notes.append(f"fds: warning: listening on all interfaces ({host}); {who} can use it")
    if token is None and not is_loopback(host):
        notes.append(
            f"fds: warning: no token (--no-token) while listening beyond loopback ({host}): anyone who can"
            " reach this machine can drive the visualiser"
        )
    url = address(host, port, token)
    if public is not None:
        url = with_token(public, token)
    elif is_wildcard(host) and lan is not None and not container:
        url = address(lan, port, token)
        notes.append(f"fds: note: on this machine, {address('127.0.0.1', port)} works too")
    elif is_wildcard(host):
        url = address("127.0.0.1", port, token)
        where = (
            "inside a container, this is its own port: students open your machine's address and the port you published"
            if container
            else "no address on a local network was found: students open this machine's address"
        )
        notes.append(f"fds: note: {where}; set FDS_PUBLIC_URL=http://ADDRESS:PORT to print the address they use")
    lines = [f"FDS Planner: {name} at {url}  (planner: {backend.name()}; Ctrl-C to stop)"]
    return notes, lines


# -- client addresses ---------------------------------------------------------------------------------------


class TrustedProxies:
    """The proxies whose ``X-Forwarded-For`` names the client (``FDS_TRUSTED_PROXIES``: addresses, networks or
    host names, comma-separated; a name is looked up when a request comes, at most every
    :attr:`LOOKUP_EVERY` seconds, as a proxy container's address is known only once it runs)."""

    LOOKUP_EVERY = 30.0

    def __init__(self, spec: str = "") -> None:
        self.networks: list[ipaddress.IPv4Network | ipaddress.IPv6Network] = []
        self.names: list[str] = []
        self._looked_up: tuple[float, frozenset[str]] = (-1e18, frozenset())
        for item in re.split(r"[,\s]+", spec.strip()):
            if not item:
                continue
            try:
                self.networks.append(ipaddress.ip_network(item, strict=False))
            except ValueError:
                if not _HOST_RE.fullmatch(item.lower()):
                    raise SettingError(
                        f"FDS_TRUSTED_PROXIES: {item[:60]!r} is not an address, network or host name"
                        " such as 10.89.0.0/16 or proxy"
                    ) from None
                self.names.append(item.lower())

    def __bool__(self) -> bool:
        return bool(self.networks or self.names)

    def _named(self) -> frozenset[str]:
        at, found = self._looked_up
        if not self.names or time.monotonic() - at < self.LOOKUP_EVERY:
            return found
        addrs: set[str] = set()
        for name in self.names:
            try:
                addrs.update(str(info[4][0]) for info in socket.getaddrinfo(name, None, proto=socket.IPPROTO_TCP))
            except OSError:  # not up yet: looked up again next time
                pass
        self._looked_up = (time.monotonic() if addrs else at, frozenset(addrs))
        return self._looked_up[1]

    def trusts(self, addr: str) -> bool:
        try:
            ip = ipaddress.ip_address(addr.strip("[]"))
        except ValueError:
            return False
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
            ip = ip.ipv4_mapped
        return any(ip in n for n in self.networks) or str(ip) in self._named()

    def client(self, peer: str | None, forwarded: Sequence[str] = ()) -> str:
        """The client's address: the peer's, or, when the peer is a trusted proxy, the last address in
        ``X-Forwarded-For`` that is not itself a trusted proxy (the ones before it are the client's say)."""
        if not peer:
            return "?"
        if not self or not self.trusts(peer):
            return peer
        hops = [h.strip() for v in forwarded for h in v.split(",") if h.strip()]
        for hop in reversed(hops):
            if not self.trusts(hop):
                return hop[:64] if _is_ip(hop) else peer
        return peer


def _is_ip(value: str) -> bool:
    try:
        ipaddress.ip_address(value.strip("[]"))
    except ValueError:
        return False
    return True


def forwarded_peer(req: Any, proxies: TrustedProxies) -> Any:
    """An :class:`app.access.Request` whose ``peer`` is the client behind a trusted proxy, for the log."""
    if not proxies:
        return req
    host, _, _port = req.peer.rpartition(":")
    client = proxies.client(host, req.values("x-forwarded-for"))
    return req if client == host else replace(req, peer=client)


# -- the log of sessions, the health answer ------------------------------------------------------------


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def health(live: int, starting: int, cap: int) -> str:
    """The ``/healthz`` answer: the server is up, and how full."""
    return json.dumps({"status": "ok", "sessions": live, "starting": starting, "max_sessions": cap}) + "\n"


# -- work kept in the browser ---------------------------------------------------------------------------------


def lesson_key(scenario: Scenario) -> str:
    """Names the server's default scenario: a kept scenario is restored only under the same lesson."""
    text = json.dumps(scenario.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def stored_form(lesson: str, scenario: Scenario, initial: Scenario, source: str) -> str | None:
    """The text kept in the browser for a session (None when it would be too large to keep)."""
    text = json.dumps(
        {
            "lesson": lesson,
            "source": source,
            "initial": initial.model_dump(mode="json"),
            "scenario": scenario.model_dump(mode="json"),
        },
        separators=(",", ":"),
    )
    return text if len(text) <= MAX_STORED_BYTES else None


def parse_stored(text: str | None, lesson: str) -> tuple[Scenario, Scenario, str] | None:
    """(initial, scenario, source) from a browser's kept text, if it is this lesson's and valid."""
    if not text or len(text) > MAX_STORED_BYTES:
        return None
    try:
        data = json.loads(text)
        if not isinstance(data, dict) or data.get("lesson") != lesson:
            return None
        source = data.get("source")
        if not isinstance(source, str) or not (source == "preset" or source.startswith("file ")):
            return None
        initial = parse_scenario_text(json.dumps(data["initial"]), source="the browser's kept scenario")
        scenario = parse_scenario_text(json.dumps(data["scenario"]), source="the browser's kept scenario")
    except (ValueError, KeyError, TypeError, ScenarioError):
        return None
    return initial, scenario, source[:200]


class BrowserStore:
    """Keeps each session's scenario in its browser, and gives it back when the tab connects again."""

    def __init__(self, default: Scenario, log: Callable[[str], object] | None = None) -> None:
        self.lesson = lesson_key(default)
        self._log = log or (lambda line: print(line, file=sys.stderr, flush=True))
        self._saved: dict[int, Scenario | None] = {}  # client id -> last scenario written (None: not yet)
        self._ready: set[int] = set()  # clients whose kept scenario was read (or not answered)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._sessions: Callable[[], Iterable[tuple[int, Any]]] = lambda: ()
        self._thread: threading.Thread | None = None

    def start(self, sessions: Callable[[], Iterable[tuple[int, Any]]]) -> None:
        self._sessions = sessions
        self._thread = threading.Thread(target=self._save_loop, name="browser-store", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()

    def restore(self, cid: int, session: Any) -> None:
        """In the background: ask the tab for its kept scenario and, if it is this lesson's, load it."""

        def ask() -> None:
            try:
                text = session.client.local_storage.get_item(STORE_KEY, timeout=RESTORE_WAIT)
            except (RuntimeError, TimeoutError):  # gone, storage blocked, or not a browser (a script)
                text = None
            kept = parse_stored(text, self.lesson)
            if kept is not None and not self._stop.is_set():
                initial, scenario, source = kept
                session.replace(initial, reframe=True, source=source)
                if scenario != initial:
                    session.replace(scenario)
                self._log(f"fds: session {cid}: restored its scenario {scenario.name!r} from the browser")
            with self._lock:
                self._saved[cid] = scenario if kept is not None else None
                self._ready.add(cid)

        threading.Thread(target=ask, name=f"restore-{cid}", daemon=True).start()

    def forget(self, cid: int) -> None:
        with self._lock:
            self._saved.pop(cid, None)
            self._ready.discard(cid)

    def save_now(self) -> int:
        """Write every changed scenario to its browser; how many were written."""
        written = 0
        for cid, session in list(self._sessions()):
            with self._lock:
                if cid not in self._ready:
                    continue
                last = self._saved.get(cid)
            sc = session.scenario
            if sc is last:
                continue
            text = stored_form(self.lesson, sc, session.initial, session.source)
            if text is not None:
                try:
                    session.client.local_storage.set_item(STORE_KEY, text)
                except Exception:  # the tab went away meanwhile
                    continue
                written += 1
            with self._lock:
                if cid in self._ready:
                    self._saved[cid] = sc
        return written

    def _save_loop(self) -> None:
        while not self._stop.wait(SAVE_EVERY):
            try:
                self.save_now()
            except Exception as e:  # never let one bad session stop the others' saving
                self._log(f"fds: keeping scenarios in the browsers: {type(e).__name__}: {e}")


# -- the page ---------------------------------------------------------------------------------------------


class PageScript:
    """Puts ``static/classroom.js`` and ``static/controls.js`` into viser's page, ahead of viser's own script."""

    def __init__(self, script: str | None = None) -> None:
        if script is None:
            parts = []
            for path in PAGE_SCRIPT_FILES:
                try:
                    parts.append(path.read_text(encoding="utf-8"))
                except OSError:
                    pass
            script = "\n".join(parts)
        self.tag = f"<script>{script}</script>".encode() if script else b""
        self._cache: dict[tuple[str, bytes], bytes] = {}
        self._lock = threading.Lock()

    def inject(self, html: bytes) -> bytes:
        if not self.tag:
            return html
        i = html.find(b"<head>")
        at = i + len(b"<head>") if i >= 0 else 0
        return html[:at] + self.tag + html[at:]

    def __call__(self, path: str, status: int, headers: Mapping[str, str], body: bytes) -> bytes | None:
        """The start page's new body (in the same Content-Encoding), or None to leave the answer alone."""
        if status != 200 or urlsplit(path).path not in ("/", "", "/index.html"):
            return None
        if not headers.get("Content-Type", "").startswith("text/html"):
            return None
        encoding = headers.get("Content-Encoding", "identity")
        if encoding not in ("gzip", "identity"):
            return None
        key = (encoding, body)
        with self._lock:
            done = self._cache.get(key)
        if done is None:
            html = gzip.decompress(body) if encoding == "gzip" else body
            out = self.inject(html)
            done = gzip.compress(out, 6) if encoding == "gzip" else out
            with self._lock:
                if len(self._cache) > 8:
                    self._cache.clear()
                self._cache[key] = done
        return done


# -- the classroom side of one server ---------------------------------------------------------------------------


class Classroom:
    """What :class:`app.server.App` does for a class: its request guard (the client's address behind a trusted
    proxy, ``/healthz``), its page script, a log line per session opened and closed, and each session's
    scenario kept in its browser."""

    def __init__(
        self, app: Any, scenario: Scenario, log: Callable[[str], None] | None, proxies: TrustedProxies | None
    ) -> None:
        self.app = app
        self.proxies = proxies or TrustedProxies()
        # one line per session opened or closed (a class of 30 arriving is 30 lines), at most 60 a minute
        self.log = ServerLog(log, quiet=0.0, per_minute=60)
        self.store = BrowserStore(scenario, lambda line: self.log.note("scenarios restored", line))
        self.page = PageScript()
        self._opened_at: dict[int, tuple[float, str]] = {}
        self._lock = threading.Lock()

    def start(self) -> None:
        self.store.start(self._live_sessions)

    def stop(self) -> None:
        self.store.stop()
        self.log.flush()

    def guard(self, req: Request) -> Verdict:
        """The app's gate, with the client's own address behind a trusted proxy, and ``/healthz``."""
        app = self.app
        req = forwarded_peer(req, self.proxies)
        if not req.is_websocket and urlsplit(req.path).path == "/healthz":
            probe = app.gate(replace(req, path="/"))  # the Host check, as for the start page (no token)
            if probe.status not in (None, 200):
                return probe
            live = starting = 0
            if hasattr(app, "_lock"):  # (viser answers while the app is still setting up its sessions)
                with app._lock:
                    live, starting = len(app.sessions), len(app._starting)
            body = health(live, starting, app.max_sessions)
            return Verdict(200, body, "application/json", headers=app.access.page_headers())
        return app.gate(req)  # type: ignore[no-any-return]

    def client_address(self, cid: int) -> str:
        addr, forwarded = viser_adapter.client_peer(self.app.server, cid)
        return self.proxies.client(addr, forwarded)

    def _live_sessions(self) -> list[tuple[int, Any]]:
        with self.app._lock:
            return list(self.app.sessions.items())

    def opened(self, cid: int, session: Any) -> None:
        addr = self.client_address(cid)
        with self.app._lock:
            if cid not in self.app.sessions:  # it closed meanwhile
                return
            live = len(self.app.sessions)
        with self._lock:
            self._opened_at[cid] = (time.monotonic(), addr)
        self.log.note(
            "sessions opened", f"fds: session {cid} opened for {addr} ({live} of {self.app.max_sessions} live)"
        )
        self.store.restore(cid, session)

    def closed(self, cid: int) -> None:
        self.store.forget(cid)
        with self._lock:
            t0, addr = self._opened_at.pop(cid, (time.monotonic(), "?"))
        with self.app._lock:
            live = len(self.app.sessions)
        self.log.note(
            "sessions closed",
            f"fds: session {cid} closed for {addr} after {_duration(time.monotonic() - t0)}"
            f" ({live} of {self.app.max_sessions} live)",
        )
