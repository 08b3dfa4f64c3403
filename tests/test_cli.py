"""The ``fds`` command, run as a user runs it: in a fresh interpreter."""

from __future__ import annotations

import itertools
import json
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import assert_usage_error, run_fds, sig

from fds_core.cli import main
from fds_core.reference import reference_plan
from fds_core.scenario import PlannerSettings, load_scenario, preset_names
from fds_core.search import plan


def plan_json(*args: str) -> dict:
    proc = run_fds("plan", *args, "--json")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, "one JSON object on one line"
    out = json.loads(lines[0])
    assert isinstance(out, dict)
    return out


def polyline_length(path) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(path))


def circle_clearance(path, center, r) -> float:
    """Exact distance from a polyline to a circle's boundary (negative inside), segment by segment."""
    c = np.asarray(center, dtype=float)
    best = math.inf
    for a, b in itertools.pairwise(path):
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        ab = b - a
        t = 0.0 if not ab.any() else min(1.0, max(0.0, float(np.dot(c - a, ab) / np.dot(ab, ab))))
        best = min(best, float(np.linalg.norm(a + t * ab - c)) - r)
    return best


@pytest.fixture(scope="module")
def paper_static() -> dict:
    return plan_json("paper-static")


def test_plan_json_has_the_interface_fields(paper_static):
    out = paper_static
    assert isinstance(out["iterations"], int) and not isinstance(out["iterations"], bool)
    assert out["iterations"] >= 1
    for key in ("initial_energy", "final_energy", "path_length", "min_clearance", "elapsed_ms"):
        assert isinstance(out[key], float), key
    assert isinstance(out["collision_free"], bool)
    hist = out["energy_history"]
    assert isinstance(hist, list) and all(isinstance(e, float) for e in hist)
    assert len(hist) == out["iterations"] + 1
    assert hist[0] == out["initial_energy"] and hist[-1] == out["final_energy"]
    assert out["final_energy"] < out["initial_energy"]
    # Planning only: more than nothing, less than the whole process's start-up and kernel loading before it.
    assert out["elapsed_ms"] > 0 and isinstance(out["load_ms"], float) and out["load_ms"] > 0
    assert out["backend"] in ("numba", "numpy")


def test_plan_json_path_runs_from_start_to_goal(paper_static):
    sc = load_scenario("paper-static")
    path = paper_static["path"]
    assert all(isinstance(p, list) and len(p) == 2 for p in path)
    assert len(path) == sc.planner.nodes
    assert tuple(path[0]) == sc.start and tuple(path[-1]) == sc.goal
    b = sc.bounds
    assert all(b.xmin <= x <= b.xmax and b.ymin <= y <= b.ymax for x, y in path)


def test_plan_json_length_and_clearance_are_exact(paper_static):
    path = paper_static["path"]
    assert paper_static["path_length"] == pytest.approx(polyline_length(path), rel=1e-12)
    clearance = circle_clearance(path, (5.0, 5.0), 2.0)
    assert paper_static["min_clearance"] == pytest.approx(clearance, abs=1e-9)
    assert paper_static["collision_free"] is (paper_static["min_clearance"] > 0)


def test_plan_json_matches_the_library(paper_static):
    sc = load_scenario("paper-static")
    result = plan(sc)
    assert paper_static["iterations"] == result.iterations
    np.testing.assert_allclose(paper_static["path"], result.path, atol=1e-12)
    np.testing.assert_allclose(paper_static["energy_history"], result.energy_history, rtol=1e-12)


def test_nodes_flag():
    out = plan_json("paper-static", "--nodes", "10", "--max-iterations", "50")
    assert len(out["path"]) == 10
    assert out["iterations"] <= 50
    assert out["path"][0] == [0.0, 0.0] and out["path"][-1] == [10.0, 10.0]


def test_fixed_step_flags():
    out = plan_json("paper-static", "--nodes", "12", "--step-mode", "fixed", "--step", "0.05", "--max-iterations", "40")
    assert out["step"] == 0.05
    steps = out["step_history"]
    assert len(steps) == out["iterations"] + 1 and steps[1:] and all(s == 0.05 for s in steps[1:])
    sc = load_scenario("paper-static").with_planner(nodes=12, step_mode="fixed", step=0.05, max_iterations=40)
    np.testing.assert_allclose(out["path"], plan(sc).path, atol=1e-12)


