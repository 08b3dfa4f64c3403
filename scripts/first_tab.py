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
machine, so it checks, and does not time.  The server is stopped after each run (its compile with it).

    python scripts/first_tab.py [--runs 3] [--warm] [--json]

Needs Debian's Chromium (``/usr/bin/chromium``) and Playwright's Python package; never ``playwright install``.
"""

from __future__ import annotations

import argparse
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
    painted: null, status: "",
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
      });
      return w;
    };
    Wrapped.prototype = Native.prototype;
    window.Worker = Wrapped;
  }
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


def start_server(cache: Path | None) -> tuple[subprocess.Popen[str], str, float]:
    """``fds serve`` on the numba cache ``cache`` (None: numba's own, beside the kernel's source); its process,
    its address, and seconds until it printed it."""
    drop = ("FDS_KERNEL", "FDS_TOKEN", "FDS_TOKEN_FILE", "NUMBA_CACHE_DIR")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    port = free_port()
    fds = Path(sys.executable).parent / "fds"
    cmd = [str(fds)] if fds.exists() else [sys.executable, "-m", "fds_core.cli"]
    t0 = time.monotonic()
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


def path_pixels(png: bytes) -> int:
    from PIL import Image

    img = np.asarray(Image.open(BytesIO(png)).convert("RGB"), dtype=np.int16)
    return int((np.abs(img - np.array(PATH_LINE_RGB)).max(axis=-1) < 40).sum())


def one_run(browser: Any, fresh: bool) -> dict[str, Any]:
    """One start of the server (``fresh``: on an empty numba cache) and its first tab."""
    with tempfile.TemporaryDirectory(prefix="fds-first-tab-") as tmp:
        cache = Path(tmp) / "numba-cache"
        cache.mkdir()
        proc, url, serve_s = start_server(cache if fresh else None)
        ctx = browser.new_context(viewport={"width": W, "height": H})
        ctx.add_init_script(MARKS % json.dumps(LOADING_NOTE.split(":", 1)[0]))
        try:
            page = ctx.new_page()
            t0 = time.monotonic()
            page.goto(url, wait_until="commit")
            done = "() => window.__fdsFirstTab && window.__fdsFirstTab.painted !== null"
            page.wait_for_function(done, timeout=TIMEOUT * 1000, polling=50)
            marks = page.evaluate("window.__fdsFirstTab")
            # The path on screen: screenshots of the scene until its orange line shows.
            drawn, shots = None, []
            while drawn is None and time.monotonic() - t0 < TIMEOUT:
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

    def s_(ms: float | None) -> float | None:
        return None if ms is None else ms / 1000

    return {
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
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3, help="fresh starts to measure (1 to 10; default 3)")
    ap.add_argument("--warm", action="store_true", help="a start on numba's own cache after each fresh one")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = ap.parse_args(argv)
    if not 1 <= args.runs <= 10:
        ap.error("--runs: from 1 to 10")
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
                    load = os.getloadavg()[0]
                    r = one_run(browser, fresh)
                    r["load"] = load
                    runs.append(r)
                    if not args.json:
                        print(f"run {k + 1} (load {load:.1f}): {json.dumps(r)}", flush=True)
        finally:
            browser.close()
    out: dict[str, Any] = {"runs": runs}
    for kind, fresh in (("fresh", True), ("warm", False)):
        got = [r["painted_s"] for r in runs if r["fresh"] is fresh and r["path_on_screenshot_s"] is not None]
        out[f"median_painted_s_{kind}"] = statistics.median(got) if got else None
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"median from opening the tab to the first frame with the finished plan: fresh install"
            f" {out['median_painted_s_fresh']} s, kernel from cache {out['median_painted_s_warm']} s"
        )
    return 0 if all(r["path_on_screenshot_s"] is not None for r in runs) else 1


if __name__ == "__main__":
    raise SystemExit(main())
