"""OMPL's planners through the adapter: the same exact geometry decides validity for every planner."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
from support import choices

from fds_core import cli, peers, planners, validity
from fds_core.geometry import compile_shapes, path_clearance, segment_clearance, signed_distance
from fds_core.scenario import load_scenario, preset_names
from fds_core.scenes import generated_scene
from fds_core.search import plan

if not peers.available() and os.environ.get("CI") != "true":
    pytest.skip("the peers extra (ompl) is not installed: pip install '.[peers]'", allow_module_level=True)

OMPL = list(peers.OMPL_PLANNERS)


def _solve(sc, name, seed=1):
    """A plan within 0.3 s, or (on a loaded machine) within 2 s."""
    r = peers.ompl_plan(sc, name, budget=0.3, seed=seed)
    if r.stop_reason != "exact_solution":
        r = peers.ompl_plan(sc, name, budget=2.0, seed=seed)
    return r


def _exact_clearance(sc, path):
    """Each segment against each obstacle, the minimum: independent of path_clearance's culling."""
    shapes = compile_shapes(sc.obstacles)
    if shapes.count == 0:
        return np.inf
    return float(segment_clearance(shapes, path[:-1], path[1:]).min())


@pytest.mark.parametrize("name", OMPL)
def test_each_planner_solves_every_preset_collision_free(name):
    for preset in preset_names():
        sc = load_scenario(preset)
        r = _solve(sc, name)
        assert r.stop_reason == "exact_solution", (preset, r.stop_reason)
        assert r.collision_free and r.min_clearance > 0, preset
        assert _exact_clearance(sc, r.path) > 0, preset
        assert tuple(r.path[0]) == tuple(sc.start) and tuple(r.path[-1]) == tuple(sc.goal)
        b = sc.bounds
        assert (r.path[:, 0] >= b.xmin).all() and (r.path[:, 0] <= b.xmax).all()
        assert (r.path[:, 1] >= b.ymin).all() and (r.path[:, 1] <= b.ymax).all()
        assert r.path_length >= np.hypot(*np.subtract(sc.goal, sc.start)) - 1e-9
        assert r.info["seed"] == 1 and r.planner == name


def test_validity_checks_match_exact_geometry():
    """The adapter's state and motion checks against signed_distance and segment_clearance, sample by sample."""
    rng = np.random.default_rng(4)
    for seed in range(6):
        sc = generated_scene(seed, size=[10.0, 100.0][seed % 2], obstacles=[5, 30, 80][seed % 3]).scenario
        checks = validity.checker(sc)  # the one the peers use (shapely's)
        shapes = compile_shapes(sc.obstacles)
        S = sc.bounds.size
        pts = rng.uniform(0, S, (300, 2))
        expect = signed_distance(shapes, pts).min(axis=1) > 0
        assert [checks.state(p) for p in pts] == expect.tolist()
        assert 0 < expect.sum() < len(pts)  # both answers occur
        A = rng.uniform(0, S, (300, 2))
        B = A + rng.normal(0, 0.1 * S, (300, 2))
        expect = segment_clearance(shapes, A, B).min(axis=1) > 0
        assert [checks.motion(a, b) for a, b in zip(A, B, strict=True)] == expect.tolist()
        assert 0 < expect.sum() < len(A)


@pytest.mark.parametrize("name", OMPL)
def test_every_path_returned_on_generated_scenes_is_judged_by_exact_geometry(name):
    for seed in range(3):
        sc = generated_scene(seed, size=[10.0, 100.0][seed % 2], obstacles=20).scenario
        r = peers.ompl_plan(sc, name, budget=0.1, seed=seed + 1)
        clearance = _exact_clearance(sc, r.path)
        assert r.collision_free == (clearance > 0)
        assert r.min_clearance == pytest.approx(path_clearance(compile_shapes(sc.obstacles), r.path))
        if r.stop_reason == "exact_solution":  # an exact solution only ever uses motions the validator passed
            assert clearance > 0


def test_a_seed_gives_one_path():
    sc = generated_scene(2, size=100.0, obstacles=50).scenario
    a = peers.ompl_plan(sc, "rrtconnect", budget=10.0, seed=7)  # RRT-Connect stops at its first solution
    b = peers.ompl_plan(sc, "rrtconnect", budget=10.0, seed=7)
    assert a.stop_reason == b.stop_reason == "exact_solution"
    np.testing.assert_array_equal(a.path, b.path)
    others = [peers.ompl_plan(sc, "rrtconnect", budget=10.0, seed=s).path for s in (8, 9)]
    assert any(p.shape != a.path.shape or not np.array_equal(p, a.path) for p in others)


