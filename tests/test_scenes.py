"""The solvable-scene generator: deterministic, varied, and every scene certified by exact geometry."""

from __future__ import annotations

import numpy as np
import pytest

from fds_core.geometry import compile_shapes, path_clearance, segment_clearance, signed_distance
from fds_core.scenario import Circle, Polygon, Rectangle, revalidate
from fds_core.scenes import KINDS, covered_fraction, generated_scene, random_scene, scene_suite

_TYPE = {"circle": Circle, "rectangle": Rectangle, "polygon": Polygon}


@pytest.fixture(scope="module")
def suite():
    return scene_suite(100)


def test_same_arguments_same_scene():
    a, b = generated_scene(7, size=100.0, obstacles=30), generated_scene(7, size=100.0, obstacles=30)
    assert a.scenario == b.scenario
    assert np.array_equal(a.witness, b.witness)
    assert a.seed == b.seed == 7
    assert generated_scene(8, size=100.0, obstacles=30).scenario != a.scenario
    assert [g.scenario for g in scene_suite(6, seed=2)] == [g.scenario for g in scene_suite(6, seed=2)]


def test_nodes_set_the_planner_only():
    a, b = generated_scene(3, nodes=20), generated_scene(3, nodes=400)
    assert (a.scenario.planner.nodes, b.scenario.planner.nodes) == (20, 400)
    assert a.scenario.obstacles == b.scenario.obstacles
    assert np.array_equal(a.witness, b.witness)


@pytest.mark.parametrize("m", [0, 1, 4, 13, 200])
@pytest.mark.parametrize("kinds", [KINDS, ("circle",), ("rectangle", "polygon")])
def test_counts_and_kinds(m, kinds):
    g = generated_scene(5, obstacles=m, kinds=kinds)
    obs = g.scenario.obstacles
    assert len(obs) == m
    assert {ob.type for ob in obs} <= set(kinds)
    if m >= len(kinds):
        assert {ob.type for ob in obs} == set(kinds)  # every kind asked for is there
    for ob in obs:
        assert isinstance(ob, _TYPE[ob.type])
        if isinstance(ob, Polygon):
            assert 3 <= len(ob.vertices) <= 8
    if m:
        assert path_clearance(compile_shapes(obs), g.witness) > 0


def test_suite_covers_sizes_counts_and_kinds(suite):
    assert len(suite) == 100
    combos = {(g.scenario.bounds.xmax, len(g.scenario.obstacles)) for g in suite}
    assert combos == {(s, m) for s in (10.0, 100.0) for m in (5, 10, 20, 50, 100)}
    for g in suite:
        assert {ob.type for ob in g.scenario.obstacles} == set(KINDS)
    assert len({g.seed for g in suite}) == 100
    polygon_sides = {len(ob.vertices) for g in suite for ob in g.scenario.obstacles if isinstance(ob, Polygon)}
    assert polygon_sides == set(range(3, 9))


def test_every_witness_is_collision_free_by_exact_geometry(suite):
    for g in suite:
        sc = g.scenario
        shapes = compile_shapes(sc.obstacles)
        w = g.witness
        assert w.ndim == 2 and w.shape[1] == 2 and len(w) >= 3
        assert tuple(w[0]) == tuple(sc.start) and tuple(w[-1]) == tuple(sc.goal)
        # Two exact measures agree: the path's clearance, and each segment to each obstacle.
        per_pair = segment_clearance(shapes, w[:-1], w[1:])
        assert per_pair.min() > 0, sc.name
        assert path_clearance(shapes, w) == pytest.approx(per_pair.min())
        assert per_pair.min() >= 0.01 * sc.bounds.size * (1 - 1e-9)  # the generator's margin
        assert signed_distance(shapes, np.array([sc.start, sc.goal])).min() > 0  # neither end is covered
        assert g.witness_clearance == pytest.approx(per_pair.min())


def test_inside_bounds_corner_to_corner(suite):
    for g in suite:
        sc = g.scenario
        b, S = sc.bounds, sc.bounds.size
        assert (b.xmin, b.ymin, b.xmax, b.ymax) == (0.0, 0.0, S, S)
        corners = {(0.0, 0.0), (S, S), (0.0, S), (S, 0.0)}
        assert tuple(sc.start) in corners and tuple(sc.goal) in corners
        assert np.hypot(*np.subtract(sc.goal, sc.start)) == pytest.approx(S * np.sqrt(2))  # opposite corners
        assert (g.witness >= 0).all() and (g.witness <= S).all()
        for ob in sc.obstacles:
            c = np.mean(ob.vertices, axis=0) if isinstance(ob, Polygon) else np.asarray(ob.center)
            assert (c >= 0).all() and (c <= S).all(), (sc.name, ob)
    ways = {tuple(np.divide([*g.scenario.start, *g.scenario.goal], g.scenario.bounds.size)) for g in suite}
    assert len(ways) == 4  # both diagonals, both ways round


def test_scenes_are_hard_and_covered(suite):
    blocked = 0
    for g in suite:
        sc = g.scenario
        line = np.array([sc.start, sc.goal])
        blocked += path_clearance(compile_shapes(sc.obstacles), line) < 0
        assert 0.15 <= covered_fraction(sc, resolution=120) <= 0.35, sc.name
    assert blocked >= 80  # the straight line is blocked on most scenes


def test_covered_fraction_by_hand():
    sc = revalidate(
        {
            "bounds": {"xmin": 0, "xmax": 10, "ymin": 0, "ymax": 10},
            "start": [0, 0],
            "goal": [10, 10],
            "obstacles": [
                {"type": "rectangle", "center": [2.5, 5], "size": [5, 10]},  # the left half
                {"type": "circle", "center": [7.5, 5], "radius": 1},
            ],
        }
    )
    assert covered_fraction(sc, resolution=400) == pytest.approx(0.5 + np.pi / 100, abs=2e-3)


def test_scale_a_big_map_is_not_a_small_one_enlarged():
    small, big = generated_scene(11, size=10.0, obstacles=20), generated_scene(11, size=100.0, obstacles=20)
    assert big.scenario.bounds.size == 100.0
    small_centres = np.array([ob.center for ob in small.scenario.obstacles if isinstance(ob, Circle)])
    big_centres = np.array([ob.center for ob in big.scenario.obstacles if isinstance(ob, Circle)])
    assert small_centres.shape != big_centres.shape or not np.allclose(10 * small_centres, big_centres)
    # Sizes follow the map: the obstacles of a 100 x 100 map are about ten times as large.
    small_r = np.median([ob.radius for ob in small.scenario.obstacles if isinstance(ob, Circle)])
    big_r = np.median([ob.radius for ob in big.scenario.obstacles if isinstance(ob, Circle)])
    assert 3 < big_r / small_r < 30
    assert big.witness_clearance >= 1.0  # the margin is 0.01 of the map's size


@pytest.mark.parametrize(
    "kw, word",
    [({"seed": -1}, "seed"), ({"seed": 0, "size": 0.0}, "size"), ({"seed": 0, "kinds": ("star",)}, "kinds")],
)
def test_bad_arguments_name_the_field(kw, word):
    with pytest.raises(ValueError, match=word):
        generated_scene(**kw)


def test_random_scene_still_works():
    sc = random_scene(12, 60, seed=3)
    assert len(sc.obstacles) == 12 and sc.planner.nodes == 60
