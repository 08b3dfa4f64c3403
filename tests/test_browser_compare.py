"""Compare with OMPL's planners in a real headless Chromium (Debian's), driven by Playwright.

The server runs in this process: the test checks the session's plans as well as what the page shows.
Screenshots go to ``test-artifacts/``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from support import VIEWPORT, expect, need_chromium, open_tab, shot

from app.colours import COMPARE_RGB as COMPARE_COLORS
from app.server import App
from fds_core import peers, planners
from fds_core.geometry import compile_shapes, segment_clearance
from fds_core.search import plan

if not peers.available() and os.environ.get("CI") != "true":
    pytest.skip("the peers extra (ompl) is not installed: pip install '.[peers]'", allow_module_level=True)

# The browser, its flags and the small helpers, shared with the other browser tests (skips as they do).
need_chromium()

from playwright.sync_api import Page  # noqa: E402


@pytest.fixture(scope="module")
def page(browser: Any, served: App) -> Iterator[Page]:
    with open_tab(browser, served, viewport=VIEWPORT) as pg:
        yield pg


def near_colour(img: np.ndarray, rgb: tuple[int, int, int], tol: int = 40) -> int:
    """How many pixels of the 3-D view (left of the panel) are within ``tol`` of ``rgb`` in every channel."""
    view = img[:, :590]
    return int((np.abs(view - np.array(rgb)[None, None]) <= tol).all(axis=-1).sum())


def choose_overlay(page: Page, label: str) -> None:
    page.get_by_label("Overlay").click()
    page.get_by_role("option", name=label, exact=True).click()


def test_compare_with_an_ompl_planner_in_the_browser(page: Page, served: App) -> None:
    s = next(iter(served.sessions.values()))
    expect(lambda: s.latest is not None and s.latest.done, what="FDS's first plan")
    label = planners.REGISTRY["rrtconnect"].label
    colour = COMPARE_COLORS[label]
    if not page.get_by_text("Overlay", exact=True).first.is_visible():  # open the folder (collapsed)
        page.get_by_text("Compare", exact=True).first.click()
        page.get_by_text("Overlay", exact=True).first.wait_for(state="visible", timeout=10_000)
    before = shot(page, "compare-before.png")
    choose_overlay(page, label)
    expect(lambda: s.compare_name == label, what="the choice reaching the server")
    expect(lambda: s.compare_latest is not None and s.compare_latest.done, what="OMPL's plan")
    snap = s.compare_latest
    shapes = compile_shapes(s.scenario.obstacles)
    assert snap.collision_free == bool(segment_clearance(shapes, snap.path[:-1], snap.path[1:]).min() > 0)
    np.testing.assert_array_equal(snap.path, peers.ompl_plan(s.scenario, "rrtconnect").path)  # seed 1
    expect(lambda: f"{snap.path_length:.4f}" in page.inner_text("body"), what="OMPL's readouts on the page")
    body = page.inner_text("body")
    assert label in body and "exact solution" in body
    # Its path is drawn in its own colour (the scene had none of it before).
    expect(lambda: near_colour(shot(page, "compare-ompl.png"), colour) > 50, what="the overlay in its colour")
    assert near_colour(before, colour) < 50
    # An edit re-plans both, in the background; FDS's own plan is what it would be without the overlay.
    box = page.locator(
        'xpath=//label[normalize-space(text())="x"]/ancestor::div[contains(@class, "mantine-Flex-root")][1]'
        '//input[contains(@class, "NumberInput-input")]'
    ).first
    if not box.is_visible():  # the Obstacles folder starts collapsed
        page.get_by_text("Obstacles", exact=True).first.click()
        box.wait_for(state="visible", timeout=10_000)
    box.fill("6.5")  # focuses the box itself (a folder still sliding open cannot take a click)
    box.press("Enter")
    expect(lambda: s.scenario.obstacles[0].center[0] == pytest.approx(6.5), what="x reaching the server")
    expect(lambda: s.compare_latest.scenario == s.scenario and s.compare_latest.done, what="OMPL's re-plan")
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="FDS's re-plan")
    np.testing.assert_allclose(s.latest.path, plan(s.scenario, path=s.latest.initial_path).path, atol=1e-12)
    new = s.compare_latest
    assert new.collision_free
    expect(lambda: f"{new.path_length:.4f}" in page.inner_text("body"), what="the new readouts")
    shot(page, "compare-ompl-edited.png")
    choose_overlay(page, "off")
    expect(lambda: s.compare is None, what="the overlay to go")
