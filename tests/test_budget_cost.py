"""A scenario's cost is estimated before it is planned (issue 22, F9): the visualiser warns on one whose
iteration takes seconds and refuses one it could not plan within its budgets, changing nothing."""

from __future__ import annotations

import pytest
from budget_scenes import polygons
from support import free_port, wait_for
from viser import UploadedFile

from app.server import App
from app.wsclient import RawClient
from fds_core import costs
from fds_core.scenario import load_scenario


def test_light_heavy_and_impossible_scenarios() -> None:
    light = costs.assess(load_scenario("paper-static"), "numba")
    assert light.refuse == light.warn == "" and light.seconds < 0.01
    heavy = costs.assess(polygons(500, 64, support=None), "numba")
    assert heavy.refuse == "" and "each iteration takes about" in heavy.warn and "time_budget" in heavy.warn
    assert heavy.seconds > costs.WARN_SECONDS
    huge = costs.assess(polygons(500, 64).with_planner(nodes=5000, segment_samples=256), "numba")
    assert huge.refuse.startswith("too slow to plan here") and huge.seconds > costs.REFUSE_SECONDS
    assert costs.memory_bytes(polygons(500, 64).with_planner(nodes=5000, segment_samples=256)) > 100 * 2**20


def test_the_memory_budget_refuses_with_a_message(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(costs, "SESSION_MEMORY_BYTES", 32 * 2**20)
    cost = costs.assess(load_scenario("paper-static"), "numpy")
    assert cost.refuse.startswith("too large to plan here") and "32 MB" in cost.refuse


@pytest.fixture
def app():
    a = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=2)
    yield a
    a.stop()


def test_an_upload_too_heavy_is_refused_and_a_heavy_one_warned(app) -> None:
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        before = s.scenario
        huge = polygons(200, 32).with_planner(nodes=5000, segment_samples=256)  # a file under 1 MB
        s.load_file(UploadedFile("huge.json", huge.model_dump_json().encode()))
        assert "not planned: too slow to plan here" in s.error
        assert s.scenario == before and s.initial == before
        heavy = polygons(400, 64, support=None, time_budget=5.0)  # 976 kB
        s.load_file(UploadedFile("heavy.json", heavy.model_dump_json().encode()))
        assert s.scenario == heavy and "the plan stops after 5 s of CPU" in s.error
        s.load_preset("paper-static")
        assert s.error == ""
        assert s.replanner.wait_idle(60)
        assert s.latest is not None and s.latest.scenario.name == "paper-static" and s.latest.done
    finally:
        c.close()
