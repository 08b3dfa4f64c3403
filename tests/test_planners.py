"""One planner interface and one registry: the CLI, the Compare menu and the bench list the same planners."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_fds
from support import choices

from fds_core import bench, cli, planners
from fds_core.energy import EnergyField
from fds_core.gradient import gradient_iterate, gradient_plan
from fds_core.peers import OmplPlanner
from fds_core.reference import reference_iterate
from fds_core.scenario import load_scenario
from fds_core.search import iterate, straight_path

ENERGY = ["fds", "reference", "gradient"]
OMPL = ["rrtconnect", "rrtstar", "bitstar", "prmstar"]


def test_the_registry_holds_each_planners_own_function() -> None:
    """No wrapper between the registry and a planner's module: each module's function conforms as it is."""
    assert planners.names() == ENERGY + OMPL
    assert planners.REGISTRY["fds"].iterate is iterate
    assert planners.REGISTRY["reference"].iterate is reference_iterate
    assert planners.REGISTRY["gradient"].iterate is gradient_iterate
    for name in OMPL:
        assert planners.REGISTRY[name].iterate == OmplPlanner(name) and planners.REGISTRY[name].ompl


def test_fds_plan_offers_every_registered_planner(capsys: pytest.CaptureFixture[str]) -> None:
    assert choices(cli.build_parser(), "plan", "planner") == planners.names()
    with pytest.raises(SystemExit):
        cli.main(["plan", "--help"])
    shown = " ".join(capsys.readouterr().out.split())
    assert all(f"{p.name} ({p.label})" in shown for p in planners.REGISTRY.values())


def test_the_compare_menu_lists_every_available_planner_but_fds() -> None:
    pytest.importorskip("viser", reason="the visualiser's own test: the core's tests run without the app")
    from app.colours import COMPARE_RGB
    from app.session import COMPARE

    others = [p for p in planners.available() if p.name != "fds"]
    assert list(COMPARE) == [p.label for p in others]
    assert all(COMPARE[p.label] is p.iterate for p in others)
    assert {p.label for p in others} <= set(COMPARE_RGB)


def test_the_bench_runs_the_registrys_energy_planners() -> None:
    assert [p.name for p in bench.compared()] == ["gradient"]  # beside fds, with the literal loop as the baseline
    assert {p.name for p in bench.compared()} | {"fds", "reference"} == {
        p.name for p in planners.available() if not p.ompl
    }


@pytest.mark.parametrize("name", ENERGY)
def test_every_energy_planner_keeps_the_protocol(name: str) -> None:
    """The initial path's state first, one per iteration, the last one done; cancel stops it at once."""
    sc = load_scenario("paper-static").with_planner(nodes=12, max_iterations=30)
    field = EnergyField(sc)
    run = planners.REGISTRY[name].iterate
    states = list(run(field))
    assert states[0].iteration == 0 and states[-1].done and not any(st.done for st in states[:-1])
    assert [st.iteration for st in states if not st.done] == list(range(len(states) - 1))
    np.testing.assert_array_equal(states[-1].path[[0, -1]], np.array([sc.start, sc.goal], dtype=float))
    stopped = list(run(field, None, lambda: True))
    assert stopped[-1].done and stopped[-1].stop_reason == "cancelled" and stopped[-1].iteration == 0


def test_a_warm_start_is_taken_by_fds_and_gradient_not_by_the_literal_loop() -> None:
    sc = load_scenario("paper-static").with_planner(nodes=12, max_iterations=30)
    field = EnergyField(sc)
    line = straight_path(np.array(sc.start), np.array(sc.goal), 12)
    warm = line.copy()
    warm[1:-1, 1] += 0.5 * np.sin(np.linspace(0, np.pi, 12))[1:-1]  # a bow off the straight line
    for name in ("fds", "gradient"):
        first = next(iter(planners.REGISTRY[name].iterate(field, warm)))
        np.testing.assert_array_equal(first.path, warm)
    first = next(iter(planners.REGISTRY["reference"].iterate(field, warm)))
    np.testing.assert_array_equal(first.path, line)


def test_fds_plan_with_the_gradient_planner() -> None:
    proc = run_fds("plan", "paper-static", "--planner", "gradient", "--nodes", "12", "--json")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    want = gradient_plan(load_scenario("paper-static").with_planner(nodes=12))
    assert out["planner"] == "gradient" and out["iterations"] == want.iterations
    np.testing.assert_allclose(out["path"], want.path, atol=1e-12)
