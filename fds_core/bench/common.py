"""What the bench's parts share: the progress bar, the kernel's warm-up, the machine, medians, figures."""

from __future__ import annotations

import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import backend, kernel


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


def warm_up(bar: Bar | None) -> float:
    """Compile (or load) the kernel, saying so on the bar; the seconds it took."""
    if bar is not None:
        bar.show("compiling the kernel" if backend.name() == "numba" else "numpy planner (numba not installed)")
    compile_s = kernel.warm_up()
    if bar is not None:
        bar.step("kernel ready")
    return compile_s


def kernel_name() -> str:
    return "numba " + kernel.numba.__version__ if backend.loaded() else "numpy"


def machine() -> dict[str, Any]:
    return {
        "python": sys.version.split()[0],
        "numpy": np.__version__,
        "kernel": kernel_name(),
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "time": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def clean(d: dict[str, Any]) -> dict[str, Any]:
    """JSON-safe: NaN becomes null."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def median(xs: Sequence[float | int | None]) -> float | None:
    vals = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return statistics.median(vals) if vals else None


def pyplot() -> Any:
    """matplotlib's pyplot, drawing to files only; None without matplotlib (the figures are optional)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def save(plt: Any, fig: Any, path: Path) -> bool:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True
