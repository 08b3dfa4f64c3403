"""§3.1–3.2 of the paper: the static scene with the fixed and the variable step (Figs. 3–5), both readings."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..energy import EnergyField
from ..result import PlanResult
from ..scenario import Circle, PlannerSettings, Scenario, load_scenario
from ..search import plan, straight_path
from ..text import Progress
from ..text import say as _say
from .common import LABELS, PAPER_STATIC, RUNS, Section, _cmp, _fmt, _paper_finals, _pt, run_summary
from .figures import draw_static_figures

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
        "Two readings are run, each with its own search settings:",
        "",
        f"* **default** — the project's reading (docs: the readings table): T = {T:g} (S/{S / T:g}), {N}"
        f" nodes, circle energy 0.5 on the circle, each obstacle's energy {vanish},"
        " eq. (7) in map units against the segments' summed mean energy (the paper's per-move balance),"
        f" interior ramp, multilevel FDS, l̂ = max(G)·l0 with max(G) at least {sc.planner.min_G:g};",
        f"* **literal** — every equation as printed (eq. 3 `u = r − d²`, eq. 7 raw, eq. 5 summed over nodes)"
        " and the paper's loop alone (node by node, one level, no start bend, no global stage, no tolerance),"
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
    annealed = _step_sentence(sc, steps)
    story = f" Of the three runs, {ranks}{annealed}"
    return (
        lead
        + story
        + f" The table below says how far the orderings hold away from N = {sc.planner.nodes} and T = S/{S / T:g}."
    )


def _step_sentence(sc: Scenario, steps: list[float]) -> str:
    """What the variable step did, worded from its values: where it sat at its cap (a quarter of the
    coarsest level's segment) or its floor (``min_G·l0``), and how often."""
    from ..search import STEP_PER_SEGMENT, level_counts

    if not steps:
        return "."
    pl = sc.planner
    l0 = pl.l0 if pl.l0 is not None else sc.bounds.size / 10.0
    floor = pl.min_G * l0
    seg = float(np.linalg.norm(np.subtract(sc.goal, sc.start))) / (level_counts(pl.nodes)[0] - 1)
    cap = STEP_PER_SEGMENT * seg if pl.multilevel else math.inf
    at_floor = sum(abs(x - floor) <= 1e-12 * max(1.0, floor) for x in steps)
    at_cap = sum(abs(x - cap) <= 1e-12 * max(1.0, cap) for x in steps)
    start = " (the cap: a quarter of the coarsest level's segment)" if abs(steps[0] - cap) <= 1e-12 * cap else ""
    end = " (the floor min_G·l0)" if abs(steps[-1] - floor) <= 1e-12 * max(1.0, floor) else ""
    return (
        f"; the variable step's l̂ runs from {steps[0]:.3g}{start} to {steps[-1]:.3g}{end}, {at_cap} of its"
        f" {len(steps)} iterations at the cap and {at_floor} at the floor."
    )
