"""Issue 22's F1 and F9 replayed against the running server of :mod:`soak_findings`, while its other client works.

* **F1** (memory): two clients each upload 500 convex 64-vertex polygons (about 580 kB, inside every cap, the
  default settings). Before the fix the surface alone made 2.43 GiB temporaries and two such uploads ended
  the server. The replay waits for both sessions' surfaces and plans, and the row gives the peak and settled
  memory of the process.
* **F9** (CPU): one client uploads 500 circles with ``support: null``, then another 500 convex 64-vertex
  polygons with ``support: null`` (before the fix 5–6 s and 17 s an iteration, up to 100,000 iterations: a core
  for hours). The scenario asks for a CPU time budget (``--heavy-budget``, 10 s by default; 0 asks for none, and
  the server's own cap of 60 s applies). The replay waits for the plan to end and reports its
  ``stop_reason``, iterations and the CPU seconds its planning thread spent, read from ``/proc``.
  Then a new edit (a preset) is timed from the moment it is sent to the moment the session plans it,
  while a heavy plan is under way.

Each replay shares the row format of :mod:`soak_findings` (``Findings.replay``): the other client's ``GET /``
and plan times are measured meanwhile.
"""

from __future__ import annotations

import json
import math
import os
import random
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from support import wait_for

from app.wsclient import RawClient
from fds_core import engines

if TYPE_CHECKING:
    from soak_findings import Findings

    from app.session import Session

#: The largest part a browser sends of an upload (viser's 512 KiB), less its envelope.
PART_BYTES = 500_000


