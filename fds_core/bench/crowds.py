"""``fds bench --crowds``: the dynamic run among generated crowds, FDS against ORCA on the same scenes.

Each scene is :func:`fds_core.crowds.crowd_scene` (a 10 x 10 map, the robot corner to corner at 0.2 a step,
circles and rectangles shuttling between random points at 0.25–1.5 times its speed).  Both controllers are
judged by the same exact swept clearance of every step (:meth:`fds_core.motion.Motion.swept`): a run
succeeds when it reaches the goal with no step touching an obstacle.  Steps are compared with the
straight walk (the start–goal distance over the robot's speed, rounded up); planning time is per step
(FDS: the look ahead, the prediction, the plan and the checks that choose the move; ORCA: its velocity
update), in wall-clock time and in the stepping thread's CPU time; the targets are judged on CPU time,
which a machine shared with other work disturbs far less.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..crowds import crowd_scene, orca_available, run
from ..dynamics import SimulationResult
from ..text import Progress
from ..text import fmt as _fmt
from .common import clean, machine, median
from .report import Section, render, target

#: The crowd sizes and the scenes per size of the full table.
CROWD_COUNTS = (10, 30, 50)
CROWD_SEEDS = 12
#: The targets: planning per step at the largest crowd, milliseconds of CPU time.
MEDIAN_MS, P95_MS = 5.0, 25.0


def _one(sc: Any, controller: str) -> dict[str, Any]:
    r: SimulationResult = run(sc, controller)
    straight = math.ceil(math.dist(sc.start, sc.goal) / r.robot_speed - 1e-9)
    unsafe = sum(not s.safe for s in r.steps)
    return {
        "scene": sc.name,
        "controller": controller,
        "reached": r.reached_goal,
        "unsafe_steps": unsafe,
        "success": bool(r.reached_goal and unsafe == 0),
        "min_clearance": r.min_clearance if math.isfinite(r.min_clearance) else None,
        "steps": len(r.steps),
        "straight": straight,
        "ms": [s.planning_ms for s in r.steps],
        "cpu_ms": [s.cpu_ms for s in r.steps],
        "planned": sum(s.planned for s in r.steps) if controller == "fds" else None,
    }


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ms = [x for r in runs for x in r["ms"]]
    cpu = [x for r in runs for x in r["cpu_ms"]]
    clear = [r["min_clearance"] for r in runs if r["min_clearance"] is not None]
    return clean(
        {
            "runs": len(runs),
            "success": sum(r["success"] for r in runs) / max(len(runs), 1),
            "unsafe_steps": sum(r["unsafe_steps"] for r in runs),
            "min_clearance": min(clear) if clear else None,
            "steps_median": median([r["steps"] for r in runs]),
            "over_straight": median([r["steps"] / r["straight"] for r in runs]),
            "ms_median": float(np.median(ms)) if ms else None,
            "ms_p95": float(np.percentile(ms, 95)) if ms else None,
            "cpu_median": float(np.median(cpu)) if cpu else None,
            "cpu_p95": float(np.percentile(cpu, 95)) if cpu else None,
        }
    )


def crowds(progress: Progress = None, counts: Sequence[int] = CROWD_COUNTS, seeds: int = CROWD_SEEDS) -> dict[str, Any]:
    """The table's figures as one JSON object (with its ``"markdown"``)."""
    controllers = ["fds", "orca"] if orca_available() else ["fds"]
    runs: dict[str, list[dict[str, Any]]] = {}
    for n in counts:
        for seed in range(seeds):
            sc = crowd_scene(n, seed)
            for c in controllers:
                if progress is not None:
                    progress(f"crowds: {n} obstacles, seed {seed}, {c}")
                runs.setdefault(f"{n}/{c}", []).append(_one(sc, c))
    table = {key: _summary(v) for key, v in runs.items()}
    data: dict[str, Any] = {
        "machine": machine(),
        "counts": list(counts),
        "seeds": seeds,
        "controllers": controllers,
        "table": table,
        "runs": [{k: v for k, v in r.items() if k not in ("ms", "cpu_ms")} for v in runs.values() for r in v],
    }
    data["targets"] = _targets(runs, counts, controllers)
    data["markdown"] = render(_sections(data))
    return data


def _paired_steps(runs: dict[str, list[dict[str, Any]]], n: int) -> tuple[float | None, float | None, int]:
    """Median steps of FDS and of ORCA over the scenes of ``n`` obstacles where ORCA succeeded."""
    orca = {r["scene"]: r for r in runs.get(f"{n}/orca", []) if r["success"]}
    fds = [r for r in runs.get(f"{n}/fds", []) if r["scene"] in orca]
    if not fds:
        return None, None, 0
    return median([r["steps"] for r in fds]), median([orca[r["scene"]]["steps"] for r in fds]), len(fds)


def _targets(runs: dict[str, list[dict[str, Any]]], counts: Sequence[int], controllers: list[str]) -> list[Any]:
    out = []
    for n in counts:
        s = _summary(runs[f"{n}/fds"])
        out.append(target(f"FDS success at {n} obstacles (no unsafe step)", s["success"], 1.0, "higher"))
        if "orca" in controllers:
            f, o, k = _paired_steps(runs, n)
            out.append(target(f"FDS steps at {n}, median over the {k} scenes ORCA clears", f, o, unit="steps"))
    big = _summary(runs[f"{max(counts)}/fds"])
    out.append(target(f"FDS planning per step at {max(counts)}, median (CPU)", big["cpu_median"], MEDIAN_MS, unit="ms"))
    out.append(target(f"FDS planning per step at {max(counts)}, p95 (CPU)", big["cpu_p95"], P95_MS, unit="ms"))
    return out


def _sections(data: dict[str, Any]) -> list[Section]:
    rows = []
    for n in data["counts"]:
        for c in data["controllers"]:
            s = data["table"][f"{n}/{c}"]
            rows.append(
                [
                    str(n),
                    "FDS (predicted)" if c == "fds" else "ORCA (pyrvo)",
                    f"{100 * s['success']:.0f} %",
                    str(s["unsafe_steps"]),
                    _fmt(s["min_clearance"], ".3f"),
                    _fmt(s["steps_median"], ".0f"),
                    _fmt(s["over_straight"], ".3f"),
                    _fmt(s["ms_median"], ".2f"),
                    _fmt(s["ms_p95"], ".2f"),
                    _fmt(s["cpu_median"], ".2f"),
                    _fmt(s["cpu_p95"], ".2f"),
                ]
            )
    notes = [
        f"{data['seeds']} generated scenes per crowd size; the same scenes for every controller, every step of"
        " each checked by the same exact swept clearance. Success: the goal reached with no unsafe step."
        " Steps over straight: the run's steps over the straight walk's. Times are per step, pooled over the"
        " runs, on a machine shared with other work: wall-clock (ms) and the stepping thread's CPU time, on"
        " which the targets are judged."
    ]
    if "orca" not in data["controllers"]:
        notes.append("ORCA is left out: the `peers` extra (PyPI `pyrvo`) is not installed.")
    columns = [
        "obstacles",
        "controller",
        "success",
        "unsafe steps",
        "min clearance",
        "steps (median)",
        "over straight",
        "ms/step median",
        "ms/step p95",
        "CPU ms/step median",
        "CPU ms/step p95",
    ]
    return [Section(columns=columns, rows=rows, notes=notes, targets=data["targets"], align="llrrrrrrrrr")]
