"""The session's background replanner, without a browser: latest wins, stale runs stop, play/pause/step."""

from __future__ import annotations

import threading

import numpy as np
from support import wait_for

from app.replanner import Replanner, Snapshot
from fds_core.scenario import load_scenario
from fds_core.search import plan


class Recorder:
    def __init__(self) -> None:
        self.snaps: list[Snapshot] = []
        self.lock = threading.Lock()

    def __call__(self, snap: Snapshot) -> None:
        with self.lock:
            self.snaps.append(snap)

    def done(self) -> list[Snapshot]:
        with self.lock:
            return [s for s in self.snaps if s.done]


def test_a_run_streams_and_ends_on_the_same_plan_as_plan() -> None:
    rec = Recorder()
    r = Replanner(rec)
    sc = load_scenario("two-obstacles").with_planner(nodes=20)
    try:
        r.submit(sc)
        assert wait_for(lambda: rec.done())
        final = rec.done()[-1]
        expected = plan(sc)
        np.testing.assert_allclose(final.path, expected.path, atol=1e-12)
        assert final.iteration == expected.iterations
        assert final.collision_free == expected.collision_free
        assert final.history[-1].total == expected.final_energy
        # Streamed before it finished, the first state (iteration 0) included.
        assert rec.snaps[0].iteration == 0 and len(rec.snaps) >= 2
    finally:
        r.close()
    assert not r.alive


def test_latest_wins_and_stale_runs_stop() -> None:
    rec = Recorder()
    r = Replanner(rec)
    base = load_scenario("paper-static")
    # Twenty quick changes: only the last must be planned to the end.
    scenarios = [base.with_planner(nodes=20 + i) for i in range(20)]
    try:
        # Paused while the burst arrives, so that a loaded machine cannot finish an early run between
        # two submits; the replanner must still drop every superseded run.
        r.pause()
        runs = [r.submit(sc) for sc in scenarios]
        r.resume()
        assert wait_for(lambda: any(s.run == runs[-1] for s in rec.done()))
        assert r.wait_idle()
        done = rec.done()
        assert [s.run for s in done] == [runs[-1]], "only the newest scenario finishes"
        assert len(done[0].path) == 39
        # Nothing from a superseded run arrives after the newest run began publishing.
        first_new = next(i for i, s in enumerate(rec.snaps) if s.run == runs[-1])
        assert all(s.run == runs[-1] for s in rec.snaps[first_new:])
    finally:
        r.close()


def test_a_stale_run_stops_within_one_iteration() -> None:
    rec = Recorder()
    r = Replanner(rec, rate_hz=1000.0)
    slow = load_scenario("narrow-passage").with_planner(nodes=120)
    quick = load_scenario("paper-static").with_planner(nodes=10)
    try:
        r.pause()
        run_slow = r.submit(slow)
        assert wait_for(lambda: any(s.run == run_slow for s in rec.snaps))
        r.step()
        assert wait_for(lambda: any(s.run == run_slow and s.iteration == 1 for s in rec.snaps))
        r.resume()
        run_quick = r.submit(quick)
        assert wait_for(lambda: any(s.run == run_quick and s.done for s in rec.snaps))
        slow_iters = [s.iteration for s in rec.snaps if s.run == run_slow]
        # The slow run never finished, and stopped long before its natural end.
        assert not any(s.done for s in rec.snaps if s.run == run_slow)
        assert max(slow_iters) < plan(slow).iterations
    finally:
        r.close()


def test_pause_holds_and_step_advances_one_iteration() -> None:
    rec = Recorder()
    r = Replanner(rec, rate_hz=1000.0)
    sc = load_scenario("paper-static")
    try:
        r.pause()
        run = r.submit(sc)
        assert wait_for(lambda: any(s.run == run for s in rec.snaps))
        assert r.wait_held(), "the run waits at the pause gate"
        assert max(s.iteration for s in rec.snaps) == 0, "paused: no iteration runs"
        for k in (1, 2, 3):
            r.step()
            assert wait_for(lambda k=k: max(s.iteration for s in rec.snaps) == k)
        assert r.wait_held(), "three steps used, the run waits again"
        assert max(s.iteration for s in rec.snaps) == 3
        r.resume()
        assert wait_for(lambda: rec.done())
    finally:
        r.close()


def test_an_exception_in_a_run_is_reported_and_the_replanner_goes_on() -> None:
    failures = []
    calls = {"n": 0}
    rec = Recorder()

    def publish(snap: Snapshot) -> None:
        calls["n"] += 1
        if snap.scenario.name == "boom":
            raise RuntimeError("view exploded")
        rec(snap)

    r = Replanner(publish, on_error=failures.append)
    try:
        bad = load_scenario("paper-static").model_copy(update={"name": "boom"})
        r.submit(bad)
        assert wait_for(lambda: failures)
        assert "view exploded" in failures[0].message
        r.submit(load_scenario("paper-static").with_planner(nodes=12))
        assert wait_for(lambda: rec.done())
        assert r.alive
    finally:
        r.close()


def test_a_change_warm_starts_from_the_last_path_shown_when_it_fits() -> None:
    rec = Recorder()
    r = Replanner(rec)
    sc = load_scenario("paper-static")
    try:
        r.submit(sc)
        assert wait_for(lambda: rec.done())
        shown = rec.done()[-1].path
        moved = sc.model_copy(update={"obstacles": [sc.obstacles[0].model_copy(update={"center": (5.5, 4.5)})]})
        run = r.submit(moved)
        assert wait_for(lambda: any(s.run == run and s.done for s in rec.snaps))
        final = next(s for s in rec.snaps if s.run == run and s.done)
        np.testing.assert_allclose(final.initial_path, shown, atol=0)
        np.testing.assert_allclose(final.path, plan(moved, path=shown).path, atol=1e-12)
        # A different node count cannot reuse the path: a cold start, as plan() makes it.
        run = r.submit(moved.with_planner(nodes=25))
        assert wait_for(lambda: any(s.run == run and s.done for s in rec.snaps))
        final = next(s for s in rec.snaps if s.run == run and s.done)
        np.testing.assert_allclose(final.path, plan(moved.with_planner(nodes=25)).path, atol=1e-12)
        # warm=False starts over even when the path would fit.
        run = r.submit(sc, warm=False)
        assert wait_for(lambda: any(s.run == run and s.done for s in rec.snaps))
        final = next(s for s in rec.snaps if s.run == run and s.done)
        np.testing.assert_allclose(final.path, plan(sc).path, atol=1e-12)
    finally:
        r.close()
