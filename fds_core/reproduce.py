"""``fds reproduce``: the paper's experiments, figures, ``report.md`` and ``results.json``.

Each section of the paper is a function that runs its experiments, draws its
figures into the output folder and returns a :class:`Section` (markdown and
JSON-ready results): §3.1–3.2 (static, fixed and variable step) and §3.3 (the
dynamic environment), in that order in :data:`SECTIONS`.

The report states nothing it has not computed: every parameter it names comes
from the scenario it ran, every result from the runs, and every comparison in
its prose is worded from the numbers it compares (:func:`_cmp`), so the text
cannot contradict its own tables.  Only the paper's own numbers are constants
(:data:`PAPER_STATIC`, :data:`PAPER_TABLE1`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .energy import EnergyField
from .result import PlanResult
from .scenario import Circle, PlannerSettings, Scenario, load_scenario
from .search import plan, straight_path
from .text import MissingPart, Progress, dumps, fmt
from .text import say as _say

#: The paper's numbers for §3.1–3.2 (static scene, Figs. 3–5).
PAPER_STATIC = {
    "initial_energy": 15.51,
    "fixed_0.05": {"iterations": 74, "final_energy": 0.7424},
    "fixed_0.03": {"iterations": 118, "final_energy": 0.6015, "milestone": (97, 0.7346)},
    "variable": {"iterations": 79, "final_energy": 0.5595, "milestone": (26, 0.7408)},
}

RUNS = {
    "fixed_0.05": {"step_mode": "fixed", "step": 0.05},
    "fixed_0.03": {"step_mode": "fixed", "step": 0.03},
    "variable": {"step_mode": "variable", "l0": 1.0},
}
LABELS = {"fixed_0.05": "λ = 0.05", "fixed_0.03": "λ = 0.03", "variable": "l̂ = max(G)·1"}


@dataclass
class Section:
    title: str
    markdown: str
    results: dict[str, Any]
    figures: list[str] = field(default_factory=list)


def run_summary(r: PlanResult) -> dict[str, Any]:
    return {
        "iterations": r.iterations,
        "stop_reason": r.stop_reason,
        "initial_energy": r.initial_energy,
        "final_energy": r.final_energy,
        "energy_history": r.energy_history,
        "path": r.path.tolist(),
        "path_length": r.path_length,
        "min_clearance": r.min_clearance,
        "collision_free": r.collision_free,
        "elapsed_ms": r.elapsed_ms,
        "T": r.settings["T"],
    }


#: The grid :func:`calibrate_literal` searches: T (the paper's raw units) and node counts.
CALIBRATION_T = (0.25, 0.5, 1.0, 2.0)
CALIBRATION_NODES = range(10, 161)


def calibrate_literal(sc: Scenario, target: float) -> dict[str, Any]:
    """Under the literal reading, which (nodes, T) give the paper's initial energy?

    Returns, per T, the node counts whose straight initial path comes nearest
    the target, and the lower bound ``200/(N-1)`` every path's eq. (7) energy
    obeys on the paper's diagonal (Cauchy–Schwarz: ``Σ|Δ|² >= length²/n_seg``).
    """
    temps = list(CALIBRATION_T)
    nodes = list(CALIBRATION_NODES)
    table: dict[str, list[float]] = {}
    best: list[dict[str, float]] = []
    for T in temps:
        row = []
        for n in nodes:
            f = EnergyField(sc, PlannerSettings.paper(nodes=n, T=T))
            row.append(f.total(straight_path(np.array(sc.start), np.array(sc.goal), n)))
        table[str(T)] = row
        arr = np.abs(np.array(row) - target)
        n_star = nodes[int(arr.argmin())]
        best.append({"T": T, "nodes": n_star, "initial_energy": row[nodes.index(n_star)]})
    length2 = (sc.goal[0] - sc.start[0]) ** 2 + (sc.goal[1] - sc.start[1]) ** 2
    pick = min(best, key=lambda b: abs(b["initial_energy"] - target))
    return {
        "temperatures": temps,
        "nodes": nodes,
        "initial_energy": table,
        "best": best,
        "pick": pick,
        "length2": length2,
    }


def static_section(out: Path, progress: Progress = None) -> Section:
    """§3.1–3.2 on ``paper-static``: λ = 0.05, λ = 0.03 and the variable step with l0 = 1."""
    sc = load_scenario("paper-static")
    target = float(PAPER_STATIC["initial_energy"])  # type: ignore[arg-type]
    _say(progress, f"§3.1–3.2: calibrating the literal reading against the initial energy {target:g}")
    cal = calibrate_literal(sc, target)
    lit_nodes, lit_T = int(cal["pick"]["nodes"]), float(cal["pick"]["T"])

    readings: dict[str, dict[str, PlanResult]] = {"default": {}, "literal": {}}
    for name, over in RUNS.items():
        _say(progress, f"§3.1–3.2: default reading, {LABELS[name]}")
        readings["default"][name] = plan(sc.with_planner(**over))
        _say(progress, f"§3.1–3.2: literal reading, {LABELS[name]}")
        readings["literal"][name] = plan(sc, PlannerSettings.paper(nodes=lit_nodes, T=lit_T, **over))
    _say(progress, "§3.1–3.2: literal reading, variable step with halving")
    literal_halving = plan(
        sc, PlannerSettings.paper(nodes=lit_nodes, T=lit_T, adaptive_step=True, tolerance=1e-3, **RUNS["variable"])
    )

    claims = {reading: check_static_claims(runs) for reading, runs in readings.items()}
    _say(progress, "§3.1–3.2: the orderings over N and T (default reading)")
    robust = orderings_table(sc)
    figures = draw_static_figures(out, sc, readings, cal, lit_T)
    facts = literal_facts(sc, cal, lit_T)
    results = {
        "paper": PAPER_STATIC,
        "default": {
            "settings": sc.planner.model_dump(),
            "runs": {k: run_summary(v) for k, v in readings["default"].items()},
            "claims": claims["default"],
        },
        "literal": {
            "settings": PlannerSettings.paper(nodes=lit_nodes, T=lit_T).model_dump(),
            "runs": {k: run_summary(v) for k, v in readings["literal"].items()},
            "variable_with_halving": run_summary(literal_halving),
            "claims": claims["literal"],
        },
        "calibration": {
            "best": cal["best"],
            "pick": cal["pick"],
            "path_energy_lower_bound": cal["length2"],
            "literal_facts": facts,
        },
        "orderings": robust,
    }
    md = static_markdown(sc, readings, claims, cal, facts, literal_halving, figures)
    md += "\n\n" + orderings_markdown(robust)
    return Section("§3.1–3.2 Static environment", md, results, figures)


def _energy_at(r: PlanResult, iteration: int) -> float | None:
    h = r.energy_history
    return h[iteration] if iteration < len(h) else None


def _first_below(r: PlanResult, level: float) -> int | None:
    for i, e in enumerate(r.energy_history):
        if e <= level:
            return i
    return None


def check_static_claims(runs: dict[str, PlanResult]) -> list[dict[str, Any]]:
    a, b, v = runs["fixed_0.05"], runs["fixed_0.03"], runs["variable"]
    reach = _first_below(v, a.final_energy)
    reach_b = _first_below(v, b.final_energy)
    claims = [
        (
            "a smaller step ends lower: E(λ=0.03) < E(λ=0.05)",
            b.final_energy < a.final_energy,
            f"{b.final_energy:.4f} vs {a.final_energy:.4f}",
        ),
        (
            "a smaller step takes more iterations: it(λ=0.03) > it(λ=0.05)",
            b.iterations > a.iterations,
            f"{b.iterations} vs {a.iterations}",
        ),
        (
            "the variable step ends lower than λ = 0.05",
            v.final_energy < a.final_energy,
            f"{v.final_energy:.4f} vs {a.final_energy:.4f}",
        ),
        (
            "the variable step ends lower than λ = 0.03",
            v.final_energy < b.final_energy,
            f"{v.final_energy:.4f} vs {b.final_energy:.4f}",
        ),
        (
            "the variable step takes fewer iterations than λ = 0.03",
            v.iterations < b.iterations,
            f"{v.iterations} vs {b.iterations}; "
            + (
                f"it passes λ = 0.03's final energy at iteration {reach_b}"
                if reach_b is not None
                else "it never passes λ = 0.03's final energy"
            ),
        ),
        (
            "the variable step reaches λ = 0.05's final energy sooner than λ = 0.05 does",
            reach is not None and reach < a.iterations,
            f"iteration {reach} vs {a.iterations}" if reach is not None else "never",
        ),
        (
            "every final path avoids the obstacle (exact geometry)",
            all(r.collision_free for r in runs.values()),
            ", ".join(f"{LABELS[k]}: {r.min_clearance:+.3f}" for k, r in runs.items()),
        ),
    ]
    return [{"claim": c, "holds": bool(ok), "evidence": ev} for c, ok, ev in claims]


#: The grid of the orderings table: nodes, and T as a fraction of the map's side S.
ORDERING_NODES = (20, 40, 80, 160)
ORDERING_T = (0.015, 0.02, 0.03)
#: The paper's §3.1–3.2 orderings, each a test on (λ = 0.05, λ = 0.03, variable) runs.
ORDERINGS: dict[str, Callable[[PlanResult, PlanResult, PlanResult], bool]] = {
    "E(0.05) > E(0.03)": lambda a, b, v: a.final_energy > b.final_energy,
    "E(0.03) > E(var)": lambda a, b, v: b.final_energy > v.final_energy,
    "it(0.05) < it(0.03)": lambda a, b, v: a.iterations < b.iterations,
    "it(var) < it(0.03)": lambda a, b, v: v.iterations < b.iterations,
}


def orderings_table(sc: Scenario) -> dict[str, Any]:
    """The paper's orderings under the default reading at every N of :data:`ORDERING_NODES` and T of
    :data:`ORDERING_T` (times S): one reading for every cell, nothing tuned per run."""
    S = sc.bounds.size
    cells = []
    for n in ORDERING_NODES:
        for t in ORDERING_T:
            runs = [plan(sc.with_planner(nodes=n, T=t * S, **over)) for over in RUNS.values()]
            holds = {name: bool(test(*runs)) for name, test in ORDERINGS.items()}
            cells.append(
                {
                    "nodes": n,
                    "T": t * S,
                    "holds": holds,
                    "iterations": [r.iterations for r in runs],
                    "final_energy": [r.final_energy for r in runs],
                    "collision_free": all(r.collision_free for r in runs),
                }
            )
    return {"nodes": list(ORDERING_NODES), "T": [t * S for t in ORDERING_T], "cells": cells}


def orderings_markdown(table: dict[str, Any]) -> str:
    cells = table["cells"]
    names = list(ORDERINGS)
    lines = [
        "### How robust the orderings are",
        "",
        "The default reading, unchanged, at every N and T below (λ = 0.05, λ = 0.03, l̂ = max(G)·1 each):"
        " each cell lists the orderings that hold, then iterations (0.05 / 0.03 / variable).",
        "",
        "| N \\ T | " + " | ".join(f"{t:g}" for t in table["T"]) + " |",
        "| --- |" + " --- |" * len(table["T"]),
    ]
    for n in table["nodes"]:
        row = [c for c in cells if c["nodes"] == n]
        parts = []
        for c in row:
            held = sum(c["holds"].values())
            its = " / ".join(str(i) for i in c["iterations"])
            safe = "" if c["collision_free"] else ", **a path in collision**"
            parts.append(f"{held}/{len(names)} ({its}){safe}")
        lines.append(f"| {n} | " + " | ".join(parts) + " |")
    lines.append("")
    for name in names:
        count = sum(c["holds"][name] for c in cells)
        lines.append(f"* `{name}` holds in {count} of {len(cells)} cells.")
    return "\n".join(lines)


#: The report's cells: four decimals, an em dash where there is no number.
_fmt = partial(fmt, spec=".4f", missing="—")


def _cmp(a: float, b: float, lower: str = "lower", higher: str = "higher", level: str = "level with") -> str:
    """The word that makes "a <word> b" true of the numbers as the report prints them (4 decimals)."""
    x, y = round(a, 4), round(b, 4)
    return lower if x < y else higher if x > y else level


def _pt(p: Any) -> str:
    return "(" + ", ".join(f"{float(c):g}" for c in p) + ")"


def _scene_sentence(sc: Scenario) -> str:
    """What the scene is, read from the scenario: bounds, each obstacle, start and goal."""
    b = sc.bounds
    where = (
        f"x, y in [{b.xmin:g}, {b.xmax:g}]"
        if (b.xmin, b.xmax) == (b.ymin, b.ymax)
        else f"x in [{b.xmin:g}, {b.xmax:g}], y in [{b.ymin:g}, {b.ymax:g}]"
    )
    obs = []
    for ob in sc.obstacles:
        if isinstance(ob, Circle):
            obs.append(f"a circle of radius {ob.radius:g} at {_pt(ob.center)}")
        else:
            obs.append(f"a {ob.type}")
    return f"{where}, {' and '.join(obs) or 'no obstacle'}, from {_pt(sc.start)} to {_pt(sc.goal)}"


def _paper_finals() -> list[float]:
    return [float(PAPER_STATIC[k]["final_energy"]) for k in RUNS]  # type: ignore[index]


def literal_facts(sc: Scenario, cal: dict[str, Any], lit_T: float) -> dict[str, Any]:
    """What the literal reading's failure rests on, computed: where its circle energy is 0.5 (at each
    calibration T), how many nodes eq. (7)'s floor needs for the paper's final energies, and the straight
    path's literal energy at that many nodes."""
    circle = next((ob for ob in sc.obstacles if isinstance(ob, Circle)), None)
    half: dict[str, float] = {}
    if circle is not None:
        d = np.linspace(0.0, 2.0 * circle.radius, 4001)
        ray = np.stack([circle.center[0] + d, np.full_like(d, circle.center[1])], axis=1)
        for T in cal["temperatures"]:
            g = EnergyField(sc, PlannerSettings.paper(T=T)).node_energy(ray)
            i = int(np.argmax(g < 0.5))  # the first sample below 0.5; the crossing is interpolated
            half[str(T)] = float(np.interp(0.5, [g[i], g[i - 1]], [d[i], d[i - 1]])) if i > 0 else 0.0
    lb = float(cal["length2"])
    worst = max(_paper_finals())
    need = math.floor(lb / worst + 1.0)  # N − 1 > lb / worst: more than `need` nodes
    e_need = EnergyField(sc, PlannerSettings.paper(nodes=need + 1, T=lit_T)).total(
        straight_path(np.array(sc.start), np.array(sc.goal), need + 1)
    )
    return {
        "radius": None if circle is None else float(circle.radius),
        "half_energy_distance": half,
        "paper_worst_final": worst,
        "nodes_needed": need,
        "initial_energy_at_nodes_needed": float(e_need),
    }


