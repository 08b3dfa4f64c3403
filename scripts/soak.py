"""A bounded soak of the visualiser's server: clients join and leave, obstacles are dragged, for a few minutes.

Runs an in-process server (loopback only) and real websocket clients (:class:`app.wsclient.RawClient`); every
drag is the message a browser sends while a gizmo moves.  Prints, every few seconds, the time, the clients
and sessions, the threads, the resident memory and the changes sent, then three measurements:

* held: ``--max-clients`` clients connecting at once, all served (their plans done), and the memory per session
  (this process's resident memory, which holds the clients too: an upper bound);
* absorbed: a burst of changes as fast as a client can send them, to one session and to ten, and how many per
  second end on the plan of the last;
* churn: ``--seconds`` of clients joining and leaving at random, each dragging its obstacle at up to 20 Hz;
* left: every client gone, and what remains (threads, memory).

Then, with ``--findings`` (or alone, with ``--only-findings``), issue 22's findings replayed against a
server of their own while another client works (:mod:`soak_findings`): its table gives each finding's peak
and settled memory, the other client's ``GET /`` and plan times, the log lines and tracebacks, and the exit
status of each of the command line's bad inputs.

F1 and F9 (a 580 kB upload's memory, a plan's CPU) are among them (:mod:`soak_heavy`); ``--replay F1,F9``
replays only those, ``--heavy-budget S`` the CPU time budget their scenarios ask for (0: none, the server's 60 s).

Usage: ``python scripts/soak.py [--seconds 120] [--max-clients 40] [--findings | --only-findings]``.  Bounded:
it stops by itself after ``--seconds`` plus the other phases (each with its own time limit) and exits 1 if
anything failed.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import threading
import time
import urllib.request
from pathlib import Path

import msgspec

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.server import App
from app.session import Session
from app.wsclient import RawClient, camera_message
from fds_core.scenario import load_scenario
from tests.support import free_port, wait_for


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def drag(session: Session, x: float, y: float) -> bytes:
    return msgspec.msgpack.encode(
        {
            "type": "TransformControlsUpdateMessage",
            "name": "/gizmos/obstacle-0",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [x, y, 0.0],
            "owner": str(session.client.client_id),
        }
    )


def session_threads() -> int:
    return sum(1 for t in threading.enumerate() if t.name.split("-")[0] in ("replanner", "dynamic", "close"))


def http_ms(port: int) -> float:
    t = time.monotonic()
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
        r.read()
        if r.status != 200:
            raise RuntimeError(f"HTTP {r.status}")
    return (time.monotonic() - t) * 1000.0


class Soak:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.rng = random.Random(args.seed)
        self.app = App(load_scenario(args.scenario), "127.0.0.1", free_port(), max_sessions=args.max_clients + 4)
        self.clients: list[tuple[RawClient, Session]] = []
        self.known: set[int] = set()
        self.sent = 0
        self.failures: list[str] = []
        b = self.app.scenario.bounds
        self.cx, self.cy = (b.xmin + b.xmax) / 2, (b.ymin + b.ymax) / 2
        self.r = 0.25 * b.size

    # -- clients --------------------------------------------------------------------------------------
    def join(self, n: int = 1) -> None:
        for _ in range(n):
            c = RawClient(self.app.port).connect()
            found: list[Session] = []

            def appeared(found: list[Session] = found) -> bool:
                with self.app._lock:
                    fresh = [s for cid, s in self.app.sessions.items() if cid not in self.known]
                found[:] = fresh
                return len(fresh) >= 1

            if not wait_for(appeared, 30):
                self.failures.append("a client got no session")
                c.close()
                continue
            s = found[0]
            self.known.add(s.client.client_id)
            self.clients.append((c, s))

    def leave(self, n: int = 1) -> None:
        for _ in range(min(n, len(self.clients))):
            c, _ = self.clients.pop(self.rng.randrange(len(self.clients)))
            c.close()

    def drag_all(self, t: float, fraction: float) -> None:
        for i, (c, s) in enumerate(self.clients):
            if self.rng.random() > fraction:
                continue
            a = t * 2.0 + i
            try:
                c.send_raw(drag(s, self.cx + self.r * math.cos(a), self.cy + self.r * math.sin(a)))
                self.sent += 1
            except Exception as e:  # a failure to send is a failure of the soak
                self.failures.append(f"send: {e!r}")

    def row(self, t: float, rate: float) -> None:
        try:
            ms = f"{http_ms(self.app.port):6.0f}"
        except Exception as e:
            self.failures.append(f"HTTP: {e!r}")
            ms = "  fail"
        print(
            f"{t:6.0f} {len(self.clients):7d} {len(self.app.sessions):8d} {threading.active_count():7d} "
            f"{session_threads():8d} {rss_mb():7.0f} {self.sent:8d} {rate:8.0f} {ms}",
            flush=True,
        )

    # -- phases ---------------------------------------------------------------------------------------
    def churn(self) -> None:
        """Clients join and leave at random, each dragging its obstacle at up to 20 Hz, for --seconds."""
        t0 = time.monotonic()
        next_row, last_sent, last_t = t0, self.sent, t0
        ticks = 0
        while (now := time.monotonic()) - t0 < self.args.seconds and ticks < 100_000:
            ticks += 1
            if self.rng.random() < 0.1:  # ~2 joins or leaves a second
                lo, hi = 2, self.args.churn_clients
                if len(self.clients) < lo or (len(self.clients) < hi and self.rng.random() < 0.5):
                    self.join()
                else:
                    self.leave()
            self.drag_all(now - t0, fraction=1.0)
            if now >= next_row:
                rate = (self.sent - last_sent) / max(now - last_t, 1e-9)
                self.row(now - self.start, rate)
                next_row, last_sent, last_t = now + self.args.interval, self.sent, now
            time.sleep(0.05)
        self.leave(len(self.clients))
        if not wait_for(lambda: not self.app.sessions, 30):
            self.failures.append(f"{len(self.app.sessions)} sessions left after the churn")

    def hold(self) -> tuple[int, float, float]:
        """--max-clients clients connecting at once: all served?  Returns (held, seconds to serve, MB per session)."""
        wait_for(lambda: session_threads() == 0, 30)
        base = rss_mb()
        n = self.args.max_clients
        conns: list[RawClient | None] = [None] * n
        t0 = time.monotonic()

        def connect(i: int) -> None:
            try:
                conns[i] = RawClient(self.app.port).connect()
            except Exception as e:
                self.failures.append(f"connect: {e!r}")

        threads = [threading.Thread(target=connect, args=(i,)) for i in range(n)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        clients = [c for c in conns if c is not None]
        ok = wait_for(lambda: len(self.app.sessions) >= n + len(self.clients), 60)
        sessions = [s for cid, s in list(self.app.sessions.items()) if cid not in self.known]
        ok = ok and wait_for(lambda: all(s.latest is not None and s.latest.done for s in sessions), 90)
        served = time.monotonic() - t0
        held = sum(1 for s in sessions if s.latest is not None and s.latest.done)
        if not ok or held != n:
            self.failures.append(f"held {held} of {n}")
        per = (rss_mb() - base) / max(held, 1)
        # Which session is whose: each client moves its camera to its own place, and the server sees it.
        for i, c in enumerate(clients):
            c.send_raw(camera_message(1000.0 + i))
        wait_for(lambda: all(s.client.camera.position[0] >= 1000.0 for s in sessions), 30)
        by_place = {round(float(s.client.camera.position[0])) - 1000: s for s in sessions}
        for i, c in enumerate(clients):
            if i in by_place:
                self.clients.append((c, by_place[i]))
                self.known.add(by_place[i].client.client_id)
            else:
                self.failures.append(f"client {i}: no session seen")
                c.close()
        self.row(time.monotonic() - self.start, 0.0)
        return held, served, per

    def absorb(self, sessions: int, per_session: int) -> float:
        """Each of ``sessions`` clients sends ``per_session`` drags as fast as it can; changes/s to the last plan."""
        chosen = self.clients[:sessions]
        finals = {}
        t0 = time.monotonic()
        for k in range(per_session):
            for i, (c, s) in enumerate(chosen):
                a = 2 * math.pi * (k + 1) / per_session + i
                x, y = round(self.cx + self.r * math.cos(a), 6), round(self.cy + self.r * math.sin(a), 6)
                c.send_raw(drag(s, x, y))
                finals[s.client.client_id] = (x, y)
        self.sent += sessions * per_session

        def landed() -> bool:
            for _, s in chosen:
                snap = s.latest
                ob = s.scenario.obstacles[0]
                if not (snap is not None and snap.done and snap.scenario == s.scenario):
                    return False
                if getattr(ob, "center", None) != finals[s.client.client_id]:
                    return False
            return True

        if not wait_for(landed, 120):
            self.failures.append(f"a burst to {sessions} sessions did not end on the last change")
        return sessions * per_session / (time.monotonic() - t0)

    def run(self) -> int:
        a = self.args
        print(f"soak: {a.max_clients} clients at once, bursts of changes, {a.seconds:.0f} s of churn")
        print(f"scenario {a.scenario}, loopback port {self.app.port}, churn 2-{a.churn_clients} clients")
        # Warm up: the planner's first run (imports, compilation) is not a session's cost.
        self.join()
        wait_for(lambda: all(s.latest is not None and s.latest.done for _, s in self.clients), 60)
        self.leave(1)
        wait_for(lambda: not self.app.sessions and session_threads() == 0, 30)
        base_rss, base_threads = rss_mb(), threading.active_count()
        print(f"baseline: RSS {base_rss:.0f} MB, {base_threads} threads")
        print("  time clients sessions threads sess-thr  RSS MB  changes  per sec  GET ms")
        self.start = time.monotonic()
        held, served, per = self.hold()
        rate1 = self.absorb(1, 2000)
        rate10 = self.absorb(min(10, len(self.clients)), 200)
        self.leave(len(self.clients))
        wait_for(lambda: not self.app.sessions and session_threads() == 0, 60)
        time.sleep(1.0)
        after_hold = rss_mb()
        self.row(time.monotonic() - self.start, 0.0)
        self.churn()
        gone = wait_for(lambda: not self.app.sessions and session_threads() == 0, 60)
        time.sleep(1.0)
        final_rss, final_threads = rss_mb(), threading.active_count()
        self.row(time.monotonic() - self.start, 0.0)
        self.app.stop()
        if not gone:
            self.failures.append(f"after all left: {len(self.app.sessions)} sessions, {session_threads()} threads")
        print()
        print(f"held:     {held} clients at once, all planned in {served:.1f} s; {per:.1f} MB per session")
        print(f"absorbed: {rate1:.0f} changes/s into one session, {rate10:.0f} changes/s across ten")
        print(
            f"left:     RSS {base_rss:.0f} MB at start, {after_hold:.0f} MB once the {held} had left, "
            f"{final_rss:.0f} MB after {len(self.known)} sessions in all; threads {base_threads} -> {final_threads} "
            f"(viser's idle callback pool); {self.sent} changes in all"
        )
        for f in self.failures[:20]:
            print(f"FAILED: {f}")
        return 1 if self.failures else 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=120.0, help="length of the join/leave/drag churn")
    p.add_argument("--churn-clients", type=int, default=16, help="at most this many clients during the churn")
    p.add_argument("--max-clients", type=int, default=40, help="clients held at once after the churn")
    p.add_argument("--interval", type=float, default=10.0, help="seconds between rows")
    p.add_argument("--scenario", default="paper-static")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--findings", action="store_true", help="then replay issue 22's findings (scripts/soak_findings.py)")
    p.add_argument("--only-findings", action="store_true", help="only replay the findings")
    p.add_argument("--replay", default="", help="the findings to replay, e.g. F1,F9 (also CLI); default: all")
    p.add_argument(
        "--heavy-budget", type=float, default=10.0, help="F1/F9's scenarios ask this CPU time budget (0: none)"
    )
    args = p.parse_args(argv)
    if not 0 < args.seconds <= 3600:
        p.error("--seconds: between 0 and 3600")
    status = 0 if args.only_findings else Soak(args).run()
    if args.findings or args.only_findings:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from soak_findings import Findings

        print()
        only = {w.strip().upper() for w in args.replay.split(",") if w.strip()} or None
        status = max(status, Findings(args.scenario, only, args.heavy_budget).run())
    return status


if __name__ == "__main__":
    sys.exit(main())
