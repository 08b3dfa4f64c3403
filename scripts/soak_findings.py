"""Issue 22's findings replayed against a running server on loopback, each bounded, while another client works.

For each finding: what was sent, the server process's peak and settled resident memory, another client's
``GET /`` median and the time its plan on ``paper-static`` takes after a drag (median and worst), the log lines
the finding produced (and their most in any minute), and tracebacks written.  The CLI's bad inputs are run as
subprocesses and their exit statuses counted.  The server here is in this process (the script's clients too),
so its memory figures include the clients'.  F1 and F9 (the surface's memory, a plan's CPU time) are
replayed by :mod:`soak_heavy` on the same server, under the same probe.  ``only`` (``--replay F1,F9,CLI``)
replays some of them.

``python scripts/soak.py --findings`` runs this alone; ``python scripts/soak_findings.py`` too.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgspec

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from support import free_port, wait_for  # noqa: E402

from app.server import App, PortInUse, check_port_free  # noqa: E402
from app.session import Session  # noqa: E402
from app.wsclient import RawClient, camera_message  # noqa: E402
from fds_core.scenario import load_scenario  # noqa: E402


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def encode(message: object) -> bytes:
    return msgspec.msgpack.encode(message)


class StderrCount(io.TextIOBase):
    """sys.stderr, passed through, with the tracebacks written to it counted."""

    def __init__(self, inner: Any) -> None:
        self.inner, self.tracebacks = inner, 0

    def write(self, s: str) -> int:
        self.tracebacks += s.count("Traceback (most recent call last)")
        return int(self.inner.write(s))

    def flush(self) -> None:
        self.inner.flush()


class Probe:
    """Another client, working while a finding is replayed: GET / every 0.2 s, a drag and its plan every 2 s."""

    def __init__(self, app: App, session: Session, client: RawClient, drags: Iterator[int]) -> None:
        self.app, self.session, self.client, self._drags = app, session, client, drags
        self.get_ms: list[float] = []
        self.plan_ms: list[float] = []
        self.failures: list[str] = []
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._gets, self._plans)]

    def __enter__(self) -> Probe:
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(30)

    def _gets(self) -> None:
        while not self._stop.wait(0.2):
            t = time.monotonic()
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.app.port}/", timeout=10) as r:
                    r.read()
                self.get_ms.append((time.monotonic() - t) * 1000)
            except Exception as e:
                self.failures.append(f"GET: {e!r}")

    def _plans(self) -> None:
        s = self.session
        while not self._stop.wait(2.0):
            x, y = 3.0 + 0.2 * (next(self._drags) % 5), 6.0  # never where the last drag left it
            t = time.monotonic()
            self.client.send_raw(
                encode(
                    {
                        "type": "TransformControlsUpdateMessage",
                        "name": "/gizmos/obstacle-0",
                        "wxyz": [1.0, 0.0, 0.0, 0.0],
                        "position": [x, y, 0.0],
                        "owner": str(s.client.client_id),
                    }
                )
            )

            def planned(x: float = x, y: float = y) -> bool:
                snap = s.latest
                moved = getattr(s.scenario.obstacles[0], "center", None) == (x, y)
                return moved and snap is not None and snap.done and snap.scenario == s.scenario

            if wait_for(planned, 30, interval=0.005):
                self.plan_ms.append((time.monotonic() - t) * 1000)
            else:
                self.failures.append("plan: not done in 30 s")


class Findings:
    def __init__(
        self, scenario: str = "paper-static", only: set[str] | None = None, heavy_budget: float = 10.0
    ) -> None:
        self.only = only
        self.heavy_budget = heavy_budget
        self.logs: list[tuple[float, str]] = []
        self.app = App(
            load_scenario(scenario),
            "127.0.0.1",
            free_port(),
            max_sessions=3,
            log=lambda line: self.logs.append((time.monotonic(), line)),
        )
        self.port = self.app.port
        self.rows: list[dict[str, Any]] = []
        self.failures: list[str] = []
        self.err = StderrCount(sys.stderr)
        self.known: set[int] = set()
        self.drags = itertools.count(1)

    def session_of_new_client(self, c: RawClient) -> Session:
        found: list[Session] = []

        def appeared() -> bool:
            with self.app._lock:
                found[:] = [s for cid, s in self.app.sessions.items() if cid not in self.known]
            return len(found) == 1

        if not wait_for(appeared, 30):
            raise RuntimeError("a client got no session")
        self.known.add(found[0].client.client_id)
        return found[0]

    def replay(self, name: str, sent: str, action: Callable[[], str]) -> None:
        """Run ``action`` (which returns what happened) under the probe and sample memory meanwhile."""
        if not self.wanted(name):
            return
        peak = [rss_mb()]
        stop = threading.Event()

        def sample() -> None:
            while not stop.wait(0.05):
                peak[0] = max(peak[0], rss_mb())

        sampler = threading.Thread(target=sample, daemon=True)
        n_logs, tb0, t0 = len(self.logs), self.err.tracebacks, time.monotonic()
        sampler.start()
        with Probe(self.app, self.probe_session, self.probe_client, self.drags) as probe:
            try:
                outcome = action()
            except Exception as e:  # a replay that fails is a failure of the soak, not of the script
                outcome = f"FAILED: {e!r}"
                self.failures.append(f"{name}: {e!r}")
            probe_wait = time.monotonic() + 2.5  # at least one plan measured during each finding
            while not probe.plan_ms and time.monotonic() < probe_wait:
                time.sleep(0.1)
        stop.set()
        sampler.join()
        self.app.log.flush()
        lines = [t for t, _ in self.logs[n_logs:]]
        per_min = max((sum(1 for u in lines if t <= u < t + 60) for t in lines), default=0)
        self.failures += [f"{name}: {f}" for f in probe.failures]
        self.rows.append(
            dict(
                finding=name,
                sent=sent,
                seconds=time.monotonic() - t0,
                peak=peak[0],
                after=rss_mb(),
                get=statistics.median(probe.get_ms) if probe.get_ms else float("nan"),
                plan=statistics.median(probe.plan_ms) if probe.plan_ms else float("nan"),
                plan_max=max(probe.plan_ms, default=float("nan")),
                lines=len(lines),
                per_min=per_min,
                tracebacks=self.err.tracebacks - tb0,
                outcome=outcome,
            )
        )
        print(_row(self.rows[-1]), flush=True)

    def wanted(self, name: str) -> bool:
        """Whether ``name`` ("F6/F8": either) is among the findings asked for."""
        return self.only is None or bool(self.only & set(name.split("/")))

    # -- the findings ----------------------------------------------------------------------------------

    def f2_uploads(self) -> str:
        c = RawClient(self.port).connect()
        try:
            s = self.session_of_new_client(c)
            button = s.scenario_panel.upload._impl.uuid
            chunk = b" " * 495_000
            for i in range(1000):
                start = {"type": "FileTransferStartUpload", "source_component_uuid": button, "transfer_uuid": f"t{i}"}
                c.send_raw(
                    encode({**start, "filename": "a.json", "mime_type": "x", "part_count": 3, "size_bytes": 990_000})
                )
                for k in range(2):
                    part = {"type": "FileTransferPart", "source_component_uuid": button, "transfer_uuid": f"t{i}"}
                    c.send_raw(encode({**part, "part_index": k, "content": chunk}))
            states = s.gui._current_file_upload_states
            wait_for(lambda: list(states) == ["t999"], 60)
            held = sum(len(p) for st in list(states.values()) for p in list(st["parts"].values()))
            return f"{len(states)} transfer held, {held / 1e6:.2f} MB pending"
        finally:
            c.close()

    def f3_png(self) -> str:
        asked: list[tuple[int, int]] = []

        def on(messages: list[dict[str, Any]]) -> None:
            for m in messages:
                if m.get("type") == "GetRenderRequestMessage":
                    asked.append((m["width"], m["height"]))
                    payload = _png_header(60_000, 60_000) if len(asked) > 1 else _small_png()
                    c.send_raw(encode({"type": "GetRenderResponseMessage", "payload": payload, **_uuid(m)}))

        c = RawClient(self.port, on_messages=on)
        c.connect(send_camera=False)
        try:
            c.send_raw(camera_message(width=20_000, height=20_000))
            s = self.session_of_new_client(c)
            s._save_png()
            first = s.error or "saved"
            s._save_png()  # now answered with a PNG that declares 60,000 x 60,000 pixels
            return f"asked {asked}; first: {first}; second: {s.error}"
        finally:
            c.close()

    def _big_message(self, full: bool) -> int | None:
        c = RawClient(self.port).connect()
        try:
            if full:
                wait_for(lambda: len(self.app.waiting) >= 1, 20)
            else:
                self.session_of_new_client(c)
            try:
                c.send_raw(b"\x00" * (49 * 1024 * 1024))
            except Exception:  # the server may close before the whole message is written
                pass
            assert c.ws is not None
            ws = c.ws
            wait_for(lambda: ws.protocol.close_code is not None, 20)
            return ws.protocol.close_code
        finally:
            c.close()
            wait_for(lambda: not self.app.waiting and len(self.app.sessions) <= 1 + 2 * full, 20)

    def f4_messages(self) -> str:
        closes = [self._big_message(full=False) for _ in range(3)]
        fillers: list[RawClient] = []
        try:
            for _ in range(2):  # one at a time, so that each new session is known as its client's
                fillers.append(RawClient(self.port).connect())
                self.session_of_new_client(fillers[-1])  # then the server is full (3 sessions)
            closes += [self._big_message(full=True) for _ in range(3)]
        finally:
            for f in fillers:
                f.close()
        return f"close codes {closes} (1009: message too big)"

    def f6_hosts(self) -> str:
        t0, n = time.monotonic(), 0
        lock = threading.Lock()

        def flood(k: int) -> None:
            nonlocal n
            i = k
            while time.monotonic() - t0 < 20 and i < 40_000:
                with socket.create_connection(("127.0.0.1", self.port), timeout=5) as s:
                    s.sendall(f"GET / HTTP/1.1\r\nHost: rebind-{i}.example\r\nConnection: close\r\n\r\n".encode())
                    while s.recv(65536):
                        pass
                with lock:
                    n += 1
                i += 8

        threads = [threading.Thread(target=flood, args=(k,)) for k in range(8)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        return f"{n} requests with unique Hosts in {time.monotonic() - t0:.0f} s; {self.app.gate.refused} refused"

    def f6_frames(self) -> str:
        c = RawClient(self.port).connect()
        try:
            s = self.session_of_new_client(c)
            handle = s.planner_panel.controls["T"]
            for updates in ({"value": "abc"}, {"vaLue": 1.0}) * 100:
                c.send_raw(encode({"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": updates}))
            wait_for(lambda: "cannot use" in s.error, 10)
            shown = s.error
        finally:
            c.close()
        for _ in range(200):
            g = RawClient(self.port).connect(send_camera=False)
            g.send_raw(b"\xc1 garbage")
            wait_for(lambda g=g: g.ws is not None and g.ws.protocol.close_code is not None, 10)
            g.close()
        return f"200 bad GUI values (shown: {shown[:60]!r}) and 200 garbage frames"

    def f10_port(self) -> str:
        try:
            check_port_free("::1", self.port)
        except PortInUse as e:
            return f"a second server on ::1:{self.port}: refused ({e})"
        return f"a second server on ::1:{self.port} was NOT refused"

    # -- the command line's bad inputs ----------------------------------------------------------------

    def cli(self) -> list[tuple[str, int, str]]:
        tmp = Path(tempfile.mkdtemp(prefix="soak-"))
        fifo = tmp / "pipe.json"
        os.mkfifo(fifo)
        base = {"bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10}, "start": [0, 0], "goal": [10, 10]}
        files = {
            "digits.json": '{"bounds": {"xmin": 0, "xmax": 1' + "0" * 5000 + ', "ymin": 0, "ymax": 10}}',
            "tiny.json": json.dumps({**base, "bounds": {"xmin": 0, "xmax": 1e-300, "ymin": 0, "ymax": 1e-300}}),
            "rect.json": json.dumps(
                {**base, "obstacles": [{"type": "rectangle", "center": [5, 5], "size": [1e-17, 1]}]}
            ),
            "nodes.json": json.dumps({**base, "planner": {"nodes": "40"}}),
            "true.json": json.dumps({**base, "planner": {"nodes": True}}),
        }
        for name, text in files.items():
            (tmp / name).write_text(text)
        runs: list[tuple[str, list[str], dict[str, str]]] = [
            ("fds plan /dev/zero", ["plan", "/dev/zero"], {}),
            ("fds plan /dev/urandom", ["plan", "/dev/urandom"], {}),
            ("fds plan FIFO", ["plan", str(fifo)], {}),
            ("fds serve --scenario /dev/zero", ["serve", "--scenario", "/dev/zero"], {}),
            *((f"fds plan {n}", ["plan", str(tmp / n)], {}) for n in files),
            *((f"FDS_MAX_SESSIONS={v}", ["serve", "--port", "1"], {"FDS_MAX_SESSIONS": v}) for v in ("abc", "0", "-1")),
            ("fds serve --token-file /dev/zero", ["serve", "--token-file", "/dev/zero", "--port", "1"], {}),
        ]
        out = []
        for label, args, env in runs:
            try:
                p = subprocess.run(
                    [sys.executable, "-m", "fds_core.cli", *args],
                    capture_output=True,
                    text=True,
                    timeout=60,
                    env={**os.environ, **env},
                )
                out.append((label, p.returncode, p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""))
            except subprocess.TimeoutExpired:
                out.append((label, -1, "timed out after 60 s"))
        return out

    def run(self) -> int:
        sys.stderr = self.err
        try:
            self.probe_client = RawClient(self.port).connect()
            self.probe_session = self.session_of_new_client(self.probe_client)
            wait_for(lambda: self.probe_session.latest is not None and self.probe_session.latest.done, 120)
            time.sleep(1.0)
            idle = rss_mb()
            print(f"findings: server on loopback port {self.port}, 3 sessions at most; idle RSS {idle:.0f} MB")
            print(HEADER)
            self.replay("F2", "1,000 unfinished 990 kB uploads, one client", self.f2_uploads)
            self.replay("F3", "canvas 20000 x 20000, Save PNG twice (a small PNG, then a bomb)", self.f3_png)
            self.replay("F4", "six 49 MB messages, three of them from full tabs", self.f4_messages)
            self.replay("F6", "unique Hosts for 20 s (8 threads)", self.f6_hosts)
            self.replay("F6/F8", "200 bad GUI values, 200 garbage frames", self.f6_frames)
            self.replay("F10", "a second server on ::1, same port", self.f10_port)
            if self.wanted("F1") or self.wanted("F9"):
                from soak_heavy import Heavy

                Heavy(self, self.heavy_budget).run()
            self.probe_client.close()
            # Settled: every session closed, its planner threads ended and the heap trimmed (app.server's close-).
            wait_for(lambda: not self.app.sessions and not _session_threads(), 60)
            time.sleep(1.0)
            settled = rss_mb()
            print(f"after: RSS {settled:.0f} MB (idle {idle:.0f} MB)")
            cli = self.cli() if self.wanted("CLI") else []
            print("\n| command | exit | its one line |\n| --- | --- | --- |")
            for label, code, line in cli:
                print(f"| `{label}` | {code} | {line[:110]} |")
            internal = [label for label, code, _ in cli if code not in (2,)]
            if internal:
                self.failures.append(f"CLI inputs not exit 2: {internal}")
            for r in self.rows:
                if r["tracebacks"]:
                    self.failures.append(f"{r['finding']}: {r['tracebacks']} tracebacks")
            if settled - idle > 100:
                self.failures.append(f"RSS {settled - idle:.0f} MB above idle afterwards")
        finally:
            sys.stderr = self.err.inner
            self.app.stop()
        for f in self.failures:
            print(f"FAILED: {f}")
        return 1 if self.failures else 0


HEADER = (
    "| finding | sent | s | peak RSS MB | RSS after | other's GET ms | other's plan ms (max) | log lines (per min) |"
    " tracebacks | outcome |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
)


def _row(r: dict[str, Any]) -> str:
    return (
        f"| {r['finding']} | {r['sent']} | {r['seconds']:.0f} | {r['peak']:.0f} | {r['after']:.0f} | {r['get']:.0f} |"
        f" {r['plan']:.0f} ({r['plan_max']:.0f}) | {r['lines']} ({r['per_min']}) | {r['tracebacks']} |"
        f" {r['outcome'][:160]} |"
    )


def _session_threads() -> list[str]:
    """The threads of sessions still alive: planners, dynamic runs and the closers that trim the heap."""
    return [t.name for t in threading.enumerate() if t.name.split("-")[0] in ("replanner", "dynamic", "close")]


def _uuid(m: dict[str, Any]) -> dict[str, str]:
    return {"render_uuid": m["render_uuid"]}


def _small_png() -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGBA", (64, 64), (120, 160, 200, 255)).save(buf, format="PNG")
    return buf.getvalue()


def _png_header(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + chunk + struct.pack(">I", zlib.crc32(chunk))


def main() -> int:
    return Findings().run()


if __name__ == "__main__":
    sys.exit(main())
