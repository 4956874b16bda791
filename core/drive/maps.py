"""The maps of the drive loop: the planning map (known map with the safety margin + what was
seen) and the proof that no path exists (the inscribed disc's free space is disconnected)."""
from __future__ import annotations

import shapely

from core.world import geometry as geo
from core.world.model import Block, Pose, Robot, Wall, World

__all__ = ["planning_world", "inscribed_radius", "free_space_disconnected"]


def _mitred(points, distance: float) -> list[tuple[float, float]]:
    poly = geo.to_shapely(points).buffer(distance, join_style="mitre", mitre_limit=10.0)
    if poly.geom_type != "Polygon":  # a negative offset that split the wall: keep the largest piece
        parts = sorted(shapely.get_parts(poly), key=lambda g: g.area)
        if not parts:
            return []
        poly = parts[-1]
    poly = shapely.geometry.polygon.orient(poly, 1.0)
    return [(float(x), float(y)) for x, y in list(poly.exterior.coords)[:-1]]


def planning_world(known: World, seen: list[list[tuple[float, float]]], margin: float) -> World:
    """The map the loop plans and checks on: the wall shrunk and the known blocks grown by
    ``margin``, plus the seen polygons (already inflated)."""
    wall_pts = _mitred(known.wall.points, -margin) if margin > 0 else list(known.wall.points)
    blocks = [Block(name=b.name, points=_mitred(b.points, margin) if margin > 0 else list(b.points),
                    height=b.height) for b in known.blocks if b.known]
    blocks += [Block(name=f"seen{i + 1}", points=list(p), height=0.3) for i, p in enumerate(seen)]
    return World(wall=Wall(name=known.wall.name, points=wall_pts, height=known.wall.height), blocks=blocks)


def inscribed_radius(robot: Robot) -> float:
    """Radius of the largest disk around the reference point inside the footprint (0 if outside)."""
    fp = geo.to_shapely(robot.shape)
    origin = shapely.Point(0.0, 0.0)
    if not fp.contains(origin):
        return 0.0
    return float(fp.exterior.distance(origin))


def free_space_disconnected(world: World, robot: Robot, a: Pose, b: Pose) -> bool:
    """True when no path can join ``a`` and ``b`` (proved with the inscribed disk, see module doc)."""
    r = inscribed_radius(robot) * 0.999
    if r <= 0:
        return False
    space = geo.to_shapely(world.wall.points).buffer(-r)
    obstacles = [geo.to_shapely(blk.points) for blk in world.blocks]
    if obstacles:
        space = space.difference(shapely.union_all(obstacles).buffer(r))
    pa, pb = shapely.Point(a.x, a.y), shapely.Point(b.x, b.y)
    parts = list(shapely.get_parts(space))
    ia = next((i for i, g in enumerate(parts) if g.distance(pa) <= 1e-9), None)
    ib = next((i for i, g in enumerate(parts) if g.distance(pb) <= 1e-9), None)
    # a point outside every part cannot be a free configuration's reference point at all
    return ia is None or ib is None or ia != ib

