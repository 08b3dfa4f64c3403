"""The planners part's records and what is made of them: ratios, fitted exponents, targets, tables, plot.

Runs are told apart by their fields (:attr:`Run.group`, :attr:`Run.planner`, :attr:`Run.scene`, ...), never
by reading their case labels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..planners import PlannerSpec, available
from ..text import fmt as _fmt
from .common import clean, pyplot, save
from .report import Section, render, target


@dataclass
class Run:
    case: str
    planner: str
    median_ms: float
    repeats: int
    iterations: int
    ms_per_iteration: float
    final_energy: float
    collision_free: bool
    nodes: int = 0
    obstacles: int = 0
    estimated: bool = False  # the reference's time extrapolated from its first iterations (it was not run out)
    times_ms: list[float] = field(default_factory=list)
    min_ms: float = 0.0
    moved: int = 0  # node moves over the whole run (0: the path never left its start)
    group: str = "cases"  # "cases", "sweep" or "cutoff" (see fds_core.bench.speed)
    scene: str = ""  # the scenario's name
    step_mode: str = "fixed"
    cutoff: float | None = None  # the cutoff in force (the "cutoff" group's), in multiples of T


def compared() -> list[PlannerSpec]:
    """The energy planners that run beside FDS on its energy (its main cases, the optimum's ratios): every
    one of :mod:`fds_core.planners` but FDS, OMPL's (``--peers``) and the literal loop, which the bench runs
    on a time budget as the baseline."""
    return [p for p in available() if not p.ompl and p.name not in ("fds", "reference")]


def figures(
    runs: list[Run], optima: dict[str, Any], scaling: dict[str, Any], cutoff: float, head: dict[str, Any]
) -> dict[str, Any]:
    """The JSON object of the planners part: ``head`` (the machine, the kernel's compile time), the runs,
    what is computed from them, the targets and the Markdown."""
    out: dict[str, Any] = {
        **head,
        "planner": [clean(asdict(r)) for r in runs],
        "speed_ratio_reference_over_fds": speed_ratios(runs),
        "speed_ratio_per_iteration": speed_ratios(runs, per_iteration=True),
        "optimum": optima,
        "quality": quality(runs, optima),
        "exponents": exponents(runs),
        "cutoff": {"value": cutoff, "saving": cutoff_saving(runs)},
        "obstacle_scaling": scaling,
    }
    out["targets"] = targets(out, runs)
    out["markdown"] = render(sections(out, runs))
    return out


def _group(runs: Sequence[Run], group: str, planner: str | None = None) -> list[Run]:
    return [r for r in runs if r.group == group and (planner is None or r.planner == planner)]


def speed_ratios(runs: list[Run], per_iteration: bool = False) -> dict[str, float]:
    """Reference / fds, in time to converge (only where the reference ran out) or per iteration."""
    out: dict[str, float] = {}
    for r in runs:
        if r.planner != "reference" or ((r.estimated or stalled(r)) and not per_iteration):
            continue
        fds = next(x for x in runs if x.group == r.group and x.case == r.case and x.planner == "fds")
        if per_iteration:
            out[r.case] = r.ms_per_iteration / fds.ms_per_iteration
        else:
            out[r.case] = r.median_ms / fds.median_ms
    return out


def stalled(r: Run) -> bool:
    """A literal run that moved nothing: the paper's variable step l̂ = max(G)·l0 too large for any move."""
    return r.planner == "reference" and not r.estimated and r.moved == 0


def quality(runs: list[Run], optima: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Final energy / the L-BFGS optimum, per case and planner."""
    names = ("fds", *(p.name for p in compared()))
    out: dict[str, dict[str, float]] = {}
    for case, opt in optima.items():
        out[case] = {}
        for r in _group(runs, "cases"):
            if r.case == case and r.planner in names and opt["energy"] > 0:
                out[case][r.planner] = r.final_energy / opt["energy"]
    return out


def _slope(x: Sequence[float], y: Sequence[float]) -> float | None:
    if len(x) < 2:
        return None
    lx, ly = np.log(np.asarray(x, dtype=float)), np.log(np.asarray(y, dtype=float))
    return float(np.polyfit(lx, ly, 1)[0])


def exponents(runs: list[Run]) -> dict[str, Any]:
    """Fitted exponents of the cost per iteration: in N at each M, in M at each N, and jointly."""
    sweep = _group(runs, "sweep", "fds")
    ns = sorted({r.nodes for r in sweep})
    ms = sorted({r.obstacles for r in sweep})
    in_n = {
        str(m): _slope(
            [r.nodes for r in sweep if r.obstacles == m], [r.ms_per_iteration for r in sweep if r.obstacles == m]
        )
        for m in ms
    }
    in_m = {
        str(n): _slope(
            [r.obstacles for r in sweep if r.nodes == n], [r.ms_per_iteration for r in sweep if r.nodes == n]
        )
        for n in ns
    }
    joint = None
    if len(sweep) >= 3 and len(ns) > 1 and len(ms) > 1:
        X = np.column_stack(
            [np.ones(len(sweep)), np.log([r.nodes for r in sweep]), np.log([r.obstacles for r in sweep])]
        )
        coef = np.linalg.lstsq(X, np.log([r.ms_per_iteration for r in sweep]), rcond=None)[0]
        joint = {"N": float(coef[1]), "M": float(coef[2])}
    cut = _group(runs, "cutoff")
    in_m_cut = _slope([r.obstacles for r in cut], [r.ms_per_iteration for r in cut]) if cut else None
    return {"in_N_at_M": in_n, "in_M_at_N": in_m, "joint": joint, "in_M_with_cutoff": in_m_cut}


def cutoff_saving(runs: list[Run]) -> dict[str, float]:
    """ms per iteration with the cutoff / without, at the largest N, per M."""
    out: dict[str, float] = {}
    sweep = _group(runs, "sweep", "fds")
    for r in _group(runs, "cutoff"):
        base = next((x for x in sweep if x.nodes == r.nodes and x.obstacles == r.obstacles), None)
        if base is not None:
            out[str(r.obstacles)] = r.ms_per_iteration / base.ms_per_iteration
    return out


def targets(out: dict[str, Any], runs: list[Run]) -> list[dict[str, Any]]:
    """Each target of the bench, the figure measured and by how much it is met or missed."""
    rows: list[dict[str, Any]] = []
    main = _group(runs, "cases", "fds")
    ps = [r for r in main if r.scene == "paper-static"]
    if ps:
        rows.append(
            target(
                "paper-static converges (slowest of the three settings)", max(r.median_ms for r in ps), 2.0, unit="ms"
            )
        )
        shipped = [r for r in ps if r.step_mode == "variable"]  # the preset's own settings: the variable step, l0 = 1
        if shipped:
            rows.append(
                target("paper-static as shipped (the variable step) converges", shipped[0].median_ms, 2.0, unit="ms")
            )
    big_case = next((r.case for r in main if r.nodes == 200 and r.obstacles == 30), None)
    ratio = out["speed_ratio_reference_over_fds"].get(big_case)
    if ratio is None:
        ratio = out["speed_ratio_per_iteration"].get(big_case)
        name = "30 obstacles x 200 nodes: reference / fds, per iteration (the literal run stalls or was not run out)"
    else:
        name = "30 obstacles x 200 nodes: reference / fds (time to converge)"
    rows.append(target(name, ratio, 100.0, "higher", "x"))
    big = [r for r in _group(runs, "sweep", "fds") if r.nodes == 1600 and r.obstacles == 100]
    if big:
        rows.append(target("1600 nodes x 100 obstacles converge", big[0].median_ms, 200.0, unit="ms"))
    for case in dict.fromkeys(r.case for r in ps):
        v = out["quality"].get(case, {})
        if v.get("fds") is not None:
            rows.append(target(f"{case}: final energy / L-BFGS optimum", v["fds"], 1.02))
    rows += _scaling_targets(out.get("obstacle_scaling"))
    ex = out["exponents"]
    if ex["joint"]:
        rows.append(target("cost per iteration: exponent in N (linear: 1)", ex["joint"]["N"], 1.1))
        rows.append(target("cost per iteration: exponent in M (sub-linear: < 1)", ex["joint"]["M"], 1.0))
    return rows


def _scaling_targets(sc: dict[str, Any] | None) -> list[dict[str, Any]]:
    if not sc:
        return []
    m0, m1 = sc["obstacles"]
    return [
        target(
            f"cost per iteration, {m1} obstacles / {m0} at {sc['nodes']} nodes ({row['samples']} samples per segment)",
            row["ratio"],
            5.0,
            unit="x",
        )
        for row in sc["rows"]
    ]


def sections(out: dict[str, Any], runs: list[Run]) -> list[Section]:
    """The planners part's tables, in order."""
    found = [
        _runs_table(out, runs),
        _optimum_table(out),
        _ratio_table(out),
        _sweep_table(out, runs),
        _scaling_table(out),
    ]
    kept = [s for s in found if s is not None]
    if out["targets"]:
        kept.append(Section(targets=out["targets"]))
    return kept


def _runs_table(out: dict[str, Any], runs: list[Run]) -> Section:
    rows = []
    for r in _group(runs, "cases"):
        est = " (estimated)" if r.estimated else " (stalled: moved nothing)" if stalled(r) else ""
        free = "–" if r.estimated else ("yes" if r.collision_free else "no")
        rows.append(
            [
                r.case,
                r.planner + est,
                f"{r.median_ms:.1f}",
                f"{r.min_ms:.1f}",
                str(r.repeats),
                str(r.iterations),
                f"{r.ms_per_iteration:.3f}",
                _fmt(r.final_energy, ".4f"),
                free,
            ]
        )
    columns = [
        "case",
        "planner",
        "median ms",
        "min ms",
        "repeats",
        "iterations",
        "ms / iteration",
        "final energy",
        "collision-free",
    ]
    title = (
        f"Kernel: {out['machine']['kernel']}, compiled (or loaded from its cache) in {out['kernel_compile_s']:.1f} s."
    )
    return Section(title=title, columns=columns, rows=rows, align="llrrrrrrl")


def _optimum_table(out: dict[str, Any]) -> Section | None:
    if not out["optimum"]:
        return None
    names = ["fds", *(p.name for p in compared())]
    rows = []
    for case, opt in out["optimum"].items():
        q = out["quality"].get(case, {})
        rows.append([case, f"{opt['energy']:.4f}", f"{opt['ms']:.0f}", *(_fmt(q.get(n), ".4f") for n in names)])
    return Section(columns=["case", "L-BFGS optimum", "its ms", *(f"{n} / optimum" for n in names)], rows=rows)


def _ratio_table(out: dict[str, Any]) -> Section | None:
    ratios, per_it = out["speed_ratio_reference_over_fds"], out["speed_ratio_per_iteration"]
    if not per_it:
        return None
    rows = [
        [case, f"{_fmt(ratios.get(case), '.0f')}{'×' if case in ratios else ''}", f"{per_it[case]:.0f}×"]
        for case in per_it
    ]
    return Section(columns=["case", "reference / fds, time to converge", "reference / fds, per iteration"], rows=rows)


def _sweep_table(out: dict[str, Any], runs: list[Run]) -> Section | None:
    sweep = _group(runs, "sweep", "fds")
    if not sweep and not _group(runs, "cutoff"):
        return None
    ns = sorted({r.nodes for r in [*sweep, *_group(runs, "cutoff")]})
    rows = []
    for m in sorted({r.obstacles for r in [*sweep, *_group(runs, "cutoff")]}):
        cells = []
        for n in ns:
            c = next((x for x in sweep if x.nodes == n and x.obstacles == m), None)
            cells.append("–" if c is None else f"{c.median_ms:.1f} ({c.iterations}) {c.ms_per_iteration:.2f}")
        rows.append([str(m), *cells])
    notes = []
    still = [f"N={r.nodes}, M={r.obstacles}" for r in sweep if r.moved == 0]
    if still:
        notes.append(
            "FDS moved no node in: " + "; ".join(still) + " (its first iteration found nothing to improve"
            " and ended the run: there the straight line misses every obstacle's support; those rows time"
            " one quiet iteration)."
        )
    notes.append(_exponents_note(out, ns))
    title = "Sweep, FDS: median ms to converge (iterations) and ms per iteration"
    return Section(title=title, columns=["M \\ N", *(str(n) for n in ns)], rows=rows, notes=notes)


def _exponents_note(out: dict[str, Any], ns: list[int]) -> str:
    ex = out["exponents"]
    j = ex["joint"]
    text = (
        "Fitted exponents of the cost per iteration: in N "
        + ", ".join(f"{_fmt(v)} (M={m})" for m, v in ex["in_N_at_M"].items())
        + "; in M "
        + ", ".join(f"{_fmt(v)} (N={n})" for n, v in ex["in_M_at_N"].items())
        + (f"; jointly N^{j['N']:.2f} M^{j['M']:.2f}" if j else "")
        + (f"; in M with the cutoff at N={ns[-1]}: {_fmt(ex['in_M_with_cutoff'])}" if ex["in_M_with_cutoff"] else "")
        + "."
    )
    sv = out["cutoff"]["saving"]
    if sv:
        text += (
            f"\nCutoff {out['cutoff']['value']:g}·T at N={ns[-1]}: ms per iteration × "
            + ", ".join(f"{v:.2f} (M={m})" for m, v in sv.items())
            + " of the exact planner's."
        )
    return text


def _scaling_table(out: dict[str, Any]) -> Section | None:
    sc = out.get("obstacle_scaling")
    if not sc:
        return None
    m0, m1 = sc["obstacles"]
    rows = []
    for row in sc["rows"]:
        used = row["samples_used"]
        label = row["samples"] if row["samples"] != "automatic" else f"automatic ({used[m0]}, {used[m1]})"
        ms = row["ms_per_iteration"]
        rows.append([str(label), f"{ms[m0]:.3f}", f"{ms[m1]:.3f}", f"{row['ratio']:.2f}×"])
    title = (
        f"Cost per iteration among {m0} and {m1} obstacles, {sc['nodes']} nodes (one level, fixed step; medians"
        f" of {sc['rounds']} interleaved rounds)"
    )
    return Section(
        title=title, columns=["samples per segment", f"ms / iteration, M = {m0}", f"M = {m1}", "ratio"], rows=rows
    )


def plot(out: dict[str, Any], path: Path) -> bool:
    """The sweep's cost per iteration against N (one line per M) and against M (one per N), log-log."""
    plt = pyplot()
    if plt is None:
        return False
    sweep = [r for r in out["planner"] if r["group"] == "sweep" and r["planner"] == "fds"]
    if not sweep:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for m in sorted({r["obstacles"] for r in sweep}):
        rs = sorted((r for r in sweep if r["obstacles"] == m), key=lambda r: r["nodes"])
        axes[0].loglog([r["nodes"] for r in rs], [r["ms_per_iteration"] for r in rs], "o-", label=f"M = {m}")
    for n in sorted({r["nodes"] for r in sweep}):
        rs = sorted((r for r in sweep if r["nodes"] == n), key=lambda r: r["obstacles"])
        axes[1].loglog([r["obstacles"] for r in rs], [r["ms_per_iteration"] for r in rs], "o-", label=f"N = {n}")
    cut = sorted((r for r in out["planner"] if r["group"] == "cutoff"), key=lambda r: r["obstacles"])
    if cut:
        xs, ys = [r["obstacles"] for r in cut], [r["ms_per_iteration"] for r in cut]
        axes[1].loglog(xs, ys, "k--", label=f"N = {cut[0]['nodes']}, cutoff")
    n0 = np.array([min(r["nodes"] for r in sweep), max(r["nodes"] for r in sweep)], dtype=float)
    y0 = min(r["ms_per_iteration"] for r in sweep if r["nodes"] == n0[0])
    axes[0].loglog(n0, y0 * n0 / n0[0], ":", color="grey", label="∝ N")
    axes[0].set(xlabel="nodes N", ylabel="ms per iteration", title="cost per iteration vs N")
    axes[1].set(xlabel="obstacles M", ylabel="ms per iteration", title="cost per iteration vs M")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return save(plt, fig, path)
