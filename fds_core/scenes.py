"""Generated scenes for the benchmark and the tests: many obstacles, a fixed seed.

:func:`random_scene` scatters circles and rectangles (the speed sweeps); :func:`generated_scene` and
:func:`scene_suite` build scenes that are solvable by construction, with a witness path certified by
exact geometry (the success tables and the tests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .geometry import Array, compile_shapes, edge_values, path_clearance, path_length, segment_clearance
from .scenario import Circle, Obstacle, Polygon, Rectangle, Scenario, revalidate


def random_scene(obstacles: int, nodes: int = 200, seed: int = 0, size: float = 10.0) -> Scenario:
    """``obstacles`` circles and rectangles (alternating) on a ``size`` x ``size`` map, corner to corner.

    Obstacles are scattered with a fixed seed, kept clear of the start and the
    goal, and sized so that the total area they cover stays about a quarter of
    the map whatever their number.
    """
    rng = np.random.default_rng(seed)
    start, goal = (0.0, 0.0), (size, size)
    scale = size * math.sqrt(0.25 / max(obstacles, 1) / math.pi)
    obs: list[dict[str, object]] = []
    tries = 0
    while len(obs) < obstacles and tries < 100 * obstacles:
        tries += 1
        c = rng.uniform(0.08 * size, 0.92 * size, 2)
        r = scale * rng.uniform(0.6, 1.3)
        if min(math.dist(c, start), math.dist(c, goal)) < r + 0.06 * size:
            continue
        if len(obs) % 2 == 0:
            obs.append({"type": "circle", "center": c.tolist(), "radius": r})
        else:
            w, h = r * rng.uniform(1.2, 2.2), r * rng.uniform(0.5, 1.1)
            obs.append(
                {"type": "rectangle", "center": c.tolist(), "size": [w, h], "angle": float(rng.uniform(-90, 90))}
            )
    return revalidate(
        {
            "name": f"random-{obstacles}-{nodes}-{seed}",
            "description": f"{obstacles} generated obstacles (seed {seed})",
            "bounds": {"xmin": 0, "xmax": size, "ymin": 0, "ymax": size},
            "start": list(start),
            "goal": list(goal),
            "obstacles": obs,
            "planner": {"nodes": nodes},
        }
    )


# --- Solvable generated scenes -------------------------------------------------------------------------

#: The obstacle shapes :func:`generated_scene` draws.
KINDS = ("circle", "rectangle", "polygon")


@dataclass(frozen=True)
class GeneratedScene:
    """A scene with a path known to be collision-free: ``witness`` is an ``(k, 2)`` polyline from the
    scenario's start to its goal whose exact clearance to every obstacle is positive."""

    scenario: Scenario
    witness: Array
    seed: int

    @property
    def witness_length(self) -> float:
        return path_length(self.witness)

    @property
    def witness_clearance(self) -> float:
        return path_clearance(compile_shapes(self.scenario.obstacles), self.witness)


def _rng(seed: int, size: float, obstacles: int, kinds: Sequence[str]) -> np.random.Generator:
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    kind_code = sum(1 << KINDS.index(k) for k in kinds)
    return np.random.default_rng([seed, obstacles, round(size * 1_000_000), kind_code])


def _witness(rng: np.random.Generator, start: Array, goal: Array, size: float) -> Array:
    """Start, one to three waypoints scattered about the start–goal line, goal (all inside the map)."""
    k = int(rng.integers(1, 4))
    ts = np.sort(rng.uniform(0.15, 0.85, k))
    axis = goal - start
    normal = np.array([-axis[1], axis[0]]) / np.linalg.norm(axis)
    offsets = rng.uniform(-0.35, 0.35, k) * size
    mids = start[None] + ts[:, None] * axis[None] + offsets[:, None] * normal[None]
    mids = np.clip(mids, 0.05 * size, 0.95 * size)
    return np.vstack([start, mids, goal])


