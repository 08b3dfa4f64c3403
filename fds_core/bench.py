"""``fds bench``: how fast the planners converge, measured, never asserted.

Every figure is a median over repeats taken in one run, so ratios between
planners are fair on a shared, noisy machine.  Cases:

* ``paper-static`` with the paper's three settings (λ = 0.05, λ = 0.03,
  l̂ = max(G)·1) and a generated 30-obstacle, 200-node scene: the default
  FDS planner; the literal reference loop on the same energy (skipped where
  it would take more than ~30 s) and the speed ratio; gradient descent on
  the same energy (the paper's refs. [6, 7]); and the optimum, scipy's
  L-BFGS-B with the analytic gradient (:func:`energy_gradient`) from the
  same start, for the quality ratios final energy / optimum;
* a sweep over ``N`` nodes x ``M`` obstacles (circles and rectangles,
  alternating, fixed seed): the FDS planner, the reference where it is cheap
  (estimated under :data:`SWEEP_REFERENCE_BUDGET_S`), and the exponents of
  the cost per iteration fitted in ``N`` and in ``M``; the largest ``N`` once
  more with the cutoff (``PlannerSettings.cutoff``) to show what it saves.

``app.bench`` adds the visualiser's figures (replan latency, frames per
second, memory per session).
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from . import backend, kernel
from .energy import EnergyField
from .geometry import Array
from .planners import REGISTRY, PlannerSpec, available
from .result import PlanResult
from .scenario import Scenario, load_scenario
from .scenes import random_scene
from .search import initial_path
from .text import Progress
from .text import fmt as _fmt
from .text import say as _say

REFERENCE_BUDGET_S = 30.0
SWEEP_REFERENCE_BUDGET_S = 4.0
SWEEP_N = (50, 100, 200, 400, 800, 1600)
SWEEP_M = (1, 10, 30, 100)
#: The cutoff the sweep's extra rows use (a multiple of T; see fds_core.kernel).
BENCH_CUTOFF = 12.0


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
    nodes: int = 0
    obstacles: int = 0
    estimated: bool = False  # the reference's time extrapolated from its first iterations (it was not run out)
    times_ms: list[float] = field(default_factory=list)
    min_ms: float = 0.0
    moved: int = 0  # node moves over the whole run (0: the path never left its start)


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


def compared() -> list[PlannerSpec]:
    """The energy planners that run beside FDS on its energy (its main cases, the optimum's ratios): every
    one of :mod:`fds_core.planners` but FDS, OMPL's (``--peers``) and the literal loop, which
    :func:`_reference` runs on a time budget as the baseline."""
    return [p for p in available() if not p.ompl and p.name not in ("fds", "reference")]


def _run(case: str, name: str, sc: Scenario, fn: Callable[[], PlanResult], **kw: Any) -> Run:
    r, times = timed(fn, **kw)
    med = statistics.median(times)
    return Run(
        case,
        name,
        med,
        len(times),
        r.iterations,
        med / max(r.iterations, 1),
        r.final_energy,
        r.collision_free,
        nodes=sc.planner.nodes,
        obstacles=len(sc.obstacles),
        times_ms=[round(t, 4) for t in times],
        min_ms=min(times),
        moved=sum(h.moved for h in r.history),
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


def _reference(case: str, sc: Scenario, fds: Run, budget_s: float, progress: Progress) -> Run:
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
        n, m = sc.planner.nodes, len(sc.obstacles)
        return Run(case, "reference", ms, 1, fds.iterations, per_it, float("nan"), False, n, m, estimated=True)
    _say(progress, f"{case}: reference (literal loop, ~{estimate_s:.1f} s)")
    return _run(case, "reference", sc, partial(REGISTRY["reference"].plan, ref_sc), min_total_s=0.0, max_repeats=1)


# -- the optimum: L-BFGS on the same energy, with its analytic gradient ------------------------------------


def energy_gradient(f: EnergyField, path: Array) -> tuple[float, Array]:
    """The total energy of ``path`` and its gradient with respect to every node: (float, (n, 2)).

    Analytic: eq. (7)'s springs, and the collision energy's samples (line: each sample's density gradient
    shared between its segment's two ends by its position ``t``; mean and sum: at the counted nodes).
    """
    s = f.settings
    n = len(path)
    coef = f.path_coefficient(n)
    dp = np.diff(path, axis=0)
    L = coef * float((dp**2).sum())
    grad = np.zeros_like(path)
    grad[:-1] -= 2 * coef * dp
    grad[1:] += 2 * coef * dp
    C = 0.0
    if f.shapes.count and n >= 2:
        w = s.collision_weight
        if f.sampled:
            m = f.samples
            t = (np.arange(m) + 0.5) / m
            A, B = path[:-1], path[1:]
            pts = (A[:, None, :] + t[None, :, None] * (B - A)[:, None, :]).reshape(-1, 2)
            dens, g = f.density_gradient(pts)
            scale = 1.0 / m if s.collision_energy == "segments" else 1.0 / (m * (n - 1))
            C = float(dens.sum() * scale)
            g = g.reshape(n - 1, m, 2) * scale
            grad[:-1] += w * ((1 - t)[None, :, None] * g).sum(1)
            grad[1:] += w * (t[None, :, None] * g).sum(1)
        else:
            lo, hi = (0, n) if s.endpoints_in_G else (1, n - 1)
            if hi > lo:
                dens, g = f.density_gradient(path[lo:hi])
                cc = f.collision_coefficient(n)
                C = cc * float(dens.sum())
                grad[lo:hi] += w * cc * g
    return L + s.collision_weight * C, grad


def optimum(sc: Scenario) -> dict[str, Any] | None:
    """L-BFGS-B on the FDS planner's energy at ``T``, from its initial path, inside the bounds; None without scipy."""
    try:
        from scipy.optimize import minimize
    except ImportError:
        return None
    f = EnergyField(sc)
    start = initial_path(f, sc.planner.nodes)
    ends = start[[0, -1]]
    b = sc.bounds

    def fun(x: Array) -> tuple[float, Array]:
        path = np.vstack([ends[:1], x.reshape(-1, 2), ends[1:]])
        e, g = energy_gradient(f, path)
        return e, g[1:-1].ravel()

    bounds = [(b.xmin, b.xmax), (b.ymin, b.ymax)] * (len(start) - 2)
    t0 = time.perf_counter()
    res = minimize(fun, start[1:-1].ravel(), jac=True, method="L-BFGS-B", bounds=bounds, options={"maxiter": 20000})
    ms = (time.perf_counter() - t0) * 1000
    path = np.vstack([ends[:1], res.x.reshape(-1, 2), ends[1:]])
    from .geometry import path_clearance

    return {
        "energy": float(f.total(path)),
        "ms": ms,
        "iterations": int(res.nit),
        "collision_free": bool(path_clearance(f.shapes, path) > 0),
        "message": str(res.message),
    }


# -- running it all ------------------------------------------------------------------------------------------


class Bar:
    """A progress bar on stderr (a line per step when stderr is not a terminal)."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.total = max(total, 1)
        self.done = 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()

    def __call__(self, message: str) -> None:
        self.show(message)

    def show(self, message: str) -> None:
        width = 24
        filled = int(width * self.done / self.total)
        bar = "#" * filled + "-" * (width - filled)
        line = f"[{bar}] {self.done}/{self.total} {time.perf_counter() - self.t0:5.0f} s  {message}"
        if self.tty:
            self.stream.write("\r" + line[:118].ljust(118))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def step(self, message: str = "") -> None:
        self.done += 1
        self.show(message)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _warm_up(bar: Bar | None) -> float:
    """Compile (or load) the kernel, saying so on the bar; the seconds it took."""
    if bar is not None:
        bar.show("compiling the kernel" if backend.name() == "numba" else "numpy planner (numba not installed)")
    compile_s = kernel.warm_up()
    if bar is not None:
        bar.step("kernel ready")
    return compile_s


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

    def step(msg: str) -> None:
        if bar is not None:
            bar.step(msg)

    compile_s = _warm_up(bar)
    runs: list[Run] = []
    optima: dict[str, Any] = {}
    for case, sc in main:
        _say(say, f"{case}: fds")
        fds = _run(case, "fds", sc, partial(_FDS.plan, sc), min_total_s=0.5, max_repeats=15)
        runs.append(fds)
        for spec in compared():
            _say(say, f"{case}: {spec.label}")
            runs.append(_run(case, spec.name, sc, partial(spec.plan, sc), min_total_s=0.3, max_repeats=3))
        runs.append(_reference(case, sc, fds, REFERENCE_BUDGET_S, say))
        _say(say, f"{case}: L-BFGS optimum")
        opt = optimum(sc)
        if opt is not None:
            optima[case] = opt
        step(case)
    for case, sc in sweep:
        _say(say, f"sweep {case}")
        fds = _run(case, "fds", sc, partial(_FDS.plan, sc), min_total_s=0.3, max_repeats=5)
        runs.append(fds)
        runs.append(_reference(case, sc, fds, SWEEP_REFERENCE_BUDGET_S, say))
        step(case)
    for case, sc in cut_cases:
        _say(say, f"sweep {case}")
        cut_sc = sc.with_planner(cutoff=BENCH_CUTOFF)
        runs.append(_run(case, "fds+cutoff", cut_sc, partial(_FDS.plan, cut_sc), min_total_s=0.3, max_repeats=3))
        step(case)
    _say(say, "cost per iteration among 20 and 200 obstacles")
    scaling = obstacle_scaling()
    step("obstacle scaling")
    if bar is not None:
        bar.close()
    out: dict[str, Any] = {
        "machine": {
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "kernel": "numba " + kernel.numba.__version__ if backend.loaded() else "numpy",
            "time": time.strftime("%Y-%m-%d %H:%M:%S"),
        },
        "kernel_compile_s": compile_s,
        "planner": [_clean(asdict(r)) for r in runs],
        "speed_ratio_reference_over_fds": speed_ratios(runs),
        "speed_ratio_per_iteration": speed_ratios(runs, per_iteration=True),
        "optimum": optima,
        "quality": quality(runs, optima),
        "exponents": exponents(runs),
        "cutoff": {"value": BENCH_CUTOFF, "saving": cutoff_saving(runs)},
        "obstacle_scaling": scaling,
    }
    out["targets"] = targets(out, runs)
    out["markdown"] = markdown(out, runs)
    return out


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    """JSON-safe: NaN becomes null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def speed_ratios(runs: list[Run], per_iteration: bool = False) -> dict[str, float]:
    """Reference / fds, in time to converge (only where the reference ran out) or per iteration."""
    out: dict[str, float] = {}
    for r in runs:
        if r.planner != "reference" or ((r.estimated or stalled(r)) and not per_iteration):
            continue
        fds = next(x for x in runs if x.case == r.case and x.planner == "fds")
        if per_iteration:
            out[r.case] = r.ms_per_iteration / fds.ms_per_iteration
        else:
            out[r.case] = r.median_ms / fds.median_ms
    return out


def stalled(r: Run) -> bool:
    """A literal run that moved nothing: the paper's variable step l̂ = max(G)·l0 too large for any move."""
    return r.planner == "reference" and not r.estimated and r.moved == 0


def quality(runs: list[Run], optima: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Final energy / the L-BFGS optimum, per case and planner."""
    out: dict[str, dict[str, float]] = {}
    for case, opt in optima.items():
        out[case] = {}
        for r in runs:
            if r.case == case and r.planner in ("fds", *(p.name for p in compared())) and opt["energy"] > 0:
                out[case][r.planner] = r.final_energy / opt["energy"]
    return out


def _slope(x: Sequence[float], y: Sequence[float]) -> float | None:
    if len(x) < 2:
        return None
    lx, ly = np.log(np.asarray(x, dtype=float)), np.log(np.asarray(y, dtype=float))
    return float(np.polyfit(lx, ly, 1)[0])


def exponents(runs: list[Run]) -> dict[str, Any]:
    """Fitted exponents of the cost per iteration: in N at each M, in M at each N, and jointly."""
    sweep = [r for r in runs if r.planner == "fds" and r.case.startswith("N=")]
    ns = sorted({r.nodes for r in sweep})
    ms = sorted({r.obstacles for r in sweep})
    in_n = {
        str(m): _slope(
            [r.nodes for r in sweep if r.obstacles == m], [r.ms_per_iteration for r in sweep if r.obstacles == m]
        )
        for m in ms
    }
    in_m = {
        str(n): _slope(
            [r.obstacles for r in sweep if r.nodes == n], [r.ms_per_iteration for r in sweep if r.nodes == n]
        )
        for n in ns
    }
    joint = None
    if len(sweep) >= 3 and len(ns) > 1 and len(ms) > 1:
        X = np.column_stack(
            [np.ones(len(sweep)), np.log([r.nodes for r in sweep]), np.log([r.obstacles for r in sweep])]
        )
        coef = np.linalg.lstsq(X, np.log([r.ms_per_iteration for r in sweep]), rcond=None)[0]
        joint = {"N": float(coef[1]), "M": float(coef[2])}
    cut = [r for r in runs if r.planner == "fds+cutoff"]
    in_m_cut = _slope([r.obstacles for r in cut], [r.ms_per_iteration for r in cut]) if cut else None
    return {"in_N_at_M": in_n, "in_M_at_N": in_m, "joint": joint, "in_M_with_cutoff": in_m_cut}


def cutoff_saving(runs: list[Run]) -> dict[str, float]:
    """ms per iteration with the cutoff / without, at the largest N, per M."""
    out: dict[str, float] = {}
    for r in runs:
        if r.planner == "fds+cutoff":
            base = next(
                (x for x in runs if x.planner == "fds" and x.nodes == r.nodes and x.obstacles == r.obstacles), None
            )
            if base is not None:
                out[str(r.obstacles)] = r.ms_per_iteration / base.ms_per_iteration
    return out


def targets(out: dict[str, Any], runs: list[Run]) -> list[dict[str, Any]]:
    """Each target of the issue, the figure measured and by how much it is met or missed."""
    rows: list[dict[str, Any]] = []

    def add(name: str, measured: float | None, target: float, better: str, unit: str) -> None:
        if measured is None or not math.isfinite(measured):
            rows.append({"target": name, "measured": None, "goal": target, "met": None, "unit": unit})
            return
        met = measured <= target if better == "lower" else measured >= target
        factor = measured / target if better == "lower" else target / measured
        rows.append({"target": name, "measured": measured, "goal": target, "met": met, "factor": factor, "unit": unit})

    ps = [r for r in runs if r.planner == "fds" and r.case.startswith("paper-static")]
    if ps:
        add("paper-static converges (slowest of the three settings)", max(r.median_ms for r in ps), 2.0, "lower", "ms")
        shipped = [r for r in ps if "max(G)" in r.case]  # the preset's own settings: the variable step, l0 = 1
        if shipped:
            add("paper-static as shipped (the variable step) converges", shipped[0].median_ms, 2.0, "lower", "ms")
    ratio = out["speed_ratio_reference_over_fds"].get("30 obstacles, 200 nodes")
    if ratio is None:
        ratio = out["speed_ratio_per_iteration"].get("30 obstacles, 200 nodes")
        name = "30 obstacles x 200 nodes: reference / fds, per iteration (the literal run stalls or was not run out)"
    else:
        name = "30 obstacles x 200 nodes: reference / fds (time to converge)"
    add(name, ratio, 100.0, "higher", "x")
    big = [r for r in runs if r.planner == "fds" and r.nodes == 1600 and r.obstacles == 100]
    if big:
        add("1600 nodes x 100 obstacles converge", big[0].median_ms, 200.0, "lower", "ms")
    for case, v in out["quality"].items():
        if case.startswith("paper-static") and v.get("fds") is not None:
            add(f"{case}: final energy / L-BFGS optimum", v["fds"], 1.02, "lower", "")
    sc_ = out.get("obstacle_scaling")
    if sc_:
        m0, m1 = sc_["obstacles"]
        for row in sc_["rows"]:
            add(
                f"cost per iteration, {m1} obstacles / {m0} at {sc_['nodes']} nodes"
                f" ({row['samples']} samples per segment)",
                row["ratio"],
                5.0,
                "lower",
                "x",
            )
    ex = out["exponents"]
    if ex["joint"]:
        add("cost per iteration: exponent in N (linear: 1)", ex["joint"]["N"], 1.1, "lower", "")
        add("cost per iteration: exponent in M (sub-linear: < 1)", ex["joint"]["M"], 1.0, "lower", "")
    return rows


def markdown(out: dict[str, Any], runs: list[Run]) -> str:
    lines = [
        f"Kernel: {out['machine']['kernel']}, compiled (or loaded from its cache) in {out['kernel_compile_s']:.1f} s.",
        "",
        "| case | planner | median ms | min ms | repeats | iterations | ms / iteration | final energy"
        " | collision-free |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for r in runs:
        if r.case.startswith("N="):
            continue
        est = " (estimated)" if r.estimated else " (stalled: moved nothing)" if stalled(r) else ""
        lines.append(
            f"| {r.case} | {r.planner}{est} | {r.median_ms:.1f} | {r.min_ms:.1f} | {r.repeats} | {r.iterations}"
            f" | {r.ms_per_iteration:.3f}"
            f" | {_fmt(r.final_energy, '.4f')} | {'–' if r.estimated else ('yes' if r.collision_free else 'no')} |"
        )
    if out["optimum"]:
        names = ["fds", *(p.name for p in compared())]
        lines += [
            "",
            "| case | L-BFGS optimum | its ms | " + " | ".join(f"{n} / optimum" for n in names) + " |",
            "| --- | ---: | ---: |" + " ---: |" * len(names),
        ]
        for case, opt in out["optimum"].items():
            q = out["quality"].get(case, {})
            ratios_q = " | ".join(_fmt(q.get(n), ".4f") for n in names)
            lines.append(f"| {case} | {opt['energy']:.4f} | {opt['ms']:.0f} | {ratios_q} |")
    ratios, per_it = out["speed_ratio_reference_over_fds"], out["speed_ratio_per_iteration"]
    if per_it:
        lines += [
            "",
            "| case | reference / fds, time to converge | reference / fds, per iteration |",
            "| --- | ---: | ---: |",
        ]
        for case in per_it:
            lines.append(
                f"| {case} | {_fmt(ratios.get(case), '.0f')}{'×' if case in ratios else ''} | {per_it[case]:.0f}× |"
            )
    sweep = [r for r in runs if r.case.startswith("N=") and r.planner in ("fds", "fds+cutoff")]
    if sweep:
        ns = sorted({r.nodes for r in sweep})
        lines += ["", "Sweep, FDS: median ms to converge (iterations) and ms per iteration", ""]
        lines += ["| M \\ N | " + " | ".join(str(n) for n in ns) + " |", "| --- |" + " ---: |" * len(ns)]
        for m in sorted({r.obstacles for r in sweep}):
            cells = []
            for n in ns:
                c = next((x for x in sweep if x.planner == "fds" and x.nodes == n and x.obstacles == m), None)
                cells.append("–" if c is None else f"{c.median_ms:.1f} ({c.iterations}) {c.ms_per_iteration:.2f}")
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
        still = [f"N={r.nodes}, M={r.obstacles}" for r in sweep if r.planner == "fds" and r.moved == 0]
        if still:
            lines += [
                "",
                "FDS moved no node in: " + "; ".join(still) + " (its first iteration found nothing to improve"
                " and ended the run: there the straight line misses every obstacle's support; those rows time"
                " one quiet iteration).",
            ]
        ex = out["exponents"]
        j = ex["joint"]
        lines += [
            "",
            "Fitted exponents of the cost per iteration: in N "
            + ", ".join(f"{_fmt(v)} (M={m})" for m, v in ex["in_N_at_M"].items())
            + "; in M "
            + ", ".join(f"{_fmt(v)} (N={n})" for n, v in ex["in_M_at_N"].items())
            + (f"; jointly N^{j['N']:.2f} M^{j['M']:.2f}" if j else "")
            + (
                f"; in M with the cutoff at N={ns[-1]}: {_fmt(ex['in_M_with_cutoff'])}"
                if ex["in_M_with_cutoff"]
                else ""
            )
            + ".",
        ]
        sv = out["cutoff"]["saving"]
        if sv:
            lines.append(
                f"Cutoff {out['cutoff']['value']:g}·T at N={ns[-1]}: ms per iteration × "
                + ", ".join(f"{v:.2f} (M={m})" for m, v in sv.items())
                + " of the exact planner's."
            )
    sc_ = out.get("obstacle_scaling")
    if sc_:
        m0, m1 = sc_["obstacles"]
        lines += [
            "",
            f"Cost per iteration among {m0} and {m1} obstacles, {sc_['nodes']} nodes (one level, fixed step; medians"
            f" of {sc_['rounds']} interleaved rounds)",
            "",
            f"| samples per segment | ms / iteration, M = {m0} | M = {m1} | ratio |",
            "| --- | ---: | ---: | ---: |",
        ]
        for row in sc_["rows"]:
            used = row["samples_used"]
            label = row["samples"] if row["samples"] != "automatic" else f"automatic ({used[m0]}, {used[m1]})"
            ms = row["ms_per_iteration"]
            lines.append(f"| {label} | {ms[m0]:.3f} | {ms[m1]:.3f} | {row['ratio']:.2f}× |")
    if out["targets"]:
        lines += ["", "| target | measured | goal | met |", "| --- | ---: | ---: | --- |"]
        for t in out["targets"]:
            if t["met"] is None:
                met = "–"
            elif t["met"]:
                met = "yes"
            elif t["unit"] == "":
                met = f"no ({100 * (t['measured'] - t['goal']):+.1f} points)"
            else:
                met = f"no ({t['factor']:.1f}× off)"
            lines.append(f"| {t['target']} | {_fmt(t['measured'])} {t['unit']} | {t['goal']:g} {t['unit']} | {met} |")
    return "\n".join(lines)


def _pyplot() -> Any:
    """matplotlib's pyplot, drawing to files only; None without matplotlib (the figures are optional)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def _save(plt: Any, fig: Any, path: Path) -> bool:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def plot(out: dict[str, Any], path: Path) -> bool:
    """The sweep's cost per iteration against N (one line per M) and against M (one per N), log-log."""
    plt = _pyplot()
    if plt is None:
        return False
    sweep = [r for r in out["planner"] if r["planner"] == "fds" and r["case"].startswith("N=")]
    if not sweep:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for m in sorted({r["obstacles"] for r in sweep}):
        rs = sorted((r for r in sweep if r["obstacles"] == m), key=lambda r: r["nodes"])
        axes[0].loglog([r["nodes"] for r in rs], [r["ms_per_iteration"] for r in rs], "o-", label=f"M = {m}")
    for n in sorted({r["nodes"] for r in sweep}):
        rs = sorted((r for r in sweep if r["nodes"] == n), key=lambda r: r["obstacles"])
        axes[1].loglog([r["obstacles"] for r in rs], [r["ms_per_iteration"] for r in rs], "o-", label=f"N = {n}")
    cut = sorted((r for r in out["planner"] if r["planner"] == "fds+cutoff"), key=lambda r: r["obstacles"])
    if cut:
        axes[1].loglog(
            [r["obstacles"] for r in cut],
            [r["ms_per_iteration"] for r in cut],
            "k--",
            label=f"N = {cut[0]['nodes']}, cutoff",
        )
    n0 = np.array([min(r["nodes"] for r in sweep), max(r["nodes"] for r in sweep)], dtype=float)
    ref = [r for r in sweep if r["nodes"] == n0[0]]
    if ref:
        y0 = min(r["ms_per_iteration"] for r in ref)
        axes[0].loglog(n0, y0 * n0 / n0[0], ":", color="grey", label="∝ N")
    axes[0].set(xlabel="nodes N", ylabel="ms per iteration", title="cost per iteration vs N")
    axes[1].set(xlabel="obstacles M", ylabel="ms per iteration", title="cost per iteration vs M")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return _save(plt, fig, path)


# -- success on generated solvable scenes (``fds bench --success``) and the peers (``--peers``) ------------------

#: The success table's node counts and obstacle counts (issue 10).
SUCCESS_N = (20, 40, 80, 160, 320, 800, 1600)
SUCCESS_M = (1, 5, 10, 20, 50, 100, 200)
#: Scenes of :func:`fds_core.scenes.scene_suite` planned at every N; scenes per obstacle count at N = 40.
SUCCESS_SCENES = 100
SUCCESS_PER_M = 20
SUCCESS_NODES_FOR_M = 40
#: ``--peers``: OMPL's time budget, repeats (seeds 1, 2, ...), generated scenes, RRT*'s budget to reach FDS.
PEERS_BUDGET_S = 0.2
PEERS_REPEATS = 3
PEERS_SCENES = 30
PEERS_REACH_BUDGET_S = 2.0

PlanFn = Callable[[Scenario], PlanResult]
#: :func:`certify`'s tolerance on the path's ends and the bounds, a fraction of the map's size.
ENDS_TOLERANCE = 1e-9


@dataclass
class Attempt:
    """One planner on one scene: judged by exact geometry, not by the planner's own word."""

    group: str  # which table it belongs to ("N=40", "M=20", "presets", "generated")
    scene: str
    planner: str
    nodes: int
    obstacles: int
    size: float
    seed: int | None  # the planner's seed (OMPL's), None for the deterministic planners
    success: bool
    clearance: float | None
    length: float
    iterations: int | None
    ms: float
    stop_reason: str
    length_ratio: float | None = None  # over the best collision-free path known for the scene


def certify(scenario: Scenario, path: Array) -> tuple[bool, float]:
    """Whether ``path`` solves ``scenario`` (start to goal, inside the bounds, clearance > 0), and its clearance.

    Exact geometry only (:func:`fds_core.geometry.path_clearance`), whatever the planner says; the ends
    and the bounds within :data:`ENDS_TOLERANCE` of the map's size (rounding, not geometry: a bend's
    ``sin(π)`` is 1e-16, not 0).
    """
    from .geometry import compile_shapes, path_clearance

    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1:] != (2,) or len(p) < 2 or not np.isfinite(p).all():
        return False, -math.inf
    b = scenario.bounds
    tol = ENDS_TOLERANCE * b.size
    start, goal = np.asarray(scenario.start, dtype=np.float64), np.asarray(scenario.goal, dtype=np.float64)
    ends = bool(np.abs(p[0] - start).max() <= tol and np.abs(p[-1] - goal).max() <= tol)
    lo, hi = np.array([b.xmin, b.ymin]) - tol, np.array([b.xmax, b.ymax]) + tol
    inside = bool(((p >= lo) & (p <= hi)).all())
    clearance = path_clearance(compile_shapes(scenario.obstacles), p)
    return bool(ends and inside and clearance > 0), float(clearance)


def attempt(group: str, sc: Scenario, name: str, fn: PlanFn, seed: int | None = None) -> Attempt:
    from .geometry import path_length

    r = fn(sc)
    ok, clearance = certify(sc, r.path)
    its = r.reported_iterations  # the planner's own count (OMPL's: None where it reports none)
    return Attempt(
        group=group,
        scene=sc.name,
        planner=name,
        nodes=sc.planner.nodes,
        obstacles=len(sc.obstacles),
        size=sc.bounds.size,
        seed=seed,
        success=ok,
        clearance=clearance if math.isfinite(clearance) else None,
        length=path_length(r.path),
        iterations=its,
        ms=r.elapsed_ms,
        stop_reason=r.stop_reason,
    )


def best_known(attempts: Sequence[Attempt], witness: dict[str, float]) -> dict[str, float]:
    """Per scene: the shortest collision-free path any planner found, or the scene's witness if shorter."""
    best = dict(witness)
    for a in attempts:
        if a.success:
            best[a.scene] = min(best.get(a.scene, math.inf), a.length)
    return best


def _ratios(attempts: Sequence[Attempt], best: dict[str, float]) -> None:
    for a in attempts:
        b = best.get(a.scene)
        a.length_ratio = a.length / b if a.success and b is not None and b > 0 else None


def _median(xs: Sequence[float | int | None]) -> float | None:
    vals = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return statistics.median(vals) if vals else None


def summarise(attempts: Sequence[Attempt], key: Callable[[Attempt], Any]) -> list[dict[str, Any]]:
    """One row per (key, planner): successes, rates and medians (lengths and clearances over successes)."""
    rows: list[dict[str, Any]] = []
    keys: list[Any] = []
    for a in attempts:
        k = (key(a), a.planner)
        if k not in keys:
            keys.append(k)
    for k, planner in keys:
        cell = [a for a in attempts if key(a) == k and a.planner == planner]
        ok = [a for a in cell if a.success]
        ratios = [a.length_ratio for a in ok if a.length_ratio is not None]
        rows.append(
            {
                "key": k,
                "planner": planner,
                "runs": len(cell),
                "successes": len(ok),
                "success_rate": len(ok) / len(cell) if cell else None,
                "median_iterations": _median([a.iterations for a in cell]),
                "median_ms": _median([a.ms for a in cell]),
                "median_length_ratio": _median(ratios),
                "max_length_ratio": max(ratios) if ratios else None,
                "median_clearance": _median([a.clearance for a in ok]),
                "failures": sorted({a.scene for a in cell if not a.success}),
            }
        )
    return rows


def success(
    progress: Progress = None,
    ns: Sequence[int] = SUCCESS_N,
    ms: Sequence[int] = SUCCESS_M,
    scenes: int = SUCCESS_SCENES,
    per_m: int = SUCCESS_PER_M,
    planner: PlanFn = _FDS.plan,
) -> dict[str, Any]:
    """The default FDS planner on generated solvable scenes: success by exact geometry against N and M.

    Against N: the :func:`~fds_core.scenes.scene_suite` of ``scenes`` scenes (10 x 10 and 100 x 100
    maps, 5-100 obstacles of all three kinds), each planned at every N.  Against M: ``per_m`` scenes
    per obstacle count (both sizes in turn) at N = 40.  Path length is over the best path known for
    the scene: the shortest collision-free path any run found, or its witness.
    """
    from .scenes import generated_scene, scene_suite

    suite = scene_suite(scenes)
    by_m = [
        generated_scene(10_000 + i, size=(10.0, 100.0)[i % 2], obstacles=m, nodes=SUCCESS_NODES_FOR_M)
        for m in ms
        for i in range(per_m)
    ]
    witness = {g.scenario.name: g.witness_length for g in [*suite, *by_m]}
    cases = [(f"N={n}", g.scenario.with_planner(nodes=n)) for n in ns for g in suite]
    cases += [(f"M={len(g.scenario.obstacles)}", g.scenario) for g in by_m]
    bar = Bar(len(cases) + 1) if progress is not None else None
    compile_s = _warm_up(bar)
    attempts: list[Attempt] = []
    for group, sc in cases:
        attempts.append(attempt(group, sc, "fds", planner))
        if bar is not None:
            a = attempts[-1]
            bar.step(f"{group} {sc.name}: {'ok' if a.success else 'FAILED'} {a.ms:.0f} ms")
    if bar is not None:
        bar.close()
    best = best_known(attempts, witness)
    _ratios(attempts, best)
    out: dict[str, Any] = {
        "machine": _machine(),
        "kernel_compile_s": compile_s,
        "scenes": scenes,
        "per_m": per_m,
        "nodes_for_m": SUCCESS_NODES_FOR_M,
        "by_nodes": summarise([a for a in attempts if a.group.startswith("N=")], lambda a: a.nodes),
        "by_obstacles": summarise([a for a in attempts if a.group.startswith("M=")], lambda a: a.obstacles),
        "attempts": [_clean(asdict(a)) for a in attempts],
    }
    out["markdown"] = success_markdown(out)
    return out


def _machine() -> dict[str, Any]:
    import os
    import platform

    return {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "kernel": "numba " + kernel.numba.__version__ if backend.loaded() else "numpy",
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def _pct(row: dict[str, Any]) -> str:
    return f"{row['successes']}/{row['runs']} ({100 * row['success_rate']:.0f} %)" if row["runs"] else "–"


def _table(rows: Sequence[dict[str, Any]], key_name: str, with_planner: bool = False) -> list[str]:
    head = f"| {key_name} |" + (" planner |" if with_planner else "")
    head += " success | median iterations | median ms | length / best, median | max | median clearance |"
    sep = "| --- |" + (" --- |" if with_planner else "") + " ---: | ---: | ---: | ---: | ---: | ---: |"
    lines = [head, sep]
    for r in rows:
        lines.append(
            f"| {r['key']} |"
            + (f" {r['planner']} |" if with_planner else "")
            + f" {_pct(r)} | {_fmt(r['median_iterations'], '.0f')} | {_fmt(r['median_ms'], '.1f')}"
            f" | {_fmt(r['median_length_ratio'], '.3f')} | {_fmt(r['max_length_ratio'], '.3f')}"
            f" | {_fmt(r['median_clearance'], '.3g')} |"
        )
    return lines


def success_markdown(out: dict[str, Any]) -> str:
    m = out["machine"]
    lines = [
        f"The default FDS planner on generated solvable scenes ({m['kernel']}, {m['cores']} cores, {m['time']}).",
        "Success: the path runs from start to goal inside the bounds with positive exact clearance",
        "(fds_core.geometry), whatever the planner reports. Length is over the best path known for the scene",
        "(the shortest collision-free path found, or the generator's witness). Times are planning only.",
        "",
        f"Against N: the same {out['scenes']} scenes (10 x 10 and 100 x 100 maps, 5-100 obstacles of all"
        " three kinds) at every N.",
        "",
        *_table(out["by_nodes"], "N"),
        "",
        f"Against M: {out['per_m']} scenes per obstacle count (both sizes in turn), N = {out['nodes_for_m']}.",
        "",
        *_table(out["by_obstacles"], "M"),
    ]
    failed = sorted({s for r in [*out["by_nodes"], *out["by_obstacles"]] for s in r["failures"]})
    if failed:
        lines += [
            "",
            f"Scenes with a failure ({len(failed)}): " + ", ".join(failed[:40]) + (" …" if len(failed) > 40 else ""),
        ]
    return "\n".join(lines)


def plot_success(out: dict[str, Any], path: Path) -> bool:
    """Success rate and median time against N and against M (``bench_success.png``)."""
    plt = _pyplot()
    if plt is None:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, rows, label in ((axes[0], out["by_nodes"], "nodes N"), (axes[1], out["by_obstacles"], "obstacles M")):
        rows = [r for r in rows if r["runs"]]
        if not rows:
            continue
        x = [r["key"] for r in rows]
        ax.semilogx(x, [100 * r["success_rate"] for r in rows], "o-", color="C0", label="success %")
        ax.set(xlabel=label, ylabel="success (%)", ylim=(0, 105), title=f"FDS on solvable scenes vs {label}")
        ax.grid(True, which="both", alpha=0.3)
        tx = ax.twinx()
        tx.loglog(x, [r["median_ms"] or 0.0 for r in rows], "s--", color="C3", label="median ms")
        tx.set_ylabel("median planning ms")
        ax.set_xticks(x, [str(v) for v in x])
        ax.minorticks_off()
        h1, l1 = ax.get_legend_handles_labels()
        h2, l2 = tx.get_legend_handles_labels()
        ax.legend(h1 + h2, l1 + l2, fontsize=8, loc="lower left")
    return _save(plt, fig, path)


def peers_bench(
    progress: Progress = None,
    repeats: int = PEERS_REPEATS,
    budget: float = PEERS_BUDGET_S,
    scenes: int = PEERS_SCENES,
    presets: Sequence[str] | None = None,
    reach_budget: float = PEERS_REACH_BUDGET_S,
) -> dict[str, Any]:
    """Every planner of :mod:`fds_core.planners` on the presets and on generated solvable scenes.

    One loop, planners interleaved scene by scene, ``repeats`` rounds (OMPL's seed is the round, 1, 2, ...;
    FDS is deterministic and timed each round).  The literal loop and gradient descent run once, on the
    presets only (on the generated scenes one plan takes them seconds to minutes); the literal loop is
    left out where one of its iterations takes over 0.1 s.  After FDS on each scene, RRT* runs again with
    FDS's path length as its goal (``reach_budget`` seconds at most): the time it takes to match FDS.
    Raises :class:`fds_core.peers.PeersUnavailable` without OMPL.
    """
    from . import peers
    from .scenario import preset_names
    from .scenes import scene_suite

    if not peers.available():
        raise peers.PeersUnavailable(peers.INSTALL_HINT)
    names = list(preset_names() if presets is None else presets)
    suite = scene_suite(scenes)
    witness = {g.scenario.name: g.witness_length for g in suite}
    cases = [("presets", load_scenario(n)) for n in names] + [("generated", g.scenario) for g in suite]
    ompl = [p for p in available() if p.ompl]
    bar = Bar(repeats * len(cases) + 1) if progress is not None else None
    compile_s = _warm_up(bar)
    attempts: list[Attempt] = []
    reach: list[dict[str, Any]] = []
    skipped: list[str] = []
    for rep in range(repeats):
        seed = rep + 1
        for group, sc in cases:
            fds = attempt(group, sc, "fds", _FDS.plan)
            attempts.append(fds)
            if group == "presets" and rep == 0:
                for spec in compared():
                    attempts.append(attempt(group, sc, spec.name, spec.plan))
                literal = REGISTRY["reference"]
                probe = literal.plan(sc.with_planner(max_iterations=1))
                if probe.elapsed_ms / max(probe.iterations, 1) <= 100.0:
                    attempts.append(attempt(group, sc, "reference", literal.plan))
                else:
                    skipped.append(sc.name)
            for spec in ompl:
                attempts.append(attempt(group, sc, spec.name, partial(spec.plan, budget=budget, seed=seed), seed))
            if fds.success:
                r = peers.ompl_plan(sc, "rrtstar", budget=reach_budget, seed=seed, target_length=fds.length)
                reached = bool(r.info["reached_target"]) and certify(sc, r.path)[0]
                reach.append(
                    {
                        "group": group,
                        "scene": sc.name,
                        "seed": seed,
                        "fds_ms": fds.ms,
                        "reached": reached,
                        "ms": r.elapsed_ms if reached else None,
                    }
                )
            if bar is not None:
                bar.step(f"round {seed}, {sc.name}")
    if bar is not None:
        bar.close()
    best = best_known(attempts, witness)
    _ratios(attempts, best)
    order = list(REGISTRY)
    by_group = summarise(attempts, lambda a: a.group)
    by_group.sort(key=lambda r: (r["key"] != "presets", order.index(r["planner"])))
    gen = [a for a in attempts if a.group == "generated"]
    by_m = summarise(gen, lambda a: a.obstacles)
    by_m.sort(key=lambda r: (order.index(r["planner"]), r["key"]))
    out: dict[str, Any] = {
        "machine": {**_machine(), "ompl": peers.ompl_version()},
        "kernel_compile_s": compile_s,
        "budget_s": budget,
        "repeats": repeats,
        "scenes": scenes,
        "presets": names,
        "reference_skipped": skipped,
        "by_group": by_group,
        "by_obstacles": by_m,
        "rrtstar_reach": _reach_summary(reach, reach_budget),
        "attempts": [_clean(asdict(a)) for a in attempts],
    }
    out["clearance_ratios"] = clearance_ratios(attempts)
    out["targets"] = peers_targets(by_group, out["clearance_ratios"])
    out["markdown"] = peers_markdown(out)
    return out


def _reach_summary(reach: list[dict[str, Any]], reach_budget: float) -> dict[str, Any]:
    out: dict[str, Any] = {"budget_s": reach_budget}
    for group in ("presets", "generated"):
        rs = [r for r in reach if r["group"] == group]
        hit = [r for r in rs if r["reached"]]
        out[group] = {
            "runs": len(rs),
            "reached": len(hit),
            "median_ms": _median([r["ms"] for r in hit]),
            "median_over_fds": _median([r["ms"] / r["fds_ms"] for r in hit if r["fds_ms"] > 0]),
        }
    return out


def clearance_ratios(attempts: Sequence[Attempt]) -> dict[str, float | None]:
    """Per peer, on the generated scenes: the median, over the runs where both FDS and the peer solved the
    scene, of FDS's clearance over the peer's on that scene.

    Per scene, because the suite mixes 10 x 10 and 100 x 100 maps: a median of raw clearances over both
    sizes lands on whichever size holds the middle run, so a ratio of two such medians compares a 10 x 10
    scene with a 100 x 100 one.
    """
    fds = {a.scene: a for a in attempts if a.group == "generated" and a.planner == "fds" and a.success}
    out: dict[str, float | None] = {}
    for name in dict.fromkeys(a.planner for a in attempts if a.group == "generated" and a.planner != "fds"):
        ratios = []
        for a in attempts:
            mine = fds.get(a.scene)
            if a.group == "generated" and a.planner == name and a.success and mine is not None:
                if mine.clearance is not None and a.clearance:
                    ratios.append(mine.clearance / a.clearance)
        out[name] = _median(ratios)
    return out


def peers_targets(by_group: Sequence[dict[str, Any]], ratios: dict[str, float | None]) -> list[dict[str, Any]]:
    """Issue 14's targets on the generated scenes: FDS's success, time and clearance against each peer."""
    rows = {r["planner"]: r for r in by_group if r["key"] == "generated"}
    fds = rows.get("fds")
    if fds is None:
        return []
    out: list[dict[str, Any]] = []
    peers_rows = [r for name, r in rows.items() if name != "fds"]
    best_peer = max((r["success_rate"] for r in peers_rows), default=None)
    out.append(
        {
            "target": "FDS's success rate >= every peer's",
            "measured": fds["success_rate"],
            "goal": best_peer,
            "met": None if best_peer is None else fds["success_rate"] >= best_peer,
        }
    )
    rc = rows.get("rrtconnect")
    if rc is not None and rc["median_ms"] and fds["median_ms"] is not None:
        ratio = fds["median_ms"] / rc["median_ms"]
        out.append({"target": "median FDS time / RRTConnect + simplify <= 0.5", "measured": ratio, "goal": 0.5})
        out[-1]["met"] = ratio <= 0.5
    clear = [r["median_clearance"] for r in peers_rows if r["median_clearance"]]
    if clear and fds["median_clearance"] is not None:
        ratio = fds["median_clearance"] / max(clear)
        out.append(
            {"target": "median FDS clearance / every peer's >= 5 (medians over both map sizes)", "measured": ratio}
        )
        out[-1].update(goal=5.0, met=ratio >= 5.0)
    per_scene = [r for r in ratios.values() if r is not None]
    if per_scene:
        worst = min(per_scene)
        out.append({"target": "FDS clearance / every peer's, per scene, median >= 5", "measured": worst, "goal": 5.0})
        out[-1]["met"] = worst >= 5.0
    return out


def peers_markdown(out: dict[str, Any]) -> str:
    m = out["machine"]
    lines = [
        f"Every planner on the same scenes, interleaved in one loop ({m['kernel']}, OMPL {m['ompl']},"
        f" {m['cores']} cores, {m['time']}): the {len(out['presets'])} presets and {out['scenes']} generated"
        f" solvable scenes (10 x 10 and 100 x 100, 5-100 obstacles of all three kinds), {out['repeats']} rounds"
        f" (OMPL's seed = the round). OMPL: exact validity and motion checks (fds_core.geometry), a budget of"
        f" {out['budget_s']:g} s (RRTConnect stops at its first solution, then OMPL's simplifyMax; RRT*, BIT* and"
        " PRM* use the whole budget). Success by exact geometry; length over the best path known for the scene;"
        " clearance and length over successful runs. The literal loop and gradient descent run once, on the"
        " presets only.",
        "",
        *_table(out["by_group"], "scenes", with_planner=True),
    ]
    if out["reference_skipped"]:
        lines += ["", "Literal loop not run (over 0.1 s an iteration): " + ", ".join(out["reference_skipped"]) + "."]
    rr = out["rrtstar_reach"]
    lines += ["", f"RRT* run again until its path is shorter than FDS's (at most {rr['budget_s']:g} s):", ""]
    lines += ["| scenes | reached | median ms | median × FDS's time |", "| --- | ---: | ---: | ---: |"]
    for group in ("presets", "generated"):
        g = rr[group]
        lines.append(
            f"| {group} | {g['reached']}/{g['runs']} | {_fmt(g['median_ms'], '.0f')}"
            f" | {_fmt(g['median_over_fds'], '.1f')} |"
        )
    lines += ["", "Generated scenes by obstacle count:", "", *_table(out["by_obstacles"], "M", with_planner=True)]
    cr = {k: v for k, v in out.get("clearance_ratios", {}).items() if v is not None}
    if cr:
        lines += [
            "",
            "FDS's clearance over each peer's on the same scene (median over the generated scenes both solved): "
            + ", ".join(f"{k} {v:.1f}×" for k, v in cr.items())
            + ".",
        ]
    if out["targets"]:
        lines += ["", "| target (generated scenes) | measured | goal | met |", "| --- | ---: | ---: | --- |"]
        for t in out["targets"]:
            met = "–" if t["met"] is None else ("yes" if t["met"] else "no")
            lines.append(f"| {t['target']} | {_fmt(t['measured'], '.3g')} | {_fmt(t['goal'], '.3g')} | {met} |")
    return "\n".join(lines)


def plot_peers(out: dict[str, Any], path: Path) -> bool:
    """Success rate and median time against obstacle count, one line per planner (``bench_peers.png``)."""
    plt = _pyplot()
    if plt is None:
        return False
    rows = out["by_obstacles"]
    if not rows:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for planner in dict.fromkeys(r["planner"] for r in rows):
        rs = sorted((r for r in rows if r["planner"] == planner), key=lambda r: r["key"])
        x = [r["key"] for r in rs]
        axes[0].plot(x, [100 * r["success_rate"] for r in rs], "o-", label=planner)
        axes[1].semilogy(x, [r["median_ms"] or float("nan") for r in rs], "o-", label=planner)
    axes[0].set(xlabel="obstacles M", ylabel="success (%)", ylim=(0, 105), title="success on generated scenes")
    axes[1].set(xlabel="obstacles M", ylabel="median planning ms", title="planning time")
    for ax in axes:
        ax.set_xscale("log")
        ks = sorted({r["key"] for r in rows})
        ax.set_xticks(ks, [str(k) for k in ks])
        ax.minorticks_off()
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    return _save(plt, fig, path)
