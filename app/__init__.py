"""The FDS visualiser: a viser server showing the energy landscape and the path re-planned live.

``app`` holds no planning mathematics: it turns GUI events into scenarios,
hands them to a background replanner, and draws what comes back.

Installed, this folder is the package ``fds_planner.app`` (and ``static/`` is
``fds_planner.static``; see pyproject's package-dir), so its modules import one
another relatively: the same code runs as ``app`` from a checkout.
"""
