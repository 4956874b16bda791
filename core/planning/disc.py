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
    from core.planning.visibility import lazy_astar

    seq = lazy_astar(P, visible)
    return None if seq is None else float(np.hypot(*np.diff(P[seq], axis=0).T).sum())


#: ``disc_route``: no route on free spaces with more boundary vertices than this
ROUTE_MAX_VERTICES = 250
#: ``disc_route``'s edge test takes the obstacles this much (metres) smaller than the free space
#: whose vertices it joins (less than the 1e-6 m the route keeps beyond the circumscribed disc)
ROUTE_SLACK = 1e-7
#: ``disc_route`` tests only the edges tangent at both ends (False: every edge; the same routes)
TANGENT_ONLY = True


def _isolated_holes(wall, grown) -> int:
    """How many of the convex ``grown`` obstacles meet no other and lie inside ``wall``: each is a
    hole of the free space with at least 3 corners where a shortest path may bend, so
    ``disc_route``'s vertex count is at least 3 times this (a lower bound found without the
    union, 0.2 s on 1 500 blocks, only to give up)."""
    import shapely

    if len(grown) * 3 + 2 <= ROUTE_MAX_VERTICES // 4:
        return 0  # few obstacles: the union is cheap, no bound needed
    a, _ = shapely.STRtree(grown).query(grown, predicate="intersects")
    alone = np.flatnonzero(np.bincount(a, minlength=len(grown)) == 1)  # meets only itself
    return int(shapely.contains_properly(wall, grown[alone]).sum()) if len(alone) else 0