def _polygon_outline(rng: np.random.Generator, area: float) -> Array:
    """A strictly convex polygon of 3–8 vertices about the origin with the given area."""
    k = int(rng.integers(3, 9))
    gaps = rng.uniform(0.5, 1.5, k)
    angles = rng.uniform(0, 2 * math.pi) + np.cumsum(gaps) * (2 * math.pi / gaps.sum())
    v = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # on the unit circle: strictly convex
    stretch = rng.uniform(1.0, 2.5)
    v = v * np.array([stretch, 1.0 / stretch])  # an affine map keeps it convex
    turn = rng.uniform(0, 2 * math.pi)
    c, s = math.cos(turn), math.sin(turn)
    v = v @ np.array([[c, s], [-s, c]])
    x, y = v[:, 0], v[:, 1]
    a = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))
    return v * math.sqrt(area / a)  # type: ignore[no-any-return]


def _candidate(rng: np.random.Generator, kind: str, center: Array, area: float) -> Obstacle:
    cx, cy = float(center[0]), float(center[1])
    if kind == "circle":
        return Circle(center=(cx, cy), radius=math.sqrt(area / math.pi))
    if kind == "rectangle":
        aspect = rng.uniform(1.0, 4.0)
        h = math.sqrt(area / aspect)
        return Rectangle(center=(cx, cy), size=(aspect * h, h), angle=float(rng.uniform(-90.0, 90.0)))
    if kind == "polygon":
        v = _polygon_outline(rng, area) + center[None]
        return Polygon(vertices=[(float(x), float(y)) for x, y in v])
    raise ValueError(f"kinds: unknown obstacle kind {kind!r} (choose from {', '.join(KINDS)})")


def _checked(size: float, obstacles: int, kinds: Sequence[str]) -> tuple[str, ...]:
    """``kinds`` as a tuple, once the generator's arguments are known to make sense."""
    if obstacles < 0:
        raise ValueError(f"obstacles must be >= 0, got {obstacles}")
    if not size > 0:
        raise ValueError(f"size must be > 0, got {size}")
    kinds = tuple(kinds)
    if not kinds:
        raise ValueError("kinds: give at least one obstacle kind")
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"kinds: unknown obstacle kind {k!r} (choose from {', '.join(KINDS)})")
    return kinds


