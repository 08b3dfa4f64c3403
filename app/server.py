"""``fds serve``: the viser server, one :class:`~app.session.Session` per browser tab.

Binds 127.0.0.1:8080 by default (``--host``/``--port``, env ``FDS_HOST``/
``FDS_PORT``).  viser would silently move to the next port when the port is
taken; we check first and refuse instead, so the URL printed is the URL
served.  No share button, no share URL, no outgoing connection.

Who may use it is :mod:`app.access`'s policy (Host and Origin checks, and a token when the server listens
beyond loopback), applied by :mod:`app.viser_adapter` to every HTTP request and websocket handshake before
viser sees it.

Stopping is bounded: every session is closed at once (its planner threads are
told to stop and are not waited for beyond a short deadline), and SIGTERM ends
the process within :data:`STOP_BUDGET` seconds even when a planning run is in
the middle of a long iteration or a tab's session is still being built.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import Any
from urllib.parse import urlsplit

from fds_core import backend
from fds_core.scenario import MAX_FILE_BYTES, Scenario

from . import classroom, viser_adapter
from .access import AccessError, AccessPolicy, Gate, Request, Verdict, is_loopback, is_wildcard
from .classroom import SettingError, TrustedProxies
from .session import Session, _safe_name

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
#: Sessions one server lets in unless told otherwise (``--max-sessions``, ``FDS_MAX_SESSIONS``): what a
#: 2-core machine served at a class's pace with the p95 of an edit's re-plan within 1 s (docs/deployment.md,
#: "Sizing"; scripts/classroom.py measures it).
DEFAULT_MAX_SESSIONS = 40
#: Seconds from SIGTERM (or Ctrl-C) to the end of the process, at most.
STOP_BUDGET = 1.0


class PortInUse(Exception):
    pass


def check_port_free(host: str, port: int) -> None:
    """Raise :class:`PortInUse` if ``host:port`` cannot be bound right now."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise PortInUse(f"port {port} on {host} is in use ({e.strerror}); pick another with --port") from None


def _warm_up_kernel() -> None:
    try:
        from fds_core import kernel

        kernel.warm_up()
    except Exception:  # the numpy planner still works; the first plan just compiles or falls back
        pass


