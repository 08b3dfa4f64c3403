"""The Dynamic folder's options on a real viser server: the controller, prediction, crowd presets, Table 1."""

from __future__ import annotations

import pytest
from support import free_port, wait_for

from app.server import App
from app.wsclient import RawClient
from fds_core.crowds import OrcaSimulator
from fds_core.dynamics import Simulator
from fds_core.scenario import load_scenario


@pytest.fixture
def session():
    a = App(load_scenario("paper-dynamic"), "127.0.0.1", free_port(), max_sessions=2)
    c = RawClient(a.port).connect()
    try:
        assert wait_for(lambda: len(a.sessions) == 1)
        yield next(iter(a.sessions.values()))
    finally:
        c.close()
        a.stop()


def test_the_paper_scene_plans_against_now_and_shows_table1_beside_the_papers(session) -> None:
    s = session
    assert s.dynamic_panel.predict.value == "where they are now"  # the paper's scene: the obstacle where it is now
    s.player.step()
    assert wait_for(lambda: "| 1 | 1 / 1 |" in s.dynamic_panel.table_md.content)
    assert "iterations paper / ours" in s.dynamic_panel.table_md.content
    sim = s.player.simulator
    assert wait_for(lambda: sim.time >= 1) and sim.result.steps[0].predicted == []


def test_prediction_and_orca_start_the_run_over_with_them(session) -> None:
    pytest.importorskip("pyrvo", reason="ORCA is the peers extra (pyrvo)")
    s = session
    s._on_dynamic_options("fds", True)
    assert isinstance(s.player.simulator, Simulator) and s.player.simulator.scenario.simulation.predict
    s.player.step()
    assert wait_for(lambda: s.player.simulator.time == 1)
    assert len(s.player.simulator.result.steps[0].predicted) == 1  # the ghost the plan was made against
    # The step is drawn, ghost included, before its readouts show.
    assert wait_for(lambda: "| time step | 1 |" in s.dynamic_panel.status_md.content)
    # The next step walks on along that plan, found clear ahead: no plan, no ghost, and the panel says so.
    s.player.step()
    assert wait_for(lambda: s.player.simulator.time == 2)
    second = s.player.simulator.result.steps[1]
    assert not second.planned and second.predicted == [] and second.iterations == 0
    assert wait_for(lambda: "no plan: walked on" in s.dynamic_panel.status_md.content)
    assert wait_for(lambda: "/ — |" in s.dynamic_panel.table_md.content)  # Table 1: none of ours there
    assert s.player.alive
    s._on_dynamic_options("fds", "nearest")  # the one-position reading: one ghost per obstacle, no track
    assert s.player.simulator.scenario.simulation.predict == "nearest"
    s.player.step()
    assert wait_for(lambda: s.player.simulator.time == 1)
    first = s.player.simulator.result.steps[0]
    assert len(first.predicted) == 1 and not first.ghosts
    s._on_dynamic_options("orca", True)
    orca = s.player.simulator
    assert isinstance(orca, OrcaSimulator) and orca.time == 0
    s.player.step()
    assert wait_for(lambda: orca.time == 1)
    assert s.player.simulator.result.steps[0].iterations == 0


def test_a_crowd_preset_loads_with_its_own_reading(session) -> None:
    s = session
    s.dynamic_panel.crowd.value = "dense plaza"  # type: ignore[misc]
    s.load_preset("crowd-plaza")
    assert wait_for(lambda: s.scenario.name == "crowd-plaza")
    assert s.dynamic_panel.predict.value == "along the plan" and s.player.predict is None
    assert s.player.simulator.scenario.name == "crowd-plaza"
