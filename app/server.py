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
import errno
import gc
import io
import os
import signal
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from fds_core import engines
from fds_core.inputs import one_line
from fds_core.scenario import MAX_FILE_BYTES, Scenario

from . import classroom, viser_adapter
from .access import AccessFlags, AccessPolicy, Gate, _shown, is_wildcard
from .classroom import SettingError, TrustedProxies, address, startup_messages
from .serverlog import ServerLog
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


def _probe_addresses(host: str) -> list[str]:
    """Where a server on ``host`` would clash: loopback on both address families (both print as ``localhost``),
    every interface on both (``0.0.0.0`` and ``::`` overlap), another address as given."""
    name = host.strip().strip("[]")
    pairs = (("127.0.0.1", "::1"), ("0.0.0.0", "::"))
    if name == "localhost":
        return list(pairs[0])
    for pair in pairs:
        if name in pair:
            return [name, *(a for a in pair if a != name)]
    return [name]


def _bind_probe(address: str, port: int) -> OSError | None:
    family = socket.AF_INET6 if ":" in address else socket.AF_INET
    try:
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if family == socket.AF_INET6:
                s.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
            s.bind((address, port))
    except OSError as e:
        return e
    return None


def check_port_free(host: str, port: int) -> None:
    """Raise :class:`PortInUse` if ``host:port`` cannot be bound right now, or if a server on the other address
    family holds the port where a browser would reach it under the same name (``localhost:PORT`` is both
    127.0.0.1 and ::1)."""
    first, *others = _probe_addresses(host)
    error = _bind_probe(first, port)
    if error is not None:
        raise PortInUse(f"port {port} on {host} is in use ({error.strerror}); pick another with --port")
    for other in others:
        error = _bind_probe(other, port)
        if error is not None and error.errno == errno.EADDRINUSE:  # no IPv6 at all is not a clash
            raise PortInUse(
                f"port {port} is in use on {other}, which browsers reach under the same name; pick another with --port"
            )