class App:
    """The running visualiser: a viser server and its sessions."""

    def __init__(
        self,
        scenario: Scenario,
        host: str,
        port: int,
        max_sessions: int = DEFAULT_MAX_SESSIONS,
        access: AccessPolicy | None = None,
        log: Callable[[str], None] | None = None,
        proxies: TrustedProxies | None = None,
    ) -> None:
        """``access``: who may connect (by default: loopback names and origins only, and a random token when
        ``host`` is beyond loopback); ``log``: where refusals and sessions are logged, one line each (default
        stderr); ``proxies``: whose ``X-Forwarded-For`` names the client in those lines."""
        check_port_free(host, port)
        # Compile the planner's kernel (or load it from numba's cache) while the first page loads,
        # not in the first tab's first plan.
        threading.Thread(target=_warm_up_kernel, name="kernel-warm-up", daemon=True).start()
        self.scenario = scenario
        self.max_sessions = max_sessions
        self.access = access or AccessPolicy.build(host, port)
        self.gate = Gate(self.access, log=log)
        self._classroom_setup(scenario, log, proxies)
        with _quiet_stdout():  # viser's own banner names localhost:PORT without the token: ours says it right
            self.server = viser_adapter.start_server(
                host, port, self._guard, rewrite=self.page, label="FDS Planner", verbose=False
            )
        if self.server.get_port() != port:  # lost a race for the port after our check
            self.server.stop()
            raise PortInUse(f"port {port} on {host} is in use; pick another with --port")
        self.host, self.port = host, port
        self.server.gui.configure_theme(show_share_button=False, dark_mode=False, control_width="large")
        self.server.scene.set_up_direction("+z")
        self.sessions: dict[int, Session] = {}
        self._starting: set[int] = set()  # clients whose session is being built
        self._gone: set[int] = set()  # ... and who left meanwhile
        self._stopped = False
        self._lock = threading.Lock()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._cap_uploads()
        self.store.start(lambda: self._live_sessions())

    @property
    def url(self) -> str:
        return address(self.host, self.port)

    @property
    def open_url(self) -> str:
        """:attr:`url` with the token, when the server asks for one: the address to open."""
        return address(self.host, self.port, self.access.token)

    def _connect(self, client: Any) -> None:
        cid = client.client_id
        with self._lock:
            if self._stopped:
                return
            full = len(self.sessions) + len(self._starting) >= self.max_sessions
            if not full:
                self._starting.add(cid)
        if full:
            self.session_log.refused_full(self._client_address(cid), self.max_sessions)
            client.gui.add_markdown(classroom.full_message(self.max_sessions))
            return
        try:
            session = Session(client, self.scenario)
        except Exception:
            with self._lock:
                self._starting.discard(cid)
            raise
        with self._lock:
            self._starting.discard(cid)
            gone = cid in self._gone or self._stopped
            self._gone.discard(cid)
            if not gone:
                self.sessions[cid] = session
        if gone:  # the tab closed (or the server stopped) while its session was being built
            _close_in_background(session, cid)
        else:
            self._opened(cid, session)

    def _disconnect(self, client: Any) -> None:
        cid = client.client_id
        with self._lock:
            session = self.sessions.pop(cid, None)
            if session is None and cid in self._starting:
                self._gone.add(cid)
        if session is not None:
            self._closed(cid)
            # Not on viser's callback pool: a planner in a long iteration would hold a worker for seconds.
            _close_in_background(session, cid)

    def _cap_uploads(self) -> None:
        """Refuse an upload over :data:`MAX_FILE_BYTES` while it streams in, not once it is whole.

        viser buffers every part of an upload until the last arrives, however
        many the client announces.  This handler sees each part just before
        viser's own does: once the size announced or received passes the cap,
        it drops the transfer (viser then ignores its remaining parts) and the
        session shows why, as for any file that does not load.
        """

        def on_part(client_id: int, transfer_id: str, size: int) -> None:
            with self._lock:
                session = self.sessions.get(client_id)
            if session is None:
                return
            upload = viser_adapter.upload(session.gui, transfer_id)
            if upload is None:
                return
            if max(upload.total_bytes, upload.received_bytes + size) > MAX_FILE_BYTES:
                viser_adapter.drop_upload(session.gui, transfer_id)
                name = _safe_name(upload.filename)
                session._show_error(f"not loaded: {name}: file is larger than {MAX_FILE_BYTES // 1000} kB")

        viser_adapter.on_file_part(self.server, on_part)

    # -- the classroom: who is connected, health, work kept in the browser ---------------------------------

    def _classroom_setup(
        self, scenario: Scenario, log: Callable[[str], None] | None, proxies: TrustedProxies | None
    ) -> None:
        self.proxies = proxies or TrustedProxies()
        self.session_log = classroom.SessionLog(log)
        self.store = classroom.BrowserStore(scenario, log)
        self.page = classroom.PageScript()
        self._opened_at: dict[int, tuple[float, str]] = {}

    def _guard(self, req: Request) -> Verdict:
        """The access gate, with the client's own address behind a trusted proxy, and ``/healthz``."""
        req = classroom.forwarded_peer(req, self.proxies)
        if not req.is_websocket and urlsplit(req.path).path == "/healthz":
            probe = self.gate(replace(req, path="/"))  # the Host check, as for the start page (no token)
            if probe.status not in (None, 200):
                return probe
            live = starting = 0
            if hasattr(self, "_lock"):  # (viser answers while __init__ is still setting up the sessions)
                with self._lock:
                    live, starting = len(self.sessions), len(self._starting)
            body = classroom.health(live, starting, self.max_sessions)
            return Verdict(200, body, "application/json", headers=self.access.page_headers())
        return self.gate(req)

    def _client_address(self, cid: int) -> str:
        addr, forwarded = viser_adapter.client_peer(self.server, cid)
        return self.proxies.client(addr, forwarded)

    def _live_sessions(self) -> list[tuple[int, Session]]:
        with self._lock:
            return list(self.sessions.items())

    def _opened(self, cid: int, session: Session) -> None:
        addr = self._client_address(cid)
        with self._lock:
            if cid not in self.sessions:  # it closed meanwhile
                return
            self._opened_at[cid] = (time.monotonic(), addr)
            live = len(self.sessions)
        self.session_log.opened(cid, addr, live, self.max_sessions)
        self.store.restore(cid, session)

    def _closed(self, cid: int) -> None:
        self.store.forget(cid)
        with self._lock:
            t0, addr = self._opened_at.pop(cid, (time.monotonic(), "?"))
            live = len(self.sessions)
        self.session_log.closed(cid, addr, time.monotonic() - t0, live, self.max_sessions)

    def stop(self, timeout: float = 0.5) -> bool:
        """Close every session at once, wait at most ``timeout`` seconds for them, then stop the server.

        Returns True if every session's threads ended in time.  A planner
        still inside one long iteration ends on its own when that iteration
        does (its threads are daemons and publish nothing once closed).
        """
        self.store.stop()
        with self._lock:
            self._stopped = True
            sessions = list(self.sessions.items())
            self.sessions.clear()
        closers = [_close_in_background(s, cid) for cid, s in sessions]
        deadline = time.monotonic() + timeout
        for t in closers:
            t.join(max(0.0, deadline - time.monotonic()))
        self.server.stop()
        return not any(t.is_alive() for t in closers)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _close_in_background(session: Session, cid: int) -> threading.Thread:
    """Close ``session`` (which joins its planner threads) without blocking the caller, then give the freed
    memory back to the system."""

    def close() -> None:
        session.close()
        _trim_heap()

    t = threading.Thread(target=close, name=f"close-{cid}", daemon=True)
    t.start()
    return t


def _load_malloc_trim() -> Any:
    try:
        import ctypes

        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):  # not glibc: nothing to do
        return None


_malloc_trim = _load_malloc_trim()


