"""§3.3 of the paper: the dynamic environment (Table 1, Fig. 6), the paper's claims checked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..dynamics import simulate
from ..scenario import Circle, Scenario, load_scenario
from ..text import Progress
from ..text import say as _say
from .common import PAPER_TABLE1, Section, _cross, _fmt, _paper_steps, _pt
from .figures import draw_dynamic_figures


def _crossing_step(sc: Scenario, result: Any) -> int:
    """The step after which the obstacle's centre is nearest the straight start–goal line."""
    a, b = np.array(sc.start, dtype=np.float64), np.array(sc.goal, dtype=np.float64)
    d = (b - a) / np.linalg.norm(b - a)
    dist = [abs(_cross(d, np.array(st.obstacle_centers[0]) - a)) for st in result.steps]
    return int(np.argmin(dist)) + 1


def _peak(values: list[Any]) -> tuple[int, Any]:
    """The 1-based step of the largest value, and the value (the first, on a tie)."""
    i = max(range(len(values)), key=lambda j: (values[j], -j))
    return i + 1, values[i]


def _rise_and_fall(energies: list[float]) -> bool:
    """Rises to a peak strictly inside the run and falls after it: first and last both below the peak."""
    k, top = _peak(energies)
    return 1 < k < len(energies) and energies[0] < top and energies[-1] < top


def _edge_distance(sc: Scenario, p: list[float]) -> float:
    b = sc.bounds
    return min(p[0] - b.xmin, b.xmax - p[0], p[1] - b.ymin, b.ymax - p[1])


def _dynamic_scene(sc: Scenario, robot_speed: float) -> str:
    """The §3.3 scene, read from the scenario: its map, each obstacle's motion, the robot, the planner."""
    pl = sc.planner
    obs = []
    for ob in sc.obstacles:
        what = f"a circle of radius {ob.radius:g}" if isinstance(ob, Circle) else f"a {ob.type}"
        start = _pt(ob.reference_point())
        v = getattr(ob, "velocity", None)
        obs.append(f"{what} starting at {start} moves {_pt(v)} per step" if v and any(v) else f"{what} at {start}")
    units = " (the paper's raw units)" if pl.energy_units == "raw" else " (map units)"
    step = f"l̂ = max(G)·{pl.l0:g}" if pl.step_mode == "variable" else f"λ = {pl.step:g}"
    support = "no support cut-off" if pl.support is None else f"support {pl.support:g}·T"
    b = sc.bounds
    return (
        f"x in [{b.xmin:g}, {b.xmax:g}], y in [{b.ymin:g}, {b.ymax:g}]; {'; '.join(obs)}; the robot goes from"
        f" {_pt(sc.start)} to {_pt(sc.goal)} at {robot_speed:g} per step; T = {pl.T:g}{units},"
        f" {step}, {pl.nodes} nodes, {support}"
    )


