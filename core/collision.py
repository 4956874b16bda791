"""Is a configuration of the robot free?  The convex pieces every exact check works on.

A configuration is free when the footprint placed at it lies inside the wall polygon (touching
the wall's boundary is allowed) and shares no point with any block (touching is a collision),
as ``shared/spec/project-format.md`` defines.

``ConfigurationChecker`` answers with shapely and names the blocks a pose hits (the editor's and
``validate``'s diagnostics).  The exact *motion* checks are in ``core.motion``; the one validity
rule every user asks (planners, RRPC, ``mrs check``, the editor) is ``core.validity.MotionValidator``.
"""
from __future__ import annotations

import shapely
from shapely.geometry import Polygon as ShapelyPolygon

from . import geometry as geo
from .model import Pose, Robot, World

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


def convex_pieces(points) -> list[list[tuple[float, float]]]:
    """A simple polygon as a list of convex polygons whose union it is (the polygon itself when
    convex; otherwise its constrained Delaunay triangles merged greedily while convex).  The
    decomposition of a shape is cached by its vertices relative to the first one, so many copies
    of one shape (a world of identical blocks) are decomposed once."""
    pts = [(float(x), float(y)) for x, y in points]
    if geo.is_convex(pts):
        return [pts]
    x0, y0 = pts[0]
    key = tuple((x - x0, y - y0) for x, y in pts)
    rel = _PIECES_CACHE.get(key)
    if rel is None:
        rel = _convex_decomposition(geo.to_shapely(list(key)))
        if len(_PIECES_CACHE) > 4096:
            _PIECES_CACHE.clear()
        _PIECES_CACHE[key] = rel
    return [[(x + x0, y + y0) for x, y in piece] for piece in rel]


def _convex_decomposition(poly) -> list[list[tuple[float, float]]]:
    tris = [g for g in shapely.get_parts(shapely.constrained_delaunay_triangles(poly)) if g.area > 1e-15]
    pieces = list(tris)
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                a, b = pieces[i], pieces[j]
                shared = a.boundary.intersection(b.boundary)
                if shared.length <= 1e-12:
                    continue
                u = shapely.union(a, b)
                if u.geom_type == "Polygon" and abs(u.convex_hull.area - u.area) <= 1e-12 * max(1.0, u.area):
                    pieces[i] = shapely.simplify(u.convex_hull, 0.0)
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    return [geo.from_shapely(p) for p in pieces]



def __getattr__(name):  # the motion checks moved to core.motion (old imports keep working)
    if name in ("MotionChecker", "motion_free_reference"):
        from . import motion

        return getattr(motion, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