#: Seconds an upload may go without a part before it is dropped.
UPLOAD_STALL_SECONDS = 30.0
#: How often the server sweeps stalled uploads and writes the log's held-back counts.
HOUSEKEEPING_SECONDS = 1.0
KIND_STALLED = "uploads dropped for stalling"
KIND_OVERSIZE = "uploads refused for their size"
KIND_FULL = "tabs told the server is full"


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
        ``host`` is beyond loopback); ``log``: where the server's log lines go (default stderr), bounded by
        :class:`app.serverlog.ServerLog` (refusals and client faults counted by kind, sessions opened and
        closed one line each); ``proxies``: whose ``X-Forwarded-For`` names the client in those lines."""
        check_port_free(host, port)
        _limit_arenas()
        # Load the planner's kernel from numba's cache before the page is served (not beside the first tab), or,
        # on an empty cache, compile it in a child process while the first tabs plan with numpy.
        engines.load_for_serving()
        self.scenario = scenario
        self.max_sessions = max_sessions
        self.access = access or AccessPolicy.build(host, port)
        self.gate = Gate(self.access, log=log)
        self.limits = viser_adapter.Limits(log=self._note, bad_message=self._bad_message)
        self.classroom = classroom.Classroom(self, scenario, log, proxies)
        with _quiet_stdout():  # viser's own banner names localhost:PORT without the token: ours says it right
            self.server = viser_adapter.start_server(
                host,
                port,
                self.classroom.guard,
                limits=self.limits,
                rewrite=self.classroom.page,
                label="FDS Planner",
                verbose=False,
            )
        if self.server.get_port() != port:  # lost a race for the port after our check
            self.server.stop()
            raise PortInUse(f"port {port} on {host} is in use; pick another with --port")
        self.host, self.port = host, port
        self.server.gui.configure_theme(show_share_button=False, dark_mode=False, control_width="large")
        self.server.scene.set_up_direction("+z")
        # No shadow maps: nothing here casts a shadow anyone sees (the landscape neither casts nor takes one,
        # and viser's grid lies under it), yet in software WebGL each frame's shadow pass and the shadowed
        # shaders cost a first tab ~0.5 s of the browser's CPU (scripts/first_tab.py, variant noshadow).
        self.server.scene.configure_default_lights(True, cast_shadow=False)
        self.sessions: dict[int, Session] = {}
        self._starting: set[int] = set()  # clients whose session is being built
        self._gone: set[int] = set()  # ... and who left meanwhile
        self.waiting: dict[int, tuple[Any, Any]] = {}  # full-server tabs in line: client id -> (client, notice)
        self._upload_seen: dict[tuple[int, str], float] = {}  # (client, transfer) -> when its last part came
        self.upload_stall = UPLOAD_STALL_SECONDS
        self._stopped = False
        self._lock = threading.Lock()
        self._quit = threading.Event()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        self._cap_uploads()
        threading.Thread(target=self._housekeeping, name="server-housekeeping", daemon=True).start()
        self.classroom.start()

    @property
    def log(self) -> ServerLog:
        """The server's bounded log (the gate's: refusals and client faults share its per-minute budget)."""
        return self.gate.log

    def _note(self, kind: str, line: str) -> None:
        self.gate.log.note(kind, line)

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
            self._turn_away(client)
            return
        self._open_session(client)

    def _open_session(self, client: Any) -> None:
        """Build ``client``'s session (it is in ``_starting``) and keep it, unless the tab left meanwhile."""
        cid = client.client_id
        try:
            session = Session(client, self.scenario)
        except Exception:
            with self._lock:
                self._starting.discard(cid)
                stopping = self._stopped
            if stopping:  # the server stopped under the build (its event loop closed): nothing to tell anyone
                return
            raise
        with self._lock:
            self._starting.discard(cid)
            gone = cid in self._gone or self._stopped
            self._gone.discard(cid)
            if not gone:
                self.sessions[cid] = session
        if gone:  # the tab closed (or the server stopped) while its session was being built
            _close_in_background(session, cid)
            self._admit_waiting()
        else:
            self.classroom.opened(cid, session)

    def _turn_away(self, client: Any) -> None:
        """A tab over the session cap: told so, its messages no longer decoded, and in line for a freed slot
        (at most as many in line as there are sessions; past that, its connection is closed: try later)."""
        cid = client.client_id
        with self._lock:
            room = len(self.waiting) < max(self.max_sessions, 16)
        self._note(
            KIND_FULL,
            f"fds: server full ({self.max_sessions} sessions): refused a session for"
            f" {self.classroom.client_address(cid)}; the tab is {'in line' if room else 'closed'}",
        )
        if not room:
            viser_adapter.close_client(self.server, cid, "this server is full: try again later")
            return
        viser_adapter.mute(self.server, cid)
        notice = client.gui.add_markdown(
            f"**This server is full** ({self.max_sessions} sessions). Keep this tab open: it joins by itself"
            " as soon as a session ends (when another tab is closed)."
        )
        with self._lock:
            self.waiting[cid] = (client, notice)
        if self._stopped or cid not in self.server.get_clients():  # it left while it was being told
            self._leave_line(cid)
        else:
            self._admit_waiting()  # a slot may have freed while this tab was told

    def _leave_line(self, cid: int) -> None:
        with self._lock:
            self.waiting.pop(cid, None)

    def _admit_waiting(self) -> None:
        """Give a freed slot to the tab that has waited longest, if any (its session is built on a thread of its
        own: viser's callback pool must not wait for it)."""
        with self._lock:
            if self._stopped or not self.waiting or len(self.sessions) + len(self._starting) >= self.max_sessions:
                return
            cid = next(iter(self.waiting))
            client, notice = self.waiting.pop(cid)
            self._starting.add(cid)

        def admit() -> None:
            if self._stopped:  # the server stopped while this tab waited for its thread: nothing to build
                with self._lock:
                    self._starting.discard(cid)
                return
            viser_adapter.mute(self.server, cid, muted=False)
            try:
                notice.remove()
            except Exception:  # the tab left meanwhile: its session is dropped as it is built
                pass
            self._open_session(client)

        threading.Thread(target=admit, name=f"admit-{cid}", daemon=True).start()

    def _disconnect(self, client: Any) -> None:
        cid = client.client_id
        with self._lock:
            session = self.sessions.pop(cid, None)
            if session is None and cid in self._starting:
                self._gone.add(cid)
            self.waiting.pop(cid, None)
            for key in [k for k in self._upload_seen if k[0] == cid]:
                del self._upload_seen[key]
        if session is not None:
            self.classroom.closed(cid)
            # Not on viser's callback pool: a planner in a long iteration would hold a worker for seconds.
            _close_in_background(session, cid)
            self._admit_waiting()

    def _bad_message(self, client_id: int, line: str) -> None:
        """A message from ``client_id`` that viser could not use (an unknown property, text for a number): its
        session says so; nothing changed."""
        with self._lock:
            session = self.sessions.get(client_id)
        if session is not None:
            session._show_error(f"ignored a change the server cannot use: {line}")

    def _cap_uploads(self) -> None:
        """Uploads kept within bounds while they stream in, not once they are whole: per client, one upload in
        flight (a new one drops the one before), at most :data:`MAX_FILE_BYTES` announced or received, and
        none silent for :data:`UPLOAD_STALL_SECONDS`.

        viser buffers every part of an upload until the last arrives, however
        many the client announces.  These handlers see each start and part just
        before viser's own do: a transfer past a limit is dropped (viser then
        ignores its remaining parts) and the session shows why, as for any file
        that does not load.
        """

        def on_start(client_id: int, transfer_id: str) -> None:
            with self._lock:
                session = self.sessions.get(client_id)
                if session is not None:
                    self._upload_seen[(client_id, transfer_id)] = time.monotonic()
            if session is None:
                return
            for other in viser_adapter.uploads(session.gui):  # viser records this one after this handler
                if other != transfer_id:
                    viser_adapter.drop_upload(session.gui, other)

        def on_part(client_id: int, transfer_id: str, size: int) -> None:
            with self._lock:
                session = self.sessions.get(client_id)
            upload = viser_adapter.upload(session.gui, transfer_id) if session is not None else None
            if session is None or upload is None:
                return
            with self._lock:
                self._upload_seen[(client_id, transfer_id)] = time.monotonic()
            if max(upload.total_bytes, upload.received_bytes + size) > MAX_FILE_BYTES:
                self._drop_upload(
                    session, transfer_id, upload.filename, f"file is larger than {MAX_FILE_BYTES // 1000} kB"
                )

        viser_adapter.on_file_start(self.server, on_start)
        viser_adapter.on_file_part(self.server, on_part)

    def _drop_upload(self, session: Session, transfer_id: str, filename: str, why: str) -> None:
        viser_adapter.drop_upload(session.gui, transfer_id)
        with self._lock:
            self._upload_seen.pop((session.client.client_id, transfer_id), None)
        kind = KIND_STALLED if "stalled" in why else KIND_OVERSIZE
        self._note(kind, f"fds: client {session.client.client_id}: upload dropped: {why}")
        session._show_error(f"not loaded: {_safe_name(filename)}: {why}")

    def sweep_uploads(self, now: float | None = None) -> int:
        """Drop every upload that has stalled or announced more than the cap; how many were dropped."""
        now = time.monotonic() if now is None else now
        with self._lock:
            sessions = list(self.sessions.items())
        live = {(cid, tid) for cid, session in sessions for tid in viser_adapter.uploads(session.gui)}
        with self._lock:  # transfers that ended (loaded, dropped, or their tab gone) are forgotten
            for key in [k for k in self._upload_seen if k not in live]:
                del self._upload_seen[key]
        dropped = 0
        for cid, session in sessions:
            for tid in viser_adapter.uploads(session.gui):
                upload = viser_adapter.upload(session.gui, tid)
                with self._lock:
                    seen = self._upload_seen.setdefault((cid, tid), now)
                if upload is None:
                    continue
                if upload.total_bytes > MAX_FILE_BYTES:
                    self._drop_upload(session, tid, upload.filename, f"file is larger than {MAX_FILE_BYTES // 1000} kB")
                elif now - seen > self.upload_stall:
                    self._drop_upload(
                        session, tid, upload.filename, f"upload stalled ({self.upload_stall:g} s without data)"
                    )
                else:
                    continue
                dropped += 1
        return dropped

    def _housekeeping(self) -> None:
        while not self._quit.wait(HOUSEKEEPING_SECONDS):
            try:
                self.sweep_uploads()
                self.gate.log.flush()
            except Exception as e:  # keep sweeping; say what went wrong, once per kind and interval
                self._note("housekeeping faults", f"fds: housekeeping: {type(e).__name__}: {e}")

    def stop(self, timeout: float = 0.5) -> bool:
        """Close every session at once, wait at most ``timeout`` seconds for them, then stop the server.

        Returns True if every session's threads ended in time.  A planner
        still inside one long iteration ends on its own when that iteration
        does (its threads are daemons and publish nothing once closed).
        """
        self._quit.set()
        self.classroom.stop()
        with self._lock:
            self._stopped = True
            sessions = list(self.sessions.items())
            self.sessions.clear()
            self.waiting.clear()
        closers = [_close_in_background(s, cid) for cid, s in sessions]
        deadline = time.monotonic() + timeout
        for t in closers:
            t.join(max(0.0, deadline - time.monotonic()))
        self.server.stop()
        self.gate.log.flush()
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
        gc.collect()  # a session's fields and snapshots sit in reference cycles: free them before the trim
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
#: glibc's mallopt parameter for the number of malloc arenas.
_M_ARENA_MAX = -8


