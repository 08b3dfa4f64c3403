"""A class of simulated students against a running visualiser: sessions let in or refused, the time from an
edit to its converged plan, and the server's CPU and memory.

Each student is a real websocket client speaking viser's protocol (as :mod:`app.wsclient`), over loopback
only: it opens a session on the lesson's scenario (the server's ``--scenario``, the preset a class starts
from), then every ``--every`` seconds (with a random phase and ±20 % jitter, so edits do not come in step)
drags one obstacle as a hand does: ``--steps`` gizmo moves ``--step-ms`` apart, to a new spot near where it
was.  An edit counts as converged when, after the obstacle's new outline has arrived, the readout shows a
finished run (any status but "planning" or "paused"); its time is taken from the drag's last move.

    python scripts/classroom.py URL [--students 30] [--seconds 60] [--every 5] [--preset paper-static]
                                    [--pid PID ...] [--json]
    python scripts/classroom.py --serve [--max-sessions N] ...   (starts its own fds serve on loopback)

URL: the page's address as a student opens it (``http://127.0.0.1:8080/?token=...``), the proxy's for
replicas.  ``--pid``: the server processes whose CPU time and resident memory are sampled (a container's
``podman inspect --format {{.State.Pid}}``: its PID 1, whose threads include every session's planner).
Bounded: at most 100 students and 600 s; every wait has a deadline.  Exit status 1 when a student could
not connect at all (refusals are counted, not failures).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import msgspec
import numpy as np
import viser
import zstandard
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.wsclient import camera_message
from fds_core.scenario import load_scenario

MAX_STUDENTS = 100
MAX_SECONDS = 600.0
CONVERGE_TIMEOUT = 15.0
_STATUS = re.compile(r"\| status \| ([a-z _]+) \|")


def _buffers(raw: bytes, start: int, lengths: Sequence[int]) -> list[memoryview]:
    """The raw arrays after a message's msgpack part, each 8-byte aligned (viser's wire format)."""
    out, at, view = [], start, memoryview(raw)
    for n in lengths:
        at += (8 - at % 8) % 8
        out.append(view[at : at + n])
        at += n
    return out


def percentile(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


@dataclass
class Student:
    """One simulated student: its connection, what it has seen, and its edits' times."""

    index: int
    url: str
    cookie: str
    obstacle: int
    centre: tuple[float, float]
    radius: float
    ws: ClientConnection | None = None
    owner: str = ""
    refused: str = ""
    error: str = ""
    latencies: list[float] = field(default_factory=list)
    timeouts: int = 0
    outline: tuple[float, float] = (math.nan, math.nan)  # the dragged obstacle's outline's centre, as last drawn
    outline_at: float = 0.0  # ... and when it arrived
    target: tuple[float, float] = (math.nan, math.nan)  # where the last drag left the obstacle
    placed_at: float = 0.0  # when the outline at the target arrived
    finished: list[float] = field(default_factory=list)  # finished readouts after the outline at the target
    cond: threading.Condition = field(default_factory=threading.Condition)

    def connect(self) -> None:
        headers = {"Cookie": self.cookie} if self.cookie else {}
        try:
            self.ws = connect(
                self.url,
                subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
                additional_headers=headers,
                max_size=None,
                open_timeout=20,
            )
        except Exception as e:  # a refused handshake (403, 502) or no server
            self.refused = f"handshake: {e}"[:200]
            return
        threading.Thread(target=self._read, name=f"student-{self.index}", daemon=True).start()
        self.ws.send(camera_message(5.0 + self.index * 1e-3))

    def _read(self) -> None:
        assert self.ws is not None
        dz = zstandard.ZstdDecompressor()
        name = f"/obstacles/{self.obstacle}"
        try:
            for raw in self.ws:
                if not isinstance(raw, bytes) or len(raw) < 16:
                    continue
                n = int.from_bytes(raw[0:8], "little")
                c = int.from_bytes(raw[8:16], "little")
                batch = msgspec.msgpack.decode(dz.decompress(raw[16 : 16 + c], max_output_size=n))
                buffers = _buffers(raw, 16 + c, batch.get("binaryBufferLengths") or ())
                for m in batch.get("messages", ()):
                    self._seen(m, name, buffers)
        except Exception as e:
            if not self.error:
                self.error = f"{type(e).__name__}: {e}"[:200]

    def _seen(self, m: dict, name: str, buffers: list[memoryview]) -> None:
        now = time.monotonic()
        owner = m.get("owner")
        if not self.owner and isinstance(owner, str) and owner.isdigit():
            self.owner = owner
        if m.get("name") == name and m.get("type") == "SceneNodeUpdateMessage":
            points = (m.get("updates") or {}).get("points")
            if isinstance(points, dict) and "__binary_index" in points:
                xy = np.frombuffer(buffers[points["__binary_index"]], dtype=points["dtype"]).reshape(-1, 3)[:, :2]
                with self.cond:
                    self.outline = (float(xy[:, 0].mean()), float(xy[:, 1].mean()))
                    self.outline_at = now
            return
        text = (m.get("updates") or {}).get("_markdown") if m.get("type") == "GuiUpdateMessage" else None
        if isinstance(text, str):
            if "server is full" in text:
                self.refused = "the server is full"
            found = _STATUS.search(text)
            if found and found.group(1).strip() not in ("planning", "paused"):
                with self.cond:
                    if self.placed_at or self._at_target():
                        self.placed_at = self.placed_at or self.outline_at
                        self.finished.append(now)
                        self.cond.notify_all()

    def _at_target(self) -> bool:
        tol = 0.05 * self.radius
        return abs(self.outline[0] - self.target[0]) < tol and abs(self.outline[1] - self.target[1]) < tol

    def drag(self, rng: random.Random, steps: int, step_s: float) -> None:
        """One drag gesture to a new spot near the obstacle's home, then wait for its converged plan."""
        assert self.ws is not None
        a = rng.uniform(0, 2 * math.pi)
        x0, y0 = self.centre
        with self.cond:
            self.placed_at = 0.0
            self.finished.clear()
            self.target = (x0 + self.radius * math.cos(a), y0 + self.radius * math.sin(a))
        last = 0.0
        for k in range(1, steps + 1):
            r = self.radius * k / steps
            msg = {
                "type": "TransformControlsUpdateMessage",
                "name": f"/gizmos/obstacle-{self.obstacle}",
                "wxyz": [1.0, 0.0, 0.0, 0.0],
                "position": [x0 + r * math.cos(a), y0 + r * math.sin(a), 0.0],
                "owner": self.owner,
            }
            self.ws.send(msgspec.msgpack.encode(msg))
            last = time.monotonic()
            if k < steps:
                time.sleep(step_s)
        deadline = last + CONVERGE_TIMEOUT
        with self.cond:
            while True:
                # the first finished run shown after the obstacle was drawn where the drag left it
                if self.finished:
                    self.latencies.append(self.finished[0] - last)
                    return
                left = deadline - time.monotonic()
                if left <= 0:
                    self.timeouts += 1
                    return
                self.cond.wait(left)

    def close(self) -> None:
        if self.ws is not None:
            try:
                self.ws.close()
            except Exception:
                pass


