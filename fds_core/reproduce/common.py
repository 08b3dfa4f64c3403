"""What the reproduction's sections share: the paper's own numbers, the section type, the report's wording.

Only the paper's numbers are constants (:data:`PAPER_STATIC`, :data:`PAPER_TABLE1`); every comparison in
the prose is worded from the numbers it compares (:func:`_cmp`), so the text cannot contradict its tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from ..result import PlanResult
from ..scenario import Scenario
from ..text import fmt

#: The paper's numbers for §3.1–3.2 (static scene, Figs. 3–5).
PAPER_STATIC = {
    "initial_energy": 15.51,
    "fixed_0.05": {"iterations": 74, "final_energy": 0.7424},
    "fixed_0.03": {"iterations": 118, "final_energy": 0.6015, "milestone": (97, 0.7346)},
    "variable": {"iterations": 79, "final_energy": 0.5595, "milestone": (26, 0.7408)},
}


RUNS = {
    "fixed_0.05": {"step_mode": "fixed", "step": 0.05},
    "fixed_0.03": {"step_mode": "fixed", "step": 0.03},
    "variable": {"step_mode": "variable", "l0": 1.0},
}


LABELS = {"fixed_0.05": "λ = 0.05", "fixed_0.03": "λ = 0.03", "variable": "l̂ = max(G)·1"}


@dataclass
class Section:
    title: str
    markdown: str
    results: dict[str, Any]
    figures: list[str] = field(default_factory=list)


def run_summary(r: PlanResult) -> dict[str, Any]:
    return {
        "iterations": r.iterations,
        "stop_reason": r.stop_reason,
        "initial_energy": r.initial_energy,
        "final_energy": r.final_energy,
        "energy_history": r.energy_history,
        "path": r.path.tolist(),
        "path_length": r.path_length,
        "min_clearance": r.min_clearance,
        "collision_free": r.collision_free,
        "elapsed_ms": r.elapsed_ms,
        "T": r.settings["T"],
    }


#: The report's cells: four decimals, an em dash where there is no number.
_fmt = partial(fmt, spec=".4f", missing="—")


def _cmp(a: float, b: float, lower: str = "lower", higher: str = "higher", level: str = "level with") -> str:
    """The word that makes "a <word> b" true of the numbers as the report prints them (4 decimals)."""
    x, y = round(a, 4), round(b, 4)
    return lower if x < y else higher if x > y else level


def _pt(p: Any) -> str:
    return "(" + ", ".join(f"{float(c):g}" for c in p) + ")"


#: The paper's Table 1 (§3.3).  Its row for steps 1–5 prints only four final energies; the missing one
#: is taken to be step 5's (the other four continue the rise the initial energies show).
PAPER_TABLE1: dict[str, list[Any]] = {
    "iterations": [1, 104, 160, 173, 116, 83, 33, 18, 12, 6, 5, 2, 1, 1, 1, 1, 1, 1, 1],
    "initial_energy": [
        0.0611,
        0.0991,
        0.1881,
        0.3594,
        0.6287,
        0.9707,
        1.3137,
        1.568,
        1.6637,
        1.5746,
        1.3246,
        0.9807,
        0.6329,
        0.3541,
        0.1727,
        0.0753,
        0.0309,
        0.013,
        0.0058,
    ],
    "final_energy": [
        0.0611,
        0.0724,
        0.0813,
        0.0961,
        None,
        0.2723,
        0.5111,
        0.8963,
        1.2984,
        1.2880,
        1.1337,
        0.9541,
        0.6329,
        0.3541,
        0.1727,
        0.0753,
        0.0309,
        0.0130,
        0.0058,
    ],
}


def _paper_finals() -> list[float]:
    return [float(PAPER_STATIC[k]["final_energy"]) for k in RUNS]  # type: ignore[index]


def _paper_steps() -> int:
    return len(PAPER_TABLE1["iterations"])


def _limits(sc: Scenario) -> dict[str, tuple[float, float]]:
    """A map figure's axis limits: the scenario's bounds."""
    b = sc.bounds
    return {"xlim": (b.xmin, b.xmax), "ylim": (b.ymin, b.ymax)}


def _cross(u: np.ndarray, v: np.ndarray) -> float:
    """The 2-D cross product ``u × v``: positive when ``v`` points to the left of ``u``."""
    return float(u[0] * v[1] - u[1] * v[0])
