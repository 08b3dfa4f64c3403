"""The compiled kernel against the numpy planner, the cutoff against its stated bound, the optimum's gradient.

The kernel (numba) and the numpy planner compute the same energy and take the same decisions, so their runs
must agree to rounding, with or without a cutoff.  Tests that need numba skip without it; the numpy side
always runs.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import scenario

from fds_core import kernel, search
from fds_core.energy import EnergyField, energy_gradient
from fds_core.scenario import PlannerSettings, load_scenario, preset_names
from fds_core.scenes import random_scene
from fds_core.search import initial_path, plan

needs_numba = pytest.mark.skipif(not kernel.HAVE_NUMBA, reason="numba is not installed (the `fast` extra)")


def _both(sc, settings=None):
    fast = plan(sc, settings, engine="numba")
    slow = plan(sc, settings, engine="numpy")
    return fast, slow


def _agree(fast, slow) -> None:
    assert fast.iterations == slow.iterations
    assert fast.stop_reason == slow.stop_reason
    np.testing.assert_allclose(fast.path, slow.path, atol=1e-9, rtol=0)
    np.testing.assert_allclose(fast.energy_history, slow.energy_history, rtol=1e-9, atol=1e-12)
    assert [r.moved for r in fast.history] == [r.moved for r in slow.history]
    np.testing.assert_allclose([r.step for r in fast.history], [r.step for r in slow.history], rtol=1e-9)
    assert fast.collision_free == slow.collision_free


TWO = scenario(
    [
        {"type": "circle", "center": [3.6, 4.2], "radius": 1.2},
        {"type": "polygon", "vertices": [[6.0, 5.0], [7.8, 6.1], [6.4, 7.6]]},
        {"type": "rectangle", "center": [7.5, 2.5], "size": [2.0, 0.8], "angle": 25},
    ],
    start=(0.5, 0.5),
    goal=(9.0, 9.5),
)

SETTINGS = {
    "default": {},
    "fixed": {"step_mode": "fixed", "step": 0.07},
    "sequential": {"order": "sequential"},
    "mean": {"collision_energy": "mean"},
    "sum-raw": {"collision_energy": "sum", "path_energy": "raw", "endpoints_in_G": True},
    "literal-circle": {"circle_form": "literal", "interior_slope": 0.0},
    "squared-unit": {"circle_form": "squared", "second_layer": "unit"},
    "cutoff-3": {"cutoff": 3.0},
    "cutoff-1-fixed": {"cutoff": 1.0, "step_mode": "fixed", "step": 0.05},
    "cutoff-2-literal": {"cutoff": 2.0, "circle_form": "literal", "interior_slope": 0.0},
    "cutoff-2-mean": {"cutoff": 2.0, "collision_energy": "mean"},
}


@needs_numba
@pytest.mark.parametrize("name", list(SETTINGS))
def test_kernel_and_numpy_planners_agree(name):
    s = TWO.planner.model_copy(update={"nodes": 24, **SETTINGS[name]})
    fast, slow = _both(TWO, s)
    assert fast.iterations > 3
    _agree(fast, slow)


@needs_numba
@pytest.mark.parametrize("name", preset_names())
def test_kernel_and_numpy_agree_on_every_preset(name):
    fast, slow = _both(load_scenario(name))
    _agree(fast, slow)


@needs_numba
def test_kernel_and_numpy_agree_on_the_literal_reading():
    s = PlannerSettings.paper(nodes=14, T=0.5, step_mode="variable", l0=0.3, max_iterations=60)
    _agree(*_both(TWO, s))


@needs_numba
@pytest.mark.parametrize("cutoff", [None, 4.0])
def test_kernel_and_numpy_agree_on_a_generated_scene(cutoff):
    sc = random_scene(12, 60, seed=3).with_planner(cutoff=cutoff)
    _agree(*_both(sc))


@needs_numba
def test_kernel_cancels_within_one_iteration_and_keeps_the_yielded_path():
    """Batches run ahead; a cancel still ends on the last iteration yielded, with its path."""
    sc = load_scenario("paper-static")
    f = EnergyField(sc, engine="numba")
    calls = {"n": 0}

    def cancel() -> bool:
        calls["n"] += 1
        return calls["n"] > 5

    states = list(search.iterate(f, cancel=cancel))
    assert states[-1].stop_reason == "cancelled" and states[-1].iteration == 5
    np.testing.assert_array_equal(states[-1].path, states[-2].path)
    assert f.total(states[-1].path) == pytest.approx(states[-2].record.total, rel=1e-12)


@needs_numba
@pytest.mark.parametrize(
    "update",
    [
        {},
        {"collision_energy": "mean"},
        {"collision_energy": "sum", "endpoints_in_G": True, "path_energy": "raw"},
        {"circle_form": "literal", "energy_units": "raw"},
        {"circle_form": "squared", "second_layer": "unit", "interior_slope": 2.5},
    ],
)
def test_kernel_energies_match_the_energy_field(update):
    f = EnergyField(TWO, TWO.planner.model_copy(update={"segment_samples": 5, **update}))
    rng = np.random.default_rng(1)
    for _ in range(10):
        path = rng.uniform(0, 10, (int(rng.integers(2, 30)), 2))
        L, C, E, G = kernel.energies(f, path)
        e = f.energies(path)
        assert L == pytest.approx(e.path, rel=1e-12)
        assert C == pytest.approx(e.collision, rel=1e-12, abs=1e-300)
        assert E == pytest.approx(e.total, rel=1e-12)
        assert G == pytest.approx(f.max_G(path), rel=1e-12, abs=1e-300)


# -- the cutoff's bound ------------------------------------------------------------------------------------


def _spread_vs_bound(sc, cutoff: float, nodes: int, step: float, seed: int = 0) -> tuple[float, float, int]:
    """Over every node of a wiggled path: the largest spread of (exact - cutoff) local energies over the
    five compared positions, the stated bound on that spread (2 x comparison_bound), and how many nodes
    left something out."""
    # The paper's field (support None): its far field is where the cutoff's bound matters.
    f = EnergyField(sc, sc.planner.model_copy(update={"cutoff": cutoff, "nodes": nodes, "support": None}))
    rng = np.random.default_rng(seed)
    path = initial_path(f, nodes)
    path[1:-1] += rng.normal(0, 0.2, (nodes - 2, 2))
    idx = np.arange(1, nodes - 1)
    cur = path[idx]
    cand = cur[:, None, :] + step * search.DIRECTIONS[None]
    allq = np.concatenate([cur[:, None, :], cand], axis=1)
    a, b = path[idx - 1], path[idx + 1]
    x0 = np.minimum(np.minimum(a[:, 0], b[:, 0]), cand[:, 2, 0])
    x1 = np.maximum(np.maximum(a[:, 0], b[:, 0]), cand[:, 0, 0])
    y0 = np.minimum(np.minimum(a[:, 1], b[:, 1]), cand[:, 3, 1])
    y1 = np.maximum(np.maximum(a[:, 1], b[:, 1]), cand[:, 1, 1])
    keep, es = kernel.keep_masks(f, x0, y0, x1, y1)
    exact = f.local_energy(allq, a[:, None], b[:, None], nodes)
    cut = f.local_energy(allq, a[:, None], b[:, None], nodes, keep[:, None, :], es[:, None])
    d = exact - cut
    spread = float((d.max(axis=1) - d.min(axis=1)).max())
    left_out = int(((~keep).any(axis=1) | (es != 2).any(axis=(1, 2))).sum())
    return spread, 2 * kernel.comparison_bound(f, nodes), left_out


@pytest.mark.parametrize("cutoff", [1.0, 2.0, 4.0, 8.0])
@pytest.mark.parametrize("scene", ["generated", "polygon", "paper-static"])
def test_cutoff_changes_compared_energies_by_less_than_its_bound(scene, cutoff):
    sc = random_scene(30, 10, seed=2) if scene == "generated" else load_scenario(scene)
    spread, bound, left_out = _spread_vs_bound(sc, cutoff, nodes=60, step=0.1)
    assert left_out > 0, "the case should exercise the cutoff"
    assert spread <= bound
    if cutoff <= 2.0:
        assert spread > 0, "a low cutoff should change something"


def test_cutoff_bound_per_obstacle_is_the_saturation_tail():
    f = EnergyField(TWO, TWO.planner.model_copy(update={"cutoff": 5.0, "support": None}))
    eps = kernel.obstacle_bounds(f)
    tail = math.exp(-5.0) / (4 * f.tau)
    np.testing.assert_allclose(eps, [tail, 3 * tail, 4 * tail])
    assert kernel.comparison_bound(EnergyField(TWO), 20) == 0.0  # no cutoff, no error


def test_far_from_a_circle_its_energy_is_the_far_field_constant_within_the_bound():
    """What lets a distant circle drop out: beyond r + c·T its energy is σ(-0.5/τ) to within ε."""
    sc = scenario([{"type": "circle", "center": [5, 5], "radius": 1.0}])
    c = 3.0
    f = EnergyField(sc, sc.planner.model_copy(update={"cutoff": c, "interior_slope": 1.0, "support": None}))
    far = 1.0 + c * f.T
    ang = np.linspace(0, 2 * np.pi, 50)
    pts = np.concatenate([np.c_[5 + d * np.cos(ang), 5 + d * np.sin(ang)] for d in (far, far + 0.5, 4.0)])
    dens = f.density(pts)
    const = 1.0 / (1.0 + math.exp(0.5 / f.tau))
    assert np.all(np.abs(dens - const) <= kernel.obstacle_bounds(f)[0])


def test_the_polygon_far_field_does_not_vanish():
    """The caution the cutoff respects: beyond an edge a rectangle's energy tends to σ(-0.5/τ), not 0."""
    sc = scenario([{"type": "rectangle", "center": [5, 5], "size": [20.0, 1.0]}], bounds=(-50, 60, -50, 60))
    update = {"T": 0.2, "energy_units": "raw", "interior_slope": 0.0, "support": None}
    f = EnergyField(sc, sc.planner.model_copy(update=update))
    band, corner = f.node_energy(np.array([[5.0, 40.0], [40.0, 40.0]]))
    assert band == pytest.approx(1.0 / (1.0 + math.exp(0.5 / 0.2)), rel=1e-9)
    assert corner == pytest.approx(1.0 / (1.0 + math.exp(1.5 / 0.2)), rel=1e-9)
    # The default support takes the floor off: beyond support·T outside, exactly nothing.
    g = EnergyField(sc, sc.planner.model_copy(update={**update, "support": 2.0}))
    assert g.node_energy(np.array([[5.0, 40.0], [40.0, 40.0], [5.0, 5.5 + 0.41]])).tolist() == [0.0, 0.0, 0.0]


