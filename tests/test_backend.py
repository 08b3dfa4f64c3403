"""fds_core.backend: numba loads only when a planner asks, ``fds plan`` picks the engine, and both engines
give the same plan.

Every check runs in a fresh interpreter: this test process has loaded the kernel already (conftest).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import TESTS, run_fds

from fds_core import backend

needs_numba = pytest.mark.skipif(not backend.installed(), reason="numba is not installed (the `fast` extra)")


def py(code: str, **env: str) -> str:
    """Run ``code`` in a fresh interpreter (FDS_KERNEL unset unless given); its stdout."""
    e = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    e.update(env)
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300, env=e, cwd=TESTS
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def plan_json(*args: str, **env: str) -> dict:
    e = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    e.update(env)
    proc = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "plan", *args, "--json"],
        capture_output=True,
        text=True,
        timeout=300,
        env=e,
        cwd=TESTS,
    )
    assert proc.returncode == 0, proc.stderr
    out: dict = json.loads(proc.stdout)
    return out


def test_importing_fds_core_does_not_import_numba() -> None:
    out = py(
        """
        import sys
        import fds_core, fds_core.cli
        from fds_core import backend, kernel
        from fds_core.cli import main
        main(["presets"])
        print("numba imported:", "numba" in sys.modules, "loaded:", backend.loaded())
        """
    )
    assert out.strip().endswith("numba imported: False loaded: False"), out


@needs_numba
def test_a_library_plan_loads_the_kernel_when_it_asks() -> None:
    out = py(
        """
        import sys, time
        from fds_core import backend, kernel, load_scenario, plan
        before = "numba" in sys.modules
        sc = load_scenario("two-obstacles")
        t0 = time.perf_counter()
        r = plan(sc)
        call_ms = (time.perf_counter() - t0) * 1000
        # elapsed_ms is the plan alone: the load it triggered is not in it (both measured inside the call)
        load_ms = backend.load() * 1000
        print(before, "numba" in sys.modules, kernel.HAVE_NUMBA, backend.loaded(), backend.name(),
              r.elapsed_ms + load_ms <= call_ms)
        """
    )
    assert out.split() == ["False", "True", "True", "True", "numba", "True"], out


def test_fds_kernel_numpy_never_loads_numba() -> None:
    out = py(
        """
        import sys
        from fds_core import backend, kernel, load_scenario, plan
        plan(load_scenario("two-obstacles"))
        print("numba" in sys.modules, backend.default() == "numba", backend.name(), backend.load())
        """,
        FDS_KERNEL="numpy",
    )
    assert out.split() == ["False", "False", "numpy", "None"], out


def test_plan_json_reports_backend_and_load_time() -> None:
    r = plan_json("paper-static")
    assert r["backend"] in ("numba", "numpy")
    assert isinstance(r["load_ms"], float) and r["load_ms"] > 0
    assert isinstance(r["elapsed_ms"], float) and r["elapsed_ms"] > 0
    forced = plan_json("paper-static", FDS_KERNEL="numpy")
    assert forced["backend"] == "numpy"


@needs_numba
def test_both_engines_give_the_same_plan_from_the_command_line() -> None:
    a = plan_json("two-obstacles", FDS_KERNEL="numpy")
    b = plan_json("two-obstacles", FDS_KERNEL="numba")
    assert (a["backend"], b["backend"]) == ("numpy", "numba")
    assert a["iterations"] == b["iterations"] and a["stop_reason"] == b["stop_reason"]
    np.testing.assert_allclose(a["path"], b["path"], rtol=0, atol=1e-9)


@needs_numba
def test_choice_follows_the_size_of_the_problem() -> None:
    out = py(
        """
        from fds_core import backend
        from fds_core.scenario import load_scenario
        small = load_scenario("paper-static")
        obstacles = [{"type": "circle", "center": [1 + (i % 8), 1 + (i // 8) * 0.6], "radius": 0.2} for i in range(120)]
        big = small.model_copy(update={"obstacles": []})
        data = small.model_dump()
        data.update(obstacles=obstacles)
        data["planner"]["nodes"] = 600
        big = type(small).model_validate(data)
        s, b = backend.choose(small), backend.choose(big)
        # the budget is what the load would cost in numpy iterations: the estimate, computed here again
        per = backend.numpy_ms_per_iteration(small)
        load = backend.LOAD_SECONDS if backend.cache_present() else backend.COMPILE_SECONDS
        print(s.backend, s.budget == max(int(load * 1000 / per), backend.MIN_ITERATIONS), b.backend, b.budget)
        """
    )
    assert out.split() == ["numpy", "True", "numba", "None"], out


@needs_numba
def test_a_plan_over_its_numpy_budget_starts_again_on_the_kernel() -> None:
    # A budget of MIN_ITERATIONS (a load made to look cheap): paper-static needs more, so the numpy start is
    # abandoned and the kernel plans it again -- the same plan as numpy's own, complete.
    out = py(
        """
        import json
        from fds_core import backend, load_scenario, plan
        sc = load_scenario("paper-static")
        backend.LOAD_SECONDS = backend.COMPILE_SECONDS = (
            backend.numpy_ms_per_iteration(sc) * backend.MIN_ITERATIONS / 1000.0
        )
        assert backend.choose(sc).budget == backend.MIN_ITERATIONS
        calls = []

        def run(s, cancel, seen, engine):
            calls.append(cancel is not None)
            return plan(s, cancel=cancel, on_iteration=seen, engine=engine)

        r, engine, load_ms = backend.plan_once(sc, run)
        print(json.dumps({"engine": engine, "calls": calls, "iterations": r.iterations, "stop": r.stop_reason,
                          "path": r.path.tolist(), "load_ms": load_ms}))
        """
    )
    got = json.loads(out)
    assert got["engine"] == "numba" and got["calls"] == [True, False]
    assert got["stop"] != "cancelled" and got["iterations"] > backend.MIN_ITERATIONS
    ref = plan_json("paper-static", FDS_KERNEL="numpy")
    assert got["iterations"] == ref["iterations"]
    np.testing.assert_allclose(got["path"], ref["path"], rtol=0, atol=1e-9)


def test_text_output_names_the_engine() -> None:
    proc = run_fds("plan", "two-obstacles")
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.splitlines()[-1]
    assert last.startswith("  planning time ") and ("(numpy)" in last or "(numba)" in last), last
    assert "of start-up" in last


def test_startup_figures_cover_the_floor_and_the_engines() -> None:
    from fds_core.startup import startup

    out = startup(runs=1)
    commands = [r["command"] for r in out["rows"]]
    assert commands[0] == "import numpy, pydantic"
    assert "fds plan paper-static" in commands and "fds plan paper-static, FDS_KERNEL=numpy" in commands
    assert ("fds plan paper-static, FDS_KERNEL=numba" in commands) == backend.installed()
    for r in out["rows"]:
        assert r["wall_ms"] > 0 and r["cpu_ms"] > 0
        assert f"`{r['command']}`" in out["markdown"]
    assert out["rows"][0]["wall_x"] == 1.0
