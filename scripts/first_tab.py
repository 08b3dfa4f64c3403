"""The first tab after a fresh install, as a newcomer meets it: the time from opening the page in Chromium to
the finished plan drawn (issue 23, item 2).

Each run starts ``fds serve`` (this checkout's, on a free loopback port) with an empty ``NUMBA_CACHE_DIR``,
as after ``pip install``: the first tab plans with numpy while the kernel compiles in the background
(``--warm``: after each such start, one on numba's own cache beside the kernel's source, for comparison).
Once the server prints its address, a headless Chromium (already running, as a newcomer's browser is) opens
the page.  A script put in the page before viser's takes the page's own clock (from the navigation's start)
at: the HTML parsed, the page loaded, viser's canvas made, its websocket connected, the readouts shown, the
loading note shown, the readouts' status no longer "planning" (the finished plan: its path comes in the same
update), and the second animation frame after that (**painted**, the figure).  Then screenshots of the
scene (the control panel cropped off) confirm the path's orange line is on screen (at least ``MIN_PIXELS``
pixels within 40 of ``PATH_LINE_RGB``); a screenshot of the WebGL page takes tens of seconds on a loaded
machine, so it checks, and does not time (``--no-screenshot`` skips it).  The server is stopped after each run
(its compile with it).  Each run also gives the CPU seconds Chromium's processes and the server spent from
opening the page to the painted plan (``cpu_s_to_painted``).  Before each run, ``probe_ms``: the CPU
milliseconds a fixed loop takes, how fast the machine runs then (the load average misses a busy host under this
virtual machine).

``--trace`` runs the server through ``scripts/first_tab_trace.py`` and adds ``breakdown``: the page's own
timing (the HTML's request and response, its long tasks per phase, each message batch its worker hands over,
the frames after the paint) beside the server's (the page served, the websocket's handshake, the session
built, the first plan and its snapshots, every window of messages sent with each message's type and size), on
one clock.  ``--variant NAME`` (repeatable) interleaves runs of the server changed by ``FDS_FIRST_TAB_EXPERIMENT``
with runs of it as it is: ``before`` is the first tab as served before it was timed step by step;
``nosession`` is viser's page alone, timed to its websocket's connection (``cpu_s_to_painted`` then counts to
that moment) and its CPU in the 3 s after (``cpu_s_idle_after``).

    python scripts/first_tab.py [--runs 3] [--warm] [--json] [--trace] [--variant before] [--no-screenshot]

Needs Debian's Chromium (``/usr/bin/chromium``) and Playwright's Python package; never ``playwright install``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.colours import PATH_LINE_RGB  # noqa: E402
from app.session import LOADING_NOTE  # noqa: E402

W, H = 1280, 800
PANEL = 420  # the control panel's width on the right, cropped off: its legend has a swatch in the path's colour
MIN_PIXELS = 150
TIMEOUT = 120.0

#: Put in the page before viser's own script: the page's own clock (ms from the navigation's start) at the
#: moments the page first shows the readouts, the loading note, and a finished plan's status.
MARKS = """(() => {
  const marks = {
    html: null, scripts: null, connected: null, canvas: null, readouts: null, loading: null, done: null,
    painted: null, status: "", batches: [], frames: [],
  };
  window.__fdsFirstTab = marks;
  document.addEventListener("readystatechange", () => {
    if (document.readyState === "interactive" && marks.html === null) marks.html = performance.now();
  });
  window.addEventListener("load", () => (marks.scripts = performance.now()));
  const Native = window.Worker;  // viser's client talks to its server from a Web Worker
  if (typeof Native === "function") {
    const Wrapped = function (url, options) {
      const w = new Native(url, options);
      w.addEventListener("message", (e) => {
        if (e.data && e.data.type === "connected" && marks.connected === null) marks.connected = performance.now();
        if (e.data && e.data.type === "message_batch" && marks.batches.length < 400) {
          const msgs = e.data.messages || [];
          const names = msgs.map((m) => m.name || "").filter((n) => n === "/surface" || n === "/path/line");
          marks.batches.push([performance.now(), msgs.length, names]);
        }
      });
      return w;
    };
    Wrapped.prototype = Native.prototype;
    window.Worker = Wrapped;
  }
  const frame = (t) => {  // every animation frame's time, until a few seconds after the plan is painted
    if (marks.frames.length < 3000) marks.frames.push(t);
    requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
  marks.longtasks = [];
  try {  // the page's main thread busy for 50 ms or more at a time: [start, duration]
    new PerformanceObserver((list) => {
      for (const e of list.getEntries()) {
        if (marks.longtasks.length < 2000) marks.longtasks.push([e.startTime, e.duration]);
      }
    }).observe({ type: "longtask", buffered: true });
  } catch (e) {}
  const look = () => {
    const cells = Array.from(document.querySelectorAll("td"));
    const i = cells.findIndex((td) => td.textContent.trim() === "status");
    const now = performance.now();
    if (marks.canvas === null && document.querySelector("canvas")) marks.canvas = now;
    if (i >= 0 && i + 1 < cells.length) {
      const status = cells[i + 1].textContent.trim();
      if (marks.readouts === null) marks.readouts = now;
      if (marks.done === null && status && status !== "planning" && status !== "paused") {
        marks.done = now;
        marks.status = status;
        // The next frame drawn after it (the path came in the same update as its readouts).
        requestAnimationFrame(() => requestAnimationFrame(() => (marks.painted = performance.now())));
      }
    }
    if (marks.loading === null && document.body && document.body.innerText.includes(%s)) marks.loading = now;
  };
  new MutationObserver(look).observe(document, { childList: true, subtree: true, characterData: true });
})();"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(
    cache: Path | None, trace: Path | None = None, extra_env: dict[str, str] | None = None
) -> tuple[subprocess.Popen[str], str, float]:
    """``fds serve`` on the numba cache ``cache`` (None: numba's own, beside the kernel's source); its process,
    its address, and seconds until it printed it.  ``trace``: through ``scripts/first_tab_trace.py``, its
    timeline written there."""
    drop = ("FDS_KERNEL", "FDS_TOKEN", "FDS_TOKEN_FILE", "NUMBA_CACHE_DIR")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    port = free_port()
    fds = Path(sys.executable).parent / "fds"
    cmd = [str(fds)] if fds.exists() else [sys.executable, "-m", "fds_core.cli"]
    if trace is not None:
        cmd = [sys.executable, str(ROOT / "scripts" / "first_tab_trace.py"), str(trace)]
    t0 = time.monotonic()
    env.update(extra_env or {})
    proc = subprocess.Popen(
        [*cmd, "serve", "--host", "127.0.0.1", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    ready = threading.Event()
    found: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            m = re.search(rf"https?://\S+:{port}\S*", line)
            if m and not found:
                found.append(m.group(0))
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(TIMEOUT):
        proc.kill()
        raise SystemExit(f"first_tab: fds serve printed no address within {TIMEOUT:.0f} s")
    return proc, found[0], time.monotonic() - t0


def cpu_seconds(server_pid: int) -> dict[str, float]:
    """CPU seconds (user + system) so far of this script's child processes, by kind: Chromium's by its
    ``--type`` (``renderer``: the page's JavaScript and layout; ``gpu-process``: its software WebGL), the
    server, and the server's own children (the kernel's compile)."""
    parent: dict[int, int] = {}
    ticks: dict[int, float] = {}
    kind: dict[int, str] = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ").split()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        pid = int(d)
        parent[pid] = int(fields[1])
        ticks[pid] = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        types = [c.decode(errors="replace")[7:] for c in cmd if c.startswith(b"--type=")]
        kind[pid] = f"chromium {types[0]}" if types else ("chromium" if cmd and b"chrom" in cmd[0] else "other")

    def under(pid: int, root: int) -> bool:
        while pid > 1:
            if pid == root:
                return True
            pid = parent.get(pid, 1)
        return False

    out: dict[str, float] = {}
    for pid, t in ticks.items():
        if pid == server_pid:
            k = "server"
        elif under(pid, server_pid):
            k = "server's children"
        elif under(pid, os.getpid()) and kind[pid].startswith("chromium"):
            k = kind[pid]
        else:
            continue
        out[k] = out.get(k, 0.0) + t
    return out


def path_pixels(png: bytes) -> int:
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(png)).convert("RGB"), dtype=np.int16)
    return int((np.abs(img - np.array(PATH_LINE_RGB)).max(axis=-1) < 40).sum())


