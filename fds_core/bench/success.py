"""``fds bench --success``: the default FDS planner on generated solvable scenes, against N and against M.

A run succeeds when its path runs from start to goal inside the bounds with positive exact clearance
(:func:`certify`), whatever the planner reports; its length is over the best path known for the scene.
:class:`Attempt`, :func:`certify` and :func:`summarise` serve the peers' part too (:mod:`fds_core.bench.peers`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import Array, compile_shapes, path_clearance, path_length
from ..planners import REGISTRY
from ..result import PlanResult
from ..scenario import Scenario
from ..scenes import generated_scene, scene_suite
from ..text import Progress
from ..text import fmt as _fmt
from .common import Bar, clean, machine, median, pyplot, save, warm_up
from .report import Section, render

_FDS = REGISTRY["fds"]

#: The success table's node counts and obstacle counts (issue 10).
SUCCESS_N = (20, 40, 80, 160, 320, 800, 1600)
SUCCESS_M = (1, 5, 10, 20, 50, 100, 200)
#: Scenes of :func:`fds_core.scenes.scene_suite` planned at every N; scenes per obstacle count at N = 40.
SUCCESS_SCENES = 100
SUCCESS_PER_M = 20
SUCCESS_NODES_FOR_M = 40
PlanFn = Callable[[Scenario], PlanResult]
#: :func:`certify`'s tolerance on the path's ends and the bounds, a fraction of the map's size.
ENDS_TOLERANCE = 1e-9


@dataclass
class Attempt:
    """One planner on one scene: judged by exact geometry, not by the planner's own word."""

    group: str  # which table it belongs to ("N=40", "M=20", "presets", "generated")
    scene: str
    planner: str
    nodes: int
    obstacles: int
    size: float
    seed: int | None  # the planner's seed (OMPL's), None for the deterministic planners
    success: bool
    clearance: float | None
    length: float
    iterations: int | None
    ms: float
    stop_reason: str
    length_ratio: float | None = None  # over the best collision-free path known for the scene


def certify(scenario: Scenario, path: Array) -> tuple[bool, float]:
    """Whether ``path`` solves ``scenario`` (start to goal, inside the bounds, clearance > 0), and its clearance.

    Exact geometry only (:func:`fds_core.geometry.path_clearance`), whatever the planner says; the ends
    and the bounds within :data:`ENDS_TOLERANCE` of the map's size (rounding, not geometry: a bend's
    ``sin(π)`` is 1e-16, not 0).
    """
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1:] != (2,) or len(p) < 2 or not np.isfinite(p).all():
        return False, -math.inf
    b = scenario.bounds
    tol = ENDS_TOLERANCE * b.size
    start, goal = np.asarray(scenario.start, dtype=np.float64), np.asarray(scenario.goal, dtype=np.float64)
    ends = bool(np.abs(p[0] - start).max() <= tol and np.abs(p[-1] - goal).max() <= tol)
    lo, hi = np.array([b.xmin, b.ymin]) - tol, np.array([b.xmax, b.ymax]) + tol
    inside = bool(((p >= lo) & (p <= hi)).all())
    clearance = path_clearance(compile_shapes(scenario.obstacles), p)
    return bool(ends and inside and clearance > 0), float(clearance)


def attempt(group: str, sc: Scenario, name: str, fn: PlanFn, seed: int | None = None) -> Attempt:
    r = fn(sc)
    ok, clearance = certify(sc, r.path)
    its = r.reported_iterations  # the planner's own count (OMPL's: None where it reports none)
    return Attempt(
        group=group,
        scene=sc.name,
        planner=name,
        nodes=sc.planner.nodes,
        obstacles=len(sc.obstacles),
        size=sc.bounds.size,
        seed=seed,
        success=ok,
        clearance=clearance if math.isfinite(clearance) else None,
        length=path_length(r.path),
        iterations=its,
        ms=r.elapsed_ms,
        stop_reason=r.stop_reason,
    )


def best_known(attempts: Sequence[Attempt], witness: dict[str, float]) -> dict[str, float]:
    """Per scene: the shortest collision-free path any planner found, or the scene's witness if shorter."""
    best = dict(witness)
    for a in attempts:
        if a.success:
            best[a.scene] = min(best.get(a.scene, math.inf), a.length)
    return best


def _ratios(attempts: Sequence[Attempt], best: dict[str, float]) -> None:
    for a in attempts:
        b = best.get(a.scene)
        a.length_ratio = a.length / b if a.success and b is not None and b > 0 else None


def summarise(attempts: Sequence[Attempt], key: Callable[[Attempt], Any]) -> list[dict[str, Any]]:
    """One row per (key, planner): successes, rates and medians (lengths and clearances over successes)."""
    rows: list[dict[str, Any]] = []
    keys: list[Any] = []
    for a in attempts:
        k = (key(a), a.planner)
        if k not in keys:
            keys.append(k)
    for k, planner in keys:
        cell = [a for a in attempts if key(a) == k and a.planner == planner]
        ok = [a for a in cell if a.success]
        ratios = [a.length_ratio for a in ok if a.length_ratio is not None]
        rows.append(
            {
                "key": k,
                "planner": planner,
                "runs": len(cell),
                "successes": len(ok),
                "success_rate": len(ok) / len(cell) if cell else None,
                "median_iterations": median([a.iterations for a in cell]),
                "median_ms": median([a.ms for a in cell]),
                "median_length_ratio": median(ratios),
                "max_length_ratio": max(ratios) if ratios else None,
                "median_clearance": median([a.clearance for a in ok]),
                "failures": sorted({a.scene for a in cell if not a.success}),
            }
        )
    return rows


