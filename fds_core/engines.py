"""Which engine runs a planner — numba's compiled kernel or numpy — and when the kernel loads.

Both engines take the same decisions (``tests/test_fast.py`` runs them side by side); they differ in cost.
The kernel plans 25–140× faster, but a process pays to get it: importing numba (~0.2 s) and loading the
compiled functions from numba's cache (~0.3–0.5 s; ~12 s to compile them the first time).

The engine is passed: each :class:`~fds_core.energy.EnergyField` has one (``engine=``, ``"numba"`` or
``"numpy"``), which every planner, the roadmap and the clearance ask for, and so does
:func:`fds_core.search.plan`.  A field given none takes the process's default, :func:`default`, chosen once,
the first time it is asked: the kernel when numba is installed (this loads it), else numpy.  A process that
plans many times (the visualiser, ``fds bench``, a library user's loop) gets the kernel, and one that never
plans (``fds presets``, ``fds schema``) never imports numba.  :mod:`fds_core.backend` chooses by the size of
a problem instead, for a one-off ``fds plan``.

``FDS_KERNEL`` (environment, read once: :data:`fds_core.kernel.setup.POLICY`): ``numpy`` never loads the
kernel; ``numba`` always chooses it; unset or ``auto``, as above.

Loading imports the kernel's compiled modules (once: a module is never executed again) and runs
:func:`fds_core.kernel.warm.warm_up`, under a lock; the default stays undecided until the kernel is ready, so
a planner thread that asks meanwhile waits for it and gets the kernel, never a mixture.

The visualiser's server starts with :func:`load_for_serving`: where numba's cache holds the kernel it waits for
the load (about 0.7 s of CPU) before serving its page, so that the load does not share the GIL with the first
tab; on an empty cache it waits for nothing.  A load in the background (:func:`load_in_background`) on an
empty cache compiles in a child process first (:func:`compile_in_child`: the same warm-up, the same
``NUMBA_CACHE_DIR``), so that numba's compile does not hold this process's GIL beside the first tab's numpy
plan; this process then loads the kernel from the cache the child wrote (~0.5 s).  Where the child fails or
cannot start, this process compiles as before, and says so on stderr.  The child runs at a lower priority
(:data:`CHILD_NICE`) and ends when this process does (it reads its stdin to the end).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from typing import ClassVar, Literal

from . import geometry
from .geometry import Array, Shapes
from .kernel import setup

#: Who evaluates the energy and runs the search: numba's compiled kernel or numpy (the same decisions).
Engine = Literal["numba", "numpy"]


def policy() -> str:
    """``FDS_KERNEL`` as this process read it: ``numba``, ``numpy`` or ``auto``."""
    return setup.POLICY


def installed() -> bool:
    """Whether numba can be imported (without importing it)."""
    return setup.installed()


class _State:
    lock = threading.RLock()
    load_seconds: float | None = None  # what load() took, once it has run
    kernel: bool | None = None  # the process's default engine once chosen: True the kernel, False numpy
    loading = False  # the kernel is being imported and loaded or compiled, now
    background: threading.Thread | None = None  # load_in_background's thread, once started
    then: ClassVar[list[Callable[[], None]]] = []  # called once the background load has ended
    compiled_by: str | None = None  # "child" once a child process compiled the kernel, "failed" if it did not
    child: subprocess.Popen[bytes] | None = None  # compile_in_child's process, while it runs


def loaded() -> bool:
    """Whether this process's default engine is the compiled kernel, loaded (without loading it)."""
    return _State.kernel is True


def name() -> Engine:
    """The process's default engine, or the one it will get once a planner asks."""
    if _State.kernel is None:
        return "numba" if policy() != "numpy" and installed() else "numpy"
    return "numba" if _State.kernel else "numpy"


def default() -> Engine:
    """The engine a planner uses when it is given none: chosen once per process, here, the first time it is
    asked (loading the kernel when that is the choice; see :func:`load`)."""
    return "numba" if load() is not None else "numpy"


def resolve(engine: Engine | None) -> Engine:
    """``engine``, or the process's :func:`default` for ``None``; ``"numba"`` loads the kernel if need be."""
    if engine is None:
        return default()
    if engine == "numba":
        with _State.lock:
            if _State.kernel is False and _State.load_seconds is not None:
                return engine  # loaded, though this process's default is numpy
            if load() is None and _load_anyway() is None:
                raise RuntimeError("the numba engine is not available here (numba missing or FDS_KERNEL=numpy)")
    elif engine != "numpy":
        raise ValueError(f"unknown engine {engine!r}: numba or numpy")
    return engine