def test_cancel_stops_an_anytime_planner():
    sc = load_scenario("paper-static")
    r = peers.ompl_plan(sc, "rrtstar", budget=30.0, cancel=lambda: True)
    assert r.stop_reason == "cancelled"
    assert r.elapsed_ms < 10_000  # far from the 30 s budget (a generous bound: it stops at once)


def test_target_length_stops_rrtstar_early():
    sc = load_scenario("paper-static")
    target = plan(sc).path_length * 1.05
    r = peers.ompl_plan(sc, "rrtstar", budget=20.0, target_length=target)
    assert r.info["reached_target"] and r.path_length < target
    assert r.elapsed_ms < 20_000


def test_results_look_like_fds_results():
    sc = load_scenario("paper-static")
    fds_keys = set(plan(sc).summary())
    for name in OMPL:
        r = peers.ompl_plan(sc, name, budget=0.05)
        s = r.summary()
        # FDS's figures, but not its settings: OMPL has no T, step or l0, and takes none from the energy field.
        assert set(s) >= (fds_keys - {"T", "step", "l0"}) | {"seed", "budget_s", "status"}
        assert not {"T", "step", "l0"} & set(s) and r.settings == {}
        assert s["iterations"] is None or (name == "bitstar" and isinstance(s["iterations"], int))
        assert s["energy_history"] == [s["final_energy"]] and s["initial_energy"] == s["final_energy"]
        json.dumps(s, allow_nan=False)


@pytest.mark.parametrize(
    "kw, word",
    [({"planner": "rrt"}, "planner"), ({"budget": 0.0}, "budget"), ({"seed": 0}, "seed"), ({"seed": 1.5}, "seed")],
)
def test_bad_arguments_name_the_field(kw, word):
    with pytest.raises(ValueError, match=word):
        peers.ompl_plan(load_scenario("paper-static"), **kw)


def test_registry_lists_every_planner_once():
    every = ["fds", "reference", "gradient", "rrtconnect", "rrtstar", "bitstar", "prmstar"]
    assert planners.names() == every == choices(cli.build_parser(), "plan", "planner")
    assert [p.name for p in planners.available()] == every
    assert len({p.color for p in planners.REGISTRY.values()}) == len(planners.REGISTRY)  # own colours
    r = planners.get("bitstar").plan(load_scenario("paper-static"), budget=0.05, seed=3)
    assert r.planner == "bitstar" and r.info["seed"] == 3
    with pytest.raises(ValueError, match="planner"):
        planners.get("astar")


def test_without_ompl_everything_says_how_to_get_it(monkeypatch, capsys):
    monkeypatch.setattr(peers, "_ob", None)
    monkeypatch.setattr(peers, "_LOADED", True)
    assert not peers.available()
    assert [p.name for p in planners.available()] == ["fds", "reference", "gradient"]
    with pytest.raises(peers.PeersUnavailable, match=r"pip install '\.\[peers\]'"):
        planners.get("rrtstar")
    with pytest.raises(peers.PeersUnavailable, match="peers"):
        peers.ompl_plan(load_scenario("paper-static"), "rrtstar")
    assert cli.main(["plan", "paper-static", "--planner", "prmstar"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install '.[peers]'" in err
    assert cli.main(["plan", "paper-static", "--json"]) == 0  # FDS itself still plans
    capsys.readouterr()
    assert cli.main(["bench", "--peers", "--quick"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--peers" in err and "pip install '.[peers]'" in err


@pytest.mark.parametrize("name", OMPL)
def test_cli_plan_with_an_ompl_planner(name, capsys):
    assert cli.main(["plan", "paper-static", "--planner", name, "--budget", "0.05", "--seed", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert cli.main(["plan", "paper-static", "--json"]) == 0
    fds_out = json.loads(capsys.readouterr().out)
    assert set(out) >= set(fds_out) - {"T", "step", "l0"} and not {"T", "step", "l0"} & set(out)
    assert out["planner"] == name and out["seed"] == 5 and out["budget_s"] == 0.05
    sc = load_scenario("paper-static")
    path = np.array(out["path"])
    assert out["collision_free"] == (_exact_clearance(sc, path) > 0)
    assert cli.main(["plan", "paper-static", "--planner", name, "--budget", "0.05"]) == 0
    assert "min clearance" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, word",
    [
        (["--planner", "rrtstar", "--seed", "0"], "--seed"),
        (["--planner", "rrtstar", "--budget", "-1"], "--budget"),
        (["--planner", "rrtstar", "--budget", "nan"], "--budget"),
        (["--planner", "rrt"], "--planner"),
        (["--budget", "1"], "--budget"),
    ],
)
def test_cli_bad_peer_flags_exit_2_with_one_line(argv, word, capsys):
    assert cli.main(["plan", "paper-static", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and word in err and "Traceback" not in err
