"""The planner at any scale: the per-move balance, the floor-free field, the global stage, open space.

Expected values are computed here by hand or by exact geometry, never read back from the planner.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import scenario
from hypothesis import given, settings
from hypothesis import strategies as st

from fds_core import kernel
from fds_core.energy import EnergyField
from fds_core.geometry import compile_shapes, path_clearance, path_length, signed_distance
from fds_core.roadmap import same_route, seed_paths
from fds_core.scenario import load_scenario
from fds_core.scenes import generated_scene, scene_suite
from fds_core.search import iterate, plan, straight_path

# -- the accept decision does not depend on N -----------------------------------------------------------


def _move_gain(nodes: int, delta: float) -> tuple[float, float]:
    """(path energy cost, collision energy gain) of moving the middle node of a straight chain by
    ``delta`` away from a circle beside it, at ``nodes`` nodes (same point, same move, any N)."""
    sc = scenario([{"type": "circle", "center": [5.0, 5.6], "radius": 0.5}], start=(0.0, 5.0), goal=(10.0, 5.0))
    f = EnergyField(sc, sc.planner.model_copy(update={"nodes": nodes, "segment_samples": 8}))
    path = straight_path(np.array(sc.start), np.array(sc.goal), nodes)
    i = nodes // 2
    assert path[i, 0] == pytest.approx(5.0)  # an odd count: the middle node lies under the circle
    q = np.array([path[i], path[i] + [0.0, -delta]])
    total = f.local_energy(q, path[i - 1], path[i + 1], nodes)
    f0 = EnergyField(sc, f.settings.model_copy(update={"collision_weight": 0.0}))
    springs = f0.local_energy(q, path[i - 1], path[i + 1], nodes)
    cost = springs[1] - springs[0]
    gain = (springs[1] - springs[0]) - (total[1] - total[0])
    return float(cost), float(gain)


def test_a_moves_path_cost_is_two_delta_squared_at_any_n():
    """By hand: on a straight chain a sideways move of δ lengthens both segments from h² to h² + δ²."""
    delta = 0.05
    for nodes in (21, 201):
        cost, _ = _move_gain(nodes, delta)
        assert cost == pytest.approx(2 * delta**2, rel=1e-9)  # the map unit is 1 on a 10 x 10 map


def test_a_moves_collision_gain_does_not_shrink_with_n():
    """The collision gain of the same move is the same at 21 and 201 nodes (the field's slope times δ,
    whatever the segments' length), so the accept threshold |∇g| > 2δ/U² holds at every N."""
    delta = 0.05
    _, g21 = _move_gain(21, delta)
    _, g201 = _move_gain(201, delta)
    assert g21 > 2 * delta**2, "the move is worth it at 21 nodes"
    assert g201 == pytest.approx(g21, rel=0.15)


def test_many_nodes_still_move_and_end_collision_free():
    """The measurement behind the rework: 200 nodes, a fixed small step, 30 circles on a 20 x 20 map."""
    from fds_core.scenes import random_scene

    sc = random_scene(30, nodes=200, seed=0, size=20.0).with_planner(step_mode="fixed", step=0.05, T=0.4)
    r = plan(sc)
    assert sum(h.moved for h in r.history) > 200
    assert r.collision_free and r.stop_reason == "converged"


# -- no far-field floor -------------------------------------------------------------------------------


def test_far_from_every_obstacle_the_energy_is_zero_for_circles_and_polygons():
    obs = [
        {"type": "circle", "center": [2.0, 2.0], "radius": 1.0},
        {"type": "rectangle", "center": [7.0, 7.0], "size": [3.0, 0.5], "angle": 20.0},
        {"type": "polygon", "vertices": [[6.0, 1.0], [8.0, 1.0], [7.0, 2.5]]},
    ]
    sc = scenario(obs)
    f = EnergyField(sc)
    X, Y, G = f.field_grid(120, 120)
    d = signed_distance(compile_shapes(sc.obstacles), np.c_[X.ravel(), Y.ravel()]).min(axis=1).reshape(G.shape)
    far = d > f.settings.support * f.T
    assert far.sum() > 0.5 * far.size
    assert np.all(G[far] == 0.0), "no bands beyond a polygon's edges, no floor around a circle"
    peak = f.node_energy(np.array([[2.0, 2.0], [7.0, 7.0]]))
    assert peak[0] > 0.9 and peak[1] > 0.5  # inside: above the boundary's 0.5 (a thin rectangle barely)


def _far_circle_scene(with_far: bool):
    sc = load_scenario("paper-static")
    if not with_far:
        return sc
    far = {"type": "circle", "center": [9.3, 0.7], "radius": 0.5}
    data = sc.model_dump()
    data["obstacles"].append(far)
    return type(sc).model_validate(data)


@pytest.mark.parametrize("mode", ["fixed", "variable"])
def test_an_obstacle_far_from_the_path_changes_nothing(mode):
    """A circle in a far corner of paper-static: the same iterations, the same energies and path."""
    base, more = _far_circle_scene(False), _far_circle_scene(True)
    a = plan(base.with_planner(step_mode=mode))
    b = plan(more.with_planner(step_mode=mode))
    shapes = compile_shapes(more.obstacles[-1:])
    assert path_clearance(shapes, a.path) > 3 * EnergyField(more).T, "the circle is far from the path"
    assert a.iterations == b.iterations
    assert b.final_energy == pytest.approx(a.final_energy, rel=1e-12)
    np.testing.assert_allclose(b.path, a.path, atol=1e-12)


@settings(max_examples=15, deadline=None)
@given(x=st.floats(7.8, 9.5), y=st.floats(0.4, 2.0), r=st.floats(0.3, 0.6))
def test_far_obstacle_invariance_as_a_property(x, y, r):
    base = load_scenario("paper-static")
    a = plan(base)
    data = base.model_dump()
    data["obstacles"].append({"type": "circle", "center": [x, y], "radius": r})
    more = type(base).model_validate(data)
    shapes = compile_shapes(more.obstacles[-1:])
    T = EnergyField(more).T
    far = all(path_clearance(shapes, s.path) > 2 * T + 0.5 for s in iterate(EnergyField(base)))
    if not far:
        return  # the new circle is near some iterate: not this property's case
    b = plan(more)
    assert (a.iterations, a.final_energy) == (b.iterations, pytest.approx(b.final_energy, rel=1e-12))


# -- the paper's orderings -------------------------------------------------------------------------------


def test_paper_static_orderings_under_the_default_reading():
    """§3.1–3.2: final energy λ 0.05 > λ 0.03 > variable; iterations λ 0.05 < λ 0.03, variable < λ 0.03."""
    sc = load_scenario("paper-static")
    a = plan(sc.with_planner(step_mode="fixed", step=0.05))
    b = plan(sc.with_planner(step_mode="fixed", step=0.03))
    v = plan(sc.with_planner(step_mode="variable", l0=1.0))
    assert a.final_energy > b.final_energy > v.final_energy
    assert a.iterations < b.iterations and v.iterations < b.iterations
    assert all(r.collision_free for r in (a, b, v))
    # The variable step anneals by itself: max(G) falls as the path leaves the obstacle.
    steps = [h.step for h in v.history[1:]]
    assert min(steps) < 0.1 * max(steps)


# -- open space is straight ------------------------------------------------------------------------------


def _open_scene():
    """An obstacle well away (more than 2T) from the straight line of the corner-to-corner diagonal."""
    return scenario([{"type": "circle", "center": [8.0, 2.0], "radius": 1.0}])


@pytest.mark.parametrize("nodes", [40, 200])
def test_open_space_plans_the_straight_line(nodes):
    sc = _open_scene().with_planner(nodes=nodes)
    r = plan(sc)
    straight = math.dist(sc.start, sc.goal)
    assert r.path_length <= straight * 1.001
    assert r.iterations == 1, "nothing to improve: the first iteration moves nothing and ends the run"


@pytest.mark.parametrize("nodes", [40, 400])
def test_a_bent_warm_start_in_open_space_straightens(nodes):
    """The visualiser's drag-away case: the path keeps no arc once the obstacle has gone."""
    sc = _open_scene().with_planner(nodes=nodes)
    line = straight_path(np.array(sc.start), np.array(sc.goal), nodes)
    t = np.linspace(0, 1, nodes)[:, None]
    bent = line + 1.2 * np.sin(np.pi * t) * np.array([[-1.0, 1.0]]) / math.sqrt(2)
    assert path_length(bent) > 1.01 * math.dist(sc.start, sc.goal)
    r = plan(sc, path=bent)
    assert r.path_length <= 1.001 * math.dist(sc.start, sc.goal)


# -- the global stage --------------------------------------------------------------------------------------


def test_generated_solvable_scenes_all_plan_collision_free():
    """A fixed small set of generated scenes (solvable by construction), at two node counts."""
    for g in scene_suite(12, seed=1):
        for nodes in (20, 80):
            r = plan(g.scenario.with_planner(nodes=nodes))
            assert r.collision_free, (g.seed, nodes, r.stop_reason, r.min_clearance)
            assert path_clearance(compile_shapes(g.scenario.obstacles), r.path) > 0


def test_a_wall_across_the_middle_is_passed_by_the_global_stage():
    """A long wall met at its middle: the direct pass settles against it; the roadmap's seed goes round."""
    sc = scenario([{"type": "rectangle", "center": [5.0, 5.0], "size": [9.0, 0.4], "angle": -45.0}])
    direct = plan(sc, sc.planner.model_copy(update={"global_stage": False}))
    full = plan(sc)
    assert not direct.collision_free and direct.stop_reason == "in_collision"
    assert full.collision_free and full.stop_reason == "converged"


def test_same_route_tells_the_two_sides_of_an_obstacle_apart():
    sh = compile_shapes(scenario([{"type": "circle", "center": [5.0, 5.0], "radius": 1.0}]).obstacles)
    above = np.array([[0.0, 0.0], [3.0, 7.0], [10.0, 10.0]])
    below = np.array([[0.0, 0.0], [7.0, 3.0], [10.0, 10.0]])
    wider = np.array([[0.0, 0.0], [1.0, 9.0], [10.0, 10.0]])
    assert not same_route(sh, above, below)
    assert same_route(sh, above, wider) and same_route(sh, below, below)


def test_the_roadmap_offers_one_seed_per_route():
    """A circle off the diagonal: every margin's path goes round the same side, so one seed; the thin wall
    across the diagonal: one seed round each end."""
    one = scenario([{"type": "circle", "center": [5.6, 4.4], "radius": 1.5}])
    wall = load_scenario("thin-wall")
    counts = []
    for sc in (one, wall):
        f = EnergyField(sc, sc.planner)
        seeds = seed_paths(f.shapes, f.bounds, np.array(sc.start), np.array(sc.goal), f.T)
        assert all(sd.path is not None and path_clearance(f.shapes, sd.path) > 0 for sd in seeds)
        counts.append(len(seeds))
        for i, a in enumerate(seeds):
            assert not any(same_route(f.shapes, a.path, b.path) for b in seeds[i + 1 :])
    assert counts == [1, 2]


def test_the_route_through_a_crowd_does_not_depend_on_n():
    """100 obstacles on a 10 x 10 map, where a margin of T forces a detour 10 % longer than a passage that
    FDS widens: the planner takes the passage, at 40 nodes and at 320 alike, no longer than the
    generator's own witness path (the shortest known)."""
    g = generated_scene(98, size=10.0, obstacles=100)
    paths = []
    for nodes in (40, 320):
        r = plan(g.scenario.with_planner(nodes=nodes))
        assert r.collision_free, (nodes, r.stop_reason)
        assert path_length(r.path) <= g.witness_length, (nodes, path_length(r.path), g.witness_length)
        paths.append(r.path)
    assert same_route(compile_shapes(g.scenario.obstacles), *paths)


def test_a_long_path_is_not_pushed_out_of_collision_into_a_fold():
    """At 1600 nodes the direct pass's route, settled at the coarse levels, crosses an obstacle; refining it
    would push it out node by node into a fold 1.2 times the length.  The route is replaced by the
    roadmap's instead, and the path is as short as at 40 nodes."""
    g = generated_scene(65, size=100.0, obstacles=20)
    short = plan(g.scenario)
    long = plan(g.scenario.with_planner(nodes=1600))
    assert short.collision_free and long.collision_free
    assert path_length(long.path) <= 1.01 * path_length(short.path)


def test_an_enclosed_start_says_no_path():
    ring = [
        {"type": "circle", "center": [2.0 + 1.2 * math.cos(a), 2.0 + 1.2 * math.sin(a)], "radius": 0.5}
        for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)
    ]
    sc = scenario(ring, start=(2.0, 2.0))
    r = plan(sc)
    assert not r.collision_free and r.stop_reason == "no_path" and "enclosed" in r.note
    inside = scenario([{"type": "circle", "center": [0.5, 0.5], "radius": 1.0}])
    r = plan(inside)
    assert r.stop_reason == "no_path" and "start lies inside" in r.note