def disc_route(validator, start, goal, *, max_vertices: int = ROUTE_MAX_VERTICES, stop=None, hulls: bool = True):
    """A route for an omnidirectional robot around the right side of every obstacle: the shortest
    path of the footprint's *circumscribed* disc (radius: the farthest vertex, ``validator.radius``)
    through a visibility graph of its free space, mitred (the grown blocks contain, the shrunk wall
    is contained in, the exact offsets), so that on every inner segment the robot is free at any
    heading.  The motions from the start and into the goal keep the start's and the goal's heading
    and are checked exactly; on the way between, the heading turns evenly with the distance.
    Returns the (N, 3) path, or None (no route, too many vertices, ``stop`` set).  The caller
    checks the route exactly before it uses it (the offsets are polygons, the check is the rule).
    ``hulls`` (default): around each block's convex hull; False: around the block itself (a
    non-convex block such as a spiral wall, whose hull would close the way; more vertices)."""
    import shapely

    from core.world import geometry as geo

    world = validator.world
    R = float(validator.radius)
    tol = float(getattr(getattr(validator, "_motion", None), "rotation_tolerance", 1e-3))
    wall = geo.to_shapely(world.wall.points).buffer(-R - 1.01 * tol, join_style="mitre")
    # touching a block is a collision, and a turning motion is checked with a margin (the
    # rotation tolerance): the route keeps that much more than R from the blocks
    # around each block's convex hull: a larger obstacle (the route stays valid), far fewer
    # vertices for the visibility tests (a taut path bends at hull corners anyway, unless two
    # hulls close a gap the blocks leave: then the route goes round, and SHORTEN's input is
    # RRPC's path)
    polys = np.array([geo.to_shapely(b.points) for b in world.blocks], dtype=object)
    hulls = shapely.convex_hull(polys) if hulls and len(polys) else polys
    grow = R * (1 + 1e-6) + 1.01 * tol + 1e-6
    grown = shapely.buffer(hulls, grow, join_style="mitre") if len(hulls) else hulls
    if 2 + 3 * _isolated_holes(wall, grown) > max_vertices:
        return None  # as below, without the union: the free space has too many corners
    free = wall.difference(shapely.union_all(grown)) if len(grown) else wall
    if free.is_empty:
        return None
    s, g = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    from shapely.geometry.polygon import orient

    pts = [s[:2], g[:2]]
    nbs = [np.zeros((2, 2)), np.zeros((2, 2))]  # each vertex's ring neighbours (start, goal: none)
    for poly in shapely.get_parts(free):
        poly = orient(poly, 1.0)  # the free space on the left of every ring
        for ring in [poly.exterior, *poly.interiors]:
            V = np.asarray(ring.coords)[:-1]
            e1, e2 = V - np.roll(V, 1, 0), np.roll(V, -1, 0) - V
            # a shortest path bends only where the free space's boundary turns right
            bend = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
            pts.extend(V[bend])
            nbs.extend(np.stack([np.roll(V, 1, 0)[bend], np.roll(V, -1, 0)[bend]], axis=1))
    if len(pts) > max_vertices:
        return None
    P = np.asarray(pts, dtype=float)
    NB = np.asarray(nbs, dtype=float)  # (n, 2, 2)
    n = len(P)

    def tangent(v: np.ndarray, w) -> np.ndarray:
        """Is the line from vertices ``v`` towards points ``w`` tangent to the boundary at ``v``
        (both ring neighbours on one side)?  A shortest path only leaves or reaches a corner it
        bends at along such a line (the reduced visibility graph), so no other edge is tested."""
        d = w - P[v]
        a, b = NB[v, 0] - P[v], NB[v, 1] - P[v]
        c1 = d[..., 0] * a[..., 1] - d[..., 1] * a[..., 0]
        c2 = d[..., 0] * b[..., 1] - d[..., 1] * b[..., 0]
        dd = d[..., 0] ** 2 + d[..., 1] ** 2
        scale = dd * np.sqrt((a[..., 0] ** 2 + a[..., 1] ** 2) * (b[..., 0] ** 2 + b[..., 1] ** 2))
        return c1 * c2 >= -1e-9 * scale  # (collinear neighbours count as one side)
    # the edge test: a segment is free when it stays in the shrunk wall and meets no grown hull,
    # both taken ``ROUTE_SLACK`` smaller than the free space's own (its vertices lie on their
    # boundaries): one STRtree query of prepared convex hulls per batch of segments instead of
    # ``covers`` against the whole free space (3-10x faster on forests; the caller checks the
    # route exactly, so the slack never makes a path unsafe)
    wall_t = geo.to_shapely(world.wall.points).buffer(-R - 1.01 * tol + ROUTE_SLACK, join_style="mitre")
    shapely.prepare(wall_t)
    # the grown obstacles prepared (GEOS's prepared intersects), their boxes in an STRtree: the
    # box candidates first, then the exact predicate on the prepared geometry
    slim = np.array([h.buffer(grow - ROUTE_SLACK, join_style="mitre") for h in hulls], dtype=object)
    shapely.prepare(slim)
    tree = shapely.STRtree(slim) if len(slim) else None

    def clear(lines) -> np.ndarray:
        ok = shapely.covers(wall_t, lines)
        if tree is not None and len(lines):
            li, oi = tree.query(lines)
            if len(li):
                hit = shapely.intersects(slim[oi], lines[li])
                ok[li[hit]] = False
        return ok

    def edges(i: int, js: np.ndarray) -> np.ndarray:
        """Which of the segments from vertex i to the (inner) vertices js are free (and tangent)."""
        ok = tangent(js, P[i]) if TANGENT_ONLY else np.ones(len(js), dtype=bool)
        if i >= 2 and TANGENT_ONLY:
            ok &= tangent(np.full(len(js), i), P[js])
        out = np.zeros(len(js), dtype=bool)
        k = np.flatnonzero(ok)
        if len(k):
            out[k] = free_edges(i, js[k])
        return out

    def free_edges(i: int, js: np.ndarray) -> np.ndarray:
        if i == 0:  # from the start, at its heading: exact (one batch), where beyond 2 R from
            # the start the segment is in the disc's free space (a cheap necessary condition)
            d = P[js] - s[:2]
            L = np.hypot(d[:, 0], d[:, 1])
            a = s[:2] + d * np.minimum(1.0, 2 * R / np.maximum(L, 1e-12))[:, None]
            far = L > 2 * R
            ok = np.ones(len(js), dtype=bool)
            if far.any():
                ok[far] = clear(shapely.linestrings(np.stack([a[far], P[js][far]], axis=1)))
            k = np.flatnonzero(ok)
            if len(k):
                B = np.column_stack([P[js[k]], np.full(len(k), s[2])])
                ok[k] = validator.motions_free(np.repeat(s[None], len(k), 0), B)
            return ok
        return clear(shapely.linestrings(np.stack([np.repeat(P[i][None], len(js), 0), P[js]], axis=1)))

    h = np.hypot(*(P - P[1]).T)
    dist = np.full(n, np.inf)
    dist[0] = 0.0
    prev = np.full(n, -1)
    closed = np.zeros(n, dtype=bool)
    heap = [(h[0], 0)]
    while heap:
        if stop is not None and stop.is_set():
            return None
        f, i = heapq.heappop(heap)
        if closed[i]:
            continue
        if i == 1:
            break
        closed[i] = True
        js = np.flatnonzero(~closed)
        js = js[js >= 2]
        js = js[edges(i, js)] if len(js) else js
        nd = dist[i] + np.hypot(*(P[js] - P[i]).T)
        better = nd < dist[js]
        for j, d in zip(js[better].tolist(), nd[better].tolist()):
            dist[j] = d
            prev[j] = i
            heapq.heappush(heap, (d + h[j], j))
        # into the goal, at its heading: exact, and only when it would be shorter
        d = dist[i] + h[i]
        if i >= 2 and d < dist[1] and validator.motion_free((P[i, 0], P[i, 1], g[2]), g):
            dist[1] = d
            prev[1] = i
            heapq.heappush(heap, (d, 1))
    if not np.isfinite(dist[1]):
        return None
    seq = [1]
    while seq[-1] != 0:
        seq.append(int(prev[seq[-1]]))
    seq.reverse()
    xy = P[seq]
    # headings: the start's on the first motion, the goal's on the last, evenly turned between
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    out = np.column_stack([xy, np.zeros(len(xy))])
    out[0, 2], out[-1, 2] = s[2], g[2]
    if len(xy) > 2:
        a, b = cum[1], cum[-2]
        turn = (g[2] - s[2] + np.pi) % (2 * np.pi) - np.pi
        f = (cum[1:-1] - a) / (b - a) if b > a else np.zeros(len(xy) - 2)
        out[1:-1, 2] = s[2] + f * turn
        out[1:-1, 2] = (out[1:-1, 2] + np.pi) % (2 * np.pi) - np.pi
    return out