def load(elsewhere: bool = False) -> float | None:
    """Load the compiled kernel (import numba, load or compile every function); the seconds it took.

    ``None`` when this process plans with numpy: numba missing, ``FDS_KERNEL=numpy``, or numpy chosen
    before (:func:`use_numpy`).  Once per process; thread-safe (a second caller waits for the first).
    ``elsewhere``: on an empty cache, compile in a child process first (:func:`compile_in_child`).
    """
    with _State.lock:
        if _State.kernel is False:
            return None
        if _State.kernel is True:
            return _State.load_seconds
        seconds = _load_anyway(elsewhere)
        _State.kernel = seconds is not None
        return seconds


def _load_anyway(elsewhere: bool = False) -> float | None:
    """Import and warm the kernel whatever this process's default; ``None`` where numba is not there."""
    with _State.lock:
        if _State.load_seconds is not None:
            return _State.load_seconds
        if policy() == "numpy" or not installed():
            return None
        t0 = time.perf_counter()
        _State.loading = True
        try:
            if elsewhere and not _cache_holds_kernel():
                _State.compiled_by = compile_in_child()
            if setup.numba_module() is None:  # numba is there but would not import: numpy
                return None
            from .kernel import warm  # imports numba's compiled modules: only a process that plans on them

            warm.warm_up()  # load every function from numba's cache (or compile them) now, not in a plan
        finally:
            _State.loading = False
        _State.load_seconds = time.perf_counter() - t0
        return _State.load_seconds


def loading() -> bool:
    """Whether the kernel is being loaded (or compiled, the first time) right now."""
    return _State.loading


def available() -> Engine:
    """The engine a plan may use now without waiting for the kernel: the kernel once loaded; numpy while it
    loads (the load started here, in the background, if nobody has started it) or where this process plans
    with numpy.  ``FDS_KERNEL=numba``: the kernel, waiting for it.  The visualiser plans with this, so a first
    tab on a fresh install gets a path at once while numba compiles (about 25 s of CPU, once)."""
    if _State.kernel is not None:
        return "numba" if _State.kernel else "numpy"
    if policy() == "numba":
        return resolve(None)
    if policy() == "numpy" or not installed():
        return "numpy"
    load_in_background()
    return "numpy"


def load_in_background(then: Callable[[], None] | None = None) -> None:
    """Start :func:`load` in a thread of its own, once per process; ``then`` is called when it has ended
    (at once, here, if it has already)."""
    call_now = False
    with _Background.lock:
        if then is not None:
            if _Background.ended:
                call_now = True
            else:
                _State.then.append(then)
        if _State.background is None:
            _State.loading = _State.kernel is None  # from now: a caller that asks next sees it loading
            _State.background = threading.Thread(target=_load_then_tell, name="kernel-load", daemon=True)
            _State.background.start()
    if call_now and then is not None:
        then()


class _Background:
    lock = threading.Lock()
    ended = False
    done = threading.Event()  # set when the background load has ended


#: Seconds a server waits, before it serves its page, for the kernel to load from numba's cache.
CACHED_LOAD_WAIT = 10.0


def load_for_serving(wait: float = CACHED_LOAD_WAIT) -> bool:
    """A server's start: the kernel's load begun in the background (:func:`load_in_background`) and, where
    numba's cache holds the kernel, waited for, at most ``wait`` seconds, before the server serves its page;
    whether the kernel is loaded on return.

    Loading from the cache costs about 0.7 s of CPU, most of it holding the GIL: begun beside the first tab, it
    slowed the page's delivery (0.19 → 0.70 s) and the first plan, which then ran on numpy under the "first start
    only" note though nothing was compiling.  An empty cache is not waited for: the kernel compiles in a child
    process (tens of seconds) while the first tabs plan with numpy.  A cache that turns out stale compiles in the
    background beyond ``wait``, as an empty one would (in this process)."""
    if policy() == "numpy" or not installed() or _State.kernel is not None:
        return loaded()
    cached = _cache_holds_kernel()
    load_in_background()
    if cached:
        _Background.done.wait(wait)
    return loaded()


def _load_then_tell() -> None:
    try:
        load(elsewhere=True)
    except Exception:  # numpy plans on; the next plan that asks for the kernel says why
        pass
    finally:
        _State.loading = False
        with _Background.lock:
            _Background.ended = True
            _Background.done.set()
            waiting, _State.then = _State.then, []
        for fn in waiting:
            fn()


