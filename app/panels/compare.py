"""The Compare folder: another planner's path overlaid on FDS's, planned on every change too."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import viser

from fds_core import peers, planners

from ..replanner import Snapshot
from ._common import is_user
from .run import readout_table


class ComparePanel:
    def __init__(self, gui: viser.GuiApi, choices: Sequence[str], set_compare: Callable[[str], None]) -> None:
        with gui.add_folder("Compare", expand_by_default=False):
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
        self.readout_md.content = f"{name}: planning…" if name else ""

    def show(self, snap: Snapshot, name: str) -> None:
        ompl = {p.label for p in planners.REGISTRY.values() if p.ompl}
        self.readout_md.content = readout_table(snap, name, paused=False, iterative=name not in ompl)
