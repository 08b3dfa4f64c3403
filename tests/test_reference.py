"""The literal reference loop against the default planner, where their semantics match.

With ``order="sequential"``, ``tolerance=0``, ``adaptive_step=False``, ``symmetry_break=False`` and
the multilevel search and the global stage off, the default planner is the paper's loop: same moves, same
iterations, same path.
The scenes are deliberately asymmetric, so no two moves tie.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import scenario

from fds_core.energy import EnergyField
from fds_core.reference import reference_plan
from fds_core.scenario import PlannerSettings
from fds_core.search import TIE_TOLERANCE, plan, straight_path

SCENES = {
    "circle": scenario([{"type": "circle", "center": [5.3, 4.6], "radius": 1.8}], start=(0.5, 1.0), goal=(9.5, 9.0)),
    "rectangle": scenario(
        [{"type": "rectangle", "center": [5.0, 5.2], "size": [3.0, 1.2], "angle": 20}],
        start=(1.0, 2.0),
        goal=(9.0, 8.5),
    ),
    "two": scenario(
        [
            {"type": "circle", "center": [3.6, 4.2], "radius": 1.2},
            {"type": "polygon", "vertices": [[6.0, 5.0], [7.8, 6.1], [6.4, 7.6]]},
        ],
        start=(0.5, 0.5),
        goal=(9.0, 9.5),
    ),
}

MATCHING = dict(
    order="sequential", tolerance=0.0, adaptive_step=False, symmetry_break=False, multilevel=False, global_stage=False
)


def ours(nodes: int, **kw) -> PlannerSettings:
    """The default energy readings (given explicitly), under the paper's loop."""
    base = dict(
        nodes=nodes,
        T=0.4,
        circle_form="boundary",
        second_layer="scaled",
        energy_units="map",
        path_energy="normalized",
        collision_energy="line",
        collision_weight=2.0,
        interior_slope=1.0,
        segment_samples=4,
        max_iterations=150,
        **MATCHING,
    )
    base.update(kw)
    return PlannerSettings(**base)


def literal(nodes: int, **kw) -> PlannerSettings:
    return PlannerSettings.paper(**{"nodes": nodes, "T": 1.0, "max_iterations": 150, **kw})


CASES = [
    ("circle", ours(12, step_mode="fixed", step=0.1)),
    ("circle", ours(14, step_mode="variable", l0=1.0)),
    ("rectangle", ours(12, step_mode="fixed", step=0.08)),
    ("rectangle", ours(10, step_mode="variable", l0=1.5, collision_energy="mean")),
    ("two", ours(16, step_mode="fixed", step=0.1, collision_energy="sum", path_energy="raw")),
    ("two", ours(12, step_mode="variable", l0=1.0)),
    ("circle", literal(12, step_mode="fixed", step=0.05)),
    ("circle", literal(12, step_mode="variable", l0=0.2, T=0.5)),
    ("rectangle", literal(10, step_mode="fixed", step=0.1, T=0.3)),
    ("two", literal(14, step_mode="variable", l0=0.2, T=0.3)),
]


@pytest.mark.parametrize(("scene", "settings"), CASES, ids=[f"{n}-{i}" for i, (n, _) in enumerate(CASES)])
def test_reference_and_default_planner_agree(scene, settings):
    sc = SCENES[scene]
    ref = reference_plan(sc, settings)
    fds = plan(sc, settings)
    assert ref.planner == "reference"
    assert ref.iterations > 1, "the case should exercise the search"
    assert ref.iterations == fds.iterations
    assert ref.stop_reason == fds.stop_reason
    np.testing.assert_allclose(fds.path, ref.path, atol=1e-9, rtol=0)
    np.testing.assert_allclose(fds.energy_history, ref.energy_history, rtol=1e-9, atol=1e-12)
    assert [r.moved for r in fds.history] == [r.moved for r in ref.history]
    np.testing.assert_allclose([r.step for r in fds.history], [r.step for r in ref.history], rtol=1e-9)
    # both start from the straight line, and the path moved
    np.testing.assert_allclose(ref.initial_path, straight_path(np.array(sc.start), np.array(sc.goal), settings.nodes))
    assert np.abs(ref.path - ref.initial_path).max() > 0.25
    assert ref.final_energy < ref.initial_energy


def _no_single_move_improves(sc, settings, path, step):
    field = EnergyField(sc, settings)
    b = sc.bounds
    e0 = field.total(path)
    tol = TIE_TOLERANCE * max(1.0, abs(field.total(straight_path(np.array(sc.start), np.array(sc.goal), len(path)))))
    checked = 0
    for i in range(1, len(path) - 1):
        for d in ((step, 0.0), (0.0, step), (-step, 0.0), (0.0, -step)):
            q = path[i] + d
            if not (b.xmin <= q[0] <= b.xmax and b.ymin <= q[1] <= b.ymax):
                continue
            moved = path.copy()
            moved[i] = q
            assert field.total(moved) >= e0 - tol, f"moving node {i} by {d} lowers the energy"
            checked += 1
    return checked


@pytest.mark.parametrize(
    ("scene", "settings"),
    [
        ("circle", literal(12, step_mode="fixed", step=0.05)),
        ("rectangle", ours(12, step_mode="fixed", step=0.08)),
        ("two", ours(16, step_mode="fixed", step=0.1, collision_energy="sum", path_energy="raw")),
    ],
)
def test_reference_ends_where_no_single_move_helps(scene, settings):
    sc = SCENES[scene]
    ref = reference_plan(sc, settings)
    assert ref.stop_reason == ("converged" if ref.collision_free else "in_collision")
    assert ref.history[-1].moved == 0
    assert _no_single_move_improves(sc, settings, ref.path, settings.step) >= 4 * (settings.nodes - 2) - 2


def test_reference_respects_max_iterations():
    sc = SCENES["circle"]
    s = literal(12, step_mode="fixed", step=0.01, max_iterations=3)
    ref = reference_plan(sc, s)
    assert ref.iterations == 3 and ref.stop_reason == "max_iterations"
    assert len(ref.energy_history) == 4


def test_reference_keeps_the_path_inside_bounds():
    # the goal sits in a corner and the obstacle pushes the path towards the walls
    sc = scenario(
        [{"type": "circle", "center": [1.2, 1.1], "radius": 0.9}],
        bounds=(0, 3, 0, 3),
        start=(0.0, 0.0),
        goal=(3.0, 3.0),
    )
    s = ours(10, step_mode="fixed", step=0.2, T=0.1, max_iterations=80)
    for result in (reference_plan(sc, s), plan(sc, s)):
        assert (result.path >= 0).all() and (result.path <= 3).all()
