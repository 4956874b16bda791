"""The drive loop's route: the shortest path of a disc on the current map (a visibility graph,
searched lazily by A*), turned into a robot path and checked exactly.

Why a disc first: the loop re-plans on a map that changes a few cells at a time.  A sampling
planner draws a new tree every time and may pick another way round an obstacle at each re-plan
(thrashing).  The shortest path of a disc on the map as known (unseen space free: the optimistic
map) is deterministic, changes only where the map changed, and is found in milliseconds: the
graph's vertices are the *reflex* corners of the disc's free space (the corners of the grown
obstacles that stick into it -- a shortest path bends nowhere else: about half the corners), an
edge is kept when the segment stays in the disc's free space (one vectorised shapely ``covers``
per expanded vertex), and A* (``core.planning.visibility.lazy_astar``, straight distance to the
goal) expands only what lies towards the goal.

**The graph kept from one search to the next** (``RouteMemory``, optional): the seen map only
gains cells, so an edge found free on an earlier map is free now unless it meets what the free
space lost since (a few cells' worth); each corner's edges are kept, re-checked against that loss
only when the corner is expanded again, and only the edges of new corners (around new cells) and
of the robot's own pose are computed.  The answer is the one a search from scratch gives (pinned
by ``tests/core/test_drive_repair.py``).  On the drive families it reuses 0-12 % of the edge answers
and costs more than it saves (``bench/bench_route_repair.py``), so the loop does not use it.  Each
search is bounded: at most ``MAX_VERTICES`` corners and ``MAX_EXPANSIONS`` expansions, and it
stops on the run's abort / deadline.

With the disc of the footprint's *circumscribed* radius (plus 1 cm for shapely's chords), every
heading is free anywhere on the route's inner segments, so the robot may rotate there; only the
motions that leave the start and reach the goal (whose discs may touch something) are checked
as the robot's own motions with the exact motion checker (``core.motion.validator``).  The path
returned is checked exactly once more, whole; a route that fails (a passage narrower than the
circumscribed disc) is ``None`` and the caller falls back to the sampling planners.
"""
from __future__ import annotations

import math

import numpy as np
import shapely

from core.planning.visibility import lazy_astar, reflex_vertices
from core.world import geometry as geo
from core.world.model import Path, Pose, World

__all__ = ["disc_route", "route_path", "RouteMemory", "SLACK"]

#: extra growth of the obstacles and shrink of the wall (metres): covers shapely's chords
SLACK = 0.01
#: at most this many graph vertices (a map with more is left to the sampling planners): with the
#: reflex corners only, the families' maps have 50-700, and a re-plan's visibility tests stay
#: below about 0.1 s of CPU at 4000 x the expanded vertices
MAX_VERTICES = 4000
#: at most this many vertices expanded by one search (the bound of a re-plan's work)
MAX_EXPANSIONS = 2000


def _free_space(world: World, radius: float):
    wall = geo.to_shapely(world.wall.points).buffer(-radius, join_style="mitre", mitre_limit=2.0)
    grown = [geo.to_shapely(b.points).buffer(radius, join_style="mitre", mitre_limit=2.0) for b in world.blocks]
    return wall.difference(shapely.union_all(grown)) if grown else wall


def _keys(P: np.ndarray) -> list[tuple[float, float]]:
    return [tuple(k) for k in np.round(P, 7).tolist()]


