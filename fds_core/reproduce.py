"""``fds reproduce``: the paper's experiments, figures, ``report.md`` and ``results.json``.

Each section of the paper is a function that runs its experiments, draws its
figures into the output folder and returns a :class:`Section` (markdown and
JSON-ready results).  §3.1–3.2 (static, fixed and variable step) is here;
further sections (§3.3, the dynamic environment) append to ``SECTIONS``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .energy import EnergyField
from .scenario import PlannerSettings, Scenario, load_scenario
from .search import PlanResult, plan, straight_path

Progress = Callable[[str], None] | None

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


def _say(progress: Progress, msg: str) -> None:
    if progress is not None:
        progress(msg)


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
        "T": r.T,
    }


def calibrate_literal(sc: Scenario, target: float) -> dict[str, Any]:
    """Under the literal reading, which (nodes, T) give the paper's initial energy?

    Returns, per T, the node counts whose straight initial path comes nearest
    the target, and the lower bound ``200/(N-1)`` every path's eq. (7) energy
    obeys on the paper's diagonal (Cauchy–Schwarz: ``Σ|Δ|² >= length²/n_seg``).
    """
    temps = [0.25, 0.5, 1.0, 2.0]
    nodes = list(range(10, 161))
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
    return {"temperatures": temps, "nodes": nodes, "initial_energy": table, "best": best, "length2": length2}


def static_section(out: Path, progress: Progress = None) -> Section:
    """§3.1–3.2 on ``paper-static``: λ = 0.05, λ = 0.03 and the variable step with l0 = 1."""
    sc = load_scenario("paper-static")
    target = PAPER_STATIC["initial_energy"]
    _say(progress, "§3.1–3.2: calibrating the literal reading against the initial energy 15.51")
    cal = calibrate_literal(sc, float(target))  # type: ignore[arg-type]
    lit_pick = next(b for b in cal["best"] if b["T"] == 0.5)
    lit_nodes, lit_T = int(lit_pick["nodes"]), float(lit_pick["T"])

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
        "calibration": {"best": cal["best"], "path_energy_lower_bound": cal["length2"]},
        "orderings": robust,
    }
    md = static_markdown(readings, claims, cal, lit_nodes, lit_T, literal_halving, figures)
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


def _fmt(x: float | None, digits: int = 4) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def static_markdown(
    readings: dict[str, dict[str, PlanResult]],
    claims: dict[str, list[dict[str, Any]]],
    cal: dict[str, Any],
    lit_nodes: int,
    lit_T: float,
    literal_halving: PlanResult,
    figures: list[str],
) -> str:
    P = PAPER_STATIC
    d, lit = readings["default"], readings["literal"]
    lines = [
        "Scene `paper-static`: x, y in [0, 10], a circle of radius 2 at (5, 5), from (0, 0) to (10, 10).",
        "The paper gives neither T nor the number of nodes for this test.",
        "",
        "Two readings are run with the same search:",
        "",
        f"* **default** — the project's reading (docs: the readings table): T = {d['variable'].T:g} (S/50), 40"
        " nodes, circle energy 0.5 on the circle, each obstacle's energy rescaled to vanish 2T outside it,"
        " eq. (7) in map units against the segments' summed mean energy (the paper's per-move balance),"
        " interior ramp, multilevel FDS, l̂ = max(G)·l0 with max(G) at least 0.01;",
        f"* **literal** — every equation as printed (eq. 3 `u = r − d²`, eq. 7 raw, eq. 5 summed over nodes),"
        f" with N = {lit_nodes} nodes and T = {lit_T:g}, the calibration below that makes the initial energy"
        " 15.51.",
        "",
        "| | paper | default | literal |",
        "| --- | --- | --- | --- |",
        f"| initial energy | {P['initial_energy']} | {d['variable'].initial_energy:.4f}"
        f" | {lit['variable'].initial_energy:.4f} |",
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
    lb = cal["length2"]
    best = ", ".join(f"T = {b['T']:g}: N = {b['nodes']} ({b['initial_energy']:.2f})" for b in cal["best"])
    lines += [
        "",
        "### Why the paper's numbers cannot all hold under one reading",
        "",
        f"Under eq. (7) as printed, any path from (0, 0) to (10, 10) with N nodes has path energy at least"
        f" {lb:g}/(N − 1) (Cauchy–Schwarz: Σ|Δp|² ≥ length²/segments), so final energies below 1 need more than"
        f" {int(lb) + 1} nodes. But the straight initial path's energy at that many nodes is far above 15.51:"
        " every node within 1.22 of the centre carries at least 0.5 of collision energy, whatever T.",
        f"Calibration (`fig_calibration.png`): the node count whose initial energy is nearest 15.51 — {best}."
        f" At N = {lit_nodes} the floor on the final energy is {lb / (lit_nodes - 1):.3f},"
        f" {lb / (lit_nodes - 1) / P['variable']['final_energy']:.1f} times the paper's 0.5595.",  # type: ignore[index]
        "",
        "The literal reading has two more problems the runs show. Its circle energy is 0.5 at d = 1.22, well"
        " inside the radius-2 obstacle, so its final paths pass through the obstacle (negative clearance)."
        " And its variable step l̂ = max(G)·1 starts near 1: no move of that size lowers the energy, so the"
        f" literal method stops after {lit['variable'].iterations} iteration(s) with the straight path. Halving"
        f" the stalled step (with the stopping tolerance) lets it go on:"
        f" {literal_halving.iterations}"
        f" iterations, final energy {literal_halving.final_energy:.4f} (`adaptive_step`, an option).",
        "",
        "The default reading keeps the paper's qualitative story: a smaller fixed step ends lower in more"
        " iterations, and the variable step, whose l̂ = max(G)·1 shrinks by itself as the path leaves the"
        " floor-free field, ends lowest in the fewest iterations. The table below says how far that holds"
        " away from N = 40 and T = S/50.",
        "",
    ]
    lines += [f"![{Path(f).stem}]({f})" for f in figures]
    return "\n".join(lines)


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
    ax.set(title="(a) the obstacle", xlim=(0, 10), ylim=(0, 10), aspect="equal", xlabel="x", ylabel="y")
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
    ax.plot(nodes, cal["length2"] / (nodes - 1), "k:", label="floor of any final energy, 200/(N−1)")
    ax.axhline(PAPER_STATIC["initial_energy"], color="r", ls="--", label="paper E₀ = 15.51")  # type: ignore[arg-type]
    ax.axhline(PAPER_STATIC["variable"]["final_energy"], color="m", ls="--", label="paper final 0.5595")  # type: ignore[index]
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


def _crossing_step(sc: Scenario, result: Any) -> int:
    """The step after which the obstacle's centre is nearest the straight start–goal line."""
    a, b = np.array(sc.start, dtype=np.float64), np.array(sc.goal, dtype=np.float64)
    d = (b - a) / np.linalg.norm(b - a)
    dist = [abs(float(np.cross(d, np.array(st.obstacle_centers[0]) - a))) for st in result.steps]
    return int(np.argmin(dist)) + 1


