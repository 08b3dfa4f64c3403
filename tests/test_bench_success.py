"""``fds bench --success`` and ``--peers``: the tables' structure, and success judged by exact geometry.

No planner numbers are asserted: the planners change; what must hold is how their runs are judged.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest

from fds_core import bench, cli, peers
from fds_core.geometry import compile_shapes, segment_clearance
from fds_core.scenario import load_scenario
from fds_core.scenes import generated_scene, scene_suite
from fds_core.search import plan

TINY = {"ns": (12, 24), "ms": (1, 5), "scenes": 4, "per_m": 2}
ROW_KEYS = {
    "key",
    "planner",
    "runs",
    "successes",
    "success_rate",
    "median_iterations",
    "median_ms",
    "median_length_ratio",
    "max_length_ratio",
    "median_clearance",
    "failures",
}


def _collides(sc, path) -> bool:
    path = np.asarray(path, dtype=float)
    return bool(segment_clearance(compile_shapes(sc.obstacles), path[:-1], path[1:]).min() <= 0)


def _claiming(path_of):
    """A planner that returns ``path_of(scenario)`` and claims it is collision-free, whatever it is."""
    template = plan(load_scenario("paper-static").with_planner(nodes=5))

    def fn(sc):
        p = np.asarray(path_of(sc), dtype=float)
        return dataclasses.replace(template, path=p, collision_free=True, min_clearance=1.0, elapsed_ms=1.0)

    return fn


def test_certify_by_exact_geometry():
    g = generated_scene(3, obstacles=20)
    sc = g.scenario
    ok, clearance = bench.certify(sc, g.witness)
    assert ok and clearance > 0
    line = np.array([sc.start, sc.goal], dtype=float)
    assert bench.certify(sc, line)[0] == (not _collides(sc, line))
    # Through an obstacle's centre: fails, with a negative clearance.
    ob = sc.obstacles[0]
    c = np.mean(ob.vertices, axis=0) if ob.type == "polygon" else np.asarray(ob.center)
    through = np.array([sc.start, c, sc.goal], dtype=float)
    ok, clearance = bench.certify(sc, through)
    assert not ok and clearance < 0
    short = g.witness[:-1]  # stops before the goal
    assert not bench.certify(sc, short)[0]
    outside = np.vstack([g.witness[:1], [[-1.0, -1.0]], g.witness[1:]])
    assert not bench.certify(sc, outside)[0]
    assert not bench.certify(sc, np.array([[np.nan, 0.0], [1.0, 1.0]]))[0]
    # An ulp off the goal (rounding) still reaches it.
    nudged = g.witness.copy()
    nudged[-1] += 1e-15
    assert bench.certify(sc, nudged)[0] == bench.certify(sc, g.witness)[0]


@pytest.fixture(scope="module")
def tiny():
    return bench.success(None, **TINY)


def test_success_table_structure(tiny):
    out = json.loads(json.dumps(tiny, allow_nan=False))
    assert set(out) >= {"machine", "scenes", "per_m", "by_nodes", "by_obstacles", "attempts", "markdown"}
    assert [r["key"] for r in out["by_nodes"]] == list(TINY["ns"])
    assert [r["key"] for r in out["by_obstacles"]] == list(TINY["ms"])
    for r in out["by_nodes"] + out["by_obstacles"]:
        assert set(r) >= ROW_KEYS and r["planner"] == "fds"
        assert 0 <= r["successes"] <= r["runs"] and r["success_rate"] == r["successes"] / r["runs"]
        assert len(r["failures"]) <= r["runs"] - r["successes"]
    assert all(r["runs"] == TINY["scenes"] for r in out["by_nodes"])
    assert all(r["runs"] == TINY["per_m"] for r in out["by_obstacles"])
    assert {a["nodes"] for a in out["attempts"] if a["group"].startswith("N=")} == set(TINY["ns"])
    for n in TINY["ns"]:
        assert f"| {n} |" in out["markdown"]


def test_success_is_recounted_from_the_paths(tiny):
    """Each attempt's success is exact geometry's verdict on the path the planner returned."""
    suite = scene_suite(TINY["scenes"])
    by_name = {g.scenario.name: g.scenario for g in suite}
    for a in tiny["attempts"]:
        if a["group"].startswith("N="):
            sc = by_name[a["scene"]].with_planner(nodes=a["nodes"])
            r = plan(sc)
            assert a["success"] == bench.certify(sc, r.path)[0]


def test_a_path_claimed_free_but_colliding_counts_as_failure():
    out = bench.success(None, ns=(10,), ms=(5,), scenes=6, per_m=3, planner=_claiming(lambda sc: [sc.start, sc.goal]))
    suite = scene_suite(6)
    clear = sum(not _collides(g.scenario, [g.scenario.start, g.scenario.goal]) for g in suite)
    assert clear < 6  # the straight line is blocked on most generated scenes
    assert out["by_nodes"][0]["successes"] == clear
    assert len(out["by_nodes"][0]["failures"]) == 6 - clear


def test_length_is_over_the_best_known_path():
    """A planner that returns each scene's witness: every run succeeds at exactly the best known length."""
    witness = {g.scenario.name: g.witness for g in scene_suite(4)}
    for i in range(2):
        g = generated_scene(10_000 + i, size=(10.0, 100.0)[i % 2], obstacles=5, nodes=40)
        witness[g.scenario.name] = g.witness
    out = bench.success(None, ns=(10,), ms=(5,), scenes=4, per_m=2, planner=_claiming(lambda sc: witness[sc.name]))
    for r in out["by_nodes"] + out["by_obstacles"]:
        assert r["successes"] == r["runs"]
        assert r["median_length_ratio"] == pytest.approx(1.0) and r["max_length_ratio"] == pytest.approx(1.0)


