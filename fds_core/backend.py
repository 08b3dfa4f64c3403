"""Which engine runs the planner — numba's compiled kernel or numpy — and when the kernel loads.

Both engines take the same decisions (``tests/test_fast.py`` runs them side by side); they differ in cost.
The kernel plans 25–140× faster, but a process pays to get it: importing numba (~0.2 s) and loading the
compiled functions from numba's cache (~0.3–0.5 s; ~12 s to compile them the first time).  A one-off
``fds plan paper-static`` plans in ~40 ms with numpy, so for it the kernel costs ten times what it saves.

So :mod:`fds_core.kernel` does not import numba when ``fds_core`` is imported.  The engine is passed: each
:class:`~fds_core.energy.EnergyField` has one (``engine=``, ``"numba"`` or ``"numpy"``), and so does
:func:`fds_core.search.plan`.  A field given none takes the process's default, :func:`default`, chosen once,
the first time a planner asks: the kernel when numba is installed (this loads it), else numpy.  A process
that plans many times (the visualiser, ``fds bench``, a library user's loop) gets the kernel, and one that
never plans (``fds presets``, ``fds schema``) never imports numba.  The ``fds plan`` command chooses by the
size of the problem instead (:func:`plan_once`, :func:`choose`).

``FDS_KERNEL`` (environment): ``numpy`` never loads the kernel; ``numba`` loads it with ``fds_core``;
unset or ``auto``, as above.

Loading runs ``kernel.py`` again in its own module, with numba imported (as ``importlib.reload`` would),
under a lock; the default stays undecided until the whole module is there, so a planner thread that asks
meanwhile waits for it and gets the kernel, never a mixture.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import threading
import time
from dataclasses import dataclass
from types import ModuleType
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from .scenario import Scenario

#: Who evaluates the energy and runs the search: numba's compiled kernel or numpy (the same decisions).
Engine = Literal["numba", "numpy"]

_T_IMPORT = time.perf_counter()
_KERNEL = "fds_core.kernel"

#: What loading the kernel from numba's cache costs a process, in seconds (import and load; measured on
#: this project's 2-core machine: 0.5–0.7 s), and what compiling it costs when there is no cache yet.
LOAD_SECONDS = 0.6
COMPILE_SECONDS = 12.0
#: The numpy planner's cost per iteration, in ms: a constant plus a term per (node, segment sample,
#: obstacle neuron) — fitted on the same machine (0.45–25 ms per iteration over 20–400 nodes, 1–150
#: neurons; within 20 %).
NUMPY_MS_PER_ITERATION = 0.40
NUMPY_MS_PER_NEURON_SAMPLE = 0.00038
#: A plan whose first this-many iterations would cost numpy more than loading the kernel goes to the
#: kernel at once (few plans converge sooner).
MIN_ITERATIONS = 30


def policy() -> str:
    """``FDS_KERNEL``: ``numba``, ``numpy`` or ``auto`` (unset or anything else)."""
    v = os.environ.get("FDS_KERNEL", "").strip().lower()
    return v if v in ("numba", "numpy") else "auto"


def installed() -> bool:
    """Whether numba can be imported (without importing it)."""
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):  # pragma: no cover - a broken installation
        return False


class _Lock:
    lock = threading.RLock()
    loading = False  # True while kernel.py runs again, with numba, inside load()
    load_seconds: float | None = None  # what load() took, once it has run
    kernel: bool | None = None  # the process's default engine once chosen: True the kernel, False numpy


def numba_wanted() -> bool:
    """For kernel.py's import block: import numba now?"""
    if policy() == "numpy":
        return False
    wanted = _Lock.loading or policy() == "numba"
    if wanted and "numba" not in sys.modules:
        writable_cache()
    return wanted


def writable_cache() -> str | None:
    """Make ``NUMBA_CACHE_DIR`` usable when this process cannot write to it; the folder numba will use.

    numba uses a cache folder only if it can write there (it checks with a temporary file), and otherwise
    compiles again.  A read-only cache -- the Docker image's, compiled at build time and owned by root --
    is copied once into a folder of this user's (``$TMPDIR/fds-numba-cache-UID``), which numba then loads
    from and, on a machine whose CPU the cache does not fit, writes to.  Call before numba is imported.
    """
    src = os.environ.get("NUMBA_CACHE_DIR")
    if not src or not os.path.isdir(src):
        return src
    dirs = [src] + [os.path.join(src, d) for d in _listdir(src) if os.path.isdir(os.path.join(src, d))]
    if all(os.access(d, os.W_OK) for d in dirs):
        return src
    import shutil
    import tempfile

    dst = os.path.join(tempfile.gettempdir(), f"fds-numba-cache-{os.getuid()}")
    if not os.path.isdir(dst):
        part = f"{dst}.part-{os.getpid()}"
        try:
            shutil.copytree(src, part)
            os.rename(part, dst)  # another process may have won the race: its copy is as good
        except OSError:
            shutil.rmtree(part, ignore_errors=True)
    if os.path.isdir(dst):
        os.environ["NUMBA_CACHE_DIR"] = dst
        return dst
    return src


