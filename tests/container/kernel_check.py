"""Run inside the image by tests/container/smoke.sh (``python -c "$(cat kernel_check.py)"``), in a fresh
container with FDS_KERNEL=numba: one ``fds plan paper-static --json`` on the compiled kernel, then one JSON
line saying which numba cache it used and whether anything had to be compiled (a new file in that cache).
"""

import json
import os
import sys


def entries(d: str) -> list[str]:
    """The cache's files, by their path inside it (numba keeps a folder per source file's path)."""
    return sorted(
        os.path.relpath(os.path.join(r, f), d) for r, _, fs in os.walk(d) for f in fs if f.endswith((".nbi", ".nbc"))
    )


image = os.environ["NUMBA_CACHE_DIR"]
before = entries(image)
if not before:
    sys.exit(f"no kernel in the image's cache {image}")
from fds_core.cli import main  # noqa: E402  (after the cache is listed, before numba can touch it)

main(["plan", "paper-static", "--json"])
used = os.environ["NUMBA_CACHE_DIR"]
info = {
    "image_cache": image,
    "used_cache": used,
    "image_entries": len(before),
    "compiled": sorted(set(entries(used)) - set(before)),
    "uid": os.getuid(),
}
print(json.dumps(info))