class RouteMemory:
    """The visibility graph of the earlier maps, kept up to date from one re-plan to the next.

    The map only gains obstacles (seen cells are only added), so a segment between two corners that
    was in the disc's free space on an earlier map is in it now exactly when it does not meet what
    the free space lost since (``old.difference(new)``, a few cells' worth): such an edge is
    re-checked against that small piece only; an edge that was blocked stays blocked (the free
    space only shrinks; where the seen map's simplification moves a boundary by < 1 cm outwards, a
    free edge may be taken for blocked there, never a blocked one for free).  Corners are keyed by their
    coordinates, so the corners of the obstacles the new cells do not touch keep what is known
    about them; new corners (around new cells) get their edges computed.  The route found is
    checked exactly on the current map all the same (``route_path``)."""

    def __init__(self):
        self.radius: float | None = None
        self.free = None                      # the free space of the last map
        self.version = 0
        self.lost: list = []                  # lost[v]: what the free space lost from version v to v + 1
        self.ids: dict[tuple, int] = {}       # corner (rounded coordinates) -> a number for the whole run
        self.points: list[tuple] = []         # ... and back
        # corner number -> (version, the numbers of the corners whose edge is known (sorted), sees them)
        self.edges: dict[int, tuple[int, np.ndarray, np.ndarray]] = {}
        self.reused = 0                       # edge answers taken from the memory (the benchmark's figure)
        self.computed = 0                     # edge answers computed

    def update(self, free, radius: float) -> None:
        """Make ``free`` (the disc's free space on the current map) the current version."""
        if self.free is not None and radius == self.radius:
            if self.free.equals_exact(free, 0.0):
                return
            self.lost.append(self.free.difference(free))
            self.version += 1
        else:                                  # the first map, or another disc: nothing to reuse
            self.edges.clear()
            self.lost, self.version = [], 0
        self.free, self.radius = free, radius

    def number(self, points: np.ndarray) -> np.ndarray:
        """The run-long numbers of the corners ``points`` (new corners get new numbers)."""
        out = np.empty(len(points), dtype=np.int64)
        for k, key in enumerate(_keys(points)):
            i = self.ids.get(key)
            if i is None:
                i = self.ids[key] = len(self.points)
                self.points.append(key)
            out[k] = i
        return out

    def known(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The corners corner ``i`` has a known edge to (sorted numbers) and whether it sees them,
        its visible edges re-checked against what the free space lost since they were found."""
        version, ids, sees = self.edges.get(i, (self.version, np.zeros(0, np.int64), np.zeros(0, bool)))
        if version < self.version and sees.any():
            lost = shapely.union_all(self.lost[version:self.version])
            if not lost.is_empty:
                shapely.prepare(lost)
                vis = np.flatnonzero(sees)
                ends = np.asarray([self.points[j] for j in ids[vis].tolist()], dtype=float)
                lines = shapely.linestrings(np.stack([np.repeat(np.asarray(self.points[i])[None], len(vis), 0),
                                                      ends], axis=1))
                sees = sees.copy()
                sees[vis[shapely.intersects(lost, lines)]] = False
        self.edges[i] = (self.version, ids, sees)
        return ids, sees

    def learn(self, i: int, ids: np.ndarray, sees: np.ndarray) -> None:
        """Add what corner ``i`` was just found to see (``ids`` not known before)."""
        old_ids, old_sees = self.known(i)
        all_ids = np.concatenate([old_ids, ids])
        order = np.argsort(all_ids, kind="stable")
        self.edges[i] = (self.version, all_ids[order], np.concatenate([old_sees, sees])[order])


def disc_route(world: World, start, goal, radius: float, *, start_edges=None, goal_edges=None,
               max_expansions: int = MAX_EXPANSIONS, memory: RouteMemory | None = None,
               stop=None, corners: str = "reflex") -> list[tuple[float, float]] | None:
    """The shortest polyline from ``start`` to ``goal`` (x, y) for a disc of ``radius`` on
    ``world`` (wall and blocks), or None.  ``start_edges(points) -> bool array`` and
    ``goal_edges(points) -> bool array`` decide the edges leaving the start and reaching the goal
    (default: the disc's free space, like every other edge).  ``memory``: the visibility found on
    the earlier maps of the same run, reused and kept up to date (``RouteMemory``).  ``corners``:
    "reflex" (the only ones a shortest path bends at) or "all" (the benchmark's comparison)."""
    free = _free_space(world, radius + SLACK)
    if free.is_empty:
        return None
    if corners == "all":
        corners = np.asarray([c for poly in shapely.get_parts(free) for ring in [poly.exterior, *poly.interiors]
                              for c in list(ring.coords)[:-1]], dtype=float).reshape(-1, 2)
    else:
        corners = reflex_vertices(free)
    if len(corners) + 2 > MAX_VERTICES:
        return None
    P = np.vstack([np.asarray([start[:2], goal[:2]], dtype=float), corners])
    shapely.prepare(free)
    if memory is not None:
        memory.update(free, radius + SLACK)
        num = memory.number(P)

    def covered(i: int, js: np.ndarray) -> np.ndarray:
        lines = shapely.linestrings(np.stack([np.repeat(P[i][None], len(js), 0), P[js]], axis=1))
        return shapely.covers(free, lines)

    # the exact checks only where the start's / goal's own disc touches something (else every
    # heading is free there, and the disc's free space decides like for every other edge)
    if start_edges is not None and free.covers(shapely.Point(P[0])):
        start_edges = None
    to_goal = None
    if goal_edges is not None and not free.covers(shapely.Point(P[1])):
        to_goal = goal_edges(P)                  # one batch for every vertex

    def edges(i: int, js: np.ndarray) -> np.ndarray:
        if i == 0:
            return start_edges(P[js]) if start_edges is not None else covered(0, js)
        if memory is None:
            ok = covered(i, js)
        else:                                    # corners: what is known, the rest computed
            ids, sees = memory.known(int(num[i]))
            ok = np.zeros(len(js), dtype=bool)
            inner = js >= 2
            pos = np.searchsorted(ids, num[js]) if len(ids) else np.zeros(len(js), dtype=np.int64)
            hit = inner & (pos < len(ids))
            hit[hit] = ids[pos[hit]] == num[js[hit]]
            ok[hit] = sees[pos[hit]]
            todo = np.flatnonzero(~hit)
            memory.reused += int(hit.sum())
            memory.computed += len(todo)
            if len(todo):
                got = covered(i, js[todo])
                ok[todo] = got
                new = js[todo] >= 2
                memory.learn(int(num[i]), num[js[todo][new]], got[new])
        if to_goal is not None:
            g = np.flatnonzero(js == 1)
            if len(g) and not ok[g[0]]:
                ok[g[0]] = bool(to_goal[i])
        return ok

    seq = lazy_astar(P, edges, stop=stop, max_expansions=max_expansions)
    return None if seq is None else [(float(P[k, 0]), float(P[k, 1])) for k in seq]


def route_path(world: World, validator, start: Pose, goal: Pose, *, radius: float | None = None,
               memory: RouteMemory | None = None, stop=None, corners: str = "reflex") -> Path | None:
    """A robot path along the disc route on ``world`` (``validator`` = its exact checker), or
    None.  ``radius`` defaults to the footprint's circumscribed radius (``validator.radius``);
    ``memory`` keeps the visibility graph from one call to the next (``RouteMemory``)."""
    R = validator.radius if radius is None else radius
    s, g = start.as_tuple(), goal.as_tuple()
    diff = validator.differential

    def batch(pairs) -> np.ndarray:
        """Which of the robot motions (a, b, final) are valid: their elementary motions in one batch."""
        A, B, owner, ok = [], [], [], np.ones(len(pairs), dtype=bool)
        for k, (a, b, final) in enumerate(pairs):
            ea, eb, turn_ok = validator.elementary(a, b, final=final)
            ok[k] = turn_ok
            A.extend(ea)
            B.extend(eb)
            owner.extend([k] * len(ea))
        if A:
            free = validator.motions_free(np.asarray(A, dtype=float), np.asarray(B, dtype=float))
            bad = np.asarray(owner)[~free]
            ok[bad] = False
        return ok

    def start_edges(points: np.ndarray) -> np.ndarray:
        pairs = []
        for x, y in points.tolist():
            if abs(x - g[0]) < 1e-12 and abs(y - g[1]) < 1e-12:
                pairs.append((s, g, True))
            else:
                pairs.append((s, (x, y, math.atan2(y - s[1], x - s[0]) if diff else s[2]), False))
        return batch(pairs)

    def goal_edges(points: np.ndarray) -> np.ndarray:
        return batch([((x, y, math.atan2(g[1] - y, g[0] - x) if diff else g[2]), g, True)
                      for x, y in points.tolist()])

    route = disc_route(world, s, g, R, start_edges=start_edges, goal_edges=goal_edges, memory=memory, stop=stop,
                       corners=corners)
    if route is None:
        return None
    poses: list[Pose] = [Pose(*s)]
    inner = route[1:-1]
    if diff:
        prev = route[0]
        for x, y in inner:
            poses.append(Pose(x, y, math.atan2(y - prev[1], x - prev[0])))
            prev = (x, y)
    elif inner:
        poses.append(Pose(inner[0][0], inner[0][1], s[2]))
        if abs(geo.angle_diff(s[2], g[2])) > 1e-12:
            poses.append(Pose(inner[0][0], inner[0][1], g[2]))     # rotate where the disc is free
        poses.extend(Pose(x, y, g[2]) for x, y in inner[1:])
    poses.append(Pose(*g))
    path = Path(poses)
    return path if validator.path_valid(path) else None