def _kernel() -> ModuleType:
    mod = sys.modules.get(_KERNEL)
    if mod is None:
        import importlib

        mod = importlib.import_module(_KERNEL)
    return mod


def loaded() -> bool:
    """Whether this process's default engine is the compiled kernel, loaded (without loading it)."""
    return _Lock.kernel is True


def name() -> Engine:
    """The process's default engine, or the one it will get once a planner asks."""
    if _Lock.kernel is None:
        return "numba" if policy() != "numpy" and installed() else "numpy"
    return "numba" if _Lock.kernel else "numpy"


def default() -> Engine:
    """The engine a planner uses when it is given none: chosen once per process, here, the first time it is
    asked (loading the kernel when that is the choice; see :func:`load`)."""
    return "numba" if load() is not None else "numpy"


def resolve(engine: Engine | None) -> Engine:
    """``engine``, or the process's :func:`default` for ``None``; ``"numba"`` loads the kernel if need be."""
    if engine is None:
        return default()
    if engine == "numba":
        with _Lock.lock:
            if _Lock.kernel is False and _kernel().__dict__.get("HAVE_NUMBA"):
                return engine  # loaded, though this process's default is numpy
            if load() is None:
                raise RuntimeError("the numba engine is not available here (numba missing or FDS_KERNEL=numpy)")
    elif engine != "numpy":
        raise ValueError(f"unknown engine {engine!r}: numba or numpy")
    return engine


def load() -> float | None:
    """Load the compiled kernel (import numba, load or compile every function); the seconds it took.

    ``None`` when this process plans with numpy: numba missing, ``FDS_KERNEL=numpy``, or numpy chosen
    before (:func:`use_numpy`).  Once per process; thread-safe (a second caller waits for the first).
    """
    with _Lock.lock:
        if _Lock.kernel is False or _Lock.loading:
            return None
        mod = _kernel()
        if _Lock.kernel is True:
            return _Lock.load_seconds
        if policy() == "numpy" or not installed():
            _Lock.kernel = False
            return None
        t0 = time.perf_counter()
        if not mod.__dict__.get("HAVE_NUMBA"):
            _Lock.loading = True
            try:
                # kernel.py again, in its own module (as importlib.reload does), now with numba: every
                # function then sees the same globals.  A planner thread that asks meanwhile waits here for
                # the lock, then gets the kernel.
                spec = mod.__spec__
                assert spec is not None and spec.loader is not None
                spec.loader.exec_module(mod)
            except BaseException:
                _Lock.kernel = False  # what is defined still plans (numpy); say why all the same
                raise
            finally:
                _Lock.loading = False
            if not mod.__dict__.get("HAVE_NUMBA"):  # numba is there but would not import: numpy
                _Lock.kernel = False
                return None
        mod.warm_up()  # load every function from numba's cache (or compile them) now, not in a plan
        _Lock.kernel = True
        _Lock.load_seconds = time.perf_counter() - t0
        return _Lock.load_seconds


def use_numpy() -> None:
    """Make numpy this process's default engine, unless one was chosen already (the kernel is not loaded)."""
    with _Lock.lock:
        if _Lock.kernel is None:
            _Lock.kernel = False


def cache_present() -> bool:
    """Whether numba's cache holds the kernel already (index files where numba looks for them)."""
    spec = importlib.util.find_spec(_KERNEL)
    if spec is None or spec.origin is None:  # pragma: no cover
        return False
    src = spec.origin
    dirs = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        base = os.environ["NUMBA_CACHE_DIR"]
        # numba's subfolder for a file: its parent folder's name and a hash of the full path
        dirs += [os.path.join(base, d) for d in _listdir(base)]
    dirs.append(os.path.join(os.path.dirname(src), "__pycache__"))
    cache_home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    base = os.path.join(cache_home, "numba")
    dirs += [os.path.join(base, d) for d in _listdir(base)]
    return any(f.startswith("kernel.") and f.endswith(".nbi") for d in dirs for f in _listdir(d))


def _listdir(d: str) -> list[str]:
    try:
        return os.listdir(d)
    except OSError:
        return []


