"""A new tab draws its path first: what it does not need to show the plan waits until the browser has drawn it.

In a browser without a GPU (software WebGL, as on this project's shared machines and in many classrooms'
virtual desktops) a tab's first paint is the browser's work, not the server's: measured with
``scripts/first_tab.py`` (docs/performance.md, the first tab), viser's gizmos (drei's PivotControls, three
on the paper's scene) held the path's first paint back ~0.35–0.5 s, and the folders under Run (Obstacles,
Dynamic, Compare, Help: collapsed, but mounted all the same) ~0.2 s more.  So a session makes them hidden
and shows them once the browser has drawn the first finished plan, or :data:`DRAWN_WAIT_S` after that plan
was sent, whichever comes first: after the plan it asks the page for a render of a few pixels (viser's
``get_render``), which the page answers after the plan's messages, once it has drawn them.  In software
WebGL here that answer came 1.8–6.3 s after the request (six tabs), later than the path's paint (0.4–1.1 s
after its messages arrive), so the wait bounds how long the gizmos stay away; a page that never answers
(a script's raw websocket) is covered by it too.  A tab whose first plan does not finish (paused) gets them
:data:`LATEST_S` after its session is built.  Not measured: how soon a browser with a GPU answers.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from contextlib import AbstractContextManager

import viser

#: After the session is built, with no finished plan sent.
LATEST_S = 5.0
#: After the first finished plan is sent, at the latest (the page's answer may come sooner).
DRAWN_WAIT_S = 2.5


class Held:
    """Calls ``show`` once, under ``lock``, in a thread of its own: once :meth:`plan_sent` has been called and
    ``client``'s page has answered a render request sent after it (it has drawn what came before) or
    :data:`DRAWN_WAIT_S` has passed, or :data:`LATEST_S` after :meth:`start` with no plan sent; never after
    :meth:`cancel`."""

    def __init__(
        self, client: viser.ClientHandle, show: Callable[[], None], lock: AbstractContextManager[object]
    ) -> None:
        self._client = client
        self._show = show
        self._lock = lock
        self._sent = threading.Event()
        self._done = False

    def start(self) -> None:
        name = f"first-paint-{self._client.client_id}"
        threading.Thread(target=self._run, name=name, daemon=True).start()

    def plan_sent(self) -> None:
        """The first finished plan is on its way to the page (later calls change nothing)."""
        self._sent.set()

    def cancel(self) -> None:
        """The tab has gone."""
        with self._lock:
            self._done = True
        self._sent.set()

    def _run(self) -> None:
        if self._sent.wait(LATEST_S) and not self._done:
            try:
                # A few pixels, nothing to speak of to draw; PNG, the one format the server's check lets through.
                self._client.get_render(8, 8, transport_format="png", timeout=DRAWN_WAIT_S)
            except Exception:  # no answer in time, no frame captured, or the page gone (then cancelled)
                pass
        with self._lock:
            if self._done:
                return
            self._done = True
            self._show()
