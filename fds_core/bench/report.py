"""The bench's one section type and its one writer.

Every table ``fds bench`` prints is a :class:`Section`: a title, columns, rows of cells (already formatted),
notes (sentences after it) and targets (:func:`target`: each goal of the bench, the figure measured and
whether it is met), rendered by :func:`render`.  A bench part (the planners' speed, success on generated
scenes, the peers, the visualiser, start-up) returns its figures as a JSON object whose ``"markdown"`` is its
sections rendered; :func:`write` prints the parts, and writes them as ``bench.md`` and ``bench.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..text import dumps
from ..text import fmt as _fmt


@dataclass
class Section:
    """One table of the bench, with what is said around it."""

    title: str = ""  # a sentence or caption above the table ("" for none)
    columns: Sequence[str] = ()  # header cells (none: no table, the notes only)
    rows: Sequence[Sequence[str]] = ()  # formatted cells, one list per row
    notes: Sequence[str] = ()  # sentences after the table, one paragraph each
    targets: Sequence[dict[str, Any]] = ()  # :func:`target` rows, a table of their own after the notes
    align: str = ""  # per column: "l" or "r" (default: the first column left, the others right)
    targets_title: str = "target"  # the targets table's first header


def target(
    name: str, measured: float | None, goal: float | None, better: str = "lower", unit: str = ""
) -> dict[str, Any]:
    """A goal of the bench: ``measured`` against ``goal`` (``better`` is ``"lower"`` or ``"higher"``); ``met`` is
    None where either is missing, ``factor`` how far off (over 1: missed by that factor)."""
    if measured is None or goal is None or not math.isfinite(measured):
        return {
            "target": name,
            "measured": None if measured is None else _finite(measured),
            "goal": goal,
            "met": None,
            "unit": unit,
        }
    met = measured <= goal if better == "lower" else measured >= goal
    if better == "lower":
        factor = measured / goal if goal else None
    else:
        factor = goal / measured if measured else None
    return {"target": name, "measured": measured, "goal": goal, "met": met, "factor": factor, "unit": unit}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _met(t: dict[str, Any]) -> str:
    if t["met"] is None:
        return "–"
    if t["met"]:
        return "yes"
    if t["unit"] == "":  # a ratio or a rate: how far off, in points (hundredths)
        return f"no ({100 * (t['measured'] - t['goal']):+.1f} points)"
    return "no" if t.get("factor") is None else f"no ({t['factor']:.1f}× off)"


def _value(x: float | None, unit: str) -> str:
    """A target's figure and its unit; a dash alone where there is none."""
    text = _fmt(x, ".4g")
    return text if text == "–" or not unit else f"{text} {unit}"


def _table(columns: Sequence[str], rows: Sequence[Sequence[str]], align: str) -> list[str]:
    spec = align or "l" + "r" * (len(columns) - 1)
    lines = ["| " + " | ".join(columns) + " |", "|" + "".join(" ---: |" if a == "r" else " --- |" for a in spec)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def render(sections: Sequence[Section]) -> str:
    """The sections as Markdown, one blank line between blocks."""
    blocks: list[str] = []
    for s in sections:
        if s.title:
            blocks.append(s.title)
        if s.columns:
            blocks.append("\n".join(_table(s.columns, s.rows, s.align)))
        blocks.extend(s.notes)
        if s.targets:
            rows = [
                [
                    t["target"],
                    _value(t["measured"], t["unit"]),
                    _value(t["goal"], t["unit"]),
                    _met(t),
                ]
                for t in s.targets
            ]
            blocks.append("\n".join(_table([s.targets_title, "measured", "goal", "met"], rows, "lrrl")))
    return "\n\n".join(blocks)


@dataclass
class Part:
    """One part of ``fds bench``'s output: its key in ``bench.json``, its heading in ``bench.md``, its figures
    (with their ``"markdown"``) and, optionally, a figure drawer and the figure's file name."""

    key: str
    heading: str
    data: dict[str, Any]
    draw: Callable[[dict[str, Any], Path], bool] | None = None
    figure: str = ""
    caption: str = ""


def write(parts: Sequence[Part], out: str | Path | None, as_json: bool) -> str:
    """``fds bench``'s one writer: the parts as Markdown (or one JSON object, ``as_json``), returned for
    printing; with ``out``, also ``bench.md``, ``bench.json`` and the figures in that folder (made if need be).
    JSON is strict (:func:`fds_core.text.dumps`)."""
    d = Path(out) if out else None
    if d is not None:
        d.mkdir(parents=True, exist_ok=True)
    blocks = []
    for p in parts:
        block = f"## {p.heading}\n\n" + p.data["markdown"]
        if d is not None and p.draw is not None and p.draw(p.data, d / p.figure):
            block += f"\n\n![{p.caption or p.heading}]({p.figure})"
        blocks.append(block)
    text = "\n\n".join(blocks)
    data = {p.key: p.data for p in parts}
    if d is not None:
        (d / "bench.md").write_text(text + "\n", encoding="utf-8")
        (d / "bench.json").write_text(dumps(data, indent=1), encoding="utf-8")
    return dumps(data) if as_json else text
