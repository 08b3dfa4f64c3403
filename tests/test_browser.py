"""The visualiser in a real headless Chromium (Debian's), driven by Playwright.

The server runs in this process, so each test checks the server's state
(the session's scenario and its latest plan) as well as what the page shows.
Screenshots go to ``test-artifacts/``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support import VIEWPORT, expect, need_chromium, open_tab, session, settle, shot

from app.camera import project
from app.server import App
from fds_core.scenario import load_scenario
from fds_core.search import plan

need_chromium()

from playwright.sync_api import Page  # noqa: E402


@pytest.fixture(scope="module")
def tab(browser: Any, served: App) -> Iterator[Page]:
    """One browser tab for the module (loading the page costs seconds in software WebGL)."""
    with open_tab(browser, served, viewport=VIEWPORT) as pg:
        yield pg


@pytest.fixture
def page(tab: Page, served: App) -> Page:
    """The tab, back on paper-static with its first plan converged and drawn."""
    s = session(served)
    paper = load_scenario("paper-static")
    if s.scenario != paper:
        s.replace(paper, reframe=True)
    expect(lambda: s.latest is not None and s.latest.done and s.latest.scenario == paper, what="the plan")
    expect(lambda: readout(tab, "iteration") == str(s.latest.iteration), what="the readouts")
    settle(tab)
    return tab


def readout(page: Page, name: str) -> str:
    """The value shown in the readouts table for ``name``."""
    text = page.inner_text("body")  # table rows: cells separated by tabs, two name / value pairs a row
    m = re.search(rf"(?:^|\t){re.escape(name)}\t+(\S+)[ \t]*(?:\t|$)", text, flags=re.MULTILINE)
    assert m, f"no readout {name!r} on the page"
    return m.group(1)


def number_input(page: Page, label: str, nth: int = 0) -> Any:
    """The number box beside the slider labelled ``label``."""
    xpath = (
        f'//label[normalize-space(text())="{label}"]'
        '/ancestor::div[contains(@class, "mantine-Flex-root")][1]'
        '//input[contains(@class, "NumberInput-input")]'
    )
    return page.locator(f"xpath={xpath}").nth(nth)


def set_number(page: Page, label: str, value: float, nth: int = 0) -> None:
    box = number_input(page, label, nth)
    box.fill(str(value))  # focuses the box itself: a folder still sliding open cannot take the click
    box.press("Enter")


def open_folder(page: Page, label: str, inside: str) -> None:
    """Expand the GUI folder ``label`` (collapsed by default) unless ``inside``, a label in it, shows."""
    if not page.get_by_text(inside, exact=True).first.is_visible():
        page.get_by_text(label, exact=True).first.click()
        page.get_by_text(inside, exact=True).first.wait_for(state="visible", timeout=10_000)


def to_screen(camera: Any, p: tuple[float, float, float]) -> tuple[float, float]:
    """World point -> page pixel, with the client's own camera as the browser reported it."""
    px = project(
        camera.position,
        camera.look_at,
        camera.up_direction,
        camera.fov,
        VIEWPORT["width"],
        VIEWPORT["height"],
        np.array([p]),
    )
    return float(px[0, 0]), float(px[0, 1])