def _limit_arenas() -> None:
    """Two malloc arenas for the whole server (glibc's default: up to eight per core).  Each planning thread
    would otherwise get one of its own, and what a closed session freed stays scattered over them: after
    issue 22's F1 and F9 replays the server sat 150 MB above its idle figure (three F1 rounds in one process
    settled at 305, 376, 393 MB, idle 247), and with two arenas at 292, 306, 306 MB."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").mallopt(_M_ARENA_MAX, 2)
    except (OSError, AttributeError):  # not glibc: nothing to do
        pass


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


def port_setting(port: int | None) -> int:
    """The port: the flag's, else ``FDS_PORT``, else the default; ValueError naming the one that is wrong."""
    if port is None:
        env = os.environ.get("FDS_PORT")
        try:
            port = int(env) if env else DEFAULT_PORT
        except ValueError:
            raise ValueError(f"FDS_PORT: not a port number: {env!r}") from None
    if not 0 < port < 65536:
        raise ValueError(f"port: must be between 1 and 65535, not {port}")
    return port


#: The most sessions a server may be told to hold (each is two threads and a few MB).
MAX_SESSIONS_CAP = 10_000


def session_cap(value: str | None, field: str = "FDS_MAX_SESSIONS") -> int:
    """The session cap from its setting (unset or empty: the default); ValueError naming ``field`` otherwise."""
    if value is None or not value.strip():
        return DEFAULT_MAX_SESSIONS
    text = value.strip()
    if not text.isdigit() or len(text) > 6 or not 1 <= int(text) <= MAX_SESSIONS_CAP:
        raise ValueError(f"{field}: must be a whole number from 1 to {MAX_SESSIONS_CAP}, not {_shown(value)}")
    return int(text)


