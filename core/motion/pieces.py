"""The convex pieces every exact check works on, and the checks' tolerances.

A footprint, a block or the outside of a non-convex wall is split into convex polygons
(``convex_pieces``) whose union it is; the motion checks (``core.motion.checker``) and through
them the pose rule (``core.motion.collision``) test piece against piece.  numpy-free (the
decomposition imports shapely when a polygon is not convex).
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

_PIECES_CACHE: dict[tuple, list[list[tuple[float, float]]]] = {}


def convex_pieces(points) -> list[list[tuple[float, float]]]:
    """A simple polygon as a list of convex polygons whose union it is (the polygon itself when
    convex; otherwise ``geometry.convex_decomposition``: its constrained Delaunay triangles
    merged a la Hertel-Mehlhorn, O(n log n)); no piece has more than ``MAX_PIECE_VERTICES``
    vertices (a larger one is split into a fan).  The decomposition of a shape is cached by its vertices
    relative to the first one, so many copies of one shape (a world of identical blocks) are
    decomposed once."""
    pts = [(float(x), float(y)) for x, y in points]
    if geo.is_convex(pts):
        return geo.split_convex(pts, MAX_PIECE_VERTICES)
    x0, y0 = pts[0]
    key = tuple((x - x0, y - y0) for x, y in pts)
    rel = _PIECES_CACHE.get(key)
    if rel is None:
        rel = geo.convex_decomposition(geo.to_shapely(list(key)), MAX_PIECE_VERTICES)
        if len(_PIECES_CACHE) > 4096:
            _PIECES_CACHE.clear()
        _PIECES_CACHE[key] = rel
    return [[(x + x0, y + y0) for x, y in piece] for piece in rel]
