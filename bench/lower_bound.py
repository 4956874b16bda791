"""A lower bound of a path's length: the shortest path of the robot's inscribed disc (centred at the
reference point), by a visibility graph.  Every valid path of the robot is a valid path of the
disc (the footprint contains it at every configuration), so no valid path can be shorter.

The disc's free space is the wall shrunk by the radius minus the blocks grown by it.  shapely
approximates the arcs of these offsets by chords whose ends lie on the arcs, so the grown blocks
are slightly smaller and the shrunk wall slightly larger than exactly: the free space computed is
a superset of the true one, and the bound stays a lower bound.
"""
from __future__ import annotations

import heapq
import math

import numpy as np
import shapely

from core import geometry as geo

#: no bound (None) for free spaces with more boundary vertices than this (the graph is quadratic)
MAX_VERTICES = 600


def inscribed_radius(shape) -> float:
    fp = geo.to_shapely(shape)
    c = shapely.Point(0.0, 0.0)
    return float(fp.exterior.distance(c)) if fp.contains(c) else 0.0


def disc_shortest_path(project) -> float | None:
    r = inscribed_radius(project.robot.shape)
    wall = geo.to_shapely(project.world.wall.points)
    blocks = [geo.to_shapely(b.points) for b in project.world.blocks]
    free = wall.buffer(-r, quad_segs=2) if r > 0 else wall
    if blocks:
        grown = shapely.union_all([b.buffer(r, quad_segs=1) if r > 0 else b for b in blocks])
        free = free.difference(grown)
    s, g = project.robot.start, project.robot.goal
    pts = [(s.x, s.y), (g.x, g.y)]
    for poly in shapely.get_parts(free):
        for ring in [poly.exterior, *poly.interiors]:
            pts.extend(list(ring.coords)[:-1])
    if len(pts) > MAX_VERTICES:
        return None
    P = np.asarray(pts, dtype=float)
    n = len(P)
    shapely.prepare(free)
    ii, jj = np.triu_indices(n, 1)
    lines = shapely.linestrings(np.stack([P[ii], P[jj]], axis=1))
    ok = shapely.covers(free, lines)
    adj: list[list[tuple[int, float]]] = [[] for _ in range(n)]
    for i, j in zip(ii[ok].tolist(), jj[ok].tolist()):
        d = math.dist(P[i], P[j])
        adj[i].append((j, d))
        adj[j].append((i, d))
    dist = [math.inf] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, i = heapq.heappop(heap)
        if i == 1:
            return d
        if d > dist[i]:
            continue
        for j, w in adj[i]:
            if d + w < dist[j]:
                dist[j] = d + w
                heapq.heappush(heap, (d + w, j))
    return None
