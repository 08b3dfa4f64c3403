"""How the obstacles of a dynamic run move, compiled once: positions at any time, the exact swept
clearance of a robot's step, and where each obstacle will be when the robot reaches it.

Time is counted in steps.  An obstacle moves at a constant ``velocity`` or visits its ``waypoints`` at
``speed`` (a repeated waypoint: it waits there one step), and only translates, so everything here works
on its displacement from its scenario position.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .geometry import Array, compile_shapes, segment_clearance
from .scenario import Circle, Obstacle
from .timing import KNOTS, Timing, table


def _track(ob: Obstacle) -> tuple[Array, Array] | None:
    """A waypoint obstacle's (times, displacements) at its corners; ``None`` for a constant velocity."""
    if ob.waypoints is None:
        return None
    assert ob.speed is not None
    pts = np.vstack([np.array(ob.reference_point()), np.array(ob.waypoints, dtype=np.float64)])
    legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    times = np.concatenate([[0.0], np.cumsum(np.where(legs > 0, legs / ob.speed, 1.0))])
    return times, pts - pts[0]


def _at(ob: Obstacle, track: tuple[Array, Array] | None, ts: Array) -> Array:
    ts = np.asarray(ts, dtype=np.float64)
    if track is None:
        return ts[:, None] * np.array(ob.velocity, dtype=np.float64)[None]
    times, d = track
    return np.stack([np.interp(ts, times, d[:, 0]), np.interp(ts, times, d[:, 1])], axis=1)


def displacement(ob: Obstacle, t: float) -> Array:
    """How far the obstacle has moved at time ``t`` (steps): (2,)."""
    return _at(ob, _track(ob), np.array([t]))[0]


def displacements(ob: Obstacle, ts: Array) -> Array:
    """:func:`displacement` at each of the times ``ts``: (n, 2)."""
    return _at(ob, _track(ob), ts)


def obstacle_at(ob: Obstacle, t: float) -> Obstacle:
    d = displacement(ob, t)
    return ob.translated(float(d[0]), float(d[1]))


def _reach(ob: Obstacle) -> float:
    """The radius of a disc about the reference point holding the obstacle."""
    return float(ob.radius) if isinstance(ob, Circle) else ob.extent()


def _top_speed(ob: Obstacle) -> float:
    return float(ob.speed) if ob.speed is not None else math.hypot(*ob.velocity)


#: :meth:`Motion.shifts` looks up every obstacle at once for at most this many times.
FLAT_UP_TO = 32


