"""The convex pieces every exact check works on, and the checks' tolerances.

A footprint, a block or the outside of a non-convex wall is split into convex polygons
(``convex_pieces``) whose union it is; the motion checks (``core.motion.checker``) and through
them the pose rule (``core.motion.collision``) test piece against piece.  numpy, shapely and
mapbox-earcut are imported only when a polygon is not convex.
"""
from __future__ import annotations

from core.world import geometry as geo

#: numeric tolerance (metres) of the motion checks: a gap smaller than this counts as touching
MOTION_EPS = 1e-9
#: default bound (metres) of the conservative margin used for rotations
DEFAULT_ROTATION_TOLERANCE = 0.005
#: the most vertices of one convex piece: the checks pad every piece to the largest one and
#: compare every axis with every vertex, so one 1000-vertex piece would cost a 1000 x 1000
#: array per obstacle piece (gigabytes for a 2000-vertex star); a fan of small pieces covers
#: the same area
MAX_PIECE_VERTICES = 16

#: a block or a non-convex wall of more vertices than this is simplified before it is decomposed
#: (``simplified``): decomposing 150 000 vertices took half a minute and gigabytes
SIMPLIFY_ABOVE = 5000
#: the simplification's tolerance: this share of the robot's smaller bounding-box side, at most
#: ``SIMPLIFY_MAX`` metres (far below anything the robot could pass through)
SIMPLIFY_SHARE, SIMPLIFY_MAX = 0.01, 0.002

#: decompositions by shape: the vertices relative to the first one (bytes) -> the pieces relative
#: to it, as one array of their vertices one after another and the vertex count of each
_PIECES_CACHE: dict[bytes, tuple] = {}


def convex_pieces(points) -> list[list[tuple[float, float]]]:
    """A simple polygon as a list of convex polygons whose union it is (the polygon itself when
    convex; otherwise its triangles -- ``triangles`` -- merged a la Hertel-Mehlhorn,
    ``geometry.merge_triangles``); no piece has more than ``MAX_PIECE_VERTICES`` vertices (a
    larger one is split into a fan).  The decomposition of a shape is cached by its vertices
    relative to the first one, so many copies of one shape (a world of identical blocks) are
    decomposed once; the decomposition itself is always made on the polygon as given (relative
    coordinates are rounded: a valid ring that passes within 1e-15 m of itself could become
    invalid, and GEOS then fails with "Unable to find a convex corner"); a copy elsewhere gets
    the pieces moved, exact to the rounding (~1e-13 m, far below ``MOTION_EPS``)."""
    pts = [(float(x), float(y)) for x, y in points]
    if geo.is_convex(pts):
        return geo.split_convex(pts, MAX_PIECE_VERTICES)
    flat, counts = nonconvex_pieces(pts)
    out, i = [], 0
    xy = [tuple(v) for v in flat.tolist()]
    for k in counts.tolist():
        out.append(xy[i:i + k])
        i += k
    return out


def nonconvex_pieces(points):
    """``convex_pieces`` of a polygon known not to be convex, as numpy: the pieces' vertices one
    after another ((n, 2) float array) and each piece's vertex count ((P,) int array)."""
    import numpy as np

    a = np.asarray(points, dtype=float).reshape(-1, 2)
    rel = a - a[0]
    key = rel.tobytes()
    hit = _PIECES_CACHE.get(key)
    if hit is not None:
        return hit[0] + a[0], hit[1]
    pieces = _decompose([(float(x), float(y)) for x, y in a.tolist()])
    counts = np.fromiter(map(len, pieces), dtype=np.int64, count=len(pieces))
    flat = np.array([v for p in pieces for v in p], dtype=float).reshape(-1, 2)
    if len(_PIECES_CACHE) > 4096:
        _PIECES_CACHE.clear()
    _PIECES_CACHE[key] = (flat - a[0], counts)
    return flat, counts


def _decompose(pts: list[tuple[float, float]]) -> list[list[tuple[float, float]]]:
    tris = triangles(pts)
    if tris is None:  # the ear cutting's answer did not prove itself: GEOS's constrained Delaunay
        return geo.convex_decomposition(geo.to_shapely(pts), MAX_PIECE_VERTICES)
    xy, idx = tris
    return geo.merge_triangles(xy, idx, MAX_PIECE_VERTICES)


