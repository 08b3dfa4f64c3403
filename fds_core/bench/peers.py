"""``fds bench --peers``: every planner of the registry, OMPL's included, on the same scenes.

Success and length by exact geometry (:mod:`fds_core.bench.success`); RRT* run again with FDS's path length
as its goal, for the time it takes to match FDS.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from functools import partial
from pathlib import Path
from typing import Any

from .. import peers
from ..planners import REGISTRY, available
from ..scenario import Scenario, load_scenario, preset_names
from ..scenes import scene_suite
from ..text import Progress
from ..text import fmt as _fmt
from .common import Bar, clean, machine, median, pyplot, save, warm_up
from .report import Section, render, target
from .speed_tables import compared
from .success import Attempt, _ratios, attempt, best_known, certify, summarise, table

_FDS = REGISTRY["fds"]

#: ``--peers``: OMPL's time budget, repeats (seeds 1, 2, ...), generated scenes, RRT*'s budget to reach FDS.
PEERS_BUDGET_S = 0.2
PEERS_REPEATS = 3
PEERS_SCENES = 30
PEERS_REACH_BUDGET_S = 2.0


def peers_bench(
    progress: Progress = None,
    repeats: int = PEERS_REPEATS,
    budget: float = PEERS_BUDGET_S,
    scenes: int = PEERS_SCENES,
    presets: Sequence[str] | None = None,
    reach_budget: float = PEERS_REACH_BUDGET_S,
) -> dict[str, Any]:
    """Every planner of :mod:`fds_core.planners` on the presets and on generated solvable scenes.

    One loop, planners interleaved scene by scene, ``repeats`` rounds (OMPL's seed is the round, 1, 2, ...;
    FDS is deterministic and timed each round).  The literal loop and gradient descent run once, on the
    presets only (on the generated scenes one plan takes them seconds to minutes); the literal loop is
    left out where one of its iterations takes over 0.1 s.  After FDS on each scene, RRT* runs again with
    FDS's path length as its goal (``reach_budget`` seconds at most): the time it takes to match FDS.
    Raises :class:`fds_core.peers.PeersUnavailable` without OMPL.
    """
    if not peers.available():
        raise peers.PeersUnavailable(peers.INSTALL_HINT)
    names = list(preset_names() if presets is None else presets)
    suite = scene_suite(scenes)
    witness = {g.scenario.name: g.witness_length for g in suite}
    cases = [("presets", load_scenario(n)) for n in names] + [("generated", g.scenario) for g in suite]
    bar = Bar(repeats * len(cases) + 1) if progress is not None else None
    compile_s = warm_up(bar)
    attempts: list[Attempt] = []
    reach: list[dict[str, Any]] = []
    skipped: list[str] = []
    for rep in range(repeats):
        for group, sc in cases:
            _one_scene(group, sc, rep + 1, budget, reach_budget, attempts, reach, skipped)
            if bar is not None:
                bar.step(f"round {rep + 1}, {sc.name}")
    if bar is not None:
        bar.close()
    best = best_known(attempts, witness)
    _ratios(attempts, best)
    order = list(REGISTRY)
    by_group = summarise(attempts, lambda a: a.group)
    by_group.sort(key=lambda r: (r["key"] != "presets", order.index(r["planner"])))
    gen = [a for a in attempts if a.group == "generated"]
    by_m = summarise(gen, lambda a: a.obstacles)
    by_m.sort(key=lambda r: (order.index(r["planner"]), r["key"]))
    out: dict[str, Any] = {
        "machine": {**machine(), "ompl": peers.ompl_version()},
        "kernel_compile_s": compile_s,
        "budget_s": budget,
        "repeats": repeats,
        "scenes": scenes,
        "presets": names,
        "reference_skipped": skipped,
        "by_group": by_group,
        "by_obstacles": by_m,
        "rrtstar_reach": _reach_summary(reach, reach_budget),
        "attempts": [clean(asdict(a)) for a in attempts],
    }
    out["clearance_ratios"] = clearance_ratios(attempts)
    out["targets"] = peers_targets(by_group, out["clearance_ratios"])
    out["markdown"] = render(peers_sections(out))
    return out


def _one_scene(
    group: str,
    sc: Scenario,
    seed: int,
    budget: float,
    reach_budget: float,
    attempts: list[Attempt],
    reach: list[dict[str, Any]],
    skipped: list[str],
) -> None:
    """One scene of one round (``seed``): FDS, OMPL's planners, and RRT* to FDS's length; on the presets'
    first round the other energy planners too.  Appends to ``attempts``, ``reach`` and ``skipped``."""
    fds = attempt(group, sc, "fds", _FDS.plan)
    attempts.append(fds)
    if group == "presets" and seed == 1:
        for spec in compared():
            attempts.append(attempt(group, sc, spec.name, spec.plan))
        literal = REGISTRY["reference"]
        probe = literal.plan(sc.with_planner(max_iterations=1))
        if probe.elapsed_ms / max(probe.iterations, 1) <= 100.0:
            attempts.append(attempt(group, sc, "reference", literal.plan))
        else:
            skipped.append(sc.name)
    for spec in (p for p in available() if p.ompl):
        attempts.append(attempt(group, sc, spec.name, partial(spec.plan, budget=budget, seed=seed), seed))
    if fds.success:
        r = peers.ompl_plan(sc, "rrtstar", budget=reach_budget, seed=seed, target_length=fds.length)
        reached = bool(r.info["reached_target"]) and certify(sc, r.path)[0]
        ms = r.elapsed_ms if reached else None
        reach.append({"group": group, "scene": sc.name, "seed": seed, "fds_ms": fds.ms, "reached": reached, "ms": ms})


def _reach_summary(reach: list[dict[str, Any]], reach_budget: float) -> dict[str, Any]:
    out: dict[str, Any] = {"budget_s": reach_budget}
    for group in ("presets", "generated"):
        rs = [r for r in reach if r["group"] == group]
        hit = [r for r in rs if r["reached"]]
        out[group] = {
            "runs": len(rs),
            "reached": len(hit),
            "median_ms": median([r["ms"] for r in hit]),
            "median_over_fds": median([r["ms"] / r["fds_ms"] for r in hit if r["fds_ms"] > 0]),
        }
    return out


def clearance_ratios(attempts: Sequence[Attempt]) -> dict[str, float | None]:
    """Per peer, on the generated scenes: the median, over the runs where both FDS and the peer solved the
    scene, of FDS's clearance over the peer's on that scene.

    Per scene, because the suite mixes 10 x 10 and 100 x 100 maps: a median of raw clearances over both
    sizes lands on whichever size holds the middle run, so a ratio of two such medians compares a 10 x 10
    scene with a 100 x 100 one.
    """
    fds = {a.scene: a for a in attempts if a.group == "generated" and a.planner == "fds" and a.success}
    out: dict[str, float | None] = {}
    for name in dict.fromkeys(a.planner for a in attempts if a.group == "generated" and a.planner != "fds"):
        ratios = []
        for a in attempts:
            mine = fds.get(a.scene)
            if a.group == "generated" and a.planner == name and a.success and mine is not None:
                if mine.clearance is not None and a.clearance:
                    ratios.append(mine.clearance / a.clearance)
        out[name] = median(ratios)
    return out


def peers_targets(by_group: Sequence[dict[str, Any]], ratios: dict[str, float | None]) -> list[dict[str, Any]]:
    """The targets on the generated scenes: FDS's success, time and clearance against each peer."""
    rows = {r["planner"]: r for r in by_group if r["key"] == "generated"}
    fds = rows.get("fds")
    if fds is None:
        return []
    peers_rows = [r for name, r in rows.items() if name != "fds"]
    best_peer = max((r["success_rate"] for r in peers_rows), default=None)
    out = [target("FDS's success rate >= every peer's", fds["success_rate"], best_peer, "higher")]
    rc = rows.get("rrtconnect")
    if rc is not None and rc["median_ms"] and fds["median_ms"] is not None:
        ratio = fds["median_ms"] / rc["median_ms"]
        out.append(target("median FDS time / RRTConnect + simplify <= 0.5", ratio, 0.5, unit="x"))
    clear = [r["median_clearance"] for r in peers_rows if r["median_clearance"]]
    if clear and fds["median_clearance"] is not None:
        ratio = fds["median_clearance"] / max(clear)
        name = "median FDS clearance / every peer's >= 5 (medians over both map sizes)"
        out.append(target(name, ratio, 5.0, "higher", "x"))
    per_scene = [r for r in ratios.values() if r is not None]
    if per_scene:
        out.append(target("FDS clearance / every peer's, per scene, median >= 5", min(per_scene), 5.0, "higher", "x"))
    return out


