"""A first start on a fresh install (issue 23, item 2): with numba's cache empty the first plan is served by
numpy at once while the kernel compiles in the background, the scenario is planned again on the kernel when
it is ready, and later plans use the kernel.  In a subprocess with an empty NUMBA_CACHE_DIR (it compiles the
kernel: about 25 s of CPU)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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
print(json.dumps({"done": [d for d in seen if d["done"]], "first": first, "later": later, "note": LOADING_NOTE}))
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