def test_best_known_takes_the_shortest_success():
    A = bench.Attempt
    runs = [
        A("g", "s", "a", 10, 1, 10.0, None, True, 0.1, 15.0, 3, 1.0, "converged"),
        A("g", "s", "b", 10, 1, 10.0, None, True, 0.1, 14.5, 3, 1.0, "converged"),
        A("g", "s", "c", 10, 1, 10.0, None, False, -0.1, 14.0, 3, 1.0, "converged"),  # shorter, but colliding
    ]
    best = bench.best_known(runs, {"s": 16.0})
    assert best == {"s": 14.5}
    bench._ratios(runs, best)
    assert runs[0].length_ratio == pytest.approx(15.0 / 14.5) and runs[1].length_ratio == 1.0
    assert runs[2].length_ratio is None
    assert bench.best_known(runs[2:], {"s": 16.0}) == {"s": 16.0}  # the witness when nothing else succeeded


def test_clearance_is_compared_scene_by_scene():
    """FDS's clearance over a peer's, scene by scene (one 10 x 10 scene, one 100 x 100): ratios 2 and 10, so
    the median is 6 and the failed run counts for neither side."""

    def run(scene, planner, ok, clearance, size):
        return bench.Attempt("generated", scene, planner, 40, 5, size, None, ok, clearance, 15.0, 3, 1.0, "x")

    runs = [
        run("small", "fds", True, 0.4, 10.0),
        run("big", "fds", True, 4.0, 100.0),
        run("small", "rrtconnect", True, 0.2, 10.0),
        run("big", "rrtconnect", True, 0.4, 100.0),
        run("big", "rrtconnect", False, -0.1, 100.0),
    ]
    assert bench.clearance_ratios(runs) == {"rrtconnect": pytest.approx(6.0)}
    rows = bench.summarise(runs, lambda a: a.group)
    per_scene = [t for t in bench.peers_targets(rows, {"rrtconnect": 6.0}) if "per scene" in t["target"]]
    assert per_scene[0]["measured"] == 6.0 and per_scene[0]["met"] is True


def test_cli_bench_success_quick(tmp_path, capsys):
    assert cli.main(["bench", "--success", "--quick", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"success"}
    assert [r["key"] for r in out["success"]["by_nodes"]] == [20, 40]
    md = (tmp_path / "bench.md").read_text()
    assert "## Success on generated solvable scenes" in md and "bench_success.png" in md
    assert (tmp_path / "bench_success.png").stat().st_size > 1000
    assert json.loads((tmp_path / "bench.json").read_text()) == out


@pytest.mark.skipif(
    not peers.available() and os.environ.get("CI") != "true", reason="the peers extra (ompl) is not installed"
)
def test_peers_bench_structure(tmp_path):
    out = bench.peers_bench(None, repeats=2, budget=0.03, scenes=2, presets=["paper-static"], reach_budget=0.2)
    json.dumps(out, allow_nan=False)
    planners_seen = {(r["key"], r["planner"]) for r in out["by_group"]}
    for p in ["fds", *peers.OMPL_PLANNERS]:
        assert ("presets", p) in planners_seen and ("generated", p) in planners_seen
    assert ("presets", "gradient") in planners_seen
    assert not any(r["planner"] in ("gradient", "reference") for r in out["by_group"] if r["key"] == "generated")
    for r in out["by_group"]:
        assert set(r) >= ROW_KEYS
        runs = 1 if r["planner"] in ("gradient", "reference") else 2
        assert r["runs"] == runs * (1 if r["key"] == "presets" else 2)
    seeds = {a["seed"] for a in out["attempts"] if a["planner"] == "rrtstar"}
    assert seeds == {1, 2}
    assert {a["seed"] for a in out["attempts"] if a["planner"] == "fds"} == {None}
    for a in out["attempts"]:
        if a["success"]:
            assert a["clearance"] > 0 and a["length_ratio"] >= 1.0 - 1e-12
        else:
            assert a["length_ratio"] is None
    rr = out["rrtstar_reach"]
    assert set(rr) == {"budget_s", "presets", "generated"}
    assert all(0 <= rr[g]["reached"] <= rr[g]["runs"] for g in ("presets", "generated"))
    assert {t["target"] for t in out["targets"]} >= {"FDS's success rate >= every peer's"}
    assert bench.plot_peers(out, tmp_path / "p.png") and (tmp_path / "p.png").stat().st_size > 1000
    assert "RRT*" in out["markdown"] and math.isfinite(out["budget_s"])
