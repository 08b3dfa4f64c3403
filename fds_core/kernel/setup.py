"""The kernel's compile set-up: whether numba is there, when it is imported, and how functions compile.

Importing this module costs nothing: numba (~0.2 s to import) is imported by :func:`numba_module`, the first
time a compiled module of the kernel is imported (:mod:`.density`, :mod:`.sweep`, :mod:`.exact`), and never
when ``FDS_KERNEL=numpy``.  Without numba, :func:`jit` leaves a function as it is: the kernel's functions then
run as plain Python (slowly, with the same results), which is how the tests run them where numba is missing.

``FDS_KERNEL`` is read once, when this module is imported (:data:`POLICY`).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import tempfile
from types import ModuleType
from typing import Any


def _policy() -> str:
    v = os.environ.get("FDS_KERNEL", "").strip().lower()
    return v if v in ("numba", "numpy") else "auto"


#: ``FDS_KERNEL`` as this process read it: ``numba``, ``numpy`` or ``auto`` (unset or anything else).
POLICY = _policy()


def installed() -> bool:
    """Whether numba can be imported (without importing it)."""
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):  # pragma: no cover - a broken installation
        return False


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
    dirs = [src] + [os.path.join(src, d) for d in listdir(src) if os.path.isdir(os.path.join(src, d))]
    if all(os.access(d, os.W_OK) for d in dirs):
        return src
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


def listdir(d: str) -> list[str]:
    try:
        return os.listdir(d)
    except OSError:
        return []


class _Numba:
    tried = False
    module: ModuleType | None = None


def numba_module() -> ModuleType | None:
    """numba, imported the first time this is called (its cache made writable first, its CPU features set);
    ``None`` when numba is missing, will not import, or ``FDS_KERNEL=numpy``."""
    if _Numba.tried:
        return _Numba.module
    _Numba.tried = True
    if POLICY == "numpy" or not installed():
        return None
    writable_cache()
    try:
        import numba
    except ImportError:  # pragma: no cover - numba present but broken
        return None
    config: Any = numba.config
    if config.CPU_FEATURES is None and os.environ.get("FDS_WIDE_VECTORS", "1") != "0":
        # LLVM prefers 256-bit vectors even where AVX-512 exists; the kernel's loops run ~30 % faster at 512.
        # Set before anything is compiled (the cache keys on these features, so caches never mix).
        import llvmlite.binding as ll

        features = ll.get_host_cpu_features().flatten()
        if "+avx512f" in features.split(","):
            config.CPU_FEATURES = features + ",-prefer-256-bit"
    _Numba.module = numba
    return numba


def jit(contract: bool = True, **kw: Any) -> Any:
    """numba's ``njit`` as the kernel uses it (``cache=True``, ``nogil=True``: the visualiser's planner thread
    does not hold the GIL).  ``contract``: let LLVM fuse ``a·b + c`` into one rounding (the sweep's loops);
    off, every operation rounds as numpy's do (exact geometry, which must give numpy's values to the bit: a
    clearance of 1e-17 is still a collision-free path).  Without numba, the function itself."""

    def wrap(fn: Any) -> Any:
        nb = numba_module()
        if nb is None:
            return fn
        fastmath = {"contract"} if contract else False
        return nb.njit(cache=True, nogil=True, fastmath=fastmath, error_model="numpy", **kw)(fn)

    return wrap


#: The kernel's modules whose functions numba compiles and caches (their cache files start with these names).
COMPILED = ("density", "sweep", "exact", "grid")


def cache_present() -> bool:
    """Whether numba's cache holds the kernel already (index files where numba looks for them)."""
    here = os.path.dirname(os.path.abspath(__file__))
    dirs = []
    if os.environ.get("NUMBA_CACHE_DIR"):
        base = os.environ["NUMBA_CACHE_DIR"]
        # numba's subfolder for a source folder: its name and a hash of the full path
        dirs += [os.path.join(base, d) for d in listdir(base)]
    dirs.append(os.path.join(here, "__pycache__"))
    cache_home = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    base = os.path.join(cache_home, "numba")
    dirs += [os.path.join(base, d) for d in listdir(base)]
    return any(f.split(".")[0] in COMPILED and f.endswith(".nbi") for d in dirs for f in listdir(d))
