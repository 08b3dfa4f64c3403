"""At a robot radius on a map, a pair no disc can join is ``no_path`` at once (fds_core.maps.disc_can_join).

The maps are made here: a wall with a door whose width against the disc's is known by hand, and random grids
against which the cells' bound is checked at points drawn inside them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fds_core import maps, roadmap
from fds_core.cli import main
from fds_core.maps import OccupancyGrid
from fds_core.maps.rects import centre_gaps
from fds_core.mapscene import MapSpec
from fds_core.planners import REGISTRY
from fds_core.scenario import revalidate


def _door(door: int, side: int = 30) -> np.ndarray:
    """A wall one cell thick down column 15, a door of ``door`` cells (rows 10 on) in it."""
    occ = np.zeros((side, side), dtype=bool)
    occ[:, 15] = True
    occ[10 : 10 + door, 15] = False
    return occ


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.integers(2, 12), st.integers(0, 2**31), st.floats(0.3, 3.0), st.sampled_from([1.0, 0.05]))
def test_no_point_of_a_cell_the_bound_drops_holds_the_disc(
    w: int, h: int, seed: int, r_cells: float, res: float
) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < 0.2
    g = OccupancyGrid(occ, res, (0.5, -2.0))
    radius = r_cells * res
    gaps = centre_gaps(g, radius)
    if gaps is None:
        return
    for _ in range(60):  # a point anywhere in the map: its cell is kept whenever the disc fits there
        x, y = g.origin[0] + rng.random() * w * res, g.origin[1] + rng.random() * h * res
        cell = g.cell_of(x, y)
        assert cell is not None
        if maps.distance_to_blocked(g, x, y) > radius:
            assert not occ[cell[1], cell[0]] and gaps[cell[1], cell[0]] > r_cells**2


def test_a_door_as_wide_as_the_disc_is_shut_and_a_wider_one_open(octile_engine: str) -> None:
    g = OccupancyGrid(_door(2))
    s, t = (5, 11), (25, 11)
    assert not maps.disc_can_join(g, 1.0, s, t)  # the disc only touches both sides of a 2-cell door
    assert maps.disc_can_join(g, 0.9, s, t)  # it fits between them (though no cell centre keeps 0.9)
    assert not maps.octile_path_cells(g, s, t, 0.9).found
    assert maps.disc_can_join(OccupancyGrid(_door(3)), 1.4, s, t)
    assert not maps.disc_can_join(OccupancyGrid(_door(0)), 0.1, s, t)
    with pytest.raises(maps.MapError, match="radius"):
        maps.disc_can_join(g, 0.0, s, t)


def test_a_pair_no_disc_joins_is_no_path_without_the_generic_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_grid(*args: object, **kw: object) -> None:
        raise AssertionError("the generic grid was asked")

    monkeypatch.setattr(roadmap, "_Grid", no_grid)
    grid = OccupancyGrid(_door(2), source="door")
    sc = revalidate(
        {"name": "t", "map": MapSpec.of_grid(grid), "start": [5.5, 18.5], "goal": [25.5, 18.5],
         "planner": {"robot_radius": 1.0}}
    )  # fmt: skip
    for engine in ("numpy", "numba"):
        res = REGISTRY["fds"].plan(sc, engine=engine)
        assert res.stop_reason == "no_path" and "robot radius 1" in res.note
        assert not res.collision_free


def test_at_a_radius_the_door_a_disc_fits_through_is_planned() -> None:
    grid = OccupancyGrid(_door(3), source="door")
    sc = revalidate(
        {"name": "t", "map": MapSpec.of_grid(grid), "start": [5.5, 18.5], "goal": [25.5, 18.5],
         "planner": {"robot_radius": 1.2}}
    )  # fmt: skip
    res = REGISTRY["fds"].plan(sc, engine="numba")
    assert res.collision_free and res.min_clearance > 0 and not math.isnan(res.min_clearance)


def test_bench_radius_is_for_the_maps_bench(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--radius", "0.3"]) == 2
    assert "--radius" in capsys.readouterr().err
    assert main(["bench", "--maps", "--radius", "-1"]) == 2


def test_a_door_the_disc_fits_though_no_cell_centre_does_is_planned() -> None:
    # A 2-cell door in a wall down column 60 of 120: its cells' centres keep 0.5 from its sides, its middle
    # 1.0; a disc of 0.8 passes only off the cells' centres.  The map stage's cells split three a side find
    # it; the generic grid's cells (120/256 a side, a centre free 0.35 beyond the radius) did not.
    occ = np.zeros((120, 120), dtype=bool)
    occ[:, 60] = True
    occ[40:42, 60] = False  # rows 40–41 from the top: y 78–80
    grid = OccupancyGrid(occ, source="door")
    sc = revalidate(
        {"name": "t", "map": MapSpec.of_grid(grid), "start": [40.5, 70.5], "goal": [80.5, 90.5],
         "planner": {"robot_radius": 0.8}}
    )  # fmt: skip
    assert not maps.octile_path_cells(grid, (40, 49), (80, 29), 0.8).found
    assert maps.disc_can_join(grid, 0.8, (40, 49), (80, 29))
    for engine in ("numpy", "numba"):
        res = REGISTRY["fds"].plan(sc, engine=engine)
        assert res.collision_free and res.min_clearance > 0, (engine, res.stop_reason, res.note)
        through = [p for p in res.path if 60 <= p[0] <= 61]
        assert through and all(78 < p[1] < 80 for p in through)


def test_beside_the_scenarios_own_obstacles_the_map_is_not_split(monkeypatch: pytest.MonkeyPatch) -> None:
    from fds_core import maproute

    def no_split(*args: object, **kw: object) -> None:
        raise AssertionError("the split map was searched")

    occ = np.zeros((120, 120), dtype=bool)
    occ[:, 60] = True
    occ[40:42, 60] = False
    grid = OccupancyGrid(occ, source="door")
    doc = {"name": "t", "map": MapSpec.of_grid(grid), "start": [40.5, 70.5], "goal": [80.5, 90.5],
           "planner": {"robot_radius": 0.8}}  # fmt: skip
    sc = revalidate(doc | {"obstacles": [{"type": "circle", "center": [10, 10], "radius": 1, "velocity": [0, 0.1]}]})
    monkeypatch.setattr(maproute, "_finer_seed", no_split)
    REGISTRY["fds"].plan(sc, engine="numba")  # the generic grid decides, as before
    with pytest.raises(AssertionError, match="split"):
        REGISTRY["fds"].plan(revalidate(doc), engine="numba")
