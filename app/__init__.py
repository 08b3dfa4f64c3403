"""The FDS visualiser: a viser server showing the energy landscape and the path re-planned live.

``app`` holds no planning mathematics: it turns GUI events into scenarios,
hands them to a background replanner, and draws what comes back.
"""
