"""The robot's inscribed disc: what no valid path of the robot can beat.

The disc of the largest radius about the reference point inside the footprint
(``inscribed_radius``) is inside the footprint at every configuration, so every valid path of the
robot is a valid path of the disc.  Two consequences, both computed here on the disc's free space
(``disc_space``: the wall shrunk by the radius, the blocks grown by it):

* ``prove_unsolvable``: when start and goal lie in different connected pieces of that space, no
  path of the robot exists -- ``mrs plan`` says so at once instead of searching until the time
  limit (e.g. a robot wider than every door);
* ``disc_shortest_path``: the disc's shortest path, by a visibility graph, is a lower bound of the
  length of every valid path (``bench/lower_bound.py``, the benchmark's bound).

shapely approximates the arcs of the offsets by chords whose ends lie on the arcs, so the grown
blocks are slightly smaller and the shrunk wall slightly larger than exactly: the free space
computed is a superset of the true one, the bound stays a lower bound and a proof stays a proof
(the radius is also taken a hair smaller, so that a passage exactly as wide as the disc never
counts as closed).
"""
from __future__ import annotations

import heapq

import numpy as np

#: no proof attempted (None) on worlds with more polygon vertices than this: the offsets and the
#: union would take longer than the search they could save
PROOF_MAX_VERTICES = 60000
#: no bound (None) for free spaces with more boundary vertices than this (forest400: ~2800 and
#: minutes of A*)
MAX_VERTICES = 2000


def inscribed_radius(shape) -> float:
    """The radius of the largest disc about the reference point inside the footprint ``shape``."""
    import shapely

    from core.world import geometry as geo

    fp = geo.to_shapely(shape)
    c = shapely.Point(0.0, 0.0)
    return float(fp.exterior.distance(c)) if fp.contains(c) else 0.0


def disc_space(world, r: float):
    """Where a disc of radius ``r`` may be centred: (the wall shrunk by ``r``, the blocks grown by
    it).  shapely's arcs are chords with their ends on the arc, so the wall is (slightly) larger
    and the blocks smaller than exactly: a segment that leaves the shrunk wall or passes through a
    grown block is never a free motion of a footprint that contains the disc."""
    import shapely  # noqa: F401  (geo.to_shapely needs it)

    from core.world import geometry as geo

    wall = geo.to_shapely(world.wall.points)
    wall = wall.buffer(-r, quad_segs=2) if r > 0 else wall
    grown = [geo.to_shapely(b.points) for b in world.blocks]
    return wall, [b.buffer(r, quad_segs=1) for b in grown] if r > 0 else grown


def disc_free_space(world, r: float):
    """The disc's free space as one (multi)polygon (a superset of the true one)."""
    import shapely

    wall, grown = disc_space(world, r)
    return wall.difference(shapely.union_all(grown)) if grown else wall


def prove_unsolvable(world, shape, start, goal) -> str | None:
    """Why no path of a robot with footprint ``shape`` can join ``start`` and ``goal`` (poses or
    (x, y, ...) tuples), or None when the disc's free space joins them (or the world is too large
    to try, ``PROOF_MAX_VERTICES``).  Only the inscribed disc is used: None proves nothing."""
    import shapely

    n = len(world.wall.points) + sum(len(b.points) for b in world.blocks)
    r = inscribed_radius(shape)
    if n > PROOF_MAX_VERTICES or r <= 0:
        return None
    r = r * (1 - 1e-9) - 1e-12
    free = disc_free_space(world, r)
    s = shapely.Point(_xy(start))
    g = shapely.Point(_xy(goal))
    parts = shapely.get_parts(free)
    where = [next((k for k, p in enumerate(parts) if p.covers(q)), None) for q in (s, g)]
    if where[0] is not None and where[0] == where[1]:
        return None
    d = 2 * inscribed_radius(shape)
    if where[0] is None or where[1] is None:
        tag = "start" if where[0] is None else "goal"
        return f"the robot's inscribed disc ({d:.3g} m across) does not fit at the {tag}"
    return (f"the robot's inscribed disc ({d:.3g} m across) cannot get from the start to the goal: "
            "no passage between them is that wide")


def _xy(p):
    return (float(p.x), float(p.y)) if hasattr(p, "x") else (float(p[0]), float(p[1]))


def disc_shortest_path(project, shape=None) -> float | None:
    """The length of the inscribed disc's shortest path from the robot's start to its goal (a
    lower bound of every valid path's), None when there is none or the visibility graph would
    have more than ``MAX_VERTICES`` vertices.  ``shape``: the footprint (default the robot's)."""
    import shapely

    r = inscribed_radius(project.robot.shape if shape is None else shape)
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
