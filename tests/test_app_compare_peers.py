"""The Compare menu with OMPL's planners, on a real viser server driven by a real websocket client."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest
from support import free_port, wait_for

from app import edits
from app.colours import COMPARE_RGB as COMPARE_COLORS
from app.server import App
from app.session import COMPARE
from app.wsclient import RawClient
from fds_core import peers, planners
from fds_core.geometry import compile_shapes, segment_clearance
from fds_core.scenario import load_scenario
from fds_core.search import plan

if not peers.available() and os.environ.get("CI") != "true":
    pytest.skip("the peers extra (ompl) is not installed: pip install '.[peers]'", allow_module_level=True)

RRTCONNECT = planners.REGISTRY["rrtconnect"].label
RRTSTAR = planners.REGISTRY["rrtstar"].label


@pytest.fixture
def app():
    a = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=2)
    yield a
    a.stop()


def test_the_menu_lists_every_planner_but_fds_in_its_own_colour():
    labels = [p.label for p in planners.available() if p.name != "fds"]
    assert list(COMPARE) == labels
    assert {planners.REGISTRY[n].label for n in peers.OMPL_PLANNERS} <= set(COMPARE)
    colours = [COMPARE_COLORS[k] for k in COMPARE]
    assert len(set(colours)) == len(colours)


def test_an_ompl_overlay_plans_and_follows_every_edit(app) -> None:
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        s.set_compare(RRTCONNECT)
        assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.done)
        snap = s.compare_latest
        # The same path as the adapter's, seed 1: RRT-Connect stops at its first solution, so it is repeatable.
        expected = peers.ompl_plan(s.scenario, "rrtconnect", seed=peers.DEFAULT_SEED)
        np.testing.assert_array_equal(snap.path, expected.path)
        shapes = compile_shapes(s.scenario.obstacles)
        assert snap.collision_free == bool(segment_clearance(shapes, snap.path[:-1], snap.path[1:]).min() > 0)
        assert snap.collision_free and snap.stop_reason == "exact_solution"

        # The readout is written once FDS's own plan is done too (the two side by side): wait for it.
        def readout_row() -> bool:
            md = s.compare_panel.readout_md.content
            row = next((r for r in md.splitlines() if r.startswith("| collision-free")), "")
            return RRTCONNECT in md and row.rstrip().endswith("| yes |")

        assert wait_for(readout_row), s.compare_panel.readout_md.content
        # OMPL answers once: no iteration or step of ours to show (they would read 0).
        assert "| iteration |" not in s.compare_panel.readout_md.content
        assert "| step size |" not in s.compare_panel.readout_md.content
        # Edits in a burst: the newest scenario wins for both planners, FDS's plan unchanged by the overlay.
        s.set_compare(RRTSTAR)
        for x in (4.0, 4.5, 5.5, 6.0):
            s.edit(lambda sc, x=x: edits.move_obstacle(sc, 0, x, 4.0))
        assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.scenario == s.scenario)
        assert s.compare_latest.done and s.compare_latest.collision_free
        assert wait_for(lambda: s.latest is not None and s.latest.done and s.latest.scenario == s.scenario)
        np.testing.assert_allclose(s.latest.path, plan(s.scenario, path=s.latest.initial_path).path, atol=1e-12)
        assert RRTSTAR.replace("*", "\\*") in s.compare_panel.readout_md.content  # markdown-escaped
        s.set_compare("off")
        assert s.compare is None and s.compare_panel.readout_md.content == ""
        assert wait_for(lambda: not any(t.name.endswith("-compare") for t in threading.enumerate()))
    finally:
        c.close()


def test_a_stale_ompl_run_stops_early(app, monkeypatch) -> None:
    """A newer scenario cancels the OMPL run in progress: it publishes nothing for the stale one."""
    # A 5 s budget: the run for the first scenario is surely still going when the edit arrives, however
    # busy the machine (with the default 0.2 s it could finish first); only the cancel can end it sooner.
    orig = peers.ompl_plan
    monkeypatch.setattr(peers, "ompl_plan", lambda *a, **k: orig(*a, **{**k, "budget": 5.0}))
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        seen = []
        original = s._on_compare_snapshot

        def spy(snap):
            seen.append(snap.scenario)
            original(snap)

        s._on_compare_snapshot = spy
        s.set_compare(RRTSTAR)
        s.compare._publish = spy
        first = s.scenario
        s.edit(lambda sc: edits.move_obstacle(sc, 0, 6.0, 4.0))
        assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.scenario == s.scenario)
        assert first not in seen  # the run for the first scenario was superseded before it finished
    finally:
        c.close()