# -- the compiled kernel's multi-chunk code ------------------------------------------------------------------


@pytest.mark.skipif(not kernel.HAVE_NUMBA, reason="needs numba (the fast extra)")
def test_kernel_and_numpy_agree_beyond_one_chunk():
    """600 nodes: each red-black group holds 299 nodes, more than the kernel's chunk of 256."""
    from fds_core.scenes import random_scene

    sc = random_scene(8, nodes=600, seed=4).with_planner(max_iterations=30)
    assert (600 - 2) // 2 > kernel.CHUNK
    fast = plan(sc, engine="numba")
    slow = plan(sc, engine="numpy")
    assert fast.iterations == slow.iterations and fast.stop_reason == slow.stop_reason
    np.testing.assert_allclose(fast.energy_history, slow.energy_history, rtol=1e-9)
    np.testing.assert_allclose(fast.path, slow.path, atol=1e-9)


@pytest.mark.parametrize("name", ["paper-static", "rectangle", "polygon", "two-obstacles", "thin-wall"])
def test_the_path_ends_exactly_at_start_and_goal(name):
    """No rounding at the ends, whatever stage shaped the path (the symmetry bend's sin(π) is 1e-16)."""
    sc = load_scenario(name)
    r = plan(sc)
    assert tuple(r.path[0]) == tuple(sc.start) and tuple(r.path[-1]) == tuple(sc.goal)