def peers_sections(out: dict[str, Any]) -> list[Section]:
    m = out["machine"]
    lead = (
        f"Every planner on the same scenes, interleaved in one loop ({m['kernel']}, OMPL {m['ompl']},"
        f" {m['cores']} cores, {m['time']}): the {len(out['presets'])} presets and {out['scenes']} generated"
        f" solvable scenes (10 x 10 and 100 x 100, 5-100 obstacles of all three kinds), {out['repeats']} rounds"
        f" (OMPL's seed = the round). OMPL: exact validity and motion checks (fds_core.geometry), a budget of"
        f" {out['budget_s']:g} s (RRTConnect stops at its first solution, then OMPL's simplifyMax; RRT*, BIT* and"
        " PRM* use the whole budget). Success by exact geometry; length over the best path known for the scene;"
        " clearance and length over successful runs. The literal loop and gradient descent run once, on the"
        " presets only."
    )
    found = [table(out["by_group"], "scenes", lead, with_planner=True)]
    if out["reference_skipped"]:
        skipped = ", ".join(out["reference_skipped"])
        found.append(Section(notes=[f"Literal loop not run (over 0.1 s an iteration): {skipped}."]))
    rr = out["rrtstar_reach"]
    rows = [
        [
            group,
            f"{rr[group]['reached']}/{rr[group]['runs']}",
            _fmt(rr[group]["median_ms"], ".0f"),
            _fmt(rr[group]["median_over_fds"], ".1f"),
        ]
        for group in ("presets", "generated")
    ]
    title = f"RRT* run again until its path is shorter than FDS's (at most {rr['budget_s']:g} s):"
    found.append(Section(title=title, columns=["scenes", "reached", "median ms", "median × FDS's time"], rows=rows))
    by_m = table(out["by_obstacles"], "M", "Generated scenes by obstacle count:", with_planner=True)
    cr = {k: v for k, v in out.get("clearance_ratios", {}).items() if v is not None}
    if cr:
        by_m.notes = [
            "FDS's clearance over each peer's on the same scene (median over the generated scenes both solved): "
            + ", ".join(f"{k} {v:.1f}×" for k, v in cr.items())
            + "."
        ]
    by_m.targets, by_m.targets_title = out["targets"], "target (generated scenes)"
    return [*found, by_m]


def plot_peers(out: dict[str, Any], path: Path) -> bool:
    """Success rate and median time against obstacle count, one line per planner (``bench_peers.png``)."""
    plt = pyplot()
    if plt is None:
        return False
    rows = out["by_obstacles"]
    if not rows:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for planner in dict.fromkeys(r["planner"] for r in rows):
        rs = sorted((r for r in rows if r["planner"] == planner), key=lambda r: r["key"])
        x = [r["key"] for r in rs]
        axes[0].plot(x, [100 * r["success_rate"] for r in rs], "o-", label=planner)
        axes[1].semilogy(x, [r["median_ms"] or float("nan") for r in rs], "o-", label=planner)
    axes[0].set(xlabel="obstacles M", ylabel="success (%)", ylim=(0, 105), title="success on generated scenes")
    axes[1].set(xlabel="obstacles M", ylabel="median planning ms", title="planning time")
    for ax in axes:
        ax.set_xscale("log")
        ks = sorted({r["key"] for r in rows})
        ax.set_xticks(ks, [str(k) for k in ks])
        ax.minorticks_off()
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return save(plt, fig, path)