def triangles(pts):
    """A simple polygon's triangulation by ear cutting (mapbox-earcut, C++: ten times faster than
    GEOS's constrained Delaunay triangulation on traced map blocks), as (vertices, counter-clockwise
    index triples), or None when the answer does not prove to be a triangulation of the polygon:
    n - 2 triangles, all of one orientation and of positive area (slivers kept), every ring edge
    used once in its direction and every other edge once in each direction, and the areas summing
    to the polygon's (to the rounding).  Together these make the triangles tile the polygon."""
    import numpy as np
    import mapbox_earcut

    a = np.asarray(pts, dtype=float).reshape(-1, 2)
    if len(a) < 3 or not np.isfinite(a).all():
        return None
    e = np.roll(a, -1, axis=0) - a
    turn = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    a = a[np.roll(turn != 0.0, 1)]  # a vertex exactly on its neighbours' line: the region is the same without it
    n = len(a)
    if n < 3:
        return None
    c = a - a.mean(axis=0)  # the shoelace about the centre: no cancellation far from the origin
    x, y = c[:, 0], c[:, 1]
    area2 = float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
    # the rounding of both sums: n products of coordinates of the polygon's extent
    slack = 1e-9 * abs(area2) + 64.0 * n * 2.2e-16 * float(np.abs(c).max()) ** 2
    if area2 < 0:
        a = a[::-1].copy()
        area2 = -area2
    if not area2 > 0:
        return None
    try:
        t = np.asarray(mapbox_earcut.triangulate_float64(a, np.array([n], dtype=np.uint32)), dtype=np.int64)
    except Exception:  # noqa: BLE001 -- any failure of the library: the GEOS path decides
        return None
    if len(t) != 3 * (n - 2):
        return None
    t = t.reshape(-1, 3)
    p = a[t]
    cross = ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
             - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    if cross.sum() < 0:  # one orientation for all (a sliver of the other is no triangulation)
        t, cross = t[:, ::-1].copy(), -cross
    if not (cross > 0).all() or abs(float(cross.sum()) - area2) > slack:
        return None
    u = t.reshape(-1)
    v = np.roll(t, -1, axis=1).reshape(-1)
    he = np.sort(u * n + v)
    if (he[1:] == he[:-1]).any():  # a half-edge twice
        return None
    on_ring = v == (u + 1) % n
    if on_ring.sum() != n:  # with no half-edge twice: every ring edge once, in its direction
        return None
    inner = u[~on_ring] * n + v[~on_ring]
    if not np.array_equal(np.sort(inner), np.sort(v[~on_ring] * n + u[~on_ring])):  # each diagonal both ways
        return None
    return a.tolist(), t.tolist()


def simplify_tolerance(robot_shape) -> float:
    """The tolerance (metres) huge polygons are simplified within, for a robot of this shape."""
    xs = [float(x) for x, _ in robot_shape]
    ys = [float(y) for _, y in robot_shape]
    side = min(max(xs) - min(xs), max(ys) - min(ys))
    return max(1e-6, min(SIMPLIFY_MAX, SIMPLIFY_SHARE * side))


def simplified(points, tolerance: float, *, grow: bool):
    """A huge simple polygon (more than ``SIMPLIFY_ABOVE`` vertices) replaced by one of few
    vertices that is on the safe side: ``grow`` (a block) -- it covers the original; else (the
    wall) -- the original covers it.  Douglas-Peucker within ``tolerance`` (GEOS, topology kept),
    then offset by ``tolerance`` outwards or inwards (mitred corners: few new vertices), and the
    containment is checked (GEOS) rather than trusted.  The polygon (shapely) when that worked;
    None to keep the original (small enough, or the check failed)."""
    import numpy as np
    import shapely

    if len(points) <= SIMPLIFY_ABOVE:
        return None
    poly = shapely.polygons(np.asarray(points, dtype=float).reshape(-1, 2))  # vectorised: no per-vertex Python
    if not poly.is_valid:
        return None
    s = shapely.simplify(poly, tolerance, preserve_topology=True)
    g = s.buffer(tolerance if grow else -tolerance, join_style="mitre", mitre_limit=2.0)
    if g.is_empty or g.geom_type != "Polygon":
        return None
    if grow:
        g = shapely.Polygon(g.exterior)  # a hole would only be part of the block again
    if shapely.get_num_coordinates(g) >= len(points) or not (g.covers(poly) if grow else poly.covers(g)):
        return None
    return g