def success(
    progress: Progress = None,
    ns: Sequence[int] = SUCCESS_N,
    ms: Sequence[int] = SUCCESS_M,
    scenes: int = SUCCESS_SCENES,
    per_m: int = SUCCESS_PER_M,
    planner: PlanFn = _FDS.plan,
) -> dict[str, Any]:
    """The default FDS planner on generated solvable scenes: success by exact geometry against N and M.

    Against N: the :func:`~fds_core.scenes.scene_suite` of ``scenes`` scenes (10 x 10 and 100 x 100
    maps, 5-100 obstacles of all three kinds), each planned at every N.  Against M: ``per_m`` scenes
    per obstacle count (both sizes in turn) at N = 40.  Path length is over the best path known for
    the scene: the shortest collision-free path any run found, or its witness.
    """
    suite = scene_suite(scenes)
    by_m = [
        generated_scene(10_000 + i, size=(10.0, 100.0)[i % 2], obstacles=m, nodes=SUCCESS_NODES_FOR_M)
        for m in ms
        for i in range(per_m)
    ]
    witness = {g.scenario.name: g.witness_length for g in [*suite, *by_m]}
    cases = [(f"N={n}", g.scenario.with_planner(nodes=n)) for n in ns for g in suite]
    cases += [(f"M={len(g.scenario.obstacles)}", g.scenario) for g in by_m]
    bar = Bar(len(cases) + 1) if progress is not None else None
    compile_s = warm_up(bar)
    attempts: list[Attempt] = []
    for group, sc in cases:
        attempts.append(attempt(group, sc, "fds", planner))
        if bar is not None:
            a = attempts[-1]
            bar.step(f"{group} {sc.name}: {'ok' if a.success else 'FAILED'} {a.ms:.0f} ms")
    if bar is not None:
        bar.close()
    best = best_known(attempts, witness)
    _ratios(attempts, best)
    out: dict[str, Any] = {
        "machine": machine(),
        "kernel_compile_s": compile_s,
        "scenes": scenes,
        "per_m": per_m,
        "nodes_for_m": SUCCESS_NODES_FOR_M,
        "by_nodes": summarise([a for a in attempts if a.group.startswith("N=")], lambda a: a.nodes),
        "by_obstacles": summarise([a for a in attempts if a.group.startswith("M=")], lambda a: a.obstacles),
        "attempts": [clean(asdict(a)) for a in attempts],
    }
    out["markdown"] = render(success_sections(out))
    return out


def _pct(row: dict[str, Any]) -> str:
    return f"{row['successes']}/{row['runs']} ({100 * row['success_rate']:.0f} %)" if row["runs"] else "–"


def table(rows: Sequence[dict[str, Any]], key_name: str, title: str = "", with_planner: bool = False) -> Section:
    """:func:`summarise`'s rows as a section: success, medians of iterations, time, length and clearance."""
    columns = [key_name, *(["planner"] if with_planner else []), "success", "median iterations", "median ms"]
    columns += ["length / best, median", "max", "median clearance"]
    cells = [
        [
            str(r["key"]),
            *([r["planner"]] if with_planner else []),
            _pct(r),
            _fmt(r["median_iterations"], ".0f"),
            _fmt(r["median_ms"], ".1f"),
            _fmt(r["median_length_ratio"], ".3f"),
            _fmt(r["max_length_ratio"], ".3f"),
            _fmt(r["median_clearance"], ".3g"),
        ]
        for r in rows
    ]
    return Section(
        title=title, columns=columns, rows=cells, align="ll" + "r" * (len(columns) - 2) if with_planner else ""
    )


def success_sections(out: dict[str, Any]) -> list[Section]:
    m = out["machine"]
    lead = (
        f"The default FDS planner on generated solvable scenes ({m['kernel']}, {m['cores']} cores, {m['time']}).\n"
        "Success: the path runs from start to goal inside the bounds with positive exact clearance\n"
        "(fds_core.geometry), whatever the planner reports. Length is over the best path known for the scene\n"
        "(the shortest collision-free path found, or the generator's witness). Times are planning only.\n\n"
        f"Against N: the same {out['scenes']} scenes (10 x 10 and 100 x 100 maps, 5-100 obstacles of all"
        " three kinds) at every N."
    )
    by_m = f"Against M: {out['per_m']} scenes per obstacle count (both sizes in turn), N = {out['nodes_for_m']}."
    found = [table(out["by_nodes"], "N", lead), table(out["by_obstacles"], "M", by_m)]
    failed = sorted({s for r in [*out["by_nodes"], *out["by_obstacles"]] for s in r["failures"]})
    if failed:
        more = " …" if len(failed) > 40 else ""
        found.append(Section(notes=[f"Scenes with a failure ({len(failed)}): " + ", ".join(failed[:40]) + more]))
    return found


def plot_success(out: dict[str, Any], path: Path) -> bool:
    """Success rate and median time against N and against M (``bench_success.png``)."""
    plt = pyplot()
    if plt is None:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, rows, label in ((axes[0], out["by_nodes"], "nodes N"), (axes[1], out["by_obstacles"], "obstacles M")):
        rows = [r for r in rows if r["runs"]]
        if not rows:
            continue
        x = [r["key"] for r in rows]
        ax.semilogx(x, [100 * r["success_rate"] for r in rows], "o-", color="C0", label="success %")
        ax.set(xlabel=label, ylabel="success (%)", ylim=(0, 105), title=f"FDS on solvable scenes vs {label}")
        ax.grid(True, which="both", alpha=0.3)
        tx = ax.twinx()
        tx.loglog(x, [r["median_ms"] or 0.0 for r in rows], "s--", color="C3", label="median ms")
        tx.set_ylabel("median planning ms")
        ax.set_xticks(x, [str(v) for v in x])
        ax.minorticks_off()
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = tx.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower left")
    return save(plt, fig, path)
