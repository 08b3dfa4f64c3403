"""A newcomer's first ten minutes (issue 23), in a real headless Chromium at 1280 x 800: what the page shows
when a number box is given bad text, a disabled box is typed into, a step is capped, ...

The server runs in this process: each test checks what the page shows against the server's state.
Screenshots go to ``test-artifacts/``.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from support import expect, need_chromium, open_tab, serving, session, shot
from test_browser import number_input, set_number
from test_browser_view import choose, show

from app import edits

W, H = 1280, 800

need_chromium()

from playwright.sync_api import Page  # noqa: E402


@pytest.fixture(scope="module")
def served() -> Iterator[Any]:
    with serving("paper-static") as app:
        yield app


@pytest.fixture(scope="module")
def tab(browser: Any, served: Any) -> Iterator[Page]:
    with open_tab(browser, served, viewport={"width": W, "height": H}, accept_downloads=True) as pg:
        yield pg


def error_line(page: Page) -> str:
    """The Scenario folder's error line as the page shows it ("" when there is none)."""
    lines = [ln for ln in page.inner_text("body").splitlines() if ln.startswith("Error:")]
    return lines[0] if lines else ""


# -- 4: every number box honest -------------------------------------------------------------------
def test_an_out_of_range_number_is_refused_named_and_the_box_shows_the_value_in_force(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    before = s.scenario
    set_number(tab, "T", "1e9")  # the box drops the "e": 19 reaches the server
    expect(lambda: "T (planner.T) = 19 is outside the allowed 0.01 … 2" in error_line(tab), what="the message")
    expect(lambda: number_input(tab, "T").input_value() == "0.2", what="the box back at the value in force")
    assert s.scenario == before
    shot(tab, "box-refused.png")
    set_number(tab, "T", 0.5)
    expect(lambda: s.scenario.planner.T == 0.5, what="a good value")
    expect(lambda: error_line(tab) == "", what="the message to go")


def test_a_disabled_box_takes_no_input(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    assert s.scenario.planner.step_mode == "variable"
    set_number(tab, "λ", 0.3)
    expect(lambda: "λ (planner.step) is not used now" in error_line(tab), what="the message")
    expect(lambda: number_input(tab, "λ").input_value() == "0.05", what="the box back at the value in force")
    assert s.scenario.planner.step is None


def test_a_capped_step_says_so_in_the_readouts(tab: Page, served: Any) -> None:
    s = session(served)
    show(s, tab, "paper-static")
    choose(tab, "Step mode", "fixed")
    expect(lambda: s.scenario.planner.step_mode == "fixed", what="fixed step mode")
    set_number(tab, "λ", 0.2)
    expect(lambda: s.latest.done and s.latest.scenario.planner.step == 0.2, what="the plan at λ = 0.2")
    expect(lambda: "step size\t0.09065*" in tab.inner_text("body"), what="the step size readout")
    body = tab.inner_text("body")
    assert "* Step size capped at a quarter segment (0.09065): λ = 0.2 is longer." in body
    shot(tab, "step-capped.png")
    s.edit(lambda sc: edits.set_planner(sc, step=0.05))
    expect(lambda: s.latest.done and s.latest.scenario.planner.step == 0.05, what="the plan at λ = 0.05")
    expect(lambda: "capped" not in tab.inner_text("body"), what="no cap")
