"""Is a configuration of the robot free?  The convex pieces every exact check works on.

A configuration is free when the footprint placed at it lies inside the wall polygon (touching
the wall's boundary is allowed) and shares no point with any block (touching is a collision),
as ``docs/spec/project-format.md`` defines.

``ConfigurationChecker`` answers with shapely and names the blocks a pose hits (the editor's and
``validate``'s diagnostics).  The exact *motion* checks are in ``core.motion.checker``; the one validity
rule every user asks (planners, RRPC, ``mrs check``, the editor) is ``core.motion.validator.MotionValidator``.
"""
from __future__ import annotations

import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from core.world import geometry as geo
from core.world.model import Pose, Robot, World

#: numeric tolerance (metres) of the motion checks: a gap smaller than this counts as touching
MOTION_EPS = 1e-9
#: default bound (metres) of the conservative margin used for rotations
DEFAULT_ROTATION_TOLERANCE = 0.005


class ConfigurationChecker:
    """Answers ``is_free(pose)`` for one world and one robot, with prepared geometries and an
    STRtree over the blocks so that many blocks stay cheap."""

    def __init__(self, world: World, robot: Robot):
        self.world = world
        self.robot = robot
        self.wall = geo.to_shapely(world.wall.points)
        shapely.prepare(self.wall)
        self.blocks = [geo.to_shapely(b.points) for b in world.blocks]
        for b in self.blocks:
            shapely.prepare(b)
        self.tree = shapely.STRtree(self.blocks) if self.blocks else None

    def footprint(self, pose: Pose) -> ShapelyPolygon:
        return geo.to_shapely(self.robot.footprint_at(pose))

    def inside_wall(self, pose: Pose) -> bool:
        return bool(self.wall.covers(self.footprint(pose)))

    def colliding_blocks(self, pose: Pose) -> list[int]:
        """Indices of the blocks the footprint at ``pose`` touches or overlaps."""
        if self.tree is None:
            return []
        fp = self.footprint(pose)
        return [int(i) for i in self.tree.query(fp, predicate="intersects")]

    def is_free(self, pose: Pose) -> bool:
        return self.inside_wall(pose) and not self.colliding_blocks(pose)



_PIECES_CACHE: dict[tuple, list[list[tuple[float, float]]]] = {}
#: the most vertices of one convex piece: the checks pad every piece to the largest one and
#: compare every axis with every vertex, so one 1000-vertex piece would cost a 1000 x 1000
#: array per obstacle piece (gigabytes for a 2000-vertex star); a fan of small pieces covers
#: the same area
MAX_PIECE_VERTICES = 16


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


def __getattr__(name):  # the motion checks moved to core.motion.checker (old imports keep working)
    if name in ("MotionChecker", "motion_free_reference"):
        from core.motion import checker as motion

        return getattr(motion, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