def numpy_ms_per_iteration(scenario: Scenario) -> float:
    """The numpy planner's estimated cost of one iteration on ``scenario`` (see the constants above)."""
    from .energy import EnergyField

    field = EnergyField(scenario)
    neurons = 0
    for ob in scenario.obstacles:
        neurons += len(ob.polygon() or [ob])  # a neuron per edge; a circle is one
    n = scenario.planner.nodes
    return NUMPY_MS_PER_ITERATION + NUMPY_MS_PER_NEURON_SAMPLE * n * field.samples * max(neurons, 1)


@dataclass
class Choice:
    """What :func:`choose` decided: the engine, and for numpy the iterations it may take before the
    kernel would have been cheaper (``None``: no limit)."""

    backend: str
    budget: int | None = None
    reason: str = ""


def choose(scenario: Scenario) -> Choice:
    """numpy or the kernel for one plan of ``scenario`` in this process, by what each would cost.

    The kernel when it is loaded already; numpy when numba is missing or forced.  Otherwise the kernel
    costs its load (``LOAD_SECONDS``, or ``COMPILE_SECONDS`` without a cache) and numpy its iterations
    (:func:`numpy_ms_per_iteration`): if ``MIN_ITERATIONS`` of them cost more than the load, the kernel;
    else numpy, for as many iterations as the load would cost — a plan still running then is worth the
    kernel, and starts again on it (the same decisions, so the same result).  At worst that spends one
    load's worth of time twice; a small plan never pays for numba at all.
    """
    if loaded():
        return Choice("numba", reason="loaded")
    if policy() == "numpy" or not installed():
        return Choice("numpy", reason="numba not installed" if policy() != "numpy" else "FDS_KERNEL=numpy")
    if policy() == "numba":
        return Choice("numba", reason="FDS_KERNEL=numba")
    load_s = LOAD_SECONDS if cache_present() else COMPILE_SECONDS
    per_ms = numpy_ms_per_iteration(scenario)
    if per_ms * MIN_ITERATIONS > load_s * 1000.0:
        return Choice("numba", reason=f"{per_ms:.2f} ms per numpy iteration")
    return Choice("numpy", budget=max(int(load_s * 1000.0 / per_ms), MIN_ITERATIONS), reason="small problem")


def process_ms() -> float:
    """Milliseconds since this process started (Linux: from /proc; elsewhere since fds_core was imported)."""
    try:
        with open("/proc/self/stat", encoding="ascii") as f:
            after = f.read().rsplit(")", 1)[1].split()
        start = int(after[19]) / os.sysconf("SC_CLK_TCK")  # field 22: start time, clock ticks since boot
        now = time.clock_gettime(time.CLOCK_BOOTTIME)
        if now >= start:
            return (now - start) * 1000.0
    except (OSError, ValueError, IndexError, AttributeError):  # pragma: no cover - not Linux
        pass
    return (time.perf_counter() - _T_IMPORT) * 1000.0


def plan_once(scenario: Scenario, run: Any) -> tuple[Any, str, float]:
    """Plan ``scenario`` once with the engine :func:`choose` picks: ``run(scenario, cancel, on_iteration,
    engine)`` returns the result.  Returns the result, its engine and ``load_ms`` (from the process's start
    to the start of the plan returned: start-up, kernel loading, and a numpy start abandoned for the kernel).
    """
    choice = choose(scenario)
    if choice.backend == "numpy" and choice.budget is not None:
        count = [0]

        def seen(_st: Any) -> None:
            count[0] += 1

        budget = choice.budget
        load_ms = process_ms()
        result = run(scenario, lambda: count[0] >= budget, seen, "numpy")  # the default stays undecided
        if result.stop_reason != "cancelled":
            return result, "numpy", load_ms
        # a bigger plan than it looked: the kernel pays now
    elif choice.backend == "numpy":
        use_numpy()
    engine = default()
    load_ms = process_ms()
    return run(scenario, None, None, engine), engine, load_ms


def startup(runs: int = 7, say: Any = None) -> dict[str, Any]:
    """Whole-process times of a one-off ``fds plan paper-static`` against the interpreter's floor.

    Each command runs ``runs`` times in a fresh interpreter of this one, interleaved (so a busy machine
    weighs on all alike); medians of wall time and of CPU time (user + system, which other load on the
    machine disturbs less).  Figures, never pass/fail.
    """
    import resource
    import statistics
    import subprocess

    py = sys.executable
    plan = [py, "-m", "fds_core.cli", "plan", "paper-static"]
    env = {k: v for k, v in os.environ.items() if k != "FDS_KERNEL"}
    cases: dict[str, tuple[list[str], dict[str, str]]] = {
        "import numpy, pydantic": ([py, "-c", "import numpy, pydantic"], env),
        "fds plan paper-static": (plan, env),
        "fds plan paper-static, FDS_KERNEL=numpy": (plan, {**env, "FDS_KERNEL": "numpy"}),
    }
    if installed():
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