def _trim_heap() -> None:
    """glibc keeps the heap a session freed in its per-thread arenas; without this, the server's resident memory
    stays at its high-water mark after the clients leave (free to reuse, but not given back)."""
    if _malloc_trim is not None:
        _malloc_trim(0)


def _exit_waits_for() -> list[threading.Thread]:
    """The threads the interpreter joins at exit: non-daemon ones and every thread pool's workers (viser's
    callback pool among them), which finish their current callback first."""
    pools = viser_adapter.pool_workers()
    main = threading.main_thread()
    return [t for t in threading.enumerate() if t is not main and t.is_alive() and (not t.daemon or t in pools)]


def _finish_callbacks(deadline: float) -> bool:
    """Wait until ``deadline`` for the threads exit would wait for; True if none is left."""
    for t in _exit_waits_for():
        t.join(max(0.0, deadline - time.monotonic()))
    return not _exit_waits_for()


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
        url = classroom.with_token(public, token)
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


def classroom_settings(
    max_sessions: int | None, token: str | None, no_token: bool, environ: Any
) -> tuple[int, str | None, str | None, TrustedProxies]:
    """The cap, the token (``FDS_TOKEN_FILE``'s, when no other is given and a token is wanted), the address
    students open (``FDS_PUBLIC_URL``) and the trusted proxies (``FDS_TRUSTED_PROXIES``); a bad one raises
    :class:`SettingError` naming it."""
    cap = classroom.max_sessions_setting(max_sessions, environ, DEFAULT_MAX_SESSIONS)
    opted_out = no_token or environ.get("FDS_NO_TOKEN", "").strip().lower() in ("1", "true", "yes")
    if token is None and not opted_out and not environ.get("FDS_TOKEN") and environ.get("FDS_TOKEN_FILE"):
        token = classroom.stable_token(environ["FDS_TOKEN_FILE"])
    return cap, token, classroom.public_url(environ), TrustedProxies(environ.get("FDS_TRUSTED_PROXIES", ""))


def serve(
    scenario: Scenario,
    host: str | None = None,
    port: int | None = None,
    *,
    token: str | None = None,
    no_token: bool = False,
    allow_origins: Sequence[str] = (),
    allow_hosts: Sequence[str] = (),
    max_sessions: int | None = None,
) -> int:
    """Run until interrupted (Ctrl-C or SIGTERM). Returns the exit status.

    ``token``, ``no_token``, ``allow_origins`` and ``allow_hosts`` are the access flags; each falls back on its
    environment variable (``FDS_TOKEN``, ``FDS_NO_TOKEN``, ``FDS_ALLOW_ORIGINS``, ``FDS_ALLOW_HOSTS``).
    ``max_sessions`` falls back on ``FDS_MAX_SESSIONS``; the classroom's variables are read by
    :func:`classroom_settings`.
    """
    host = host or os.environ.get("FDS_HOST") or DEFAULT_HOST
    if port is None:
        env = os.environ.get("FDS_PORT")
        try:
            port = int(env) if env else DEFAULT_PORT
        except ValueError:
            print(f"fds: error: FDS_PORT: not a port number: {env!r}", file=sys.stderr)
            return 2
    if not 0 < port < 65536:
        print(f"fds: error: port: must be between 1 and 65535, not {port}", file=sys.stderr)
        return 2
    try:
        cap, token, public, proxies = classroom_settings(max_sessions, token, no_token, os.environ)
        policy = AccessPolicy.from_settings(
            host, port, token=token, no_token=no_token, allow_origins=allow_origins, allow_hosts=allow_hosts
        )
    except (AccessError, SettingError) as e:
        print(f"fds: error: {e}", file=sys.stderr)
        return 2
    try:
        app = App(scenario, host, port, max_sessions=cap, access=policy, proxies=proxies)
    except PortInUse as e:
        print(f"fds: error: {e}", file=sys.stderr)
        return 2
    except viser_adapter.AdapterError as e:
        print(f"fds: internal error: the visualiser cannot start safely: {e}", file=sys.stderr)
        return 1
    lan = classroom.lan_address() if is_wildcard(host) and public is None else None
    notes, lines = startup_messages(
        scenario.name, host, port, policy.token, public=public, lan=lan, container=classroom.in_container()
    )
    for note in notes:
        print(note, file=sys.stderr, flush=True)
    for line in lines:
        print(line, flush=True)
    stop = threading.Event()

    def on_signal(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        t = time.monotonic()
        # Handles of closed sessions may still be written to by a planner finishing its iteration: expected now.
        warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning)
        closed = app.stop(timeout=STOP_BUDGET / 3)
        done = _finish_callbacks(t + STOP_BUDGET) and closed
        print(f"FDS Planner stopped ({time.monotonic() - t:.1f} s)", flush=True)
    if not done:
        # Work for clients that are gone is still running: a callback (building a large scenario's GUI, say),
        # which the interpreter would wait for at exit, or a planner inside one long iteration, which would
        # hold up the interpreter's teardown.  Nothing is left to save: end the process now.
        sys.stderr.flush()
        os._exit(0)
    return 0
