"""Plane geometry on shapely 2: polygons, transforms, primitives and collision tests.

The thesis builds its collision detection from five primitive tests (figures 15-19): point and
segment, segment and segment, point and polygon, segment and polygon, polygon and polygon.  They
are kept here under those names, on top of shapely's exact predicates, so that convex and
non-convex polygons are handled alike.

numpy and shapely are imported by the functions that need them, not with this module: reading a
project (``core.world.model``, ``core.world.project``) and ``mrs info`` do without them (``bench/bench_startup.py``).

Conventions: a *point* is an ``(x, y)`` tuple of floats in metres; a *polygon* is a sequence of
points (either orientation, first point not repeated); angles are in radians unless a name says
``_deg``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Iterable, Sequence

#: the angle rule lives in core.world.angles; these names stay for geometry's users
from core.world.angles import diff as angle_diff, wrap as wrap_angle  # noqa: F401

if TYPE_CHECKING:
    import numpy as np
    from shapely.geometry import Polygon as ShapelyPolygon

Point = tuple[float, float]
Points = list[Point]

EPS = 1e-9


# --------------------------------------------------------------------------- conversions

def to_shapely(points: Sequence[Point]) -> ShapelyPolygon:
    """A shapely polygon from a list of points (no validity repair)."""
    from shapely.geometry import Polygon as ShapelyPolygon

    if len(points) > 1000:  # vectorised (a 150 000-vertex wall: 0.02 s instead of 0.3 s)
        import numpy as np
        import shapely

        return shapely.polygons(np.asarray(points, dtype=float).reshape(-1, 2))
    return ShapelyPolygon([(float(x), float(y)) for x, y in points])


def from_shapely(poly: ShapelyPolygon) -> Points:
    """The exterior ring of a shapely polygon as a list of points, without the closing point."""
    coords = list(poly.exterior.coords)
    if len(coords) > 1 and coords[0] == coords[-1]:
        coords = coords[:-1]
    return [(float(x), float(y)) for x, y in coords]


def polygon_problem(points: Sequence[Point]) -> str | None:
    """Why ``points`` is not a usable simple polygon, or ``None`` when it is.

    A polygon needs at least 3 points, finite coordinates, a non-zero area and no
    self-intersection.
    """
    if len(points) < 3:
        return f"polygon needs at least 3 points, has {len(points)}"
    for x, y in points:
        if not (math.isfinite(x) and math.isfinite(y)):
            return "polygon has a coordinate that is not a finite number"
    from shapely.validation import explain_validity

    poly = to_shapely(points)
    if poly.convex_hull.area < EPS:
        return "polygon has zero area"
    if not poly.is_valid:
        reason = explain_validity(poly)
        if "Self-intersection" in reason:
            return f"polygon intersects itself ({_where(reason)})"
        if abs(poly.area) >= EPS:
            return f"polygon is not simple ({reason})"
    if abs(poly.area) < EPS:
        return "polygon has zero area"
    if len(set(points)) != len(points):
        return "polygon repeats a vertex"
    return None


def _where(reason: str) -> str:
    # shapely says e.g. "Self-intersection[5 5]"
    if "[" in reason and reason.endswith("]"):
        coords = reason[reason.index("[") + 1 : -1].split()
        try:
            return "at x=%g y=%g" % (float(coords[0]), float(coords[1]))
        except (ValueError, IndexError):
            pass
    return reason


def is_simple(points: Sequence[Point]) -> bool:
    return polygon_problem(points) is None


def area(points: Sequence[Point]) -> float:
    """The area the outline encloses (shoelace; the same as shapely's ``area``, GEOS computes
    it so too, also for an outline that crosses itself); 0 for fewer than 3 points."""
    return abs(signed_area(points))


def signed_area(points: Sequence[Point]) -> float:
    """Shoelace area: positive for counter-clockwise polygons."""
    pts = [(float(x), float(y)) for x, y in points]
    if len(pts) < 3:
        return 0.0
    x0, y0 = pts[0]  # relative to the first vertex: no cancellation far from the origin
    s = 0.0
    for (xa, ya), (xb, yb) in zip(pts, pts[1:] + pts[:1]):
        s += (xa - x0) * (yb - y0) - (ya - y0) * (xb - x0)
    return 0.5 * s


def is_convex(points: Sequence[Point]) -> bool:
    pts = [(float(x), float(y)) for x, y in points]
    n = len(pts)
    cross = []
    for i in range(n):
        (x0, y0), (x1, y1), (x2, y2) = pts[i], pts[(i + 1) % n], pts[(i + 2) % n]
        c = (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1)
        if abs(c) > EPS:
            cross.append(c)
    return all(c > 0 for c in cross) or all(c < 0 for c in cross)


def centroid(points: Sequence[Point]) -> Point:
    c = to_shapely(points).centroid
    return (float(c.x), float(c.y))


def bounds(points: Sequence[Point]) -> tuple[float, float, float, float]:
    if not len(points):
        raise ValueError("bounds of no points")
    xs = [float(p[0]) for p in points]
    ys = [float(p[1]) for p in points]
    return (min(xs), min(ys), max(xs), max(ys))


# --------------------------------------------------------------------------- transforms

def translate(points: Sequence[Point], dx: float, dy: float) -> Points:
    return [(x + dx, y + dy) for x, y in points]


def rotate(points: Sequence[Point], angle: float, origin: Point | None = None) -> Points:
    """Rotate counter-clockwise by ``angle`` radians about ``origin`` (default: the centroid)."""
    ox, oy = centroid(points) if origin is None else origin
    c, s = math.cos(angle), math.sin(angle)
    return [(ox + c * (x - ox) - s * (y - oy), oy + s * (x - ox) + c * (y - oy)) for x, y in points]


def scale(points: Sequence[Point], sx: float, sy: float | None = None, origin: Point | None = None) -> Points:
    """Scale by ``sx`` (and ``sy``, default ``sx``) about ``origin`` (default: the centroid)."""
    sy = sx if sy is None else sy
    ox, oy = centroid(points) if origin is None else origin
    return [(ox + sx * (x - ox), oy + sy * (y - oy)) for x, y in points]


def place(points: Sequence[Point], x: float, y: float, theta: float) -> Points:
    """A footprint given in the robot frame, placed at pose (x, y, theta)."""
    c, s = math.cos(theta), math.sin(theta)
    return [(x + c * px - s * py, y + s * px + c * py) for px, py in points]


def offset(points: Sequence[Point], distance: float, *, join: str = "mitre") -> Points:
    """The equidistant polygon: grown outwards by ``distance`` (shrunk when negative).

    ``join`` is ``"mitre"`` (sharp corners, as the thesis's equidistant), ``"round"`` or
    ``"bevel"``.  A shrink that makes the polygon vanish raises ``ValueError``.
    """
    grown = to_shapely(points).buffer(distance, join_style=join, mitre_limit=10.0)
    if grown.is_empty:
        raise ValueError("offset polygon is empty")
    if grown.geom_type == "MultiPolygon":
        grown = max(grown.geoms, key=lambda g: g.area)
    return from_shapely(grown)


# --------------------------------------------------------------------------- primitives

def regular_polygon(n: int, radius: float, center: Point = (0.0, 0.0), rotation: float = 0.0) -> Points:
    """A regular n-gon inscribed in a circle of ``radius``; the first vertex at angle ``rotation``."""
    if n < 3:
        raise ValueError("a regular polygon needs at least 3 sides")
    if radius <= 0:
        raise ValueError("radius must be positive")
    cx, cy = center
    return [
        (cx + radius * math.cos(rotation + 2 * math.pi * k / n), cy + radius * math.sin(rotation + 2 * math.pi * k / n))
        for k in range(n)
    ]


def triangle(size: float, center: Point = (0.0, 0.0)) -> Points:
    """An equilateral triangle with side ``size``, pointing up."""
    return regular_polygon(3, size / math.sqrt(3), center, math.pi / 2)


def square(size: float, center: Point = (0.0, 0.0)) -> Points:
    """An axis-aligned square with side ``size``."""
    h = size / 2
    cx, cy = center
    return [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]


def rectangle(width: float, height: float, center: Point = (0.0, 0.0)) -> Points:
    w, h = width / 2, height / 2
    cx, cy = center
    return [(cx - w, cy - h), (cx + w, cy - h), (cx + w, cy + h), (cx - w, cy + h)]


def circle(radius: float, center: Point = (0.0, 0.0), segments: int = 32) -> Points:
    """A circle approximated by a regular polygon of ``segments`` sides."""
    return regular_polygon(max(8, segments), radius, center)


def star(points_count: int, outer: float, inner: float, center: Point = (0.0, 0.0)) -> Points:
    """A star with ``points_count`` tips on radius ``outer`` and notches on radius ``inner``."""
    if points_count < 3:
        raise ValueError("a star needs at least 3 tips")
    if not 0 < inner < outer:
        raise ValueError("a star needs 0 < inner radius < outer radius")
    cx, cy = center
    out: Points = []
    for k in range(2 * points_count):
        r = outer if k % 2 == 0 else inner
        a = math.pi / 2 + math.pi * k / points_count
        out.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    return out


# --------------------------------------------------------------------------- collision tests
# Each takes plain points; "touching" counts as a collision for these primitives, as in the
# thesis (the robot may touch the wall from inside, which World handles with `covers`).

def point_segment(p: Point, a: Point, b: Point, tol: float = EPS) -> bool:
    """True when point ``p`` lies on segment ``ab`` (within ``tol``)."""
    from shapely.geometry import LineString, Point as ShapelyPoint

    return LineString([a, b]).distance(ShapelyPoint(p)) <= tol


def segment_segment(a: Point, b: Point, c: Point, d: Point) -> bool:
    """True when segments ``ab`` and ``cd`` share at least one point."""
    from shapely.geometry import LineString

    return LineString([a, b]).intersects(LineString([c, d]))


def point_polygon(p: Point, poly: Sequence[Point]) -> bool:
    """True when ``p`` is inside the polygon or on its boundary."""
    from shapely.geometry import Point as ShapelyPoint

    return to_shapely(poly).covers(ShapelyPoint(p))


def segment_polygon(a: Point, b: Point, poly: Sequence[Point]) -> bool:
    """True when segment ``ab`` touches or crosses the (filled) polygon."""
    from shapely.geometry import LineString

    return to_shapely(poly).intersects(LineString([a, b]))


def polygon_polygon(p: Sequence[Point], q: Sequence[Point]) -> bool:
    """True when the two (filled) polygons share at least one point."""
    return to_shapely(p).intersects(to_shapely(q))


def polygons_overlap(p: Sequence[Point], q: Sequence[Point]) -> bool:
    """True when the interiors overlap (touching along an edge or a corner is not overlap)."""
    a, b = to_shapely(p), to_shapely(q)
    return a.intersects(b) and a.intersection(b).area > EPS


def points_in_polygon(xy: np.ndarray, poly: Sequence[Point]) -> np.ndarray:
    """Vectorised ``point_polygon`` over an (N, 2) array."""
    import numpy as np
    import shapely

    xy = np.asarray(xy, dtype=float)
    return shapely.covers(to_shapely(poly), shapely.points(xy))


def as_points(values: Iterable[Iterable[float]]) -> Points:
    return [(float(x), float(y)) for x, y in values]


# --------------------------------------------------------------------------- convex decomposition

def convex_decomposition(poly, max_vertices: int | None = None) -> list[Points]:
    """A polygon (a shapely ``Polygon``, holes allowed, or a point list) as convex pieces whose
    union it is, in O(n log n): shapely's constrained Delaunay triangulation (GEOS), then
    Hertel and Mehlhorn's merge -- every internal diagonal is removed when both its ends stay
    convex -- which gives at most four times the fewest convex pieces.

    Each piece is a counter-clockwise point list.  Triangles of no area are dropped.  With
    ``max_vertices``, no piece has more vertices than that (:func:`split_convex`).
    """
    import numpy as np
    import shapely
    from shapely.geometry import Polygon as ShapelyPolygon

    if not isinstance(poly, ShapelyPolygon):
        poly = to_shapely(poly)
    tris = shapely.get_coordinates(shapely.constrained_delaunay_triangles(poly)).reshape(-1, 4, 2)[:, :3]
    if len(tris) == 0:
        return []
    # drop slivers of no area, orient every triangle counter-clockwise
    cross = ((tris[:, 1, 0] - tris[:, 0, 0]) * (tris[:, 2, 1] - tris[:, 0, 1])
             - (tris[:, 1, 1] - tris[:, 0, 1]) * (tris[:, 2, 0] - tris[:, 0, 0]))
    tris = tris[np.abs(cross) > 2e-15]
    cross = cross[np.abs(cross) > 2e-15]
    cw = cross < 0
    tris[cw] = tris[cw][:, ::-1]
    # vertices by exact coordinates (the triangulation adds none)
    flat = tris.reshape(-1, 2)
    uniq, inv = np.unique(flat, axis=0, return_inverse=True)
    return merge_triangles(uniq.tolist(), inv.reshape(-1, 3).tolist(), max_vertices)


def merge_triangles(xy, tris, max_vertices: int | None = None) -> list[Points]:
    """Hertel and Mehlhorn's merge of a triangulation: ``xy`` the vertices ([x, y] lists),
    ``tris`` counter-clockwise triangles as vertex-index triples (a shared edge is found by its
    two indices); the convex pieces (see :func:`convex_decomposition`)."""
    import numpy as np

    a = np.asarray(xy, dtype=float).reshape(-1, 2)
    idx, counts = merge_triangles_flat(a, np.asarray(tris, dtype=np.int64).reshape(-1, 3))
    pts = [(float(x), float(y)) for x, y in a[idx].tolist()]
    pieces: list[Points] = []
    i = 0
    for k in counts.tolist():
        pieces.append(pts[i:i + k])
        i += k
    if max_vertices is not None:
        pieces = [q for p in pieces for q in split_convex(p, max_vertices)]
    return pieces


def merge_triangles_flat(xy, tris):
    """:func:`merge_triangles` in bulk, of any number of polygons' triangulations at once (their
    vertices numbered apart): ``xy`` an (N, 2) float array, ``tris`` a (T, 3) int array; the
    pieces as the vertex indices of each one after another and each piece's vertex count (no
    split into ``max_vertices``; vertices exactly on their neighbours' line dropped).

    The half-edges and their twins come from numpy (a sort); the merge itself is sequential --
    whether a diagonal can go depends on the diagonals removed before it -- a plain loop over
    the diagonals alone, in the order of the half-edges, so the pieces are the very ones the
    merge of each polygon on its own gives."""
    import numpy as np

    inv = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    n_he = 3 * len(inv)
    if n_he == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    nv = len(xy)
    # half-edges: edge k of triangle t goes from inv[t, k] to inv[t, (k + 1) % 3]
    org_a = inv.reshape(-1)
    h_a = np.arange(n_he)
    nxt_a = h_a - h_a % 3 + (h_a % 3 + 1) % 3
    prv_a = h_a - h_a % 3 + (h_a % 3 + 2) % 3
    dst_a = org_a[nxt_a]  # fixed: merging relinks faces, never moves an edge
    key = org_a * nv + dst_a
    order = np.argsort(key, kind="stable")
    sk = key[order]
    rev = dst_a * nv + org_a
    pos = np.minimum(np.searchsorted(sk, rev), n_he - 1)
    twin = np.where(sk[pos] == rev, order[pos], -1)
    diag = np.flatnonzero(twin > h_a)  # each interior diagonal once, from its smaller half-edge
    org, nxt, prv = org_a.tolist(), nxt_a.tolist(), prv_a.tolist()
    xs, ys = xy[:, 0].tolist(), xy[:, 1].tolist()
    alive = np.ones(n_he, dtype=bool)
    dead = []
    for h, t in zip(diag.tolist(), twin[diag].tolist()):
        # merged face: ... prv[h] -> a -> nxt[t] ...  and  ... prv[t] -> b -> nxt[h] ...
        ph, nh, pt, nt = prv[h], nxt[h], prv[t], nxt[t]
        a, b = org[h], org[t]
        p0, p2 = org[ph], org[nxt[nt]]
        x0, y0, x1, y1, x2, y2 = xs[p0], ys[p0], xs[a], ys[a], xs[p2], ys[p2]
        if not (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) >= 0.0:
            continue
        p0, p2 = org[pt], org[nxt[nh]]
        x0, y0, x1, y1, x2, y2 = xs[p0], ys[p0], xs[b], ys[b], xs[p2], ys[p2]
        if not (x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1) >= 0.0:
            continue
        nxt[ph], prv[nt] = nt, ph
        nxt[pt], prv[nh] = nh, pt
        dead.append(h)
        dead.append(t)
    alive[dead] = False
    # the faces: from each one's smallest half-edge along ``nxt``
    seen = (~alive).tolist()
    ring: list[int] = []
    counts: list[int] = []
    for h in np.flatnonzero(alive).tolist():
        if seen[h]:
            continue
        g, k = h, 0
        while not seen[g]:
            seen[g] = True
            ring.append(org[g])
            g = nxt[g]
            k += 1
        counts.append(k)
    idx = np.asarray(ring, dtype=np.int64)
    cnt = np.asarray(counts, dtype=np.int64)
    return _drop_collinear_flat(xy, idx, cnt)


def _drop_collinear_flat(xy, idx, counts):
    """Many convex rings (vertex indices ``idx`` one ring after another, ``counts`` each) without
    the vertices that lie exactly on the line of their neighbours (a ring of three vertices, or
    one that would keep fewer than three, stays as it is)."""
    import numpy as np

    if len(counts) == 0:
        return idx, counts
    first = np.cumsum(counts) - counts
    ring = np.repeat(np.arange(len(counts)), counts)
    local = np.arange(len(idx)) - first[ring]
    c = counts[ring]
    p0 = xy[idx[first[ring] + (local - 1) % c]]
    p1 = xy[idx]
    p2 = xy[idx[first[ring] + (local + 1) % c]]
    cross = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p1[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p1[:, 0])
    keep = cross != 0.0
    kept = np.bincount(ring, weights=keep, minlength=len(counts))
    whole = (counts <= 3) | (kept < 3)  # such a ring stays as it is
    keep |= whole[ring]
    return idx[keep], np.bincount(ring[keep], minlength=len(counts)).astype(np.int64)


def split_convex(points: Sequence[Point], max_vertices: int) -> list[Points]:
    """A convex polygon as a fan of convex pieces of at most ``max_vertices`` (>= 3) vertices
    each, all sharing its first vertex (the polygon itself when it is small enough)."""
    pts = list(points)
    m = max(3, int(max_vertices))
    if len(pts) <= m:
        return [pts]
    out = []
    i = 1
    while i < len(pts) - 1:
        j = min(i + m - 2, len(pts) - 1)
        out.append([pts[0], *pts[i:j + 1]])
        i = j
    return out
