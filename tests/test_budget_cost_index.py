"""The cost estimate counts what the planner evaluates: with a spatial index a sample meets only its bucket's
obstacles, so a large map is not refused for obstacles its path never meets, while issue 22's scenes without
a support (every obstacle reaches every sample) keep their estimate, warning and refusal."""

from __future__ import annotations

import numpy as np
from budget_scenes import circles, polygons

from fds_core import costs
from fds_core.backend import NUMPY_MS_PER_ITERATION, NUMPY_MS_PER_NEURON_SAMPLE
from fds_core.energy import EnergyField
from fds_core.maps import generate
from fds_core.mapscene import MapSpec, default_endpoints
from fds_core.scenario import Scenario, revalidate
from fds_core.spatial import point_pairs


def _map_scene(grid) -> Scenario:
    spec = MapSpec.of_grid(grid)
    start, goal = default_endpoints(spec)
    return revalidate({"name": "m", "map": spec, "start": list(start), "goal": list(goal)})


def _dense_seconds(scenario: Scenario) -> float:
    """The estimate as it was: every obstacle's neurons at every sample, over the kernel's factor."""
    f = EnergyField(scenario, engine="numpy")
    neurons = len(f.shapes.radii) + int(f.shapes.edge_counts.sum())
    ms = NUMPY_MS_PER_ITERATION + NUMPY_MS_PER_NEURON_SAMPLE * scenario.planner.nodes * f.samples * neurons
    return ms / 1000.0 / costs.KERNEL_SPEEDUP


def test_a_2048_room_map_is_not_refused() -> None:
    scene = _map_scene(generate.room_map(2048, 2048, seed=0))  # about 110,000 rectangles
    cost = costs.assess(scene, "numba")
    assert cost.refuse == "" and cost.warn == ""
    assert cost.seconds < costs.WARN_SECONDS < costs.REFUSE_SECONDS < _dense_seconds(scene)


def test_an_indexed_map_counts_its_buckets_not_its_obstacles() -> None:
    scene = _map_scene(generate.random_map(256, 256, seed=0))
    field = EnergyField(scene, engine="numpy")
    reach = costs.reach(field)
    assert field.shapes.count > 9000 and reach < 100  # ~9,400 rectangles; a bucket lists a few
    assert costs.iteration_seconds(scene, "numba") * 100 < _dense_seconds(scene)
    # numpy's iteration still meets every obstacle there (about 15 s an iteration): it keeps the full count
    assert np.isclose(costs.iteration_seconds(scene, "numpy"), _dense_seconds(scene) * costs.KERNEL_SPEEDUP)
    # an upper bound: no point of the map meets more neurons than the estimate counts
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = field.bounds.xmin, field.bounds.ymin, field.bounds.xmax, field.bounds.ymax
    pts = np.column_stack([rng.uniform(x0, x1, 20_000), rng.uniform(y0, y1, 20_000)])
    pt, obstacle = point_pairs(field.support_index, pts)
    met = np.bincount(pt, weights=field.shapes.edge_counts[obstacle], minlength=len(pts))  # rectangles only
    assert 0 < met.max() <= reach


def test_issue_22s_scenes_without_a_support_keep_their_estimate() -> None:
    for scene in (polygons(500, 64, support=None), circles(500)):
        field = EnergyField(scene, engine="numpy")
        assert costs.reach(field) == len(field.shapes.radii) + int(field.shapes.edge_counts.sum())
        assert np.isclose(costs.iteration_seconds(scene, "numba"), _dense_seconds(scene))
    heavy = costs.assess(polygons(500, 64, support=None), "numba")
    assert heavy.refuse == "" and "each iteration takes about" in heavy.warn
    for huge in (polygons(500, 64, support=None), circles(500)):
        cost = costs.assess(huge.with_planner(nodes=5000, segment_samples=256), "numba")
        assert cost.refuse.startswith("too slow to plan here")