def static_markdown(
    sc: Scenario,
    readings: dict[str, dict[str, PlanResult]],
    claims: dict[str, list[dict[str, Any]]],
    cal: dict[str, Any],
    facts: dict[str, Any],
    literal_halving: PlanResult,
    figures: list[str],
) -> str:
    P = PAPER_STATIC
    target = float(P["initial_energy"])  # type: ignore[arg-type]
    d, lit = readings["default"], readings["literal"]
    lit_nodes, lit_T = int(cal["pick"]["nodes"]), float(cal["pick"]["T"])
    S, T, N = sc.bounds.size, d["variable"].settings["T"], sc.planner.nodes
    support = sc.planner.support
    vanish = "with its far-field floor as printed" if support is None else f"rescaled to vanish {support:g}T outside it"
    lines = [
        f"Scene `{sc.name}`: {_scene_sentence(sc)}.",
        "The paper gives neither T nor the number of nodes for this test.",
        "",
        "Two readings are run with the same search:",
        "",
        f"* **default** — the project's reading (docs: the readings table): T = {T:g} (S/{S / T:g}), {N}"
        f" nodes, circle energy 0.5 on the circle, each obstacle's energy {vanish},"
        " eq. (7) in map units against the segments' summed mean energy (the paper's per-move balance),"
        f" interior ramp, multilevel FDS, l̂ = max(G)·l0 with max(G) at least {sc.planner.min_G:g};",
        f"* **literal** — every equation as printed (eq. 3 `u = r − d²`, eq. 7 raw, eq. 5 summed over nodes),"
        f" with N = {lit_nodes} nodes and T = {lit_T:g}: of the calibration below, the pair whose straight path's"
        f" initial energy ({lit['variable'].initial_energy:.4f}) is nearest the paper's {target:g}.",
        "",
        "| | paper | default | literal |",
        "| --- | --- | --- | --- |",
        f"| initial energy | {target:g} | {d['variable'].initial_energy:.4f} | {lit['variable'].initial_energy:.4f} |",
    ]
    for key in RUNS:
        p = P[key]
        lines.append(
            f"| {LABELS[key]}: iterations | {p['iterations']} | {d[key].iterations} | {lit[key].iterations} |"  # type: ignore[index]
        )
        lines.append(
            f"| {LABELS[key]}: final energy | {p['final_energy']} | {d[key].final_energy:.4f}"  # type: ignore[index]
            f" | {lit[key].final_energy:.4f} |"
        )
        if "milestone" in p:  # type: ignore[operator]
            it, e = p["milestone"]  # type: ignore[index]
            lines.append(
                f"| {LABELS[key]}: energy at iteration {it} | {e} | {_fmt(_energy_at(d[key], it))}"
                f" | {_fmt(_energy_at(lit[key], it))} |"
            )
        lines.append(
            f"| {LABELS[key]}: min clearance | (avoids) | {d[key].min_clearance:+.3f} | {lit[key].min_clearance:+.3f} |"
        )
    lines += ["", "### The paper's claims, one by one", ""]
    lines += ["| claim | default | literal |", "| --- | --- | --- |"]
    for cd, cl in zip(claims["default"], claims["literal"], strict=False):
        mark = lambda c: ("holds" if c["holds"] else "**fails**") + f" ({c['evidence']})"  # noqa: E731
        lines.append(f"| {cd['claim']} | {mark(cd)} | {mark(cl)} |")
    lines += ["", "### Why the paper's numbers cannot all hold under one reading", ""]
    lines += _why_not_one_reading(sc, readings, cal, facts, literal_halving)
    lines += ["", _default_story(readings, claims["default"], sc), ""]
    lines += [f"![{Path(f).stem}]({f})" for f in figures]
    return "\n".join(lines)


