"""docs/extending.md's recipes, done: its code, as printed, makes a planner and a bench table that work.

The code blocks are read from the page itself, so the page cannot drift from what works.
"""

from __future__ import annotations

import json
import re
import textwrap

import numpy as np
import pytest
from conftest import TESTS

from fds_core import bench, cli, planners
from fds_core.scenario import load_scenario, preset_names
from fds_core.search import straight_path

PAGE = (TESTS.parent / "docs" / "extending.md").read_text(encoding="utf-8")


def _blocks(heading: str) -> list[str]:
    """The Python code blocks of the section ``heading``, dedented."""
    section = PAGE.split(f"\n{heading}", 1)[1].split("\n## ", 1)[0]
    return [textwrap.dedent(b) for b in re.findall(r"```python\n(.*?)\n\s*```", section, re.S)]


@pytest.fixture
def straight(monkeypatch) -> planners.PlannerSpec:
    """The page's planner, registered in the registry for this test only."""
    module, registry = _blocks("## A new planner")[:2]
    ns: dict = {}
    exec(module, ns)
    line = next(ln for ln in registry.splitlines() if "PlannerSpec(" in ln)
    spec = eval(line.strip().rstrip(","), {"PlannerSpec": planners.PlannerSpec, **ns})
    monkeypatch.setitem(planners.REGISTRY, spec.name, spec)
    return spec


def test_a_new_planner_plans_from_the_cli_with_its_own_result(straight, capsys) -> None:
    assert straight.name == "straight"
    assert cli.main(["plan", "paper-static", "--planner", "straight", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    sc = load_scenario("paper-static")
    line = straight_path(np.array(sc.start), np.array(sc.goal), sc.planner.nodes)
    np.testing.assert_array_equal(np.array(doc["path"]), line)
    assert doc["planner"] == "straight" and doc["iterations"] == 0
    # The straight line runs through paper-static's circle: judged by exact geometry, not by the planner.
    assert doc["collision_free"] is False and doc["stop_reason"] == "in_collision" and doc["min_clearance"] < 0
    assert (doc["T"], doc["step"], doc["l0"]) == (0.2, 0.05, 1.0)  # the energy field's settings in force
    with pytest.raises(SystemExit):
        cli.main(["plan", "--help"])
    assert "straight (straight line)" in " ".join(capsys.readouterr().out.split())


def test_a_new_planner_runs_in_the_bench_beside_fds(straight) -> None:
    assert "straight" in [p.name for p in bench.compared()]
    assert "straight" in [p.name for p in planners.available()]


def test_a_new_bench_part_is_written_to_bench_md_and_bench_json(tmp_path) -> None:
    (code,) = _blocks("## A new bench table")
    ns: dict = {}
    exec(code, ns)
    data = ns["clearance_part"]()
    text = bench.write([bench.Part("clearance", "Clearance", data)], tmp_path, as_json=False)
    md = (tmp_path / "bench.md").read_text(encoding="utf-8")
    assert md == text + "\n"
    assert md.startswith("## Clearance\n\nFDS's exact clearance on every preset.\n\n")
    assert "| preset | min clearance | collision-free |\n| --- | ---: | --- |\n" in md
    names = preset_names()
    for name in names:
        assert re.search(rf"^\| {re.escape(name)} \| -?\d+\.\d{{3}} \| (yes|no) \|$", md, re.M), name
    (t,) = data["targets"]
    assert f"| presets planned collision-free | {t['measured']} | {len(names)} | {'yes' if t['met'] else 'no'}" in md
    saved = json.loads((tmp_path / "bench.json").read_text(encoding="utf-8"))
    assert set(saved) == {"clearance"} and set(saved["clearance"]["clearance"]) == set(names)
    assert json.loads(bench.write([bench.Part("clearance", "Clearance", data)], None, as_json=True)) == saved
