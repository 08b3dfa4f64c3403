"""``fds reproduce``: the paper's experiments, figures, ``report.md`` and ``results.json``.

Each section of the paper is a function that runs its experiments, draws its
figures into the output folder and returns a :class:`Section` (markdown and
JSON-ready results): §3.1–3.2 (:mod:`~fds_core.reproduce.static`, the fixed and
variable step) and §3.3 (:mod:`~fds_core.reproduce.dynamic`), in that order in
:data:`SECTIONS`; :mod:`~fds_core.reproduce.figures` draws them.

The report states nothing it has not computed: every parameter it names comes
from the scenario it ran, every result from the runs, and every comparison in
its prose is worded from the numbers it compares
(:func:`fds_core.reproduce.common._cmp`), so the text cannot contradict its own
tables.  Only the paper's own numbers are constants (:data:`PAPER_STATIC`,
:data:`PAPER_TABLE1`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..text import MissingPart, Progress, dumps
from .common import PAPER_STATIC, PAPER_TABLE1, RUNS, Section, run_summary
from .dynamic import _crossing_step, dynamic_section
from .figures import draw_dynamic_figures, draw_static_figures
from .static import check_static_claims, static_section

__all__ = [
    "PAPER_STATIC",
    "PAPER_TABLE1",
    "RUNS",
    "SECTIONS",
    "Section",
    "_crossing_step",
    "check_static_claims",
    "draw_dynamic_figures",
    "draw_static_figures",
    "dynamic_section",
    "reproduce",
    "require_figures",
    "run_summary",
    "static_section",
]


SECTIONS: list[Callable[[Path, Progress], Section]] = [static_section, dynamic_section]


def require_figures() -> None:
    """:class:`~fds_core.text.MissingPart` unless matplotlib, which draws the figures, is installed."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingPart("fds reproduce (its figures)", "matplotlib", "report") from None


def reproduce(out: str | Path, progress: Progress = None) -> dict[str, Any]:
    """Run every section, write ``report.md``, ``results.json`` and the figures into ``out``."""
    require_figures()
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    sections = [make(outdir, progress) for make in SECTIONS]
    report = ["# Reproduction of the FDS paper", ""]
    for s in sections:
        report += [f"## {s.title}", "", s.markdown, ""]
    (outdir / "report.md").write_text("\n".join(report), encoding="utf-8")
    results = {s.title: s.results for s in sections}
    (outdir / "results.json").write_text(dumps(results, indent=1, default=_json_default), encoding="utf-8")
    return results


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(type(x).__name__)
