"""A lower bound of a path's length: the shortest path of the robot's inscribed disc (centred at the
reference point), by a visibility graph.  Every valid path of the robot is a valid path of the
disc (the footprint contains it at every configuration), so no valid path can be shorter.

The disc's free space (``core.planning.shorten.disc_space``) is the wall shrunk by the radius
minus the blocks grown by it.  shapely approximates the arcs of these offsets by chords whose ends
lie on the arcs, so the grown blocks are slightly smaller and the shrunk wall slightly larger than
exactly: the free space computed is a superset of the true one, and the bound stays a lower bound.
A visibility edge is kept unless it leaves the shrunk wall or passes through the inside of a grown
block (one STRtree query per batch); an edge along the shared border of two overlapping grown
blocks is kept too, which can only lower the bound.
"""
from __future__ import annotations

import heapq

import numpy as np
import shapely

from core.planning.shorten import disc_space, inscribed_radius

#: no bound (None) for free spaces with more boundary vertices than this (forest400: ~2800 and
#: minutes of A*)
MAX_VERTICES = 2000


def disc_shortest_path(project) -> float | None:
    r = inscribed_radius(project.robot.shape)
    wall, grown = disc_space(project.world, r)
    free = wall.difference(shapely.union_all(grown)) if grown else wall
    s, g = project.robot.start, project.robot.goal
    pts = [(s.x, s.y), (g.x, g.y)]
    for poly in shapely.get_parts(free):
        for ring in [poly.exterior, *poly.interiors]:
            pts.extend(list(ring.coords)[:-1])
    if len(pts) > MAX_VERTICES:
        return None
    P = np.asarray(pts, dtype=float)
    n = len(P)
    shapely.prepare(wall)
    tree = shapely.STRtree(grown) if grown else None

    def visible(i: int, js: np.ndarray) -> np.ndarray:
        lines = shapely.linestrings(np.stack([np.repeat(P[i][None], len(js), 0), P[js]], axis=1))
        good = shapely.covers(wall, lines)
        if tree is not None:
            for pred in ("crosses", "within"):
                good[tree.query(lines, predicate=pred)[0]] = False
        return good

    # A* (the straight distance to the goal is admissible), each vertex's edges found when it is
    # expanded: only vertices inside the ellipse of the bound's length are ever expanded
    h = np.hypot(*(P - P[1]).T)
    dist = np.full(n, np.inf)
    dist[0] = 0.0
    closed = np.zeros(n, dtype=bool)
    heap = [(h[0], 0)]
    while heap:
        f, i = heapq.heappop(heap)
        if closed[i]:
            continue
        if i == 1:
            return float(dist[1])
        closed[i] = True
        js = np.flatnonzero(~closed)
        js = js[visible(i, js)]
        nd = dist[i] + np.hypot(*(P[js] - P[i]).T)
        better = nd < dist[js]
        for j, d in zip(js[better].tolist(), nd[better].tolist()):
            dist[j] = d
            heapq.heappush(heap, (d + h[j], j))
    return None
