"""`fds reproduce`'s figures (issue 12, item 14): every plot axis is labelled, every energy map has a
colour bar, and Fig. 6 draws where the obstacle was, not only where it is."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib", reason="the report extra (matplotlib) draws the figures")

from matplotlib.figure import Figure  # noqa: E402

from fds_core import reproduce  # noqa: E402
from fds_core.dynamics import obstacle_at, simulate  # noqa: E402
from fds_core.scenario import load_scenario  # noqa: E402
from fds_core.search import plan  # noqa: E402


@pytest.fixture
def saved(monkeypatch: pytest.MonkeyPatch) -> dict[str, Figure]:
    """Each figure as it is saved, by file name (the real savefig still writes it)."""
    figures: dict[str, Figure] = {}
    real = Figure.savefig

    def spy(self: Figure, fname: Any, *args: Any, **kw: Any) -> Any:
        figures[Path(str(fname)).name] = self
        return real(self, fname, *args, **kw)

    monkeypatch.setattr(Figure, "savefig", spy)
    return figures


def _colour_bars(fig: Figure) -> list[Any]:
    return [a for a in fig.axes if a.get_label() == "<colorbar>"]


def test_static_figures_have_axis_labels_and_colour_bars(tmp_path: Path, saved: dict[str, Figure]) -> None:
    sc = load_scenario("paper-static")
    runs = {key: plan(sc.with_planner(**over)) for key, over in reproduce.RUNS.items()}
    cal = {
        "nodes": [20, 40],
        "temperatures": [0.2],
        "initial_energy": {"0.2": [10.0, 15.0]},
        "length2": 200.0,
    }
    reproduce.draw_static_figures(tmp_path, sc, {"default": runs, "literal": runs}, cal, 0.2)
    assert {"fig2_field.png", "fig3_fixed_0.05.png", "fig_energy.png", "fig_calibration.png"} <= set(saved)
    for name, fig in saved.items():
        bars = _colour_bars(fig)
        for ax in fig.axes:
            if ax in bars:
                continue
            assert ax.get_xlabel() and ax.get_ylabel(), f"{name}: {ax.get_title()!r} has both axis labels"
        if name.startswith(("fig2", "fig3", "fig4", "fig5")):
            assert bars, f"{name} has a colour bar"
            assert all("g" in b.get_ylabel() for b in bars), f"{name}: the bar says it is g"


def test_fig6_draws_the_obstacle_where_it_was(tmp_path: Path, saved: dict[str, Figure]) -> None:
    sc = load_scenario("paper-dynamic")
    r = simulate(sc)
    crossing = reproduce._crossing_step(sc, r)
    reproduce.draw_dynamic_figures(tmp_path, sc, r, crossing)
    fig = saved["fig6_dynamic.png"]
    for ax in fig.axes:
        assert ax.get_xlabel() == "x" and ax.get_ylabel() == "y"
    picks = sorted({max(1, crossing - 3), crossing, min(len(r.steps), crossing + 3)})
    for ax, k in zip(fig.axes, picks, strict=False):
        now = obstacle_at(sc.obstacles[0], float(k)).center
        np.testing.assert_allclose(now, r.steps[k - 1].obstacle_centers[0], atol=1e-12)
        filled = list(ax.patches)
        assert filled and all(p.get_alpha() is not None and p.get_alpha() < 1 for p in filled), "the disc is faded"
        # One faded outline per earlier step, centred where the obstacle was then.
        centres = [np.mean(line.get_xydata()[:-1], axis=0) for line in ax.lines if line.get_color() == "0.45"]
        assert len(centres) == k
        for j, c in enumerate(centres):
            np.testing.assert_allclose(c, obstacle_at(sc.obstacles[0], float(j)).center, atol=1e-9)
        assert all(np.linalg.norm(np.subtract(c, now)) > 0 for c in centres)
    assert [a.get_xlabel() for a in saved["fig_table1.png"].axes] == ["step", "step"]


def test_map_figures_span_the_scenarios_bounds(tmp_path: Path, saved: dict[str, Figure]) -> None:
    """The axis limits of every map panel are the scenario's bounds, on a map that is not the paper's."""
    from fds_core.scenario import revalidate

    data = load_scenario("paper-static").model_dump()
    data["bounds"] = {"xmin": -1.0, "xmax": 12.0, "ymin": -0.5, "ymax": 11.0}
    sc = revalidate(data)
    runs = {key: plan(sc.with_planner(**over)) for key, over in reproduce.RUNS.items()}
    cal = {"nodes": [20, 40], "temperatures": [0.2], "initial_energy": {"0.2": [10.0, 15.0]}, "length2": 200.0}
    reproduce.draw_static_figures(tmp_path, sc, {"default": runs, "literal": runs}, cal, 0.2)
    (panel,) = [ax for ax in saved["fig2_field.png"].axes if ax.get_title() == "(a) the obstacle"]
    assert panel.get_xlim() == (-1.0, 12.0) and panel.get_ylim() == (-0.5, 11.0)

    dyn = load_scenario("paper-dynamic").model_dump()
    dyn["bounds"] = {"xmin": 0.0, "xmax": 2.5, "ymin": -0.5, "ymax": 2.0}
    sd = revalidate(dyn)
    r = simulate(sd)
    reproduce.draw_dynamic_figures(tmp_path, sd, r, reproduce._crossing_step(sd, r))
    for ax in saved["fig6_dynamic.png"].axes:
        assert ax.get_xlim() == (0.0, 2.5) and ax.get_ylim() == (-0.5, 2.0), ax.get_title()
    (iterations, _) = saved["fig_table1.png"].axes
    paper = [ln for ln in iterations.lines if ln.get_label() == "paper"]
    assert len(paper[0].get_xdata()) == len(reproduce.PAPER_TABLE1["iterations"])
