"""``fds bench``'s planners part: how fast the planners converge, measured, never asserted.

Every figure is a median over repeats taken in one run, so ratios between planners are fair on a shared,
noisy machine.  Three groups of runs (:attr:`Run.group`):

* ``"cases"``: ``paper-static`` with the paper's three settings (λ = 0.05, λ = 0.03, l̂ = max(G)·1) and a
  generated 30-obstacle, 200-node scene: the default FDS planner; the literal reference loop on the same
  energy (extrapolated where it would take more than ~30 s) and the speed ratio; the other energy planners
  of the registry (gradient descent, the paper's refs. [6, 7]); and the optimum
  (:func:`fds_core.optimum.optimum`, L-BFGS-B with the analytic gradient) for the quality ratios;
* ``"sweep"``: ``N`` nodes x ``M`` obstacles (circles and rectangles, alternating, fixed seed): FDS, the
  reference where it is cheap (estimated under :data:`SWEEP_REFERENCE_BUDGET_S`), and the exponents of the
  cost per iteration fitted in ``N`` and in ``M``;
* ``"cutoff"``: the sweep's largest ``N`` once more with the cutoff (``PlannerSettings.cutoff``).

The figures and tables: :mod:`fds_core.bench.speed_tables`.
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from ..energy import EnergyField
from ..optimum import optimum
from ..planners import REGISTRY
from ..result import PlanResult
from ..scenario import Scenario, load_scenario
from ..scenes import random_scene
from ..search import initial_path
from ..text import Progress
from ..text import say as _say
from .common import Bar, kernel_name, warm_up
from .speed_tables import Run, compared, figures

REFERENCE_BUDGET_S = 30.0
SWEEP_REFERENCE_BUDGET_S = 4.0
SWEEP_N = (50, 100, 200, 400, 800, 1600)
SWEEP_M = (1, 10, 30, 100)
#: The cutoff the sweep's extra rows use (a multiple of T; see fds_core.kernel).
BENCH_CUTOFF = 12.0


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


#: The planner under test; the others of fds_core.planners run beside it.
_FDS = REGISTRY["fds"]


def _describe(case: str, group: str, sc: Scenario) -> dict[str, Any]:
    """The fields of a :class:`Run` that say what was run."""
    p = sc.planner
    return {
        "case": case,
        "nodes": p.nodes,
        "obstacles": len(sc.obstacles),
        "group": group,
        "scene": sc.name,
        "step_mode": p.step_mode,
        "cutoff": p.cutoff,
    }


def _run(case: str, group: str, name: str, sc: Scenario, fn: Callable[[], PlanResult], **kw: Any) -> Run:
    r, times = timed(fn, **kw)
    med = statistics.median(times)
    return Run(
        planner=name,
        median_ms=med,
        repeats=len(times),
        iterations=r.iterations,
        ms_per_iteration=med / max(r.iterations, 1),
        final_energy=r.final_energy,
        collision_free=r.collision_free,
        times_ms=[round(t, 4) for t in times],
        min_ms=min(times),
        moved=sum(h.moved for h in r.history),
        **_describe(case, group, sc),
    )


def cases() -> list[tuple[str, Scenario]]:
    ps = load_scenario("paper-static")
    return [
        ("paper-static λ=0.05", ps.with_planner(step_mode="fixed", step=0.05)),
        ("paper-static λ=0.03", ps.with_planner(step_mode="fixed", step=0.03)),
        ("paper-static l̂=max(G)·1", ps.with_planner(step_mode="variable", l0=1.0)),
        ("30 obstacles, 200 nodes", random_scene(30, 200)),
    ]


def sweep_cases(ns: Sequence[int] = SWEEP_N, ms: Sequence[int] = SWEEP_M) -> list[tuple[str, Scenario]]:
    return [(f"N={n}, M={m}", random_scene(m, n)) for m in ms for n in ns]


#: The obstacle counts, node count and samples per segment (``None``: automatic) of :func:`obstacle_scaling`.
SCALING_M = (20, 200)
SCALING_NODES = 40
SCALING_SAMPLES = (8, None)


def obstacle_scaling(rounds: int = 9) -> dict[str, Any]:
    """What an iteration costs at ``SCALING_NODES`` nodes among 20 and among 200 obstacles (the same map
    coverage, :func:`~fds_core.scenes.random_scene`): one level, a fixed step, no global stage, so that every
    run times the sweep itself; the scenes interleaved round by round, medians of ms per iteration.

    With the samples per segment held (8) the ratio is the sweep's own growth with the obstacle count; with the
    automatic samples it also pays for the samples that thinner obstacles need (spaced at most half the
    thinnest one's width, :meth:`fds_core.energy.EnergyField._auto_samples`)."""
    settings = {"multilevel": False, "global_stage": False, "step_mode": "fixed", "step": 0.02}
    scenes = {
        (m, samples): random_scene(m, SCALING_NODES).with_planner(
            **settings, tolerance=0.0, max_iterations=40, segment_samples=samples
        )
        for samples in SCALING_SAMPLES
        for m in SCALING_M
    }
    per_it: dict[tuple[int, int | None], list[float]] = {k: [] for k in scenes}
    samples_used: dict[tuple[int, int | None], int] = {}
    for k, sc in scenes.items():
        _FDS.plan(sc)  # warm: the kernel's scratch for this size
        samples_used[k] = EnergyField(sc).samples
    for _ in range(rounds):
        for k, sc in scenes.items():
            r = _FDS.plan(sc)
            per_it[k].append(r.elapsed_ms / max(r.iterations, 1))
    rows = []
    for samples in SCALING_SAMPLES:
        med = {m: statistics.median(per_it[(m, samples)]) for m in SCALING_M}
        rows.append(
            {
                "samples": "automatic" if samples is None else samples,
                "samples_used": {m: samples_used[(m, samples)] for m in SCALING_M},
                "ms_per_iteration": med,
                "ratio": med[SCALING_M[-1]] / med[SCALING_M[0]],
            }
        )
    return {"nodes": SCALING_NODES, "obstacles": list(SCALING_M), "rounds": rounds, "rows": rows}


def reference_settings(sc: Scenario) -> Scenario:
    """The default planner's energy with the literal loop's own rules (sequential, no additions)."""
    return sc.with_planner(
        order="sequential",
        tolerance=0.0,
        adaptive_step=False,
        symmetry_break=False,
        multilevel=False,
        global_stage=False,
    )


def _reference(case: str, group: str, sc: Scenario, fds: Run, budget_s: float, progress: Progress) -> Run:
    """The literal loop on ``sc``'s energy: run out when its estimate fits ``budget_s``, else extrapolated."""
    ref_sc = reference_settings(sc)
    # The literal loop evaluates the whole path five times per node.  Time one evaluation first; where even
    # one iteration would be long, extrapolate from that, else time the loop's first iteration.
    f = EnergyField(ref_sc)
    path = initial_path(f, ref_sc.planner.nodes)
    t0 = time.perf_counter()
    for _ in range(3):
        f.total(path)
    per_it = (time.perf_counter() - t0) / 3 * 1000 * 5 * max(ref_sc.planner.nodes - 2, 1)
    if per_it / 1000 < min(budget_s, 2.0):
        probe = REGISTRY["reference"].plan(ref_sc.with_planner(max_iterations=1))
        per_it = probe.elapsed_ms / max(probe.iterations, 1)
    estimate_s = per_it / 1000 * max(fds.iterations, 1)
    if estimate_s > budget_s:
        _say(progress, f"{case}: reference extrapolated (~{estimate_s:.0f} s to run out)")
        ms = per_it * max(fds.iterations, 1)
        its = fds.iterations
        return Run(
            planner="reference",
            median_ms=ms,
            repeats=1,
            iterations=its,
            ms_per_iteration=per_it,
            final_energy=float("nan"),
            collision_free=False,
            estimated=True,
            **_describe(case, group, ref_sc),
        )
    _say(progress, f"{case}: reference (literal loop, ~{estimate_s:.1f} s)")
    plan = partial(REGISTRY["reference"].plan, ref_sc)
    return _run(case, group, "reference", ref_sc, plan, min_total_s=0.0, max_repeats=1)


def _main_case(case: str, sc: Scenario, say: Progress) -> tuple[list[Run], dict[str, Any] | None]:
    """One of :func:`cases`: FDS, the other energy planners, the literal loop and the optimum."""
    _say(say, f"{case}: fds")
    fds = _run(case, "cases", "fds", sc, partial(_FDS.plan, sc), min_total_s=0.5, max_repeats=15)
    runs = [fds]
    for spec in compared():
        _say(say, f"{case}: {spec.label}")
        runs.append(_run(case, "cases", spec.name, sc, partial(spec.plan, sc), min_total_s=0.3, max_repeats=3))
    runs.append(_reference(case, "cases", sc, fds, REFERENCE_BUDGET_S, say))
    _say(say, f"{case}: L-BFGS optimum")
    return runs, optimum(sc)


def run(
    progress: Progress = None,
    sweep_n: Sequence[int] = SWEEP_N,
    sweep_m: Sequence[int] = SWEEP_M,
    main_cases: Sequence[tuple[str, Scenario]] | None = None,
) -> dict[str, Any]:
    """Every measurement; the JSON object ``fds bench --json`` prints under ``"planner"``."""
    main = list(cases() if main_cases is None else main_cases)
    sweep = sweep_cases(sweep_n, sweep_m)
    big_n = max(sweep_n) if sweep_n else 0
    cut_cases = [(f"N={big_n}, M={m}, cutoff={BENCH_CUTOFF:g}", random_scene(m, big_n)) for m in sweep_m]
    bar = Bar(len(main) + len(sweep) + len(cut_cases) + 2) if progress is not None else None
    say: Progress = bar if bar is not None else None
    compile_s = warm_up(bar)
    runs: list[Run] = []
    optima: dict[str, Any] = {}
    for case, sc in main:
        found, opt = _main_case(case, sc, say)
        runs += found
        if opt is not None:
            optima[case] = opt
        _step(bar, case)
    for case, sc in sweep:
        _say(say, f"sweep {case}")
        fds = _run(case, "sweep", "fds", sc, partial(_FDS.plan, sc), min_total_s=0.3, max_repeats=5)
        runs += [fds, _reference(case, "sweep", sc, fds, SWEEP_REFERENCE_BUDGET_S, say)]
        _step(bar, case)
    for case, sc in cut_cases:
        _say(say, f"sweep {case}")
        cut_sc = sc.with_planner(cutoff=BENCH_CUTOFF)
        plan = partial(_FDS.plan, cut_sc)
        runs.append(_run(case, "cutoff", "fds+cutoff", cut_sc, plan, min_total_s=0.3, max_repeats=3))
        _step(bar, case)
    _say(say, "cost per iteration among 20 and 200 obstacles")
    scaling = obstacle_scaling()
    _step(bar, "obstacle scaling")
    if bar is not None:
        bar.close()
    machine = {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "kernel": kernel_name(),
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    return figures(runs, optima, scaling, BENCH_CUTOFF, {"machine": machine, "kernel_compile_s": compile_s})


def _step(bar: Bar | None, message: str) -> None:
    if bar is not None:
        bar.step(message)
