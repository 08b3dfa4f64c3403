"""Sessions on a real viser server, driven by real websocket clients (no browser)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from support import free_port, wait_for
from viser import UploadedFile
from wire import RenderingClient, WireClient, png_bytes

from app import edits, firstpaint
from app.server import App, PortInUse
from app.wsclient import RawClient
from fds_core.scenario import ScenarioError, load_scenario
from fds_core.search import plan


@pytest.fixture
def app():
    a = App(load_scenario("paper-static"), "127.0.0.1", free_port(), max_sessions=3)
    yield a
    a.stop()


def _replanner_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("replanner-") and t.is_alive()]


def test_each_client_gets_a_session_that_plans_and_is_torn_down_on_disconnect(app) -> None:
    before = len(_replanner_threads())
    clients = [RawClient(app.port).connect() for _ in range(2)]
    try:
        assert wait_for(lambda: len(app.sessions) == 2)
        sessions = list(app.sessions.values())
        assert wait_for(lambda: all(s.latest is not None and s.latest.done for s in sessions))
        expected = plan(load_scenario("paper-static"))
        for s in sessions:
            np.testing.assert_allclose(s.latest.path, expected.path, atol=1e-12)
        assert len(_replanner_threads()) == before + 2
        # Each session has its own scenario: editing one leaves the other alone.
        sessions[0].edit(lambda sc: edits.move_obstacle(sc, 0, 3.0, 7.0))
        assert sessions[0].scenario.obstacles[0].center == (3.0, 7.0)
        assert sessions[1].scenario.obstacles[0].center == (5.0, 5.0)
    finally:
        for c in clients:
            c.close()
    assert wait_for(lambda: len(app.sessions) == 0)
    assert wait_for(lambda: len(_replanner_threads()) == before), "every replanner thread ends with its client"


def test_beyond_the_cap_a_client_gets_no_session(app) -> None:
    clients = [WireClient(app.port) for _ in range(4)]

    def told_full(c: WireClient) -> bool:
        return any(
            m.get("type") == "GuiMarkdownMessage" and "This server is full" in m["props"]["_markdown"] for m in c.all()
        )

    try:
        # One client is told the server is full and three have sessions: every connection is accounted for,
        # so no fourth session can come later.
        assert wait_for(lambda: sum(map(told_full, clients)) == 1 and len(app.sessions) == 3)
        assert len(app.sessions) == 3 and sum(map(told_full, clients)) == 1
    finally:
        for c in clients:
            c.close()
    assert wait_for(lambda: len(app.sessions) == 0)


def test_a_session_that_fails_while_being_built_leaves_no_thread_behind(app, monkeypatch) -> None:
    # As when the server stops while a waiting tab is admitted: the panels cannot be built, and the planner's
    # threads, started first, must end with the session that was never kept.
    import app.session as session_module

    tried = threading.Event()

    def no_panel(*args: object, **kwargs: object) -> None:
        tried.set()
        raise RuntimeError("Event loop is closed")

    monkeypatch.setattr(session_module, "PlannerPanel", no_panel)
    before = {t.name for t in threading.enumerate()}
    c = RawClient(app.port).connect()
    try:
        assert tried.wait(30)

        def left() -> list[str]:
            return [
                t.name
                for t in threading.enumerate()
                if t.is_alive() and t.name not in before and t.name.split("-")[0] in ("replanner", "dynamic")
            ]

        assert wait_for(lambda: not left()), left()
        assert not app.sessions
    finally:
        c.close()


def test_a_build_the_stopping_server_breaks_is_dropped_quietly(app, monkeypatch) -> None:
    # SIGTERM while a tab's session is being built closes viser's event loop under it: the build fails, and
    # that is no fault to print as a traceback; a build that fails while the server runs still raises.
    import app.server as server_module

    class Tab:
        client_id = 7

    def broken(*args: object) -> None:
        raise RuntimeError("Event loop is closed")

    monkeypatch.setattr(server_module, "Session", broken)
    app._starting.add(7)
    with pytest.raises(RuntimeError):
        app._open_session(Tab())
    assert 7 not in app._starting
    app._starting.add(7)
    app._stopped = True
    app._open_session(Tab())  # no exception: the server is stopping
    assert 7 not in app._starting and not app.sessions


def test_moving_the_obstacle_replans_around_its_new_position(app) -> None:
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        assert wait_for(lambda: s.latest is not None and s.latest.done)
        s.edit(lambda sc: edits.move_obstacle(sc, 0, 6.5, 3.5))
        assert wait_for(lambda: s.latest.done and s.latest.scenario.obstacles[0].center == (6.5, 3.5))
        # Warm-started from the path shown before the move: the same plan as from that path.
        first_plan = plan(load_scenario("paper-static")).path
        np.testing.assert_allclose(s.latest.initial_path, first_plan, atol=1e-12)
        expected = plan(s.scenario, path=s.latest.initial_path)
        np.testing.assert_allclose(s.latest.path, expected.path, atol=1e-12)
        assert s.latest.collision_free
        # The readouts show the new run's numbers.
        assert wait_for(lambda: f"{expected.path_length:.4f}" in s.run_panel.readout_md.content)
    finally:
        c.close()


def test_a_bad_upload_shows_its_error_and_changes_nothing(app) -> None:
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        before = s.scenario
        for name, content, field in [
            ("x.json", b"{not json", "not valid JSON"),
            (
                "/etc/secret/y.json",
                b'{"bounds": {"xmin": 0, "xmax": 1, "ymin": 0, "ymax": 1}, "start": [0, 0]}',
                "goal",
            ),
            (
                "z.json",
                b'{"bounds": {"xmin": 0, "xmax": 1, "ymin": 0, "ymax": 1}, "start": [0, 0], "goal": [1, 1],'
                b' "obstacles": [{"type": "circle", "center": [0.5, 0.5], "radius": -1}]}',
                "obstacles[0].radius",
            ),
        ]:
            s.load_file(UploadedFile(name, content))
            assert field in s.error and "not loaded" in s.error
            assert "/etc/secret" not in s.error, "the browser never sees server-side paths"
            assert s.scenario == before
        # A good upload replaces the scenario and clears the error.
        good = load_scenario("two-obstacles").model_dump_json().encode()
        s.load_file(UploadedFile("good.json", good))
        assert s.scenario.name == "two-obstacles" and s.error == ""
    finally:
        c.close()


def test_a_bad_edit_keeps_the_scenario(app) -> None:
    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        before = s.scenario
        assert not s.edit(lambda sc: edits.set_control(sc, 0, "radius", -2.0))
        assert "obstacles[0].radius" in s.error
        assert s.scenario == before
        assert not s.edit(lambda sc: edits.set_planner(sc, nodes=1))
        assert "planner.nodes" in s.error and s.scenario == before
    finally:
        c.close()


def test_port_taken_is_refused_not_moved(app) -> None:
    with pytest.raises(PortInUse):
        App(load_scenario("paper-static"), "127.0.0.1", app.port)
    out = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "serve", "--port", str(app.port)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 2
    assert f"port {app.port}" in out.stderr and "Traceback" not in out.stderr


def test_edits_map_gui_values_onto_the_scenario() -> None:
    sc = load_scenario("polygon")
    moved = edits.move_obstacle(sc, 0, 5.0, 5.0)
    x, y = moved.obstacles[0].reference_point()
    assert (x, y) == pytest.approx((5.0, 5.0))
    # Moving a polygon translates it: its shape is kept.
    a = np.array(sc.obstacles[0].vertices)
    b = np.array(moved.obstacles[0].vertices)
    np.testing.assert_allclose(b - b.mean(0), a - a.mean(0), atol=1e-12)
    # Positions are clamped into the bounds.
    far = edits.move_obstacle(load_scenario("paper-static"), 0, 50.0, -3.0)
    assert far.obstacles[0].center == (10.0, 0.0)
    scaled = edits.set_control(sc, 0, "extent", 2 * sc.obstacles[0].extent())
    assert scaled.obstacles[0].extent() == pytest.approx(2 * sc.obstacles[0].extent())
    rect = edits.set_control(edits.set_control(load_scenario("rectangle"), 0, "width", 3.0), 0, "angle", 45.0)
    assert rect.obstacles[0].size[0] == 3.0 and rect.obstacles[0].angle == 45.0
    grown = edits.add_obstacle(sc, "circle")
    assert len(grown.obstacles) == len(sc.obstacles) + 1
    assert edits.remove_obstacle(grown, len(sc.obstacles)) == sc
    assert edits.move_endpoint(sc, "goal", 9.0, 8.0).goal == (9.0, 8.0)
    with pytest.raises(ScenarioError, match=r"planner\.T"):
        edits.set_planner(sc, T=0.0)


def test_compare_overlays_another_planner_and_follows_edits(app) -> None:
    from fds_core.energy import EnergyField
    from fds_core.gradient import gradient_iterate, gradient_plan
    from fds_core.reference import reference_plan

    c = RawClient(app.port).connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        s.set_compare("gradient descent")
        assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.done)
        np.testing.assert_allclose(s.compare_latest.path, gradient_plan(s.scenario).path, atol=1e-12)
        assert "gradient descent" in s.compare_panel.readout_md.content
        s.edit(lambda sc: edits.move_obstacle(sc, 0, 6.0, 4.0))
        assert wait_for(lambda: s.compare_latest.done and s.compare_latest.scenario == s.scenario)
        warm = s.compare_latest.initial_path
        expected = list(gradient_iterate(EnergyField(s.scenario), path=warm))[-1].path
        np.testing.assert_allclose(s.compare_latest.path, expected, atol=1e-12)
        small = s.scenario.with_planner(nodes=12)
        s.replace(small)
        s.set_compare("reference (literal loop)")
        assert wait_for(lambda: s.compare_latest is not None and s.compare_latest.done, timeout=60)
        np.testing.assert_allclose(s.compare_latest.path, reference_plan(small).path, atol=1e-12)
        s.set_compare("off")
        assert s.compare is None and s.compare_panel.readout_md.content == ""
        assert wait_for(lambda: not any(t.name.endswith("-compare") for t in threading.enumerate()))
    finally:
        c.close()


def test_dynamic_mode_plays_the_simulation_and_offers_table1() -> None:
    from fds_core.dynamics import simulate

    a = App(load_scenario("paper-dynamic"), "127.0.0.1", free_port(), max_sessions=2)
    c = RawClient(a.port).connect()
    try:
        assert wait_for(lambda: len(a.sessions) == 1)
        s = next(iter(a.sessions.values()))
        s.player.step()
        assert wait_for(lambda: "| time step | 1 |" in s.dynamic_panel.status_md.content)
        assert s.dynamic_active
        s.player.set_rate(50.0)
        s.player.play()
        assert wait_for(lambda: s.player.simulator.result.reached_goal, timeout=60)
        expected = simulate(load_scenario("paper-dynamic"))
        got = s.player.simulator.result
        assert [st.iterations for st in got.steps] == [st.iterations for st in expected.steps]
        np.testing.assert_allclose([st.robot for st in got.steps], [st.robot for st in expected.steps], atol=1e-12)
        assert wait_for(lambda: "reached the goal" in s.dynamic_panel.status_md.content)
        assert f"| {len(expected.steps)} |" in s.dynamic_panel.table_md.content
        # Editing the scenario starts the run over and gives the view back to the static plan.
        s.edit(lambda sc: edits.set_velocity(sc, 0, -0.05, 0.1))
        assert not s.dynamic_active and s.player.simulator.time == 0
        assert s.scenario.obstacles[0].velocity == (-0.05, 0.1)
    finally:
        c.close()
        a.stop()
    # This app's player ends with it (the module's own app may still hold sessions of its own: a tab once
    # over its cap joins when a slot frees, so its players are alive until that app stops).
    assert wait_for(lambda: not s.player.alive)


def test_a_tab_is_told_to_light_the_scene_without_shadow_maps(app) -> None:
    # Nothing in the scene shows a shadow (the landscape neither casts nor takes one), and in software WebGL
    # the shadow pass cost a first tab ~0.3 s before its path was painted (docs/performance.md).
    c = WireClient(app.port)
    try:
        lights = c.wait_for(lambda m: m.get("type") == "EnableLightsMessage")
        assert lights["enabled"] is True and lights["cast_shadow"] is False
        surface = c.wait_for(lambda m: m.get("type") == "GlbMessage" and m.get("name") == "/surface")
        assert surface["props"]["cast_shadow"] is False and surface["props"]["receive_shadow"] is False
    finally:
        c.close()


def test_gizmos_and_lower_folders_show_when_the_page_answers_that_it_has_drawn_the_plan(app, monkeypatch) -> None:
    # The page answers a small render request once it has drawn the messages before it: the first plan's.
    asked: list[float] = []

    def answer(w: int, h: int) -> bytes:
        asked.append(time.monotonic())
        s = next(iter(app.sessions.values()))
        assert s.latest is not None and s.latest.done, "asked after the first finished plan"
        assert s.obstacles_panel.held and not s.dynamic_panel.outer.visible, "nothing shown before the answer"
        time.sleep(1.0)  # a slow page's paint
        return png_bytes(w, h)

    monkeypatch.setattr(firstpaint, "DRAWN_WAIT_S", 5.0)  # longer than this page's answer takes
    r = RenderingClient(app.port, reply=answer)
    r.client.connect()
    try:
        assert wait_for(lambda: len(app.sessions) == 1)
        s = next(iter(app.sessions.values()))
        assert wait_for(lambda: not s.obstacles_panel.held, 10)
        shown = time.monotonic()
        assert r.asked == [(8, 8)]
        assert 1.0 <= shown - asked[0] < firstpaint.DRAWN_WAIT_S - 1.0, "shown on the answer, not the fallback"
        assert s.dynamic_panel.outer.visible and s.compare_panel.outer.visible
        assert all(g.visible for g in s.obstacles_panel.gizmos.values())
    finally:
        r.client.close()


def test_a_new_tab_gets_its_gizmos_and_lower_folders_after_its_first_finished_plan(app, monkeypatch) -> None:
    # In software WebGL they held the path's first paint back ~0.5 s: made hidden, they show once the first
    # finished plan has been drawn (app.firstpaint; docs/performance.md, the first tab).  This client never
    # answers the page's render request, so they show DRAWN_WAIT_S later all the same.
    c = WireClient(app.port)
    try:
        shown = c.wait_for(
            lambda m: m.get("type") == "SetSceneNodeVisibilityMessage" and m["name"] == "/gizmos/start" and m["visible"]
        )
        sent = c.all()
        at = next(i for i, m in enumerate(sent) if m is shown)
        made = {m["name"]: i for i, m in enumerate(sent) if m.get("type") == "TransformControlsMessage"}
        assert set(made) == {"/gizmos/start", "/gizmos/goal", "/gizmos/obstacle-0"}
        for name, i in made.items():  # hidden as it is made, and first shown with the others
            seen = [
                m["visible"] for m in sent[i:] if m.get("type") == "SetSceneNodeVisibilityMessage" and m["name"] == name
            ]
            assert seen[:2] == [False, True], name

        def converged(m: dict) -> bool:
            return m.get("type") == "GuiUpdateMessage" and "converged" in str(m.get("updates", ""))

        plan_done = [i for i, m in enumerate(sent) if converged(m)]
        assert plan_done and plan_done[0] < at, "the finished plan's readouts go out before the gizmos show"
        path = [i for i, m in enumerate(sent) if m.get("name") == "/path/line"]
        assert path and path[0] < at
        folders = {m["props"]["label"]: m for m in sent if m.get("type") == "GuiFolderMessage"}
        for label in ("Obstacles", "Dynamic", "Compare", "Help"):
            assert folders[label]["props"]["visible"] is False, label
        for label in ("Scenario", "Planner", "Run"):
            assert folders[label]["props"]["visible"] is True, label
        s = next(iter(app.sessions.values()))
        assert not s.obstacles_panel.held
        assert all(g.visible for g in s.obstacles_panel.gizmos.values())
        folder = {"Obstacles": s.obstacles_panel.outer, "Dynamic": s.dynamic_panel.outer}
        assert wait_for(lambda: all(f.visible for f in (*folder.values(), s.compare_panel.outer)))
        for label, handle in folder.items():  # the page is told so, after the plan
            told = [
                i
                for i, m in enumerate(c.all())
                if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == handle._impl.uuid and "visible" in str(m)
            ]
            assert told and told[0] > plan_done[0], label
    finally:
        c.close()
