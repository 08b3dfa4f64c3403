"""``fds bench``: how fast the planners converge, measured, never asserted.

Every figure is a median over repeats taken in one run, so ratios between
planners are fair on a shared, noisy machine.  Cases: ``paper-static`` with
the paper's three settings, and a generated 30-obstacle, 200-node scene.
For each: the default FDS planner, the literal reference loop on the same
energy (skipped where it would take more than ~30 s), and gradient descent
(the paper's refs. [6, 7]).  ``app.bench`` adds the visualiser's figures.
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import partial
from typing import Any

from .gradient import gradient_plan
from .reference import reference_plan
from .scenario import Scenario, load_scenario
from .scenes import random_scene
from .search import PlanResult, plan

Progress = Callable[[str], None] | None
REFERENCE_BUDGET_S = 30.0


@dataclass
class Run:
    case: str
    planner: str
    median_ms: float
    repeats: int
    iterations: int
    ms_per_iteration: float
    final_energy: float
    collision_free: bool


def timed(
    fn: Callable[[], PlanResult], min_total_s: float = 0.5, max_repeats: int = 7
) -> tuple[PlanResult, list[float]]:
    """Run ``fn`` until ``min_total_s`` has passed (at least once, at most ``max_repeats``); planning ms each."""
    times: list[float] = []
    result = fn()
    times.append(result.elapsed_ms)
    while sum(times) / 1000 < min_total_s and len(times) < max_repeats:
        result = fn()
        times.append(result.elapsed_ms)
    return result, times


def _run(case: str, name: str, fn: Callable[[], PlanResult], **kw: Any) -> Run:
    r, times = timed(fn, **kw)
    med = statistics.median(times)
    return Run(case, name, med, len(times), r.iterations, med / max(r.iterations, 1), r.final_energy, r.collision_free)


def cases() -> list[tuple[str, Scenario]]:
    ps = load_scenario("paper-static")
    return [
        ("paper-static λ=0.05", ps.with_planner(step_mode="fixed", step=0.05)),
        ("paper-static λ=0.03", ps.with_planner(step_mode="fixed", step=0.03)),
        ("paper-static l̂=max(G)·1", ps.with_planner(step_mode="variable", l0=1.0)),
        ("30 obstacles, 200 nodes", random_scene(30, 200)),
    ]


def reference_settings(sc: Scenario) -> Scenario:
    """The default planner's energy with the literal loop's own rules (sequential, no additions)."""
    return sc.with_planner(order="sequential", tolerance=0.0, adaptive_step=False, symmetry_break=False, continuation=0)


def planner_runs(progress: Progress = None) -> list[Run]:
    runs: list[Run] = []
    for case, sc in cases():
        _say(progress, f"bench: {case}: fds")
        fds = _run(case, "fds", partial(plan, sc))
        runs.append(fds)
        _say(progress, f"bench: {case}: gradient descent")
        runs.append(_run(case, "gradient", partial(gradient_plan, sc)))
        ref_sc = reference_settings(sc)
        # The literal loop evaluates the whole path per candidate: estimate before committing to it.
        probe = reference_plan(ref_sc.with_planner(max_iterations=1))
        estimate_s = probe.elapsed_ms / 1000 * max(fds.iterations, 1)
        if estimate_s > REFERENCE_BUDGET_S:
            _say(progress, f"bench: {case}: reference skipped (estimated {estimate_s:.0f} s)")
            continue
        _say(progress, f"bench: {case}: reference (literal loop, ~{estimate_s:.1f} s)")
        runs.append(_run(case, "reference", partial(reference_plan, ref_sc), min_total_s=0.0, max_repeats=1))
    return runs


def _say(progress: Progress, msg: str) -> None:
    if progress is not None:
        progress(msg)


def table(runs: list[Run]) -> str:
    head = "| case | planner | median ms | repeats | iterations | ms / iteration | final energy | collision-free |"
    lines = [head, "| --- | --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in runs:
        lines.append(
            f"| {r.case} | {r.planner} | {r.median_ms:.1f} | {r.repeats} | {r.iterations} | {r.ms_per_iteration:.3f}"
            f" | {r.final_energy:.4f} | {'yes' if r.collision_free else 'no'} |"
        )
    ratios = speed_ratios(runs)
    if ratios:
        lines += ["", "| case | reference ms / fds ms |", "| --- | ---: |"]
        lines += [f"| {case} | {ratio:.1f}× |" for case, ratio in ratios.items()]
    return "\n".join(lines)


def speed_ratios(runs: list[Run]) -> dict[str, float]:
    out: dict[str, float] = {}
    for r in runs:
        if r.planner == "reference":
            fds = next(x for x in runs if x.case == r.case and x.planner == "fds")
            out[r.case] = r.median_ms / fds.median_ms
    return out


def run(progress: Progress = None) -> dict[str, Any]:
    runs = planner_runs(progress)
    return {
        "machine": {"python": sys.version.split()[0], "time": time.strftime("%Y-%m-%d %H:%M:%S")},
        "planner": [asdict(r) for r in runs],
        "speed_ratio_reference_over_fds": speed_ratios(runs),
        "markdown": table(runs),
    }
