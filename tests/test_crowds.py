"""Generated crowds, ORCA on the same scenes, the crowds' bench table and the dynamic run's bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from fds_core.crowds import KEEP_CLEAR, SPEED_RANGE, crowd_scene, run
from fds_core.dynamics import simulate
from fds_core.motion import Motion, displacement
from fds_core.scenario import ScenarioError, load_scenario, revalidate


def _fds(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "fds_core.cli", *args], capture_output=True, text=True, timeout=300)


def test_crowd_scenes_are_reproducible_and_keep_clear_of_start_and_goal() -> None:
    a, b = crowd_scene(20, 3), crowd_scene(20, 3)
    assert a == b and a != crowd_scene(20, 4)
    assert len(a.obstacles) == 20 and {ob.type for ob in a.obstacles} == {"circle", "rectangle"}
    speed = a.simulation.robot_speed
    assert speed is not None
    m = Motion(a.obstacles)
    ts = np.linspace(0, a.simulation.max_steps, 4001)
    centres = m.ref[:, None] + m.shifts(ts)
    for j, ob in enumerate(a.obstacles):
        assert SPEED_RANGE[0] * speed <= (ob.speed or 0) <= SPEED_RANGE[1] * speed
        for p in (a.start, a.goal):
            gap = np.linalg.norm(centres[j] - np.array(p), axis=1).min() - m.reach[j]
            assert gap >= KEEP_CLEAR * a.bounds.size / 10 - 1e-9


def test_a_crowd_of_none_or_a_bad_speed_is_an_error_naming_it() -> None:
    with pytest.raises(ScenarioError, match="count"):
        crowd_scene(0, 1)
    with pytest.raises(ScenarioError, match="speed"):
        crowd_scene(5, 1, speed=0.0)
    with pytest.raises(ScenarioError, match="speed"):
        crowd_scene(5, 1, speed=20.0)


def test_fds_crosses_a_crowd_safely() -> None:
    r = run(crowd_scene(15, 1), "fds")
    assert r.reached_goal and all(s.safe for s in r.steps)


def test_orca_steers_the_robot_and_the_obstacles_follow_their_script() -> None:
    pytest.importorskip("pyrvo", reason="ORCA is the peers extra (pyrvo)")
    sc = crowd_scene(10, 0)
    r = run(sc, "orca")
    assert r.reached_goal and r.steps[-1].robot == list(map(float, sc.goal))
    m = Motion(sc.obstacles)
    for k, s in enumerate(r.steps):
        expect = [(np.array(ob.reference_point()) + displacement(ob, k + 1.0)).tolist() for ob in sc.obstacles]
        np.testing.assert_allclose(s.obstacle_centers, expect, atol=1e-12)
        walked = np.array(s.walked)
        assert s.clearance == m.swept(
            float(k), walked if len(walked) > 1 and np.any(walked[0] != walked[1]) else walked[:1]
        )
        assert np.linalg.norm(walked[-1] - walked[0]) <= r.robot_speed * (1 + 1e-9)


def test_the_crowds_table_holds_both_controllers_on_the_same_scenes() -> None:
    pytest.importorskip("pyrvo", reason="ORCA is the peers extra (pyrvo)")
    from fds_core.bench.crowds import crowds

    d = crowds(counts=(4,), seeds=2)
    assert d["controllers"] == ["fds", "orca"]
    fds = [x for x in d["runs"] if x["controller"] == "fds"]
    orca = [x for x in d["runs"] if x["controller"] == "orca"]
    assert [x["scene"] for x in fds] == [x["scene"] for x in orca] == ["crowd-4-0", "crowd-4-1"]
    for x in d["runs"]:
        assert x["success"] == (x["reached"] and x["unsafe_steps"] == 0)
        assert x["steps"] >= x["straight"]
    row = d["table"]["4/fds"]
    assert row["success"] == sum(x["success"] for x in fds) / 2
    assert "| 4 | FDS (predicted) |" in d["markdown"] and "| 4 | ORCA (pyrvo) |" in d["markdown"]


def test_simulate_controller_and_prediction_flags() -> None:
    pytest.importorskip("pyrvo", reason="ORCA is the peers extra (pyrvo)")
    orca = json.loads(_fds("simulate", "paper-dynamic", "--controller", "orca", "--json").stdout)
    assert orca["reached_goal"] and all(s["iterations"] == 0 for s in orca["steps"])
    pred = json.loads(_fds("simulate", "paper-dynamic", "--predict", "--json").stdout)
    assert any(s["planned"] for s in pred["steps"])
    # A planned step records the one obstacle where it planned against it; a step walked on along a path
    # found clear ahead plans nothing and predicts nothing.
    assert all(len(s["predicted"]) == (1 if s["planned"] else 0) for s in pred["steps"])
    assert all(s["iterations"] == 0 for s in pred["steps"] if not s["planned"])
    table = _fds("simulate", "paper-dynamic", "--predict").stdout
    assert "walked on, no plan" in table  # the steps that walked on along the first step's plan, clear ahead
    now = json.loads(_fds("simulate", "paper-dynamic", "--no-predict", "--json").stdout)
    assert all(s["predicted"] == [] and s["planned"] for s in now["steps"]), "the paper's reading plans every step"
    bad = _fds("simulate", "paper-dynamic", "--controller", "rvo")
    assert bad.returncode == 2 and "--controller" in bad.stderr and "Traceback" not in bad.stderr


def test_a_robot_faster_than_the_map_is_an_error_naming_its_speed() -> None:
    bad = _fds("simulate", "paper-dynamic", "--speed", "5")
    assert bad.returncode == 2 and "simulation.robot_speed" in bad.stderr and "Traceback" not in bad.stderr
    data = load_scenario("paper-dynamic").model_dump()
    data["simulation"]["robot_speed"] = 2.5
    with pytest.raises(ValueError, match=r"simulation\.robot_speed"):
        revalidate(data)


def test_an_obstacle_speed_of_zero_is_an_error_naming_it() -> None:
    data = load_scenario("paper-dynamic").model_dump()
    data["obstacles"][0] = {"type": "circle", "center": [1, 0], "radius": 0.2, "waypoints": [[1, 2]], "speed": 0}
    with pytest.raises(ValueError, match=r"obstacles\[0\]\.speed"):
        revalidate(data)


def test_an_obstacle_leaving_the_map_leaves_the_run_alone() -> None:
    """Documented behaviour: an obstacle may move off the map; there it cannot touch the robot."""
    data = load_scenario("paper-dynamic").model_dump()
    data["obstacles"][0] = {
        "type": "circle",
        "center": [1.0, 1.0],
        "radius": 0.2,
        "waypoints": [[40, -30]],
        "speed": 0.5,
    }
    r = simulate(revalidate(data))
    assert r.reached_goal and all(s.safe for s in r.steps)
    assert r.steps[-1].obstacle_centers[0][0] > 2.0, "the obstacle has left the map"
    assert math.isfinite(r.min_clearance)


@pytest.mark.parametrize("name", ["crowd-corridor", "crowd-crossing", "crowd-plaza"])
def test_crowd_presets_are_crossed_safely(name: str) -> None:
    sc = load_scenario(name)
    assert any(ob.moving for ob in sc.obstacles) and sc.simulation.predict
    r = simulate(sc)
    assert r.reached_goal and all(s.safe for s in r.steps)


def test_the_plaza_is_the_generated_crowd() -> None:
    plaza, gen = load_scenario("crowd-plaza"), crowd_scene(40, 7)
    assert plaza.obstacles == gen.obstacles and plaza.start == gen.start and plaza.goal == gen.goal
