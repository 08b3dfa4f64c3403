"""`fds reproduce`: the paper's experiments, written as figures, report.md and results.json."""

from __future__ import annotations

import json
import re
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


# -- the report's prose against its own tables -----------------------------------------------------
# Each test below reads a sentence of report.md and the table it speaks of (or results.json's runs), and
# checks that what the sentence says is true of those numbers: the report cannot contradict itself.

NUM = r"[-+]?\d+(?:\.\d+)?"


def _section(report: str, title: str) -> str:
    return report.split(f"## {title}", 1)[1].split("\n## ", 1)[0]


def _table(md: str, header_start: str) -> list[list[str]]:
    """The rows of the markdown table whose header line starts with ``header_start``, as cells."""
    lines = md.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(header_start))
    rows = []
    for ln in lines[i + 2 :]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip().strip("|").split("|")])
    return rows


def _one(pattern: str, text: str) -> tuple[str, ...]:
    found = re.findall(pattern, text)
    assert len(found) == 1, f"{pattern!r}: {found}"
    return found[0] if isinstance(found[0], tuple) else (found[0],)


def _static(reproduction: Path) -> tuple[str, dict[str, dict[str, float]]]:
    """The static section, and its table as {row label: {"paper"/"default"/"literal": number}}."""
    md = _section((reproduction / "report.md").read_text(), "§3.1–3.2 Static environment")
    table: dict[str, dict[str, float]] = {}
    for label, *cells in _table(md, "| | paper | default | literal |"):
        table[label] = {
            col: float(c) for col, c in zip(("paper", "default", "literal"), cells, strict=True) if re.fullmatch(NUM, c)
        }
    return md, table


def test_static_scene_and_settings_are_the_scenario_run(reproduction: Path) -> None:
    from fds_core.scenario import load_scenario

    sc = load_scenario("paper-static")
    md, _ = _static(reproduction)
    lo, hi, r, cx, cy, sx, sy, gx, gy = map(
        float,
        _one(
            rf"Scene `paper-static`: x, y in \[({NUM}), ({NUM})\], a circle of radius ({NUM}) at \(({NUM}), ({NUM})\),"
            rf" from \(({NUM}), ({NUM})\) to \(({NUM}), ({NUM})\)\.",
            md,
        ),
    )
    b, circle = sc.bounds, sc.obstacles[0]
    assert (lo, hi) == (b.xmin, b.xmax) == (b.ymin, b.ymax)
    assert (r, cx, cy) == (circle.radius, *circle.center)  # type: ignore[union-attr]
    assert (sx, sy, gx, gy) == (*sc.start, *sc.goal)
    results = json.loads((reproduction / "results.json").read_text())["§3.1–3.2 Static environment"]
    T, ratio, nodes = _one(rf"\*\*default\*\* — .*?T = ({NUM}) \(S/({NUM})\), (\d+) nodes", md)
    ran = results["default"]["runs"]["variable"]
    assert float(T) == pytest.approx(ran["T"]) and float(ratio) == pytest.approx(b.size / ran["T"])
    assert int(nodes) == len(ran["path"]) == results["default"]["settings"]["nodes"]
    support = _one(rf"rescaled to vanish ({NUM})T outside it", md)[0]
    assert float(support) == results["default"]["settings"]["support"]


def test_static_claims_hold_exactly_when_the_table_says_so(reproduction: Path) -> None:
    md, t = _static(reproduction)
    E = {k: t[f"{k}: final energy"] for k in ("λ = 0.05", "λ = 0.03", "l̂ = max(G)·1")}
    it = {k: t[f"{k}: iterations"] for k in E}
    gap = {k: t[f"{k}: min clearance"] for k in E}
    a, b, v = "λ = 0.05", "λ = 0.03", "l̂ = max(G)·1"
    for reading in ("default", "literal"):
        truth = {
            "a smaller step ends lower": E[b][reading] < E[a][reading],
            "a smaller step takes more iterations": it[b][reading] > it[a][reading],
            "the variable step ends lower than λ = 0.05": E[v][reading] < E[a][reading],
            "the variable step ends lower than λ = 0.03": E[v][reading] < E[b][reading],
            "the variable step takes fewer iterations than λ = 0.03": it[v][reading] < it[b][reading],
            "every final path avoids the obstacle": all(gap[k][reading] > 0 for k in E),
        }
        col = 1 if reading == "default" else 2
        rows = {row[0]: row[col] for row in _table(md, "| claim | default | literal |")}
        for start, holds in truth.items():
            (cell,) = [c for claim, c in rows.items() if claim.startswith(start)]
            assert cell.startswith("holds" if holds else "**fails**"), (reading, start, cell)


