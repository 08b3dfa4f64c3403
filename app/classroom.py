"""``fds serve`` for a class: settings, the address students open, who is connected, and work kept in the
browser.

* **The cap** on sessions (``--max-sessions``, ``FDS_MAX_SESSIONS``): every tab is a session, and a plan
  costs CPU, so the cap is what the machine serves at a class's pace (docs/deployment.md, "Sizing").
* **A stable link**: ``FDS_TOKEN_FILE`` names a file that holds the token; the first start creates it
  (random, mode 600), every later start reads it, so a link handed out keeps working after a restart.
* **The address students use**: ``FDS_PUBLIC_URL`` (the address as the class reaches it, say through a
  published port or a proxy), else this machine's LAN address when it listens on every interface.
* **Who is connected**: a log line for each session opened, closed or refused, with the client's address
  (from ``X-Forwarded-For`` when the peer is one of ``FDS_TRUSTED_PROXIES``), and the count of live
  sessions at ``/healthz``.
* **Work that survives**: each session's scenario is written to the browser's localStorage (viser's
  :attr:`ClientHandle.local_storage`) as it changes, and read back when the tab connects again, after a
  reload or a server restart.  It is kept only while the server serves the same default scenario (the
  lesson), so a new lesson starts from its own scenario.
* **The page** gets ``static/classroom.js``: the token leaves the address bar once the cookie holds it,
  and a tab that lost its server says so and keeps trying to reconnect.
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

from fds_core.scenario import Scenario, ScenarioError, parse_scenario_text

#: The most sessions one server may be set to hold (a typo guard: a class, not a city).
MAX_SESSIONS_LIMIT = 1000
#: The localStorage key (viser adds its own prefix) a session's scenario is kept under.
STORE_KEY = "fds-planner-scenario"
#: Seconds between two looks at the sessions' scenarios to write the changed ones to their browsers.
SAVE_EVERY = 1.0
#: Seconds a connecting tab has to answer with the scenario it keeps (a browser answers in milliseconds).
RESTORE_WAIT = 5.0
#: The largest scenario written to a browser (localStorage holds about 5 MB per site).
MAX_STORED_BYTES = 1_000_000
PAGE_SCRIPT_FILE = Path(__file__).resolve().parent.parent / "static" / "classroom.js"
_TOKEN_RE = re.compile(r"[A-Za-z0-9._~-]{8,512}")


class SettingError(ValueError):
    """A bad classroom setting: the message names the flag or variable."""


def max_sessions_setting(flag: int | None, environ: Mapping[str, str], default: int) -> int:
    """``--max-sessions`` if given, else ``FDS_MAX_SESSIONS``, else ``default``: a whole number from 1 to
    :data:`MAX_SESSIONS_LIMIT`."""
    if flag is not None:
        value: object = flag
        field = "--max-sessions"
    elif environ.get("FDS_MAX_SESSIONS", "").strip():
        value, field = environ["FDS_MAX_SESSIONS"].strip(), "FDS_MAX_SESSIONS"
    else:
        return default
    if isinstance(value, str):
        if not value.isdigit() or len(value) > 6:
            raise SettingError(f"{field}: not a whole number of sessions: {value[:40]!r}")
        value = int(value)
    assert isinstance(value, int)
    if not 1 <= value <= MAX_SESSIONS_LIMIT:
        raise SettingError(f"{field}: must be between 1 and {MAX_SESSIONS_LIMIT}, not {value}")
    return value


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


# -- client addresses ---------------------------------------------------------------------------------------


class TrustedProxies:
    """The proxies whose ``X-Forwarded-For`` names the client (``FDS_TRUSTED_PROXIES``: addresses or
    networks, comma-separated)."""

    def __init__(self, spec: str = "") -> None:
        self.networks: list[ipaddress.IPv4Network | ipaddress.IPv6Network] = []
        for item in re.split(r"[,\s]+", spec.strip()):
            if not item:
                continue
            try:
                self.networks.append(ipaddress.ip_network(item, strict=False))
            except ValueError:
                raise SettingError(
                    f"FDS_TRUSTED_PROXIES: {item[:60]!r} is not an address or network such as 10.89.0.0/16"
                ) from None

    def trusts(self, addr: str) -> bool:
        try:
            ip = ipaddress.ip_address(addr.strip("[]"))
        except ValueError:
            return False
        if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
            ip = ip.ipv4_mapped
        return any(ip in n for n in self.networks)

    def client(self, peer: str | None, forwarded: Sequence[str] = ()) -> str:
        """The client's address: the peer's, or, when the peer is a trusted proxy, the last address in
        ``X-Forwarded-For`` that is not itself a trusted proxy (the ones before it are the client's say)."""
        if not peer:
            return "?"
        if not self.networks or not self.trusts(peer):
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
    if not proxies.networks:
        return req
    host, _, _port = req.peer.rpartition(":")
    client = proxies.client(host, req.values("x-forwarded-for"))
    return req if client == host else replace(req, peer=client)


# -- the log of sessions --------------------------------------------------------------------------------


class SessionLog:
    """One line per session opened and closed, and per refusal (those at most one per ``quiet`` seconds,
    with a count of the ones left out, as a tab that retries in a loop would fill the log)."""

    def __init__(self, log: Callable[[str], None] | None = None, quiet: float = 10.0) -> None:
        self._log = log or _stderr
        self.quiet = quiet
        self._refused_at = -1e9
        self._refused_skipped = 0
        self._lock = threading.Lock()
        self.refused = 0

    def opened(self, cid: int, addr: str, live: int, cap: int) -> None:
        self._log(f"fds: session {cid} opened for {addr} ({live} of {cap} live)")

    def closed(self, cid: int, addr: str, seconds: float, live: int, cap: int) -> None:
        self._log(f"fds: session {cid} closed for {addr} after {_duration(seconds)} ({live} of {cap} live)")

    def refused_full(self, addr: str, cap: int) -> None:
        now = time.monotonic()
        with self._lock:
            self.refused += 1
            if now - self._refused_at < self.quiet:
                self._refused_skipped += 1
                return
            skipped, self._refused_skipped, self._refused_at = self._refused_skipped, 0, now
        more = f" ({skipped} more refused since, not logged)" if skipped else ""
        self._log(f"fds: refused a session for {addr}: the server is full ({cap} sessions){more}")


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def full_message(cap: int) -> str:
    """What a tab refused for want of a slot shows."""
    return (
        f"**This server is full** ({cap} sessions, its cap). This tab joins by itself when a session ends:"
        " keep it open. Closing another tab of yours frees a slot at once; the teacher can raise the cap"
        " (`--max-sessions`) if the machine has the cores for it."
    )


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

    def __init__(self, default: Scenario, log: Callable[[str], None] | None = None) -> None:
        self.lesson = lesson_key(default)
        self._log = log or _stderr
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
    """Puts ``static/classroom.js`` into viser's page, ahead of viser's own script."""

    def __init__(self, script: str | None = None) -> None:
        if script is None:
            try:
                script = PAGE_SCRIPT_FILE.read_text(encoding="utf-8")
            except OSError:
                script = ""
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
