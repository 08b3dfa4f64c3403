"""A new GUI panel as docs/extending.md adds one: its class taken from the doc as written, listed in
``app.panels.EXTRA``, on a real viser server with a websocket client seeing what a tab receives."""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from conftest import TESTS
from support import free_port, wait_for
from wire import WireClient

from app import panels
from app.server import App
from fds_core.scenario import load_scenario

DOC = TESTS.parent / "docs" / "extending.md"


def doc_panel() -> type:
    """The ``RoutePanel`` of the doc's section "A new GUI panel", defined from its code block."""
    section = DOC.read_text(encoding="utf-8").split("## A new GUI panel", 1)[1].split("\n## ", 1)[0]
    block = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    code = "\n".join(line.removeprefix("   ") for line in block.splitlines())
    namespace: dict[str, Any] = {}
    exec(compile(code, str(DOC), "exec"), namespace)
    return namespace["RoutePanel"]


@pytest.fixture
def served() -> Iterator[App]:
    route = doc_panel()
    panels.EXTRA.append(route)
    app = App(load_scenario("paper-static"), "127.0.0.1", free_port())
    try:
        yield app
    finally:
        app.stop()
        panels.EXTRA.remove(route)


def markdown(c: WireClient, uuid: str) -> str:
    """The last text the tab was sent for the markdown ``uuid``."""
    text = ""
    for m in c.all():
        if m.get("uuid") != uuid:
            continue
        if m.get("type") == "GuiMarkdownMessage":
            text = m["props"]["_markdown"]
        elif m.get("type") == "GuiUpdateMessage" and "_markdown" in m["updates"]:
            text = m["updates"]["_markdown"]
    return text


def test_the_documented_panel_shows_the_plan_and_edits_the_scenario(served: App) -> None:
    c = WireClient(served.port)
    try:
        folder = c.wait_for(lambda m: m.get("type") == "GuiFolderMessage" and m["props"]["label"] == "Route")
        help_ = c.wait_for(lambda m: m.get("type") == "GuiFolderMessage" and m["props"]["label"] == "Help")
        compare = c.wait_for(lambda m: m.get("type") == "GuiFolderMessage" and m["props"]["label"] == "Compare")
        assert compare["props"]["order"] < folder["props"]["order"] < help_["props"]["order"], "after Compare"
        spacing = c.wait_for(lambda m: m.get("type") == "GuiMarkdownMessage" and m["container_uuid"] == folder["uuid"])
        button = c.wait_for(lambda m: m.get("type") == "GuiButtonMessage" and m["container_uuid"] == folder["uuid"])
        assert button["props"]["label"] == "Swap start (0, 0) and goal"
        assert wait_for(lambda: len(served.sessions) == 1)
        s = next(iter(served.sessions.values()))
        assert wait_for(lambda: s.latest is not None and s.latest.done)
        seg = np.linalg.norm(np.diff(s.latest.path, axis=0), axis=1)
        want = f"40 nodes, segments {seg.min():.3f} to {seg.max():.3f} long"
        assert wait_for(lambda: markdown(c, spacing["uuid"]) == want), markdown(c, spacing["uuid"])
        # The button, pressed over the wire as the browser does: the scenario is swapped, and re-planned.
        c.send({"type": "GuiUpdateMessage", "uuid": button["uuid"], "updates": {"value": True}})
        assert wait_for(lambda: s.scenario.start == (10.0, 10.0) and s.scenario.goal == (0.0, 0.0))
        assert wait_for(lambda: s.latest.done and s.latest.scenario == s.scenario)
        assert s.latest.path[0].tolist() == [10.0, 10.0]
        c.wait_for(lambda m: m.get("uuid") == button["uuid"] and "Swap start (10, 10)" in str(m.get("updates")))
        assert s.undo() and s.scenario == load_scenario("paper-static"), "undoable as any edit"
    finally:
        c.close()
