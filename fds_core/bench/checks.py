"""What one validity check costs OMPL's peers: numpy's reference checker against shapely's, on the checks
RRT-Connect really asks.

On each scene RRT-Connect (with OMPL's simplifier) plans once, its every state and motion check recorded;
then both checkers answer the same recorded checks, in interleaved batches, each batch timed by the thread's
CPU clock: the medians, in µs per state check and per motion check, and the answers compared.  Then the
whole plan, with each checker in turn (interleaved, ``rounds`` each): its median CPU ms.

``python -m fds_core.bench.checks`` prints the table (``docs/performance.md`` quotes it).
"""

from __future__ import annotations

import contextlib
import statistics
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from .. import peers, validity
from ..scenario import Scenario, load_scenario
from ..scenes import generated_scene
from .maps import make_map, pairs, scene

#: Checks timed together (one batch), and batches per checker.
BATCH = 50
BATCHES = 15


class _Recorder:
    """A checker that records the checks it answers."""

    def __init__(self, inner: validity.NumpyChecks | validity.ShapelyChecks) -> None:
        self.inner = inner
        self.asked_states: list[tuple[float, float]] = []
        self.asked_motions: list[tuple[tuple[float, float], tuple[float, float]]] = []
        self.states = self.motions = 0

    def state(self, s: Any) -> bool:
        self.asked_states.append((float(s[0]), float(s[1])))
        self.states += 1
        return self.inner.state(s)

    def motion(self, a: Any, b: Any) -> bool:
        self.asked_motions.append(((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))
        self.motions += 1
        return self.inner.motion(a, b)


@contextlib.contextmanager
def _checker(make: Callable[[Scenario], Any]) -> Iterator[None]:
    """Within the block, the peers plan with the checker ``make`` builds."""
    before = validity.checker
    validity.checker = make  # type: ignore[assignment]
    try:
        yield
    finally:
        validity.checker = before  # type: ignore[assignment]


def scenes() -> list[tuple[str, Scenario]]:
    """A preset, a generated scene of 80 obstacles, and three maps of the maps bench (64², 256², the SLAM map)."""
    out = [("paper-static", load_scenario("paper-static"))]
    out.append(("generated, 80 obstacles", generated_scene(4, size=100.0, obstacles=80).scenario))
    for kind, side in (("maze", 64), ("warehouse", 256), ("slam", 384)):
        grid = make_map(kind, side, seed=1)
        s, g = pairs(grid, 1, seed=1001, radius=0.0)[0]
        out.append((f"{kind} {side}²", scene(grid, s, g, 0.0, f"{kind}-{side}")))
    return out


def _per_check_us(check: Callable[..., bool], asked: Sequence[Any], star: bool) -> list[float]:
    """One batch of ``asked`` through ``check``: µs a check (thread CPU time)."""
    t = time.thread_time_ns()
    for q in asked:
        check(*q) if star else check(q)
    return [(time.thread_time_ns() - t) / 1e3 / max(len(asked), 1)]


def measure(name: str, sc: Scenario, rounds: int = 3, budget: float = 5.0) -> dict[str, Any]:
    """One scene's row (see the module's doc)."""
    recorders: list[_Recorder] = []

    def recording(s: Scenario) -> _Recorder:
        recorders.append(_Recorder(validity.ShapelyChecks(s)))
        return recorders[-1]

    with _checker(recording):
        peers.ompl_plan(sc, "rrtconnect", budget=budget, seed=1)
    rec = recorders[0]
    old, new = validity.NumpyChecks(sc), validity.ShapelyChecks(sc)
    times: dict[str, list[float]] = {k: [] for k in ("old_state", "new_state", "old_motion", "new_motion")}
    for i in range(BATCHES):  # interleaved batches over the recorded checks
        s = rec.asked_states[(i * BATCH) % max(len(rec.asked_states), 1) :][:BATCH]
        m = rec.asked_motions[(i * BATCH) % max(len(rec.asked_motions), 1) :][:BATCH]
        times["old_state"] += _per_check_us(old.state, s, False)
        times["new_state"] += _per_check_us(new.state, s, False)
        times["old_motion"] += _per_check_us(old.motion, m, True)
        times["new_motion"] += _per_check_us(new.motion, m, True)
    same = [old.state(q) for q in rec.asked_states] == [new.state(q) for q in rec.asked_states] and [
        old.motion(*q) for q in rec.asked_motions
    ] == [new.motion(*q) for q in rec.asked_motions]
    plan_ms: dict[str, list[float]] = {"numpy": [], "shapely": []}
    ends: dict[str, set[str]] = {"numpy": set(), "shapely": set()}
    for _ in range(rounds):
        for label, make in (("numpy", validity.NumpyChecks), ("shapely", validity.ShapelyChecks)):
            with _checker(make):
                t = time.thread_time()
                r = peers.ompl_plan(sc, "rrtconnect", budget=budget, seed=1)
                plan_ms[label].append((time.thread_time() - t) * 1000.0)
                ends[label].add(r.stop_reason.replace("_", " "))
    return {
        "scene": name,
        "obstacles": sc.obstacle_count,
        "state_checks": len(rec.asked_states),
        "motion_checks": len(rec.asked_motions),
        **{f"{k}_us": statistics.median(v) for k, v in times.items()},
        "same_answers": same,
        "plan_ms_numpy": statistics.median(plan_ms["numpy"]),
        "plan_ms_shapely": statistics.median(plan_ms["shapely"]),
        "ends": f"{', '.join(sorted(ends['numpy']))} → {', '.join(sorted(ends['shapely']))}",
    }


def table(rows: Sequence[dict[str, Any]]) -> str:
    head = (
        "| scene | obstacles | checks (states, motions) | µs a state check: numpy → shapely | µs a motion check:"
        " numpy → shapely | same answers | RRTConnect + simplify, CPU ms: numpy → shapely | its end |\n"
        "| --- | ---: | ---: | ---: | ---: | --- | ---: | --- |"
    )
    lines = [
        f"| {r['scene']} | {r['obstacles']} | {r['state_checks']}, {r['motion_checks']} |"
        f" {r['old_state_us']:.1f} → {r['new_state_us']:.1f} | {r['old_motion_us']:.1f} → {r['new_motion_us']:.1f} |"
        f" {'yes' if r['same_answers'] else '**no**'} | {r['plan_ms_numpy']:.1f} → {r['plan_ms_shapely']:.1f} |"
        f" {r['ends']} |"
        for r in rows
    ]
    return "\n".join([head, *lines])


def main() -> None:
    import os

    if not peers.available():
        raise SystemExit(peers.INSTALL_HINT)
    rows = [measure(name, sc) for name, sc in scenes()]
    print(table(rows))
    print(f"\nload average {', '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