def test_static_prose_is_true_of_its_numbers(reproduction: Path) -> None:
    md, t = _static(reproduction)
    results = json.loads((reproduction / "results.json").read_text())["§3.1–3.2 Static environment"]
    paper_e0 = t["initial energy"]["paper"]
    # The literal (N, T) is the calibration's pair nearest the paper's initial energy, as the text says.
    n, T = _one(rf"with N = (\d+) nodes and T = ({NUM}): of the calibration below, the pair", md)
    nearest = min(results["calibration"]["best"], key=lambda c: abs(c["initial_energy"] - paper_e0))
    assert (int(n), float(T)) == (nearest["nodes"], nearest["T"])
    assert t["initial energy"]["literal"] == pytest.approx(nearest["initial_energy"], abs=5e-5)
    # "at least L/(N − 1) ... (at most W) need more than K nodes": K nodes are too few, K + 1 enough.
    L, W, K = _one(rf"at least ({NUM})/\(N − 1\).*?\(at most ({NUM})\) need more than (\d+) nodes", md)
    L_, W_, K_ = float(L), float(W), int(K)
    assert W_ == max(t[f"{k}: final energy"]["paper"] for k in ("λ = 0.05", "λ = 0.03", "l̂ = max(G)·1"))
    assert L_ / (K_ - 1) >= W_ > L_ / K_
    # "... at K + 1 nodes is X, above/below the paper's Y": the word is the comparison of X and Y.
    n2, x, word, y = _one(
        rf"literal energy at (\d+) nodes is ({NUM}), (above|below|level with) the paper's ({NUM})", md
    )
    assert int(n2) == K_ + 1 and float(y) == paper_e0
    assert word == ("above" if float(x) > float(y) else "below" if float(x) < float(y) else "level with")
    # "At N = n the floor on the final energy is F, R times the paper's lowest, P."
    n3, F, R, P = _one(
        rf"At N = (\d+) the floor on the final energy is ({NUM}), ({NUM}) times the paper's lowest, ({NUM})", md
    )
    lowest = min(t[f"{k}: final energy"]["paper"] for k in ("λ = 0.05", "λ = 0.03", "l̂ = max(G)·1"))
    assert int(n3) == int(n) and float(P) == lowest
    assert float(F) == pytest.approx(L_ / (int(n) - 1), abs=5e-4) and float(R) == pytest.approx(
        float(F) / lowest, abs=0.05
    )
    # "0.5 at d = D, inside the radius-r obstacle": inside iff D < r.
    D, where, r = _one(rf"Its circle energy is 0.5 at d = ({NUM}), (inside|outside) the radius-({NUM}) obstacle", md)
    assert where == ("inside" if float(D) < float(r) else "outside")
    # Which literal paths "pass through the obstacle" is what their clearance in the table says.
    gaps = [t[f"{k}: min clearance"]["literal"] for k in ("λ = 0.05", "λ = 0.03", "l̂ = max(G)·1")]
    if all(g < 0 for g in gaps):
        assert "all its final paths pass through the obstacle" in md
    elif not any(g < 0 for g in gaps):
        assert "every one of its final paths avoids the obstacle" in md
    # "the literal method stops after k iteration(s)": the table's literal variable-step iterations.
    k = _one(r"the literal method stops after (\d+) iteration\(s\)", md)[0]
    assert int(k) == t["l̂ = max(G)·1: iterations"]["literal"]
    # "every claim above holds" only if every default claim holds.
    claims = results["default"]["claims"]
    assert ("every claim above holds" in md) == all(c["holds"] for c in claims)
    # "Of the three runs, X ends lowest (and Y takes) the fewest iterations".
    labels = ("λ = 0.05", "λ = 0.03", "l̂ = max(G)·1")
    lowest_run = min(labels, key=lambda k: t[f"{k}: final energy"]["default"])
    fewest_run = min(labels, key=lambda k: t[f"{k}: iterations"]["default"])
    if lowest_run == fewest_run:
        assert f"Of the three runs, {lowest_run} ends lowest in the fewest iterations" in md
    else:
        assert f"Of the three runs, {lowest_run} ends lowest and {fewest_run} takes the fewest iterations" in md


