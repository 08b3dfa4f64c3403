"""The global stage's route pulled tight through its turns (fds_core.roadmap.tighten, on a map by
fds_core.maproute): shorter than the octile path in one-cell corridors, the robot's disc kept clear (exact).

The maps are made here: a staircase corridor one cell wide (the octile path, cutting no corner, cannot take
a single diagonal in it) and a serpentine of one-cell lanes (180° turns at the lanes' ends).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import serpentine

from fds_core.energy import EnergyField
from fds_core.geometry import compile_shapes, path_clearance, path_length, scenario_shapes, segment_clearance
from fds_core.maproute import _Exact, field_seeds
from fds_core.maps import OccupancyGrid, octile_path_cells
from fds_core.mapscene import MapSpec
from fds_core.roadmap import tighten
from fds_core.scenario import Rectangle, revalidate


def _stairs(steps: int = 5, run: int = 2) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """A one-cell corridor from the bottom-left, ``run`` cells right then ``run`` up, ``steps`` times; its
    end cells (col, row)."""
    n = steps * run + 3
    occ = np.ones((n, n), dtype=bool)
    row, col = n - 2, 1
    occ[row, col] = False
    for _ in range(steps):
        for _ in range(run):
            col += 1
            occ[row, col] = False
        for _ in range(run):
            row -= 1
            occ[row, col] = False
    return occ, (1, n - 2), (col, row)


def _serpentine() -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """The serpentine maze (:func:`support.serpentine`), from its top-left cell to its bottom-left one."""
    return serpentine(), (0, 0), (0, 10)


@pytest.mark.parametrize("maze", [_stairs, _serpentine])
@pytest.mark.parametrize("radius", [0.0, 0.2])
@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_the_route_through_one_cell_corridors_beats_the_octile_path_and_keeps_the_disc_clear(
    maze, radius: float, engine: str
) -> None:
    occ, s, g = maze()
    grid = OccupancyGrid(occ, resolution=1.0, source="test")
    sc = revalidate(
        {
            "name": "t",
            "map": MapSpec.of_grid(grid),
            "start": list(grid.cell_center(*s)),
            "goal": list(grid.cell_center(*g)),
            "planner": {"robot_radius": radius},
        }
    )
    octile = octile_path_cells(grid, s, g, radius).length
    assert math.isfinite(octile)
    seeds = field_seeds(EnergyField(sc, engine=engine), np.array(sc.start), np.array(sc.goal))
    paths = [sd.path for sd in seeds if sd.path is not None]
    assert paths
    shapes = scenario_shapes(sc)
    for p in paths:  # every seed: from start to goal, the disc clear of the cells' squares (exact)
        assert np.array_equal(p[0], sc.start) and np.array_equal(p[-1], sc.goal)
        assert path_clearance(shapes, p) > radius
    route = min(path_length(p) for p in paths)
    # Any-angle through the turns: the octile path keeps to cell centres (the staircase's is Manhattan, 20).
    assert route < (0.85 if maze is _stairs else 0.98) * octile


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_tighten_wraps_a_corner_at_the_clearance_asked(engine: str) -> None:
    # A unit square; the path goes round its top-left corner (0, 1) by way of (-1, 2).
    shapes = compile_shapes([Rectangle(center=(0.5, 0.5), size=(1.0, 1.0))])
    compiled = None
    if engine == "numba":
        from fds_core.kernel import exact as compiled
    test = _Exact(shapes, compiled, 0.0)
    a, b = np.array([-1.0, 0.5]), np.array([0.5, 1.3])  # their segment passes 0.03 from the corner
    need = 0.1
    out = tighten(test, np.array([a, [-1.0, 2.0], b]), need)
    assert np.array_equal(out[0], a) and np.array_equal(out[-1], b)
    taut = math.hypot(1.0, 0.5) + math.hypot(0.5, 0.3)  # the string pulled round the corner itself
    assert len(out) == 3 and taut < path_length(out) < taut + 0.1
    assert segment_clearance(shapes, out[:-1], out[1:]).min() > need
    # A path whose ends see each other (0.35 from the square) becomes that segment.
    assert len(tighten(test, np.array([a, [-1.0, 0.0], [-1.0, -1.0], [0.5, -1.0]]), need)) == 2


def test_one_pass_of_square_gaps_blocks_the_same_cells_at_every_smaller_radius() -> None:
    from fds_core.maps import clearance_blocked, generate
    from fds_core.maps.rects import blocked_within, square_gaps

    grid = generate.random_map(40, 30, 0.2, seed=3)
    for widest in (0.4, 1.3, 2.7):
        gaps = square_gaps(grid, widest)
        for radius in (0.0, 0.2, 0.5, widest * 0.6, widest):
            assert np.array_equal(blocked_within(grid, gaps, radius), clearance_blocked(grid, radius))