def _cache_holds_kernel() -> bool:
    """Whether the cache numba will use holds the kernel: ``NUMBA_CACHE_DIR`` (made writable) when it is set,
    which numba then uses alone; else :func:`fds_core.kernel.setup.cache_present`'s folders."""
    base = setup.writable_cache()
    if not base:
        return setup.cache_present()
    dirs = [os.path.join(base, d) for d in setup.listdir(base)]
    return any(f.split(".")[0] in setup.COMPILED and f.endswith(".nbi") for d in dirs for f in setup.listdir(d))


#: How much the child process lowers its own priority (``os.nice``, and its session's scheduling group's where
#: Linux has autogroups: a browser runs in a group of its own, which a plain nice would not yield to): on a
#: 2-core machine its compile (about 25 s of CPU) otherwise takes a core from the browser drawing the first tab
#: and the server planning it.
CHILD_NICE = 10
#: What the child process runs: the kernel's warm-up, at a lower priority, ended early when its parent ends
#: (its stdin closes).
CHILD_CODE = """
import os, sys, threading
def _parent_gone():
    while os.read(0, 4096):
        pass
    os._exit(3)
threading.Thread(target=_parent_gone, daemon=True).start()
try:
    os.nice(CHILD_NICE)  # background work: the browser drawing the first tab and the server come first
except OSError:
    pass
try:  # where Linux groups processes by session for scheduling, the nice above counts only within this session
    with open("/proc/self/autogroup", "w") as f:
        f.write("CHILD_NICE")
except OSError:
    pass
from fds_core.kernel import warm
warm.warm_up()  # numba has written every function's cache file when this returns
sys.stderr.flush()
os._exit(0)  # not the interpreter's shutdown, with the thread above blocked in its read
""".replace("CHILD_NICE", str(CHILD_NICE))
#: Seconds the child may take before this process gives up on it and compiles itself.
CHILD_TIMEOUT = 900.0


def compiled_by() -> str | None:
    """How this process's background load found the kernel compiled: ``"child"`` by a child process,
    ``"failed"`` where the child failed (this process compiled it), ``None`` where no child was run."""
    return _State.compiled_by


def compile_in_child() -> str:
    """Compile the kernel into numba's cache in a child process (this interpreter, this environment, the
    cache made writable first); ``"child"`` when it succeeded, ``"failed"`` (said on stderr) when it did not."""
    setup.writable_cache()  # the child's NUMBA_CACHE_DIR: the folder this process will load from
    env = {**os.environ, "FDS_KERNEL": "numba"}
    src = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
    why = ""
    try:
        with tempfile.TemporaryFile() as err:
            cmd = [sys.executable, "-c", CHILD_CODE]
            child = subprocess.Popen(  # a session of its own: its own scheduling group, at a low priority
                cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=err, env=env, start_new_session=True
            )
            _State.child = child
            try:
                rc = child.wait(timeout=CHILD_TIMEOUT)
            except subprocess.TimeoutExpired:
                child.kill()
                rc = child.wait()
                why = f"no result in {CHILD_TIMEOUT:.0f} s"
            finally:
                _State.child = None
                if child.stdin is not None:
                    child.stdin.close()
            if rc == 0:
                return "child"
            err.seek(0)
            tail = err.read().decode(errors="replace").strip().splitlines()[-1:]
            why = why or f"exit status {rc}" + (f": {tail[0][:200]}" if tail else "")
    except OSError as e:
        why = f"could not start it: {e}"
    print(
        f"FDS Planner: compiling the fast planner in a child process failed ({why}); compiling it in this process",
        file=sys.stderr,
        flush=True,
    )
    return "failed"


def warm_up() -> float:
    """:func:`load`, for a caller that only wants the kernel ready where this process plans on it: the seconds
    loading took, 0 where the process plans with numpy."""
    return load() or 0.0


def use_numpy() -> None:
    """Make numpy this process's default engine, unless one was chosen already (the kernel is not loaded)."""
    with _State.lock:
        if _State.kernel is None:
            _State.kernel = False


def path_clearance(engine: Engine, shapes: Shapes, path: Array) -> float:
    """The polyline's exact clearance (:func:`fds_core.geometry.path_clearance`) by ``engine``: the kernel's
    compiled geometry (the same formulas, numpy's values to the bit, ~60× faster) or numpy's."""
    if engine != "numba" or len(path) < 2:
        return geometry.path_clearance(shapes, path)
    from .kernel import exact  # numba's compiled geometry: only a process that plans on the kernel

    return exact.path_clearance(shapes, path)
