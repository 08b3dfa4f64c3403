"""The default planner's behaviour: presets, scale, polyline safety, stalls, cancellation."""

from __future__ import annotations

import numpy as np
import pytest

from fds_core.energy import EnergyField
from fds_core.geometry import compile_shapes, path_clearance, segment_clearance, signed_distance
from fds_core.scenario import PlannerSettings, Scenario, load_scenario, preset_names
from fds_core.search import iterate, plan


@pytest.mark.parametrize("name", preset_names())
def test_every_preset_plans_collision_free(name: str) -> None:
    sc = load_scenario(name)
    r = plan(sc)
    shapes = compile_shapes(sc.obstacles)
    # The clearance is recomputed here from exact geometry, segment by segment.
    clearance = segment_clearance(shapes, r.path[:-1], r.path[1:]).min() if shapes.count else np.inf
    assert clearance > 0, f"{name}: path enters an obstacle (clearance {clearance:.4f})"
    assert r.collision_free and r.min_clearance == pytest.approx(clearance)
    assert np.allclose(r.path[0], sc.start) and np.allclose(r.path[-1], sc.goal)
    b = sc.bounds
    assert (r.path[:, 0] >= b.xmin).all() and (r.path[:, 0] <= b.xmax).all()
    assert (r.path[:, 1] >= b.ymin).all() and (r.path[:, 1] <= b.ymax).all()
    assert r.final_energy <= r.initial_energy + 1e-12
    assert r.stop_reason == "converged"


def _scaled(sc: Scenario, k: float) -> Scenario:
    """The whole scenario scaled by ``k`` about the origin, planner lengths left automatic."""
    d = sc.model_dump()
    d["bounds"] = {key: v * k for key, v in d["bounds"].items()}
    d["start"] = [v * k for v in d["start"]]
    d["goal"] = [v * k for v in d["goal"]]
    for ob in d["obstacles"]:
        for key in ("center", "size", "velocity"):
            if key in ob:
                ob[key] = [v * k for v in ob[key]]
        if "radius" in ob:
            ob["radius"] *= k
        if "vertices" in ob:
            ob["vertices"] = [[x * k, y * k] for x, y in ob["vertices"]]
    return Scenario.model_validate(d)


@pytest.mark.parametrize("name", ["paper-static", "rectangle"])
def test_defaults_behave_alike_on_a_1x1_and_a_100x100_map(name: str) -> None:
    sc = load_scenario(name)
    small, large = _scaled(sc, 0.1), _scaled(sc, 10.0)
    assert small.bounds.size == pytest.approx(1.0) and large.bounds.size == pytest.approx(100.0)
    r_small, r_large = plan(small), plan(large)
    # Same iterations and energies, and the same path up to the scale.
    assert r_small.iterations == r_large.iterations
    assert r_small.final_energy == pytest.approx(r_large.final_energy, rel=1e-6)
    np.testing.assert_allclose(r_small.path * 100.0, r_large.path, atol=1e-6 * 100)
    assert r_small.collision_free and r_large.collision_free


def test_raw_path_energy_on_a_large_map_runs_through_the_obstacle() -> None:
    """The trap the normalisation avoids: raw eq. (7) on a 100 x 100 map prefers the short way through."""
    large = _scaled(load_scenario("paper-static"), 10.0)
    raw = plan(large, large.planner.model_copy(update={"path_energy": "raw", "global_stage": False}))
    assert not raw.collision_free and raw.stop_reason == "in_collision"
    assert plan(large).collision_free