# -- the optimum's analytic gradient ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "update",
    [
        {},
        {"collision_energy": "mean"},
        {"collision_energy": "sum", "endpoints_in_G": True},
        {"circle_form": "literal"},
        {"circle_form": "squared", "path_energy": "raw"},
    ],
)
def test_energy_gradient_matches_finite_differences(update):
    f = EnergyField(TWO, TWO.planner.model_copy(update={"segment_samples": 3, "nodes": 9, **update}))
    rng = np.random.default_rng(5)
    path = initial_path(f, 9) + np.r_[[[0, 0]], rng.normal(0, 0.4, (7, 2)), [[0, 0]]]
    e, g = energy_gradient(f, path)
    assert e == pytest.approx(f.total(path), rel=1e-12)
    h = 1e-6
    for i in range(1, 8):
        for d in range(2):
            p, m = path.copy(), path.copy()
            p[i, d] += h
            m[i, d] -= h
            fd = (f.total(p) - f.total(m)) / (2 * h)
            assert g[i, d] == pytest.approx(fd, rel=1e-5, abs=1e-6)


@pytest.mark.skipif(not kernel.HAVE_NUMBA, reason="needs numba (the fast extra)")
def test_after_warm_up_a_plan_compiles_nothing():
    """The Docker image compiles the kernel at build time by warm_up(): a compiled function a plan calls that
    warm_up missed would compile in every fresh container instead (the smoke test checks that too).

    In a process of its own: in this one, earlier tests have already called every function."""
    code = """
import json
from fds_core import kernel
from fds_core.scenario import load_scenario
from fds_core.search import plan
kernel.warm_up()
def compiled():
    return {n: len(o.signatures) for n, o in vars(kernel).items() if hasattr(o, "signatures")}
before = compiled()
for name in ("thin-wall", "paper-static", "polygon"):  # the global stage, multilevel, polygons
    plan(load_scenario(name))
plan(load_scenario("paper-static").with_planner(step_mode="fixed", step=0.05, nodes=200))
after = compiled()
print(json.dumps({n: [before.get(n), c] for n, c in after.items() if before.get(n) != c}))
"""
    env = {**os.environ, "FDS_KERNEL": "numba"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {}


@needs_numba
def test_compiled_exact_geometry_matches_numpy_geometry():
    """The kernel's clearance (the planner's, the roadmap's) is exact geometry's, to the bit: on paths that
    cross, graze and clear the generated scenes' circles and polygons, segment by segment and along polylines."""
    from fds_core.geometry import compile_shapes, path_clearance, segment_clearance
    from fds_core.scenes import scene_suite

    rng = np.random.default_rng(8)
    crossing = 0
    for g in scene_suite(6, seed=3):
        sh = compile_shapes(g.scenario.obstacles)
        ex = kernel.exact_shapes(sh)
        size = g.scenario.bounds.size
        for k in range(12):
            path = np.ascontiguousarray(g.witness + rng.normal(scale=0.04 * size * (k > 0), size=g.witness.shape))
            fine = np.ascontiguousarray(search.sample_path(path, 60))
            for p in (path, fine):
                want = path_clearance(sh, p)
                assert kernel.polyline_clearance(ex, p, -math.inf) == want  # to the bit: no fused operations
                crossing += want < 0
            A, B = fine[:-1], fine[1:]
            want_s = segment_clearance(sh, A, B).min(axis=1)
            got_s = [kernel.segment_clearance_min(ex, *a, *b, -math.inf) for a, b in zip(A, B, strict=True)]
            np.testing.assert_array_equal(got_s, want_s)
            for need in (0.0, 0.01 * size):
                np.testing.assert_array_equal(kernel.segments_clear(ex, A, B, need), want_s > need)
    assert crossing > 10  # paths into obstacles were compared, not only clear ones
