"""Whole-process times of a one-off ``fds plan``: what a command costs from a fresh interpreter, start-up and
kernel loading included (``fds bench --startup``).  Figures, never pass/fail."""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import time
from typing import Any

from .kernel import setup


def startup(runs: int = 7, say: Any = None) -> dict[str, Any]:
    """Whole-process times of a one-off ``fds plan paper-static`` against the interpreter's floor.

    Each command runs ``runs`` times in a fresh interpreter of this one, interleaved (so a busy machine
    weighs on all alike); medians of wall time and of CPU time (user + system, which other load on the
    machine disturbs less).  Figures, never pass/fail.
    """
    py = sys.executable
    plan = [py, "-m", "fds_core.cli", "plan", "paper-static"]
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    cases: dict[str, tuple[list[str], dict[str, str]]] = {
        "import numpy, pydantic": ([py, "-c", "import numpy, pydantic"], env),
        "fds plan paper-static": (plan, env),
        "fds plan paper-static, FDS_KERNEL=numpy": (plan, {**env, "FDS_KERNEL": "numpy"}),
    }
    if setup.installed():
        cases["fds plan paper-static, FDS_KERNEL=numba"] = (plan, {**env, "FDS_KERNEL": "numba"})
    wall: dict[str, list[float]] = {k: [] for k in cases}
    cpu: dict[str, list[float]] = {k: [] for k in cases}
    for _ in range(runs):
        for key, (cmd, e) in cases.items():
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            subprocess.run(cmd, env=e, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
            wall[key].append((time.perf_counter() - t0) * 1000.0)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu[key].append((r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime) * 1000.0)
    floor_w = statistics.median(wall["import numpy, pydantic"])
    floor_c = statistics.median(cpu["import numpy, pydantic"])
    rows = []
    for key in cases:
        w, c = statistics.median(wall[key]), statistics.median(cpu[key])
        rows.append({"command": key, "wall_ms": w, "cpu_ms": c, "wall_x": w / floor_w, "cpu_x": c / floor_c})
    md = [
        f"One-off runs, whole process, median of {runs} (interleaved);"
        " × floor: against `python -c 'import numpy, pydantic'`.",
        "",
        "| command | wall | × floor | CPU (user+sys) | × floor |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    md += [
        f"| `{r['command']}` | {r['wall_ms']:.0f} ms | {r['wall_x']:.2f} | {r['cpu_ms']:.0f} ms | {r['cpu_x']:.2f} |"
        for r in rows
    ]
    return {"runs": runs, "rows": rows, "markdown": "\n".join(md)}
