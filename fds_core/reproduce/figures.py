"""The reproduction's figures, drawn with matplotlib (the ``report`` extra)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..dynamics import obstacle_at
from ..energy import EnergyField
from ..result import PlanResult
from ..scenario import PlannerSettings, Scenario
from .common import LABELS, PAPER_STATIC, PAPER_TABLE1, RUNS, _limits, _paper_finals, _paper_steps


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

    names.append(_calibration_figure(plt, out, cal))
    return names


def _calibration_figure(plt: Any, out: Path, cal: dict[str, Any]) -> str:
    """The literal reading's initial energy against N at each calibration T, beside the paper's figures."""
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
    return "fig_calibration.png"


def draw_dynamic_figures(out: Path, sc: Scenario, r: Any, crossing: int) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