def _why_not_one_reading(
    sc: Scenario,
    readings: dict[str, dict[str, PlanResult]],
    cal: dict[str, Any],
    facts: dict[str, Any],
    literal_halving: PlanResult,
) -> list[str]:
    """The calibration's argument and the literal reading's two failures, each worded from its numbers."""
    target = float(PAPER_STATIC["initial_energy"])  # type: ignore[arg-type]
    lit = readings["literal"]
    lit_nodes = int(cal["pick"]["nodes"])
    lb, need, worst = float(cal["length2"]), int(facts["nodes_needed"]), float(facts["paper_worst_final"])
    e_need = float(facts["initial_energy_at_nodes_needed"])
    best_final = min(_paper_finals())
    half = list(facts["half_energy_distance"].values())
    if half and max(half) - min(half) < 0.005:
        dist, whatever = f"{half[0]:.2f}", ", whatever T"
    elif half:
        dist, whatever = f"{min(half):.2f} to {max(half):.2f}", f" (T = {', '.join(facts['half_energy_distance'])})"
    else:
        dist, whatever = "", ""
    best = ", ".join(f"T = {b['T']:g}: N = {b['nodes']} ({b['initial_energy']:.2f})" for b in cal["best"])
    floor_at_pick = lb / (lit_nodes - 1)
    out = [
        f"Under eq. (7) as printed, any path from {_pt(sc.start)} to {_pt(sc.goal)} with N nodes has path energy"
        f" at least {lb:g}/(N − 1) (Cauchy–Schwarz: Σ|Δp|² ≥ length²/segments), so the paper's final energies"
        f" (at most {worst:g}) need more than {need} nodes. But the straight initial path's literal energy at"
        f" {need + 1} nodes is {e_need:.2f}, {_cmp(e_need, target, 'below', 'above', 'level with')} the paper's"
        f" {target:g}"
        + (
            f": every node within {dist} of the centre carries at least 0.5 of collision energy{whatever}."
            if dist
            else "."
        ),
        f"Calibration (`fig_calibration.png`): the node count whose initial energy is nearest {target:g} — {best}."
        f" At N = {lit_nodes} the floor on the final energy is {floor_at_pick:.3f},"
        f" {floor_at_pick / best_final:.1f} times the paper's lowest, {best_final:g}.",
        "",
    ]
    through = [k for k, r in lit.items() if r.min_clearance < 0]
    radius = facts["radius"]
    if dist and radius is not None:
        inside = "inside" if max(half) < radius else "outside"
        first = f"Its circle energy is 0.5 at d = {dist}, {inside} the radius-{radius:g} obstacle"
    else:
        first = "Its circle energy"
    if through:
        which = "all its final paths" if len(through) == len(lit) else ", ".join(LABELS[k] for k in through)
        first += f", and {which} pass through the obstacle (negative clearance)."
    else:
        first += ", yet every one of its final paths avoids the obstacle."
    v = lit["variable"]
    s1 = v.history[1].step if len(v.history) > 1 else float("nan")
    moved = not np.allclose(v.path, v.initial_path)
    second = (
        f" Its variable step l̂ = max(G)·{RUNS['variable']['l0']:g} starts at {s1:.2f}, and the literal method stops"
        f" after {v.iterations} iteration(s) ({v.stop_reason}) "
        + ("having moved the path." if moved else "with the straight path: no move of that size lowers the energy.")
    )
    third = (
        f" Halving the stalled step (with the stopping tolerance) lets it go on: {literal_halving.iterations}"
        f" iterations, final energy {literal_halving.final_energy:.4f} (`adaptive_step`, an option)."
    )
    out.append("The literal reading has two more problems the runs show. " + first + second + third)
    return out


