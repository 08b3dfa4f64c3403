"""``fds bench --maps``: FDS and OMPL's RRTConnect on generated occupancy maps, against the octile optimum.

The maps (:mod:`fds_core.maps.generate`, seeded): random obstacles, rooms, a maze and a warehouse at 32², 64²
and 256² cells, and a SLAM-like ROS map of 384² (unknown cells blocked, 0.05 m cells).  On each, start/goal
pairs drawn among the cells free at the robot's radius (seeded); a pair whose cells the octile grid does not
connect at that radius should come back ``no_path``.  Every scene is the map as a scenario (its occupied
cells as rectangles, :mod:`fds_core.mapscene`); FDS plans it on the kernel, RRTConnect (with OMPL's
simplifier) on the same exact validity (:mod:`fds_core.peers`).  Success by exact geometry (the path's
clearance to the cells' squares above the radius); length over the octile optimum at the same radius
(:func:`fds_core.maps.octile_path`; any-angle paths can be shorter); clearance; planning time.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .. import peers
from ..energy import EnergyField
from ..geometry import path_clearance, path_length, scenario_shapes
from ..maproute import field_seeds
from ..maps import OccupancyGrid, clearance_blocked, generate, octile_path_cells
from ..mapscene import MapSpec
from ..planners import REGISTRY
from ..scenario import Scenario, revalidate
from ..text import Progress
from .common import Bar, clean, machine, median, pyplot, save, warm_up
from .report import Section, render, target

#: The maps: (kind, side), and how many start/goal pairs each; ``--quick`` takes the first two, two pairs each.
KINDS = ("random", "room", "maze", "warehouse")
SIDES = (32, 64, 256)
SLAM_SIDE = 384
PAIRS = {32: 8, 64: 6, 256: 3, SLAM_SIDE: 4}
RRT_BUDGET_S = 1.0
#: The time targets by map side (ms, median).
TIME_TARGET_MS = {32: 30.0, 64: 100.0, 256: 300.0, SLAM_SIDE: 100.0}


@dataclass
class MapRun:
    """One planner on one start/goal pair of one map."""

    map: str
    side: int
    planner: str
    pair: int
    radius: float
    connected: bool  # the octile grid joins the two cells at the radius
    success: bool  # collision-free (exact) from start to goal
    stop_reason: str
    ms: float
    cpu_ms: float  # the planning thread's CPU time (the machine is shared: wall time waits on others)
    length: float | None
    octile: float | None
    ratio: float | None  # length / octile
    clearance: float | None  # the disc's: the exact distance to the cells less the radius
    route: float | None = None  # FDS: the global stage's shortest route (its seeds' length), untimed


def make_map(kind: str, side: int, seed: int, folder: Path | None = None) -> OccupancyGrid:
    """One of the bench's maps (``kind``: :data:`KINDS` or ``"slam"``, written to ``folder`` and read back)."""
    if kind == "random":
        return generate.random_map(side, side, 0.2, seed=seed)
    if kind == "room":
        return generate.room_map(side, side, seed=seed)
    if kind == "maze":
        return generate.maze_map(side, side, corridor=max(1, side // 32), seed=seed)
    if kind == "warehouse":
        return generate.warehouse_map(side, side, seed=seed)
    if kind == "slam":
        import tempfile

        from ..maps import read_ros_map

        with tempfile.TemporaryDirectory() as d:
            yaml = generate.slam_like_map(Path(folder or d) / "slam.yaml", side, side, seed=seed)
            return read_ros_map(yaml)
    raise ValueError(f"kind: unknown map kind {kind!r}")


def pairs(grid: OccupancyGrid, count: int, seed: int, radius: float) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """``count`` start/goal cells (col, row), free at ``radius``, drawn with ``seed``; a goal at least a quarter
    of the map's side from its start where the map allows."""
    rng = np.random.default_rng(seed)
    free = np.argwhere(~clearance_blocked(grid, radius))  # (row, col)
    out = []
    side = max(grid.width, grid.height)
    for _ in range(count):
        a = free[int(rng.integers(len(free)))]
        far = free[np.hypot(*(free - a).T) >= side / 4]
        b = (far if len(far) else free)[int(rng.integers(len(far) if len(far) else len(free)))]
        out.append(((int(a[1]), int(a[0])), (int(b[1]), int(b[0]))))
    return out


def scene(grid: OccupancyGrid, start: tuple[int, int], goal: tuple[int, int], radius: float, name: str) -> Scenario:
    spec = MapSpec.of_grid(grid)
    return revalidate(
        {
            "name": name,
            "map": spec,
            "start": list(grid.cell_center(*start)),
            "goal": list(grid.cell_center(*goal)),
            "planner": {"robot_radius": radius},
        }
    )


def _judge(sc: Scenario, path: np.ndarray) -> tuple[bool, float | None]:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2 or not np.isfinite(p).all():
        return False, None
    tol = 1e-9 * sc.bounds.size
    ends = bool(np.abs(p[0] - sc.start).max() <= tol and np.abs(p[-1] - sc.goal).max() <= tol)
    c = path_clearance(scenario_shapes(sc), p) - float(sc.planner.robot_radius)
    return bool(ends and c > 0), float(c)


def _run(name: str, side: int, planner: str, k: int, sc: Scenario, octile: float, fn: Callable[[], Any]) -> MapRun:
    t0, c0 = time.perf_counter(), time.thread_time()
    r = fn()
    cpu = (time.thread_time() - c0) * 1e3
    ms = getattr(r, "elapsed_ms", None) or (time.perf_counter() - t0) * 1e3
    ok, c = _judge(sc, r.path)
    length = path_length(r.path) if ok else None
    connected = math.isfinite(octile)
    return MapRun(
        map=name,
        side=side,
        planner=planner,
        pair=k,
        radius=float(sc.planner.robot_radius),
        connected=connected,
        success=ok,
        stop_reason=r.stop_reason,
        ms=float(ms),
        cpu_ms=float(cpu),
        length=length,
        octile=octile if connected else None,
        ratio=length / octile if (length is not None and connected and octile > 0) else None,
        clearance=c,
    )


def maps_bench(
    progress: Progress = None,
    quick: bool = False,
    radius: float = 0.0,
    with_ompl: bool = True,
    maps: Sequence[tuple[str, int]] | None = None,
) -> dict[str, Any]:
    """Every map's pairs: FDS (default planner, the kernel) then RRTConnect, interleaved pair by pair."""
    todo = list(maps) if maps is not None else [(k, s) for s in SIDES for k in KINDS] + [("slam", SLAM_SIDE)]
    if quick and maps is None:
        todo = todo[:2]
    ompl = with_ompl and peers.available()
    count = {kind_side: 2 if quick else PAIRS.get(kind_side[1], 3) for kind_side in todo}
    bar = Bar(sum(count.values()) + 1) if progress is not None else None
    compile_s = warm_up(bar)
    runs: list[MapRun] = []
    fds, rrt = REGISTRY["fds"], REGISTRY.get("rrtconnect")
    for i, (kind, side) in enumerate(todo):
        grid = make_map(kind, side, seed=i)
        name = f"{kind}-{side}"
        for k, (s, g) in enumerate(pairs(grid, count[(kind, side)], seed=1000 + i, radius=radius)):
            sc = scene(grid, s, g, radius, f"{name}-{k}")
            octile = octile_path_cells(grid, s, g, radius).length
            runs.append(_run(name, side, "fds", k, sc, octile, partial(fds.plan, sc, engine="numba")))
            runs[-1].route = route_length(sc)
            if ompl and rrt is not None:
                peer = partial(rrt.plan, sc, budget=RRT_BUDGET_S)
                runs.append(_run(name, side, "rrtconnect", k, sc, octile, peer))
            if bar is not None:
                a = [r for r in runs if r.planner == "fds"][-1]
                bar.step(f"{name} pair {k}: {'ok' if a.success else a.stop_reason} {a.ms:.0f} ms")
    if bar is not None:
        bar.close()
    out: dict[str, Any] = {
        "machine": machine(),
        "kernel_compile_s": compile_s,
        "radius": radius,
        "ompl": peers.ompl_version() if ompl else None,
        "rrt_budget_s": RRT_BUDGET_S,
        "rows": summarise(runs),
        "runs": [clean(asdict(r)) for r in runs],
    }
    out["targets"] = maps_targets(runs)
    out["markdown"] = render(maps_sections(out))
    return out


def route_length(sc: Scenario) -> float | None:
    """The global stage's shortest route on the scene (:func:`fds_core.maproute.field_seeds`, the kernel's
    exact tests), as FDS would seed from it; ``None`` when it finds none."""
    field = EnergyField(sc, engine="numba")
    seeds = field_seeds(field, np.asarray(sc.start, dtype=np.float64), np.asarray(sc.goal, dtype=np.float64))
    lengths = [path_length(sd.path) for sd in seeds if sd.path is not None]
    return min(lengths) if lengths else None


def route_ratios(runs: Sequence[MapRun]) -> list[float]:
    """Per scene: the global stage's route over the shortest known path (the octile optimum and every
    planner's collision-free path on it)."""
    out = []
    for r in runs:
        if r.planner != "fds" or r.route is None or r.octile is None:
            continue
        known = [r.octile] + [o.length for o in runs if (o.map, o.pair) == (r.map, r.pair) and o.length is not None]
        out.append(r.route / min(known))
    return out


def summarise(runs: Sequence[MapRun]) -> list[dict[str, Any]]:
    """One row per map and planner."""
    rows = []
    for key in dict.fromkeys((r.map, r.planner) for r in runs):
        rs = [r for r in runs if (r.map, r.planner) == key]
        conn = [r for r in rs if r.connected]
        ratios = [r.ratio for r in rs if r.ratio is not None]
        rows.append(
            {
                "map": key[0],
                "side": rs[0].side,
                "planner": key[1],
                "pairs": len(rs),
                "connected": len(conn),
                "solved": sum(r.success for r in conn),
                "no_path_right": sum((not r.connected) and r.stop_reason == "no_path" for r in rs),
                "median_ratio": median(ratios),
                "max_ratio": max(ratios) if ratios else None,
                "median_clearance": median([r.clearance for r in rs if r.success]),
                "median_ms": median([r.ms for r in rs]),
                "median_cpu_ms": median([r.cpu_ms for r in rs]),
            }
        )
    return rows


def _dominated(runs: Sequence[MapRun]) -> tuple[int, int]:
    """Scenes where RRTConnect's path is both shorter and clearer than FDS's, of the scenes FDS solved."""
    by = {(r.map, r.pair): r for r in runs if r.planner == "fds" and r.success}
    worse = 0
    for r in runs:
        f = by.get((r.map, r.pair))
        if r.planner != "fds" and r.success and f is not None:
            assert f.length is not None and r.length is not None and f.clearance is not None
            worse += int(r.length < f.length and (r.clearance or 0) > f.clearance)
    return worse, len(by)


def maps_targets(runs: Sequence[MapRun]) -> list[dict[str, Any]]:
    fds = [r for r in runs if r.planner == "fds"]
    conn = [r for r in fds if r.connected]
    ratios = [r.ratio for r in fds if r.ratio is not None]
    out = [
        target(
            "connected pairs planned collision-free (%)",
            100 * sum(r.success for r in conn) / max(len(conn), 1),
            100.0,
            "higher",
            " %",
        ),
        target("length / octile, median", median(ratios), 0.98),
        target("length / octile, worst", max(ratios) if ratios else None, 1.05),
    ]
    routes = route_ratios(runs)
    if routes:
        out.append(target("global stage's route / shortest known, worst", max(routes), 1.10))
    for side, goal in TIME_TARGET_MS.items():
        ms = [r.ms for r in fds if r.side == side]
        if ms:
            out.append(target(f"median ms, {side}² maps", median(ms), goal, unit=" ms"))
            cpu = median([r.cpu_ms for r in fds if r.side == side])
            out.append(target(f"median CPU ms, {side}² maps", cpu, goal, unit=" ms"))
    rrt = {(r.map, r.pair): r.ms for r in runs if r.planner == "rrtconnect"}
    over = [r.ms / rrt[(r.map, r.pair)] for r in fds if (r.map, r.pair) in rrt and rrt[(r.map, r.pair)] > 0]
    if over:
        out.append(target("FDS's time / RRTConnect's, median", median(over), 0.5))
        worse, solved = _dominated(runs)
        out.append(
            target(
                "scenes with no OMPL path shorter and clearer (%)",
                100 * (1 - worse / max(solved, 1)),
                90.0,
                "higher",
                " %",
            )
        )
    return out


def maps_sections(out: dict[str, Any]) -> list[Section]:
    def f(x: float | None, spec: str) -> str:
        return "–" if x is None else format(x, spec)

    rows = [
        [
            r["map"],
            r["planner"],
            f"{r['solved']}/{r['connected']}",
            f"{r['no_path_right']}/{r['pairs'] - r['connected']}",
            f(r["median_ratio"], ".3f"),
            f(r["max_ratio"], ".3f"),
            f(r["median_clearance"], ".3f"),
            f(r["median_ms"], ".0f"),
            f(r["median_cpu_ms"], ".0f"),
        ]
        for r in out["rows"]
    ]
    m = out["machine"]
    title = (
        f"Generated maps, start/goal pairs free at radius {out['radius']:g} ({m['kernel']}, OMPL {out['ompl']},"
        f" {m['cores']} cores, {m['time']}): solved = collision-free by exact geometry of the pairs the octile"
        " grid connects; no_path = of the others, said so; length over the octile optimum at the same radius;"
        f" RRTConnect with OMPL's simplifier, budget {out['rrt_budget_s']:g} s."
    )
    sec = Section(
        title=title,
        columns=["map", "planner", "solved", "no_path", "length / octile", "worst", "clearance", "median ms", "CPU ms"],
        rows=rows,
        targets=out["targets"],
        targets_title="target (FDS, kernel)",
    )
    return [sec]


def plot_maps(out: dict[str, Any], path: Path) -> bool:
    """Length over the octile optimum and planning time per map, FDS and RRTConnect (``bench_maps.png``)."""
    plt = pyplot()
    if plt is None or not out["rows"]:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    names = list(dict.fromkeys(r["map"] for r in out["rows"]))
    x = np.arange(len(names))
    for j, planner in enumerate(dict.fromkeys(r["planner"] for r in out["rows"])):
        by = {r["map"]: r for r in out["rows"] if r["planner"] == planner}
        ratio = [by[n]["median_ratio"] if n in by and by[n]["median_ratio"] else np.nan for n in names]
        ms = [by[n]["median_ms"] if n in by and by[n]["median_ms"] else np.nan for n in names]
        axes[0].bar(x + 0.4 * j - 0.2, ratio, 0.4, label=planner)
        axes[1].bar(x + 0.4 * j - 0.2, ms, 0.4, label=planner)
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[0].set(ylabel="length / octile optimum (median)", ylim=(0.8, None), title="path length")
    axes[1].set(ylabel="median planning ms", yscale="log", title="planning time")
    for ax in axes:
        ax.set_xticks(x, names, rotation=45, ha="right", fontsize=8)
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=8)
    return save(plt, fig, path)