def one_run(
    browser: Any, fresh: bool, trace: bool = False, screenshot: bool = True, env: dict[str, str] | None = None
) -> dict[str, Any]:
    """One start of the server (``fresh``: on an empty numba cache) and its first tab; ``trace``: the server's
    timeline too (:func:`breakdown`); ``screenshot``: check the path's line on a screenshot."""
    with tempfile.TemporaryDirectory(prefix="fds-first-tab-") as tmp:
        cache = Path(tmp) / "numba-cache"
        cache.mkdir()
        trace_file = Path(tmp) / "trace.jsonl" if trace else None
        proc, url, serve_s = start_server(cache if fresh else None, trace_file, env)
        ctx = browser.new_context(viewport={"width": W, "height": H})
        ctx.add_init_script(MARKS % json.dumps(LOADING_NOTE.split(":", 1)[0]))
        try:
            page = ctx.new_page()
            cpu0 = cpu_seconds(proc.pid)
            t0 = time.monotonic()
            page.goto(url, wait_until="commit")
            bare = "nosession" in (env or {}).get("FDS_FIRST_TAB_EXPERIMENT", "")  # viser's page alone: no plan
            step = "connected" if bare else "painted"
            done = f"() => window.__fdsFirstTab && window.__fdsFirstTab.{step} !== null"
            page.wait_for_function(done, timeout=TIMEOUT * 1000, polling=50)
            cpu1 = cpu_seconds(proc.pid)
            if trace or bare:
                time.sleep(FRAMES_AFTER_S)  # the frames drawn after it, to time one (viser's idle page: its cost)
            cpu_idle = cpu_seconds(proc.pid) if bare else cpu1
            screenshot = screenshot and not bare
            marks = page.evaluate("window.__fdsFirstTab")
            timing = page.evaluate(TIMING)
            # The path on screen: screenshots of the scene until its orange line shows.
            drawn, shots = None, []
            while screenshot and drawn is None and time.monotonic() - t0 < TIMEOUT:
                s0 = time.monotonic()
                clip = {"x": 0, "y": 0, "width": W - PANEL, "height": H}
                png = page.screenshot(clip=clip, timeout=TIMEOUT * 1000)  # slow on a loaded machine: software GL
                shots.append(time.monotonic() - s0)
                if path_pixels(png) >= MIN_PIXELS:
                    drawn = time.monotonic() - t0
            cached = any(cache.rglob("*.nbi")) if fresh else None
        finally:
            ctx.close()
            proc.terminate()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        events = [json.loads(line) for line in trace_file.read_text().splitlines()] if trace_file else []

    def s_(ms: float | None) -> float | None:
        return None if ms is None else ms / 1000

    out = {
        "fresh": fresh,
        "serve_s": serve_s,
        "html_s": s_(marks["html"]),
        "scripts_loaded_s": s_(marks["scripts"]),
        "canvas_s": s_(marks["canvas"]),
        "connected_s": s_(marks["connected"]),
        "readouts_s": s_(marks["readouts"]),
        "loading_note_s": s_(marks["loading"]),
        "plan_done_s": s_(marks["done"]),
        "painted_s": s_(marks["painted"]),
        "status": marks["status"],
        "path_on_screenshot_s": drawn,
        "screenshots": len(shots),
        "screenshot_s": statistics.median(shots) if shots else None,
        "kernel_compiled_by_then": cached,
        "cpu_s_to_painted": {k: round(v - cpu0.get(k, 0.0), 2) for k, v in sorted(cpu1.items())},
        "cpu_s_idle_after": {k: round(v - cpu1.get(k, 0.0), 2) for k, v in sorted(cpu_idle.items())} if bare else None,
    }
    if trace:
        out["breakdown"] = breakdown(marks, timing, events)
    return out