def dynamic_section(out: Path, progress: Progress = None, sc: Scenario | None = None) -> Section:
    """§3.3 on ``paper-dynamic`` (or ``sc``): Table 1 paper vs ours, snapshots, the paper's claims checked."""
    sc = load_scenario("paper-dynamic") if sc is None else sc
    _say(progress, f"§3.3: simulating {sc.name}")
    r = simulate(sc)
    other = _other_reading(sc)
    _say(progress, f"§3.3: simulating {sc.name}, " + ("predicted" if other.simulation.predict else "positions now"))
    r_other = simulate(other)
    steps = r.steps
    P = PAPER_TABLE1
    n_paper = _paper_steps()
    crossing = _crossing_step(sc, r)
    initial = [st.initial_energy for st in steps]
    claims = dynamic_claims(r, crossing)
    figures = draw_dynamic_figures(out, sc, r, crossing)
    paper_e_step, _ = _peak(P["initial_energy"])
    lines = [
        f"Scene `{sc.name}`: {_dynamic_scene(sc, r.robot_speed)}. The paper gives neither the robot's speed nor"
        f" the obstacle's: at its own the paper's run takes {n_paper} steps, its initial energy peaking at step"
        f" {paper_e_step}; ours takes {len(steps)}, ours peaking at step {_peak(initial)[0]}.",
        "Each step the robot replans warm-started from the rest of its previous plan, moves, and the obstacle"
        " moves; safety is checked with exact geometry swept over the step. The plan sees the obstacle "
        + _reading(sc)
        + ".",
        "",
        "| step | iterations (paper) | iterations (ours) | initial E (paper) | initial E (ours) |"
        " final E (paper) | final E (ours) | robot | clearance |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for i, st in enumerate(steps):
        pi = P["iterations"][i] if i < n_paper else None
        pe0 = P["initial_energy"][i] if i < n_paper else None
        pe1 = P["final_energy"][i] if i < n_paper else None
        lines.append(
            f"| {st.step} | {pi if pi is not None else '—'} | {st.iterations} | {_fmt(pe0)} | {st.initial_energy:.4f}"
            f" | {_fmt(pe1)} | {st.final_energy:.4f} | ({st.robot[0]:.3f}, {st.robot[1]:.3f}) | {st.clearance:.4f} |"
        )
    lines += [
        "",
        "### The paper's claims, one by one",
        "",
        "| claim | ours |",
        "| --- | --- |",
        *[f"| {c['claim']} | {'holds' if c['holds'] else '**fails**'} ({c['evidence']}) |" for c in claims],
        "",
        _dynamic_story(sc, r, crossing),
        "",
        "### What still differs from the paper",
        "",
        *_differences(sc, r, crossing),
        "",
        _other_sentence(other, r_other),
        "",
    ]
    lines += [f"![{Path(f).stem}]({f})" for f in figures]
    results = {
        "paper": P,
        "ours": r.summary(),
        "crossing_step": crossing,
        "claims": claims,
        "other_reading": {"predict": other.simulation.predict, **_run_figures(r_other)},
    }
    return Section("§3.3 Dynamic environment", "\n".join(lines), results, figures)


def dynamic_claims(r: Any, crossing: int) -> list[dict[str, Any]]:
    """The paper's claims of §3.3, each checked on the run ``r`` (the obstacle crossing at step ``crossing``)."""
    steps = r.steps
    P = PAPER_TABLE1
    n_paper = _paper_steps()
    peak = max(steps, key=lambda st: st.iterations)
    paper_peak_step, paper_peak = _peak(P["iterations"])
    replanned = [st for st in steps if st.iterations > min(x.iterations for x in steps)]
    initial = [st.initial_energy for st in steps]
    claims = [
        {
            "claim": "the robot never touches the obstacle (exact, swept between steps)",
            "holds": bool(all(st.safe for st in steps) and r.min_clearance > 0),
            "evidence": f"min clearance {r.min_clearance:.4f} over {len(steps)} steps, {r.waits} wait(s)",
        },
        {
            "claim": f"iterations peak as the obstacle crosses the path (within {PEAK_WINDOW} steps)",
            "holds": bool(abs(peak.step - crossing) <= PEAK_WINDOW),
            "evidence": f"peak {peak.iterations} at step {peak.step}; the obstacle crosses the start–goal line"
            f" at step {crossing} (paper: peak {paper_peak} at step {paper_peak_step})",
        },
        {
            "claim": "the energy falls at the critical moments (every step that replans)",
            "holds": bool(replanned and all(st.final_energy < st.initial_energy for st in replanned)),
            "evidence": f"{sum(st.final_energy < st.initial_energy for st in replanned)} of {len(replanned)}"
            f" replanning steps end lower",
        },
        {
            "claim": "the initial energies rise while the obstacle crosses and fall once it has passed",
            "holds": _rise_and_fall(initial),
            "evidence": f"{initial[0]:.4f} at step 1, {max(initial):.4f} at step {_peak(initial)[0]},"
            f" {initial[-1]:.4f} at step {len(steps)}",
        },
        {
            "claim": "the robot reaches the goal",
            "holds": bool(r.reached_goal),
            "evidence": f"in {len(steps)} steps (paper: {n_paper})",
        },
    ]
    return claims


#: How many steps from the crossing the iterations' peak may lie and still count as "at the crossing".
PEAK_WINDOW = 4


def _dynamic_story(sc: Scenario, r: Any, crossing: int) -> str:
    """The paragraph after the claims: the energies against the paper's, and where ours differ, each
    number from the run or from the paper's table and each comparison worded from them."""
    steps = r.steps
    P = PAPER_TABLE1
    paper_top = max(P["initial_energy"])
    paper_end = next(e for e in reversed(P["final_energy"]) if e is not None)
    top = max(st.initial_energy for st in steps)
    end_e = steps[-2].final_energy if len(steps) > 1 else steps[-1].final_energy
    quiet = sum(st.iterations == 1 for st in steps)
    paper_quiet = sum(i == 1 for i in P["iterations"])
    initial = [st.initial_energy for st in steps]
    both = "like the paper's they" if _rise_and_fall(initial) and _rise_and_fall(P["initial_energy"]) else "they"
    peak = max(steps, key=lambda st: st.iterations)
    # Which side of the obstacle the robot passes, against the way the obstacle heads, at the crossing.
    a, b = np.array(sc.start, dtype=np.float64), np.array(sc.goal, dtype=np.float64)
    d = (b - a) / np.linalg.norm(b - a)
    at = steps[crossing - 1]
    side = _cross(d, np.array(at.robot) - np.array(at.obstacle_centers[0]))
    v = getattr(sc.obstacles[0], "velocity", None) or [0.0, 0.0]
    heading = _cross(d, np.array(v, dtype=np.float64))
    same_way = side * heading > 0
    # How near the map's edge the robot comes away from the start and the goal (which may lie on it).
    away = [
        st
        for st in steps
        if min(np.linalg.norm(np.array(st.robot) - a), np.linalg.norm(np.array(st.robot) - b)) > 2 * r.robot_speed
    ]
    edge = min(away, key=lambda st: _edge_distance(sc, st.robot), default=None)
    gap = None if edge is None else _edge_distance(sc, edge.robot)
    if edge is None or gap is None:
        where = ""
    elif gap <= 0.005 * sc.bounds.size:
        where = f" and is pressed against the map's edge (step {edge.step})"
    else:
        where = f" and comes within {gap:.3f} of the map's edge (step {edge.step})"
    pl = sc.planner
    step = f"l̂ = max(G)·{pl.l0:g}" if pl.step_mode == "variable" else f"λ = {pl.step:g}"
    return (
        "Energies are in our reading (eq. (7) in map units against the segments' summed collision energy,"
        " weight 1, and no floor: each obstacle's energy is 0 beyond its support), so "
        + (
            f"{both} rise while the obstacle crosses (ours to {top:.2f}, the paper's to {paper_top:.2f}) and fall"
            if _rise_and_fall(initial)
            else "ours do not rise while the obstacle crosses as the paper's do: the path energy of the plan that"
            f" is left, shrinking step by step, outweighs the collision energy (ours to {top:.2f} at step"
            f" {_peak(initial)[0]}, the paper's to {paper_top:.2f}); both fall"
        )
        + f" once it has passed (ours {end_e:.4f} the step before the goal, the paper's {paper_end:.4f} at its"
        f" last step). {quiet} of our {len(steps)} steps are quiet (one iteration: the first moves nothing and"
        f" ends the run), {paper_quiet} of the paper's {len(P['iterations'])}. At the crossing"
        " the robot passes the obstacle on the side "
        + ("the obstacle heads for" if same_way else "away from the obstacle's heading")
        + where
        + f"; with the step {step} it takes up to {peak.iterations} iterations a step there (step {peak.step}),"
        f" {sum(st.iterations for st in steps)} in all (the paper's {sum(P['iterations'])})."
    )


def _reading(sc: Scenario) -> str:
    if sc.simulation.predict:
        return "where it will be when the robot reaches each part of the path (prediction)"
    return "where it is at the moment of planning, as the paper's does"


def _other_reading(sc: Scenario) -> Scenario:
    """The scenario with the other reading of the obstacle's motion (prediction on or off)."""
    other = "time" if not sc.simulation.predict else False
    return sc.model_copy(update={"simulation": sc.simulation.model_copy(update={"predict": other})})


def _run_figures(r: Any) -> dict[str, Any]:
    return {
        "steps": len(r.steps),
        "iterations": sum(st.iterations for st in r.steps),
        "reached_goal": bool(r.reached_goal),
        "collision_free": bool(all(st.safe for st in r.steps)),
        "min_clearance": float(r.min_clearance),
        "planned": sum(st.planned for st in r.steps),
    }


def _other_sentence(other: Scenario, r: Any) -> str:
    f = _run_figures(r)
    how = "With prediction" if other.simulation.predict else "Planning against the obstacle where it is now"
    end = "reaches the goal" if f["reached_goal"] else "does not reach the goal"
    safe = "never touching the obstacle" if f["collision_free"] else "**touching the obstacle**"
    return (
        f"{how} (`simulation.predict: {json.dumps(other.simulation.predict)}`) the same scene {end} in"
        f" {f['steps']} steps and {f['iterations']} iterations in all, {safe} (min clearance"
        f" {f['min_clearance']:.4f})"
        + (
            f"; it plans at {f['planned']} of its {f['steps']} steps and walks on along a path it has, found"
            " clear of the obstacle where it will be, at the others."
            if f["planned"] < f["steps"]
            else "."
        )
    )


def _differences(sc: Scenario, r: Any, crossing: int) -> list[str]:
    """What still differs from the paper's Table 1, each item worded from the run's numbers and the paper's."""
    steps = r.steps
    P = PAPER_TABLE1
    ours_it = [st.iterations for st in steps]
    first = next((st.step for st in steps if st.iterations > 1), None)
    paper_first = next(i + 1 for i, n in enumerate(P["iterations"]) if n > 1)
    peak_step, peak = _peak(ours_it)
    paper_peak_step, paper_peak = _peak(P["iterations"])
    ratio = steps[0].initial_energy / P["initial_energy"][0]
    units = (
        "the energy's map units (eq. (7) over a tenth of the map's side squared)"
        if sc.planner.energy_units == "map"
        else "the scenario's raw coordinates"
    )
    n_paper = _paper_steps()
    count = (
        "as many steps as"
        if len(steps) == n_paper
        else ("more steps than" if len(steps) > n_paper else "fewer steps than")
    )
    items = [
        f"* **Energies.** Ours are in {units}; the paper gives neither its units nor its node count. At step 1"
        f" ours is {ratio:.3g} times the paper's ({steps[0].initial_energy:.4f} against"
        f" {P['initial_energy'][0]:g}): the shapes compare, the values do not.",
        "* **When replanning starts.** "
        + (
            f"Ours first replans at step {first}, the paper's at step {paper_first}: the paper gives neither the"
            " obstacle's speed nor the robot's, and its obstacle's energy reaches the path sooner."
            if first is not None
            else "Ours never replans."
        ),
        f"* **The peak.** Ours is {peak} iterations at step {peak_step} (the obstacle crosses the start–goal line"
        f" at step {crossing}), the paper's {paper_peak} at step {paper_peak_step};"
        f" in all ours takes {sum(ours_it)} iterations, the paper's {sum(P['iterations'])}.",
        "* **The initial energies' shape.** "
        + (
            "Like the paper's, ours rise while the obstacle crosses and fall once it has passed."
            if _rise_and_fall([st.initial_energy for st in steps])
            else "The paper's rise while the obstacle crosses; ours fall from the first step, the path term of"
            " the shrinking plan (in map units) outweighing the collision term: the claim above fails."
        ),
        f"* **Steps.** Ours takes {len(steps)}, {count} the paper's {n_paper}, with a min clearance of"
        f" {r.min_clearance:.4f} (exact, swept).",
    ]
    return items
