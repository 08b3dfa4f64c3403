"""GUI and gizmo events as scenario edits: pure functions from a scenario to a new, validated one.

Each returns a new :class:`~fds_core.scenario.Scenario` (or raises
:class:`~fds_core.scenario.ScenarioError` naming the field, leaving the old
one untouched).  Positions are clamped into the bounds, as a dragged gizmo
or a slider would be.
"""

from __future__ import annotations

from typing import Any

from fds_core.scenario import Scenario, revalidate

Kind = str  # "circle" | "rectangle" | "polygon"


def _clamp(sc: Scenario, x: float, y: float) -> tuple[float, float]:
    b = sc.bounds
    return min(max(float(x), b.xmin), b.xmax), min(max(float(y), b.ymin), b.ymax)


def _with_obstacle(sc: Scenario, i: int, ob: dict[str, Any]) -> Scenario:
    data = sc.model_dump()
    data["obstacles"][i] = ob
    return revalidate(data)


def obstacle_position(ob: Any) -> tuple[float, float]:
    """Where an obstacle's gizmo and ``x``/``y`` sliders sit: its centre, or a polygon's vertex mean."""
    if hasattr(ob, "center"):
        return float(ob.center[0]), float(ob.center[1])
    n = len(ob.vertices)
    return sum(v[0] for v in ob.vertices) / n, sum(v[1] for v in ob.vertices) / n


def move_obstacle(sc: Scenario, i: int, x: float, y: float) -> Scenario:
    ob = sc.obstacles[i]
    x, y = _clamp(sc, x, y)
    d = ob.model_dump()
    if "center" in d:
        d["center"] = [x, y]
    else:
        cx, cy = obstacle_position(ob)
        d["vertices"] = [[vx + x - cx, vy + y - cy] for vx, vy in d["vertices"]]
    return _with_obstacle(sc, i, d)


def resize_obstacle(
    sc: Scenario,
    i: int,
    *,
    radius: float | None = None,
    width: float | None = None,
    height: float | None = None,
    angle: float | None = None,
    scale: float | None = None,
) -> Scenario:
    """Change a circle's radius, a rectangle's width / height / angle, or scale a polygon about its centre."""
    d = sc.obstacles[i].model_dump()
    if radius is not None:
        d["radius"] = radius
    if width is not None or height is not None:
        w, h = d["size"]
        d["size"] = [w if width is None else width, h if height is None else height]
    if angle is not None:
        d["angle"] = angle
    if scale is not None and "vertices" in d:
        cx, cy = obstacle_position(sc.obstacles[i])
        d["vertices"] = [[cx + scale * (vx - cx), cy + scale * (vy - cy)] for vx, vy in d["vertices"]]
    return _with_obstacle(sc, i, d)


def polygon_extent(ob: Any) -> float:
    """A polygon's size as its largest distance from its vertex mean (the slider's value)."""
    cx, cy = obstacle_position(ob)
    return max(((vx - cx) ** 2 + (vy - cy) ** 2) ** 0.5 for vx, vy in ob.vertices)


def new_obstacle(sc: Scenario, kind: Kind) -> dict[str, Any]:
    """A default obstacle of ``kind``, a tenth of the map across, placed off the start–goal line."""
    b = sc.bounds
    s = b.size
    k = len(sc.obstacles)
    # Walk round the map's centre so successive additions do not stack.
    offsets = [(0.25, -0.2), (-0.25, 0.2), (0.2, 0.25), (-0.2, -0.25), (0.0, 0.3), (0.3, 0.0)]
    ox, oy = offsets[k % len(offsets)]
    x, y = _clamp(sc, (b.xmin + b.xmax) / 2 + ox * b.width, (b.ymin + b.ymax) / 2 + oy * b.height)
    r = 0.05 * s
    if kind == "circle":
        return {"type": "circle", "center": [x, y], "radius": r}
    if kind == "rectangle":
        return {"type": "rectangle", "center": [x, y], "size": [2 * r, r], "angle": 0.0}
    if kind == "polygon":
        return {"type": "polygon", "vertices": [[x - r, y - r], [x + r, y - r], [x + 0.3 * r, y + r]]}
    raise ValueError(f"unknown obstacle type {kind!r}")


def add_obstacle(sc: Scenario, kind: Kind) -> Scenario:
    data = sc.model_dump()
    data["obstacles"].append(new_obstacle(sc, kind))
    return revalidate(data)


def remove_obstacle(sc: Scenario, i: int) -> Scenario:
    data = sc.model_dump()
    del data["obstacles"][i]
    return revalidate(data)


def move_endpoint(sc: Scenario, which: str, x: float, y: float) -> Scenario:
    if which not in ("start", "goal"):
        raise ValueError(which)
    data = sc.model_dump()
    data[which] = list(_clamp(sc, x, y))
    return revalidate(data)


def set_planner(sc: Scenario, **fields: Any) -> Scenario:
    return sc.with_planner(**fields)


def set_velocity(sc: Scenario, i: int, vx: float, vy: float) -> Scenario:
    """An obstacle's constant velocity (units per time step) for the dynamic run; waypoints are dropped."""
    d = sc.obstacles[i].model_dump()
    d["velocity"] = [float(vx), float(vy)]
    d["waypoints"] = None
    d["speed"] = None
    return _with_obstacle(sc, i, d)