class Motion:
    """A scene's obstacles compiled for a dynamic run: their tracks, their shapes at time 0, their reach."""

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.obstacles = list(obstacles)
        self.tracks = [_track(ob) for ob in self.obstacles]
        self.ref = np.array([ob.reference_point() for ob in self.obstacles], dtype=np.float64).reshape(-1, 2)
        self.reach = np.array([_reach(ob) for ob in self.obstacles])
        self.top = np.array([_top_speed(ob) for ob in self.obstacles])
        self.moving = [ob.moving for ob in self.obstacles]
        self._shapes = [compile_shapes([ob]) for ob in self.obstacles]
        self._velocity = np.array(
            [ob.velocity if tr is None else (0.0, 0.0) for ob, tr in zip(self.obstacles, self.tracks, strict=True)],
            dtype=np.float64,
        ).reshape(-1, 2)
        self._flat()

    def _flat(self) -> None:
        """Every waypoint track in one sorted array, keyed by ``j·H + t`` (``H`` past every track's end), so
        that :meth:`shifts` finds every obstacle's leg at every time with one ``searchsorted``."""
        rows = [j for j, tr in enumerate(self.tracks) if tr is not None]
        self._rows = np.array(rows, dtype=np.int64)
        if not rows:
            return
        tracks = [self.tracks[j] for j in rows]
        self._end = np.array([tr[0][-1] for tr in tracks if tr is not None])
        self._span = float(self._end.max()) + 1.0
        lengths = np.array([len(tr[0]) for tr in tracks if tr is not None])
        self._first = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self._last = self._first + lengths - 1
        self._t = np.concatenate([tr[0] for tr in tracks if tr is not None])
        self._d = np.concatenate([tr[1] for tr in tracks if tr is not None])
        self._key = self._t + np.repeat(np.arange(len(rows)) * self._span, lengths)

    def at(self, j: int, ts: Array) -> Array:
        """Obstacle ``j``'s displacement at the times ``ts``: (n, 2)."""
        return _at(self.obstacles[j], self.tracks[j], ts)

    def shifts(self, ts: Array) -> Array:
        """Every obstacle's displacement at each of the times ``ts``: (M, n, 2)."""
        ts = np.asarray(ts, dtype=np.float64).reshape(-1)
        out = ts[None, :, None] * self._velocity[:, None, :]
        if len(ts) > FLAT_UP_TO:  # many times: one interpolation per obstacle costs less
            for j in self._rows.tolist():
                tr = self.tracks[j]
                assert tr is not None
                out[j, :, 0] = np.interp(ts, tr[0], tr[1][:, 0])
                out[j, :, 1] = np.interp(ts, tr[0], tr[1][:, 1])
        elif len(self._rows):
            t = np.clip(ts[None, :], 0.0, self._end[:, None])  # (W, n): before 0 and past the end, held
            k = np.arange(len(self._rows))[:, None]
            i = np.searchsorted(self._key, t + k * self._span, side="right") - 1
            i = np.clip(i, self._first[:, None], np.maximum(self._last[:, None] - 1, self._first[:, None]))
            ta, tb = self._t[i], self._t[np.minimum(i + 1, self._last[:, None])]
            with np.errstate(invalid="ignore", divide="ignore"):
                frac = np.where(tb > ta, np.clip((t - ta) / (tb - ta), 0.0, 1.0), 0.0)
            da, db = self._d[i], self._d[np.minimum(i + 1, self._last[:, None])]
            out[self._rows] = da + frac[..., None] * (db - da)
        return out

    def centres(self, t: float) -> Array:
        """Every reference point at time ``t``: (M, 2)."""
        return self.ref + self.shifts(np.array([t]))[:, 0]

    def _breaks(self, j: int, t0: float, t1: float) -> list[float]:
        track = self.tracks[j]
        if track is None:
            return []
        return [float(t) for t in track[0] if t0 < t < t1]

    def swept(self, t0: float, walked: Array) -> float:
        """Exact minimum clearance between the robot walking ``walked`` at constant speed during
        [t0, t0 + 1] (a single point: it waits) and every obstacle.

        In an obstacle's frame the robot's motion is a polyline, breaking where the robot turns a corner of
        ``walked`` or the obstacle a corner of its track; its exact clearance is that polyline's.  Obstacles
        are visited nearest first and left out once a lower bound on their distance exceeds the best found,
        so the minimum is exact and few are measured.
        """
        walked = np.asarray(walked, dtype=np.float64).reshape(-1, 2)
        if not self.obstacles:
            return math.inf
        seg = np.linalg.norm(np.diff(walked, axis=0), axis=1)
        total = float(seg.sum())
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        breaks = (cum[1:-1] / total).tolist() if total > 0 else []
        here = self.centres(t0)
        bound = np.linalg.norm(here - walked[0], axis=1) - self.reach - total - self.top
        best = math.inf
        for j in np.argsort(bound):
            if bound[j] > best:
                break
            taus = np.array(sorted({0.0, 1.0, *breaks, *[t - t0 for t in self._breaks(int(j), t0, t0 + 1.0)]}))
            if total > 0:
                robot = np.stack(
                    [np.interp(taus * total, cum, walked[:, 0]), np.interp(taus * total, cum, walked[:, 1])], 1
                )
            else:
                robot = np.repeat(walked[:1], len(taus), axis=0)
            rel = robot - self.at(int(j), t0 + taus)  # the robot in the obstacle's frame at time 0
            if len(rel) == 1:
                rel = np.vstack([rel, rel])
            best = min(best, float(segment_clearance(self._shapes[j], rel[:-1], rel[1:]).min()))
        return best

    def predicted(self, t0: float, path: Array, speed: float) -> tuple[Array, Array]:
        """Where each obstacle will be when the robot, leaving ``path[0]`` at time ``t0`` and walking
        ``path`` at ``speed``, comes nearest it: (each one's displacement (M, 2), each one's time (M,)).

        A still obstacle stays put (time ``t0``).  Within an obstacle's energy, a few of ``T`` round that
        point, the path is reached within about that distance over the robot's speed of that moment: the
        plan sees each obstacle where it will be when the robot reaches that part of the path.
        """
        path = np.asarray(path, dtype=np.float64)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        length = float(seg.sum())
        n = max(4 * len(path), math.ceil(length / (0.25 * speed)) + 1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        target = np.linspace(0.0, length, n) if length > 0 else np.zeros(1)
        dense = np.stack([np.interp(target, s, path[:, 0]), np.interp(target, s, path[:, 1])], axis=1)
        ts = t0 + target / speed
        d = self.shifts(ts)  # (M, n, 2)
        i = np.argmin(((dense[None] - (self.ref[:, None] + d)) ** 2).sum(axis=-1), axis=1)
        rows = np.arange(len(self.obstacles))
        return d[rows, i], ts[i]

    def timing(self, t0: float, path: Array, speed: float) -> Timing:
        """The moving obstacles along ``path``, walked from ``path[0]`` at time ``t0`` at ``speed``: each one's
        displacement from where it is at ``t0``, at the times the robot reaches each of :data:`KNOTS` points
        evenly spaced along the path (a time-indexed energy's table, :mod:`fds_core.timing`)."""
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        rows = np.flatnonzero(self.moving).astype(np.int64)
        ts = t0 + np.linspace(0.0, 1.0, KNOTS) * length / speed
        track = self.shifts(ts)[rows]
        return Timing(rows, table(track, self.shifts(np.array([t0]))[rows, 0]), span=length / speed)

    def clearance_ahead(
        self, t0: float, path: Array, speed: float, horizon: float, dt: float = 0.25, hold: bool = False
    ) -> float:
        """A lower bound on the clearance, to the moving obstacles, of the robot leaving ``path[0]`` at time
        ``t0`` and walking ``path`` at ``speed`` for ``horizon`` steps (or to its end; with ``hold``, then
        standing there to the horizon): each obstacle is taken as its bounding disc where its motion puts it
        at each moment of the walk.

        The walk is sampled every ``dt`` steps; between two samples robot and obstacle close by at most
        ``dt/2`` times their speeds from the nearer sample, which the bound takes off.  ``inf`` when
        nothing moves.
        """
        rows = np.flatnonzero(self.moving)
        if not len(rows):
            return math.inf
        path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        duration = horizon if hold else min(float(s[-1]) / speed, horizon)
        taus = np.append(np.arange(0.0, duration, dt), duration)
        walk = np.stack([np.interp(taus * speed, s, path[:, 0]), np.interp(taus * speed, s, path[:, 1])], axis=1)
        centres = self.ref[rows, None] + self.shifts(t0 + taus)[rows]  # (m, n, 2)
        gap = np.linalg.norm(walk[None] - centres, axis=-1) - self.reach[rows, None]
        return float((gap - 0.5 * dt * (speed + self.top[rows, None])).min())