def test_literal_fixed_step_moves_nodes_on_the_lattice():
    args = ("--literal", "--nodes", "12", "--step-mode", "fixed", "--step", "0.05", "--T", "0.5")
    out = plan_json("paper-static", *args, "--max-iterations", "40")
    assert out["iterations"] > 1
    # the literal reading starts on the straight line; each move is one step along x or y
    start = np.linspace(0.0, 10.0, 12)
    offsets = (np.array(out["path"]) - np.stack([start, start], axis=1)) / 0.05
    np.testing.assert_allclose(offsets, np.round(offsets), atol=1e-6)
    assert np.abs(offsets).max() >= 1


def test_T_flag_changes_the_run():
    base = plan_json("paper-static", "--nodes", "12", "--max-iterations", "60")
    hot = plan_json("paper-static", "--nodes", "12", "--max-iterations", "60", "--T", "0.6")
    assert hot["T"] == 0.6 and base["T"] != 0.6
    assert hot["initial_energy"] != base["initial_energy"]
    sc = load_scenario("paper-static").with_planner(nodes=12, max_iterations=60, T=0.6)
    np.testing.assert_allclose(hot["path"], plan(sc).path, atol=1e-12)


def test_l0_flag_sets_the_variable_step():
    out = plan_json("paper-static", "--nodes", "12", "--max-iterations", "30", "--step-mode", "variable", "--l0", "0.5")
    assert out["l0"] == 0.5
    sc = load_scenario("paper-static").with_planner(nodes=12, max_iterations=30, step_mode="variable", l0=0.5)
    result = plan(sc)
    np.testing.assert_allclose(out["step_history"], [r.step for r in result.history], rtol=1e-12)
    np.testing.assert_allclose(out["path"], result.path, atol=1e-12)
    # the first step is max(G)·l0 and G is a sum of energies in (0, 1): at most l0 for one obstacle
    assert 0 < out["step_history"][1] <= 0.5


def test_literal_flag_uses_the_papers_equations():
    out = plan_json("paper-static", "--literal", "--nodes", "10", "--T", "0.5", "--max-iterations", "40")
    # eq. (7) raw on the straight line: 9 segments of (10/9)² + (10/9)², plus the node sum of eq. (5) with
    # the literal circle u = r - d² (r = 2) and o = σ((u - 0.5)/T), over the 8 inner nodes
    L = 9 * 2 * (10 / 9) ** 2
    C = 0.0
    for k in range(1, 9):
        x = 10 * k / 9
        d2 = 2 * (x - 5) ** 2
        C += sig((2 - d2 - 0.5) / 0.5)
    assert out["initial_energy"] == pytest.approx(L + C, rel=1e-12)
    sc = load_scenario("paper-static")
    lit = sc.model_copy(
        update={"planner": PlannerSettings.paper(nodes=10, T=0.5, max_iterations=40, step_mode=sc.planner.step_mode)}
    )
    np.testing.assert_allclose(out["path"], plan(lit).path, atol=1e-12)


def test_reference_planner_flag():
    args = ("paper-static", "--planner", "reference", "--nodes", "8", "--max-iterations", "20", "--T", "0.5")
    out = plan_json(*args)
    assert out["planner"] == "reference"
    sc = load_scenario("paper-static").with_planner(nodes=8, max_iterations=20, T=0.5)
    ref = reference_plan(sc)
    assert out["iterations"] == ref.iterations
    np.testing.assert_allclose(out["path"], ref.path, atol=1e-12)
    np.testing.assert_allclose(out["energy_history"], ref.energy_history, rtol=1e-12)


def test_plain_summary_mentions_the_results():
    proc = run_fds("plan", "paper-static", "--nodes", "12", "--max-iterations", "50")
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout.lower()
    for word in ("paper-static", "iterations", "energy", "length", "clearance", "collision-free", "ms"):
        assert word in text, word
    assert "{" not in proc.stdout  # not JSON


def test_plan_a_scenario_file(tmp_path):
    f = tmp_path / "scene.json"
    f.write_text(
        json.dumps(
            {
                "name": "mine",
                "bounds": {"xmin": -2, "xmax": 2, "ymin": -1, "ymax": 1},
                "start": [-2, 0],
                "goal": [2, 0],
                "obstacles": [],
                "planner": {"nodes": 6, "max_iterations": 5},
            }
        )
    )
    out = plan_json(str(f))
    assert out["scenario"] == "mine"
    assert out["path"][0] == [-2.0, 0.0] and out["path"][-1] == [2.0, 0.0]
    # nothing in the way: the straight line stays and its length is 4; no obstacle means no clearance
    assert out["path_length"] == pytest.approx(4.0)
    assert out["min_clearance"] is None or out["min_clearance"] == math.inf
    assert out["collision_free"] is True