def dynamic_section(out: Path, progress: Progress = None) -> Section:
    """§3.3 on ``paper-dynamic``: Table 1 paper vs ours, snapshots, the paper's claims checked."""
    from .dynamics import simulate

    sc = load_scenario("paper-dynamic")
    _say(progress, "§3.3: simulating paper-dynamic")
    r = simulate(sc)
    steps = r.steps
    crossing = _crossing_step(sc, r)
    peak = max(steps, key=lambda st: st.iterations)
    replanned = [st for st in steps if st.iterations > min(x.iterations for x in steps)]
    claims = [
        {
            "claim": "the robot never touches the obstacle (exact, swept between steps)",
            "holds": bool(all(st.safe for st in steps) and r.min_clearance > 0),
            "evidence": f"min clearance {r.min_clearance:.4f} over {len(steps)} steps, {r.waits} wait(s)",
        },
        {
            "claim": "iterations peak as the obstacle crosses the path",
            "holds": bool(abs(peak.step - crossing) <= 4),
            "evidence": f"peak {peak.iterations} at step {peak.step}; the obstacle crosses the start–goal line"
            f" at step {crossing} (paper: peak 173 at step 4)",
        },
        {
            "claim": "the energy falls at the critical moments (every step that replans)",
            "holds": bool(replanned and all(st.final_energy < st.initial_energy for st in replanned)),
            "evidence": f"{sum(st.final_energy < st.initial_energy for st in replanned)} of {len(replanned)}"
            f" replanning steps end lower",
        },
        {
            "claim": "the robot reaches the goal",
            "holds": bool(r.reached_goal),
            "evidence": f"in {len(steps)} steps (paper: 19)",
        },
    ]
    figures = draw_dynamic_figures(out, sc, r, crossing)
    P = PAPER_TABLE1
    lines = [
        "Scene `paper-dynamic`: x, y in [0, 2]; a circle of radius 0.2 starting at (2, 0) moves (−0.1, 0.1) per"
        " step along the diagonal towards (0, 2); the robot goes from (0, 0) to (2, 2) at 0.16 per step;"
        f" T = 0.28 (the paper's raw units), l̂ = max(G)·0.02, 40 nodes, support {sc.planner.support:g}·T. The"
        " paper gives neither the robot's speed nor the obstacle's: at these the paper's run takes 19 steps"
        f" with the crossing mid-run; ours takes {len(steps)}.",
        "Each step the robot replans warm-started from the rest of its previous plan, moves, and the obstacle"
        " moves; safety is checked with exact geometry swept over the step.",
        "",
        "| step | iterations (paper) | iterations (ours) | initial E (paper) | initial E (ours) |"
        " final E (paper) | final E (ours) | robot | clearance |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for i, st in enumerate(steps):
        pi = P["iterations"][i] if i < 19 else None
        pe0 = P["initial_energy"][i] if i < 19 else None
        pe1 = P["final_energy"][i] if i < 19 else None
        lines.append(
            f"| {st.step} | {pi if pi is not None else '—'} | {st.iterations} | {_fmt(pe0)} | {st.initial_energy:.4f}"
            f" | {_fmt(pe1)} | {st.final_energy:.4f} | ({st.robot[0]:.3f}, {st.robot[1]:.3f}) | {st.clearance:.4f} |"
        )
    quiet = sum(st.iterations == 1 for st in steps)
    peak_e = max(st.initial_energy for st in steps)
    end_e = steps[-2].final_energy if len(steps) > 1 else steps[-1].final_energy
    lines += [
        "",
        "### The paper's claims, one by one",
        "",
        "| claim | ours |",
        "| --- | --- |",
        *[f"| {c['claim']} | {'holds' if c['holds'] else '**fails**'} ({c['evidence']}) |" for c in claims],
        "",
        "Energies are in our reading (eq. (7) in map units against the segments' summed collision energy,"
        " weight 1, and no floor: each obstacle's energy is 0 beyond its support), so like the paper's they"
        f" rise while the obstacle crosses (ours to {peak_e:.2f}, the paper's to 1.66) and fall to the path's"
        f" own spring energy once it has passed (ours {end_e:.4f} the step before the goal, the paper's 0.006)."
        f" {quiet} of our {len(steps)} steps are quiet (one iteration: the first moves nothing and ends the"
        " run, as in the paper's Table 1). Where ours differ is the crossing: the robot goes round the side"
        " of the obstacle it meets first, is pressed against the map's edge as the obstacle heads the same"
        " way, and the small step l̂ = max(G)·0.02 takes hundreds of iterations a step there.",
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
            xlim=(0, 2),
            ylim=(0, 2),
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
    ax.set(title="final vs initial path", xlim=(0, 2), ylim=(0, 2), aspect="equal", xlabel="x", ylabel="y")
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig6_dynamic.png", dpi=90)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    x = [st.step for st in steps]
    a1.plot(range(1, 20), PAPER_TABLE1["iterations"], "k--o", ms=3, label="paper")
    a1.plot(x, [st.iterations for st in steps], "r-o", ms=3, label="ours")
    a1.axvline(crossing, color="0.7", ls=":", label="obstacle crosses")
    a1.set(xlabel="step", ylabel="iterations", title="Table 1: iterations")
    a1.legend(fontsize=8)
    a2.plot(range(1, 20), PAPER_TABLE1["initial_energy"], "k--", label="paper, initial")
    a2.plot(x, [st.initial_energy for st in steps], "r--", label="ours, initial")
    a2.plot(x, [st.final_energy for st in steps], "r-", label="ours, final")
    a2.set(xlabel="step", ylabel="energy", title="Table 1: energies")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig_table1.png", dpi=90)
    plt.close(fig)
    return ["fig6_dynamic.png", "fig_table1.png"]


SECTIONS: list[Callable[[Path, Progress], Section]] = [static_section, dynamic_section]


def reproduce(out: str | Path, progress: Progress = None) -> dict[str, Any]:
    """Run every section, write ``report.md``, ``results.json`` and the figures into ``out``."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise RuntimeError("fds reproduce draws with matplotlib: pip install 'fds-planner[report]'") from None
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    sections = [make(outdir, progress) for make in SECTIONS]
    report = ["# Reproduction of the FDS paper", ""]
    for s in sections:
        report += [f"## {s.title}", "", s.markdown, ""]
    (outdir / "report.md").write_text("\n".join(report), encoding="utf-8")
    results = {s.title: s.results for s in sections}
    (outdir / "results.json").write_text(json.dumps(results, indent=1, default=_json_default), encoding="utf-8")
    return results


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(type(x).__name__)