def polygons_json(count: int = 500, vertices: int = 64, **planner: Any) -> bytes:
    """``count`` regular convex ``vertices``-gons on a grid over a 100 × 100 map, as a browser would upload them
    (coordinates to 4 decimals: 500 × 64 vertices is about 580 kB)."""
    side = math.ceil(math.sqrt(count))
    pitch = 90.0 / side
    obstacles = []
    for i in range(count):
        cx, cy, r = 5.0 + pitch * (i % side + 0.5), 5.0 + pitch * (i // side + 0.5), 0.3 * pitch
        angles = [2 * math.pi * k / vertices for k in range(vertices)]
        ring = [[round(cx + r * math.cos(a), 4), round(cy + r * math.sin(a), 4)] for a in angles]
        obstacles.append({"type": "polygon", "vertices": ring})
    return _scene(f"{count} polygons", obstacles, planner)


def circles_json(count: int = 500, **planner: Any) -> bytes:
    """``count`` circles on a grid over a 100 × 100 map with the paper's far-field floor (``support: null``)."""
    side = math.ceil(math.sqrt(count))
    pitch = 90.0 / side
    obstacles = [
        {
            "type": "circle",
            "center": [round(5.0 + pitch * (i % side + 0.5), 4), round(5.0 + pitch * (i // side + 0.5), 4)],
            "radius": round(0.3 * pitch, 4),
        }
        for i in range(count)
    ]
    return _scene(f"{count} circles", obstacles, planner)


def _scene(name: str, obstacles: list[dict[str, Any]], planner: dict[str, Any]) -> bytes:
    scene = {
        "name": name,
        "bounds": {"xmin": 0, "xmax": 100, "ymin": 0, "ymax": 100},
        "start": [1, 1],
        "goal": [99, 99],
        "obstacles": obstacles,
        "planner": planner,
    }
    return json.dumps(scene, separators=(",", ":")).encode()


def upload(findings: Findings, c: RawClient, s: Session, name: str, body: bytes) -> None:
    """Send ``body`` to the session's *Load scenario* button as a browser does: a start, then its parts."""
    from soak_findings import encode

    transfer = f"heavy-{random.random()}"
    button = s.scenario_panel.upload._impl.uuid
    parts = max(1, -(-len(body) // PART_BYTES))
    start = {"type": "FileTransferStartUpload", "source_component_uuid": button, "transfer_uuid": transfer}
    c.send_raw(encode({**start, "filename": name, "mime_type": "application/json", "part_count": parts,
                       "size_bytes": len(body)}))  # fmt: skip
    for i in range(parts):
        part = {"type": "FileTransferPart", "source_component_uuid": button, "transfer_uuid": transfer}
        c.send_raw(encode({**part, "part_index": i, "content": body[i * PART_BYTES : (i + 1) * PART_BYTES]}))


def thread_cpu(name: str) -> float:
    """CPU seconds the thread called ``name`` has spent (``/proc``), 0 when there is none."""
    for t in threading.enumerate():
        if t.name == name and t.native_id is not None:
            try:
                fields = Path(f"/proc/self/task/{t.native_id}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                return 0.0
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return 0.0


def planned(s: Session, name: str) -> bool:
    snap = s.latest
    return s.scenario.name == name and snap is not None and snap.done and snap.scenario == s.scenario


class Heavy:
    """F1 and F9 on ``findings``' server (see the module's doc)."""

    def __init__(self, findings: Findings, budget_s: float) -> None:
        self.f = findings
        self.budget_s = budget_s

    def run(self) -> None:
        f = self.f
        # The first tab plans with numpy while the kernel loads (fds_core.engines): replay on the kernel, as
        # every tab after the server's first minute plans.
        engines.load()
        f.replay("F1", "two clients, 500 convex 64-vertex polygons each (default settings)", self.f1_polygons)
        f.replay("F9", f"500 circles, support null; {self._asked()}", lambda: self.f9(circles_json, "500 circles"))
        f.replay("F9", f"500 polygons, support null; {self._asked()}", lambda: self.f9(polygons_json, "500 polygons"))

    def _asked(self) -> str:
        return f"time_budget {self.budget_s:g} s" if self.budget_s > 0 else "time_budget null (the server's 60 s)"

    def _planner(self) -> dict[str, Any]:
        return {"support": None, "time_budget": self.budget_s if self.budget_s > 0 else None}

    def f1_polygons(self) -> str:
        body = polygons_json(time_budget=self.budget_s) if self.budget_s > 0 else polygons_json()
        clients: list[RawClient] = []
        try:
            sessions = []
            for _ in range(2):  # one at a time, so that each new session is known as its client's
                clients.append(RawClient(self.f.port).connect())
                sessions.append(self.f.session_of_new_client(clients[-1]))
            for c, s in zip(clients, sessions, strict=True):
                upload(self.f, c, s, "polygons.json", body)
            limit = 60 + 12 * (self.budget_s or 60)
            done = wait_for(lambda: all(planned(s, "500 polygons") for s in sessions), limit, interval=0.1)
            ends = [
                f"{s.latest.stop_reason} ({s.latest.field.engine})" if s.latest and done else "not done"
                for s in sessions
            ]
            return f"{len(body) / 1e3:.0f} kB each; plans ended {ends}; shown: {sessions[0].error[:70]!r}"
        finally:
            for c in clients:
                c.close()
            wait_for(lambda: len(self.f.app.sessions) <= 1, 30)

    def f9(self, scene: Any, name: str) -> str:
        body = scene(**self._planner())
        c = RawClient(self.f.port).connect()
        try:
            s = self.f.session_of_new_client(c)
            wait_for(lambda: s.latest is not None and s.latest.done, 60)
            thread = f"replanner-{s.client.client_id}"
            cpu0, t0 = thread_cpu(thread), time.monotonic()
            upload(self.f, c, s, f"{name}.json", body)
            limit = 60 + 12 * (self.budget_s or 60)
            if not wait_for(lambda: planned(s, name), limit, interval=0.05):
                raise RuntimeError(f"{name}: the plan did not end in {limit:.0f} s")
            snap = s.latest
            assert snap is not None
            cpu, wall, shown = thread_cpu(thread) - cpu0, time.monotonic() - t0, s.error
            stop = self._edit_while_heavy(c, s, body, name)
            return (
                f"{snap.stop_reason} after {snap.iteration} iterations on {snap.field.engine}, {cpu:.1f} s CPU"
                f" ({wall:.0f} s wall); a preset mid-plan planned in {stop:.2f} s; shown: {shown[:60]!r}"
            )
        finally:
            c.close()
            wait_for(lambda: len(self.f.app.sessions) <= 1, 30)

    def _edit_while_heavy(self, c: RawClient, s: Session, body: bytes, name: str) -> float:
        """Upload ``body`` again and, a second into its plan, pick ``paper-static`` in the Preset menu as a browser
        does: the seconds from that message until the preset is planned."""
        from soak_findings import encode

        assert s.latest is not None
        before = s.latest.run
        upload(self.f, c, s, f"{name}-again.json", body)
        wait_for(lambda: s.latest is not None and s.latest.run > before, 120, interval=0.05)
        time.sleep(1.0)
        t0 = time.monotonic()
        menu = s.scenario_panel.preset_dropdown._impl.uuid
        c.send_raw(encode({"type": "GuiUpdateMessage", "uuid": menu, "updates": {"value": "paper-static"}}))
        if not wait_for(lambda: planned(s, "paper-static"), 60, interval=0.01):
            raise RuntimeError("the preset was not planned within 60 s of a heavy plan")
        return time.monotonic() - t0