def test_presets_lists_the_papers_scenes():
    proc = run_fds("presets")
    assert proc.returncode == 0, proc.stderr
    names = [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]
    assert "paper-static" in names and "paper-dynamic" in names
    assert names == preset_names()


def test_presets_json():
    proc = run_fds("presets", "--json")
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(proc.stdout)
    assert [r["name"] for r in rows] == preset_names()
    by_name = {r["name"]: r for r in rows}
    assert by_name["paper-static"]["obstacles"] == 1
    assert all(isinstance(r["description"], str) and r["description"] for r in rows)


def test_schema_is_json():
    proc = run_fds("schema")
    assert proc.returncode == 0, proc.stderr
    assert "planner" in json.loads(proc.stdout)["properties"]


BAD_ARGS = {
    "unknown verb": (["frobnicate"], ["frobnicate"]),
    "no verb": ([], ["command"]),
    "no scenario": (["plan"], ["scenario"]),
    "unknown flag": (["plan", "paper-static", "--bogus"], ["--bogus"]),
    "nodes not an int": (["plan", "paper-static", "--nodes", "abc"], ["--nodes"]),
    "T not a number": (["plan", "paper-static", "--T", "hot"], ["--T"]),
    "bad step mode": (["plan", "paper-static", "--step-mode", "diagonal"], ["--step-mode"]),
    "bad planner": (["plan", "paper-static", "--planner", "astar"], ["--planner"]),
    "nodes 1": (["plan", "paper-static", "--nodes", "1"], ["planner.nodes"]),
    "nodes over cap": (["plan", "paper-static", "--nodes", "1000000"], ["planner.nodes"]),
    "negative T": (["plan", "paper-static", "--T", "-1"], ["planner.T"]),
    "NaN T": (["plan", "paper-static", "--T", "nan"], ["planner.T"]),
    "zero step": (["plan", "paper-static", "--step", "0"], ["planner.step"]),
    "negative l0": (["plan", "paper-static", "--l0", "-0.5"], ["planner.l0"]),
    "zero max iterations": (["plan", "paper-static", "--max-iterations", "0"], ["planner.max_iterations"]),
    "literal, nodes 1": (["plan", "paper-static", "--literal", "--nodes", "1"], ["planner.nodes"]),
    "literal, negative T": (["plan", "paper-static", "--literal", "--T", "-1"], ["planner.T"]),
    "unknown preset": (["plan", "no-such-scene"], ["no-such-scene"]),
    "presets with a scenario": (["presets", "paper-static"], ["paper-static"]),
}


class _Proc:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


@pytest.mark.parametrize("case", list(BAD_ARGS))
def test_bad_command_line_exits_2_with_one_line(case, capsys):
    """Through the command's entry point, in this process (fast)."""
    args, needles = BAD_ARGS[case]
    try:
        code = main(args)
    except SystemExit as e:  # argparse must not exit on its own: the command decides the status
        code = e.code if isinstance(e.code, int) else 1
    out, err = capsys.readouterr()
    assert_usage_error(_Proc(code, out, err), *needles)


SUBPROCESS_BAD = ["unknown verb", "nodes not an int", "nodes 1", "literal, nodes 1"]


@pytest.fixture(scope="module")
def bad_runs():
    with ThreadPoolExecutor(max_workers=2) as pool:
        procs = pool.map(lambda case: run_fds(*BAD_ARGS[case][0]), SUBPROCESS_BAD)
        return dict(zip(SUBPROCESS_BAD, procs, strict=True))


@pytest.mark.parametrize("case", SUBPROCESS_BAD)
def test_bad_command_line_in_a_real_interpreter(case, bad_runs):
    assert_usage_error(bad_runs[case], *BAD_ARGS[case][1])


def test_a_figure_that_is_not_finite_is_a_stated_failure_not_a_bare_nan(monkeypatch, capsys) -> None:
    """Strict JSON: where a run's figure comes out NaN, ``--json`` prints nothing and says which in one line."""
    from fds_core import result, text

    real = result.PlanResult.summary
    monkeypatch.setattr(result.PlanResult, "summary", lambda self: {**real(self), "final_energy": math.nan})
    assert main(["plan", "paper-static", "--json"]) == 1
    out = capsys.readouterr()
    assert out.out == ""
    assert out.err == "fds: error: the plan failed: final_energy is nan: not a finite number, so not written as JSON\n"
    with pytest.raises(text.NotFinite, match=r"energy_history\[2\] is inf"):
        text.dumps({"energy_history": [1.0, 2.0, math.inf]})
    assert text.dumps({"a": [1.5, None]}) == '{"a": [1.5, null]}'
