"""Every number box honest (issue 23, item 4) and GUI values a browser never sends (issue 22, F8): on a real
viser server, each value sent over the websocket as the browser's box sends it."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from support import free_port, wait_for
from wire import WireClient

from app.server import App
from fds_core.scenario import load_scenario


@pytest.fixture
def tab() -> Iterator[tuple[Any, WireClient]]:
    app = App(load_scenario("paper-static"), "127.0.0.1", free_port())
    c = WireClient(app.port)
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        assert wait_for(lambda: s.latest is not None and s.latest.done)
        yield s, c
    finally:
        c.close()
        app.stop()


def send(c: WireClient, handle: Any, value: Any, prop: str = "value") -> None:
    """``value`` typed into ``handle``'s box: sent, and kept in the tab's record as what the box shows."""
    message = {"type": "GuiUpdateMessage", "uuid": handle._impl.uuid, "updates": {prop: value}}
    c.send(message)
    with c.cond:
        c.messages.append(message)


def shown(c: WireClient, handle: Any) -> Any:
    """What ``handle``'s box shows: the last value typed into it or sent to it by the server."""
    value = None
    for m in c.all():
        if m.get("uuid") == handle._impl.uuid:
            if m.get("type") == "GuiUpdateMessage" and "value" in m["updates"]:
                value = m["updates"]["value"]
            elif m.get("type", "").startswith("Gui") and "value" in m:
                value = m["value"]
    return value


def test_an_out_of_range_value_is_refused_named_and_the_box_goes_back(tab) -> None:
    s, c = tab
    t = s.planner_panel.controls["T"]
    before = s.scenario
    send(c, t, 19.0)  # "1e9" typed: the box drops the "e"
    assert wait_for(
        lambda: "T (planner.T) = 19 is outside the allowed 0.01 … 2: not applied, kept at 0.2" in s.error
    ), s.error
    assert s.scenario == before
    assert wait_for(lambda: shown(c, t) == pytest.approx(0.2)), "the box shows the value in force again"
    # A value in range then applies, and the message goes.
    send(c, t, 0.5)
    assert wait_for(lambda: s.scenario.planner.T == 0.5 and s.error == "")


def test_a_value_clamped_by_the_browser_says_so(tab) -> None:
    s, c = tab
    nodes = s.planner_panel.controls["nodes"]
    send(c, nodes, 100000)
    assert wait_for(lambda: "Nodes (planner.nodes) = 100000 is outside the allowed 2 … 400" in s.error), s.error
    send(c, nodes, 400)  # the box, left, clamps to its maximum and sends it
    assert wait_for(lambda: s.scenario.planner.nodes == 400)
    assert wait_for(lambda: s.error == "Nodes (planner.nodes) = 100000 clamped to 400 (allowed 2 … 400)"), s.error
    assert shown(c, nodes) == 400


def test_a_disabled_box_takes_no_input(tab) -> None:
    s, c = tab
    lam = s.planner_panel.controls["step"]
    assert lam.disabled and s.scenario.planner.step_mode == "variable"
    before = s.scenario
    send(c, lam, 0.3)
    assert wait_for(
        lambda: s.error.startswith("λ (planner.step) is not used now (λ is the fixed step: Step mode is variable)")
    )
    assert wait_for(lambda: shown(c, lam) == pytest.approx(0.05)), "the box shows the value in force"
    assert s.scenario == before


def test_an_obstacle_box_is_honest_too(tab) -> None:
    s, c = tab
    radius = s.obstacles_panel.controls[0]["radius"]
    before = s.scenario
    send(c, radius, 1e6)
    assert wait_for(lambda: "radius (obstacles[0].radius) = 1e+06 is outside the allowed" in s.error), s.error
    assert s.scenario == before
    assert wait_for(lambda: shown(c, radius) == pytest.approx(before.obstacles[0].radius))


@pytest.mark.parametrize(
    "value, prop, why",
    [
        ("abc", "value", "'abc' is not a number"),
        (True, "value", "True is not a number"),
        (None, "value", "None is not a number"),
        (0.5, "colour", "no property 'colour'"),
    ],
)
def test_a_value_no_browser_sends_is_one_line_and_no_traceback(
    tab, value: Any, prop: str, why: str, capfd: pytest.CaptureFixture[str]
) -> None:
    s, c = tab
    t = s.planner_panel.controls["T"]
    before = s.scenario
    send(c, t, value, prop)
    assert wait_for(lambda: s.error == f"ignored a value for T: {why}"), s.error
    assert s.scenario == before and s.replanner.alive
    # The session goes on: a good value after it is applied.
    send(c, t, 0.4)
    assert wait_for(lambda: s.scenario.planner.T == 0.4)
    err = capfd.readouterr().err
    assert "Traceback" not in err
    assert err.count("ignored a GUI update for T") == 1, err
