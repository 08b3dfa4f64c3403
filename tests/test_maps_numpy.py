"""The numpy engine on maps: its segment energies go through the support index (fds_core.spatial), in bounded
chunks that change no bit, with the dense sum's values; the global stage's exact tests on the obstacles near
each segment give the full set's answers; a maze plans collision-free on numpy.

The maps are made here (a generated maze, a random map), a few hundred rectangles at most.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fds_core import budget, spatial
from fds_core.energy import EnergyField
from fds_core.geometry import segments_clear
from fds_core.maproute import _Exact
from fds_core.maps import generate
from fds_core.mapscene import MapSpec
from fds_core.scenario import load_scenario, revalidate
from fds_core.search import initial_path, plan


def _map_scene(grid, start, goal, **planner):
    spec = MapSpec.of_grid(grid)
    return revalidate(
        {
            "name": "t",
            "map": spec,
            "start": list(grid.cell_center(*start)),
            "goal": list(grid.cell_center(*goal)),
            "planner": planner,
        }
    )


def _free_cells(grid) -> np.ndarray:
    return np.argwhere(~grid.occupied)  # (row, col)


@pytest.fixture(scope="module")
def maze_field() -> EnergyField:
    grid = generate.maze_map(24, 24, seed=3)
    free = _free_cells(grid)
    (r0, c0), (r1, c1) = free[0], free[-1]
    field = EnergyField(_map_scene(grid, (c0, r0), (c1, r1)), engine="numpy")
    assert field.support_index.geo[3] > 0  # indexed: the test is about the indexed path
    return field


def _sweep(field: EnergyField) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """One sweep's candidates, as the numpy search asks them: each free node's five positions."""
    path = initial_path(field, 40)
    moves = np.concatenate([np.zeros((1, 2)), field.T * np.eye(2), -field.T * np.eye(2)])
    q = path[1:-1, None, :] + moves[None]
    return q, path[:-2, None, :], path[2:, None, :], len(path)


def test_segment_energies_use_the_index_not_the_dense_sum(maze_field: EnergyField, monkeypatch) -> None:
    q, prev, nxt, n = _sweep(maze_field)
    dense_keep = np.ones((len(q), 1, maze_field.shapes.count), dtype=bool)  # a keep mask takes the dense sum
    dense = maze_field.local_energy(q, prev, nxt, n, dense_keep)

    def no_dense(*args, **kwargs):
        raise AssertionError("the dense (every obstacle) evaluation was asked")

    monkeypatch.setattr(EnergyField, "_layers", no_dense)
    indexed = maze_field.local_energy(q, prev, nxt, n)
    total = maze_field.energies(initial_path(maze_field, 40))  # the records' energies too
    np.testing.assert_allclose(indexed, dense, rtol=1e-12, atol=1e-14)  # only the additions' order differs
    assert total.collision > 0


def test_chunks_change_no_bit(maze_field: EnergyField, monkeypatch) -> None:
    rng = np.random.default_rng(0)
    b = maze_field.bounds
    pts = rng.uniform([b.xmin, b.ymin], [b.xmax, b.ymax], (3000, 2))
    whole = spatial.sparse_density(maze_field, pts, 1.0)
    seen = []
    real = spatial._pair_chunks

    def count(*args):
        for part in real(*args):
            seen.append(part)
            yield part

    monkeypatch.setattr(budget, "_PER_ARRAY", 4096)  # chunks of ~100 pairs
    monkeypatch.setattr(spatial, "_pair_chunks", count)
    chunked = spatial.sparse_density(maze_field, pts, 1.0)
    assert len(seen) > 10 and seen[0].start == 0 and seen[-1].stop == len(pts)
    assert all(a.stop == b.start for a, b in itertools.pairwise(seen))
    assert whole is not None and chunked is not None
    assert np.array_equal(whole, chunked)
    assert np.count_nonzero(whole) > 100


def test_left_out_pairs_are_the_zero_ones(maze_field: EnergyField) -> None:
    """The pairs a bucket lists but whose box misses the point add exactly 0: the kept pairs' sum is the
    dense sum."""
    rng = np.random.default_rng(1)
    b = maze_field.bounds
    pts = rng.uniform([b.xmin, b.ymin], [b.xmax, b.ymax], (500, 2))
    o, depth = maze_field._layers(pts)
    ramp = np.maximum(1.0 + depth / maze_field.T, 0.0)
    dense = o.sum(axis=-1) + ramp.sum(axis=-1)
    pt, o_s, depth_s = spatial.sparse_layers(maze_field, pts, maze_field.support_index)
    listed = len(spatial.point_pairs(maze_field.support_index, pts)[0])
    assert len(pt) < listed  # some listed pairs were left out
    assert np.count_nonzero(o.sum(axis=-1)) > 50
    g = np.bincount(pt, weights=o_s + np.maximum(1.0 + depth_s / maze_field.T, 0.0), minlength=len(pts))
    np.testing.assert_allclose(g, dense, rtol=1e-12, atol=1e-14)


def test_exact_tests_on_the_near_obstacles_answer_as_on_all() -> None:
    grid = generate.random_map(24, 24, 0.25, seed=5)
    free = _free_cells(grid)
    field = EnergyField(_map_scene(grid, tuple(free[0][::-1]), tuple(free[-1][::-1])), engine="numpy")
    shapes = field.exact_shapes
    test = _Exact(shapes, None, 0.0)
    rng = np.random.default_rng(2)
    answers = []
    for _ in range(60):
        a = rng.uniform(0, 24, 2)
        b = a + rng.normal(0, 3, (5, 2))
        need = float(rng.choice([0.0, 0.2, 0.5]))
        got = test.clears(a, b, need)
        want = segments_clear(shapes, np.repeat(a[None], 5, axis=0), b, need)
        assert np.array_equal(got, want)
        answers.extend(got)
    assert 0 < sum(answers) < len(answers)  # both answers met


def test_a_maze_plans_collision_free_on_numpy() -> None:
    grid = generate.maze_map(16, 16, seed=1)
    free = _free_cells(grid)
    start, goal = tuple(free[0][::-1]), tuple(free[-1][::-1])
    res = plan(_map_scene(grid, start, goal), engine="numpy")
    assert res.collision_free and res.stop_reason != "no_path"
    assert res.min_clearance >= 0


def test_a_map_with_few_rectangles_is_indexed_a_scene_is_not() -> None:
    occ = np.zeros((10, 10), dtype=bool)
    occ[2, 1:8] = occ[6, 3:10] = True  # two walls: two rectangles
    grid = generate.OccupancyGrid(occ, resolution=1.0, source="test")
    field = EnergyField(_map_scene(grid, (0, 0), (9, 9)), engine="numpy")
    assert 0 < field.shapes.count < spatial.INDEX_MIN
    assert field.support_index.geo[3] > 0  # a map's cells: indexed whatever their count
    plain = load_scenario("two-obstacles")
    assert EnergyField(plain, engine="numpy").support_index.geo[3] == 0  # off a map: below INDEX_MIN, dense
    pts = np.random.default_rng(3).uniform(0, 10, (400, 2))
    o, depth = field._layers(pts)
    dense = o.sum(axis=-1) + np.maximum(1.0 + depth / field.T, 0.0).sum(axis=-1)
    np.testing.assert_allclose(field.density(pts), dense, rtol=1e-12, atol=1e-14)


def test_T_on_a_map_follows_the_room_the_radius_leaves() -> None:
    from fds_core.maps.scale import MAP_T_CELLS, ROOM_FLOOR, room

    assert room(1.0, 0.0) == 1.0  # radius 0: the cell itself, as before
    assert room(1.0, 0.3) == pytest.approx(0.4)  # a one-cell corridor less the robot's width
    assert room(0.05, 0.015) == pytest.approx(0.02)  # in map units
    assert room(1.0, 0.8) == pytest.approx(0.4)  # one-cell corridors closed: the two-cell one's room
    assert room(1.0, 0.5) == pytest.approx(1.0)
    assert room(1.0, 0.499) == pytest.approx(ROOM_FLOOR)  # never 0
    occ = np.zeros((12, 12), dtype=bool)
    occ[5, :9] = True
    grid = generate.OccupancyGrid(occ, resolution=1.0, source="test")
    sc = _map_scene(grid, (1, 1), (10, 10), robot_radius=0.3)
    assert EnergyField(sc, engine="numpy").T == pytest.approx(MAP_T_CELLS * 0.4)
    # the reading before (0.4 of a cell whatever the radius) stays available; a given T wins
    assert EnergyField(sc.with_planner(map_lengths="cell"), engine="numpy").T == pytest.approx(MAP_T_CELLS)
    assert EnergyField(sc.with_planner(T=0.25), engine="numpy").T == 0.25
    assert EnergyField(sc.with_planner(robot_radius=0.0), engine="numpy").T == pytest.approx(MAP_T_CELLS)


def test_an_end_beside_a_wall_at_a_radius_does_not_kink_the_path() -> None:
    """A 2-cell aisle, the ends in the cells beside its lower wall, at radius 0.3 of a cell: the ends sit 0.2
    of a cell from the grown wall.  With T = 0.4 of the room the plan runs nearly straight along the aisle."""
    occ = np.ones((6, 30), dtype=bool)
    occ[2:4, 1:29] = False  # rows 2 and 3 (from the top) free: an aisle two cells high
    grid = generate.OccupancyGrid(occ, resolution=1.0, source="test")
    sc = _map_scene(grid, (1, 3), (28, 3), robot_radius=0.3)
    res = plan(sc, engine="numpy")
    assert res.collision_free and res.min_clearance > 0
    assert res.path_length <= 1.005 * 27.0  # (0.4 of a whole cell: 27.41, the ends kinked toward the middle)


@pytest.mark.parametrize("cell", [0.1, 0.05, 0.3, 1.0])
def test_a_radius_of_whole_half_cells_leaves_a_whole_cell(cell: float) -> None:
    from fds_core.maps.scale import room

    for halves in range(1, 9):  # 2r = k·c in exact arithmetic, whatever the rounding of r
        assert room(cell, halves * cell / 2) == pytest.approx(cell)
