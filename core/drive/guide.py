"""The drive loop's route: the shortest path of a disc on the current map (a visibility graph,
searched lazily by A*), turned into a robot path and checked exactly.

Why a disc first: the loop re-plans on a map that changes a few cells at a time.  A sampling
planner draws a new tree every time and may pick another way round an obstacle at each re-plan
(thrashing).  The shortest path of a disc on the map as known (unseen space free: the optimistic
map) is deterministic, changes only where the map changed, and is found in milliseconds: the
graph's vertices are the corners of the obstacles grown by the disc's radius, an edge is kept
when the segment stays in the disc's free space (one vectorised shapely ``covers`` per expanded
vertex), and A* (straight distance to the goal) expands only what lies towards the goal.

With the disc of the footprint's *circumscribed* radius (plus 1 cm for shapely's chords), every
heading is free anywhere on the route's inner segments, so the robot may rotate there; only the
motions that leave the start and reach the goal (whose discs may touch something) are checked
as the robot's own motions with the exact motion checker (``core.motion.validator``).  The path
returned is checked exactly once more, whole; a route that fails (a passage narrower than the
circumscribed disc) is ``None`` and the caller falls back to the sampling planners.
"""
from __future__ import annotations

import heapq
import math

import numpy as np
import shapely

from core.world import geometry as geo
from core.world.model import Path, Pose, World

__all__ = ["disc_route", "route_path", "SLACK"]

#: extra growth of the obstacles and shrink of the wall (metres): covers shapely's chords
SLACK = 0.01
#: at most this many graph vertices (a map with more is left to the sampling planners)
MAX_VERTICES = 4000


def _free_space(world: World, radius: float):
    wall = geo.to_shapely(world.wall.points).buffer(-radius, join_style="mitre", mitre_limit=2.0)
    grown = [geo.to_shapely(b.points).buffer(radius, join_style="mitre", mitre_limit=2.0) for b in world.blocks]
    return wall.difference(shapely.union_all(grown)) if grown else wall


def disc_route(world: World, start, goal, radius: float, *, start_edges=None, goal_edges=None,
               max_expansions: int = 20_000) -> list[tuple[float, float]] | None:
    """The shortest polyline from ``start`` to ``goal`` (x, y) for a disc of ``radius`` on
    ``world`` (wall and blocks), or None.  ``start_edges(points) -> bool array`` and
    ``goal_edges(points) -> bool array`` decide the edges leaving the start and reaching the goal
    (default: the disc's free space, like every other edge)."""
    free = _free_space(world, radius + SLACK)
    if free.is_empty:
        return None
    pts = [tuple(start[:2]), tuple(goal[:2])]
    for poly in shapely.get_parts(free):
        for ring in [poly.exterior, *poly.interiors]:
            pts.extend(list(ring.coords)[:-1])
    if len(pts) > MAX_VERTICES:
        return None
    P = np.asarray(pts, dtype=float)
    shapely.prepare(free)

    def covered(i: int, js: np.ndarray) -> np.ndarray:
        lines = shapely.linestrings(np.stack([np.repeat(P[i][None], len(js), 0), P[js]], axis=1))
        return shapely.covers(free, lines)

    n = len(P)
    h = np.hypot(*(P - P[1]).T)
    dist = np.full(n, np.inf)
    prev = np.full(n, -1)
    dist[0] = 0.0
    closed = np.zeros(n, dtype=bool)
    heap = [(h[0], 0)]
    expansions = 0
    while heap and expansions < max_expansions:
        _, i = heapq.heappop(heap)
        if closed[i]:
            continue
        if i == 1:
            out = [1]
            while out[-1] != 0:
                out.append(int(prev[out[-1]]))
            return [(float(P[k, 0]), float(P[k, 1])) for k in reversed(out)]
        closed[i] = True
        expansions += 1
        js = np.flatnonzero(~closed)
        if i == 0:
            ok = start_edges(P[js]) if start_edges is not None else covered(0, js)
        else:
            ok = covered(i, js)
            if goal_edges is not None and not closed[1]:
                g = np.flatnonzero(js == 1)
                if len(g) and not ok[g[0]]:
                    ok[g[0]] = bool(goal_edges(P[i][None])[0])
        js = js[ok]
        nd = dist[i] + np.hypot(*(P[js] - P[i]).T)
        better = nd < dist[js]
        for j, d in zip(js[better].tolist(), nd[better].tolist()):
            dist[j] = d
            prev[j] = i
            heapq.heappush(heap, (d + h[j], j))
    return None


def route_path(world: World, validator, start: Pose, goal: Pose, *, radius: float | None = None) -> Path | None:
    """A robot path along the disc route on ``world`` (``validator`` = its exact checker), or
    None.  ``radius`` defaults to the footprint's circumscribed radius (``validator.radius``)."""
    R = validator.radius if radius is None else radius
    s, g = start.as_tuple(), goal.as_tuple()
    diff = validator.differential

    def start_edges(points: np.ndarray) -> np.ndarray:
        out = np.zeros(len(points), dtype=bool)
        for k, (x, y) in enumerate(points.tolist()):
            is_goal = abs(x - g[0]) < 1e-12 and abs(y - g[1]) < 1e-12
            end = g if is_goal else (x, y, s[2] if not diff else math.atan2(y - s[1], x - s[0]))
            out[k] = validator.check_motion(s, end, final=is_goal)[0]
        return out

    def goal_edges(points: np.ndarray) -> np.ndarray:
        out = np.zeros(len(points), dtype=bool)
        for k, (x, y) in enumerate(points.tolist()):
            heading = math.atan2(g[1] - y, g[0] - x) if diff else g[2]
            out[k] = validator.check_motion((x, y, heading), g, final=True)[0]
        return out

    route = disc_route(world, s, g, R, start_edges=start_edges, goal_edges=goal_edges)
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
