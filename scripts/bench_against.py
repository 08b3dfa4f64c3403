"""Time every preset on this checkout and on an earlier commit, interleaved, and print the ratios.

    python scripts/bench_against.py b900922            # issue 10's "within 1.5x of the times at filing"
    python scripts/bench_against.py HEAD~3 --rounds 21

``fds bench`` times one planner; a target that compares two versions needs both measured in the same minutes
on this shared machine, or the machine's drift is what is measured.  So each version runs in a process of its
own (the commit checked out in a temporary git worktree, the same interpreter), the two take turns preset by
preset, and each turn times five plans back to back (warm caches) and keeps their median; the table shows the
median over the rounds.  The kernel is compiled once per version (numba caches it beside the sources).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

WORKER = r"""
import json, sys, time
from fds_core import plan
from fds_core.scenario import load_scenario, preset_names
scenes = {n: load_scenario(n) for n in preset_names()}
for sc in scenes.values():
    plan(sc)
print(json.dumps(sorted(scenes)), flush=True)
for line in sys.stdin:
    sc = scenes[line.strip()]
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        r = plan(sc)
        times.append((time.perf_counter() - t0) * 1e3)
    print(json.dumps([sorted(times)[2], r.iterations, r.collision_free]), flush=True)
"""


def _worker(tree: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(tree), FDS_KERNEL=os.environ.get("FDS_KERNEL", "numba"))
    return subprocess.Popen(
        [sys.executable, "-c", WORKER], cwd=tree, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ref", help="the commit to compare with (anything git rev-parse takes)")
    ap.add_argument("--rounds", type=int, default=15, help="turns per preset and version (default 15)")
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "rev-parse", "--short", args.ref], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="fds-bench-") as tmp:
        old = Path(tmp) / commit
        add = ["git", "worktree", "add", "--detach", str(old), commit]
        subprocess.run(add, cwd=ROOT, check=True, capture_output=True)
        try:
            print(f"compiling the kernel for {commit} and for this checkout (up to a minute each) ...", file=sys.stderr)
            procs = {"then": _worker(old), "now": _worker(ROOT)}
            names = {k: json.loads(p.stdout.readline()) for k, p in procs.items()}  # type: ignore[union-attr]
            presets = [n for n in names["now"] if n in names["then"]]
            ms: dict[tuple[str, str], list[float]] = {(k, n): [] for k in procs for n in presets}
            info: dict[tuple[str, str], tuple[int, bool]] = {}
            for r in range(args.rounds):
                print(f"round {r + 1}/{args.rounds}", file=sys.stderr, end="\r")
                for n in presets:
                    for k, p in procs.items():
                        p.stdin.write(n + "\n")  # type: ignore[union-attr]
                        p.stdin.flush()  # type: ignore[union-attr]
                        t, it, ok = json.loads(p.stdout.readline())  # type: ignore[union-attr]
                        ms[(k, n)].append(t)
                        info[(k, n)] = (it, ok)
            for p in procs.values():
                p.stdin.close()  # type: ignore[union-attr]
                p.wait()
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, capture_output=True)
    print(f"\n| preset | {commit}: ms (iterations) | now: ms (iterations) | now / {commit} |")
    print("| --- | ---: | ---: | ---: |")
    for n in presets:
        then, now = (statistics.median(ms[(k, n)]) for k in ("then", "now"))
        cells = [f"{statistics.median(ms[(k, n)]):.2f} ({info[(k, n)][0]})" for k in ("then", "now")]
        print(f"| {n} | {cells[0]} | {cells[1]} | {now / then:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
