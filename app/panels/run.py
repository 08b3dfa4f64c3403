"""The Run folder: pause / step / re-plan, the readouts of the plan shown, and the energy chart across
the session's runs."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import viser

from fds_core.search import STEP_PER_SEGMENT, IterationRecord, level_counts

from ..replanner import Snapshot
from ._common import escape

#: The energy chart's height: with the readouts above it, in view at 1280 x 800.
CHART_PX = 118
#: Points the energy chart keeps across the session's runs (the oldest drop off).
CHART_POINTS = 2000
PLAYING = ("Pause", "Step", "From straight line")
PAUSED = ("Play", "Step", "From straight line")


class RunPanel:
    def __init__(self, gui: viser.GuiApi, on_run: Callable[[str], None]) -> None:
        with gui.add_folder("Run"):
            self.run_group: viser.GuiButtonGroupHandle = gui.add_button_group(
                "Run",
                PLAYING,
                hint=(
                    "Pause / play the planner; Step: one iteration while paused; From straight line: re-plan"
                    " from the straight start–goal line, keeping every setting and obstacle"
                ),
            )
            self.readout_md: viser.GuiMarkdownHandle = gui.add_markdown("planning…")
            self.chart: viser.GuiUplotHandle = gui.add_uplot(
                data=(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
                series=(
                    {"label": "iteration"},
                    {"label": "total", "stroke": "#e8590c", "width": 2},
                    {"label": "path", "stroke": "#1c7ed6"},
                    {"label": "collision", "stroke": "#2f9e44"},
                ),
                scales={"x": {"time": False}},
                axes=(
                    {"label": "iteration (all runs, newest right)", "size": 34, "labelSize": 14},
                    {"label": "energy", "size": 46, "labelSize": 14, "space": 16},
                ),
                legend={"live": False},
                padding=(12, 16, 0, 0),
                height=CHART_PX,
            )
        self.run_group.on_click(lambda e: on_run(e.target.value))
        self._chart_done: list[np.ndarray] = []  # (k, 4) rows per finished run: x, total, path, collision
        self._chart_run = -1
        self._chart_next_x = 0.0

    def show_paused(self, paused: bool) -> None:
        self.run_group.options = PAUSED if paused else PLAYING

    def show(self, snap: Snapshot, paused: bool, previous: Snapshot | None) -> None:
        """Readouts and chart for ``snap``; ``previous``: the snapshot before it (it closes its run)."""
        self.readout_md.content = readout_table(snap, "FDS", paused=paused, cap=step_cap(snap))
        self.chart.data = self.chart_series(snap, previous)

    def chart_series(self, snap: Snapshot, last: Snapshot | None) -> tuple[np.ndarray, ...]:
        """The energy chart: every run this session has shown, one after another (x counts iterations
        across runs), the newest last, so a warm-started re-plan's few points do not hide the first
        plan's curve.  At most :data:`CHART_POINTS` points; the oldest drop off."""
        if snap.run != self._chart_run:
            if last is not None and last.run == self._chart_run and last.history:
                done = _history_rows(last.history, self._chart_next_x)
                self._chart_done.append(done)
                self._chart_next_x = float(done[-1, 0]) + 1.0
                total = sum(len(d) for d in self._chart_done)
                while total > CHART_POINTS and len(self._chart_done) > 1:
                    total -= len(self._chart_done.pop(0))
            self._chart_run = snap.run
        rows = np.concatenate([*self._chart_done, _history_rows(snap.history, self._chart_next_x)])[-CHART_POINTS:]
        return tuple(np.ascontiguousarray(rows[:, k]) for k in range(4))


def _history_rows(history: Sequence[IterationRecord], x0: float) -> np.ndarray:
    """(k, 4) rows of x, total, path and collision energy for one run's history, x from ``x0``."""
    if not history:
        return np.zeros((0, 4))
    x = x0 + np.arange(len(history), dtype=np.float64)
    return np.stack([x, [r.total for r in history], [r.path for r in history], [r.collision for r in history]], 1)


def step_cap(snap: Snapshot) -> float | None:
    """The quarter-segment cap when it set the step of ``snap``'s iteration (``None`` when it did not).

    FDS's multilevel search moves a node at most a quarter of its level's segment (the straight line's length
    over the level's segments), so a finely split path never jumps past its neighbours: a fixed ``λ`` (the
    scenario's ``step``) or a variable step larger than that is cut to it.
    """
    step = snap.record.step
    if step <= 0 or not snap.field.settings.multilevel or len(snap.path) < 2:
        return None
    span = float(np.linalg.norm(snap.path[-1] - snap.path[0]))
    for m in level_counts(len(snap.path)):
        cap = STEP_PER_SEGMENT * span / max(m - 1, 1)
        if math.isclose(step, cap, rel_tol=1e-9):
            wanted = snap.field.step if snap.scenario.planner.step_mode == "fixed" else math.inf
            return cap if wanted > cap else None
    return None


def readout_table(snap: Snapshot, planner: str, paused: bool, iterative: bool = True, cap: float | None = None) -> str:
    """The readouts as a two-pair table (``planner`` heads it).  A planner that is not ``iterative`` (OMPL's:
    one answer, no iterations of ours, no step) shows no iteration or step size rows; ``cap``: the step was
    the quarter-segment cap (:func:`step_cap`), said under the table."""
    rec = snap.record
    state = snap.stop_reason or "planning"
    if paused and not snap.done:
        state = "paused"
    safe = "yes" if snap.collision_free else "**no**"
    rows = [
        ("status", state.replace("_", " ")),
        *([("iteration", str(snap.iteration))] if iterative else []),
        ("energy", f"{rec.total:.4f}"),
        ("path energy", f"{rec.path:.4f}"),
        ("collision energy", f"{rec.collision:.4f}"),
        *([("step size", f"{rec.step:.4g}" + ("*" if cap is not None else ""))] if iterative else []),
        ("path length", f"{snap.path_length:.4f}"),
        ("clearance", f"{snap.min_clearance:.4f}"),
        ("collision-free", safe),
        ("planning ms", f"{snap.elapsed_ms:.1f}"),
    ]
    cells = list(rows)
    if len(cells) % 2:
        cells.append(("", ""))
    half = len(cells) // 2  # two pairs of columns: the readouts fit beside the chart at 1280 x 800
    lines = [f"| {a} | {b} | {c} | {d} |" for (a, b), (c, d) in zip(cells[:half], cells[half:], strict=True)]
    table = f"| {escape(planner)} | | | |\n|---|---|---|---|\n" + "\n".join(lines)
    if cap is None:
        return table
    asked = f"λ = {snap.field.step:.4g}" if snap.scenario.planner.step_mode == "fixed" else "the variable step"
    return f"{table}\n\n\\* Step size capped at a quarter segment ({cap:.4g}): {asked} is longer."
