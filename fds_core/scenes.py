"""Generated scenes for the benchmark and the tests: many obstacles, a fixed seed."""

from __future__ import annotations

import math

import numpy as np

from .scenario import Scenario, revalidate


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