def test_the_page_renders_the_energy_surface(page: Page, served: App) -> None:
    img = shot(page, "page.png")
    scene = img[:, :600]  # left of the control panel
    colours = np.unique(scene.reshape(-1, 3) // 8, axis=0)
    assert len(colours) > 100, "the 3-D view is not blank"
    # viridis purple (the low-energy floor) and the bright yellow-green peak are both on screen.
    r, g, b = scene[..., 0], scene[..., 1], scene[..., 2]
    assert ((b > r + 20) & (r > g + 20)).sum() > 5000, "the purple floor of the surface is visible"
    assert ((g > 180) & (r > 150) & (b < 170)).sum() > 500, "the obstacle's energy peak is visible"
    s = session(served)
    assert readout(page, "collision-free") == "yes"
    assert readout(page, "iteration") == str(s.latest.iteration)


def test_moving_the_T_slider_changes_the_readouts_and_the_view(page: Page, served: App) -> None:
    s = session(served)
    before_energy = readout(page, "energy")
    before = shot(page, "T-before.png")
    set_number(page, "T", 0.6)
    expect(lambda: s.scenario.planner.T == pytest.approx(0.6), what="T reaching the server")
    expect(lambda: s.latest.done and s.latest.field.T == pytest.approx(0.6), what="the replan at T = 0.6")
    expect(lambda: readout(page, "energy") == f"{s.latest.record.total:.4f}", what="the readout")
    assert readout(page, "energy") != before_energy
    expected = plan(s.scenario, path=s.latest.initial_path)  # warm-started from the path shown before
    np.testing.assert_allclose(s.latest.path, expected.path, atol=1e-12)
    settle(page)
    after = shot(page, "T-after.png")
    changed = (np.abs(after[:, :600] - before[:, :600]).sum(axis=-1) > 30).mean()
    assert changed > 0.01, f"the view changed ({changed:.3%} of pixels)"


def test_dragging_the_obstacle_gizmo_replans_around_it(page: Page, served: App) -> None:
    s = session(served)
    cam = s.client.camera
    (cx, cy) = s.scenario.obstacles[0].center
    arm = 0.6 * 0.12 * s.scenario.bounds.size  # a point on the gizmo's x arrow
    x0, y0 = to_screen(cam, (cx + arm, cy, 0.0))
    x1, y1 = to_screen(cam, (cx + arm + 2.0, cy, 0.0))
    page.mouse.move(x0, y0)
    page.mouse.down()
    steps = 8  # each move waits for the page; software WebGL makes many steps slow
    for k in range(1, steps + 1):
        page.mouse.move(x0 + (x1 - x0) * k / steps, y0 + (y1 - y0) * k / steps)
    page.mouse.up()
    expect(lambda: s.scenario.obstacles[0].center[0] > cx + 1.0, what="the obstacle to move right")
    moved = s.scenario.obstacles[0].center
    assert moved[1] == pytest.approx(cy, abs=0.05), "the drag was along x only"
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the replan")
    expected = plan(s.scenario, path=s.latest.initial_path)
    np.testing.assert_allclose(s.latest.path, expected.path, atol=1e-12)
    assert s.latest.collision_free
    expect(lambda: readout(page, "path length") == f"{expected.path_length:.4f}", what="the readout")
    # The x slider followed the gizmo.
    assert float(number_input(page, "x").input_value()) == pytest.approx(moved[0], abs=0.02)
    shot(page, "dragged.png")


def test_the_x_slider_moves_the_obstacle_and_its_gizmo(page: Page, served: App) -> None:
    s = session(served)
    open_folder(page, "Obstacles", "Each obstacle")
    set_number(page, "x", 2.5)
    expect(lambda: s.scenario.obstacles[0].center[0] == pytest.approx(2.5), what="x reaching the server")
    expect(lambda: s.latest.done and s.latest.scenario == s.scenario, what="the replan")
    np.testing.assert_allclose(s.latest.path, plan(s.scenario, path=s.latest.initial_path).path, atol=1e-12)
    assert s.obstacles_panel.gizmos["obstacle-0"].position[0] == pytest.approx(2.5)
    expect(lambda: readout(page, "path length") == f"{s.latest.path_length:.4f}", what="the readouts")
    assert readout(page, "collision-free") == ("yes" if s.latest.collision_free else "no")
    assert s.latest.collision_free


def test_a_bad_upload_shows_an_error_and_keeps_the_scenario(page: Page, served: App, tmp_path: Path) -> None:
    s = session(served)
    before = s.scenario
    bad = tmp_path / "bad.json"
    data = load_scenario("paper-static").model_dump(mode="json")
    data["obstacles"][0]["radius"] = -1
    bad.write_text(json.dumps(data))
    page.locator("input[type=file]").set_input_files(str(bad))
    page.wait_for_selector("text=not loaded", timeout=30_000)
    body = page.inner_text("body")
    assert "obstacles[0].radius" in body
    assert str(tmp_path) not in body, "no server or client path is shown"
    assert s.scenario == before
    shot(page, "bad-upload.png")
    # A good file then loads.
    good = tmp_path / "good.json"
    good.write_text(load_scenario("two-obstacles").model_dump_json())
    page.locator("input[type=file]").set_input_files(str(good))
    expect(lambda: s.scenario.name == "two-obstacles", what="the good upload")
    expect(lambda: "not loaded" not in page.inner_text("body"), what="the error to clear")


def test_dynamic_mode_plays_the_robot_and_fills_the_table(page: Page, served: App) -> None:
    s = session(served)
    s.replace(load_scenario("paper-dynamic"), reframe=True)
    expect(lambda: s.latest is not None and s.latest.done and s.latest.scenario.name == "paper-dynamic", what="plan")
    open_folder(page, "Dynamic", "Reset run")
    page.get_by_role("button", name="Play", exact=True).last.click()
    expect(lambda: s.player.simulator is not None and s.player.simulator.time >= 3, what="the robot to move")
    expect(lambda: "initial E" in page.inner_text("body"), what="the table")
    first = s.player.simulator.result.steps[0].robot
    assert first != list(load_scenario("paper-dynamic").start), "the robot left the start"
    body = page.inner_text("body")
    # On the paper's own scene each cell is "paper / ours" (Table 1 beside our run).
    row = r"^1\s+\d+\s*/\s*\d+\s+[\d.]+\s*/\s*[\d.]+\s+[\d.]+\s*/\s*[\d.]+\s*$"
    assert re.search(row, body, flags=re.MULTILINE), "step 1's row, the paper's figures beside ours, is in the table"
    assert "In all: the paper's 19 steps and 720 iterations" in body
    shot(page, "dynamic.png")
    expect(lambda: s.player.simulator.result.reached_goal, timeout=60, what="the goal")
    assert all(st.safe for st in s.player.simulator.result.steps)
