"""A first start on a fresh install (issue 23, item 2): with numba's cache empty the first plan is served by
numpy at once while the kernel compiles in the background (in a child process, which writes numba's cache),
the scenario is planned again on the kernel when it is ready, and later plans use the kernel.  In a
subprocess with an empty NUMBA_CACHE_DIR (it compiles the kernel: about 25 s of CPU).  A child that fails
leaves the compile to the process itself; one whose parent ends ends too."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fds_core import engines

ROOT = Path(__file__).resolve().parent.parent

SCRIPT = r"""
import json, threading
from fds_core import engines
from fds_core.scenario import load_scenario
from app.replanner import Replanner
from app.session import LOADING_NOTE

seen = []
cond = threading.Condition()

def publish(s):
    with cond:
        seen.append({"run": s.run, "done": s.done, "engine": s.field.engine, "loading": engines.loading()})
        cond.notify_all()

def wait(pred, timeout):
    with cond:
        assert cond.wait_for(lambda: any(pred(d) for d in seen), timeout=timeout), seen

r = Replanner(publish)
first = r.submit(load_scenario("paper-static"))
wait(lambda d: d["run"] == first and d["done"], 120)
wait(lambda d: d["done"] and d["engine"] == "numba", 1200)  # the same scenario, again, on the kernel
later = r.submit(load_scenario("two-obstacles"))
wait(lambda d: d["run"] == later and d["done"], 120)
r.close()
print(json.dumps({"done": [d for d in seen if d["done"]], "first": first, "later": later, "note": LOADING_NOTE,
                  "by": engines.compiled_by()}))
"""


@pytest.mark.skipif(not engines.installed() or engines.policy() == "numpy", reason="numba is not installed")
def test_the_first_plan_is_numpy_while_the_kernel_compiles(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    env.update(NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=ROOT, env=env, capture_output=True, text=True, timeout=1500, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    done = got["done"]
    first = next(d for d in done if d["run"] == got["first"])
    assert first["engine"] == "numpy" and first["loading"], "the first plan does not wait for the kernel"
    assert any(d["engine"] == "numba" and d["run"] > got["first"] for d in done), "re-planned on the kernel"
    later = next(d for d in done if d["run"] == got["later"])
    assert later["engine"] == "numba" and not later["loading"]
    assert "loading the fast planner (first start only)" in got["note"]
    assert any(cache.rglob("*.nbi")), "the kernel was compiled into the empty cache"
    assert got["by"] == "child", "compiled in a child process, not in the planner's"


FALLBACK = r"""
import json, threading
from fds_core import engines
engines._cache_holds_kernel = lambda: False  # as on a fresh install, though the kernel loads from the cache
engines.CHILD_CODE = "raise SystemExit('no compiler here')"
ended = threading.Event()
engines.load_in_background(then=ended.set)
assert ended.wait(600)
print(json.dumps({"by": engines.compiled_by(), "loaded": engines.loaded()}))
"""


@pytest.mark.skipif(not engines.installed() or engines.policy() == "numpy", reason="numba is not installed")
def test_a_failed_child_compile_falls_back_to_this_process() -> None:
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    env.update(PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", FALLBACK], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900, check=False
    )
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got == {"by": "failed", "loaded": True}
    assert "child process failed (exit status 1: no compiler here)" in out.stderr


ORPHAN = r"""
import sys, time
from fds_core import engines
engines.load_in_background()
while engines._State.child is None:
    time.sleep(0.05)
print(engines._State.child.pid, flush=True)
time.sleep(600)
"""


@pytest.mark.skipif(not engines.installed() or engines.policy() == "numpy", reason="numba is not installed")
def test_the_compiling_child_ends_with_its_parent(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))
    parent = subprocess.Popen([sys.executable, "-c", ORPHAN], cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        pid = int(parent.stdout.readline())
        parent.kill()  # not even a chance to clean up: the child sees its stdin close
        parent.wait()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.1)
        assert not _alive(pid), "the compiling child outlived the process that started it"
    finally:
        parent.kill()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


SERVING = r"""
import json, os, sys, time
from fds_core import engines
loaded = engines.load_for_serving()
got = {"loaded": loaded, "loading": engines.loading(), "child_nice": None}
want = min(19, os.getpriority(os.PRIO_PROCESS, 0) + engines.CHILD_NICE)
deadline = time.monotonic() + 120
while sys.argv[1] == "empty" and time.monotonic() < deadline:  # the child lowers its priority as it starts
    child = engines._State.child
    if child is not None:
        try:
            got["child_nice"] = os.getpriority(os.PRIO_PROCESS, child.pid)
        except OSError:
            pass
        if got["child_nice"] == want:
            break
    time.sleep(0.05)
got["want_nice"] = want
got["ended"] = engines._Background.done.wait(1200)  # the compile finished: the cache holds the kernel
got["by"] = engines.compiled_by()
print(json.dumps(got))
"""


@pytest.mark.skipif(not engines.installed() or engines.policy() == "numpy", reason="numba is not installed")
def test_a_server_start_waits_for_a_cached_kernel_but_not_for_a_compile(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    env.update(NUMBA_CACHE_DIR=str(tmp_path), PYTHONPATH=str(ROOT))

    def start(cache: str) -> dict[str, object]:
        out = subprocess.run(
            [sys.executable, "-c", SERVING, cache], cwd=ROOT, env=env, capture_output=True, text=True, timeout=1500
        )
        assert out.returncode == 0, out.stderr[-2000:]
        got: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
        return got

    first = start("empty")  # a fresh install: the server serves at once while a child compiles, at low priority
    assert first["loaded"] is False and first["loading"] is True, first
    assert first["child_nice"] == first["want_nice"], "the compiling child lowered its priority"
    assert first["ended"] is True and first["by"] == "child"
    second = start("cached")  # the next start: the kernel loads from numba's cache before anything is served
    assert second["loaded"] is True and second["loading"] is False, second
    assert second["by"] is None, "no child compile on a cache that holds the kernel"