#: Seconds of animation frames recorded after the plan is painted (``--trace``), to time one frame.
FRAMES_AFTER_S = 3.0
#: The page's clock's origin and its navigation's timing (ms from the navigation's start).
TIMING = """(() => {
  const n = performance.getEntriesByType("navigation")[0] || {};
  const r = performance.getEntriesByType("resource").map((e) => [e.name.slice(-40), e.startTime, e.responseEnd,
    e.transferSize, e.decodedBodySize]);
  return {origin: performance.timeOrigin, requestStart: n.requestStart, responseStart: n.responseStart,
    responseEnd: n.responseEnd, domInteractive: n.domInteractive, loadEnd: n.loadEventEnd,
    transferSize: n.transferSize, decodedBodySize: n.decodedBodySize, resources: r};
})()"""


def breakdown(marks: dict[str, Any], timing: dict[str, Any], events: list[dict[str, Any]]) -> dict[str, Any]:
    """The first tab's time, step by step, in seconds from the navigation's start (the server's events put on
    the page's clock by the wall clock both share), and what the server sent until the plan was painted."""
    origin = timing["origin"] / 1000.0

    def at(name: str, pred: Callable[[dict[str, Any]], bool] = lambda e: True) -> float | None:
        got = [e["t"] - origin for e in events if e["event"] == name and pred(e)]
        return min(got) if got else None

    def ms(v: float | None) -> float | None:
        return None if v is None else v / 1000.0

    done_snap = at("snapshot:end", lambda e: e["done"])
    first_snap = at("snapshot:end")
    painted = ms(marks["painted"])
    sent = [e for e in events if e["event"] == "ws:window" and painted is not None and e["t"] - origin <= painted]
    by_type: dict[str, list[int]] = {}
    for w in sent:
        for m in w["messages"]:
            by_type.setdefault(m["type"], []).append(m["bytes"])
    frames = [t / 1000.0 for t in marks["frames"] if painted is not None and t / 1000.0 > painted]
    gaps = [b - a for a, b in itertools.pairwise(frames)]
    batches = [(ms(b[0]), b[1], b[2]) for b in marks["batches"]]
    path_at = next((i for i, b in enumerate(batches) if "/path/line" in b[2]), len(batches))
    build = [e for e in events if e["event"] == "session.build:end"]
    plan = next((e for e in events if e["event"] == "plan:end"), None)
    return {
        "page_request_s": ms(timing.get("requestStart")),
        "page_response_start_s": ms(timing.get("responseStart")),
        "page_response_end_s": ms(timing.get("responseEnd")),
        "page_bytes": timing.get("transferSize"),
        "page_decoded_bytes": timing.get("decodedBodySize"),
        "page_server_ms": next((e["ms"] for e in events if e["event"] == "http" and e["path"] in ("/", "/?")), None),
        "dom_interactive_s": ms(timing.get("domInteractive")),
        "load_end_s": ms(timing.get("loadEnd")),
        "canvas_s": ms(marks["canvas"]),
        "ws_handshake_s": at("ws:handshake"),
        "ws_connected_s": ms(marks["connected"]),
        "session_start_s": at("session:start"),
        "session_end_s": at("session:end"),
        "session_build_cpu_ms": build[0]["cpu_ms"] if build else None,
        "plan_start_s": at("plan:start"),
        "first_snapshot_s": first_snap,
        "plan_done_snapshot_s": done_snap,
        "first_plan_engine": next((e["engine"] for e in events if e["event"] == "snapshot:end"), None),
        "first_plan_cpu_ms": plan["cpu_ms"] if plan else None,
        "kernel_load_start_s": at("kernel.load:start"),
        "kernel_load_end_s": at("kernel.load:end"),
        "kernel_load_cpu_ms": next((e["cpu_ms"] for e in events if e["event"] == "kernel.load:end"), None),
        "readouts_s": ms(marks["readouts"]),
        "loading_note_s": ms(marks["loading"]),
        "painted_s": painted,
        "snapshots_to_done": sum(
            1 for e in events if e["event"] == "snapshot:end" and done_snap and e["t"] - origin <= done_snap
        ),
        "windows_sent": len(sent),
        "messages_sent": sum(len(v) for v in by_type.values()),
        "bytes_sent": sum(sum(v) for v in by_type.values()),
        "sent_by_type": {k: [len(v), sum(v)] for k, v in sorted(by_type.items(), key=lambda kv: -sum(kv[1]))},
        "batches_received": len(batches),
        "first_batch_s": batches[0][0] if batches else None,
        "surface_batch_s": next((b[0] for b in batches if "/surface" in b[2]), None),
        "path_batch_s": next((b[0] for b in batches if "/path/line" in b[2]), None),
        "messages_received_before_path": sum(b[1] for b in batches[:path_at]),
        "last_batch_before_paint_s": max((b[0] for b in batches if painted and b[0] <= painted), default=None),
        "frame_ms_after_paint": statistics.median(gaps) * 1000.0 if gaps else None,
        "frames_after_paint": len(gaps),
        "main_thread_busy_s": busy(marks, painted),
    }