def _default_story(readings: dict[str, dict[str, PlanResult]], claims: list[dict[str, Any]], sc: Scenario) -> str:
    """How much of the paper's qualitative story the default reading keeps, from its claims and runs."""
    d = readings["default"]
    held = [c for c in claims if c["holds"]]
    lowest = min(RUNS, key=lambda k: d[k].final_energy)
    fewest = min(RUNS, key=lambda k: d[k].iterations)
    steps = [h.step for h in d["variable"].history[1:]]
    S, T = sc.bounds.size, d["variable"].settings["T"]
    lead = (
        "The default reading keeps the paper's qualitative story: every claim above holds."
        if len(held) == len(claims)
        else f"The default reading keeps {len(held)} of the paper's {len(claims)} claims above; "
        + "; ".join(c["claim"] for c in claims if not c["holds"])
        + " fails."
    )
    ranks = (
        f"{LABELS[lowest]} ends lowest in the fewest iterations"
        if lowest == fewest
        else f"{LABELS[lowest]} ends lowest and {LABELS[fewest]} takes the fewest iterations"
    )
    annealed = (
        f"; the variable step's l̂ goes from {steps[0]:.3g} to {steps[-1]:.3g} by itself as the path leaves the field."
        if steps
        else "."
    )
    story = f" Of the three runs, {ranks}{annealed}"
    return (
        lead
        + story
        + f" The table below says how far the orderings hold away from N = {sc.planner.nodes} and T = S/{S / T:g}."
    )