# -- the server's CPU and memory ----------------------------------------------------------------------------


def _cpu_seconds(pid: int) -> float:
    parts = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(parts[11]) + int(parts[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class Sampler:
    """CPU (cores busy, on average over the run) and peak resident memory of each process given."""

    def __init__(self, pids: list[int]) -> None:
        self.pids = pids
        self.peak = dict.fromkeys(pids, 0.0)
        self.idle = {p: _rss_mb(p) for p in pids}
        self.cpu0 = {p: _cpu_seconds(p) for p in pids}
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.5):
            for p in self.pids:
                try:
                    self.peak[p] = max(self.peak[p], _rss_mb(p))
                except OSError:
                    pass

    def stop(self) -> dict[int, dict[str, float]]:
        self._stop.set()
        self._thread.join(2)
        wall = time.monotonic() - self.t0
        out = {}
        for p in self.pids:
            try:
                cores = (_cpu_seconds(p) - self.cpu0[p]) / wall
            except OSError:
                cores = float("nan")
            out[p] = {"cores": cores, "rss_peak_mb": self.peak[p], "rss_idle_mb": self.idle[p]}
        return out


# -- the class -------------------------------------------------------------------------------------------------


def ws_url(page: str) -> tuple[str, str]:
    """The websocket address for a page address (viser's client: the page's path, without its trailing slash
    and query), with the token in the query when the page's address has one."""
    parts = urlsplit(page)
    scheme = "wss" if parts.scheme == "https" else "ws"
    path = parts.path.rstrip("/")
    token = parse_qs(parts.query).get("token", [""])[-1]
    return f"{scheme}://{parts.netloc}{path}" + (f"/?token={token}" if token else ""), token


def run_class(args: argparse.Namespace, url: str, pids: list[int]) -> dict:
    sc = load_scenario(args.preset)
    address, _ = ws_url(url)
    size = sc.bounds.size
    students = []
    for i in range(args.students):
        ob = i % len(sc.obstacles)
        route = f"fds_replica=student-{args.seed}-{i}"  # as a browser keeps its replica (deploy/nginx.conf)
        students.append(Student(i, address, route, ob, sc.obstacles[ob].reference_point(), 0.04 * size))
    sampler = Sampler(pids) if pids else None
    t_start = time.monotonic()
    for s in students:  # a class arrives over a few seconds, not in one instant
        s.connect()
        time.sleep(args.arrival / max(1, len(students)))
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(not s.owner and not s.refused and s.ws is not None for s in students):
        time.sleep(0.1)
    served = [s for s in students if s.owner and not s.refused]
    end = time.monotonic() + args.seconds

    def pace(s: Student) -> None:
        r = random.Random(args.seed * 1000 + s.index)
        time.sleep(r.uniform(0, args.every))
        while time.monotonic() < end:
            t0 = time.monotonic()
            try:
                s.drag(r, args.steps, args.step_ms / 1000)
            except Exception as e:
                s.error = s.error or f"{type(e).__name__}: {e}"[:200]
                return
            wait = args.every * r.uniform(0.8, 1.2) - (time.monotonic() - t0)
            if wait > 0 and time.monotonic() + wait < end:
                time.sleep(wait)
            elif wait > 0:
                return

    threads = [threading.Thread(target=pace, args=(s,), daemon=True) for s in served]
    for t in threads:
        t.start()
    for t in threads:
        t.join(args.seconds + CONVERGE_TIMEOUT + 10)
    resources = sampler.stop() if sampler else {}
    for s in students:
        s.close()
    lat = [x for s in served for x in s.latencies]
    return {
        "url": re.sub(r"token=[^&]+", "token=...", url),
        "preset": args.preset,
        "students": len(students),
        "served": len(served),
        "refused": sum(1 for s in students if s.refused),
        "refusals": sorted({s.refused for s in students if s.refused}),
        "errors": sorted({s.error for s in students if s.error})[:5],
        "seconds": round(time.monotonic() - t_start, 1),
        "every_s": args.every,
        "edits": len(lat),
        "timeouts": sum(s.timeouts for s in served),
        "p50_ms": round(percentile(lat, 0.5) * 1000, 1),
        "p95_ms": round(percentile(lat, 0.95) * 1000, 1),
        "max_ms": round(max(lat) * 1000, 1) if lat else float("nan"),
        "mean_ms": round(statistics.fmean(lat) * 1000, 1) if lat else float("nan"),
        "processes": {str(p): {k: round(v, 2) for k, v in r.items()} for p, r in resources.items()},
        "cores_total": round(sum(r["cores"] for r in resources.values()), 2) if resources else None,
    }


def report(r: dict) -> str:
    procs = "; ".join(
        f"pid {p}: {v['cores']:.2f} cores, RSS {v['rss_idle_mb']:.0f} -> {v['rss_peak_mb']:.0f} MB"
        for p, v in r["processes"].items()
    )
    return (
        f"classroom: {r['students']} students on {r['preset']} at {r['url']}, an edit every {r['every_s']:g} s each,"
        f" {r['seconds']:.0f} s\n"
        f"  served {r['served']}, refused {r['refused']} {r['refusals'] or ''}, errors {r['errors'] or 'none'}\n"
        f"  edits {r['edits']} (timed out {r['timeouts']}): edit -> converged p50 {r['p50_ms']:.0f} ms,"
        f" p95 {r['p95_ms']:.0f} ms, max {r['max_ms']:.0f} ms\n"
        f"  server: {procs or 'not sampled (no --pid)'}"
    )


def serve_locally(args: argparse.Namespace) -> tuple[subprocess.Popen[str], str]:
    """``fds serve`` on a free loopback port, for a run without a container; its URL once it answers."""
    import socket
    import urllib.request

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = [sys.executable, "-m", "fds_core.cli", "serve", "--port", str(port), "--scenario", args.preset]
    if args.max_sessions:
        cmd += ["--max-sessions", str(args.max_sessions)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)
    url = f"http://127.0.0.1:{port}/"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            urllib.request.urlopen(url + "healthz", timeout=2).read()
            return proc, url
        except OSError:
            time.sleep(0.2)
    proc.kill()
    raise SystemExit("classroom: the local server did not answer within 60 s")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="classroom.py", description=__doc__.split("\n\n")[0])
    p.add_argument("url", nargs="?", help="the page's address, as a student opens it (with ?token=...)")
    p.add_argument("--serve", action="store_true", help="start fds serve on loopback and test that")
    p.add_argument("--max-sessions", type=int, help="with --serve: its --max-sessions")
    p.add_argument("--students", type=int, default=30)
    p.add_argument("--seconds", type=float, default=60.0, help="how long the class edits (after arriving)")
    p.add_argument("--every", type=float, default=5.0, help="seconds between a student's edits")
    p.add_argument("--steps", type=int, default=4, help="gizmo moves per drag")
    p.add_argument("--step-ms", type=float, default=80.0, help="milliseconds between a drag's moves")
    p.add_argument("--arrival", type=float, default=5.0, help="seconds over which the class connects")
    p.add_argument("--preset", default="paper-static", help="the server's scenario (the obstacles dragged)")
    p.add_argument("--pid", type=int, action="append", default=[], help="a server process to sample")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if not 1 <= args.students <= MAX_STUDENTS:
        p.error(f"--students: between 1 and {MAX_STUDENTS}")
    if not 1 <= args.seconds <= MAX_SECONDS:
        p.error(f"--seconds: between 1 and {MAX_SECONDS:g}")
    if (args.url is None) == (not args.serve):
        p.error("give the page's URL or --serve (one of them)")
    proc = None
    url = args.url
    if args.serve:
        proc, url = serve_locally(args)
        args.pid.append(proc.pid)
    host = urlsplit(url).hostname or ""
    if host not in ("127.0.0.1", "localhost", "::1"):
        p.error(f"loopback only: {host!r} is not this machine's loopback")
    try:
        r = run_class(args, url, args.pid)
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(30)
    print(json.dumps(r) if args.json else report(r), flush=True)
    return 1 if r["served"] + r["refused"] < r["students"] else 0


if __name__ == "__main__":
    sys.exit(main())