def _corners(rng: np.random.Generator, S: float) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal: a pair of opposite corners of the S x S map, picked by the seed, either way round."""
    corners = [np.array([0.0, 0.0]), np.array([S, S]), np.array([0.0, S]), np.array([S, 0.0])]
    pick = int(rng.integers(0, 4))
    start, goal = corners[2 * (pick // 2)], corners[2 * (pick // 2) + 1]
    if pick % 2:
        start, goal = goal, start
    return start, goal


def generated_scene(
    seed: int,
    size: float = 10.0,
    obstacles: int = 20,
    kinds: Sequence[str] = KINDS,
    nodes: int = 40,
) -> GeneratedScene:
    """A ``size`` x ``size`` scene, corner to corner, with ``obstacles`` obstacles and a path through them.

    Solvable by construction: a random witness polyline is drawn first (a few waypoints about the
    start–goal line), then obstacles (circles, turned rectangles, convex polygons of 3–8 vertices, in
    turn over ``kinds``) are sampled, half of them centred near the straight start–goal line so that it
    is blocked, and any whose exact clearance to the witness is below ``0.01 * size`` is redrawn.  Their
    areas are set so that they cover about 15–35 % of the map whatever their number (they may overlap
    each other); the witness is certified at the end by :func:`fds_core.geometry.path_clearance`.

    Deterministic in ``seed``, ``size``, ``obstacles`` and ``kinds``; ``nodes`` only sets the planner's
    node count, so one scene can be planned at many N.  The seed also picks which pair of opposite
    corners are start and goal, and which way round.
    """
    kinds = _checked(size, obstacles, kinds)
    rng = _rng(seed, size, obstacles, kinds)
    S = float(size)
    start, goal = _corners(rng, S)
    witness = _witness(rng, start, goal, S)
    A, B = witness[:-1], witness[1:]
    margin = 0.01 * S
    # M obstacles placed at random, each covering a share a of the map, cover 1 - (1 - a)^M of it together:
    # the total area that covers ``coverage`` (times 1.2: some of it falls outside the map).
    coverage = rng.uniform(0.18, 0.32)
    m = max(obstacles, 1)
    budget = 1.2 * m * (1.0 - (1.0 - coverage) ** (1.0 / m)) * S * S
    offset = int(rng.integers(0, len(kinds)))
    placed: list[Obstacle] = []
    shrink = 1.0
    misses = 0
    while len(placed) < obstacles:
        left = obstacles - len(placed)
        spread = rng.uniform(0.6, 1.4) if left > 1 else 1.0  # the last one takes what is left
        area = max(budget, 0.02 * S * S) / left * spread * shrink
        inset = min(0.7 * math.sqrt(area / math.pi), 0.4 * S)  # large obstacles mostly inside the map
        if rng.uniform() < 0.5:  # on the straight start–goal line, give or take its own size
            t = rng.uniform(0.1, 0.9)
            center = start + t * (goal - start) + rng.normal(0.0, 0.5 * math.sqrt(area), 2)
            center = np.clip(center, inset, S - inset)
        else:
            center = rng.uniform(inset, S - inset, 2)
        ob = _candidate(rng, kinds[(len(placed) + offset) % len(kinds)], center, area)
        if float(segment_clearance(compile_shapes([ob]), A, B).min()) < margin:
            misses += 1
            if misses % 200 == 0:
                shrink *= 0.9  # crowded: a smaller obstacle fits where a large one does not
            continue
        placed.append(ob)
        budget -= area
        shrink, misses = 1.0, 0
    data = {
        "name": f"generated-{S:g}-{obstacles}-{seed}",
        "description": f"{obstacles} generated obstacles ({', '.join(kinds)}) on a {S:g} x {S:g} map, seed {seed}",
        "bounds": {"xmin": 0.0, "xmax": S, "ymin": 0.0, "ymax": S},
        "start": start.tolist(),
        "goal": goal.tolist(),
        "obstacles": [ob.model_dump() for ob in placed],
        "planner": {"nodes": nodes},
    }
    scenario = revalidate(data)
    clearance = path_clearance(compile_shapes(scenario.obstacles), witness)
    if not clearance > 0:  # cannot happen: every obstacle was kept clear of the witness
        raise RuntimeError(f"generated scene {data['name']}: witness clearance {clearance}")
    return GeneratedScene(scenario=scenario, witness=witness, seed=seed)


def scene_suite(
    count: int = 100,
    seed: int = 0,
    sizes: Sequence[float] = (10.0, 100.0),
    obstacle_counts: Sequence[int] = (5, 10, 20, 50, 100),
    nodes: int = 40,
) -> list[GeneratedScene]:
    """A fixed, varied suite of solvable scenes: every size with every obstacle count in turn, all kinds.

    Scene ``i`` has size ``sizes[i % len(sizes)]``, obstacle count
    ``obstacle_counts[(i // len(sizes)) % len(obstacle_counts)]`` and seed ``seed * 100_000 + i``.
    """
    out = []
    for i in range(count):
        size = sizes[i % len(sizes)]
        m = obstacle_counts[(i // len(sizes)) % len(obstacle_counts)]
        out.append(generated_scene(seed * 100_000 + i, size=size, obstacles=m, nodes=nodes))
    return out


def covered_fraction(scenario: Scenario, resolution: int = 160) -> float:
    """The share of the map's area inside some obstacle, on a ``resolution`` x ``resolution`` grid."""
    b = scenario.bounds
    xs = b.xmin + (np.arange(resolution) + 0.5) * b.width / resolution
    ys = b.ymin + (np.arange(resolution) + 0.5) * b.height / resolution
    pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    shapes = compile_shapes(scenario.obstacles)
    inside = np.zeros(len(pts), dtype=bool)
    for lo in range(0, len(pts), 2048):
        p = pts[lo : lo + 2048]
        hit = np.zeros(len(p), dtype=bool)
        if len(shapes.radii):
            d = np.linalg.norm(p[:, None, :] - shapes.centers[None], axis=-1) - shapes.radii[None]
            hit |= (d < 0).any(axis=1)
        if len(shapes.edge_counts):
            hit |= (edge_values(shapes, p).min(axis=-1) > 0).any(axis=1)
        inside[lo : lo + 2048] = hit
    return float(inside.mean())
