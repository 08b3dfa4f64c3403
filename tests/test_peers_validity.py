"""The peers' fast validity checker (shapely's) gives the reference checker's answers (numpy's exact geometry),
state by state and motion by motion: on generated scenes of every obstacle kind, on maps, at radius 0 and
with a robot radius, for samples drawn near the obstacles' boundaries as well as anywhere."""

from __future__ import annotations

import numpy as np
import pytest

from fds_core import validity
from fds_core.bench.maps import make_map, pairs, scene
from fds_core.geometry import scenario_shapes
from fds_core.scenario import Scenario, load_scenario, preset_names
from fds_core.scenes import generated_scene

pytest.importorskip("shapely", reason="the fast checker needs shapely (the peers extra)")


def _near_boundaries(sc: Scenario, rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` points within a few hundredths of the map of the obstacles' outlines (and the robot's radius)."""
    sh = scenario_shapes(sc)
    S = sc.bounds.size
    pts = []
    if len(sh.radii):
        k = rng.integers(0, len(sh.radii), n)
        a = rng.uniform(0, 2 * np.pi, n)
        r = sh.radii[k] + sc.planner.robot_radius + rng.normal(0, 0.01 * S, n)
        pts.append(sh.centers[k] + r[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1))
    if len(sh.edge_counts):
        k = rng.integers(0, len(sh.edge_counts), n)
        e = rng.integers(0, sh.edge_counts[k])
        v0 = sh.vertices[k, e]
        v1 = sh.vertices[k, (e + 1) % sh.edge_counts[k]]
        t = rng.uniform(0, 1, n)[:, None]
        pts.append(v0 + t * (v1 - v0) + rng.normal(0, 0.01 * S, (n, 2)))
    return np.concatenate(pts)[:n] if pts else np.zeros((0, 2))


def _agree(sc: Scenario, seed: int, n: int = 400) -> tuple[int, int]:
    """Assert both checkers answer alike on ``n`` states and ``n`` motions; return the valid counts."""
    rng = np.random.default_rng(seed)
    fast, reference = validity.ShapelyChecks(sc), validity.NumpyChecks(sc)
    b = sc.bounds
    lo, hi = np.array([b.xmin, b.ymin]), np.array([b.xmax, b.ymax])
    anywhere = rng.uniform(lo, hi, (n // 2, 2))
    pts = np.clip(np.concatenate([anywhere, _near_boundaries(sc, rng, n - len(anywhere))]), lo, hi)
    states = [tuple(p) for p in pts]
    got = [fast.state(p) for p in states]
    assert got == [reference.state(p) for p in states], sc.name
    ends = np.clip(pts + rng.normal(0, 0.05 * b.size, pts.shape), lo, hi)
    ends[:5] = pts[:5]  # a motion of length 0 is its state
    motions = [(tuple(p), tuple(q)) for p, q in zip(pts, ends, strict=True)]
    moved = [fast.motion(p, q) for p, q in motions]
    assert moved == [reference.motion(p, q) for p, q in motions], sc.name
    assert fast.states == len(states) and fast.motions == len(motions)
    return sum(got), sum(moved)


@pytest.mark.parametrize("radius", [0.0, 0.03])
def test_the_fast_checker_agrees_on_generated_scenes(radius: float) -> None:
    for seed in range(6):
        sc = generated_scene(seed, size=[10.0, 100.0][seed % 2], obstacles=[5, 30, 80][seed % 3]).scenario
        sc = sc.with_planner(robot_radius=radius * sc.bounds.size)
        states, motions = _agree(sc, seed)
        assert 0 < states < 400 and 0 < motions < 400  # both answers occur


def test_the_fast_checker_agrees_on_every_preset() -> None:
    for name in preset_names():
        _agree(load_scenario(name), 11)


@pytest.mark.parametrize(("kind", "side", "radius"), [("maze", 32, 0.0), ("warehouse", 64, 0.0), ("room", 64, 0.6)])
def test_the_fast_checker_agrees_on_maps(kind: str, side: int, radius: float) -> None:
    grid = make_map(kind, side, seed=2)
    start, goal = pairs(grid, 1, seed=5, radius=radius)[0]
    sc = scene(grid, start, goal, radius, f"{kind}-{side}")
    states, motions = _agree(sc, 3)
    assert 0 < states < 400 and 0 < motions < 400


def test_without_obstacles_everything_is_valid() -> None:
    sc = load_scenario("paper-static").model_copy(update={"obstacles": ()})
    fast = validity.ShapelyChecks(sc)
    assert fast.tree is None and not fast.circles
    assert fast.state((1.0, 1.0)) and fast.motion((0.0, 0.0), (5.0, 5.0))


def test_the_peers_plan_with_the_fast_checker() -> None:
    from fds_core import peers

    if not peers.available():
        pytest.skip("OMPL (the peers extra) is not installed")
    r = peers.ompl_plan(load_scenario("paper-static"), "rrtconnect", budget=1.0, seed=1)
    assert r.info["checker"] == "ShapelyChecks" and r.stop_reason == "exact_solution" and r.collision_free
