"""``fds bench``'s cost per iteration against obstacles far from the path: the support boxes' index.

The scene (:func:`far_scene`): one square obstacle in each cell of a lattice of pitch 4 (its size and place
in the cell drawn from the cell's own seed), ``k × k`` cells; the bounds, start, goal and path are those of
the first 10 × 10 cells (a 40 × 40 map, 100 obstacles) whatever ``k``, so the obstacles near the path are the
same in every scene and only the far ones grow: 100, 1,024 and 10,000 of them at ``k`` = 10, 32, 100.  The
path is planned one level at a fixed step with no global stage, and each iteration is timed in the kernel
itself (:class:`fds_core.kernel.runner.State`) with the index and with every obstacle scanned instead (the
same values, bit for bit); the numpy engine's local energies of one sweep, with its index and dense.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from ..energy import EnergyField
from ..scenario import Rectangle, Scenario, revalidate
from ..search import initial_path
from .report import Section, render

#: Lattice sides: 100, 1,024 and 10,000 obstacles; the numpy engine's dense sum up to this many.
FAR_SIDES = (10, 32, 100)
DENSE_MAX = 1100
FAR_NODES = 40
FAR_ITERATIONS = 20


def far_scene(k: int, nodes: int = FAR_NODES) -> Scenario:
    """``k × k`` lattice cells of pitch 4, a square obstacle in each; the planning window the first 10 × 10."""
    obs = []
    for i in range(k):
        for j in range(k):
            rng = np.random.default_rng([i, j])
            s = float(rng.uniform(0.8, 1.8))
            cx = 4.0 * i + 0.5 * s + float(rng.uniform(0.3, 3.7 - s))
            cy = 4.0 * j + 0.5 * s + float(rng.uniform(0.3, 3.7 - s))
            obs.append(Rectangle(center=(cx, cy), size=(s, s)))
    base = revalidate(
        {
            "name": f"far-{k * k}",
            "bounds": {"xmin": 0, "xmax": 40, "ymin": 0, "ymax": 40},
            "start": [0.0, 0.0],
            "goal": [40.0, 40.0],
            "planner": {
                "nodes": nodes,
                "multilevel": False,
                "global_stage": False,
                "step_mode": "fixed",
                "step": 0.05,
                "tolerance": 0.0,
                "segment_samples": 8,
            },
        }
    )
    return base.model_copy(update={"obstacles": obs})


def _kernel_ms(field: EnergyField, indexed: bool) -> float:
    """ms per iteration of :data:`FAR_ITERATIONS` kernel iterations from the initial path, with the field's
    index or with every obstacle's box scanned instead (the same values)."""
    from ..kernel import field as kfield
    from ..kernel import runner

    kf = kfield.KernelField.of(field)
    if not indexed:
        kfield._FIELDS[field] = kf.without_index()
    b = field.bounds
    bounds = np.array([b.xmin, b.ymin, b.xmax, b.ymax])
    try:
        path = initial_path(field, field.settings.nodes)
        st = runner.State(field, path, bounds, 1e-12, 0.0)
        t0 = time.perf_counter()
        snaps, _, _ = st.run(path, FAR_ITERATIONS)
        return (time.perf_counter() - t0) * 1e3 / max(len(snaps), 1)
    finally:
        kfield._FIELDS[field] = kf


def _numpy_ms(field: EnergyField, dense: bool, rounds: int) -> float:
    """One sweep's local energies by the numpy engine (every free node's five positions at once)."""
    path = initial_path(field, field.settings.nodes)
    q = path[1:-1, None, :] + np.concatenate([np.zeros((1, 2)), 0.05 * np.eye(2), -0.05 * np.eye(2)])[None]
    prev, nxt = path[:-2, None, :], path[2:, None, :]
    n = len(path)
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        if dense:  # a keep mask of all ones takes the dense sum (the index is for the unmasked sum)
            keep = np.ones((len(q), 1, field.shapes.count), dtype=bool)
            field.local_energy(q, prev, nxt, n, keep)
        else:
            field.local_energy(q, prev, nxt, n)
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def far_scaling(sides: tuple[int, ...] = FAR_SIDES, rounds: int = 7) -> dict[str, Any]:
    """ms per iteration at each lattice side (medians of ``rounds``, the scenes and the two ways taking turns
    round by round; kernel with and without the index, numpy's sweep with its index and, up to
    :data:`DENSE_MAX` obstacles, dense)."""
    scenes = [far_scene(k) for k in sides]
    kern = [EnergyField(sc, engine="numba") for sc in scenes]
    for f in kern:  # warm: the kernel's scratch at this size
        _kernel_ms(f, True)
    times: dict[tuple[int, bool], list[float]] = {(i, ix): [] for i in range(len(scenes)) for ix in (True, False)}
    for _ in range(rounds):
        for i, f in enumerate(kern):
            for ix in (True, False):
                times[(i, ix)].append(_kernel_ms(f, ix))
    rows = []
    for i, sc in enumerate(scenes):
        m = len(sc.obstacles)
        nump = EnergyField(sc, engine="numpy")
        rows.append(
            {
                "obstacles": m,
                "near": 100,
                "kernel_indexed_ms": statistics.median(times[(i, True)]),
                "kernel_scan_ms": statistics.median(times[(i, False)]),
                "numpy_indexed_ms": _numpy_ms(nump, False, max(3, rounds // 2)),
                "numpy_dense_ms": _numpy_ms(nump, True, 3) if m <= DENSE_MAX else None,
            }
        )
    return {"nodes": FAR_NODES, "samples": 8, "iterations": FAR_ITERATIONS, "rounds": rounds, "rows": rows}


def far_section(out: dict[str, Any]) -> Section:
    def f(x: float | None) -> str:
        return "–" if x is None else f"{x:.3f}"

    rows = [
        [
            f"{r['obstacles']:,}",
            f(r["kernel_indexed_ms"]),
            f(r["kernel_scan_ms"]),
            f(r["numpy_indexed_ms"]),
            f(r["numpy_dense_ms"]),
        ]
        for r in out["rows"]
    ]
    first = out["rows"][0]
    note = "; ".join(
        f"{r['obstacles']:,}: × {r['kernel_indexed_ms'] / first['kernel_indexed_ms']:.2f} indexed, "
        f"× {r['kernel_scan_ms'] / first['kernel_scan_ms']:.2f} scanned"
        for r in out["rows"][1:]
    )
    return Section(
        title=(
            f"Cost per iteration against obstacles far from the path ({out['nodes']} nodes, {out['samples']} samples"
            f" per segment, the same 100 obstacles near it; medians of {out['rounds']})"
        ),
        columns=[
            "obstacles",
            "kernel ms / it, indexed",
            "kernel, every box scanned",
            "numpy sweep ms, indexed",
            "dense",
        ],
        rows=rows,
        notes=[f"Against 100 obstacles, kernel: {note}."],
    )


def far_bench(quick: bool = False) -> dict[str, Any]:
    """:func:`far_scaling` with its table rendered (``fds bench``'s part; ``quick``: 100 and 1,024, 3 rounds)."""
    out = far_scaling(FAR_SIDES[:2], 3) if quick else far_scaling()
    out["markdown"] = render([far_section(out)])
    return out