def busy(marks: dict[str, Any], painted: float | None) -> dict[str, float]:
    """Seconds of the page's long tasks (its main thread busy 50 ms or more at once) in each phase."""
    edges = [("to_canvas", marks["canvas"]), ("to_connected", marks["connected"]), ("to_readouts", marks["readouts"])]
    edges.append(("to_painted", marks["painted"]))
    out, lo = {}, 0.0
    for name, hi in edges:
        if hi is None:
            continue
        got = sum(max(0.0, min(s + d, hi) - max(s, lo)) for s, d in marks.get("longtasks", []))
        out[name] = got / 1000.0
        lo = hi
    return out


#: The steps a ``--trace`` summary gives medians of (seconds from opening the tab; the server's in ms).
SUMMARY = (
    "page_server_ms",
    "page_response_end_s",
    "canvas_s",
    "ws_connected_s",
    "session_start_s",
    "plan_done_snapshot_s",
    "path_batch_s",
    "readouts_s",
    "painted_s",
)


def probe_ms() -> float:
    """Milliseconds of this thread's CPU a fixed loop takes (~0.35 s on this project's machine when quiet): how
    fast the machine runs at that moment.  The load average misses a virtual machine's host being busy, which
    slows every step of a first tab alike (a run's figures compare with those of runs at a like probe)."""
    t0 = time.thread_time()
    s = 0
    for i in range(2_500_000):
        s += i * i
    return (time.thread_time() - t0) * 1000.0