def _dynamic(reproduction: Path) -> tuple[str, list[list[str]]]:
    md = _section((reproduction / "report.md").read_text(), "§3.3 Dynamic environment")
    return md, _table(md, "| step | iterations (paper) |")


def _peak_step(values: list[float]) -> int:
    return max(range(len(values)), key=lambda j: (values[j], -j)) + 1


def test_dynamic_prose_is_true_of_its_table(reproduction: Path) -> None:
    from fds_core.scenario import load_scenario

    md, rows = _dynamic(reproduction)
    d = json.loads((reproduction / "results.json").read_text())["§3.3 Dynamic environment"]
    ours_it = [int(r[2]) for r in rows]
    ours_e0 = [float(r[4]) for r in rows]
    ours_e1 = [float(r[6]) for r in rows]
    paper_it = [int(r[1]) for r in rows if r[1] != "—"]
    paper_e0 = [float(r[3]) for r in rows if r[3] != "—"]
    paper_e1 = [float(r[5]) for r in rows if r[5] != "—"]
    assert len(rows) == len(d["ours"]["steps"])
    # The scene: the scenario that ran.
    sc = load_scenario("paper-dynamic")
    ob = sc.obstacles[0]
    scene = _one(
        rf"a circle of radius ({NUM}) starting at \(({NUM}), ({NUM})\) moves \(({NUM}), ({NUM})\) per step; the robot"
        rf" goes from \(({NUM}), ({NUM})\) to \(({NUM}), ({NUM})\) at ({NUM}) per step; T = ({NUM}) .*?,"
        rf" l̂ = max\(G\)·({NUM}), (\d+) nodes, support ({NUM})·T",
        md,
    )
    assert [float(x) for x in scene] == [
        ob.radius,  # type: ignore[union-attr]
        *ob.center,  # type: ignore[union-attr]
        *ob.velocity,  # type: ignore[misc]
        *sc.start,
        *sc.goal,
        d["ours"]["robot_speed"],
        sc.planner.T,
        sc.planner.l0,
        sc.planner.nodes,
        sc.planner.support,
    ]
    # "the paper's run takes P steps, its initial energy peaking at step p; ours takes N, ours peaking at step n".
    P, p, N, n = map(
        int,
        _one(
            r"the paper's run takes (\d+) steps, its initial energy peaking at step (\d+); ours"
            r" takes (\d+), ours peaking at step (\d+)",
            md,
        ),
    )
    assert (P, p, N, n) == (len(paper_it), _peak_step(paper_e0), len(rows), _peak_step(ours_e0))
    # The peak claim's evidence is the table's, and it holds exactly when the peak is within the window.
    claims = {c["claim"]: c for c in d["claims"]}
    (peak_claim,) = [c for k, c in claims.items() if k.startswith("iterations peak")]
    top, at, crossing, ptop, pat = map(
        int,
        _one(
            r"peak (\d+) at step (\d+); the obstacle crosses the start–goal line"
            r" at step (\d+) \(paper: peak (\d+) at step (\d+)\)",
            md,
        ),
    )
    assert (top, at) == (max(ours_it), ours_it.index(max(ours_it)) + 1) and crossing == d["crossing_step"]
    assert (ptop, pat) == (max(paper_it), paper_it.index(max(paper_it)) + 1)
    window = int(_one(r"iterations peak as the obstacle crosses the path \(within (\d+) steps\)", md)[0])
    assert peak_claim["holds"] == (abs(at - crossing) <= window)
    # "k of m replanning steps end lower": the steps that took more than the fewest iterations.
    k, m = map(int, _one(r"(\d+) of (\d+) replanning steps end lower", md))
    steps = d["ours"]["steps"]
    replanned = [s for s in steps if s["iterations"] > min(x["iterations"] for x in steps)]
    assert m == len(replanned) and k == sum(s["final_energy"] < s["initial_energy"] for s in replanned)
    # Rise and fall: the claim holds iff the initial energies peak strictly inside the run, above both ends.
    (rise,) = [c for kk, c in claims.items() if kk.startswith("the initial energies rise")]
    q = _peak_step(ours_e0)
    assert rise["holds"] == (1 < q < len(ours_e0) and ours_e0[0] < max(ours_e0) and ours_e0[-1] < max(ours_e0))
    # "(ours to X, the paper's to Y)", "(ours Z the step before the goal, the paper's W at its last step)".
    X, Y = map(float, _one(rf"\(ours to ({NUM})(?: at step \d+)?, the paper's to ({NUM})\)", md))
    assert X == round(max(ours_e0), 2) and Y == round(max(paper_e0), 2)
    Z, W = map(float, _one(rf"\(ours ({NUM}) the step before the goal, the paper's ({NUM}) at its last step\)", md))
    assert Z == ours_e1[-2] and W == paper_e1[-1]
    if "like the paper's they rise" in md:
        assert rise["holds"] and 1 < _peak_step(paper_e0) < len(paper_e0)
    if "ours do not rise while the obstacle crosses" in md:
        assert not rise["holds"]
        assert f"at step {_peak_step(ours_e0)}, the paper's" in md
    # "q of our N steps are quiet ..., p of the paper's P".
    qn, qN, qp, qP = map(int, _one(r"(\d+) of our (\d+) steps are quiet .*?, (\d+) of the paper's (\d+)\.", md))
    assert (qn, qN, qp, qP) == (ours_it.count(1), len(rows), paper_it.count(1), len(paper_it))
    # "takes up to I iterations a step there (step s)".
    most, s = map(int, _one(r"takes up to (\d+) iterations a step there \(step (\d+)\)", md))
    assert (most, s) == (max(ours_it), ours_it.index(max(ours_it)) + 1)
    # "... T in all (the paper's U)": the iterations summed over the table's columns.
    total, paper_total = map(int, _one(r"(\d+) in all \(the paper's (\d+)\)", md))
    assert (total, paper_total) == (sum(ours_it), sum(paper_it))
    # The other reading of the obstacle's motion is run on the same scene and reported as it ran.
    other = d["other_reading"]
    n_other, it_other = map(
        int, _one(r"the same scene (?:reaches|does not reach) the goal in (\d+) steps and (\d+)", md)
    )
    assert (n_other, it_other) == (other["steps"], other["iterations"])
    if other["planned"] < other["steps"]:  # prediction walks on where a path it has is clear ahead
        planned, of = map(int, _one(r"it plans at (\d+) of its (\d+) steps", md))
        assert (planned, of) == (other["planned"], other["steps"])


def test_dynamic_section_follows_the_scenario_it_is_given(tmp_path: Path) -> None:
    """Another robot speed and node count: the report says them, and none of paper-dynamic's own."""
    pytest.importorskip("matplotlib", reason="the report extra (matplotlib) draws the figures")
    from fds_core.reproduce import dynamic_section
    from fds_core.scenario import load_scenario, revalidate

    data = load_scenario("paper-dynamic").model_dump()
    data["simulation"]["robot_speed"] = 0.25
    data["planner"]["nodes"] = 24
    data["name"] = "faster"
    s = dynamic_section(tmp_path, None, revalidate(data))
    assert "Scene `faster`:" in s.markdown
    assert "at 0.25 per step;" in s.markdown and ", 24 nodes," in s.markdown
    assert "0.16" not in s.markdown.split("\n", 1)[0] and "40 nodes" not in s.markdown
    n = len(s.results["ours"]["steps"])
    assert f"ours takes {n}," in s.markdown and f"in {n} steps" in s.markdown