def classroom_settings(
    max_sessions: int | None, flags: AccessFlags, environ: Mapping[str, str]
) -> tuple[int, dict[str, str], str | None, TrustedProxies]:
    """The cap (``--max-sessions``, else ``FDS_MAX_SESSIONS``), the environment the access settings are read
    from (:func:`app.classroom.access_environment`: the token file made once), the address students open
    (``FDS_PUBLIC_URL``) and the trusted proxies (``FDS_TRUSTED_PROXIES``); a bad one raises
    :class:`SettingError` naming it."""
    try:
        if max_sessions is not None:
            cap = session_cap(str(max_sessions), "--max-sessions")
        else:
            cap = session_cap(environ.get("FDS_MAX_SESSIONS"))
    except ValueError as e:
        raise SettingError(str(e)) from None
    env = classroom.access_environment(flags.token, flags.token_file, flags.no_token, environ)
    return cap, env, classroom.public_url(env), TrustedProxies(env.get("FDS_TRUSTED_PROXIES", ""))


def serve(
    scenario: Scenario,
    host: str | None = None,
    port: int | None = None,
    *,
    token: str | None = None,
    no_token: bool = False,
    allow_origins: Sequence[str] = (),
    allow_hosts: Sequence[str] = (),
    token_file: str | None = None,
    max_sessions: int | None = None,
) -> int:
    """Run until interrupted (Ctrl-C or SIGTERM). Returns the exit status.

    ``token``, ``token_file``, ``no_token``, ``allow_origins`` and ``allow_hosts`` are the access flags; each
    falls back on its environment variable (``FDS_TOKEN``, ``FDS_TOKEN_FILE``, ``FDS_NO_TOKEN``,
    ``FDS_ALLOW_ORIGINS``, ``FDS_ALLOW_HOSTS``).  ``max_sessions`` falls back on ``FDS_MAX_SESSIONS``; the
    classroom's variables are read by :func:`classroom_settings`.
    """
    host = host or os.environ.get("FDS_HOST") or DEFAULT_HOST
    try:  # every setting checked before anything starts: one line naming the one that is wrong
        port = port_setting(port)
        flags = AccessFlags(token, no_token, tuple(allow_origins), tuple(allow_hosts), token_file)
        cap, access_env, public, proxies = classroom_settings(max_sessions, flags, os.environ)
        policy = AccessPolicy.from_settings(host, port, flags, access_env)
    except ValueError as e:  # AccessError and SettingError among them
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
        one_line(scenario.name), host, port, policy.token, public=public, lan=lan, container=classroom.in_container()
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
        # The kernel still loading in the background (the first tabs planned with numpy) would hold up teardown.
        done = _finish_callbacks(t + STOP_BUDGET) and closed and not engines.loading()
        print(f"FDS Planner stopped ({time.monotonic() - t:.1f} s)", flush=True)
    if not done:
        # Work for clients that are gone is still running: a callback (building a large scenario's GUI, say),
        # which the interpreter would wait for at exit, or a planner inside one long iteration, which would
        # hold up the interpreter's teardown.  Nothing is left to save: end the process now.
        sys.stderr.flush()
        os._exit(0)
    return 0