def _limits(sc: Scenario) -> dict[str, tuple[float, float]]:
    """A map figure's axis limits: the scenario's bounds."""
    b = sc.bounds
    return {"xlim": (b.xmin, b.xmax), "ylim": (b.ymin, b.ymax)}


def draw_static_figures(
    out: Path,
    sc: Scenario,
    readings: dict[str, dict[str, PlanResult]],
    cal: dict[str, Any],
    lit_T: float,
) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    field_default = EnergyField(sc)
    X, Y, G = field_default.field_grid(160, 160)
    fig = plt.figure(figsize=(12, 4.2))
    ax = fig.add_subplot(1, 3, 1)
    for ob in sc.obstacles:
        o = ob.outline(99)
        ax.fill(o[:, 0], o[:, 1], color="0.6")
    ax.plot(*sc.start, "go")
    ax.plot(*sc.goal, "r*", ms=12)
    ax.set(title="(a) the obstacle", **_limits(sc), aspect="equal", xlabel="x", ylabel="y")
    ax = fig.add_subplot(1, 3, 2, projection="3d")
    surf = ax.plot_surface(X, Y, G, cmap="viridis", linewidth=0)
    ax.set(title=f"(b) collision energy g, T = {field_default.T:g}", xlabel="x", ylabel="y", zlabel="g")
    fig.colorbar(surf, ax=ax, shrink=0.6, pad=0.1, label="collision energy g")
    lit_field = EnergyField(sc, PlannerSettings.paper(T=lit_T))
    _, _, GL = lit_field.field_grid(160, 160)
    ax = fig.add_subplot(1, 3, 3, projection="3d")
    surf = ax.plot_surface(X, Y, GL, cmap="viridis", linewidth=0)
    ax.set(title=f"(c) literal eq. (3), T = {lit_T:g}", xlabel="x", ylabel="y", zlabel="g")
    fig.colorbar(surf, ax=ax, shrink=0.6, pad=0.1, label="collision energy g")
    fig.tight_layout()
    fig.savefig(out / "fig2_field.png", dpi=90)
    plt.close(fig)
    names.append("fig2_field.png")

    for num, key in zip((3, 4, 5), RUNS, strict=False):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.4))
        for ax, reading in zip(axes, ("default", "literal"), strict=False):
            r = readings[reading][key]
            f = field_default if reading == "default" else lit_field
            _, _, Gr = f.field_grid(160, 160)
            filled = ax.contourf(X, Y, Gr, 20, cmap="viridis")
            fig.colorbar(filled, ax=ax, shrink=0.85, label="collision energy g")
            for ob in sc.obstacles:
                o = ob.outline(99)
                ax.plot(o[:, 0], o[:, 1], "w-", lw=1.5)
            ax.plot(r.initial_path[:, 0], r.initial_path[:, 1], "w--", lw=1, label="initial")
            ax.plot(r.path[:, 0], r.path[:, 1], "r.-", ms=4, label="final")
            ax.set(
                title=f"{reading}: {LABELS[key]}, {r.iterations} it., E = {r.final_energy:.3f}",
                aspect="equal",
                xlabel="x",
                ylabel="y",
            )
            ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        name = f"fig{num}_{key}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        names.append(name)

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, reading in zip(axes, ("default", "literal"), strict=False):
        for key in RUNS:
            ax.plot(readings[reading][key].energy_history, label=LABELS[key])
        ax.set(title=f"{reading} reading: total energy", xlabel="iteration", ylabel="energy", yscale="log")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig_energy.png", dpi=90)
    plt.close(fig)
    names.append("fig_energy.png")

    fig, ax = plt.subplots(figsize=(6, 4))
    nodes = np.array(cal["nodes"])
    for T in cal["temperatures"]:
        ax.plot(nodes, cal["initial_energy"][str(T)], label=f"literal E₀, T = {T:g}")
    ax.plot(nodes, cal["length2"] / (nodes - 1), "k:", label=f"floor of any final energy, {cal['length2']:g}/(N−1)")
    e0, final = float(PAPER_STATIC["initial_energy"]), min(_paper_finals())  # type: ignore[arg-type]
    ax.axhline(e0, color="r", ls="--", label=f"paper E₀ = {e0:g}")
    ax.axhline(final, color="m", ls="--", label=f"paper's lowest final {final:g}")
    ax.set(xlabel="nodes N", ylabel="energy", yscale="log", title="Calibrating the literal reading")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig_calibration.png", dpi=90)
    plt.close(fig)
    names.append("fig_calibration.png")
    return names


