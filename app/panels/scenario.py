"""The Scenario folder: the preset menu (the scenario presets and the shipped maps; a loaded file shows in it
by name), undo / redo / reset, the upload of a scenario or a map, the *Map and robot* sub-folder, and the error
line every bad edit writes to."""

from __future__ import annotations

from collections.abc import Callable

import viser

from fds_core.maps import map_presets
from fds_core.scenario import Scenario, preset_names

from ..mapload import MAP_UPLOAD_SUFFIXES
from ._common import EditFn, escape, is_user, set_value
from .boxes import Boxes
from .maps import MapControls

HISTORY = ("Undo", "Redo", "Reset")
#: What the upload button offers in the browser's file chooser.
ACCEPT = ",".join((".json", *MAP_UPLOAD_SUFFIXES))


def all_presets() -> list[str]:
    """The Preset menu: the scenario presets, then the shipped maps (``office``, ``warehouse``)."""
    return preset_names() + sorted(map_presets())


class ScenarioPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        sc: Scenario,
        load_preset: Callable[[str], None],
        history: Callable[[str], None],
        load_file: Callable[[viser.UploadedFile], None],
        edit: EditFn,
        boxes: Boxes,
    ) -> None:
        names = all_presets()
        with gui.add_folder("Scenario"):
            self.preset_dropdown: viser.GuiDropdownHandle[str] = gui.add_dropdown(
                "Preset",
                names,
                initial_value=sc.name if sc.name in names else names[0],
                hint="A built-in scenario; a loaded file shows here by its name.",
            )
            self.name_md: viser.GuiMarkdownHandle = gui.add_markdown("")
            self.history: viser.GuiButtonGroupHandle = gui.add_button_group(
                "Edits", HISTORY, hint="Undo / redo scenario edits"
            )
            self.upload: viser.GuiUploadButtonHandle = gui.add_upload_button(
                "Load scenario or map",
                mime_type=ACCEPT,
                hint="A scenario JSON (see fds schema), or a map: a ROS map.yaml and its image (a .zip of both, or"
                " the YAML then the image), a MovingAI .map, or a PNG/PGM image (at Map and robot's resolution)",
            )
            self.error_md: viser.GuiMarkdownHandle = gui.add_markdown("")
            self.maps = MapControls(gui, sc, edit, boxes)

        def on_preset(event: viser.GuiEvent[viser.GuiDropdownHandle[str]]) -> None:
            if is_user(event) and event.target.value in all_presets():
                load_preset(event.target.value)

        self.preset_dropdown.on_update(on_preset)
        self.history.on_click(lambda e: history(e.target.value))
        self.upload.on_upload(lambda e: load_file(e.target.value))

    def show_name(self, sc: Scenario, source: str, initial: Scenario) -> None:
        """The Preset box and the line under it name the scenario shown, wherever it came from
        (``source``: "preset", or "file NAME"); the *Map and robot* folder shows its map and radius."""
        self.maps.show(sc)
        names = all_presets()
        if source == "preset" and sc.name in names:
            options: tuple[str, ...] = tuple(names)
            value = sc.name
            where = "preset" if sc == initial else "preset, edited"
        else:
            file = source.removeprefix("file").strip()
            value = f"{sc.name} (file)"
            options = (*names, value)
            where = f"from file {file}" if file else "from a file"
            if sc != initial:
                where += ", edited"
        if tuple(self.preset_dropdown.options) != options:
            self.preset_dropdown.options = options
        if self.preset_dropdown.value != value:
            set_value(self.preset_dropdown, value)  # fires on_preset with no client: ignored
        self.name_md.content = f"**{escape(sc.name)}** ({escape(where)})"

    def show_error(self, message: str) -> None:
        self.error_md.content = f"**Error:** {escape(message)}" if message else ""

    def show_note(self, message: str) -> None:
        """A line where the error shows, that is not one (a map.yaml waiting for its image)."""
        self.error_md.content = escape(message)
