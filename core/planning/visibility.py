"""A* over a visibility graph whose edges are found lazily: the one search of the disc's shortest
path (``core.planning.disc.disc_shortest_path``, the benchmark's lower bound) and of the drive
loop's route (``core.drive.guide``).

The graph's vertices are points (vertex 0 the start, vertex 1 the goal); which vertices a vertex
sees is asked (``edges(i, js) -> bool mask``) only when the search expands it, so with the
straight distance to the goal as the (admissible, consistent) heuristic only the vertices inside
the ellipse of the answer's length are ever expanded.  What "sees" means (a segment covered by a
free space, an exact motion check, an answer remembered from an earlier map) is the caller's.
"""
from __future__ import annotations

import heapq

import numpy as np

__all__ = ["lazy_astar", "reflex_vertices"]


def lazy_astar(P: np.ndarray, edges, *, start: int = 0, goal: int = 1, stop=None,
               max_expansions: int | None = None) -> list[int] | None:
    """The shortest chain of vertex indices from ``start`` to ``goal`` over the points ``P`` (n, 2),
    ``edges(i, js)`` telling which of the not yet closed vertices ``js`` vertex ``i`` sees, or None
    (no chain, ``stop`` set -- an Event-like -- or more than ``max_expansions`` vertices expanded)."""
    P = np.asarray(P, dtype=float)
    n = len(P)
    h = np.hypot(*(P - P[goal]).T)
    dist = np.full(n, np.inf)
    prev = np.full(n, -1)
    dist[start] = 0.0
    closed = np.zeros(n, dtype=bool)
    heap = [(h[start], start)]
    expansions = 0
    while heap:
        if stop is not None and stop.is_set():
            return None
        _, i = heapq.heappop(heap)
        if closed[i]:
            continue
        if i == goal:
            out = [goal]
            while out[-1] != start:
                out.append(int(prev[out[-1]]))
            return out[::-1]
        if max_expansions is not None and expansions >= max_expansions:
            return None
        closed[i] = True
        expansions += 1
        js = np.flatnonzero(~closed)
        if len(js):
            js = js[np.asarray(edges(i, js), dtype=bool)]
        nd = dist[i] + np.hypot(*(P[js] - P[i]).T)
        better = nd < dist[js]
        for j, d in zip(js[better].tolist(), nd[better].tolist()):
            dist[j] = d
            prev[j] = i
            heapq.heappush(heap, (d + h[j], j))
    return None


def reflex_vertices(free) -> np.ndarray:
    """The vertices of the (multi)polygon ``free`` where its boundary turns away from the free space
    (the corners of the obstacles that stick into it): a shortest path in ``free`` bends only there."""
    import shapely
    from shapely.geometry.polygon import orient

    out = []
    for poly in shapely.get_parts(free):
        poly = orient(poly, 1.0)  # the free space on the left of every ring
        for ring in [poly.exterior, *poly.interiors]:
            V = np.asarray(ring.coords)[:-1]
            if len(V) < 3:
                continue
            e1, e2 = V - np.roll(V, 1, 0), np.roll(V, -1, 0) - V
            out.append(V[e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0])
    return np.concatenate(out) if out else np.zeros((0, 2))