#: The paper's Table 1 (§3.3).  Its row for steps 1–5 prints only four final energies; the missing one
#: is taken to be step 5's (the other four continue the rise the initial energies show).
PAPER_TABLE1: dict[str, list[Any]] = {
    "iterations": [1, 104, 160, 173, 116, 83, 33, 18, 12, 6, 5, 2, 1, 1, 1, 1, 1, 1, 1],
    "initial_energy": [
        0.0611,
        0.0991,
        0.1881,
        0.3594,
        0.6287,
        0.9707,
        1.3137,
        1.568,
        1.6637,
        1.5746,
        1.3246,
        0.9807,
        0.6329,
        0.3541,
        0.1727,
        0.0753,
        0.0309,
        0.013,
        0.0058,
    ],
    "final_energy": [
        0.0611,
        0.0724,
        0.0813,
        0.0961,
        None,
        0.2723,
        0.5111,
        0.8963,
        1.2984,
        1.2880,
        1.1337,
        0.9541,
        0.6329,
        0.3541,
        0.1727,
        0.0753,
        0.0309,
        0.0130,
        0.0058,
    ],
}


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    """The 2-D cross product ``u × v``: positive when ``v`` points to the left of ``u``."""
    return float(u[0] * v[1] - u[1] * v[0])


def _crossing_step(sc: Scenario, result: Any) -> int:
    """The step after which the obstacle's centre is nearest the straight start–goal line."""
    a, b = np.array(sc.start, dtype=np.float64), np.array(sc.goal, dtype=np.float64)
    d = (b - a) / np.linalg.norm(b - a)
    dist = [abs(_cross(d, np.array(st.obstacle_centers[0]) - a)) for st in result.steps]
    return int(np.argmin(dist)) + 1


def _paper_steps() -> int:
    return len(PAPER_TABLE1["iterations"])


def _peak(values: list[Any]) -> tuple[int, Any]:
    """The 1-based step of the largest value, and the value (the first, on a tie)."""
    i = max(range(len(values)), key=lambda j: (values[j], -j))
    return i + 1, values[i]


def _rise_and_fall(energies: list[float]) -> bool:
    """Rises to a peak strictly inside the run and falls after it: first and last both below the peak."""
    k, top = _peak(energies)
    return 1 < k < len(energies) and energies[0] < top and energies[-1] < top


def _edge_distance(sc: Scenario, p: list[float]) -> float:
    b = sc.bounds
    return min(p[0] - b.xmin, b.xmax - p[0], p[1] - b.ymin, b.ymax - p[1])


def _dynamic_scene(sc: Scenario, robot_speed: float) -> str:
    """The §3.3 scene, read from the scenario: its map, each obstacle's motion, the robot, the planner."""
    pl = sc.planner
    obs = []
    for ob in sc.obstacles:
        what = f"a circle of radius {ob.radius:g}" if isinstance(ob, Circle) else f"a {ob.type}"
        start = _pt(ob.reference_point())
        v = getattr(ob, "velocity", None)
        obs.append(f"{what} starting at {start} moves {_pt(v)} per step" if v and any(v) else f"{what} at {start}")
    units = " (the paper's raw units)" if pl.energy_units == "raw" else " (map units)"
    step = f"l̂ = max(G)·{pl.l0:g}" if pl.step_mode == "variable" else f"λ = {pl.step:g}"
    support = "no support cut-off" if pl.support is None else f"support {pl.support:g}·T"
    b = sc.bounds
    return (
        f"x in [{b.xmin:g}, {b.xmax:g}], y in [{b.ymin:g}, {b.ymax:g}]; {'; '.join(obs)}; the robot goes from"
        f" {_pt(sc.start)} to {_pt(sc.goal)} at {robot_speed:g} per step; T = {pl.T:g}{units},"
        f" {step}, {pl.nodes} nodes, {support}"
    )