def summary(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Medians of each (variant, start) group's steps, its load averages and its CPU seconds by process."""
    rows = []
    for key in dict.fromkeys((r["variant"], r["fresh"]) for r in runs):
        group = [r for r in runs if (r["variant"], r["fresh"]) == key]
        row: dict[str, Any] = {"variant": key[0] or "as is", "start": "fresh" if key[1] else "cached"}
        row["loads"] = [round(r["load"], 1) for r in group]
        row["probes_ms"] = [round(r["probe_ms"]) for r in group]
        row["painted_s"] = [None if r["painted_s"] is None else round(r["painted_s"], 2) for r in group]
        for name in SUMMARY if "breakdown" in group[0] else ("painted_s",):
            got = [r["breakdown"][name] if name != "painted_s" else r[name] for r in group]
            got = [g for g in got if g is not None]
            row[f"median {name}"] = round(statistics.median(got), 3) if got else None
        kinds = sorted({k for r in group for k in r["cpu_s_to_painted"]})
        row["median cpu_s"] = {
            k: round(statistics.median([r["cpu_s_to_painted"].get(k, 0.0) for r in group]), 2) for k in kinds
        }
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="fresh starts to measure (1 to 10; default 3)")
    ap.add_argument("--warm", action="store_true", help="a start on numba's own cache after each fresh one")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--trace", action="store_true", help="each step's time, the server's side too (breakdown)")
    ap.add_argument("--no-screenshot", action="store_true", help="skip the screenshot's check (slow: software GL)")
    ap.add_argument(
        "--variant",
        action="append",
        default=None,
        help="also run the server with this FDS_FIRST_TAB_EXPERIMENT (scripts/first_tab_trace.py: e.g. 'before'),"
        " interleaved with the code as it is; implies --trace",
    )
    args = ap.parse_args(argv)
    if not 1 <= args.runs <= 10:
        ap.error("--runs: from 1 to 10")
    variants = ["", *args.variant] if args.variant else [""]
    trace = args.trace or bool(args.variant)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("first_tab: no Chromium on this machine (Debian's chromium package)", file=sys.stderr)
        return 1
    from playwright.sync_api import sync_playwright

    sys.path.insert(0, str(ROOT / "tests"))
    from support import CHROMIUM_ARGS

    runs = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        try:
            for k in range(args.runs):
                for fresh in (True, False) if args.warm else (True,):
                    for variant in variants:
                        load, probe = os.getloadavg()[0], probe_ms()
                        env = {"FDS_FIRST_TAB_EXPERIMENT": variant} if variant else None
                        r = one_run(browser, fresh, trace=trace, screenshot=not args.no_screenshot, env=env)
                        r["load"], r["probe_ms"], r["variant"] = load, probe, variant
                        runs.append(r)
                        if not args.json:
                            label = f"run {k + 1} {variant or 'as is'} (load {load:.1f}, probe {probe:.0f} ms)"
                            print(f"{label}: {json.dumps(r)}", flush=True)
        finally:
            browser.close()
    out: dict[str, Any] = {"runs": runs, "summary": summary(runs)}
    for kind, fresh in (("fresh", True), ("warm", False)):
        got = [
            r["painted_s"]
            for r in runs
            if r["fresh"] is fresh and not r["variant"] and (r["path_on_screenshot_s"] or not r["screenshots"])
        ]
        out[f"median_painted_s_{kind}"] = statistics.median(got) if got else None
    if args.json:
        print(json.dumps(out))
    else:
        for row in out["summary"]:
            print(json.dumps(row))
        print(
            f"median from opening the tab to the first frame with the finished plan: fresh install"
            f" {out['median_painted_s_fresh']} s, kernel from cache {out['median_painted_s_warm']} s"
        )
    return 0 if all(r["path_on_screenshot_s"] is not None or args.no_screenshot for r in runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
