"""The Compare folder: another planner's path overlaid on FDS's, planned on every change too, and a table of
the two side by side, every energy evaluated on the same field.

Every planner here is held to the session's CPU time budget per plan, as FDS is (``planner.time_budget``, at
most the visualiser's 60 s: :func:`app.replanner.session_settings`): gradient descent and the literal loop by
:func:`fds_core.budget.held_to`, OMPL's by :func:`fds_core.peers.ompl_plan`'s ``time_budget``.  A run stopped
there says so in its column (:func:`status`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import viser

from fds_core import peers, planners
from fds_core.budget import TIME_BUDGET
from fds_core.energy import EnergyField

from ..replanner import Snapshot
from ._common import escape, is_user


class ComparePanel:
    def __init__(
        self, gui: viser.GuiApi, choices: Sequence[str], set_compare: Callable[[str], None], held: bool = False
    ) -> None:
        #: Hidden while ``held``, until the session shows it (a new tab's, after its first plan: app.firstpaint).
        self.outer = gui.add_folder("Compare", expand_by_default=False, visible=not held)
        with self.outer:
            self.dropdown: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Overlay", ("off", *choices), initial_value="off", hint="Overlay another planner's path"
            )
            self.readout_md: viser.GuiMarkdownHandle = gui.add_markdown("")
            if not peers.available():
                gui.add_markdown(f"*{peers.INSTALL_HINT}*")

        def on_choice(event: viser.GuiEvent[viser.GuiDropdownHandle[str]]) -> None:
            if is_user(event):
                set_compare(event.target.value)

        self.dropdown.on_update(on_choice)

    def show_planning(self, name: str | None) -> None:
        """``name`` is planning (``None``: no overlay)."""
        self.readout_md.content = f"{escape(name)}: planning…" if name else ""

    def show(self, snap: Snapshot, name: str, fds: Snapshot | None) -> None:
        """``name``'s plan ``snap`` beside FDS's plan ``fds`` (the one on screen)."""
        self.readout_md.content = compare_table(snap, name, fds)


def energy_on(field: EnergyField, path: np.ndarray, nodes: int) -> float:
    """``path``'s total energy on ``field`` as ``nodes`` nodes evenly spaced along it (FDS's own count), so
    a planner's few long segments (OMPL's) and FDS's many short ones are weighed alike."""
    path = np.asarray(path, dtype=np.float64)
    if len(path) != nodes and len(path) > 1:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        t = np.linspace(0.0, s[-1], nodes)
        path = np.stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])], axis=1)
    return float(field.total(path))


def status(snap: Snapshot) -> str:
    """A run's status in words: why it stopped (or that it is still planning), with the budget it reached."""
    reason = snap.stop_reason or "planning"
    if reason == TIME_BUDGET:
        spent = snap.field.settings.time_budget
        return (
            f"stopped at its CPU time budget ({spent:g} s)" if spent is not None else "stopped at its CPU time budget"
        )
    return reason.replace("_", " ")


def compare_table(other: Snapshot, name: str, fds: Snapshot | None) -> str:
    """FDS and ``name`` side by side: one column each, one row per figure, the energies on one field."""
    ompl = {p.label for p in planners.REGISTRY.values() if p.ompl}
    field = other.field  # the field FDS plans on for this scenario (the session's, same settings)
    nodes = other.scenario.planner.nodes
    s = field.settings

    def column(snap: Snapshot | None, iterative: bool) -> list[str]:
        if snap is None:
            return ["planning…"] + [""] * 6
        return [
            status(snap),
            f"{energy_on(field, snap.path, nodes):.4f}",
            f"{snap.path_length:.4f}",
            f"{snap.min_clearance:.4f}",
            "yes" if snap.collision_free else "**no**",
            str(snap.iteration) if iterative else "—",
            f"{snap.elapsed_ms:.0f}",
        ]

    names = ("status", "energy †", "path length", "clearance", "collision-free", "iterations", "planning ms")
    ours, theirs = column(fds, True), column(other, name not in ompl)
    rows = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in zip(names, ours, theirs, strict=True))
    note = (
        f"† each path as {nodes} nodes on FDS's field (T = {field.T:.4g}, collision weight"
        f" {s.collision_weight:g}), whatever the planner minimised"
    )
    return f"| | FDS | {escape(name)} |\n|---|---:|---:|\n{rows}\n\n{note}"
