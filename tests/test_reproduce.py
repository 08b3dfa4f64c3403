"""`fds reproduce`: the paper's experiments, written as figures, report.md and results.json."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduction")
    done = subprocess.run(
        [sys.executable, "-m", "fds_core.cli", "reproduce", "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return out


def test_writes_the_report_results_and_every_figure(reproduction: Path) -> None:
    report = (reproduction / "report.md").read_text()
    results = json.loads((reproduction / "results.json").read_text())
    for name in (
        "fig2_field.png",
        "fig3_fixed_0.05.png",
        "fig4_fixed_0.03.png",
        "fig5_variable.png",
        "fig_energy.png",
        "fig_calibration.png",
        "fig6_dynamic.png",
        "fig_table1.png",
    ):
        f = reproduction / name
        assert f.exists() and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"]({name})" in report, f"{name} is shown in the report"
    assert "§3.1–3.2" in report and "§3.3" in report
    assert set(results) == {"§3.1–3.2 Static environment", "§3.3 Dynamic environment"}


def test_static_numbers_are_the_runs_and_the_paper_is_quoted(reproduction: Path) -> None:
    from fds_core.scenario import load_scenario
    from fds_core.search import plan

    results = json.loads((reproduction / "results.json").read_text())["§3.1–3.2 Static environment"]
    assert results["paper"]["initial_energy"] == 15.51
    runs = results["default"]["runs"]
    again = plan(load_scenario("paper-static").with_planner(step_mode="fixed", step=0.05))
    assert runs["fixed_0.05"]["iterations"] == again.iterations
    assert runs["fixed_0.05"]["final_energy"] == pytest.approx(again.final_energy, rel=1e-12)
    # The literal reading is calibrated to the paper's initial energy.
    assert results["literal"]["runs"]["variable"]["initial_energy"] == pytest.approx(15.51, abs=0.01)
    report = (reproduction / "report.md").read_text()
    for claim in results["default"]["claims"]:
        assert claim["claim"] in report
        assert isinstance(claim["holds"], bool)


def test_dynamic_section_checks_the_claims_on_the_simulation(reproduction: Path) -> None:
    d = json.loads((reproduction / "results.json").read_text())["§3.3 Dynamic environment"]
    assert len(d["paper"]["iterations"]) == 19
    ours = d["ours"]
    assert ours["reached_goal"] is True
    safe = next(c for c in d["claims"] if "never touches" in c["claim"])
    assert safe["holds"] == (ours["min_clearance"] > 0 and all(s["safe"] for s in ours["steps"]))
    assert safe["holds"]
