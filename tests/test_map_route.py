"""The global stage on a map (fds_core.maproute), the node count a winding route gets, and the map-scale T.

The maps are made here, small enough to know their routes by hand: a serpentine of one-cell walls whose only
route turns more often than the path has nodes, a wall with one door two cells wide on a map too large for
the generic roadmap's grid to pass it, a wall with no door.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import serpentine

from fds_core.energy import EnergyField
from fds_core.geometry import path_clearance, scenario_shapes
from fds_core.maproute import field_seeds
from fds_core.maps import OccupancyGrid
from fds_core.maps.scale import MAP_T_CELLS
from fds_core.mapscene import MapSpec
from fds_core.planners import REGISTRY
from fds_core.roadmap import resample
from fds_core.scenario import revalidate


def _scene(occ: np.ndarray, start, goal, res: float = 1.0, **planner) -> object:
    grid = OccupancyGrid(occ, resolution=res, source="test")
    return revalidate(
        {"name": "t", "map": MapSpec.of_grid(grid), "start": list(start), "goal": list(goal), "planner": planner}
    )


def _serpentine() -> np.ndarray:
    return serpentine()


def _door(side: int, door: int | None) -> np.ndarray:
    """A wall two cells thick down the middle column pair; a door of ``door`` cells in its middle (or none)."""
    occ = np.zeros((side, side), dtype=bool)
    occ[:, side // 2 : side // 2 + 2] = True
    if door is not None:
        occ[side // 2 : side // 2 + door, side // 2 : side // 2 + 2] = False
    return occ


def test_a_winding_route_gets_a_node_per_corner_and_cuts_no_wall() -> None:
    # From the top-left cell to the bottom-left one: the only way zigzags through all six lanes.
    sc = _scene(_serpentine(), (0.5, 10.5), (0.5, 0.5), nodes=8)
    field = EnergyField(sc, engine="numpy")
    seeds = field_seeds(field, np.array(sc.start), np.array(sc.goal))
    shapes = scenario_shapes(sc)
    route = seeds[0].path
    assert route is not None and len(route) > 8 and path_clearance(shapes, route) > 0
    # Eight nodes spaced by arc length (what the stage did before) cut the corners through the walls.
    assert path_clearance(shapes, resample(route, 8)) <= 0
    res = REGISTRY["fds"].plan(sc, engine="numpy")
    assert res.stop_reason == "converged"
    assert len(res.path) >= len(route)
    assert path_clearance(shapes, res.path) > 0


def test_a_two_cell_door_on_a_large_map_is_found() -> None:
    # 300 × 300 cells: the generic grid (96, then 256 cells a side) is wider than the door in places.
    occ = _door(300, 2)
    sc = _scene(occ, (20.5, 20.5), (280.5, 280.5))
    field = EnergyField(sc, engine="numpy")
    seeds = field_seeds(field, np.array(sc.start), np.array(sc.goal))
    path = seeds[0].path
    assert path is not None and path_clearance(scenario_shapes(sc), path) > 0
    # It passes through the door: x crosses the wall (150–152) only where y is in the door (148–150).
    cross = [p for p in path if 150 <= p[0] <= 152]
    assert all(148 < p[1] < 150 for p in cross)
    res = REGISTRY["fds"].plan(sc, engine="numpy")
    assert res.collision_free and path_clearance(scenario_shapes(sc), res.path) > 0


def test_a_wall_without_a_door_is_no_path_said_plainly() -> None:
    sc = _scene(_door(40, None), (5.5, 20.5), (35.5, 20.5))
    field = EnergyField(sc, engine="numpy")
    seeds = field_seeds(field, np.array(sc.start), np.array(sc.goal))
    assert seeds[0].path is None and "free cells" in seeds[0].reason
    res = REGISTRY["fds"].plan(sc, engine="numpy")
    assert res.stop_reason == "no_path" and "free cells" in res.note


def test_the_map_stage_keeps_clear_of_the_scenarios_own_obstacles() -> None:
    # Two doors; a circle of the scenario's own shuts the nearer one.
    occ = _door(40, None)
    occ[10:12, 20:22] = False  # door near y = 29
    occ[30:32, 20:22] = False  # door near y = 9
    grid = OccupancyGrid(occ, source="two-doors")
    sc = revalidate(
        {
            "map": MapSpec.of_grid(grid),
            "start": [5.5, 28.5],
            "goal": [35.5, 28.5],
            "obstacles": [{"type": "circle", "center": [21.0, 29.0], "radius": 1.5}],
        }
    )
    field = EnergyField(sc, engine="numpy")
    path = field_seeds(field, np.array(sc.start), np.array(sc.goal))[0].path
    assert path is not None and path_clearance(scenario_shapes(sc), path) > 0
    assert min(p[1] for p in path) < 10  # through the far door


def test_the_route_stays_inside_given_bounds() -> None:
    occ = _door(40, 2)
    sc = revalidate(
        {
            "map": MapSpec.of_grid(OccupancyGrid(occ, source="door")),
            "bounds": {"xmin": 0, "ymin": 10, "xmax": 40, "ymax": 30},
            "start": [5.5, 28.5],
            "goal": [35.5, 28.5],
        }
    )
    path = field_seeds(EnergyField(sc, engine="numpy"), np.array(sc.start), np.array(sc.goal))[0].path
    assert path is not None
    assert path[:, 1].min() >= 10 and path[:, 1].max() <= 30


@pytest.mark.parametrize("res", [1.0, 0.05])
def test_T_on_a_map_follows_its_cell(res: float) -> None:
    occ = _door(40, 2)
    sc = _scene(occ, (5 * res, 5 * res), (35 * res, 35 * res), res=res)
    assert EnergyField(sc, engine="numpy").T == pytest.approx(MAP_T_CELLS * res)
    # The reading before (the map's longer side / 50) stays available, and a given T wins over both.
    extent = sc.with_planner(map_lengths="extent")
    assert EnergyField(extent, engine="numpy").T == pytest.approx(40 * res / 50)
    given = sc.with_planner(T=0.3)
    assert EnergyField(given, engine="numpy").T == 0.3


def test_T_off_a_map_is_unchanged() -> None:
    sc = revalidate({"bounds": {"xmin": 0, "ymin": 0, "xmax": 20, "ymax": 10}, "start": [1, 1], "goal": [19, 9]})
    assert EnergyField(sc, engine="numpy").T == pytest.approx(20 / 50)
    assert math.isclose(sc.planner.resolved(sc.bounds, None).T, 0.4)


def test_a_straight_line_through_a_wall_goes_straight_to_the_global_stage() -> None:
    from fds_core.search import _straight_to_roadmap, straight_path

    sc = _scene(_door(40, 2), (5.5, 30.5), (35.5, 30.5))  # the straight line crosses the wall above the door
    field = EnergyField(sc, engine="numpy")
    line = straight_path(np.array(sc.start), np.array(sc.goal), 40)
    assert _straight_to_roadmap(field, line, None)
    assert not _straight_to_roadmap(field, line, line)  # a warm start keeps its direct pass
    assert not _straight_to_roadmap(EnergyField(sc.with_planner(global_stage=False), engine="numpy"), line, None)
    clear = _scene(_door(40, 2), (5.5, 30.5), (5.5, 5.5))  # beside the wall, not through it
    assert not _straight_to_roadmap(
        EnergyField(clear, engine="numpy"), straight_path(np.array(clear.start), np.array(clear.goal), 40), None
    )


def test_the_bench_sets_the_route_against_the_shortest_known_path() -> None:
    from fds_core.bench.maps import MapRun, route_ratios

    def run(planner: str, length: float | None, route: float | None = None) -> MapRun:
        return MapRun(
            "m", 32, planner, 0, 0.0, True, length is not None, "converged", 1.0, 1.0, length, 10.0, None, 0.1, route
        )

    # The octile optimum 10, RRTConnect's path 9.5: the route of 10.45 is 1.1 × the shortest known.
    assert route_ratios([run("fds", 9.8, 10.45), run("rrtconnect", 9.5)]) == [pytest.approx(10.45 / 9.5)]
    assert route_ratios([run("fds", None, None)]) == []