def _polyline_only_failure(name: str, nodes: int | None = None) -> None:
    sc = load_scenario(name)
    if nodes is not None:
        sc = sc.with_planner(nodes=nodes)
    shapes = compile_shapes(sc.obstacles)
    # Node energies alone (no segment samples, no interior ramp) let a segment cross
    # between two nodes that both stand outside.
    update = {"collision_energy": "mean", "interior_slope": 0.0, "multilevel": False, "global_stage": False}
    update |= {"path_energy": "normalized", "support": None, "collision_weight": 2.0}  # the earlier reading
    nodes_only = plan(sc, sc.planner.model_copy(update=update))
    assert signed_distance(shapes, nodes_only.path[1:-1]).min() > 0, "every node is outside"
    assert path_clearance(shapes, nodes_only.path) < 0, "yet the polyline enters the obstacle"
    # The default planner keeps the whole polyline out.
    r = plan(sc)
    assert path_clearance(shapes, r.path) > 0


def test_thin_wall_keeps_the_whole_polyline_out() -> None:
    _polyline_only_failure("thin-wall")


def test_rotated_rectangle_keeps_the_whole_polyline_out() -> None:
    # 12 nodes: segments long enough to step over a corner.
    _polyline_only_failure("rectangle", nodes=12)


def test_literal_variable_step_stalls_where_the_default_converges() -> None:
    sc = load_scenario("paper-static")
    literal = plan(sc, PlannerSettings.paper(nodes=40, T=0.5, step_mode="variable", l0=1.0))
    # l̂ = max(G)·1 is too large for any move to lower the energy: nothing moves.
    assert literal.iterations == 1 and literal.history[-1].moved == 0
    halving = plan(sc, PlannerSettings.paper(nodes=40, T=0.5, step_mode="variable", l0=1.0, adaptive_step=True))
    assert halving.final_energy < 0.8 * literal.final_energy
    steps = [h.step for h in halving.history[1:]]
    assert min(steps) < 0.5 * max(steps)


def test_symmetric_scene_leaves_the_centre_line() -> None:
    """On paper-static the straight path runs through the centre; every node must leave it on one side."""
    sc = load_scenario("paper-static")
    r = plan(sc)
    side = np.sign(r.path[1:-1, 1] - r.path[1:-1, 0])  # above or below the diagonal y = x
    assert abs(side.sum()) == len(side) or (side == 0).sum() + abs(side.sum()) == len(side)
    assert r.collision_free


def test_smaller_fixed_step_ends_lower_with_more_iterations() -> None:
    sc = load_scenario("paper-static")
    coarse = plan(sc.with_planner(step_mode="fixed", step=0.05))
    fine = plan(sc.with_planner(step_mode="fixed", step=0.03))
    var = plan(sc)
    assert fine.final_energy < coarse.final_energy
    assert fine.iterations > coarse.iterations
    assert var.final_energy < coarse.final_energy


def test_history_matches_an_independent_evaluation() -> None:
    sc = load_scenario("two-obstacles").with_planner(nodes=20)
    r = plan(sc)
    f = EnergyField(sc)
    assert r.history[-1].total == pytest.approx(f.total(r.path), rel=1e-12)
    assert r.history[0].total == pytest.approx(f.total(r.initial_path), rel=1e-12)
    assert r.energy_history == [h.total for h in r.history]
    assert all(h.moved >= 0 for h in r.history)


def test_cancel_stops_within_one_iteration() -> None:
    sc = load_scenario("paper-static")
    f = EnergyField(sc)
    calls = {"n": 0}

    def cancel() -> bool:
        calls["n"] += 1
        return calls["n"] > 3

    states = list(iterate(f, cancel=cancel))
    assert states[-1].done and states[-1].stop_reason == "cancelled"
    assert states[-1].iteration == 3


def test_warm_start_from_a_converged_path_stays_converged() -> None:
    sc = load_scenario("two-obstacles").with_planner(nodes=20)
    r = plan(sc)
    again = plan(sc, path=r.path, settings=sc.planner.model_copy(update={"multilevel": False, "global_stage": False}))
    assert again.final_energy <= r.final_energy + 1e-12
    assert again.iterations < r.iterations


def test_max_iterations_caps_the_run() -> None:
    sc = load_scenario("paper-static").with_planner(max_iterations=5)
    r = plan(sc)
    assert r.iterations == 5 and r.stop_reason == "max_iterations"