def dynamic_section(out: Path, progress: Progress = None, sc: Scenario | None = None) -> Section:
    """§3.3 on ``paper-dynamic`` (or ``sc``): Table 1 paper vs ours, snapshots, the paper's claims checked."""
    from .dynamics import simulate

    sc = load_scenario("paper-dynamic") if sc is None else sc
    _say(progress, f"§3.3: simulating {sc.name}")
    r = simulate(sc)
    steps = r.steps
    P = PAPER_TABLE1
    n_paper = _paper_steps()
    crossing = _crossing_step(sc, r)
    peak = max(steps, key=lambda st: st.iterations)
    paper_peak_step, paper_peak = _peak(P["iterations"])
    replanned = [st for st in steps if st.iterations > min(x.iterations for x in steps)]
    initial = [st.initial_energy for st in steps]
    claims = [
        {
            "claim": "the robot never touches the obstacle (exact, swept between steps)",
            "holds": bool(all(st.safe for st in steps) and r.min_clearance > 0),
            "evidence": f"min clearance {r.min_clearance:.4f} over {len(steps)} steps, {r.waits} wait(s)",
        },
        {
            "claim": f"iterations peak as the obstacle crosses the path (within {PEAK_WINDOW} steps)",
            "holds": bool(abs(peak.step - crossing) <= PEAK_WINDOW),
            "evidence": f"peak {peak.iterations} at step {peak.step}; the obstacle crosses the start–goal line"
            f" at step {crossing} (paper: peak {paper_peak} at step {paper_peak_step})",
        },
        {
            "claim": "the energy falls at the critical moments (every step that replans)",
            "holds": bool(replanned and all(st.final_energy < st.initial_energy for st in replanned)),
            "evidence": f"{sum(st.final_energy < st.initial_energy for st in replanned)} of {len(replanned)}"
            f" replanning steps end lower",
        },
        {
            "claim": "the initial energies rise while the obstacle crosses and fall once it has passed",
            "holds": _rise_and_fall(initial),
            "evidence": f"{initial[0]:.4f} at step 1, {max(initial):.4f} at step {_peak(initial)[0]},"
            f" {initial[-1]:.4f} at step {len(steps)}",
        },
        {
            "claim": "the robot reaches the goal",
            "holds": bool(r.reached_goal),
            "evidence": f"in {len(steps)} steps (paper: {n_paper})",
        },
    ]
    figures = draw_dynamic_figures(out, sc, r, crossing)
    paper_e_step, _ = _peak(P["initial_energy"])
    lines = [
        f"Scene `{sc.name}`: {_dynamic_scene(sc, r.robot_speed)}. The paper gives neither the robot's speed nor"
        f" the obstacle's: at its own the paper's run takes {n_paper} steps, its initial energy peaking at step"
        f" {paper_e_step}; ours takes {len(steps)}, ours peaking at step {_peak(initial)[0]}.",
        "Each step the robot replans warm-started from the rest of its previous plan, moves, and the obstacle"
        " moves; safety is checked with exact geometry swept over the step.",
        "",
        "| step | iterations (paper) | iterations (ours) | initial E (paper) | initial E (ours) |"
        " final E (paper) | final E (ours) | robot | clearance |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for i, st in enumerate(steps):
        pi = P["iterations"][i] if i < n_paper else None
        pe0 = P["initial_energy"][i] if i < n_paper else None
        pe1 = P["final_energy"][i] if i < n_paper else None
        lines.append(
            f"| {st.step} | {pi if pi is not None else '—'} | {st.iterations} | {_fmt(pe0)} | {st.initial_energy:.4f}"
            f" | {_fmt(pe1)} | {st.final_energy:.4f} | ({st.robot[0]:.3f}, {st.robot[1]:.3f}) | {st.clearance:.4f} |"
        )
    lines += [
        "",
        "### The paper's claims, one by one",
        "",
        "| claim | ours |",
        "| --- | --- |",
        *[f"| {c['claim']} | {'holds' if c['holds'] else '**fails**'} ({c['evidence']}) |" for c in claims],
        "",
        _dynamic_story(sc, r, crossing),
        "",
    ]
    lines += [f"![{Path(f).stem}]({f})" for f in figures]
    results = {
        "paper": P,
        "ours": r.summary(),
        "crossing_step": crossing,
        "claims": claims,
    }
    return Section("§3.3 Dynamic environment", "\n".join(lines), results, figures)


#: How many steps from the crossing the iterations' peak may lie and still count as "at the crossing".
PEAK_WINDOW = 4


def _dynamic_story(sc: Scenario, r: Any, crossing: int) -> str:
    """The paragraph after the claims: the energies against the paper's, and where ours differ, each
    number from the run or from the paper's table and each comparison worded from them."""
    steps = r.steps
    P = PAPER_TABLE1
    paper_top = max(P["initial_energy"])
    paper_end = next(e for e in reversed(P["final_energy"]) if e is not None)
    top = max(st.initial_energy for st in steps)
    end_e = steps[-2].final_energy if len(steps) > 1 else steps[-1].final_energy
    quiet = sum(st.iterations == 1 for st in steps)
    paper_quiet = sum(i == 1 for i in P["iterations"])
    initial = [st.initial_energy for st in steps]
    both = "like the paper's they" if _rise_and_fall(initial) and _rise_and_fall(P["initial_energy"]) else "they"
    peak = max(steps, key=lambda st: st.iterations)
    # Which side of the obstacle the robot passes, against the way the obstacle heads, at the crossing.
    a, b = np.array(sc.start, dtype=np.float64), np.array(sc.goal, dtype=np.float64)
    d = (b - a) / np.linalg.norm(b - a)
    at = steps[crossing - 1]
    side = _cross(d, np.array(at.robot) - np.array(at.obstacle_centers[0]))
    v = getattr(sc.obstacles[0], "velocity", None) or [0.0, 0.0]
    heading = _cross(d, np.array(v, dtype=np.float64))
    same_way = side * heading > 0
    # How near the map's edge the robot comes away from the start and the goal (which may lie on it).
    away = [
        st
        for st in steps
        if min(np.linalg.norm(np.array(st.robot) - a), np.linalg.norm(np.array(st.robot) - b)) > 2 * r.robot_speed
    ]
    edge = min(away, key=lambda st: _edge_distance(sc, st.robot), default=None)
    gap = None if edge is None else _edge_distance(sc, edge.robot)
    if edge is None or gap is None:
        where = ""
    elif gap <= 0.005 * sc.bounds.size:
        where = f" and is pressed against the map's edge (step {edge.step})"
    else:
        where = f" and comes within {gap:.3f} of the map's edge (step {edge.step})"
    pl = sc.planner
    step = f"l̂ = max(G)·{pl.l0:g}" if pl.step_mode == "variable" else f"λ = {pl.step:g}"
    return (
        "Energies are in our reading (eq. (7) in map units against the segments' summed collision energy,"
        " weight 1, and no floor: each obstacle's energy is 0 beyond its support), so"
        f" {both} rise while the obstacle crosses (ours to {top:.2f}, the paper's to {paper_top:.2f}) and fall"
        f" once it has passed (ours {end_e:.4f} the step before the goal, the paper's {paper_end:.4f} at its"
        f" last step). {quiet} of our {len(steps)} steps are quiet (one iteration: the first moves nothing and"
        f" ends the run), {paper_quiet} of the paper's {len(P['iterations'])}. Where ours differ is the crossing:"
        " the robot passes the obstacle on the side "
        + ("the obstacle heads for" if same_way else "away from the obstacle's heading")
        + where
        + f", and the step {step} takes up to {peak.iterations} iterations a step there (step {peak.step})."
    )


def draw_dynamic_figures(out: Path, sc: Scenario, r: Any, crossing: int) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .dynamics import obstacle_at

    steps = r.steps
    picks = sorted({max(1, crossing - 3), crossing, min(len(steps), crossing + 3)})
    fig, axes = plt.subplots(1, len(picks) + 1, figsize=(4 * (len(picks) + 1), 4.2))
    trail = np.array([sc.start] + [st.robot for st in steps])
    for ax, k in zip(axes, picks, strict=False):
        st = steps[k - 1]
        # Where the obstacle was at each earlier step, fading with age, so the robot's trail is read
        # against the disc of its own time, not against where the disc is now.
        for j in range(k):
            past = obstacle_at(sc.obstacles[0], float(j)).outline(99)
            ax.plot(past[:, 0], past[:, 1], color="0.45", lw=0.8, alpha=0.12 + 0.5 * j / max(k, 1))
        ob = obstacle_at(sc.obstacles[0], float(k))  # where it is after step k, as the step records it
        o = ob.outline(99)
        ax.fill(o[:, 0], o[:, 1], color="0.6", alpha=0.45, zorder=1, label="obstacle now (faded: before)")
        path = np.array(st.path)
        ax.plot(path[:, 0], path[:, 1], "r.-", ms=3, label="plan", zorder=3)
        ax.plot(trail[: k + 1, 0], trail[: k + 1, 1], "b-", lw=2, label="robot so far", zorder=4)
        ax.set(
            title=f"step {k}: {st.iterations} iterations",
            **_limits(sc),
            aspect="equal",
            xlabel="x",
            ylabel="y",
        )
        ax.legend(loc="upper left", fontsize=7)
    ax = axes[-1]
    first = np.array(steps[0].path)
    ax.plot(first[:, 0], first[:, 1], "k--", label="initial path")
    ax.plot(trail[:, 0], trail[:, 1], "b.-", label="final path (robot)")
    start_centre = list(sc.obstacles[0].reference_point())
    centres = np.array([start_centre] + [st.obstacle_centers[0] for st in steps], dtype=np.float64)
    ax.plot(centres[:, 0], centres[:, 1], "o", color="0.6", ms=3, label="obstacle centre")
    ax.set(title="final vs initial path", **_limits(sc), aspect="equal", xlabel="x", ylabel="y")
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig6_dynamic.png", dpi=90)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    x = [st.step for st in steps]
    paper_x = range(1, _paper_steps() + 1)
    a1.plot(paper_x, PAPER_TABLE1["iterations"], "k--o", ms=3, label="paper")
    a1.plot(x, [st.iterations for st in steps], "r-o", ms=3, label="ours")
    a1.axvline(crossing, color="0.7", ls=":", label="obstacle crosses")
    a1.set(xlabel="step", ylabel="iterations", title="Table 1: iterations")
    a1.legend(fontsize=8)
    a2.plot(paper_x, PAPER_TABLE1["initial_energy"], "k--", label="paper, initial")
    a2.plot(x, [st.initial_energy for st in steps], "r--", label="ours, initial")
    a2.plot(x, [st.final_energy for st in steps], "r-", label="ours, final")
    a2.set(xlabel="step", ylabel="energy", title="Table 1: energies")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig_table1.png", dpi=90)
    plt.close(fig)
    return ["fig6_dynamic.png", "fig_table1.png"]


SECTIONS: list[Callable[[Path, Progress], Section]] = [static_section, dynamic_section]


def require_figures() -> None:
    """:class:`~fds_core.text.MissingPart` unless matplotlib, which draws the figures, is installed."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingPart("fds reproduce (its figures)", "matplotlib", "report") from None


def reproduce(out: str | Path, progress: Progress = None) -> dict[str, Any]:
    """Run every section, write ``report.md``, ``results.json`` and the figures into ``out``."""
    require_figures()
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    sections = [make(outdir, progress) for make in SECTIONS]
    report = ["# Reproduction of the FDS paper", ""]
    for s in sections:
        report += [f"## {s.title}", "", s.markdown, ""]
    (outdir / "report.md").write_text("\n".join(report), encoding="utf-8")
    results = {s.title: s.results for s in sections}
    (outdir / "results.json").write_text(dumps(results, indent=1, default=_json_default), encoding="utf-8")
    return results


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(type(x).__name__)
