"""``fds bench``: the JSON it writes (schema, not timings: nothing here asserts a speed)."""

from __future__ import annotations

import io
import json
import math

import pytest
from conftest import run_fds

from fds_core import bench
from fds_core.scenario import load_scenario

RUN_KEYS = {
    "case": str,
    "planner": str,
    "median_ms": float,
    "repeats": int,
    "iterations": int,
    "ms_per_iteration": float,
    "collision_free": bool,
    "nodes": int,
    "obstacles": int,
    "estimated": bool,
    "times_ms": list,
    "min_ms": float,
    "moved": int,
}


@pytest.fixture(scope="module")
def tiny() -> dict:
    ps = load_scenario("paper-static").with_planner(nodes=12, step_mode="fixed", step=0.1)
    return bench.run(None, sweep_n=(12, 24), sweep_m=(1, 3), main_cases=[("paper-static, 12 nodes", ps)])


def test_bench_json_schema(tiny):
    text = json.dumps(tiny, allow_nan=False)  # strict JSON: no NaN or Infinity anywhere
    out = json.loads(text)
    assert set(out) >= {
        "machine",
        "kernel_compile_s",
        "planner",
        "speed_ratio_reference_over_fds",
        "speed_ratio_per_iteration",
        "optimum",
        "quality",
        "exponents",
        "cutoff",
        "obstacle_scaling",
        "targets",
        "markdown",
    }
    assert isinstance(out["kernel_compile_s"], float)
    assert set(out["machine"]) >= {"python", "numpy", "kernel", "time"}
    for r in out["planner"]:
        for key, typ in RUN_KEYS.items():
            assert isinstance(r[key], typ), (key, r)
        assert r["final_energy"] is None or isinstance(r["final_energy"], float)
        assert r["planner"] in ("fds", "gradient", "reference", "fds+cutoff")
        assert r["median_ms"] >= 0 and r["repeats"] >= 1 and len(r["times_ms"]) == r["repeats"]
    planners = {(r["case"], r["planner"]) for r in out["planner"]}
    case = "paper-static, 12 nodes"
    assert {(case, "fds"), (case, "gradient"), (case, "reference")} <= planners
    assert {f"N={n}, M={m}" for n in (12, 24) for m in (1, 3)} <= {r["case"] for r in out["planner"]}
    for ratios in (out["speed_ratio_reference_over_fds"], out["speed_ratio_per_iteration"]):
        assert all(isinstance(v, float) and v > 0 for v in ratios.values())
    ex = out["exponents"]
    assert set(ex) == {"in_N_at_M", "in_M_at_N", "joint", "in_M_with_cutoff"}
    assert set(ex["in_N_at_M"]) == {"1", "3"} and set(ex["in_M_at_N"]) == {"12", "24"}
    assert set(ex["joint"]) == {"N", "M"} and all(math.isfinite(v) for v in ex["joint"].values())
    for t in out["targets"]:
        assert set(t) >= {"target", "measured", "goal", "met", "unit"}
    sc = out["obstacle_scaling"]
    assert sc["obstacles"] == [20, 200] and sc["nodes"] == 40
    assert [row["samples"] for row in sc["rows"]] == [8, "automatic"]
    for row in sc["rows"]:
        ms = row["ms_per_iteration"]
        assert ms["20"] > 0 and row["ratio"] == pytest.approx(ms["200"] / ms["20"])
        names = " ".join(t["target"] for t in out["targets"])
        assert f"200 obstacles / 20 at 40 nodes ({row['samples']} samples" in names
    held, auto = (row["samples_used"] for row in sc["rows"])
    assert held == {"20": 8, "200": 8} and auto["200"] > auto["20"]  # thinner obstacles, more samples


def test_bench_optimum_and_quality(tiny):
    pytest.importorskip("scipy")
    opt = tiny["optimum"]["paper-static, 12 nodes"]
    assert set(opt) >= {"energy", "ms", "iterations", "collision_free"}
    q = tiny["quality"]["paper-static, 12 nodes"]
    assert set(q) == {"fds", "gradient"} and all(v > 0 for v in q.values())


def test_bench_markdown_has_the_tables(tiny):
    md = tiny["markdown"]
    assert "| case | planner | median ms |" in md
    assert "Fitted exponents" in md
    assert "| target | measured | goal | met |" in md


def test_bench_plot(tiny, tmp_path):
    pytest.importorskip("matplotlib")
    assert bench.plot(tiny, tmp_path / "scaling.png")
    assert (tmp_path / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_progress_bar_writes_lines_off_a_terminal():
    buf = io.StringIO()
    bar = bench.Bar(3, stream=buf)
    bar("first")
    bar.step("one")
    bar.close()
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("[") and "0/3" in lines[0] and "first" in lines[0]
    assert "1/3" in lines[1]


def test_bench_command_quick_json(tmp_path):
    proc = run_fds("bench", "--quick", "--no-app", "--json", "--out", str(tmp_path), timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert "planner" in out and "markdown" in out["planner"]
    assert (tmp_path / "bench.md").exists() and (tmp_path / "bench.json").exists()
    assert json.loads((tmp_path / "bench.json").read_text())["planner"]["targets"]
