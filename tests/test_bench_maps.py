"""``fds bench --maps``: the table's schema on a quick run (figures, never timings, asserted)."""

from __future__ import annotations

import json
import math

import numpy as np

from fds_core.bench import maps
from fds_core.maps import clearance_blocked, octile_path_cells


def test_pairs_are_free_at_the_radius_and_seeded() -> None:
    grid = maps.make_map("room", 32, seed=0)
    a = maps.pairs(grid, 5, seed=3, radius=0.6)
    assert a == maps.pairs(grid, 5, seed=3, radius=0.6)
    blocked = clearance_blocked(grid, 0.6)
    for (sc, sr), (gc, gr) in a:
        assert not blocked[sr, sc] and not blocked[gr, gc]


def test_a_quick_maps_bench_has_its_table(tmp_path) -> None:
    out = maps.maps_bench(quick=True, maps=[("room", 32)], with_ompl=False)
    json.dumps(out)  # JSON-safe
    (row,) = out["rows"]
    assert row["map"] == "room-32" and row["planner"] == "fds" and row["pairs"] == 2
    assert set(row) >= {"solved", "connected", "median_ratio", "max_ratio", "median_clearance", "median_ms"}
    grid = maps.make_map("room", 32, seed=0)
    cells = maps.pairs(grid, 2, seed=1000, radius=0.0)  # the bench's seed for its first map
    for run in out["runs"]:
        assert run["connected"] == math.isfinite(octile_path_cells(grid, *cells[run["pair"]], 0.0).length)
        if run["success"]:
            assert run["clearance"] > 0 and run["ratio"] == run["length"] / run["octile"]
    names = [t["target"] for t in out["targets"]]
    assert names[:3] == [
        "connected pairs planned collision-free (%)",
        "length / octile, median",
        "length / octile, worst",
    ]
    assert "| room-32 | fds |" in out["markdown"]
    assert maps.plot_maps(out, tmp_path / "maps.png") and (tmp_path / "maps.png").stat().st_size > 0


def test_a_map_scene_is_judged_on_the_cells() -> None:
    grid = maps.make_map("maze", 32, seed=0)
    ((s, g),) = maps.pairs(grid, 1, seed=5, radius=0.0)
    sc = maps.scene(grid, s, g, 0.0, "maze")
    straight = np.array([sc.start, sc.goal])
    ok, c = maps._judge(sc, straight)
    assert not ok and c is not None and c <= 0  # a maze's straight line crosses walls
